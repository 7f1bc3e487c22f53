"""Beyond the paper's five families: free-form profiles within the limits, drive variants.

For each test case and drive variant: the nominal motion; the best of the paper's five
families; free-form clamped cubic B-splines of pitch and yaw (``bspline<M>``, M control
points per angle, rest to rest) warm-started from that optimum (least-squares fit,
:func:`jaxenergy.profiles.fit_params`) and refined by the optimiser's projected descent with
autodiff gradients; and the largest free-form family once more without the speed limit (to
show why the limits matter). Every headline optimum is constrained by the limits as a penalty
(:class:`jaxenergy.limits.LimitOptions` ``enforce=True``): joint speed within
``max(qd_max, the nominal motion's peak on that joint)`` (:func:`jaxenergy.limits.speed_caps`),
peak joint torque, RMS motor torque, joint range. Beside every row, ``unconstrained``: the same
chain of optima (the paper's best, then each ``bspline<M>``) by the same optimiser with the
limits off, reported against the same caps (as the real-job rows). Each row is re-simulated in
MuJoCo (:func:`jaxenergy.verify.verify_rows`, the ``reproduce --verify`` thresholds).

    python experiments/beyond.py [--quick] --out DIR

writes ``DIR/beyond.json`` (``{"rows": [...], "settings": ..., "timing": ...}``), one row per
optimum with its fields, and figures ``DIR/beyond_savings.png``,
``DIR/beyond_profiles.png``, ``DIR/beyond_speeds.png``. A row of the paper's drive model is
reproduced by ``jaxenergy evaluate TEST_CASE --profile PROFILE --params=P1,P2,...``.
Every row of ``beyond.json`` has ``time_law = "fixed"`` (the paper's trapezoid).

    python experiments/beyond.py --real-jobs [--quick] --out DIR

adds the rows of the built-in real-job tasks instead (``weld-seam``, ``paint-arc``; per_motor;
``--quick``: paint-arc, UR5, poly5 and bspline4): on the UR5 and the UR10e, the best of the
paper's families and ``bspline16`` warm-started from it, each optimised with the rated limits
enforced (the headline, feasible or not named per row) and without (the unconstrained optimum
beside it), in ``DIR/beyond_real_jobs.json`` and ``DIR/beyond_real_jobs.md``.
``--reverify FILE`` re-simulates such a file's rows in MuJoCo and rewrites it (the optima kept).

    python experiments/beyond.py --time-law [--quick] [--warm FILE] [--warm-law FILE] --out DIR

runs the time-law co-design instead (an option reported apart from the paper's
setting) and writes ``DIR/beyond_timelaw.json`` and ``DIR/beyond_timelaw.md`` (and sets its
section of ``DIR/beyond.md`` if that exists): for each test case and drive variant
(``--quick``: paper-tc1, per_motor, a few steps), the fixed-law free-form optimum of ``FILE``
(default experiments/results/beyond.json, the largest M) re-evaluated (``time_law = "fixed"``),
the same straight path in the same time with the speed law optimised alone at the nominal
orientation, and jointly with the orientation (``time_law = "optimised"``): the progress s(t)
a monotone rest-to-rest cubic B-spline (:mod:`jaxenergy.timelaw`) whose raw parameters
``time_law_params`` the row carries; the one optimiser (:func:`jaxenergy.optimizer.optimize`
with :class:`jaxenergy.optimizer.TimeLawOptions`) on the smoothed energy + the limit penalty
over the task's own grid. ``--warm-law FILE``: an earlier beyond_timelaw.json whose optima
warm-start the law and the co-design (and are finalists: a continuation). A time-law row is
reproduced by ``jaxenergy.metrics.evaluate(robot, task, profiles.orientation(task, profile,
params), law_fn=timelaw.progress_fn(task.duration, time_law_params))`` (not by the CLI).
"""

import dataclasses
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

from jaxenergy import grid  # noqa: E402
from jaxenergy import limits as lim  # noqa: E402
from jaxenergy import profiles as prof  # noqa: E402
from jaxenergy import timelaw  # noqa: E402
from jaxenergy.metrics import evaluate  # noqa: E402
from jaxenergy.pipeline import series as pipeline_series  # noqa: E402
from jaxenergy.api import evaluate as evaluate_profile  # noqa: E402
from jaxenergy import study as runner  # noqa: E402
from jaxenergy.electrical import EnergyOptions  # noqa: E402
from jaxenergy.drive import DriveOptions  # noqa: E402
from jaxenergy.errors import JaxEnergyError  # noqa: E402
from jaxenergy.optimizer import OptimizerOptions, TimeLawOptions, evaluator, optimize, optimize_many  # noqa: E402
from jaxenergy.results import active_constraints, atomic_write, dumps_json, limits_report_dict  # noqa: E402
from jaxenergy.robot import ur5  # noqa: E402
from jaxenergy.taskfile import resolve_task  # noqa: E402
from jaxenergy.verify import SUMMARY_KEYS, verify_rows  # noqa: E402

# ----------------------------------------------------------------------------- configuration

CASES = ("paper-tc1", "paper-tc2")
PAPER_FAMILIES = ("constant", "linear", "trapezoidal", "poly3", "poly5")
CONTROL_POINTS = (4, 8, 16)          # free-form families bspline<M>
DRIVES = {                           # drive variants (jaxenergy.electrical.EnergyOptions)
    "per_motor": EnergyOptions(),                                   # the paper: no regeneration
    "regeneration": EnergyOptions(mode="regeneration"),             # lossless return to the supply
    "regeneration_eta0.7": EnergyOptions(mode="regeneration", return_efficiency=0.7),
    "bus": EnergyOptions(mode="bus"),                               # shared DC bus, no return
}
LIMITS = lim.LimitOptions(enforce=True)      # penalty weight 1e4 J, margin 2 %
NO_SPEED_LIMIT = 1e3                         # [rad/s]: the speed cap of the "limits off" row
PAPER_OPT = OptimizerOptions()               # the reproduction's settings
FREE_OPT = OptimizerOptions(candidates_4=256, steps=300, gradient="autodiff", window=20, rtol=1e-6)
BACKEND = "mujoco"                           # verification: C MuJoCo, float64

