"""Throughput of the numerical IK (jaxenergy.ik_numeric) beside the UR closed form (jaxenergy.ik).

Times the pipeline's joint stage, :func:`jaxenergy.trajectory.joint_state` (tool-pose jet ->
IK -> q, qd, qdd), for K candidates of test-case 1 (a random poly5 orientation profile each)
x N = 751 samples, on the UR5 twice: ``ik="ur"`` (closed form on jets) and ``ik="numeric"``
(the path table once per candidate, each sample's chord polish from it, qd/qdd by J^-1; the
table is part of the IK start, so it is inside the timed kernels). Also the whole
per-sample pipeline (:func:`jaxenergy.pipeline.sample`, drawn power summed) for both. Reports
samples/s (K x N / median run time), the ratio, the compile times, the device kind and the
load average; and checks that the two agree (max |q difference| <= 1e-10 rad in float64),
exiting with status 1 if not: a wrong kernel is never reported as fast.

Every timing: compile separate from run (``jit(...).lower(...).compile()``), the output
blocked on, the first run dropped, the median of the rest; each kernel's runs back to back
(run in turn with another kernel, the closed form's runs take up to 1.4x longer: each evicts
the other's code and data from the caches).

``--batch C`` evaluates the K candidates in batches of C (``jax.lax.map(..., batch_size=C)``,
each batch one ``vmap`` of C x N samples), as the library's evaluator runs its chunks; the
default 0 is one ``vmap`` of all K x N samples, whose arrays outgrow the CPU's caches at large
K (docs/performance.md, "The numerical IK along a path").

Usage:
  python scripts/bench_ik.py [--ks 1,64,1024] [--stages joint_state,pipeline] [--repeats 5]
                             [--batch C] [--dtype float64] [--json]

Each row is also written to stderr as soon as it is measured. The agreement check needs the
``joint_state`` stage (it is skipped, and said so, without it).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import statistics
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from jaxenergy.config import enable_x64, set_cpu_xla_flags  # noqa: E402

set_cpu_xla_flags()
enable_x64()

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from jaxenergy.grid import time_grid  # noqa: E402
from jaxenergy.pipeline import sample  # noqa: E402
from jaxenergy.profiles import orientation, param_bounds  # noqa: E402
from jaxenergy.robot import ur5  # noqa: E402
from jaxenergy.taskfile import resolve_task  # noqa: E402
from jaxenergy.trajectory import joint_state, select_branch  # noqa: E402

Q_TOL = 1e-10  # rad, float64: the agreement bound


def kernels(robot, task, t, batch: int = 0):
    def over(one, params):
        return jax.vmap(one)(params) if not batch else jax.lax.map(one, params, batch_size=batch)

    def states(params):
        def one(p):
            fn = orientation(task, "poly5", p)
            b = select_branch(robot, task, fn, t[0])
            return jax.vmap(lambda ti: jnp.stack(joint_state(robot, task, fn, b, ti).q))(t)
        return over(one, params)

    def energy(params):
        def one(p):
            fn = orientation(task, "poly5", p)
            b = select_branch(robot, task, fn, t[0])
            return jnp.sum(jax.vmap(lambda ti: sample(robot, task, fn, b, ti).drawn)(t))
        return over(one, params)

    return {"joint_state": jax.jit(states), "pipeline": jax.jit(energy)}


def timed(fn, arg, repeats):
    t0 = time.perf_counter()
    compiled = fn.lower(arg).compile()
    compile_s = time.perf_counter() - t0
    runs = []
    for _ in range(repeats + 1):
        t0 = time.perf_counter()
        out = jax.block_until_ready(compiled(arg))
        runs.append(time.perf_counter() - t0)
    return out, compile_s, statistics.median(runs[1:])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ks", default="1,64,1024", help="comma-separated candidate counts")
    ap.add_argument("--stages", default="joint_state,pipeline", help="comma-separated: joint_state, pipeline")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--batch", type=int, default=0,
                    help="candidates per batch (jax.lax.map over batches; 0: one vmap over all K)")
    ap.add_argument("--dtype", default="float64", choices=("float64", "float32"))
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    if args.batch < 0:
        ap.error(f"--batch {args.batch}: expected 0 (one vmap) or a positive number of candidates")
    stages = [x for x in args.stages.split(",") if x]
    for x in stages:
        if x not in ("joint_state", "pipeline"):
            ap.error(f"--stages: unknown stage {x!r}; expected joint_state or pipeline")
    dtype = jnp.dtype(args.dtype)
    task = resolve_task("paper-tc1")
    t = time_grid(task, dtype)
    lo, hi = (np.asarray(x) for x in param_bounds(task, "poly5"))
    rng = np.random.default_rng(0)
    closed = ur5().astype(dtype)
    robots = {"closed": closed, "numeric": dataclasses.replace(closed, ik="numeric")}
    report = {"device": jax.devices()[0].device_kind, "platform": jax.default_backend(), "dtype": args.dtype,
              "samples_per_candidate": int(t.shape[0]), "batch": args.batch, "load_average": os.getloadavg(),
              "rows": []}
    ok = True
    for K in (int(k) for k in args.ks.split(",")):
        params = jnp.asarray(rng.uniform(lo, hi, (K, lo.size)), dtype)
        outs = {}
        for stage in stages:
            row = {"K": K, "stage": stage}
            for kind, robot in robots.items():
                out, c, r = timed(kernels(robot, task, t, args.batch)[stage], params, args.repeats)
                outs[(stage, kind)] = np.asarray(out)
                row[f"{kind}_samples_per_s"] = K * t.shape[0] / r
                row[f"{kind}_compile_s"] = c
            row["numeric_over_closed"] = row["numeric_samples_per_s"] / row["closed_samples_per_s"]
            report["rows"].append(row)
            print(json.dumps(row), file=sys.stderr, flush=True)
        if "joint_state" not in stages:
            continue
        dq = float(np.max(np.abs(outs[("joint_state", "numeric")] - outs[("joint_state", "closed")])))
        report.setdefault("max_q_difference_rad", {})[K] = dq
        if args.dtype == "float64" and not dq <= Q_TOL:
            ok = False
    report["check_ok"] = ok
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(f"device {report['device']} ({report['platform']}), {args.dtype}, N = {report['samples_per_candidate']}, "
              f"batch {args.batch or 'all'}, load {report['load_average']}")
        for row in report["rows"]:
            print(f"  K={row['K']:6d} {row['stage']:12s} closed {row['closed_samples_per_s']:12.4g} /s  numeric "
                  f"{row['numeric_samples_per_s']:12.4g} /s  ratio {row['numeric_over_closed']:.3f}  (compile "
                  f"{row['closed_compile_s']:.1f} s / {row['numeric_compile_s']:.1f} s)")
        print(f"  max |q numeric - q closed| = {report.get('max_q_difference_rad', 'not checked')} rad; check "
              f"{'ok' if ok else 'FAILED'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
