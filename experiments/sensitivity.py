"""Sensitivity of the energy to every robot parameter: elasticities by autodiff beside central
finite differences, at the nominal motion and at the optimum (envelope and re-optimised).

The elasticity of a parameter p is ``(dE/dp) (p / E)``: the relative change of the energy per
relative change of p. Parameters: every nonzero entry of the Robot fields of Tables 1-4 and
the inertias (``PARAMETERS`` below; a zero entry has elasticity 0 and no relative step), named
by field with 1-based joint indices (``mass[1]``, ``motor_R[1]``, ``com[2][1]``, ``inertia[3][1,1]``).

``elasticities`` are those of the energy itself, the exact model (Eqs. 1-6, the Coulomb sign
with its 1e-4 rad/s dead band, ``EnergyOptions()``), by autodiff: one reverse pass gives every
parameter. Within the dead band a still joint (test case 1's joint 6) has no Coulomb torque, so
the exact energy is differentiable there; it is piecewise smooth only where a sample's power or
speed changes sign, which a central difference with a relative step of 1e-4 rarely straddles
(docs/model.md, "Sensitivity"). ``elasticities_smoothed`` are those of the smoothed model
(``EnergyOptions().smooth(0.5, 0.05)``, the optimiser's stage-2 model; its softplus adds
1.36 J to test case 2's 89.99 J). Central differences check both: of every parameter in the
full mode, of a sample (one entry of every field, ``fd_sample``) with ``--quick``, which still
gives every parameter group its autodiff elasticity.

At the optimum theta* of ``--profile`` (:func:`jaxenergy.optimizer.optimize`, exact model):
* envelope value: ``dE*/dp = dE/dp (p, theta*)``, the profile held at its optimum (the
  envelope theorem; it holds on the bounds too while the active set stays, since the bounds do
  not depend on p), by autodiff and central differences;
* re-optimised value, for the ``TOP`` largest: ``(E*(p (1 + h)) - E*(p (1 - h))) / (2 h E*)``,
  each E* a full optimisation of the perturbed robot (h = ``REOPT_STEP``, large enough to
  stand above the optimiser's tolerance);
* the saving s = 1 - E*/E0 moves by ``ds/dln p = -(E*/E0) (eps* - eps0)`` [percentage points
  per unit relative change of p, times 100].

The headline (``DIR/results.md``, ``sensitivity.json`` ``headline``): the saving of the optimum
with the rated limits enforced (within the limits or not) and the unconstrained one beside it,
each marked when it lies on a corner of the angle box (:func:`jaxenergy.study.optimum_point`);
the elasticities are those of the unconstrained optimum (the paper's problem). ``--tool FILE``
(or the task file's ``[tool]``) puts a tool on the UR5: its payload is lumped into the last link,
so the last link's entries include it.

Writes ``DIR/sensitivity.json``, ``DIR/sensitivity.csv``, ``DIR/sensitivity.png`` (ranked bar
chart) and ``DIR/results.md``. Usage::

    python experiments/sensitivity.py --task paper-tc1 [--profile poly5] [--quick] [--tool FILE] --out DIR
"""

import dataclasses
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from jaxenergy import study  # noqa: E402

# ---- configuration -------------------------------------------------------------------------
PARAMETERS = ("dh_a", "dh_d", "dh_alpha",                       # Table 1
              "mass", "com", "inertia",                          # Table 2, inertias
              "gear_ratio", "motor_kt", "motor_kb", "motor_R", "motor_Jm", "motor_Tc", "motor_fv",  # Table 3
              "reducer_Tc", "reducer_Jr", "reducer_eta")         # Table 4
FD_STEP = 1e-4          # relative step of the central differences (truncation ~1e-8 relative; 1e-6 leaves rounding 1e-8 absolute)
TOP = 10                # re-optimised for the ten largest envelope elasticities
QUICK_TOP = 2
REOPT_STEP = 1e-2       # relative step of the re-optimised differences
TEMPERATURE, SIGN_EPS = 0.5, 0.05   # smoothing (jaxenergy.optimizer.OptimizerOptions defaults)


def names_and_values(robot, fields):
    """[(name, field, index, value)] of every nonzero entry of ``fields``, 1-based names."""
    import numpy as np

    out = []
    for f in fields:
        x = np.asarray(getattr(robot, f), dtype=float)
        for idx in np.ndindex(x.shape):
            if x[idx] == 0.0:
                continue
            name = f"{f}[{idx[0] + 1}]"
            if len(idx) == 2:
                name += f"[{idx[1] + 1}]"
            elif len(idx) == 3:
                name += f"[{idx[1] + 1},{idx[2] + 1}]"
            out.append((name, f, idx, float(x[idx])))
    return out


def fd_sample(entries):
    """The central-difference sample of ``--quick``: the largest entry of every field."""
    best = {}
    for e in entries:
        if e[1] not in best or abs(e[3]) > abs(best[e[1]][3]):
            best[e[1]] = e
    return [e for e in entries if best[e[1]] is e]