QUICK = dict(CASES=("paper-tc1",), PAPER_FAMILIES=("poly5",), CONTROL_POINTS=(4,),
             DRIVES={"per_motor": EnergyOptions()},
             PAPER_OPT=OptimizerOptions(candidates_4=64, steps=20),
             FREE_OPT=OptimizerOptions(candidates_4=128, n_starts=2, steps=30, gradient="fd"))


# ----------------------------------------------------------------------------- study


def nominal(task, options, robot=None):
    """Nominal energy [J] and per-joint peak speeds [rad/s] of the task under a drive model."""
    rec = evaluate_profile(task, "none", [], robot=robot, energy=options, limits=True)
    return float(rec.energy), limits_report_dict(rec.limits)["joint_speed"]["per_joint_peak"]


def row(case, family, result, e0, caps, drive, options):
    rep = result.limits
    return {
        "test_case": case, "family": family, "profile": result.profile,
        "params": [float(x) for x in result.params],
        "control_points": prof.control_points(result.profile), "drive_mode": drive,
        "time_law": "fixed", "energy_J": float(result.energy),
        "saving_percent": 100.0 * (e0 - float(result.energy)) / e0,
        "per_joint_peak_speed_rad_s": rep["joint_speed"]["per_joint_peak"],
        "speed_cap_rad_s": [float(c) for c in caps],
        "feasible": bool(rep["all_ok"]),
        "verified": None,
        # beyond the fields: what the optimiser ran into
        "active_constraints": list(result.active_constraints),
        "infeasible_reason": result.infeasible_reason,
        "_options": options,
    }


def best_of(results):
    """The lowest-energy feasible result (the lowest-energy one if none is feasible)."""
    return min((r for r in results if r.feasible), key=lambda r: r.energy, default=None) \
        or min(results, key=lambda r: r.energy)


def unconstrained_entry(task, result, e0):
    """The unconstrained optimum beside a row (``row["unconstrained"]``): profile, params, energy,
    saving against ``e0``, feasible against the same caps, why not, its status and whether it lies
    on a corner of the angle box (:func:`jaxenergy.study.optimum_status`, :func:`jaxenergy.study.on_corner`)."""
    return {"profile": result.profile, "params": [float(x) for x in result.params],
            "energy_J": float(result.energy), "saving_percent": 100.0 * (e0 - float(result.energy)) / e0,
            "feasible": bool(result.feasible), "infeasible_reason": result.infeasible_reason,
            "status": runner.optimum_status(result), "corner": runner.on_corner(task, result.profile, result.params)}


def chain(task, capped, options, cfg, limits):
    """The best of the paper's families and ``bspline<M>`` for each M of the configuration, each
    warm-started from the fit of the paper's best (and of the previous M's optimum), all under
    ``limits``: (the paper's best, [the free-form optima])."""
    best = best_of(optimize_many([(task, k, "energy") for k in cfg["PAPER_FAMILIES"]], capped, options,
                                 cfg["PAPER_OPT"], limits=limits))
    target = prof.orientation(task, best.profile, best.params)
    free = []
    for m in cfg["CONTROL_POINTS"]:
        kind = prof.bspline_name(m)
        x0 = prof.fit_params(task, kind, target)[None]
        if free:  # also the previous free-form optimum, refitted
            prev = free[-1]
            x0 = np.vstack([x0, prof.fit_params(task, kind, prof.orientation(task, prev.profile, prev.params))])
        free.append(optimize(task, kind, robot=capped, options=options, opt=cfg["FREE_OPT"], limits=limits, x0=x0))
    return best, free


def study(cfg, progress=print):
    """The main rows: per drive and case, the paper's best and the free-form optima with the
    limits enforced (the headline), the largest free-form family without the speed limit, and
    beside every row the unconstrained optimum of the same chain (:func:`chain`, limits off)."""
    robot = ur5()
    rows, timing = [], {}
    for drive, options in cfg["DRIVES"].items():
        for case in cfg["CASES"]:
            t0 = time.perf_counter()
            task = resolve_task(case)
            e0, peak0 = nominal(task, options)
            caps = lim.speed_caps(robot, peak0)
            capped = lim.with_speed_caps(robot, caps)
            best, free = chain(task, capped, options, cfg, LIMITS)
            mine = [row(case, "paper", best, e0, caps, drive, options)]
            mine += [row(case, "free-form", r, e0, caps, drive, options) for r in free]
            target = prof.orientation(task, best.profile, best.params)
            # the largest free-form family without the speed limit (torque and range limits kept)
            fast = lim.with_speed_caps(robot, np.full(robot.n_joints, NO_SPEED_LIMIT))
            kind = free[-1].profile
            r = optimize(task, kind, robot=fast, options=options, opt=cfg["FREE_OPT"], limits=LIMITS,
                         x0=np.vstack([free[-1].params, prof.fit_params(task, kind, target)]))
            # reported against the speed caps (the evaluator's report of the capped robot)
            fig, series = evaluator(capped, task, options, cfg["FREE_OPT"], LIMITS, prof.group_of(kind)).exact_series(
                np.array([prof.family_index(kind)]), prof.pad_params(task, kind, r.params)[None])
            t_grid, _ = grid.uniform(float(task.duration), task.samples)
            summ = lim.take(lim.limit_summary_batch(capped, t_grid, series), 0)
            rep = limits_report_dict(summ)
            r = r._replace(limits=rep, feasible=bool(rep["all_ok"]), active_constraints=tuple(active_constraints(rep)),
                           infeasible_reason="" if rep["all_ok"] else "speed limit off in the optimisation")
            mine.append(row(case, "free-form, no speed limit", r, e0, caps, drive, options))
            # beside every row: the same chain with the limits off (reported against the same caps)
            u_best, u_free = chain(task, capped, options, cfg, lim.LimitOptions())
            for x, u in zip(mine, [u_best] + u_free + u_free[-1:]):
                x.update(nominal_energy_J=e0, corner=runner.on_corner(task, x["profile"], x["params"]),
                         unconstrained=unconstrained_entry(task, u, e0))
            rows += mine
            timing[f"{case} {drive}"] = round(time.perf_counter() - t0, 2)
            progress(f"{case} {drive}: nominal {e0:.2f} J; " + "; ".join(
                f"{x['profile']} {x['saving_percent']:.2f} % {'ok' if x['feasible'] else 'INFEASIBLE'} "
                f"(unconstrained {x['unconstrained']['saving_percent']:.2f} %) E={x['energy_J']!r}" for x in mine))
    return rows, timing


