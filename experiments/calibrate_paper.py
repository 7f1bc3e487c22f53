"""The calibration question: which physically meaningful reading of the model, if any, gives
both the absolute energies and the savings of the paper's Tables 5-8?

Read literally, Tables 1-4 give 82.2 J (test case 1) and 90.0 J (test case 2) for the nominal
motions; the paper prints 220.4 J and 222.7 J, and TC2 savings of 5-9 % where ours are ~1 %.
This script fits a few factors of the model to every published energy (the 22 distinct values
of Tables 5-8, as transcribed in :data:`jaxenergy.paper.PAPER` from the paper's tables) by
least squares, with the Jacobian by forward-mode autodiff (``jax.jacfwd``) through the whole
pipeline, and ``scipy.optimize.least_squares`` (trust region reflective, bounds):

* ``friction``: a factor on the Coulomb friction of motors and reducers (T_C, Tables 3-4);
* ``kt``, ``kb``: factors on the torque and back-emf constants (Table 3);
* ``R``: a factor on the winding resistances (Table 3);
* ``eta``: a factor on the reducer efficiency (Table 4), at most 1 / 0.75;
* ``bus_W``: a constant load of the supply [W] over the motion (controller, brakes, fans);
* and, as a model variant, the directional efficiency (eta divides while driving, multiplies
  while back-driven: ``DriveOptions(directional_efficiency=True)``).

Each *reading* frees a subset (``READINGS``). The motions are held at our optima of the
default model (each table row's profile and objective, :func:`jaxenergy.optimizer.optimize_many`);
for the best reading the energy rows are then re-optimised under the fitted model, so that its
savings are those its own optima give. The default model is not changed: the fits are a
question put to the data, not a tuning.

The headline of the default model (``DIR/results.md``, ``calibration.json`` ``headline``): for
every energy row, the saving of the optimum with the rated limits enforced (within the limits or
not) and the unconstrained one beside it, each marked when it lies on a corner of the angle box
(:func:`jaxenergy.study.optimum_point`); the fits hold the unconstrained optima (the paper's
problem). ``--tool FILE`` puts a tool on the UR5 (its payload lumped into the last link).

Writes ``DIR/calibration.json`` (every reading: factors, residuals per row, rms, savings at
the fit), ``DIR/calibration.csv`` (rows) and ``DIR/results.md``. Usage::

    python experiments/calibrate_paper.py --out DIR [--quick] [--tool FILE]
"""

import math
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from jaxenergy import study  # noqa: E402

# ---- configuration -------------------------------------------------------------------------
FACTORS = ("friction", "kt", "kb", "R", "eta", "bus_W")     # theta: log-factors, then bus_W [W]
READINGS = {   # name -> (free factors, directional efficiency)
    "scale_all": None,                                        # one common factor on every energy (not physical)
    "bus": (("bus_W",), False),
    "friction": (("friction",), False),
    "friction+bus": (("friction", "bus_W"), False),
    "kt_kb": (("kt", "kb"), False),
    "drive": (("friction", "kt", "kb", "R"), False),
    "drive+eta+bus": (("friction", "kt", "kb", "R", "eta", "bus_W"), False),
    "directional+drive+bus": (("friction", "kt", "kb", "R", "bus_W"), True),
}
QUICK_READINGS = ("scale_all", "bus", "friction+bus")
QUICK_CASES = ("paper-tc1",)
QUICK_PROFILES = ("none", "constant", "poly5")   # --quick: three rows of Table 5
ETA_MAX = 1.0   # efficiency at most 1
FACTOR_RANGE = 20.0   # each factor within [1/20, 20] of Tables 1-4
BUS_START_W = 50.0    # start of the bus load fit [W]


def table_rows(cases, objectives=("energy", "manipulability"), profiles=None):
    """[(case, objective, profile, published energy)] of Tables 5-8, the shared 'none' row once."""
    from jaxenergy.paper import PAPER

    rows, seen = [], set()
    for (case, objective), table in PAPER.items():
        if case not in cases or objective not in objectives:
            continue
        for profile, (energy, *_rest) in table.items():
            if profiles is not None and profile not in profiles:
                continue
            key = (case, "energy" if profile == "none" else objective, profile)
            if key not in seen:
                seen.add(key)
                rows.append((*key, float(energy)))
    return rows


def parser():
    p = study.StudyParser(prog="calibrate_paper.py", description=__doc__.splitlines()[0])
    p.add_argument("--out", required=True)
    p.add_argument("--quick", action="store_true", help="test case 1, three readings, reduced optimiser")
    study.add_tool_argument(p)
    return p


def main(argv=None):
    return study.run(parser(), argv, lambda args: work(args, argv))


