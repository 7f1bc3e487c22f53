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
angle box (:func:`jaxenergy.study.optimum_point`). A task out of an arm's reach is reported as
such. ``--tool FILE``: every arm carries that tool (its payload lumped into the last link).
Writes ``experiments/results/ur_family.json`` and ``.md`` (atomically).

Usage: ``python experiments/ur_family.py [--robots ur5,ur10e] [--families constant] [--quick] [--tool FILE]
[--out STEM]``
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


def run(robots, families, opt=None, args=None):
    from jaxenergy.errors import UnreachableError
    from jaxenergy.limits import LimitOptions
    from jaxenergy.optimizer import OptimizerOptions, baseline, optimize
    from jaxenergy.reach import check_reachable
    from jaxenergy.robots import get_robot
    from jaxenergy.taskfile import resolve_task

    opt = OptimizerOptions() if opt is None else opt
    rows = []
    for name in robots:
        robot = study.tool_robot(get_robot(name), args)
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
                # the headline: the optimum with the rated limits enforced, the unconstrained one beside it
                e = optimize(task, fam, "energy", robot=unnamed, opt=opt, limits=LimitOptions(enforce=True))
                row[fam] = dict(study.optimum_point(task, fam, row["baseline_energy_J"], r, e),
                                wall_s=time.perf_counter() - t0)
                x, u = row[fam]["enforced"], row[fam]["unconstrained"]
                print(f"{name} {label} {fam}: {row['baseline_energy_J']:.2f} -> {x['energy_J']:.2f} J limits enforced "
                      f"({x['saving_percent']:.1f} %, {x['status']}); unconstrained {u['energy_J']:.2f} J "
                      f"({u['saving_percent']:.1f} %)", flush=True)
            rows.append(row)
    return rows


def markdown(rows, families) -> str:
    """The table (:func:`jaxenergy.study.points_markdown`): per arm, task and family the optimum
    with the rated limits enforced (the headline) and the unconstrained one beside it."""
    points = []
    for r in rows:
        label = f"{r['robot']} {r['task']} (scale {r['scale']:.3f})"
        for f in families:
            points.append((label, {"family": f, "unreachable": r["unreachable"]} if "unreachable" in r else r[f]))
    return study.points_markdown("UR family: test case 1 as printed and scaled to each arm's reach", points)


def parser():
    from jaxenergy.robots import ROBOTS

    p = study.StudyParser(prog="ur_family.py", description=__doc__.splitlines()[0])
    p.add_argument("--robots", default=None, help=f"comma-separated built-in robots (default {','.join(ROBOTS)})")
    p.add_argument("--families", default=None, help=f"comma-separated profile families (default {','.join(FAMILIES)})")
    p.add_argument("--quick", action="store_true", help="one arm (ur3), constant, reduced optimiser")
    study.add_tool_argument(p)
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
    rows = run(args.robot_names, families, opt, args)
    load = os.getloadavg()
    note = (f"\nCommand: `{study.command_line('ur_family.py', argv).strip()}`; "
            f"{time.perf_counter() - t0:.0f} s on {os.cpu_count()} CPU cores, load average {load[0]:.1f}.\n")
    atomic_write(args.out_stem + ".json", dumps_json({"rows": rows, "families": families, "quick": args.quick,
                                                      "tool": study.tool_record(args),
                                                      "optimizer": opt.to_dict(), "load_average": load}))
    atomic_write(args.out_stem + ".md", markdown(rows, families) + note)
    print(markdown(rows, families) + note)
    return 0


def main(argv=None) -> int:
    return study.run(parser(), argv, lambda args: work(args, argv), check)


if __name__ == "__main__":
    sys.exit(main())
