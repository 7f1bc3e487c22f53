"""Stage-2 gradient cost of the free-form families: autodiff kernel vs finite differences.

For each ``bspline<M>`` (M in --ms) on test case 1, with the limit penalty of
``LimitOptions(enforce=True)`` (what experiments/beyond.py runs): the compile time of the
optimiser's autodiff kernel (:meth:`jaxenergy.batch.Evaluator.value_and_grad`) and of its
forward kernel, then per descent step for ``n_starts`` starts on the screening grid: the
autodiff call, and the one-sided finite-difference stencil (``1 + 2M`` forward evaluations per
start, :meth:`~jaxenergy.batch.Evaluator.screen`), each the median of ``--repeats`` runs after a
dropped first; and the two gradients' agreement (max relative difference). The load average is
recorded (the 2-core CPU is shared).

Usage:
  python scripts/bench_freeform.py [--ms 4,8,16] [--starts 4] [--repeats 5] [--json]
"""

import argparse
import json
import os
import statistics
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from jaxenergy.config import enable_x64, set_cpu_xla_flags  # noqa: E402

set_cpu_xla_flags()
enable_x64()

import jax  # noqa: E402
import numpy as np  # noqa: E402

from jaxenergy import limits as lim  # noqa: E402
from jaxenergy import profiles as prof  # noqa: E402
from jaxenergy.electrical import EnergyOptions  # noqa: E402
from jaxenergy.optimizer import OptimizerOptions, evaluator  # noqa: E402
from jaxenergy.robot import ur5  # noqa: E402
from jaxenergy.taskfile import resolve_task  # noqa: E402


def timed(fn, repeats):
    fn()
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def bench(m, starts, repeats, seed=0):
    task, kind = resolve_task("paper-tc1"), prof.bspline_name(m)
    opt = OptimizerOptions(gradient="autodiff")
    ev = evaluator(ur5(), task, EnergyOptions(), opt, lim.LimitOptions(enforce=True), prof.group_of(kind))
    lo, hi = (np.asarray(b) for b in prof.param_bounds(task, kind))
    rng = np.random.default_rng(seed)
    X = np.stack([prof.pad_params(task, kind, rng.uniform(lo + 0.05, hi - 0.05)) for _ in range(starts)])
    fam, w = np.full(starts, prof.family_index(kind)), np.tile([1.0, 0.0], (starts, 1))
    c0 = ev.compile_s
    val, g, _ = ev.value_and_grad(fam, X, w)
    compile_grad = ev.compile_s - c0
    h = 1e-6 * (hi - lo)[0]
    P = X.shape[1]
    stencil = np.concatenate([X] + [X + h * np.eye(P)[k] for k in range(P)])

    def fd():
        part = ev.screen(np.full(len(stencil), fam[0]), stencil)
        e = part.energy_smooth + part.penalty
        return (e[starts:].reshape(P, starts) - e[:starts]).T / h

    c0 = ev.compile_s
    g_fd = fd()
    compile_fwd = ev.compile_s - c0
    rel = float(np.max(np.abs(g_fd - g)) / np.max(np.abs(g)))
    return {"family": kind, "parameters": P, "starts": starts,
            "compile_autodiff_s": round(compile_grad, 3), "compile_forward_s": round(compile_fwd, 3),
            "autodiff_step_s": timed(lambda: ev.value_and_grad(fam, X, w), repeats),
            "fd_step_s": timed(fd, repeats), "fd_vs_autodiff_max_rel": rel}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--ms", default="4,8,16")
    ap.add_argument("--starts", type=int, default=4)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    out = {"device": jax.devices()[0].device_kind, "load_average_start": list(os.getloadavg()),
           "rows": [bench(int(m), args.starts, args.repeats) for m in args.ms.split(",")]}
    out["load_average_end"] = list(os.getloadavg())
    if args.json:
        print(json.dumps(out, indent=1))
    else:
        print(f"device {out['device']}, load {out['load_average_start']} -> {out['load_average_end']}")
        for r in out["rows"]:
            print(f"{r['family']:>10} P={r['parameters']:>2}: compile autodiff {r['compile_autodiff_s']:.1f} s, "
                  f"forward {r['compile_forward_s']:.1f} s; step autodiff {1e3 * r['autodiff_step_s']:.1f} ms, "
                  f"fd {1e3 * r['fd_step_s']:.1f} ms; |fd - ad| / |ad| = {r['fd_vs_autodiff_max_rel']:.1e}")


if __name__ == "__main__":
    main()
