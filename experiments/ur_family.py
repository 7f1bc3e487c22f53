"""UR-family energies and optima for test case 1, as printed and scaled to each arm's reach.

For every built-in arm (jaxenergy.robots.ROBOTS) and two tasks:

* ``tc1``: the paper's test case 1 as printed (``jaxenergy/tasks/paper-tc1.toml``);
* ``tc1-scaled``: its path scaled to the arm's reach about the shoulder,
  ``p' = S_arm + (reach_arm / reach_UR5) (p - S_UR5)`` with ``S = (0, 0, d1)`` and the tool-point
  reach of :func:`jaxenergy.reach.arm_reach`; duration, ramps, orientation, bounds and the IK
  reference configuration unchanged (so Cartesian speeds scale with the reach).

Each row: the nominal (baseline) energy and, for each profile family in ``FAMILIES``
(jaxenergy.optimizer.optimize, default options, seed 0), the energy optimum with the rated
limits enforced (the headline: what the arm can run, within the limits or not) and the
unconstrained one beside it, its saving, parameters and whether it lies on a corner of the
angle box. A task out of an arm's reach is reported as such.
Writes ``experiments/results/ur_family.json`` and ``.md`` (atomically).

Usage: ``python experiments/ur_family.py [--robots ur5,ur10e] [--families constant] [--quick] [--out STEM]``
(``--quick``: ``QUICK`` below, the reduced optimiser of every study's quick mode).
"""

from __future__ import annotations

import dataclasses
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from jaxenergy import study  # noqa: E402

# ---- configuration
FAMILIES = ("constant", "poly5")
QUICK = dict(robots=("ur3",), families=("constant",))
OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "results", "ur_family")


def scaled_tc1(robot):
    """Test case 1 with its path scaled to ``robot``'s reach about the shoulder (module docstring)."""
    import numpy as np

    from jaxenergy.reach import arm_reach, shoulder_point
    from jaxenergy.robot import ur5
    from jaxenergy.taskfile import resolve_task

    task = resolve_task("paper-tc1")
    base = ur5()
    s = arm_reach(robot)[0] / arm_reach(base)[0]
    S0, S1 = shoulder_point(base), shoulder_point(robot)

    def move(p):
        return tuple(float(x) for x in S1 + s * (np.asarray(p) - S0))

    return dataclasses.replace(task, name=f"paper-tc1-scaled-{robot.name}", start=move(task.start), end=move(task.end)), s


def run(robots, families, opt=None):
    from jaxenergy.errors import UnreachableError
    from jaxenergy.limits import LimitOptions
    from jaxenergy.optimizer import OptimizerOptions, baseline, optimize
    from jaxenergy.reach import check_reachable
    from jaxenergy.robots import get_robot
    from jaxenergy.taskfile import resolve_task

    opt = OptimizerOptions() if opt is None else opt
    rows = []
    for name in robots:
        robot = get_robot(name)
        for label, (task, scale) in (("tc1", (resolve_task("paper-tc1"), 1.0)), ("tc1-scaled", scaled_tc1(robot))):
            row = {"robot": name, "task": label, "scale": scale, "start": list(task.start), "end": list(task.end)}
            try:
                check_reachable(robot, task)
            except UnreachableError as e:
                row["unreachable"] = str(e)
                rows.append(row)
                print(f"{name} {label}: unreachable", flush=True)
                continue
            unnamed = dataclasses.replace(robot, name="")  # the static name would key a compile per arm
            base = baseline(task, unnamed)
            row["baseline_energy_J"] = float(base.energy[0])
            row["baseline_manipulability_index"] = float(base.manipulability_index[0])
            for fam in families:
                t0 = time.perf_counter()
                r = optimize(task, fam, "energy", robot=unnamed, opt=opt)
                row[fam] = {"energy_J": r.energy, "saving_percent": 100.0 * (1.0 - r.energy / row["baseline_energy_J"]),
                            "params": [float(x) for x in r.params], "feasible": r.feasible,
                            "limits_ok": bool(r.limits.get("all_ok", False)),
                            "manipulability_index": r.manipulability_index,
                            "corner": study.on_corner(task, fam, r.params)}
                # the headline: the optimum with the rated limits enforced
                e = optimize(task, fam, "energy", robot=unnamed, opt=opt, limits=LimitOptions(enforce=True))
                row[fam]["enforced"] = {"energy_J": e.energy,
                                        "saving_percent": 100.0 * (1.0 - e.energy / row["baseline_energy_J"]),
                                        "params": [float(x) for x in e.params], "feasible": e.feasible,
                                        "reason": e.infeasible_reason, "corner": study.on_corner(task, fam, e.params)}
                row[fam]["wall_s"] = time.perf_counter() - t0
                print(f"{name} {label} {fam}: {row['baseline_energy_J']:.2f} -> {e.energy:.2f} J limits enforced "
                      f"({row[fam]['enforced']['saving_percent']:.1f} %, "
                      f"{'feasible' if e.feasible else 'no optimum within the limits'}); unconstrained "
                      f"{r.energy:.2f} J ({row[fam]['saving_percent']:.1f} %)", flush=True)
            rows.append(row)
    return rows