def verify(rows, progress=print):
    """Every row re-simulated (C MuJoCo, float64, the default thresholds), per drive model and
    arm (a row's ``robot``; none: the UR5)."""
    from jaxenergy.robots import get_robot

    t0 = time.perf_counter()
    for drive, name in dict.fromkeys((r["drive_mode"], r.get("robot")) for r in rows):
        group = [r for r in rows if r["drive_mode"] == drive and r.get("robot") == name]
        reports = verify_rows([{"task": r["test_case"], "profile": r["profile"], "params": r["params"]}
                               for r in group], None if name is None else get_robot(name), backend=BACKEND,
                              options=group[0]["_options"], claims=False)
        for r, rep in zip(group, reports):
            r["verified"] = bool(rep["ok"])
            r["verification"] = {k: rep[k] for k in SUMMARY_KEYS + ("failed",) if k in rep}
    progress(f"verified {sum(r['verified'] for r in rows)}/{len(rows)} rows ({time.perf_counter() - t0:.1f} s)")
    return time.perf_counter() - t0


# ----------------------------------------------------------------------------- real jobs

REAL_JOBS = dict(CASES=("weld-seam", "paint-arc"), ROBOTS=("ur5", "ur10e"), DRIVES={"per_motor": EnergyOptions()},
                 PAPER_FAMILIES=PAPER_FAMILIES, CONTROL_POINTS=16, PAPER_OPT=PAPER_OPT,
                 FREE_OPT=dataclasses.replace(FREE_OPT, gradient="auto"))
REAL_JOBS_QUICK = dict(CASES=("paint-arc",), ROBOTS=("ur5",), PAPER_FAMILIES=("poly5",), CONTROL_POINTS=4,
                       PAPER_OPT=QUICK["PAPER_OPT"], FREE_OPT=QUICK["FREE_OPT"])


def real_jobs_study(cfg, progress=print):
    """The built-in real-job tasks on each arm: the paper's best family and ``bspline<M>`` (warm-
    started from it), each optimised with the rated limits enforced (the headline; feasible or
    not named per row) and without (the unconstrained optimum beside it, limits reported)."""
    from jaxenergy.robots import get_robot

    rows, timing = [], {}
    for robot_name in cfg["ROBOTS"]:
        base = get_robot(robot_name)
        for drive, options in cfg["DRIVES"].items():
            for case in cfg["CASES"]:
                t0 = time.perf_counter()
                task = resolve_task(case)
                e0, peak0 = nominal(task, options, base)
                caps = lim.speed_caps(base, peak0)
                capped = lim.with_speed_caps(base, caps)
                kind = prof.register_bspline(cfg["CONTROL_POINTS"])
                out = {}
                for mode, limits in (("enforced", LIMITS), ("unconstrained", lim.LimitOptions())):
                    paper = best_of(optimize_many([(task, k, "energy") for k in cfg["PAPER_FAMILIES"]], capped,
                                                  options, cfg["PAPER_OPT"], limits=limits))
                    x0 = prof.fit_params(task, kind, prof.orientation(task, paper.profile, paper.params))[None]
                    free = optimize(task, kind, robot=capped, options=options, opt=cfg["FREE_OPT"], limits=limits,
                                    x0=x0)
                    out[mode] = (paper, free)
                for j, family in enumerate(("paper", "free-form")):
                    r = row(case, family, out["enforced"][j], e0, caps, drive, options)
                    u = out["unconstrained"][j]
                    r.update(robot=robot_name, nominal_energy_J=e0, limits="enforced",
                             unconstrained=unconstrained_entry(task, u, e0))
                    rows.append(r)
                timing[f"{case} {robot_name} {drive}"] = round(time.perf_counter() - t0, 2)
                progress(f"{case} {robot_name} {drive}: nominal {e0:.2f} J; " + "; ".join(
                    f"{x['profile']} {x['saving_percent']:.2f} % {'ok' if x['feasible'] else 'INFEASIBLE'} "
                    f"(unconstrained {x['unconstrained']['saving_percent']:.2f} %)"
                    for x in rows[-2:]))
    return rows, timing


def real_jobs_markdown(rows, settings, timing) -> str:
    lines = ["# Beyond the paper's families on the real jobs", "",
             f"Command: `{settings['command']}`; load average at the end {settings['load_average']}; total "
             f"{timing['total_s']} s. Headline: the saving with the rated limits enforced (`LimitOptions(enforce=True)`, "
             "speed cap per joint max(the arm's rating, the nominal motion's peak)), feasible or not named per row; "
             "beside it the unconstrained optimum of the same family (limits reported only). Saving against the "
             "nominal orientation on the same arm. Every enforced row re-simulated in MuJoCo "
             f"({settings['verification_backend']}, the `reproduce --verify` thresholds"
             + (f"; re-simulated by `{settings['reverify_command']}`" if settings.get("reverify_command") else "")
             + ").", "",
             "| task | robot | family | profile | nominal [J] | enforced [J] | saving, limits enforced [%] | feasible "
             "| unconstrained: profile | [J] | saving [%] | feasible | verified |",
             "|---|---|---|---|---:|---:|---:|---|---|---:|---:|---|---|"]
    for r in rows:
        u = r["unconstrained"]
        lines.append(f"| {r['test_case']} | {r['robot']} | {r['family']} | {r['profile']} | {r['nominal_energy_J']:.3f} "
                     f"| {r['energy_J']:.3f} | **{r['saving_percent']:.2f}** | {'yes' if r['feasible'] else '**no**'} "
                     f"| {u['profile']} | {u['energy_J']:.3f} | {u['saving_percent']:.2f} "
                     f"| {'yes' if u['feasible'] else 'no'} | {'yes' if r['verified'] else '**no**'} |")
    return "\n".join(lines) + "\n"


