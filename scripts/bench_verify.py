"""Time one verification (jaxenergy.verify.verify_rows) of 20 rows; prints one JSON object.

Usage:
  python scripts/bench_verify.py [RESULTS.json] [--backend mjx|mujoco|both] [--dtype float64|float32]
                                 [--repeat 3] [--rows]

Rows: those of RESULTS.json (``jaxenergy reproduce`` / ``optimize --out``) when given, else 20
constructed rows: 2 paper tasks x 10 profile/parameter sets inside the bounds (seeded).
Reported per backend: the first call (XLA compile + run, seconds and per phase), then the
median of ``--repeat`` further calls (compiled kernels cached), the device kind, and the
worst figures over the rows.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from jaxenergy.config import enable_x64, set_cpu_xla_flags  # noqa: E402

# Each task gets these 10 rows: the nominal orientation, then profiles with seeded random
# parameters inside the bounds.
KINDS = ("none", "constant", "constant", "linear", "linear", "trapezoidal", "trapezoidal", "poly3", "poly5", "poly5")


def constructed_rows(seed: int = 0) -> list[dict]:
    import numpy as np

    from jaxenergy.profiles import param_bounds
    from jaxenergy.taskfile import paper_tc1, paper_tc2

    rng = np.random.default_rng(seed)
    rows = []
    for task in (paper_tc1(), paper_tc2()):
        for kind in KINDS:
            lo, hi = (np.asarray(b) for b in param_bounds(task, kind))
            params = rng.uniform(lo, hi) if lo.size else np.zeros(0)
            rows.append({"task_spec": task.to_dict(), "profile": kind, "params": params.tolist()})
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", nargs="?", default=None, help="results file (default: 20 constructed rows)")
    ap.add_argument("--backend", choices=("mjx", "mujoco", "both"), default="both")
    ap.add_argument("--dtype", choices=("float64", "float32"), default="float64", help="MJX precision")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--rows", action="store_true", help="include every row's figures")
    args = ap.parse_args()

    set_cpu_xla_flags()
    enable_x64()
    import jax

    from jaxenergy.results import load_rows, parse_row
    from jaxenergy.verify import SUMMARY_KEYS, verify_rows

    rows = load_rows(args.results) if args.results else [parse_row(r) for r in constructed_rows()]
    dev = jax.devices()[0]
    report = {"rows": len(rows), "source": args.results or "constructed (2 tasks x 10)",
              "device": f"{dev.platform}:{getattr(dev, 'device_kind', '?')}", "jax": jax.__version__,
              "cpus": os.cpu_count(), "host": platform.node(), "dtype": args.dtype, "backends": {}}
    backends = ("mjx", "mujoco") if args.backend == "both" else (args.backend,)
    for backend in backends:
        dtype = args.dtype if backend == "mjx" else "float64"
        first = {}
        t = time.perf_counter()
        res = verify_rows(rows, backend=backend, dtype=dtype, timings=first)
        first_s = time.perf_counter() - t
        runs, phases = [], []
        for _ in range(args.repeat):
            tm = {}
            t = time.perf_counter()
            res = verify_rows(rows, backend=backend, dtype=dtype, timings=tm)
            runs.append(time.perf_counter() - t)
            phases.append(tm)
        worst = {k: max(r[k] for r in res) for k in ("max_torque_error_Nm", "max_tracking_error_rad",
                                                     "max_path_deviation_mm", "max_orientation_error_deg",
                                                     "energy_rel_error")}
        entry = {"dtype": dtype, "first_call_s": first_s, "first_call_phases_s": first,
                 "median_s": statistics.median(runs) if runs else None, "runs_s": runs,
                 "median_phases_s": {k: statistics.median(p[k] for p in phases) for k in phases[0]} if phases else None,
                 "all_ok": all(r["ok"] for r in res), "worst": worst}
        if args.rows:
            entry["per_row"] = [{k: r[k] for k in ("task", "profile", "params", *SUMMARY_KEYS)} for r in res]
        report["backends"][backend] = entry
        print(f"# {backend}: first {first_s:.1f} s, median {entry['median_s']:.2f} s, ok={entry['all_ok']}",
              file=sys.stderr, flush=True)
    print(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