def markdown(rows, families) -> str:
    """The table: per family the optimum with the rated limits enforced (the headline: energy,
    saving, within the limits or not) and the unconstrained one beside it (``*``: on a corner of
    the angle box)."""
    cols = 5
    head = "| robot | task | scale | nominal E [J] | " + " | ".join(
        f"{f} enforced E [J] | {f} enforced saving | {f} within limits | {f} unconstrained saving | {f} params [rad]"
        for f in families) + " |"
    lines = [head, "|" + "---|" * (4 + cols * len(families))]
    corners = 0
    for r in rows:
        if "unreachable" in r:
            lines.append(f"| {r['robot']} | {r['task']} | {r['scale']:.3f} | out of reach | "
                         + " | ".join("-" for _ in range(cols * len(families))) + " |")
            continue
        cells = [f"{r['robot']}", r["task"], f"{r['scale']:.3f}", f"{r['baseline_energy_J']:.2f}"]
        for f in families:
            x = r[f]
            e = x["enforced"]
            corners += bool(x["corner"])
            cells += [f"{e['energy_J']:.2f}", f"{e['saving_percent']:.1f} %", "yes" if e["feasible"] else "NO",
                      f"{x['saving_percent']:.1f} %" + (" *" if x["corner"] else ""),
                      "[" + ", ".join(f"{v:.3f}" for v in x["params"]) + "]"]
        lines.append("| " + " | ".join(cells) + " |")
    note = (f"\n`*`: {corners} unconstrained optima lie on a corner of the angle box (the saving is capped by the "
            "bounds, not by the energy).\n" if corners else "")
    return "\n".join(lines) + "\n" + note


def parser():
    from jaxenergy.robots import ROBOTS

    p = study.StudyParser(prog="ur_family.py", description=__doc__.splitlines()[0])
    p.add_argument("--robots", default=None, help=f"comma-separated built-in robots (default {','.join(ROBOTS)})")
    p.add_argument("--families", default=None, help=f"comma-separated profile families (default {','.join(FAMILIES)})")
    p.add_argument("--quick", action="store_true", help="one arm (ur3), constant, reduced optimiser")
    p.add_argument("--out", dest="out_stem", default=OUT, help="output path without extension")
    return p


def check(args):
    from jaxenergy.cli import check_output_path
    from jaxenergy.robots import ROBOTS

    robots = args.robots or ",".join(QUICK["robots"] if args.quick else ROBOTS)
    families = args.families or ",".join(QUICK["families"] if args.quick else FAMILIES)
    args.robot_names = study.check_robots(robots)
    args.family_names = tuple(study.check_family(f.strip()) for f in families.split(","))
    for ext in (".json", ".md"):
        check_output_path(args.out_stem + ext)


def work(args, argv):
    from jaxenergy.optimizer import OptimizerOptions
    from jaxenergy.results import atomic_write, dumps_json

    families = args.family_names
    opt = study.quick_optimizer() if args.quick else OptimizerOptions()
    t0 = time.perf_counter()
    rows = run(args.robot_names, families, opt)
    load = os.getloadavg()
    note = (f"\nCommand: `{study.command_line('ur_family.py', argv).strip()}`; "
            f"{time.perf_counter() - t0:.0f} s on {os.cpu_count()} CPU cores, load average {load[0]:.1f}.\n")
    atomic_write(args.out_stem + ".json", dumps_json({"rows": rows, "families": families, "quick": args.quick,
                                                      "optimizer": opt.to_dict(), "load_average": load}))
    atomic_write(args.out_stem + ".md", markdown(rows, families) + note)
    print(markdown(rows, families) + note)
    return 0


def main(argv=None) -> int:
    return study.run(parser(), argv, lambda args: work(args, argv), check)


if __name__ == "__main__":
    sys.exit(main())
