"""Sensitivity of the energy to every robot parameter: elasticities by autodiff beside central
finite differences, at the nominal motion and at the optimum (envelope and re-optimised).

The elasticity of a parameter p is ``(dE/dp) (p / E)``: the relative change of the energy per
relative change of p. Parameters: every nonzero entry of the Robot fields of Tables 1-4 and
the inertias (``PARAMETERS`` below; a zero entry has elasticity 0 and no relative step), named
by field with 1-based joint indices (``mass[1]``, ``motor_R[1]``, ``com[2][1]``, ``inertia[3][1,1]``).

The derivatives are of the smoothed energy model (``EnergyOptions().smooth(0.5, 0.05)``, the
optimiser's stage-2 model, jaxenergy/optimizer.py): the exact model's Coulomb sign jumps where a
joint stands still (test case 1's joint 6), so its energy is not differentiable in the DH
lengths there and a central difference across the jump means nothing. The full mode also
gives the exact model's autodiff elasticities (``elasticities_exact_ad``) beside them.

At the optimum theta* of ``--profile`` (:func:`jaxenergy.optimizer.optimize`, exact model):
* envelope value: ``dE*/dp = dE/dp (p, theta*)``, the profile held at its optimum (the
  envelope theorem; it holds on the bounds too while the active set stays, since the bounds do
  not depend on p), by autodiff and central differences;
* re-optimised value, for the ``TOP`` largest: ``(E*(p (1 + h)) - E*(p (1 - h))) / (2 h E*)``,
  each E* a full optimisation of the perturbed robot (h = ``REOPT_STEP``, large enough to
  stand above the optimiser's tolerance);
* the saving s = 1 - E*/E0 moves by ``ds/dln p = -(E*/E0) (eps* - eps0)`` [percentage points
  per unit relative change of p, times 100].

Writes ``DIR/sensitivity.json``, ``DIR/sensitivity.csv`` and ``DIR/sensitivity.png`` (ranked
bar chart). Usage::

    python experiments/sensitivity.py --task paper-tc1 [--profile poly5] [--quick] --out DIR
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
QUICK_PARAMETERS = ("mass", "motor_R", "gear_ratio", "inertia")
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
    p.add_argument("--quick", action="store_true", help="a subset of the parameters, two re-optimisations")
    p.add_argument("--out", required=True)
    return p


def check(args):
    args.task_obj = study.check_task(args.task)
    study.check_family(args.profile)


def main(argv=None):
    return study.run(parser(), argv, lambda args: work(args, argv), check)


def work(args, argv):
    import jax
    import jax.numpy as jnp
    import numpy as np

    from jaxenergy import profiles as prof
    from jaxenergy.electrical import EnergyOptions
    from jaxenergy.metrics import candidate_energy
    from jaxenergy.optimizer import OptimizerOptions, optimize
    from jaxenergy.results import write_json
    from jaxenergy.robot import ur5
    from jaxenergy.study import progress_bar, write_csv

    t_start = time.perf_counter()
    task = args.task_obj
    kind = args.profile
    robot = ur5()
    exact = EnergyOptions()
    smooth = exact.smooth(TEMPERATURE, SIGN_EPS)
    fields = QUICK_PARAMETERS if args.quick else PARAMETERS
    entries = names_and_values(robot, fields)
    opt = OptimizerOptions(candidates=64, candidates_4=64, n_starts=2, steps=10) if args.quick else OptimizerOptions()

    # one compiled energy and one compiled gradient serve the nominal and the optimum (family traced)
    def energy(r, family, x, options):
        return candidate_energy(r, task, prof.unified_orientation(task, family, x), options)

    E = jax.jit(energy, static_argnums=3)
    G = jax.jit(jax.grad(energy), static_argnums=3)

    best = optimize(task, kind, robot=robot, options=exact, opt=opt)
    motions = {"nominal": (prof.family_index("constant"),
                           prof.pad_params(task, "constant", prof.nominal_params(task, "constant"))),
               "optimum": (prof.family_index(kind), prof.pad_params(task, kind, best.params))}
    result = {"task": task.name, "profile": kind, "model": {"temperature_W": TEMPERATURE, "sign_eps_rad_s": SIGN_EPS},
              "fd_relative_step": FD_STEP}
    table = {}
    bar = progress_bar(2 * len(entries), "central differences", "parameter")
    for label, (fam, x) in motions.items():
        fam, x = jnp.asarray(fam), jnp.asarray(x)
        e_s = float(E(robot, fam, x, smooth))
        e_x = float(E(robot, fam, x, exact))
        g = G(robot, fam, x, smooth)
        ad, fd = {}, {}
        for name, field, idx, v in entries:
            ad[name] = float(np.asarray(getattr(g, field))[idx]) * v / e_s
            hi = float(E(perturbed(robot, field, idx, 1 + FD_STEP), fam, x, smooth))
            lo = float(E(perturbed(robot, field, idx, 1 - FD_STEP), fam, x, smooth))
            fd[name] = (hi - lo) / (2 * FD_STEP * e_s)
            bar.update(1)
        table[label] = {"energy_J": e_x, "energy_smooth_J": e_s, "elasticities": ad, "elasticities_fd": fd}
        if not args.quick:
            gx = jax.grad(energy)(robot, fam, x, exact)
            table[label]["elasticities_exact_ad"] = {n: float(np.asarray(getattr(gx, f))[i]) * v / e_x
                                                     for n, f, i, v in entries}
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
    saving = {n: -100.0 * (e1 / e0) * (opt_t["elasticities"][n] - nom["elasticities"][n]) for n, *_ in entries}
    result.update(
        energy_J=e0, elasticities=nom["elasticities"], elasticities_fd=nom["elasticities_fd"],
        optimum={"params": best.params.tolist(), "energy_J": e1, "energy_smooth_J": opt_t["energy_smooth_J"],
                 "saving_percent": 100.0 * (1 - e1 / e0),
                 "envelope": opt_t["elasticities"], "envelope_fd": opt_t["elasticities_fd"],
                 "reoptimised": reopt, "reoptimised_relative_step": REOPT_STEP,
                 "saving_pp_per_relative_change": saving},
        energy_smooth_J=nom["energy_smooth_J"])
    if not args.quick:
        result["elasticities_exact_ad"] = nom["elasticities_exact_ad"]
        result["optimum"]["envelope_exact_ad"] = opt_t["elasticities_exact_ad"]
    rel = [abs(a - b) / max(abs(a), 1e-300) for t in (nom, opt_t) for a, b in
           zip(t["elasticities"].values(), t["elasticities_fd"].values()) if abs(a) > 1e-6]
    result["ad_vs_fd_max_relative"] = max(rel) if rel else 0.0
    result["wall_s"] = time.perf_counter() - t_start
    result["command"] = study.command_line("sensitivity.py", argv)
    os.makedirs(args.out, exist_ok=True)
    write_json(os.path.join(args.out, "sensitivity.json"), result)
    cols = ["parameter", "value", "elasticity_nominal", "elasticity_nominal_fd", "elasticity_optimum_envelope",
            "elasticity_optimum_envelope_fd", "elasticity_optimum_reoptimised", "saving_pp_per_relative_change"]
    rows = [{"parameter": n, "value": f"{v:.10g}", "elasticity_nominal": f"{nom['elasticities'][n]:.10g}",
             "elasticity_nominal_fd": f"{nom['elasticities_fd'][n]:.10g}",
             "elasticity_optimum_envelope": f"{opt_t['elasticities'][n]:.10g}",
             "elasticity_optimum_envelope_fd": f"{opt_t['elasticities_fd'][n]:.10g}",
             "elasticity_optimum_reoptimised": f"{reopt[n]:.10g}" if n in reopt else "",
             "saving_pp_per_relative_change": f"{saving[n]:.10g}"}
            for n, _, _, v in sorted(entries, key=lambda e: -abs(nom["elasticities"][e[0]]))]
    write_csv(os.path.join(args.out, "sensitivity.csv"), rows, cols)
    plot(rows, os.path.join(args.out, "sensitivity.png"), task.name, kind)
    print(f"{len(entries)} parameters, AD vs FD max relative difference {result['ad_vs_fd_max_relative']:.2e}, "
          f"{result['wall_s']:.0f} s -> {args.out}/sensitivity.json")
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
