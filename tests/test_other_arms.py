"""Test tasks for two more arms, optimised and verified by MuJoCo simulation: the UR10e (closed-form
IK) on test case 1 scaled to its reach, and a non-UR 6R arm from an MJCF file (numerical IK).
Slow (about 35 s and 95 s on the shared 2-core CPU): ``pytest -m slow tests/test_other_arms.py``."""

import os

import mujoco
import pytest

from jaxenergy.cli import optimize_dict
from jaxenergy.optimizer import OptimizerOptions, baseline, optimize
from jaxenergy.reach import check_reachable
from jaxenergy.robot_file import load_robot
from jaxenergy.robots import get_robot
from jaxenergy.taskfile import load_task
from jaxenergy.verify import verify_rows

HERE = os.path.join(os.path.dirname(__file__), "models")
# A small optimiser: the tests check the chain (optimum below nominal, simulated and
# recomputed figures agree), not the optimum's last digits.
OPT = OptimizerOptions(candidates=64, candidates_4=64, n_starts=2, steps=20)


def _optimise_and_verify(robot, task, model=None):
    check_reachable(robot, task)
    result = optimize(task, "constant", "energy", robot=robot, opt=OPT)
    base = baseline(task, robot, opt=OPT)
    row = {"robot": robot.name, **optimize_dict(task, result, base)}
    assert row["energy_J"] is not None and row["energy_J"] < row["baseline_energy_J"]
    report = verify_rows([row], robot, model=model, backend="mujoco")[0]
    assert report["ok"], report
    assert report["claims_ok"], report
    return row


@pytest.mark.slow
def test_ur10e_scaled_tc1():
    row = _optimise_and_verify(get_robot("ur10e"), load_task(os.path.join(HERE, "ur10e-tc1-scaled.toml")))
    assert row["saving_percent"] > 1.0


@pytest.mark.slow
def test_arm6_line_numeric_ik():
    """The non-UR arm: numerical IK along the path, simulated on the original MJCF file (its
    own armature and damping, not jaxenergy's export)."""
    path = os.path.join(HERE, "arm6.xml")
    robot = load_robot(path)
    assert robot.ik == "numeric"
    _optimise_and_verify(robot, load_task(os.path.join(HERE, "arm6-line.toml")), mujoco.MjModel.from_xml_path(path))