def main_reverify(args, argv):
    """The rows of a real-jobs results file re-simulated in MuJoCo (the optima unchanged), the file
    and its .md rewritten in place: after a change to the verification alone."""
    path = args.reverify
    with open(path) as f:
        data = json.load(f)
    rows, settings, timing = data["rows"], data["settings"], data["timing"]
    for r in rows:
        d = dict(settings["drives"][r["drive_mode"]])
        r["_options"] = EnergyOptions(**{**d, "drive": DriveOptions(**d["drive"])})
    timing["verify_s"] = round(verify(rows), 2)
    for r in rows:
        del r["_options"]
    settings["reverify_command"] = "python experiments/beyond.py " + " ".join(sys.argv[1:] if argv is None else argv)
    atomic_write(path, dumps_json({"rows": rows, "settings": settings, "timing": timing}))
    atomic_write(os.path.splitext(path)[0] + ".md", real_jobs_markdown(rows, settings, timing))
    print(f"{sum(r['verified'] for r in rows)}/{len(rows)} rows verified -> {path}")
    return rows


def main_real_jobs(args, argv):
    cfg = dict(REAL_JOBS)
    if args.quick:
        cfg.update(REAL_JOBS_QUICK)
    if args.robots:
        cfg["ROBOTS"] = tuple(args.robots.split(","))
    name = "beyond_real_jobs" + ("" if not args.robots else "_" + "_".join(cfg["ROBOTS"]))
    t0 = time.perf_counter()
    rows, timing = real_jobs_study(cfg)
    timing["verify_s"] = round(verify(rows), 2)
    timing["total_s"] = round(time.perf_counter() - t0, 2)
    settings = {"command": "python experiments/beyond.py " + " ".join(sys.argv[1:] if argv is None else argv),
                "quick": args.quick, "cases": list(cfg["CASES"]), "robots": list(cfg["ROBOTS"]),
                "paper_families": list(cfg["PAPER_FAMILIES"]), "control_points": cfg["CONTROL_POINTS"],
                "drives": {k: dataclasses.asdict(v) for k, v in cfg["DRIVES"].items()},
                "limits": dataclasses.asdict(LIMITS), "paper_optimizer": cfg["PAPER_OPT"].to_dict(),
                "free_optimizer": cfg["FREE_OPT"].to_dict(), "verification_backend": BACKEND,
                "load_average": list(os.getloadavg())}
    for r in rows:
        del r["_options"]
    atomic_write(os.path.join(args.out, name + ".json"),
                 dumps_json({"rows": rows, "settings": settings, "timing": timing}))
    atomic_write(os.path.join(args.out, name + ".md"), real_jobs_markdown(rows, settings, timing))
    print(f"{len(rows)} real-job rows, {timing['total_s']:.1f} s -> {os.path.join(args.out, name + '.json')}")
    return rows


# ----------------------------------------------------------------------------- time-law co-design

TIME_LAW = dict(CASES=CASES, DRIVES=tuple(DRIVES), CTRL=16, STEPS=40, LR_PARAMS=2e-3, LR_LAW=5e-3, FINAL_LR=2e-4,
                CANDIDATES=8)
TIME_LAW_QUICK = dict(CASES=("paper-tc1",), DRIVES=("per_motor",), CTRL=6, STEPS=4, LR_PARAMS=0.01, LR_LAW=0.03,
                      FINAL_LR=0.003, CANDIDATES=4)
WARM_FILE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "results", "beyond.json")


def timelaw_options(cfg, task):
    """The one optimiser's settings of the time-law study on ``task``: its own grid as the
    screening grid (stage 2 on every sample), one start, the stage-2 gradient by the one rule."""
    return OptimizerOptions(candidates_4=cfg["CANDIDATES"], n_starts=1, steps=cfg["STEPS"],
                            learning_rate=cfg["LR_PARAMS"], final_learning_rate=cfg["FINAL_LR"],
                            screen_samples=task.samples, chunk=2)


def timelaw_report(robot, task, kind, p, options):
    """Exact energy [J] (:func:`jaxenergy.metrics.evaluate`) and the limits report of one motion
    on the task's own (trapezoidal) speed law."""
    rpy = prof.orientation(task, kind, jnp.asarray(p))
    energy = float(jax.jit(lambda: evaluate(robot, task, rpy, options).energy)())
    t, _, s = jax.jit(lambda: pipeline_series(robot, task, rpy, options))()
    return energy, limits_report_dict(lim.limit_summary(robot, t, s, LIMITS.singularity_threshold))


def codesign(robot, task, kind, x0, options, cfg, free_orientation=True, law0=None):
    """The one optimiser (:func:`jaxenergy.optimizer.optimize`) with the time law as its option:
    the orientation warm-started at ``x0`` (K, n_params) (held at ``x0[0]`` when
    ``free_orientation`` is False), the law at ``law0`` (None: the task's trapezoid)."""
    law = TimeLawOptions(control_points=cfg["CTRL"], learning_rate=cfg["LR_LAW"], free_orientation=free_orientation,
                         x0=None if law0 is None else tuple(law0))
    return optimize(task, kind, robot=robot, options=options, opt=timelaw_options(cfg, task), limits=LIMITS,
                    x0=np.atleast_2d(x0), time_law=law)


