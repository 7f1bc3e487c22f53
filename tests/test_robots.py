"""The built-in UR family (jaxenergy.robots): FK and Jacobian against Pinocchio, IK round trip,
the drive-scaling rule, the registry and the command line's --robot."""

import dataclasses
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxenergy.cli import EXIT_LIMITS, main
from jaxenergy.dynamics import gravity_torque
from jaxenergy.errors import RobotError
from jaxenergy.ik import ik, validate_ur_geometry, wrap_to_pi
from jaxenergy.kinematics import fk, jacobian
from jaxenergy.robot import ur5, validate_robot
from jaxenergy.robots import DRIVE_SCALE, DRIVE_SCALE_POSES, ROBOTS, get_robot
from references import pin_fk, pin_jacobian

N_SAMPLES = 32
# Pose and Jacobian entries [m, -]: float64 products of a few dozen O(1) terms (as
# tests/test_kinematics_refs.py); measured worst case ~1e-15.
KIN_TOL = 1e-12
# FK(IK(x)) and IK(FK(q)) = q on the branch: the closed form's acos/atan2 chain, ~1e-13 rad
# away from singularities (tests/test_ik.py).
IK_TOL = 1e-9


@jax.jit
def _kin(robot, Q):
    return jax.vmap(lambda q: (fk(robot, q), jacobian(robot, q), ik(robot, *fk(robot, q))))(Q)


@pytest.mark.parametrize("name", ROBOTS)
def test_fk_jacobian_ik_against_pinocchio(name):
    robot = get_robot(name)
    validate_robot(robot)
    validate_ur_geometry(robot)
    rng = np.random.default_rng(ROBOTS.index(name))
    Q = rng.uniform(-np.pi, np.pi, (N_SAMPLES, 6))
    (R, p), J, sol = jax.device_get(_kin(dataclasses.replace(robot, name=""), jnp.asarray(Q)))
    for k in range(N_SAMPLES):
        R_ref, p_ref = pin_fk(robot, Q[k])
        np.testing.assert_allclose(R[k], R_ref, atol=KIN_TOL)
        np.testing.assert_allclose(p[k], p_ref, atol=KIN_TOL)
        np.testing.assert_allclose(J[k], pin_jacobian(robot, Q[k]), atol=KIN_TOL)
        # IK round trip: one valid branch gives q back (angles wrapped)
        err = np.abs(np.asarray(wrap_to_pi(sol.q[k] - Q[k]))).max(axis=1)
        assert sol.valid[k].any() and err[sol.valid[k]].min() < IK_TOL, (name, k, err)


@pytest.mark.parametrize("name", sorted(DRIVE_SCALE))
def test_drive_scale_is_the_documented_rule(name):
    """DRIVE_SCALE = ratio of the link gravity torques of joint 2 (stretched) and joint 4
    (wrist horizontal) to the UR5's, to the 4 printed digits."""
    q2, q4 = (jnp.asarray(q) for q in DRIVE_SCALE_POSES)
    robot, base = get_robot(name), ur5()
    s_big = abs(float(gravity_torque(robot, q2)[1])) / abs(float(gravity_torque(base, q2)[1]))
    s_small = abs(float(gravity_torque(robot, q4)[3])) / abs(float(gravity_torque(base, q4)[3]))
    assert DRIVE_SCALE[name] == pytest.approx((s_big, s_small), abs=5e-5)
    np.testing.assert_allclose(robot.motor_R, np.asarray(base.motor_R) * np.repeat(DRIVE_SCALE[name], 3))
    np.testing.assert_array_equal(robot.gear_ratio, base.gear_ratio)


def test_registry():
    base = ur5()
    same = get_robot("UR5")
    for f in dataclasses.fields(base):
        np.testing.assert_array_equal(np.asarray(getattr(same, f.name)), np.asarray(getattr(base, f.name)))
    # published numbers (UR's DH page) spot-checked
    ur10e = get_robot("ur10e")
    assert float(ur10e.dh_a[1]) == -0.6127 and float(ur10e.dh_d[5]) == 0.11655
    assert float(ur10e.mass[1]) == 13.051
    with pytest.raises(RobotError, match="ur10e"):
        get_robot("ur11")


def test_cli_evaluate_robot(capsys):
    """``jaxenergy evaluate paper-tc1 --robot ur10e``: the UR10e's energy, not the UR5's."""
    # tc1's speeds exceed the rated joint speeds of both arms (UR5: 4.06 rad/s at joint 1, against
    # pi): a report, exit status EXIT_LIMITS
    assert main(["evaluate", "paper-tc1", "--robot", "ur10e", "--json", "-q"]) == EXIT_LIMITS
    out = json.loads(capsys.readouterr().out)
    assert out["robot"] == "ur10e" and out["reachable"]
    assert main(["evaluate", "paper-tc1", "--json", "-q"]) == EXIT_LIMITS
    ur5_out = json.loads(capsys.readouterr().out)
    assert ur5_out["robot"] == "ur5"
    assert out["energy_J"] > 1.5 * ur5_out["energy_J"]  # heavier links and bigger drives
    assert main(["evaluate", "paper-tc1", "--robot", "ur11", "-q"]) == 2
    assert "expected one of" in capsys.readouterr().err
