"""Beyond the paper's five families (issue 14): free-form profiles within the limits, drive variants.

For each test case and drive variant: the nominal motion; the best of the paper's five
families; free-form clamped cubic B-splines of pitch and yaw (``bspline<M>``, M control
points per angle, rest to rest) warm-started from that optimum (least-squares fit,
:func:`jaxenergy.profiles.fit_params`) and refined by the optimiser's projected descent with
autodiff gradients; and the largest free-form family once more without the speed limit (to
show why the limits matter). Every optimum is constrained by the limits as a penalty
(:class:`jaxenergy.limits.LimitOptions` ``enforce=True``): joint speed within
``max(qd_max, the nominal motion's peak on that joint)`` (:func:`jaxenergy.limits.speed_caps`),
peak joint torque, RMS motor torque, joint range. Each row is re-simulated in MuJoCo
(:func:`jaxenergy.verify.verify_rows`, the ``reproduce --verify`` thresholds).

    python experiments/beyond.py [--quick] --out DIR

writes ``DIR/beyond.json`` (``{"rows": [...], "settings": ..., "timing": ...}``), one row per
optimum with the fields of issue 14, and figures ``DIR/beyond_savings.png``,
``DIR/beyond_profiles.png``, ``DIR/beyond_speeds.png``. A row of the paper's drive model is
reproduced by ``jaxenergy evaluate TEST_CASE --profile PROFILE --params=P1,P2,...``.
The time-law co-design of issue 14 is not implemented: every row has ``time_law = "fixed"``
(the paper's trapezoid).
"""

import argparse
import dataclasses
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from jaxenergy.config import enable_x64, set_cpu_xla_flags  # noqa: E402

set_cpu_xla_flags()
enable_x64()

import numpy as np  # noqa: E402

from jaxenergy import grid  # noqa: E402
from jaxenergy import limits as lim  # noqa: E402
from jaxenergy import profiles as prof  # noqa: E402
from jaxenergy.api import evaluate_profile_with_limits  # noqa: E402
from jaxenergy.electrical import EnergyOptions  # noqa: E402
from jaxenergy.optimize import OptimizerOptions, enable_compilation_cache, evaluator, optimize, optimize_many  # noqa: E402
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
             FREE_OPT=OptimizerOptions(candidates_4=16, n_starts=2, steps=30, gradient="fd"))


# ----------------------------------------------------------------------------- study


def nominal(task, options):
    """Nominal energy [J] and per-joint peak speeds [rad/s] of the task under a drive model."""
    metrics, summary = evaluate_profile_with_limits(task, "none", [], options=options)
    return float(metrics.energy), limits_report_dict(summary)["joint_speed"]["per_joint_peak"]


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


def study(cfg, progress=print):
    robot = ur5()
    rows, timing = [], {}
    for drive, options in cfg["DRIVES"].items():
        for case in cfg["CASES"]:
            t0 = time.perf_counter()
            task = resolve_task(case)
            e0, peak0 = nominal(task, options)
            caps = lim.speed_caps(robot, peak0)
            capped = lim.with_speed_caps(robot, caps)
            paper = optimize_many([(task, k, "energy") for k in cfg["PAPER_FAMILIES"]], capped, options,
                                  cfg["PAPER_OPT"], limits=LIMITS)
            best = min((r for r in paper if r.feasible), key=lambda r: r.energy, default=None) \
                or min(paper, key=lambda r: r.energy)
            rows.append(row(case, "paper", best, e0, caps, drive, options))
            target = prof.orientation(task, best.profile, best.params)
            free = []
            for m in cfg["CONTROL_POINTS"]:
                kind = prof.bspline_name(m)
                x0 = prof.fit_params(task, kind, target)[None]
                if free:  # also the previous free-form optimum, refitted
                    prev = free[-1]
                    x0 = np.vstack([x0, prof.fit_params(task, kind, prof.orientation(task, prev.profile, prev.params))])
                r = optimize(task, kind, robot=capped, options=options, opt=cfg["FREE_OPT"], limits=LIMITS, x0=x0)
                free.append(r)
                rows.append(row(case, "free-form", r, e0, caps, drive, options))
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
            rows.append(row(case, "free-form, no speed limit", r, e0, caps, drive, options))
            timing[f"{case} {drive}"] = round(time.perf_counter() - t0, 2)
            progress(f"{case} {drive}: nominal {e0:.2f} J; " + "; ".join(
                f"{x['profile']} {x['saving_percent']:.2f} % {'ok' if x['feasible'] else 'INFEASIBLE'}"
                for x in rows if x["test_case"] == case and x["drive_mode"] == drive))
    return rows, timing