def timelaw_row(case, family, kind, p, w, e0, caps, drive, report, energy, fixed_energy=None):
    r = {
        "test_case": case, "family": family, "profile": kind, "params": [float(x) for x in p],
        "control_points": prof.control_points(kind), "drive_mode": drive,
        "time_law": "fixed" if w is None else "optimised",
        "time_law_params": None if w is None else [float(x) for x in w],
        "time_law_control_points": None if w is None else timelaw.n_ctrl_of(w),
        "energy_J": energy, "saving_percent": 100.0 * (e0 - energy) / e0,
        "per_joint_peak_speed_rad_s": report["joint_speed"]["per_joint_peak"],
        "speed_cap_rad_s": [float(c) for c in caps],
        "feasible": bool(report["all_ok"]), "verified": None,
        "active_constraints": active_constraints(report),
        "nominal_energy_J": e0,
    }
    if fixed_energy is not None:
        r["saving_vs_fixed_law_percent"] = 100.0 * (fixed_energy - energy) / fixed_energy
    return r


def _earlier(rows, case, drive, family):
    """The row of an earlier time-law file for (case, drive, family), or None."""
    return next((r for r in rows or () if r["test_case"] == case and r["drive_mode"] == drive
                 and r["family"] == family and r["time_law"] == "optimised"), None)


def timelaw_study(cfg, warm_rows, progress=print, law_rows=None):
    """The time-law rows; ``law_rows``: an earlier beyond_timelaw.json's rows, whose optima
    warm-start (and are finalists of) the law and the co-design (a continuation)."""
    robot = ur5()
    rows, timing, histories = [], {}, {}
    for drive in cfg["DRIVES"]:
        options = DRIVES[drive]
        for case in cfg["CASES"]:
            t0 = time.perf_counter()
            task = resolve_task(case)
            e0, peak0 = nominal(task, options)
            caps = lim.speed_caps(robot, peak0)
            capped = lim.with_speed_caps(robot, caps)
            warm = max((r for r in warm_rows if r["test_case"] == case and r["drive_mode"] == drive
                        and r["family"] == "free-form" and r["feasible"] and r.get("time_law", "fixed") == "fixed"),
                       key=lambda r: (r["control_points"], -r["energy_J"]))
            kind = warm["profile"]
            prof.register_bspline(prof.control_points(kind))
            p_fixed = np.asarray(warm["params"])
            e_fixed, rep = timelaw_report(capped, task, kind, p_fixed, options)
            rows.append(timelaw_row(case, "free-form", kind, p_fixed, None, e0, caps, drive, rep, e_fixed))
            # the speed law alone, at the nominal orientation (the law's own share)
            p_nom = np.asarray(prof.nominal_params(task, kind))
            prev = _earlier(law_rows, case, drive, "nominal orientation, time law")
            r = codesign(capped, task, kind, p_nom, options, cfg, free_orientation=False,
                         law0=None if prev is None else prev["time_law_params"])
            rows.append(timelaw_row(case, "nominal orientation, time law", kind, r.params, r.time_law_params, e0,
                                    caps, drive, r.limits, r.energy))
            histories[f"{case} {drive} time law only"] = r.history["descent"][:, 0]
            # jointly with the orientation, from the fixed-law optimum (or the earlier co-design)
            prev = _earlier(law_rows, case, drive, "free-form + time law")
            r = codesign(capped, task, kind, p_fixed if prev is None else prev["params"], options, cfg,
                         law0=None if prev is None else prev["time_law_params"])
            rows.append(timelaw_row(case, "free-form + time law", kind, r.params, r.time_law_params, e0, caps, drive,
                                    r.limits, r.energy, fixed_energy=e_fixed))
            histories[f"{case} {drive} co-design"] = r.history["descent"][:, 0]
            timing[f"{case} {drive}"] = round(time.perf_counter() - t0, 2)
            progress(f"{case} {drive}: nominal {e0:.2f} J; " + "; ".join(
                f"{x['family']} ({x['time_law']}) {x['saving_percent']:.2f} % "
                f"{'ok' if x['feasible'] else 'INFEASIBLE'}" for x in rows
                if x["test_case"] == case and x["drive_mode"] == drive))
    return rows, timing, histories


def timelaw_verify(rows, progress=print):
    """Every time-law row re-simulated in MuJoCo along its own speed law (the default thresholds)."""
    t0 = time.perf_counter()
    for drive in dict.fromkeys(r["drive_mode"] for r in rows):
        for law in ("fixed", "optimised"):
            group = [r for r in rows if r["drive_mode"] == drive and r["time_law"] == law]
            if not group:
                continue
            laws = None if law == "fixed" else [r["time_law_params"] for r in group]
            reports = verify_rows([{"task": r["test_case"], "profile": r["profile"], "params": r["params"]}
                                   for r in group], backend=BACKEND, options=DRIVES[drive], claims=False,
                                  law_params=laws)
            for r, rep in zip(group, reports):
                r["verified"] = bool(rep["ok"])
                r["verification"] = {k: rep[k] for k in SUMMARY_KEYS + ("failed",) if k in rep}
    progress(f"verified {sum(r['verified'] for r in rows)}/{len(rows)} rows ({time.perf_counter() - t0:.1f} s)")
    return time.perf_counter() - t0


def timelaw_figure(rows, out):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cases = list(dict.fromkeys(r["test_case"] for r in rows))
    fig, axes = plt.subplots(1, len(cases), figsize=(6 * len(cases), 3.5), squeeze=False)
    for ax, case in zip(axes[0], cases):
        task = resolve_task(case)
        t = np.linspace(0.0, float(task.duration), 301)
        trap = jax.vmap(jax.grad(timelaw.trapezoid_fn(task)))(jnp.asarray(t))
        ax.plot(t, np.asarray(trap), "k--", label="trapezoid (paper)")
        for r in rows:
            if r["test_case"] == case and r["time_law"] == "optimised":
                v = jax.vmap(jax.grad(timelaw.progress_fn(task.duration, jnp.asarray(r["time_law_params"]))))(
                    jnp.asarray(t))
                ax.plot(t, np.asarray(v), label=f"{r['drive_mode']}: {r['family']}",
                        ls="-" if r["family"].startswith("free") else ":")
        ax.set_xlabel("t [s]")
        ax.set_ylabel("ds/dt [1/s]")
        ax.set_title(f"{case}: path speed law")
        ax.legend(fontsize=7)
    fig.tight_layout()
    path = os.path.join(out, "beyond_timelaw.png")
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return [path]