def work(args, argv):
    import dataclasses

    import jax
    import jax.numpy as jnp
    import numpy as np
    from scipy.optimize import least_squares

    from jaxenergy import profiles as prof
    from jaxenergy.drive import DriveOptions
    from jaxenergy.electrical import EnergyOptions
    from jaxenergy.limits import LimitOptions
    from jaxenergy.metrics import candidate_energy
    from jaxenergy.optimizer import OptimizerOptions, optimize_many
    from jaxenergy.results import atomic_write, write_json
    from jaxenergy.robot import ur5
    from jaxenergy.study import write_csv
    from jaxenergy.taskfile import resolve_task

    t_start = time.perf_counter()
    cases = QUICK_CASES if args.quick else ("paper-tc1", "paper-tc2")
    readings = {k: READINGS[k] for k in (QUICK_READINGS if args.quick else READINGS)}
    opt = OptimizerOptions(candidates=64, candidates_4=64, n_starts=2, steps=10) if args.quick else OptimizerOptions()
    robot = study.tool_robot(ur5(), args)
    tasks = {c: resolve_task(c) for c in cases}
    rows = table_rows(cases, ("energy",), QUICK_PROFILES) if args.quick else table_rows(cases)
    published = np.array([r[3] for r in rows])

    # our motion of every row: the optimum of its (profile, objective) under the default model
    problems = [(tasks[c], k, o) for c, o, k, _ in rows if k != "none"]
    optima = optimize_many(problems, robot, opt=opt)
    # the headline: every energy row's optimum with the rated limits enforced, beside the unconstrained one
    energy_rows = [(c, k) for c, o, k, _ in rows if k != "none" and o == "energy"]
    enforced = optimize_many([(tasks[c], k, "energy") for c, k in energy_rows], robot, opt=opt,
                             limits=LimitOptions(enforce=True), on_failure="status")
    unconstrained = [x for (c, o, k, _), x in zip([r for r in rows if r[2] != "none"], optima) if o == "energy"]
    nominal_J = {c: float(next(x for x in optima if x.task == tasks[c].name).nominal.energy) for c in cases}
    headline = [(f"{c} {k}", study.optimum_point(tasks[c], k, nominal_J[c], u, e))
                for (c, k), u, e in zip(energy_rows, unconstrained, enforced)]
    optima = iter(optima)
    motion = []
    for c, o, k, _ in rows:
        if k == "none":
            motion.append((prof.family_index("constant"), prof.pad_params(tasks[c], "constant",
                                                                           prof.nominal_params(tasks[c], "constant"))))
        else:
            motion.append((prof.family_index(k), prof.pad_params(tasks[c], k, next(optima).params)))

    def robot_of(theta):
        f = jnp.exp(theta[:5])
        return dataclasses.replace(
            robot, motor_Tc=robot.motor_Tc * f[0], reducer_Tc=robot.reducer_Tc * f[0], motor_kt=robot.motor_kt * f[1],
            motor_kb=robot.motor_kb * f[2], motor_R=robot.motor_R * f[3], reducer_eta=robot.reducer_eta * f[4])

    def model(directional):
        options = EnergyOptions(drive=DriveOptions(directional_efficiency=directional))
        kernels = {}
        for c in cases:
            idx = [i for i, r in enumerate(rows) if r[0] == c]
            fams = jnp.asarray([motion[i][0] for i in idx])
            X = jnp.asarray(np.stack([motion[i][1] for i in idx]))
            task = tasks[c]

            def energies(theta, task=task, fams=fams, X=X):
                r = robot_of(theta)
                e = jax.vmap(lambda f, x: candidate_energy(r, task, prof.unified_orientation(task, f, x), options))(fams, X)
                return e + theta[5] * task.duration   # constant bus load over the motion

            kernels[c] = (idx, jax.jit(lambda th, f=energies: (f(th), jax.jacfwd(f)(th))))

        def value_and_jac(theta):
            E, J = np.zeros(len(rows)), np.zeros((len(rows), len(FACTORS)))
            for idx, k in kernels.values():
                e, j = k(jnp.asarray(theta))
                E[idx], J[idx] = np.asarray(e), np.asarray(j)
            return E, J

        return value_and_jac

    models = {}
    base_E, _ = model(False)(np.zeros(len(FACTORS)))
    models[False] = model(False)
    report = {}
    for name, spec in readings.items():
        if spec is None:   # least squares of one common factor s on relative residuals: closed form
            s = float(np.sum(base_E / published) / np.sum((base_E / published) ** 2))
            E, factors, free, directional, at_bound = s * base_E, {"scale": s}, ["scale"], False, []
        else:
            free, directional = spec
            if directional not in models:
                models[directional] = model(directional)
            vj = models[directional]
            cols = [FACTORS.index(f) for f in free]
            lo = [-math.log(FACTOR_RANGE) if f != "bus_W" else 0.0 for f in free]   # a load draws power: >= 0
            hi = [math.log(FACTOR_RANGE) if f not in ("bus_W", "eta") else (1e3 if f == "bus_W"
                                                                             else math.log(ETA_MAX / 0.75))
                  for f in free]

            def full(z, cols=cols):
                theta = np.zeros(len(FACTORS))
                theta[cols] = z
                return theta

            # start inside the box (a start on a bound stalls the trust region reflective method)
            z0 = np.array([BUS_START_W if f == "bus_W" else 0.0 for f in free])
            fit = least_squares(lambda z: vj(full(z))[0] / published - 1.0,
                                z0, jac=lambda z: vj(full(z))[1][:, cols] / published[:, None],
                                bounds=(lo, hi), method="trf", x_scale="jac")
            at_bound = [f for f, z, a, b in zip(free, fit.x, lo, hi) if min(z - a, b - z) <= 1e-6 * max(1.0, abs(z))]
            theta = full(fit.x)
            E = vj(theta)[0]
            factors = {f: (float(theta[FACTORS.index(f)]) if f == "bus_W" else float(np.exp(theta[FACTORS.index(f)])))
                       for f in free}
        res = E / published - 1.0
        savings = {}
        for c in cases:
            e0 = E[[i for i, r in enumerate(rows) if r[0] == c and r[2] == "none"][0]]
            for i, r in enumerate(rows):
                if r[0] == c and r[2] != "none" and r[1] == "energy":
                    pub0 = [x[3] for x in rows if x[0] == c and x[2] == "none"][0]
                    savings[f"{c}/{r[2]}"] = {"ours_at_fit": 100 * (1 - E[i] / e0), "published": 100 * (1 - r[3] / pub0)}
        report[name] = {"free": list(free), "directional_efficiency": bool(directional), "factors": factors,
                        "at_bound": at_bound,
                        "rms_relative_residual": float(np.sqrt(np.mean(res ** 2))),
                        "max_abs_relative_residual": float(np.max(np.abs(res))),
                        "energies_J": E.tolist(), "relative_residuals": res.tolist(),
                        "savings_percent_at_fixed_motions": savings}
    physical = {k: v for k, v in report.items() if k != "scale_all"}
    best = min(physical, key=lambda k: physical[k]["rms_relative_residual"])
    # the best reading's own optima: re-optimise the energy rows under the fitted model
    spec = readings[best]
    theta = np.zeros(len(FACTORS))
    for f, v in report[best]["factors"].items():
        theta[FACTORS.index(f)] = v if f == "bus_W" else math.log(v)
    r_fit = jax.tree_util.tree_map(np.asarray, robot_of(jnp.asarray(theta)))
    options = EnergyOptions(drive=DriveOptions(directional_efficiency=spec[1]))
    e_rows = [(c, k) for c, o, k, _ in rows if o == "energy" and k != "none"]
    reopt = optimize_many([(tasks[c], k, "energy") for c, k in e_rows], r_fit, options=options, opt=opt)
    out_sav = {}
    for (c, k), x in zip(e_rows, reopt):
        key = f"{c}/{k}"
        i0 = [i for i, r in enumerate(rows) if r[0] == c and r[2] == "none"][0]
        e0 = report[best]["energies_J"][i0]
        bus = report[best]["factors"].get("bus_W", 0.0) * float(tasks[c].duration)
        out_sav[key] = {"energy_J": x.energy + bus, "saving_percent": 100 * (1 - (x.energy + bus) / e0),
                        "published": report[best]["savings_percent_at_fixed_motions"][key]["published"]}
    result = {"rows": [{"task": c, "objective": o, "profile": k, "published_J": e,
                        "ours_default_J": float(base_E[i])} for i, (c, o, k, e) in enumerate(rows)],
              "readings": report, "best_physical_reading": best, "best_reoptimised": out_sav,
              "headline": [dict(point=label, **pt) for label, pt in headline], "tool": study.tool_record(args),
              "source": "Boscariol & Richiedei 2020, Tables 5-8 (jaxenergy.paper.PAPER)",
              "wall_s": time.perf_counter() - t_start,
              "command": study.command_line("calibrate_paper.py", argv)}
    os.makedirs(args.out, exist_ok=True)
    write_json(os.path.join(args.out, "calibration.json"), result)
    cols = ["task", "objective", "profile", "published_J", "ours_default_J"] + [f"{k}_J" for k in report]
    write_csv(os.path.join(args.out, "calibration.csv"),
              [dict(task=c, objective=o, profile=k, published_J=f"{e:g}", ours_default_J=f"{base_E[i]:.6g}",
                    **{f"{n}_J": f"{report[n]['energies_J'][i]:.6g}" for n in report})
               for i, (c, o, k, e) in enumerate(rows)], cols)
    atomic_write(os.path.join(args.out, "results.md"), study.points_markdown(
        "Calibration: the optima of the default model", headline))
    for n, v in report.items():
        print(f"{n:24s} rms {100 * v['rms_relative_residual']:6.2f} %  max {100 * v['max_abs_relative_residual']:6.2f} %  "
              + ", ".join(f"{f}={x:.4g}" for f, x in v["factors"].items())
              + (f"  (at the bound: {', '.join(v['at_bound'])})" if v["at_bound"] else ""))
    print(f"best physical reading: {best}; re-optimised savings: "
          + ", ".join(f"{k} {v['saving_percent']:.2f} % (paper {v['published']:.2f} %)" for k, v in out_sav.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