def verify(rows, progress=print):
    """Every row re-simulated (C MuJoCo, float64, the default thresholds), per drive model."""
    t0 = time.perf_counter()
    for drive in dict.fromkeys(r["drive_mode"] for r in rows):
        group = [r for r in rows if r["drive_mode"] == drive]
        reports = verify_rows([{"task": r["test_case"], "profile": r["profile"], "params": r["params"]}
                               for r in group], backend=BACKEND, options=group[0]["_options"], claims=False)
        for r, rep in zip(group, reports):
            r["verified"] = bool(rep["ok"])
            r["verification"] = {k: rep[k] for k in SUMMARY_KEYS + ("failed",) if k in rep}
    progress(f"verified {sum(r['verified'] for r in rows)}/{len(rows)} rows ({time.perf_counter() - t0:.1f} s)")
    return time.perf_counter() - t0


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
            for b, ok in zip(bars, feas):
                if not ok:
                    b.set_hatch("//")
            paper = next((r for r in sel if r["drive_mode"] == d and r["family"] == "paper"), None)
            if paper is not None:  # which family was best
                ax.text(j * width, paper["saving_percent"], paper["profile"], rotation=90, fontsize=6,
                        ha="center", va="bottom")
        ax.set_xticks(np.arange(len(labels)) + 0.4 - width / 2, labels, fontsize=7)
        ax.set_ylabel("saving vs nominal [%]")
        ax.set_title(f"{case} (hatched: infeasible)")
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


def markdown(rows, settings, timing) -> str:
    """The table of beyond.json as markdown (beyond.md)."""
    lines = [f"# Beyond the paper's five families (issue 14)", "",
             f"Command: `{settings['command']}`; load average at the end {settings['load_average']}; "
             f"total {timing['total_s']} s. Speed cap per joint: max(pi rad/s, the nominal motion's peak). "
             "Saving against the nominal orientation under the same drive model. Every row re-simulated in "
             f"MuJoCo ({settings['verification_backend']}, the `reproduce --verify` thresholds).", "",
             "| test case | drive | family | profile | energy [J] | saving [%] | peak speed / cap, worst joint "
             "| active constraints | feasible | verified |",
             "|---|---|---|---|---:|---:|---|---|---|---|"]
    for r in rows:
        ratio = np.asarray(r["per_joint_peak_speed_rad_s"]) / np.asarray(r["speed_cap_rad_s"])
        j = int(np.argmax(ratio))
        lines.append(f"| {r['test_case']} | {r['drive_mode']} | {r['family']} | {r['profile']} | {r['energy_J']:.3f} "
                     f"| {r['saving_percent']:.2f} | {ratio[j]:.3f} (joint {j + 1}) "
                     f"| {', '.join(r['active_constraints']) or '-'} | {'yes' if r['feasible'] else '**no**'} "
                     f"| {'yes' if r['verified'] else '**no**'} |")
    return "\n".join(lines) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="one case, one drive, M = 4, few steps (the test suite)")
    ap.add_argument("--out", required=True, help="output folder")
    ap.add_argument("--gradient", choices=("autodiff", "fd"), default=None,
                    help="stage-2 gradient of the free-form families (default: autodiff; fd with --quick)")
    args = ap.parse_args(argv)
    cfg = dict(CASES=CASES, PAPER_FAMILIES=PAPER_FAMILIES, CONTROL_POINTS=CONTROL_POINTS, DRIVES=DRIVES,
               PAPER_OPT=PAPER_OPT, FREE_OPT=FREE_OPT)
    if args.quick:
        cfg.update(QUICK)
    if args.gradient:
        cfg["FREE_OPT"] = dataclasses.replace(cfg["FREE_OPT"], gradient=args.gradient)
    os.makedirs(args.out, exist_ok=True)
    enable_compilation_cache()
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
    atomic_write(os.path.join(args.out, "beyond.md"), markdown(rows, settings, timing))
    print(f"{len(rows)} rows, {timing['total_s']:.1f} s -> {os.path.join(args.out, 'beyond.json')}")
    return rows


if __name__ == "__main__":
    main()