def timelaw_markdown(rows, settings, timing) -> str:
    lines = ["## Time-law co-design (apart from the paper's setting)", "",
             f"Command: `{settings['command']}`; total {timing['total_s']} s. The same straight path in the same "
             "total time; `fixed`: the paper's trapezoidal speed law; `optimised`: the progress s(t) a monotone "
             f"rest-to-rest cubic B-spline with {settings['time_law_control_points']} control points "
             "(jaxenergy/timelaw.py), optimised jointly with the orientation (or alone) by the one optimiser "
             "(`optimize(..., time_law=TimeLawOptions(...))`) on the smoothed energy + limit penalty (speed cap per joint max(pi rad/s, nominal peak)). Saving against the "
             "nominal motion (nominal orientation, trapezoid). Every row re-simulated in MuJoCo along its own "
             f"speed law ({settings['verification_backend']}, the `reproduce --verify` thresholds).", "",
             "| test case | drive | family | profile | time law | energy [J] | saving [%] | vs fixed law [%] "
             "| peak speed / cap, worst joint | active constraints | feasible | verified |",
             "|---|---|---|---|---|---:|---:|---:|---|---|---|---|"]
    for r in rows:
        vs = r.get("saving_vs_fixed_law_percent")
        lines.append(f"| {r['test_case']} | {r['drive_mode']} | {r['family']} | {r['profile']} | {r['time_law']} "
                     f"| {r['energy_J']:.3f} | {r['saving_percent']:.2f} | {'-' if vs is None else f'{vs:.2f}'} "
                     + _limit_cells(r))
    return "\n".join(lines) + "\n"


TIMELAW_HEADING = "## Time-law co-design"
HISTORY_EVERY = 10


def thin_histories(histories: dict) -> dict:
    """The smoothed objective of every HISTORY_EVERY-th step and the last (a small file)."""
    out = {}
    for k, h in histories.items():
        h = np.asarray(h)[np.isfinite(h)]  # (the steps before the start stopped)
        out[k] = {"every": HISTORY_EVERY, "values": [float(x) for x in h[::HISTORY_EVERY]],
                  "last": float(h[-1]) if h.size else None}
    return out


def with_timelaw_section(text: str, section: str) -> str:
    """beyond.md's text with its time-law section (from its heading to the end) set to ``section``."""
    at = text.find(TIMELAW_HEADING)
    head = (text if at < 0 else text[:at]).rstrip("\n")
    return head + "\n\n" + section


def main_timelaw(args, argv):
    cfg = dict(TIME_LAW)
    if args.quick:
        cfg.update(TIME_LAW_QUICK)
    with open(args.warm) as f:
        warm_rows = json.load(f)["rows"]
    law_rows = None
    if args.warm_law:
        with open(args.warm_law) as f:
            law_rows = json.load(f)["rows"]
    t0 = time.perf_counter()
    rows, timing, histories = timelaw_study(cfg, warm_rows, law_rows=law_rows)
    timing["verify_s"] = round(timelaw_verify(rows), 2)
    figs = timelaw_figure(rows, args.out)
    timing["total_s"] = round(time.perf_counter() - t0, 2)
    settings = {"command": "python experiments/beyond.py " + " ".join(sys.argv[1:] if argv is None else argv),
                "quick": args.quick, "warm_file": os.path.relpath(args.warm),
                "warm_law_file": None if not args.warm_law else os.path.relpath(args.warm_law),
                "cases": list(cfg["CASES"]), "drives": list(cfg["DRIVES"]),
                "time_law_control_points": cfg["CTRL"], "steps": cfg["STEPS"],
                "optimizer": timelaw_options(cfg, resolve_task(cfg["CASES"][0])).to_dict(),
                "time_law": TimeLawOptions(control_points=cfg["CTRL"], learning_rate=cfg["LR_LAW"]).to_dict(),
                "limits": dataclasses.asdict(LIMITS), "verification_backend": BACKEND,
                "load_average": list(os.getloadavg())}
    atomic_write(os.path.join(args.out, "beyond_timelaw.json"),
                 dumps_json({"rows": rows, "settings": settings, "timing": timing, "figures": figs,
                             "histories": thin_histories(histories)}))
    md = timelaw_markdown(rows, settings, timing)
    atomic_write(os.path.join(args.out, "beyond_timelaw.md"), md)
    main_md = os.path.join(args.out, "beyond.md")
    if os.path.exists(main_md):  # the section of beyond.md (replaced on a re-run)
        with open(main_md) as f:
            text = f.read()
        atomic_write(main_md, with_timelaw_section(text, md))
    print(f"{len(rows)} time-law rows, {timing['total_s']:.1f} s -> {os.path.join(args.out, 'beyond_timelaw.json')}")
    return rows


# ----------------------------------------------------------------------------- figures


