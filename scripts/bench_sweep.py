"""Throughput of the batched, sharded sweep (jaxenergy.sweep.optimize_tasks): tasks per second,
each fully optimised for one family, compile apart, on 1..all local devices in one run.

The tasks are the workspace sweep's (experiments/sweep_workspace.py: test case 1's length and
timing, random midpoints and directions), pre-filtered to the reach sphere. A first call on
one batch compiles the kernels (reported as ``compile_s``, with that batch's run); the timed
call then runs ``--tasks`` tasks. ``--devices 1,2,4`` times the same tasks on the first 1, 2,
4 devices (the device scaling), and checks that every device count gives the same
energies as the first (max relative difference). Usage::

    python scripts/bench_sweep.py [--tasks 2000] [--batch 50] [--family poly5] [--devices 1,all] [--json]
"""

import argparse
import json
import os
import sys
import time

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.join(ROOT, "experiments"))

from jaxenergy.config import enable_x64, set_cpu_xla_flags  # noqa: E402


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tasks", type=int, default=200)
    p.add_argument("--batch", type=int, default=50, help="tasks per compiled call (a multiple of the devices)")
    p.add_argument("--family", default="poly5")
    p.add_argument("--devices", default="all", help="comma-separated device counts, 'all' for every local device")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    set_cpu_xla_flags()
    enable_x64()
    import jax
    import numpy as np

    import sweep_workspace as ws
    from jaxenergy.robot import ur5
    from jaxenergy.sweep import device_mesh, optimize_tasks, throughput

    start, direction, ok, _, _ = ws.draw_lines(4 * args.tasks + 64, args.seed, ur5())
    idx = np.flatnonzero(ok)[:args.tasks]
    tasks = [ws.make_task(start[i], direction[i]) for i in idx]
    local = jax.local_devices()
    counts = [len(local) if c == "all" else int(c) for c in args.devices.split(",")]
    out = {"family": args.family, "tasks": len(tasks), "batch": args.batch, "runs": []}
    first = None
    for n in counts:
        mesh = device_mesh(local[:n])
        t0 = time.perf_counter()
        optimize_tasks(tasks[:args.batch], args.family, chunk=args.batch, mesh=mesh)   # compile (+ one batch)
        compile_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        res = optimize_tasks(tasks, args.family, chunk=args.batch, mesh=mesh)
        wall = time.perf_counter() - t0
        run = dict(throughput(len(tasks), wall), mesh_devices=n, compile_and_first_batch_s=compile_s,
                   stage_s=res.stage_s, ok=int((res.status == "ok").sum()))
        if first is None:
            first = res
        else:
            a, b = first.energy, res.energy
            both = np.isfinite(a) & np.isfinite(b)
            run["max_relative_difference_vs_first"] = float(np.max(np.abs(a[both] - b[both]) / np.abs(a[both]))) \
                if both.any() else None
            run["same_status"] = bool(np.all(first.status == res.status))
        out["runs"].append(run)
        if not args.json:
            print(f"{n} device(s): {run['tasks_per_s']:.2f} tasks/s ({len(tasks)} tasks, {wall:.1f} s; compile + first "
                  f"batch {compile_s:.1f} s) on {run['device']}, load {run['load_average']}")
    if len(out["runs"]) > 1:
        base = out["runs"][0]
        for r in out["runs"][1:]:
            r["scaling_efficiency"] = r["tasks_per_s"] / (base["tasks_per_s"] * r["mesh_devices"] / base["mesh_devices"])
    if args.json:
        print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
