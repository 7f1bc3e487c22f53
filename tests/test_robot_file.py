"""Arms from model files (jaxenergy.robot_file): the UR5 through its own MJCF gives the built-in
UR5's parameters and energies; a non-UR arm's FK, Jacobian and dynamics against MuJoCo on the
original file; URDF through MuJoCo's importer; errors."""

import dataclasses
import os
import re

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from jaxenergy.api import evaluate_profile
from jaxenergy.drive import joint_torque_from_link
from jaxenergy.dynamics import rnea
from jaxenergy.errors import RobotError
from jaxenergy.kinematics import fk, jacobian
from jaxenergy.mjcf import to_mjcf
from jaxenergy.robot import ur5
from jaxenergy.robot_file import DRIVE_FIELDS, drive_toml, load_drive, load_robot
from jaxenergy.taskfile import resolve_task
from references import urdf_chain

HERE = os.path.dirname(__file__)
ARM6 = os.path.join(HERE, "models", "arm6.xml")
# Parameters read back from MuJoCo's compiled model: fullinertia is diagonalised and
# recombined, the DH frames rebuilt from world axes; measured <= 7e-16.
PARAM_TOL = 1e-12
# Energies [J] of the same task: the bound; measured 1.4e-14 (nominal and a linear profile).
ENERGY_TOL = 1e-9
# Poses [m], Jacobians, torques [Nm] against MuJoCo on the original file; measured ~3e-14.
KIN_TOL = 1e-12
TORQUE_TOL = 1e-10


def _ur5_drive():
    r = ur5()
    return {k: np.asarray(getattr(r, k)) for k in DRIVE_FIELDS}


def test_ur5_from_its_mjcf_equals_the_built_in(tmp_path):
    base = ur5()
    path = tmp_path / "ur5.xml"
    path.write_text(to_mjcf(base))
    (tmp_path / "ur5.toml").write_text(drive_toml(base))
    loaded = load_robot(path)  # drive file beside the model
    assert loaded.ik == "ur" and loaded.name == "ur5"
    for f in dataclasses.fields(base):
        a, b = getattr(base, f.name), getattr(loaded, f.name)
        if f.name in ("name", "ik") or a is None:
            assert a == b
        else:
            np.testing.assert_allclose(np.asarray(b), np.asarray(a), atol=PARAM_TOL, rtol=0, err_msg=f.name)
    # motor_Jm and motor_fv from the model's armature and damping when the TOML leaves them out
    drive = {k: v for k, v in _ur5_drive().items() if k not in ("motor_Jm", "motor_fv")}
    again = load_robot(to_mjcf(base), drive)
    np.testing.assert_allclose(again.motor_Jm, base.motor_Jm, rtol=1e-12)
    np.testing.assert_allclose(again.motor_fv, base.motor_fv, rtol=1e-12)
    task = resolve_task("paper-tc1")
    for kind, params in (("none", []), ("linear", [0.1, -0.2, 4.6, 4.9])):
        e0 = float(evaluate_profile(task, kind, params, robot=base).energy)
        e1 = float(evaluate_profile(task, kind, params, robot=loaded).energy)
        assert abs(e1 - e0) <= ENERGY_TOL, (kind, e0, e1)


@pytest.fixture(scope="module")
def arm6():
    return load_robot(ARM6), mujoco.MjModel.from_xml_path(ARM6)


@jax.jit
def _arm_kin(robot, Q, Qd, Qdd):
    def one(q, qd, qdd):
        tau = rnea(robot, q, qd, qdd)
        return fk(robot, q), jacobian(robot, q), tau, joint_torque_from_link(robot, tau, qd, qdd)
    return jax.vmap(one)(Q, Qd, Qdd)