def figures(rows, out, cfg):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    # savings per family and drive, one panel per case
    fig, axes = plt.subplots(1, len(cfg["CASES"]), figsize=(6 * len(cfg["CASES"]), 4), squeeze=False)
    drives = list(cfg["DRIVES"])

    def label(r):  # the paper's best family may differ between drives
        return "paper's best" if r["family"] == "paper" else f"{r['family']}\n{r['profile']}"

    for ax, case in zip(axes[0], cfg["CASES"]):
        sel = [r for r in rows if r["test_case"] == case]
        labels = list(dict.fromkeys(label(r) for r in sel))
        width = 0.8 / len(drives)
        for j, d in enumerate(drives):
            vals = [next((r["saving_percent"] for r in sel if r["drive_mode"] == d and label(r) == lab), np.nan)
                    for lab in labels]
            feas = [next((r["feasible"] for r in sel if r["drive_mode"] == d and label(r) == lab), True)
                    for lab in labels]
            bars = ax.bar(np.arange(len(labels)) + j * width, vals, width, label=d)
            free = [next((r["unconstrained"]["saving_percent"] for r in sel if r["drive_mode"] == d
                          and label(r) == lab), np.nan) for lab in labels]
            ax.plot(np.arange(len(labels)) + j * width, free, "k_", ms=8, label="unconstrained" if j == 0 else None)
            for b, ok in zip(bars, feas):
                if not ok:
                    b.set_hatch("//")
            paper = next((r for r in sel if r["drive_mode"] == d and r["family"] == "paper"), None)
            if paper is not None:  # which family was best
                ax.text(j * width, paper["saving_percent"], paper["profile"], rotation=90, fontsize=6,
                        ha="center", va="bottom")
        ax.set_xticks(np.arange(len(labels)) + 0.4 - width / 2, labels, fontsize=7)
        ax.set_ylabel("saving vs nominal [%]")
        ax.set_title(f"{case} (bars: limits enforced, hatched: infeasible; -: unconstrained)", fontsize=9)
        ax.legend(fontsize=7)
    fig.tight_layout()
    paths.append(os.path.join(out, "beyond_savings.png"))
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)

    # pitch and yaw of the paper's drive model, first case
    case, drive = cfg["CASES"][0], drives[0]
    sel = [r for r in rows if r["test_case"] == case and r["drive_mode"] == drive]
    task = resolve_task(case)
    t = np.linspace(0.0, float(task.duration), 301)
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.5))
    for r in sel:
        fn = prof.orientation(task, r["profile"], np.asarray(r["params"]))
        rpy = np.stack([np.asarray(fn(x)) for x in t])
        for ax, i, name in zip(axes, (1, 2), ("pitch", "yaw")):
            ax.plot(t, np.degrees(rpy[:, i] - task.nominal[i]), label=f"{r['family']}: {r['profile']}")
            ax.set_title(f"{case}: {name} - nominal [deg]")
            ax.set_xlabel("t [s]")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    paths.append(os.path.join(out, "beyond_profiles.png"))
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)

    # per-joint peak speed against the cap
    fig, ax = plt.subplots(figsize=(7, 3.5))
    n = len(sel[0]["speed_cap_rad_s"])
    width = 0.8 / (len(sel) + 1)
    ax.bar(np.arange(n), sel[0]["speed_cap_rad_s"], width, color="0.7", label="cap max(pi, nominal peak)")
    for j, r in enumerate(sel):
        ax.bar(np.arange(n) + (j + 1) * width, r["per_joint_peak_speed_rad_s"], width,
               label=f"{r['family']}: {r['profile']}")
    ax.set_xticks(np.arange(n) + 0.4, [f"joint {i + 1}" for i in range(n)])
    ax.set_ylabel("peak |qd| [rad/s]")
    ax.set_title(f"{case}, {drive}: peak joint speeds")
    ax.legend(fontsize=7)
    fig.tight_layout()
    paths.append(os.path.join(out, "beyond_speeds.png"))
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)
    return paths


def _limit_cells(r) -> str:
    """The table cells a row ends with: worst joint's peak speed / cap, active constraints,
    feasible, verified."""
    ratio = np.asarray(r["per_joint_peak_speed_rad_s"]) / np.asarray(r["speed_cap_rad_s"])
    j = int(np.argmax(ratio))
    return (f"| {ratio[j]:.3f} (joint {j + 1}) | {', '.join(r['active_constraints']) or '-'} "
            f"| {'yes' if r['feasible'] else '**no**'} | {'yes' if r['verified'] else '**no**'} |")


def markdown(rows, settings, timing) -> str:
    """The table of beyond.json as markdown (beyond.md)."""
    star = lambda x: " *" if x.get("corner") else ""  # noqa: E731
    corners = sum(bool(r["unconstrained"]["corner"]) for r in rows), sum(bool(r.get("corner")) for r in rows)
    lines = ["# Beyond the paper's five families", "",
             f"Command: `{settings['command']}`; load average at the end {settings['load_average']}; "
             f"total {timing['total_s']} s. Speed cap per joint: max(pi rad/s, the nominal motion's peak). "
             "Headline: the saving of the optimum with the limits enforced (`LimitOptions(enforce=True)`), feasible "
             "or not named per row; beside it the unconstrained optimum of the same chain (the paper's best "
             "family, then each `bspline<M>` warm-started from it, with the limits off and reported against the "
             "same caps; the `no speed limit` row, which keeps the torque and range limits, has the largest "
             "`bspline<M>`'s beside it). Saving against the nominal orientation under the same drive model. Every "
             f"row re-simulated in MuJoCo ({settings['verification_backend']}, the `reproduce --verify` thresholds; "
             "the enforced optimum). `*`: the optimum lies on a corner of the angle box "
             f"({corners[0]} of {len(rows)} unconstrained optima, {corners[1]} of {len(rows)} enforced ones).", "",
             "| test case | drive | family | profile | energy [J] | saving, limits enforced [%] "
             "| peak speed / cap, worst joint | active constraints | feasible | verified "
             "| unconstrained: profile | [J] | saving [%] | feasible |",
             "|---|---|---|---|---:|---:|---|---|---|---|---|---:|---:|---|"]
    for r in rows:
        u = r["unconstrained"]
        lines.append(f"| {r['test_case']} | {r['drive_mode']} | {r['family']} | {r['profile']} "
                     f"| {r['energy_J']:.3f}{star(r)} | **{r['saving_percent']:.2f}** " + _limit_cells(r)
                     + f" {u['profile']} | {u['energy_J']:.3f}{star(u)} | {u['saving_percent']:.2f} "
                     f"| {'yes' if u['feasible'] else 'no'} |")
    return "\n".join(lines) + "\n"


