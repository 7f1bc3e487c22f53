"""Wall time of ``jaxenergy reproduce`` as users run it (all 20 optimisations, each row
re-simulated by the command's default verification), compilation included.

Runs the installed command in a fresh process with an empty output folder and an empty
persistent compilation cache (``cold``: every kernel compiles), then, with ``--warm``, once
more with the cache that run filled (``warm``: XLA compilation is skipped, tracing stays).
Without ``--verify`` the command runs with its own default verification (``--verify`` is
not passed); ``--verify none`` times the 20 optimisations alone, ``--verify mujoco|mjx`` a
chosen backend. Prints one JSON object: ``reproduce_wall_s`` (cold), ``compile_s`` (kernel
compilation inside it, lowering included), ``verify`` (the backend that ran, from
results.json) and ``verify_s``, ``rows``, the warm figures, the CPU count and the load
average (the 2-core machine is shared: compare runs made at the same load only).

Usage: python scripts/bench_reproduce.py [--warm] [--keep DIR] [--verify none|mujoco|mjx]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time

JAXENERGY = os.path.join(os.path.dirname(sys.executable), "jaxenergy")


def run_once(out: str, cache: str, verify: str | None = None) -> dict:
    """One ``jaxenergy reproduce`` in a fresh process; ``verify`` None: the command's default."""
    env = dict(os.environ, JAXENERGY_CACHE_DIR=cache)
    load0 = os.getloadavg()[0]
    argv = [JAXENERGY, "reproduce", "--out", out, "--quiet"] + ([] if verify is None else ["--verify", verify])
    t0 = time.perf_counter()
    proc = subprocess.run(argv, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        sys.stderr.write(proc.stderr)
        raise SystemExit(f"jaxenergy reproduce failed with status {proc.returncode}")
    with open(os.path.join(out, "results.json")) as f:
        res = json.load(f)
    rows = [r for r in res["rows"] if r["profile"] != "none"]
    verified = [r["verified"]["backend"] for r in res["rows"] if r.get("verified")]
    return {"wall_s": round(wall, 2), "in_process_s": round(res["timing"]["total_s"], 2),
            "compile_s": round(res["compile"]["total_s"], 2), "kernels": res["compile"]["count"],
            "optimise_s": round(res["timing"]["optimise_s"], 2),
            "verify": verified[0] if verified else "none",
            "verify_s": round(res["timing"].get("verify_s", 0.0), 2),
            "rows": len(rows), "load_average_before": load0, "load_average_after": os.getloadavg()[0]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--warm", action="store_true", help="also time a second run with the warm compilation cache")
    ap.add_argument("--keep", default=None, help="copy the cold run's output folder here")
    ap.add_argument("--verify", default=None, choices=("none", "mujoco", "mjx"),
                    help="reproduce's --verify (default: not passed, the command's own default, as users run it; "
                         "none: the 20 optimisations alone)")
    args = ap.parse_args(argv)
    tmp = tempfile.mkdtemp(prefix="bench-reproduce-")
    try:
        cache = os.path.join(tmp, "xla-cache")
        cold = run_once(os.path.join(tmp, "cold"), cache, args.verify)
        out = {"reproduce_wall_s": cold["wall_s"], "compile_s": cold["compile_s"], "rows": cold["rows"],
               "cold": cold, "cpus": os.cpu_count()}
        if args.warm:
            out["warm"] = run_once(os.path.join(tmp, "warm"), cache, args.verify)
        if args.keep:
            shutil.copytree(os.path.join(tmp, "cold"), args.keep, dirs_exist_ok=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
