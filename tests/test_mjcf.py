"""MJCF export (jaxenergy.mjcf): compiled MjModel fields equal the Robot's, file round trip."""

import dataclasses
import os

import mujoco
import numpy as np
import pytest

from jaxenergy.mjcf import MIN_INERTIA, drive_armature, drive_damping, mj_model, to_mjcf, write_mjcf
from jaxenergy.robot import ur5
from references import mj_inverse_torque, pin_frames, pin_rnea, random_robot

# Parameters go through a decimal round trip (shortest repr) and MuJoCo's eigen-
# decomposition of fullinertia: relative error ~1e-16 on O(1) values.
PARAM_TOL = 1e-12
# Torques [Nm] from mj_inverse vs Pinocchio, O(100 Nm) magnitudes in float64.
TORQUE_TOL = 1e-9

ROBOTS = {"ur5": ur5(), "random": random_robot(2), "point_masses": ur5(point_masses=True)}


@pytest.fixture(params=sorted(ROBOTS))
def robot(request):
    return ROBOTS[request.param]


def _state(rng, n):
    return rng.uniform(-np.pi, np.pi, n), rng.uniform(-3.0, 3.0, n), rng.uniform(-10.0, 10.0, n)


def test_parses_and_has_the_expected_structure(robot):
    xml = to_mjcf(robot)
    assert xml.isascii()
    m = mujoco.MjModel.from_xml_string(xml)
    n = robot.n_joints
    assert (m.nbody, m.njnt, m.nq, m.nv, m.nu) == (n + 1, n, n, n, n)
    assert all(m.jnt_type == mujoco.mjtJoint.mjJNT_HINGE)
    names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, i) for i in range(n)]
    assert names == [f"joint{i + 1}" for i in range(n)]
    assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "tool") >= 0
    # motors: ctrl is the joint torque, never clamped
    np.testing.assert_array_equal(m.actuator_gear[:, 0], np.ones(n))
    assert not m.actuator_ctrllimited.any()
    np.testing.assert_array_equal(m.actuator_trnid[:, 0], np.arange(n))


def test_options_add_no_forces(robot):
    m = mj_model(robot, timestep=2e-3, integrator="Euler")
    np.testing.assert_array_equal(m.opt.gravity, np.asarray(robot.gravity))
    assert m.opt.timestep == 2e-3 and m.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
    assert mj_model(robot).opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    assert m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
    assert not m.jnt_limited.any()
    np.testing.assert_array_equal(m.jnt_range, np.stack([robot.q_min, robot.q_max], axis=1))
    assert not m.dof_frictionloss.any() and not m.jnt_stiffness.any()
    assert (m.opt.wind == 0).all() and m.opt.density == 0 and m.opt.viscosity == 0
    # visual geoms never collide and add no mass
    assert not m.geom_contype.any() and not m.geom_conaffinity.any()


def test_mass_com_and_inertia_equal_the_robot(robot, rng):
    m = mj_model(robot)
    d = mujoco.MjData(m)
    np.testing.assert_allclose(m.body_mass[1:], robot.mass, rtol=0, atol=PARAM_TOL)
    for _ in range(8):
        q = rng.uniform(-np.pi, np.pi, robot.n_joints)
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        R, p = pin_frames(robot, q)  # DH frames (checked against jaxenergy in test_kinematics_refs)
        for i in range(robot.n_joints):
            # world COM and world inertia tensor of link i, from DH frame i
            com_world = p[i] + R[i] @ np.asarray(robot.com[i])
            I_world = R[i] @ np.asarray(robot.inertia[i]) @ R[i].T
            ximat = d.ximat[i + 1].reshape(3, 3)
            I_mj = ximat @ np.diag(m.body_inertia[i + 1]) @ ximat.T
            np.testing.assert_allclose(d.xipos[i + 1], com_world, rtol=0, atol=PARAM_TOL)
            floor = MIN_INERTIA * 1.01 if not np.any(robot.inertia[i]) else PARAM_TOL
            np.testing.assert_allclose(I_mj, I_world, rtol=0, atol=floor)


def test_armature_and_damping(robot):
    n = np.asarray(robot.gear_ratio)
    m = mj_model(robot)
    # (J_m + J_r) n^2 and f_v n^2: motor-side values reflected through the gear (Tables 3-4)
    arm = (np.asarray(robot.motor_Jm) + np.asarray(robot.reducer_Jr)) * n**2
    np.testing.assert_allclose(m.dof_armature, arm, rtol=1e-15)
    np.testing.assert_allclose(m.dof_damping, np.asarray(robot.motor_fv) * n**2, rtol=1e-15)
    np.testing.assert_allclose(drive_armature(robot), arm, rtol=1e-15)
    np.testing.assert_allclose(drive_damping(robot), np.asarray(robot.motor_fv) * n**2, rtol=1e-15)
    off = mj_model(robot, armature=False, damping=False)
    assert not off.dof_armature.any() and not off.dof_damping.any()