def test_arm6_against_mujoco(arm6):
    """FK, Jacobian (mj_jacSite), rigid-body torques (mj_inverse without armature) and joint
    torques with the drive's reflected inertia and viscous friction (mj_inverse on the file)."""
    robot, model = arm6
    assert robot.ik == "numeric" and robot.n_joints == 6
    rng = np.random.default_rng(6)
    Q, Qd, Qdd = rng.uniform(-3, 3, (16, 6)), rng.uniform(-2, 2, (16, 6)), rng.uniform(-8, 8, (16, 6))
    (R, p), J, tau, tau_joint = jax.device_get(_arm_kin(robot, *map(jnp.asarray, (Q, Qd, Qdd))))
    bare = mujoco.MjModel.from_xml_path(ARM6)
    bare.dof_armature[:] = 0.0
    bare.dof_damping[:] = 0.0
    sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "tool")
    for k in range(len(Q)):
        for m, expect in ((bare, tau[k]), (model, tau_joint[k])):
            d = mujoco.MjData(m)
            d.qpos[:], d.qvel[:], d.qacc[:] = Q[k], Qd[k], Qdd[k]
            mujoco.mj_inverse(m, d)
            np.testing.assert_allclose(expect, d.qfrc_inverse, atol=TORQUE_TOL, rtol=0)
        jp, jr = np.zeros((3, 6)), np.zeros((3, 6))
        mujoco.mj_jacSite(model, d, jp, jr, sid)
        np.testing.assert_allclose(p[k], d.site_xpos[sid], atol=KIN_TOL)
        np.testing.assert_allclose(R[k], d.site_xmat[sid].reshape(3, 3), atol=KIN_TOL)
        np.testing.assert_allclose(J[k], np.vstack([jp, jr]), atol=KIN_TOL)


def test_urdf_through_mujoco(tmp_path):
    path = tmp_path / "urdf6.urdf"
    path.write_text(urdf_chain())
    drive = {k: v for k, v in _ur5_drive().items() if k not in ("q_min", "q_max")}  # limits from the URDF
    robot = load_robot(path, drive)
    model = mujoco.MjModel.from_xml_path(os.fspath(path))
    assert robot.n_joints == 6 and robot.name == "urdf6"
    np.testing.assert_allclose(robot.q_min, -3.0)  # the URDF limits
    q = np.array([0.3, -0.5, 0.8, 0.2, -0.4, 1.1])
    d = mujoco.MjData(model)
    d.qpos[:] = q
    mujoco.mj_kinematics(model, d)
    R, p = fk(robot, jnp.asarray(q))
    np.testing.assert_allclose(np.asarray(p), d.xpos[-1], atol=KIN_TOL)
    np.testing.assert_allclose(np.asarray(R), d.xmat[-1].reshape(3, 3), atol=KIN_TOL)


def test_errors(tmp_path):
    bad = to_mjcf(ur5()).replace('<body name="link1">', '<body name="link1" pos="0.1 0 0">')
    with pytest.raises(RobotError, match="world \\+z axis through the origin"):
        load_robot(bad, _ur5_drive())
    slide = to_mjcf(ur5()).replace('<joint name="joint3"', '<joint name="joint3" type="slide"')
    with pytest.raises(RobotError, match="hinge"):
        load_robot(slide, _ur5_drive())
    (tmp_path / "d.toml").write_text("[drive]\ngear_ratio = 100\nmotor_kq = 1\n")
    with pytest.raises(RobotError, match="unknown key 'motor_kq'"):
        load_drive(tmp_path / "d.toml", 6)
    (tmp_path / "d.toml").write_text("[drive]\ngear_ratio = [100, 100]\n")
    with pytest.raises(RobotError, match="a list of 6 numbers"):
        load_drive(tmp_path / "d.toml", 6)
    with pytest.raises(RobotError, match="drive"):
        load_robot(to_mjcf(ur5()))  # XML text: no file beside it


@pytest.mark.parametrize("line, match", [
    ("motor_R = true", r"\[drive\]: motor_R = true: expected a number \[ohm\] >= 0 or a list of 6 numbers"),
    ('motor_R = "9"', r'motor_R = "9": expected a number \[ohm\] >= 0'),
    ("motor_R = {a = 1}", r"motor_R = \{a = 1\}: expected a number"),
    ("motor_R = 1979-05-27", r"motor_R = 1979-05-27: expected a number"),
    ("motor_R = nan", r"motor_R = nan: expected a number \[ohm\] >= 0 \(a finite number, not nan or inf\)"),
    ("motor_R = -1.0", r"motor_R = -1.0: expected a number \[ohm\] >= 0"),
    ("motor_R = [9.0, 9.0, true, 2.9, 2.9, 2.9]", r"motor_R\[3\] \(joint 3\) = true: expected a number \[ohm\] >= 0"),
    ("motor_R = [9.0, 9.0, 9.0, 2.9, 2.9, inf]", r"motor_R\[6\] \(joint 6\) = inf: .*not nan or inf"),
    ("reducer_eta = 1.2", r"reducer_eta = 1.2: expected a number in \(0, 1\]"),
    ("gear_ratio = [100, 100, 0, 100, 100, 100]", r"gear_ratio\[3\] \(joint 3\) = 0: expected a number > 0"),
    ("q_min = [-1, -1, -1, 2, -1, -1]\nq_max = 1.5", r"q_min\[4\] \(joint 4\) = 2.0: expected below q_max\[4\] = 1.5"),
])
def test_drive_toml_values_are_validated(tmp_path, line, match):
    """The drive TOML follows the task file's rules: a number (not a bool, string, table or
    date), finite, in range; one line naming the file, the key, the joint (from 1), the value."""
    base = open(os.path.join(HERE, "models", "arm6.toml")).read()
    key = line.split(" ")[0]
    text = "\n".join(l for l in base.splitlines() if not l.startswith(key + " ")) + "\n" + line + "\n"
    path = tmp_path / "drive.toml"
    path.write_text(text)
    with pytest.raises(RobotError, match=match) as e:
        load_drive(path, 6)
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith(f"drive file {str(path)!r}: [drive]: "), msg