def perturbed(robot, field, idx, factor):
    import numpy as np

    x = np.array(getattr(robot, field), dtype=float)
    x[idx] *= factor
    if field == "inertia" and idx[1] != idx[2]:  # keep the tensor symmetric
        x[(idx[0], idx[2], idx[1])] = x[idx]
    return dataclasses.replace(robot, **{field: x})


def parser():
    p = study.StudyParser(prog="sensitivity.py", description=__doc__.splitlines()[0])
    p.add_argument("--task", required=True, help="a built-in task name or a TOML file")
    p.add_argument("--profile", default="poly5", help="family of the optimum (default poly5)")
    p.add_argument("--quick", action="store_true",
                   help="every parameter by autodiff, central differences on a sample, two re-optimisations")
    p.add_argument("--out", required=True)
    study.add_tool_argument(p)
    return p


def check(args):
    from jaxenergy.taskfile import resolve_tool
    from jaxenergy.tool import is_zero

    args.task_obj = study.check_task(args.task)
    study.check_family(args.profile)
    if args.tool_obj is None:  # the task file's [tool], if any
        tool = resolve_tool(args.task)
        args.tool_obj = None if is_zero(tool) else tool


def main(argv=None):
    return study.run(parser(), argv, lambda args: work(args, argv), check)