def parser():
    ap = runner.StudyParser(prog="beyond.py", description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="one case, one drive, M = 4, few steps (the test suite)")
    ap.add_argument("--out", default=None, help="output folder (required, except with --reverify)")
    ap.add_argument("--gradient", choices=("autodiff", "fd"), default=None,
                    help="stage-2 gradient of the free-form families (default: autodiff; fd with --quick)")
    ap.add_argument("--time-law", action="store_true",
                    help="only the time-law co-design rows (DIR/beyond_timelaw.json), warm-started from --warm")
    ap.add_argument("--warm", default=WARM_FILE, help="beyond.json whose fixed-law optima warm-start --time-law")
    ap.add_argument("--real-jobs", action="store_true",
                    help="only the rows of the built-in real-job tasks (weld-seam, paint-arc) on the UR5 and the UR10e "
                         "(DIR/beyond_real_jobs.json)")
    ap.add_argument("--robots", default=None,
                    help="with --real-jobs: comma-separated arms (default ur5,ur10e; a subset writes "
                         "DIR/beyond_real_jobs_<arms>.json)")
    ap.add_argument("--reverify", default=None, metavar="FILE",
                    help="re-simulate the rows of a beyond_real_jobs*.json in MuJoCo and rewrite it and its .md "
                         "(the optima unchanged)")
    ap.add_argument("--warm-law", default=None,
                    help="an earlier beyond_timelaw.json whose optima warm-start --time-law (a continuation)")
    return ap


def check(args):
    if args.out is None and args.reverify is None:
        raise JaxEnergyError("--out: expected an output folder")
    if args.reverify is not None:
        ok = os.path.isfile(args.reverify)
        if ok:
            try:
                with open(args.reverify) as f:
                    ok = "robots" in json.load(f).get("settings", {})
            except (OSError, ValueError):
                ok = False
        if not ok or args.time_law or args.real_jobs:
            raise JaxEnergyError(f"--reverify {args.reverify}: expected an existing beyond_real_jobs*.json "
                                 "written by this script, alone (without --time-law or --real-jobs)")
    if args.time_law and args.real_jobs:
        raise JaxEnergyError("--time-law and --real-jobs: expected one of them (two separate studies)")
    if args.robots is not None:
        from jaxenergy.robots import ROBOTS

        names = args.robots.split(",")
        bad = [n for n in names if n not in ROBOTS]
        if not args.real_jobs or bad or not names:
            raise JaxEnergyError(f"--robots {args.robots}: expected, with --real-jobs, names from "
                                 f"{', '.join(ROBOTS)}")
    if args.time_law and not os.path.isfile(args.warm):
        raise JaxEnergyError(f"--warm {args.warm}: no such file (expected a beyond.json written by this script)")
    if args.warm_law and not (args.time_law and os.path.isfile(args.warm_law)):
        raise JaxEnergyError(f"--warm-law {args.warm_law}: expected an existing beyond_timelaw.json, with --time-law")


def main(argv=None):
    return runner.run(parser(), argv, lambda args: work(args, argv), check)


def work(args, argv):
    if args.reverify is not None:
        return main_reverify(args, argv)
    if args.time_law:
        os.makedirs(args.out, exist_ok=True)
        return main_timelaw(args, argv)
    if args.real_jobs:
        os.makedirs(args.out, exist_ok=True)
        return main_real_jobs(args, argv)
    cfg = dict(CASES=CASES, PAPER_FAMILIES=PAPER_FAMILIES, CONTROL_POINTS=CONTROL_POINTS, DRIVES=DRIVES,
               PAPER_OPT=PAPER_OPT, FREE_OPT=FREE_OPT)
    if args.quick:
        cfg.update(QUICK)
    if args.gradient:
        cfg["FREE_OPT"] = dataclasses.replace(cfg["FREE_OPT"], gradient=args.gradient)
    os.makedirs(args.out, exist_ok=True)
    t0 = time.perf_counter()
    rows, timing = study(cfg)
    timing["verify_s"] = round(verify(rows), 2)
    figs = figures(rows, args.out, cfg)
    timing["total_s"] = round(time.perf_counter() - t0, 2)
    settings = {"command": "python experiments/beyond.py " + " ".join(sys.argv[1:] if argv is None else argv),
                "quick": args.quick, "cases": list(cfg["CASES"]), "paper_families": list(cfg["PAPER_FAMILIES"]),
                "control_points": list(cfg["CONTROL_POINTS"]),
                "drives": {k: dataclasses.asdict(v) for k, v in cfg["DRIVES"].items()},
                "limits": dataclasses.asdict(LIMITS), "paper_optimizer": cfg["PAPER_OPT"].to_dict(),
                "free_optimizer": cfg["FREE_OPT"].to_dict(), "verification_backend": BACKEND,
                "no_speed_limit_cap_rad_s": NO_SPEED_LIMIT, "load_average": list(os.getloadavg())}
    for r in rows:
        del r["_options"]
    atomic_write(os.path.join(args.out, "beyond.json"),
                 dumps_json({"rows": rows, "settings": settings, "timing": timing, "figures": figs}))
    md = markdown(rows, settings, timing)
    timelaw_md = os.path.join(args.out, "beyond_timelaw.md")
    if os.path.exists(timelaw_md):  # keep the time-law section of an earlier --time-law run
        with open(timelaw_md) as f:
            md = with_timelaw_section(md, f.read())
    atomic_write(os.path.join(args.out, "beyond.md"), md)
    print(f"{len(rows)} rows, {timing['total_s']:.1f} s -> {os.path.join(args.out, 'beyond.json')}")
    return rows


if __name__ == "__main__":
    status = main()
    sys.exit(status if isinstance(status, int) else 0)
