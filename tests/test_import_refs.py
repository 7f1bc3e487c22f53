"""Model-file imports (jaxenergy.robot_file) checked by torques against parsers that are not
MuJoCo's: Pinocchio's URDF parser (``pinocchio.buildModelFromUrdf``) and its MJCF parser
(``pinocchio.buildModelFromMJCF``), plus MuJoCo's ``mj_inverse`` on the same files.

The arms (tests/models/arm6u.urdf, arm6.xml) are not UR geometries: shoulder and elbow offsets,
a wrist whose axes do not meet in one point, link frames not aligned with DH frames, products of
inertia and a welded child link. The import turns them into DH parameters and link inertials in
DH frames; the references use the files' own joint frames, so the torques agree only if the
geometry, masses, COMs and full inertia tensors all survived the conversion.
"""

import os
import re

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pinocchio as pin
import pytest

from jaxenergy.drive import joint_torque_from_link, reflected_inertia
from jaxenergy.dynamics import rnea
from jaxenergy.errors import RobotError
from jaxenergy.robot_file import load_drive, load_robot
from paths import MODELS

URDF = os.path.join(MODELS, "arm6u.urdf")
URDF_DRIVE = os.path.join(MODELS, "arm6u.toml")
MJCF = os.path.join(MODELS, "arm6.xml")
# Torques [Nm] against the references at states of up to 3 rad, 2 rad/s, 8 rad/s^2: float64
# round-off of a 6-link chain; measured 4.3e-14 (URDF) and 2.8e-14 (MJCF). One flipped product
# of inertia moves them by 0.020 Nm (the mutation test below).
TORQUE_TOL = 1e-10


@jax.jit
def _torques(robot, Q, Qd, Qdd):
    def one(q, qd, qdd):
        tau = rnea(robot, q, qd, qdd)
        return tau, joint_torque_from_link(robot, tau, qd, qdd)
    return jax.vmap(one)(Q, Qd, Qdd)


def _states(seed=26, k=16):
    rng = np.random.default_rng(seed)
    return rng.uniform(-3, 3, (k, 6)), rng.uniform(-2, 2, (k, 6)), rng.uniform(-8, 8, (k, 6))


def _pin_rnea(model, Q, Qd, Qdd):
    data = model.createData()
    return np.array([pin.rnea(model, data, q, v, a).copy() for q, v, a in zip(Q, Qd, Qdd)])


def _ours(robot, states):
    tau, tau_joint = jax.device_get(_torques(robot, *map(jnp.asarray, states)))
    return np.asarray(tau), np.asarray(tau_joint)


@pytest.fixture(scope="module")
def urdf_arm():
    robot = load_robot(URDF)  # the drive file beside it: arm6u.toml
    states = _states()
    return robot, states, _ours(robot, states)


def test_urdf_torques_against_pinocchio(urdf_arm):
    """Rigid-body torques of the imported URDF equal Pinocchio's RNEA on the same URDF; the joint
    torques with the drive file's reflected inertia and the URDF's damping equal Pinocchio's plus
    (J_m + J_r) n^2 qdd + damping qd, from the files' numbers."""
    robot, states, (tau, tau_joint) = urdf_arm
    assert robot.ik == "numeric" and robot.n_joints == 6 and robot.name == "arm6u"
    ref = _pin_rnea(pin.buildModelFromUrdf(URDF), *states)
    np.testing.assert_allclose(tau, ref, atol=TORQUE_TOL, rtol=0)
    drive = load_drive(URDF_DRIVE, 6)
    damping = np.array([float(x) for x in re.findall(r'damping="([^"]+)"', open(URDF).read())])
    armature = (drive["motor_Jm"] + drive["reducer_Jr"]) * drive["gear_ratio"] ** 2
    np.testing.assert_allclose(np.asarray(reflected_inertia(robot)), armature, rtol=1e-15)
    Q, Qd, Qdd = states
    np.testing.assert_allclose(tau_joint, ref + armature * Qdd + damping * Qd, atol=TORQUE_TOL, rtol=0)


def test_urdf_torques_against_mujoco(urdf_arm):
    """The same joint torques against MuJoCo's inverse dynamics of the URDF (its damping, the
    drive file's armature added)."""
    robot, (Q, Qd, Qdd), (_, tau_joint) = urdf_arm
    model = mujoco.MjModel.from_xml_path(URDF)
    model.dof_armature[:] = np.asarray(reflected_inertia(robot))
    d = mujoco.MjData(model)
    for k in range(len(Q)):
        d.qpos[:], d.qvel[:], d.qacc[:] = Q[k], Qd[k], Qdd[k]
        mujoco.mj_inverse(model, d)
        np.testing.assert_allclose(tau_joint[k], d.qfrc_inverse, atol=TORQUE_TOL, rtol=0)


def test_urdf_check_fails_on_a_flipped_product_of_inertia(urdf_arm):
    """The torque check can fail: with the sign of one product of inertia flipped (link 3's ixy,
    0.0008 kg m^2 of a 0.05 kg m^2 link), Pinocchio's torques move away from the import's by far
    more than the tolerance."""
    robot, states, (tau, _) = urdf_arm
    text = open(URDF).read()
    assert text.count('ixy="-0.0008"') == 1
    flipped = pin.buildModelFromXML(text.replace('ixy="-0.0008"', 'ixy="0.0008"'))
    err = np.max(np.abs(_pin_rnea(flipped, *states) - tau))
    assert err > 1e5 * TORQUE_TOL, err


def test_mjcf_torques_against_pinocchio_mjcf_parser():
    """The MJCF arm (fullinertia, euler frames, a welded body) against Pinocchio's own MJCF
    parser: rigid-body torques, and joint torques with the file's armature."""
    robot = load_robot(MJCF)
    states = _states(seed=27)
    tau, tau_joint = _ours(robot, states)
    model = pin.buildModelFromMJCF(MJCF)
    armature = np.array(model.armature)
    model.armature[:] = 0.0
    ref = _pin_rnea(model, *states)
    np.testing.assert_allclose(tau, ref, atol=TORQUE_TOL, rtol=0)
    mj = mujoco.MjModel.from_xml_path(MJCF)
    np.testing.assert_allclose(armature, mj.dof_armature, rtol=1e-15)
    Q, Qd, Qdd = states
    np.testing.assert_allclose(tau_joint, ref + armature * Qdd + mj.dof_damping * Qd, atol=TORQUE_TOL, rtol=0)


def test_urdf_without_rotor_inertia_names_motor_jm(tmp_path):
    """A URDF's drive file without motor_Jm: the error asks for motor_Jm at joint 1, never a
    negative value the user did not write."""
    (tmp_path / "arm.urdf").write_text(open(URDF).read())
    text = open(URDF_DRIVE).read()
    (tmp_path / "arm.toml").write_text("\n".join(l for l in text.splitlines() if not l.startswith("motor_Jm")))
    with pytest.raises(RobotError) as e:
        load_robot(tmp_path / "arm.urdf")
    msg = str(e.value)
    assert "motor_Jm missing" in msg and "joint 1 armature = 0.0" in msg and "a URDF has no armature" in msg
    assert "arm.toml" in msg and "-" not in msg.split("armature")[1].split(":")[0], msg