def work(args, argv):
    import jax
    import jax.numpy as jnp
    import numpy as np

    from jaxenergy import profiles as prof
    from jaxenergy.electrical import EnergyOptions
    from jaxenergy.limits import LimitOptions
    from jaxenergy.metrics import candidate_energy
    from jaxenergy.optimizer import OptimizerOptions, optimize
    from jaxenergy.results import atomic_write, write_json
    from jaxenergy.robot import ur5
    from jaxenergy.study import progress_bar, write_csv

    t_start = time.perf_counter()
    task = args.task_obj
    kind = args.profile
    robot = study.tool_robot(ur5(), args)
    exact = EnergyOptions()
    smooth = exact.smooth(TEMPERATURE, SIGN_EPS)
    entries = names_and_values(robot, PARAMETERS)
    fd_entries = fd_sample(entries) if args.quick else entries
    opt = OptimizerOptions(candidates=64, candidates_4=64, n_starts=2, steps=10) if args.quick else OptimizerOptions()

    # one compiled energy and one compiled gradient per model serve the nominal and the optimum (family traced)
    def energy(r, family, x, options):
        return candidate_energy(r, task, prof.unified_orientation(task, family, x), options)

    E = jax.jit(energy, static_argnums=3)
    G = jax.jit(jax.grad(energy), static_argnums=3)

    best = optimize(task, kind, robot=robot, options=exact, opt=opt)
    enforced = optimize(task, kind, robot=robot, options=exact, opt=opt, limits=LimitOptions(enforce=True))
    motions = {"nominal": (prof.family_index("constant"),
                           prof.pad_params(task, "constant", prof.nominal_params(task, "constant"))),
               "optimum": (prof.family_index(kind), prof.pad_params(task, kind, best.params))}
    result = {"task": task.name, "profile": kind, "model": {"exact_rest_speed_rad_s": exact.drive.rest_speed,
                                                            "smoothed_temperature_W": TEMPERATURE,
                                                            "smoothed_sign_eps_rad_s": SIGN_EPS},
              "tool": study.tool_record(args), "fd_relative_step": FD_STEP,
              "fd_sample": [e[0] for e in fd_entries]}
    table = {}
    bar = progress_bar(4 * len(fd_entries), "central differences", "parameter")
    for label, (fam, x) in motions.items():
        fam, x = jnp.asarray(fam), jnp.asarray(x)
        row = {}
        for model, options in (("", exact), ("_smoothed", smooth)):
            e = float(E(robot, fam, x, options))
            g = G(robot, fam, x, options)  # one reverse pass: every parameter
            fd = {}
            for name, field, idx, v in fd_entries:
                hi = float(E(perturbed(robot, field, idx, 1 + FD_STEP), fam, x, options))
                lo = float(E(perturbed(robot, field, idx, 1 - FD_STEP), fam, x, options))
                fd[name] = (hi - lo) / (2 * FD_STEP * e)
                bar.update(1)
            row["energy" + model + "_J"] = e
            row["elasticities" + model] = {n: float(np.asarray(getattr(g, f))[i]) * v / e for n, f, i, v in entries}
            row["elasticities" + model + "_fd"] = fd
        table[label] = row
    bar.close()
    nom, opt_t = table["nominal"], table["optimum"]
    ranked = sorted(opt_t["elasticities"], key=lambda n: -abs(opt_t["elasticities"][n]))
    top = ranked[:QUICK_TOP if args.quick else TOP]
    reopt = {}
    bar = progress_bar(2 * len(top), "re-optimisations", "optimisation")
    for name in top:
        _, field, idx, v = next(e for e in entries if e[0] == name)
        hi = optimize(task, kind, robot=perturbed(robot, field, idx, 1 + REOPT_STEP), options=exact, opt=opt).energy
        bar.update(1)
        lo = optimize(task, kind, robot=perturbed(robot, field, idx, 1 - REOPT_STEP), options=exact, opt=opt).energy
        bar.update(1)
        reopt[name] = (hi - lo) / (2 * REOPT_STEP * best.energy)
    bar.close()
    e0, e1 = nom["energy_J"], best.energy
    result["headline"] = study.optimum_point(task, kind, e0, best, enforced)
    saving = {n: -100.0 * (e1 / e0) * (opt_t["elasticities"][n] - nom["elasticities"][n]) for n, *_ in entries}
    result.update(
        energy_J=e0, energy_smoothed_J=nom["energy_smoothed_J"],
        elasticities=nom["elasticities"], elasticities_fd=nom["elasticities_fd"],
        elasticities_smoothed=nom["elasticities_smoothed"], elasticities_smoothed_fd=nom["elasticities_smoothed_fd"],
        optimum={"params": best.params.tolist(), "energy_J": e1, "energy_smoothed_J": opt_t["energy_smoothed_J"],
                 "saving_percent": 100.0 * (1 - e1 / e0),
                 "envelope": opt_t["elasticities"], "envelope_fd": opt_t["elasticities_fd"],
                 "envelope_smoothed": opt_t["elasticities_smoothed"],
                 "envelope_smoothed_fd": opt_t["elasticities_smoothed_fd"],
                 "reoptimised": reopt, "reoptimised_relative_step": REOPT_STEP,
                 "saving_pp_per_relative_change": saving})
    for model in ("", "_smoothed"):
        rel = [abs(t["elasticities" + model][n] - b) / abs(t["elasticities" + model][n])
               for t in (nom, opt_t) for n, b in t["elasticities" + model + "_fd"].items()
               if abs(t["elasticities" + model][n]) > 1e-6]
        result["ad_vs_fd_max_relative" + model] = max(rel) if rel else 0.0
    result["wall_s"] = time.perf_counter() - t_start
    result["command"] = study.command_line("sensitivity.py", argv)
    os.makedirs(args.out, exist_ok=True)
    write_json(os.path.join(args.out, "sensitivity.json"), result)
    cols = ["parameter", "value", "elasticity_nominal", "elasticity_nominal_fd", "elasticity_nominal_smoothed",
            "elasticity_optimum_envelope", "elasticity_optimum_envelope_fd", "elasticity_optimum_envelope_smoothed",
            "elasticity_optimum_reoptimised", "saving_pp_per_relative_change"]
    g10 = lambda d, n: f"{d[n]:.10g}" if n in d else ""  # noqa: E731
    rows = [{"parameter": n, "value": f"{v:.10g}", "elasticity_nominal": g10(nom["elasticities"], n),
             "elasticity_nominal_fd": g10(nom["elasticities_fd"], n),
             "elasticity_nominal_smoothed": g10(nom["elasticities_smoothed"], n),
             "elasticity_optimum_envelope": g10(opt_t["elasticities"], n),
             "elasticity_optimum_envelope_fd": g10(opt_t["elasticities_fd"], n),
             "elasticity_optimum_envelope_smoothed": g10(opt_t["elasticities_smoothed"], n),
             "elasticity_optimum_reoptimised": g10(reopt, n),
             "saving_pp_per_relative_change": f"{saving[n]:.10g}"}
            for n, _, _, v in sorted(entries, key=lambda e: -abs(nom["elasticities"][e[0]]))]
    write_csv(os.path.join(args.out, "sensitivity.csv"), rows, cols)
    plot(rows, os.path.join(args.out, "sensitivity.png"), task.name, kind)
    atomic_write(os.path.join(args.out, "results.md"), study.points_markdown(
        f"Sensitivity: the optimum of {kind} on {task.name}", [(task.name, result["headline"])]))
    h = result["headline"]
    print(f"{len(entries)} parameters, AD vs FD max relative difference {result['ad_vs_fd_max_relative']:.2e} "
          f"(exact), {result['ad_vs_fd_max_relative_smoothed']:.2e} (smoothed), "
          f"{result['wall_s']:.0f} s -> {args.out}/sensitivity.json; saving {h['enforced']['saving_percent']:.2f} % "
          f"with the limits enforced ({h['enforced']['status']}), {h['unconstrained']['saving_percent']:.2f} % "
          "unconstrained")
    return 0


def plot(rows, path, task, kind, n=25):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from jaxenergy.study import save_figure

    rows = rows[:n]
    y = np.arange(len(rows))[::-1]
    fig, ax = plt.subplots(figsize=(7, 0.28 * len(rows) + 1.5))
    ax.barh(y + 0.2, [float(r["elasticity_nominal"]) for r in rows], height=0.4, label="nominal")
    ax.barh(y - 0.2, [float(r["elasticity_optimum_envelope"]) for r in rows], height=0.4,
            label=f"optimum ({kind}, envelope)")
    ax.set_yticks(y)
    ax.set_yticklabels([r["parameter"] for r in rows], fontsize=8)
    ax.axvline(0.0, color="k", lw=0.6)
    ax.set_xlabel("elasticity (dE/dp)(p/E)")
    ax.set_title(f"{task}: the {len(rows)} largest energy elasticities", fontsize=10)
    ax.legend(fontsize=8)
    save_figure(fig, path)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
