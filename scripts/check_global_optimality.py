"""Global-optimality check of jaxenergy's optimiser against independent searches.

For each test case and objective:

* constant family: the best point of a dense 201 x 201 grid over the bounds, evaluated
  with the exact model through :func:`jaxenergy.api.evaluate_batch` (the per-profile public
  path, not the optimiser's kernel); the optimiser must be within 0.01 J (energy) of it;
* 4-parameter families: the best of an independent multi-start bounded quasi-Newton search,
  ``scipy.optimize.minimize(method="L-BFGS-B")`` from 20 seeded uniform random starts, on
  the exact objective with its JAX gradient (``jax.value_and_grad`` through
  :func:`jaxenergy.metrics.evaluate`); the optimiser must be within 0.05 J of it.

For the manipulability objective the same comparison is made on the integral of 1/m [s]
(tolerances 0.01 s and 0.05 s); both figures are printed.

Usage:
  python scripts/check_global_optimality.py [--cases paper-tc1,paper-tc2] [--objectives energy,manipulability]
      [--profiles constant,linear,...] [--results results/results.json] [--grid 201] [--starts 20]
      [--json OUT]

Without ``--results`` the optimiser is run here (``optimize_many``); with it, the recorded
parameters of a ``jaxenergy reproduce`` run are re-evaluated exactly and checked.
Exit status 1 if any check fails.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from jaxenergy.config import enable_x64, set_cpu_xla_flags  # noqa: E402

set_cpu_xla_flags()
enable_x64()

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import scipy.optimize  # noqa: E402

from jaxenergy import profiles as prof  # noqa: E402
from jaxenergy.api import evaluate as evaluate_profiles  # noqa: E402
from jaxenergy.electrical import EnergyOptions  # noqa: E402
from jaxenergy.metrics import evaluate  # noqa: E402
from jaxenergy.optimizer import optimize_many  # noqa: E402
from jaxenergy.results import write_json  # noqa: E402
from jaxenergy.robot import ur5  # noqa: E402
from jaxenergy.taskfile import load_builtin  # noqa: E402

TOL = {"constant": 0.01}
TOL_DEFAULT = 0.05
WEIGHTS = {"energy": (1.0, 0.0), "manipulability": (0.0, 1.0)}


def grid_reference(task, n, chunk):
    """Best grid point of the constant family for both objectives (exact, public evaluate path)."""
    robot = ur5()
    lo, hi = prof.param_bounds(task, "constant")
    axes = [np.linspace(lo[i], hi[i], n) for i in range(2)]
    pts = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 2)
    E, invm, ok = [], [], []
    for a in range(0, len(pts), chunk):
        block = pts[a:a + chunk]
        pad = chunk - len(block)
        x = np.concatenate([block, np.repeat(block[:1], pad, axis=0)]) if pad else block
        m = jax.device_get(evaluate_profiles(task, "constant", np.asarray(x), robot=robot))
        E.append(np.asarray(m.energy)[:len(block)])
        invm.append(np.asarray(m.inverse_manipulability)[:len(block)])
        ok.append((np.asarray(m.valid) & np.asarray(m.finite))[:len(block)])
    E, invm, ok = np.concatenate(E), np.concatenate(invm), np.concatenate(ok)
    out = {}
    for obj, vals in (("energy", E), ("manipulability", invm)):
        v = np.where(ok, vals, np.inf)
        k = int(np.argmin(v))
        out[obj] = {"value": float(v[k]), "params": pts[k].tolist(), "energy_J": float(E[k]),
                    "inverse_manipulability_s": float(invm[k]), "evaluations": len(pts)}
    return out


def _exact_fns(task):
    """Jitted exact objective value_and_grad (traced family and weights) for scipy."""
    robot = ur5()
    opts = EnergyOptions()

    def objective(p, family, weights):
        m = evaluate(robot, task, prof.unified_orientation(task, family, p), opts)
        return weights[0] * m.energy + weights[1] * m.inverse_manipulability, (m.energy, m.inverse_manipulability,
                                                                             m.valid & m.finite)

    return jax.jit(jax.value_and_grad(objective, has_aux=True))


def scipy_reference(task, kind, objective, starts, seed, vg):
    """Best of ``starts`` L-BFGS-B runs from seeded uniform random starts (exact objective)."""
    lo, hi = (np.asarray(b, dtype=float) for b in prof.param_bounds(task, kind))
    family = jnp.asarray(prof.family_index(kind))
    weights = jnp.asarray(WEIGHTS[objective])
    rng = np.random.default_rng(seed)
    best = None
    nfev = 0

    def fun(x):
        (val, aux), g = vg(jnp.asarray(prof.pad_params(task, kind, x)), family, weights)
        g = prof.unpad_params(task, kind, np.asarray(g)) if kind != "constant" else np.asarray(g)[[0, 2]]
        if not bool(aux[2]) or not np.isfinite(float(val)):
            return 1e6, np.zeros_like(x)
        return float(val), np.asarray(g, dtype=float)

    for _ in range(starts):
        x0 = lo + (hi - lo) * rng.uniform(size=lo.size)
        r = scipy.optimize.minimize(fun, x0, jac=True, method="L-BFGS-B", bounds=list(zip(lo, hi)),
                                    options={"maxiter": 300, "ftol": 1e-13, "gtol": 1e-10})
        nfev += r.nfev
        if best is None or r.fun < best.fun:
            best = r
    (val, aux), _ = vg(jnp.asarray(prof.pad_params(task, kind, best.x)), family, weights)
    return {"value": float(val), "params": best.x.tolist(), "energy_J": float(aux[0]),
            "inverse_manipulability_s": float(aux[1]), "evaluations": int(nfev)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cases", default="paper-tc1,paper-tc2")
    ap.add_argument("--objectives", default="energy,manipulability")
    ap.add_argument("--profiles", default=",".join(prof.family_names()))
    ap.add_argument("--results", default=None, help="results.json of `jaxenergy reproduce` to check")
    ap.add_argument("--grid", type=int, default=201)
    ap.add_argument("--starts", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--chunk", type=int, default=256)
    ap.add_argument("--json", default=None, help="write the table as JSON here")
    args = ap.parse_args(argv)
    cases = args.cases.split(",")
    objectives = args.objectives.split(",")
    kinds = args.profiles.split(",")
    rows = []
    recorded = {}
    if args.results:
        with open(args.results) as f:
            for r in json.load(f)["rows"]:
                recorded[(r["test_case"], r["objective"], r["profile"])] = r["params"]
    print(f"device: {jax.devices()[0].device_kind}", flush=True)
    for case in cases:
        task = load_builtin(case)
        t0 = time.perf_counter()
        problems = [(task, k, o) for o in objectives for k in kinds]
        vg = _exact_fns(task)
        if recorded:  # re-evaluated exactly through the public evaluate path
            ours = {}
            for (_, k, o) in problems:
                x = np.asarray(recorded[(case, o, k)], dtype=float)
                (_, aux), _ = vg(jnp.asarray(prof.pad_params(task, k, x)), jnp.asarray(prof.family_index(k)),
                                 jnp.asarray(WEIGHTS[o]))
                ours[(k, o)] = (x, float(aux[0]), float(aux[1]))
        else:
            res = optimize_many(problems)
            ours = {(r.profile, r.objective): (r.params, r.energy, r.inverse_manipulability) for r in res}
        t_opt = time.perf_counter() - t0
        print(f"{case}: optimiser {t_opt:.1f} s", flush=True)
        refs = {}
        if "constant" in kinds:
            t0 = time.perf_counter()
            g = grid_reference(task, args.grid, args.chunk)
            print(f"{case}: {args.grid}x{args.grid} grid {time.perf_counter() - t0:.1f} s", flush=True)
            for o in objectives:
                refs[("constant", o)] = dict(g[o], method=f"grid {args.grid}x{args.grid}")
        others = [k for k in kinds if k != "constant"]
        if others:
            for o in objectives:
                for k in others:
                    t0 = time.perf_counter()
                    refs[(k, o)] = dict(scipy_reference(task, k, o, args.starts, args.seed, vg),
                                        method=f"L-BFGS-B x{args.starts}")
                    print(f"{case} {o} {k}: scipy {time.perf_counter() - t0:.1f} s", flush=True)
        for o in objectives:
            for k in kinds:
                params, e, im = ours[(k, o)]
                ref = refs[(k, o)]
                mine = e if o == "energy" else im
                tol = TOL.get(k, TOL_DEFAULT)
                diff = mine - ref["value"]
                rows.append({"test_case": case, "objective": o, "profile": k, "method": ref["method"],
                             "optimiser": mine, "reference": ref["value"], "difference": diff, "tolerance": tol,
                             "pass": bool(diff <= tol), "optimiser_params": np.asarray(params).tolist(),
                             "reference_params": ref["params"], "reference_evaluations": ref["evaluations"],
                             "optimiser_energy_J": e, "optimiser_inverse_manipulability_s": im,
                             "reference_energy_J": ref["energy_J"],
                             "reference_inverse_manipulability_s": ref["inverse_manipulability_s"]})
    unit = {"energy": "J", "manipulability": "s (int 1/m)"}
    print()
    print(f"{'case':10s} {'objective':15s} {'profile':12s} {'reference':18s} {'optimiser':>12s} "
          f"{'reference':>12s} {'diff':>10s} {'tol':>6s}  ok")
    for r in rows:
        print(f"{r['test_case']:10s} {r['objective']:15s} {r['profile']:12s} {r['method']:18s} "
              f"{r['optimiser']:12.5f} {r['reference']:12.5f} {r['difference']:10.5f} {r['tolerance']:6.2f}  "
              f"{'PASS' if r['pass'] else 'FAIL'}   [{unit[r['objective']]}]")
    if args.json:
        write_json(args.json, {"device": jax.devices()[0].device_kind, "rows": rows})
    return 0 if all(r["pass"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