def test_motor_r_true_is_an_error_not_one_ohm(tmp_path, capsys):
    """`motor_R = true` once read as 1 ohm (7.86 J instead of 8.79 J, exit 0): now a load error,
    and a dict drive goes through the same checks."""
    model = tmp_path / "arm.xml"
    model.write_text(open(ARM6).read())
    text = open(os.path.join(HERE, "models", "arm6.toml")).read()
    (tmp_path / "arm.toml").write_text(re.sub(r"(?m)^motor_R = .*$", "motor_R = true", text))
    with pytest.raises(RobotError, match="motor_R = true: expected a number"):
        load_robot(model)
    drive = load_drive(os.path.join(HERE, "models", "arm6.toml"), 6)
    with pytest.raises(RobotError, match=r"^drive: motor_R = true: expected"):
        load_robot(ARM6, dict(drive, motor_R=True))
    with pytest.raises(RobotError, match=r"^drive: motor_kt\[2\] \(joint 2\) = -1.0: expected a number \[Nm/A\] > 0"):
        load_robot(ARM6, dict(drive, motor_kt=[1.0, -1.0, 1.0, 1.0, 1.0, 1.0]))
    with pytest.raises(RobotError, match="^drive: missing motor_R"):
        load_robot(ARM6, {k: v for k, v in drive.items() if k != "motor_R"})
    # the command line: exit status 2 and the one line, before any computation
    from jaxenergy import cli

    assert cli.main(["evaluate", os.path.join(HERE, "models", "arm6-line.toml"), "--robot", str(model), "-q"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "motor_R = true: expected a number [ohm] >= 0" in err[0] and "arm.toml" in err[0], err


def _chain_xml(n: int, tool_axis: str = "0 0 1") -> str:
    """A chain of n hinges whose tool site is not along the last axis, and no drive file."""
    body = '<site name="tool" zaxis="{}"/>'.format(tool_axis)
    for i in range(n, 0, -1):
        axis = "0 0 1" if i == 1 else "0 1 0"
        body = (f'<body name="b{i}" pos="0 0 {0.1 if i > 1 else 0}"><joint name="j{i}" axis="{axis}"/>'
                f'<inertial pos="0 0 0.05" mass="1" diaginertia="0.01 0.01 0.01"/>{body}</body>')
    return f'<mujoco model="chain{n}"><worldbody>{body}</worldbody></mujoco>'


@pytest.mark.parametrize("n", [5, 7])
def test_a_file_without_six_joints_says_so_first(n):
    """5 or 7 joints: "needs 6 joints" before the drive error it also has (a tool site off the
    last axis is a TCP rotation, not an error)."""
    with pytest.raises(RobotError, match=f"{n} joints: jaxenergy needs 6 joints"):
        load_robot(_chain_xml(n, tool_axis="1 0 0"), {})
    with pytest.raises(RobotError, match="drive: missing gear_ratio"):  # with 6 joints the next error shows
        load_robot(_chain_xml(6, tool_axis="1 0 0"), {})


def test_robot_file_errors_count_joints_from_one():
    slide = to_mjcf(ur5()).replace('<joint name="joint1"', '<joint name="joint1" type="slide"')
    with pytest.raises(RobotError, match=r"^joint 1 \(joint1\): expected a hinge"):
        load_robot(slide, _ur5_drive())
