"""UR-family energies and optima for test case 1, as printed and scaled to each arm's reach.

For every built-in arm (jaxenergy.robots.ROBOTS) and two tasks:

* ``tc1``: the paper's test case 1 as printed (``jaxenergy/tasks/paper-tc1.toml``);
* ``tc1-scaled``: its path scaled to the arm's reach about the shoulder,
  ``p' = S_arm + (reach_arm / reach_UR5) (p - S_UR5)`` with ``S = (0, 0, d1)`` and the tool-point
  reach of :func:`jaxenergy.reach.arm_reach`; duration, ramps, orientation, bounds and the IK
  reference configuration unchanged (so Cartesian speeds scale with the reach).

Each row: the nominal (baseline) energy, the energy optimum of each profile family in
``FAMILIES`` (jaxenergy.optimizer.optimize, default options, seed 0), the saving, the optimal
parameters, the rated-limit status. A task out of an arm's reach is reported as such.
Writes ``experiments/results/ur_family.json`` and ``.md`` (atomically).

Usage: ``python experiments/ur_family.py [--robots ur5,ur10e] [--families constant]``
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from jaxenergy.config import enable_x64, set_cpu_xla_flags  # noqa: E402

set_cpu_xla_flags()
enable_x64()

import numpy as np  # noqa: E402

from jaxenergy.errors import UnreachableError  # noqa: E402
from jaxenergy.optimizer import baseline, optimize  # noqa: E402
from jaxenergy.reach import arm_reach, check_reachable, shoulder_point  # noqa: E402
from jaxenergy.results import atomic_write, dumps_json  # noqa: E402
from jaxenergy.robot import ur5  # noqa: E402
from jaxenergy.robots import ROBOTS, get_robot  # noqa: E402
from jaxenergy.taskfile import resolve_task  # noqa: E402

# ---- configuration
FAMILIES = ("constant", "poly5")
OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "results", "ur_family")


def scaled_tc1(robot):
    """Test case 1 with its path scaled to ``robot``'s reach about the shoulder (module docstring)."""
    task = resolve_task("paper-tc1")
    base = ur5()
    s = arm_reach(robot)[0] / arm_reach(base)[0]
    S0, S1 = shoulder_point(base), shoulder_point(robot)

    def move(p):
        return tuple(float(x) for x in S1 + s * (np.asarray(p) - S0))

    return dataclasses.replace(task, name=f"paper-tc1-scaled-{robot.name}", start=move(task.start), end=move(task.end)), s


def run(robots, families):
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
                r = optimize(task, fam, "energy", robot=unnamed)
                row[fam] = {"energy_J": r.energy, "saving_percent": 100.0 * (1.0 - r.energy / row["baseline_energy_J"]),
                            "params": [float(x) for x in r.params], "feasible": r.feasible,
                            "limits_ok": bool(r.limits.get("all_ok", False)),
                            "manipulability_index": r.manipulability_index, "wall_s": time.perf_counter() - t0}
                print(f"{name} {label} {fam}: {row['baseline_energy_J']:.2f} -> {r.energy:.2f} J "
                      f"({row[fam]['saving_percent']:.1f} %)", flush=True)
            rows.append(row)
    return rows


def markdown(rows, families) -> str:
    head = "| robot | task | scale | nominal E [J] | " + " | ".join(
        f"{f} E [J] | {f} saving | {f} params [rad]" for f in families) + " |"
    lines = [head, "|" + "---|" * (4 + 3 * len(families))]
    for r in rows:
        if "unreachable" in r:
            lines.append(f"| {r['robot']} | {r['task']} | {r['scale']:.3f} | out of reach | "
                         + " | ".join("-" for _ in range(3 * len(families))) + " |")
            continue
        cells = [f"{r['robot']}", r["task"], f"{r['scale']:.3f}", f"{r['baseline_energy_J']:.2f}"]
        for f in families:
            x = r[f]
            cells += [f"{x['energy_J']:.2f}", f"{x['saving_percent']:.1f} %",
                      "[" + ", ".join(f"{v:.3f}" for v in x["params"]) + "]"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", default=",".join(ROBOTS))
    ap.add_argument("--families", default=",".join(FAMILIES))
    ap.add_argument("--out", default=OUT, help="output path without extension")
    args = ap.parse_args()
    families = tuple(args.families.split(","))
    t0 = time.perf_counter()
    rows = run(args.robots.split(","), families)
    os.makedirs(os.path.dirname(args.out), exist_ok=True)
    load = os.getloadavg()
    note = (f"\nCommand: `python experiments/ur_family.py --robots {args.robots} --families {args.families}`; "
            f"{time.perf_counter() - t0:.0f} s on {os.cpu_count()} CPU cores, load average {load[0]:.1f}.\n")
    atomic_write(args.out + ".json", dumps_json({"rows": rows, "families": families, "load_average": load}))
    atomic_write(args.out + ".md", markdown(rows, families) + note)
    print(markdown(rows, families) + note)
    return 0


if __name__ == "__main__":
    sys.exit(main())
