"""Whole-process timing of a command: wall, CPU and peak memory over several runs, medians.

Each run is a fresh process (``subprocess.Popen``; its CPU seconds and peak resident memory are
the operating system's accounting of the finished child, ``os.wait4``), its output discarded.
``--warmup`` runs first, not counted. ``--vs 'COMMAND B'`` runs a second command in turn with
the first (A B A B ...) and adds the ratio A/B taken pair by pair: pairing keeps a comparison
meaningful when the machine's speed drifts between runs. A command is one string split as a
shell splits words; write ``sh -c '...'`` for variables, pipes or ``$(mktemp -d)``.
Prints one JSON object: per command ``wall_s``, ``cpu_s``, ``peak_mib`` (each min, median,
max), its exit codes, and with ``--vs`` the ratios (min, median, max).

Usage: python scripts/time_command.py [-n RUNS] [--warmup N] [--vs 'COMMAND B'] -- COMMAND [ARG ...]
"""
import argparse
import json
import os
import shlex
import statistics
import subprocess
import sys
import time


def run_once(cmd: list[str]) -> dict:
    start = time.perf_counter()
    proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - start
    proc.returncode = os.waitstatus_to_exitcode(status)
    return {"wall_s": wall, "cpu_s": usage.ru_utime + usage.ru_stime, "peak_mib": usage.ru_maxrss / 1024.0,
            "exit": proc.returncode}


def spread(values: list[float]) -> dict:
    return {"min": min(values), "median": statistics.median(values), "max": max(values)}


def summary(runs: list[dict]) -> dict:
    return {**{k: spread([r[k] for r in runs]) for k in ("wall_s", "cpu_s", "peak_mib")},
            "exit": [r["exit"] for r in runs]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-n", type=int, default=5, help="counted runs of each command (default 5)")
    ap.add_argument("--warmup", type=int, default=1, help="runs of each command before, not counted (default 1)")
    ap.add_argument("--vs", default=None, help="a second command (B), run in turn with the first")
    ap.add_argument("command", nargs=argparse.REMAINDER, help="-- COMMAND [ARG ...]")
    args = ap.parse_args(argv)
    cmd = args.command[1:] if args.command[:1] == ["--"] else args.command
    if not cmd:
        ap.error("expected a command after --")
    if args.n < 1 or args.warmup < 0:
        ap.error(f"-n {args.n} / --warmup {args.warmup}: expected -n >= 1 and --warmup >= 0")
    cmds = {"A": cmd} | ({"B": shlex.split(args.vs)} if args.vs else {})
    for _ in range(args.warmup):
        for c in cmds.values():
            run_once(c)
    runs: dict = {k: [] for k in cmds}
    for _ in range(args.n):
        for k, c in cmds.items():
            runs[k].append(run_once(c))
    out = {"commands": {k: shlex.join(c) for k, c in cmds.items()}, "runs": args.n, "warmup": args.warmup,
           "cpus": os.cpu_count(), "load_average": list(os.getloadavg()),
           **{k: summary(v) for k, v in runs.items()}}
    if args.vs:
        out["A/B"] = {k: spread([a[k] / b[k] for a, b in zip(runs["A"], runs["B"])]) for k in ("wall_s", "cpu_s")}
    json.dump(out, sys.stdout, indent=1)
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
