"""Compile count, compile time and wall time of a cold sweep (jaxenergy.sweep.optimize_tasks) in
a fresh process: the workspace sweep's tasks (experiments/sweep_workspace.py), one family.

Usage: ROOT=<a checkout's root> python scripts/bench_sweep_compile.py [--tasks 1000] [--batch 64]
[--family poly5]  (prints one JSON line: wall time, XLA compilations and their seconds from
``jax.monitoring``, tasks/s, the energies' sum). ROOT may be an older copy of the package, for
before/after figures in one run (BENCHMARKS.md).
"""
import argparse
import json
import os
import sys
import time

ROOT = os.environ["ROOT"]
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.join(ROOT, "experiments"))
from jaxenergy.config import enable_x64, set_cpu_xla_flags  # noqa: E402

set_cpu_xla_flags()
enable_x64()
import jax  # noqa: E402
import numpy as np  # noqa: E402

COMPILES = []
jax.monitoring.register_event_duration_secs_listener(
    lambda event, secs, **kw: COMPILES.append(secs) if event == "/jax/core/compile/backend_compile_duration" else None)

p = argparse.ArgumentParser()
p.add_argument("--tasks", type=int, default=1000)
p.add_argument("--batch", type=int, default=64)
p.add_argument("--family", default="poly5")
args = p.parse_args()

import sweep_workspace as ws  # noqa: E402
from jaxenergy.robot import ur5  # noqa: E402
from jaxenergy.sweep import optimize_tasks  # noqa: E402

start, direction, ok, _, _ = ws.draw_lines(4 * args.tasks + 64, 1, ur5())
idx = np.flatnonzero(ok)[:args.tasks]
tasks = [ws.make_task(start[i], direction[i]) for i in idx]
t0 = time.perf_counter()
res = optimize_tasks(tasks, args.family, chunk=args.batch)
wall = time.perf_counter() - t0
good = res.status == "ok"
print(json.dumps({"root": ROOT, "tasks": len(tasks), "family": args.family, "batch": args.batch, "wall_s": wall,
                  "tasks_per_s": len(tasks) / wall, "xla_compiles": len(COMPILES), "xla_compile_s": sum(COMPILES),
                  "ok": int(good.sum()), "energy_sum_J": float(np.sum(res.energy[good])),
                  "mean_saving_percent": float(np.nanmean(res.saving_percent[good])),
                  "load_average": os.getloadavg()}))