def test_ur5_drive_values():
    m = mj_model(ur5())
    # UR5: (8.8e-5 + 1.07e-4) * 100^2 = 1.95, (2.0e-5 + 0.19e-4) * 100^2 = 0.39 [kg m^2]
    np.testing.assert_allclose(m.dof_armature, [1.95, 1.95, 1.95, 0.39, 0.39, 0.39], rtol=1e-12)
    # 6.6e-5 * 100^2 = 0.66, 3.4e-5 * 100^2 = 0.34 [Nm s/rad]
    np.testing.assert_allclose(m.dof_damping, [0.66, 0.66, 0.66, 0.34, 0.34, 0.34], rtol=1e-12)


def test_mj_inverse_equals_pinocchio(robot, rng):
    for _ in range(32):
        q, qd, qdd = _state(rng, robot.n_joints)
        tau = pin_rnea(robot, q, qd, qdd)
        np.testing.assert_allclose(mj_inverse_torque(robot, q, qd, qdd), tau, rtol=0, atol=TORQUE_TOL)
        # drive terms on: + (J_m + J_r) n^2 qdd + f_v n^2 qd
        with_drive = tau + drive_armature(robot) * qdd + drive_damping(robot) * qd
        np.testing.assert_allclose(
            mj_inverse_torque(robot, q, qd, qdd, armature=True, damping=True), with_drive,
            rtol=0, atol=TORQUE_TOL)


def test_ctrl_is_joint_torque():
    # Holding torque from Pinocchio as ctrl keeps the arm at rest: forward qacc = 0.
    robot = ur5()
    m = mj_model(robot)
    d = mujoco.MjData(m)
    q = np.array([-0.864, -0.937, 1.031, -0.094, 2.277, -np.pi])
    d.qpos[:] = q
    d.ctrl[:] = pin_rnea(robot, q, np.zeros(6), np.zeros(6))
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(d.qacc, 0.0, atol=1e-10)
    mujoco.mj_step(m, d)
    np.testing.assert_allclose(d.qpos, q, atol=1e-12)


def test_write_and_reload(tmp_path):
    robot = random_robot(3)
    path = tmp_path / "arm.xml"
    assert write_mjcf(robot, path, armature=False) == os.fspath(path)
    assert sorted(os.listdir(tmp_path)) == ["arm.xml"]  # no temporary file left behind
    assert path.read_text() == to_mjcf(robot, armature=False)
    a, b = mujoco.MjModel.from_xml_path(os.fspath(path)), mj_model(robot, armature=False)
    for field in ("body_mass", "body_ipos", "body_iquat", "body_inertia", "body_pos", "body_quat",
                  "dof_armature", "dof_damping", "site_pos", "site_quat"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=field)
    write_mjcf(ur5(), path)  # overwrite in place
    assert mujoco.MjModel.from_xml_path(os.fspath(path)).dof_armature.any()


def test_point_mass_variant():
    robot = ur5(point_masses=True)
    m = mj_model(robot)
    np.testing.assert_allclose(m.body_inertia[1:], MIN_INERTIA, rtol=1e-12)
    np.testing.assert_allclose(m.body_mass[1:], robot.mass, rtol=0, atol=PARAM_TOL)
    # Point masses put link 6's COM on the joint-6 axis: only the armature holds M positive definite.
    # MuJoCo's forward dynamics at rest equals Pinocchio's: M from its RNEA columns plus the
    # armature (J_m + J_r) n^2, gravity torques, qacc = -M^-1 g (MuJoCo's MIN_INERTIA bodies aside).
    d = mujoco.MjData(m)
    q = np.array([0.3, -1.1, 1.4, -0.6, 0.9, 0.2])
    d.qpos[:] = q
    mujoco.mj_forward(m, d)
    zero = np.zeros(6)
    g = pin_rnea(robot, q, zero, zero)
    M = np.stack([pin_rnea(robot, q, zero, e) - g for e in np.eye(6)], axis=1) + np.diag(drive_armature(robot))
    assert np.linalg.eigvalsh(M).min() > 0.5 * drive_armature(robot).min()
    np.testing.assert_allclose(d.qacc, np.linalg.solve(M, -g), rtol=1e-8, atol=1e-8)


def test_float32_robot_exports():
    robot = ur5().astype(np.float32)
    m = mj_model(robot)
    np.testing.assert_allclose(m.body_mass[1:], np.asarray(robot.mass, np.float64), rtol=0, atol=0)


@pytest.mark.parametrize("kw, match", [
    ({"integrator": "rk4"}, "integrator"),
    ({"timestep": 0.0}, "timestep"),
])
def test_bad_options_raise(kw, match):
    with pytest.raises(ValueError, match=match):
        to_mjcf(ur5(), **kw)


def test_invalid_robot_raises():
    with pytest.raises(ValueError, match="mass"):
        to_mjcf(dataclasses.replace(ur5(), mass=-np.asarray(ur5().mass)))
