"""The tool (jaxenergy.tool): TCP and payload against independent references.

Payload dynamics against Pinocchio with the payload added to the last body as a body of its
own; the TCP against FK written out by hand (NumPy DH products, SciPy's rotation vector); both
IKs reaching TCP targets; MuJoCo's TCP site and inverse dynamics of the model verify builds;
a zero tool equal to no tool bit for bit; a URDF/MJCF fixed end frame as the TCP; bad [tool]
tables; the UR ratings, the payload flag and the per-arm singularity threshold.
"""

import dataclasses
import io
import math
import os
from contextlib import redirect_stderr, redirect_stdout

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pinocchio as pin
import pytest
from scipy.optimize import minimize
from scipy.spatial.transform import Rotation

from jaxenergy import ik, ik_numeric
from jaxenergy.cli import main
from jaxenergy.dynamics import mass_matrix, rnea
from jaxenergy.errors import TaskError
from jaxenergy.kinematics import det_jacobian_ur, fk
from jaxenergy.limits import (SINGULARITY_THRESHOLD, add_payload_check, max_manipulability_ur,
                              singularity_threshold)
from jaxenergy.results import violations_text
from jaxenergy.robot import ur5
from jaxenergy.robot_file import load_robot
from jaxenergy.robots import PEAK_TORQUE, RATED_PAYLOAD, ROBOTS, get_robot
from jaxenergy.taskfile import loads_task, loads_tool, resolve_tool
from jaxenergy.tool import Tool, is_zero, lump_payload, rotvec_to_matrix, with_tool
from references import _dh_fixed, mj_inverse_torque, mj_site_pose, pin_model, urdf_chain

HERE = os.path.dirname(__file__)
TC2 = os.path.join(os.path.dirname(HERE), "jaxenergy", "tasks", "paper-tc2.toml")
# A 2 kg spray gun angled 30 degrees off the flange (about y), its TCP 0.15 m out and 0.02 m to
# the side; the COM 0.06 m out, an inertia with products (positive definite).
TOOL = Tool(tcp=(0.02, 0.0, 0.15, 0.0, math.radians(30.0), 0.0), payload=2.0, payload_com=(0.01, -0.005, 0.06),
            payload_inertia=(0.012, 0.011, 0.004, 0.0005, -0.0008, 0.0003))
# Poses [m] and torques [Nm] of float64 products of a few dozen O(1) terms; measured ~1e-14.
KIN_TOL = 1e-12
TORQUE_TOL = 1e-9
MASS_TOL = 1e-9
N_SAMPLES = 64


def _states(seed, n=N_SAMPLES):
    rng = np.random.default_rng(seed)
    return (rng.uniform(-np.pi, np.pi, (n, 6)), rng.uniform(-3, 3, (n, 6)), rng.uniform(-10, 10, (n, 6)))


# ---------------------------------------------------------------------------------------
# Payload against Pinocchio


def _pin_with_payload(robot, tool):
    """Pinocchio model of the bare robot with the payload appended to joint 6 as a body of its own."""
    model = pin_model(robot)
    I_p = np.asarray(tool.payload_inertia)
    I = np.array([[I_p[0], I_p[3], I_p[4]], [I_p[3], I_p[1], I_p[5]], [I_p[4], I_p[5], I_p[2]]])
    payload = pin.Inertia(float(tool.payload), np.asarray(tool.payload_com, float), I)  # in DH frame 6
    model.appendBodyToJoint(model.getJointId("joint6"), _dh_fixed(robot, 5).act(payload), pin.SE3.Identity())
    return model


@jax.jit
def _dynamics(robot, Q, QD, QDD):
    return jax.vmap(lambda q, qd, qdd: (rnea(robot, q, qd, qdd), mass_matrix(robot, q)))(Q, QD, QDD)


@pytest.mark.parametrize("name", ["ur5", "ur10e"])
def test_payload_dynamics_match_pinocchio(name):
    bare = get_robot(name)
    loaded = with_tool(bare, TOOL)
    model = _pin_with_payload(bare, TOOL)
    data = model.createData()
    Q, QD, QDD = _states(1)
    tau, M = jax.device_get(_dynamics(dataclasses.replace(loaded, name=""), Q, QD, QDD))
    tau_ref = np.stack([pin.rnea(model, data, *s).copy() for s in zip(Q, QD, QDD)])
    M_ref = np.stack([pin.crba(model, data, q).copy() for q in Q])
    M_ref = np.triu(M_ref) + np.swapaxes(np.triu(M_ref, 1), 1, 2)
    np.testing.assert_allclose(tau, tau_ref, rtol=0, atol=TORQUE_TOL)
    np.testing.assert_allclose(M, M_ref, rtol=0, atol=MASS_TOL)
    # the payload matters: 2 kg at the flange changes the torques by far more than the tolerance
    tau_bare, _ = jax.device_get(_dynamics(dataclasses.replace(bare, name="", tool_rotation=loaded.tool_rotation),
                                           Q, QD, QDD))
    assert np.max(np.abs(tau - tau_bare)) > 1.0


def test_payload_energy_along_a_task_matches_pinocchio():
    """Test case 2 (dt 10 ms) with the spray gun: jaxenergy's joint motion reaches the TCP path
    (FK by hand), its link torques and its energy equal the independent chain: joint rates from
    the speed law through Pinocchio's TCP Jacobian, link torques from Pinocchio with the payload
    as a body of its own, Eqs. 1-6 in NumPy (tests/references.py)."""
    from jaxenergy.api import time_series
    from jaxenergy.electrical import EnergyOptions
    from jaxenergy.rotation import rpy_to_matrix
    from jaxenergy.taskfile import load_task
    from references import paper_energy, paper_grid, path_joint_rates

    task = load_task(TC2).with_samples(126)
    bare = ur5()
    robot = with_tool(bare, TOOL)
    t, _, s = jax.device_get(time_series(robot, jnp.zeros(0), task, "none"))
    q = np.asarray(s.q)
    assert np.all(s.valid)
    R_nom = np.asarray(rpy_to_matrix(jnp.asarray(task.nominal)))
    for k in range(0, len(t), 25):
        R, p = _fk_by_hand(robot, q[k], TOOL)
        np.testing.assert_allclose(R, R_nom, rtol=0, atol=1e-9)
        assert abs(p[0] - 0.5) < 1e-9 and abs(p[1] - 0.3) < 1e-9
    t_ref = paper_grid(task)
    np.testing.assert_allclose(t, t_ref, rtol=0, atol=1e-12)
    qd, qdd = path_joint_rates(robot, task, t_ref, q)
    np.testing.assert_allclose(s.qd, qd, rtol=0, atol=1e-8)
    np.testing.assert_allclose(s.qdd, qdd, rtol=0, atol=1e-6)
    model = _pin_with_payload(bare, TOOL)
    data = model.createData()
    tau_ref = np.stack([pin.rnea(model, data, q[k], qd[k], qdd[k]).copy() for k in range(len(t))])
    np.testing.assert_allclose(s.tau_link, tau_ref, rtol=0, atol=1e-6)
    energy = float(np.trapezoid(s.drawn, t))  # Eq. 6 of the pipeline's drawn power (metrics.trapezoid)
    ref = paper_energy(bare, t_ref, q, qd, qdd, EnergyOptions(), tau_link=tau_ref)
    assert energy == pytest.approx(ref, rel=1e-9)
    # the payload matters: the same motion without it (Pinocchio's bare arm) costs > 1 J less
    model0 = pin_model(bare)
    data0 = model0.createData()
    tau0 = np.stack([pin.rnea(model0, data0, q[k], qd[k], qdd[k]).copy() for k in range(len(t))])
    assert ref > paper_energy(bare, t_ref, q, qd, qdd, EnergyOptions(), tau_link=tau0) + 1.0


def test_gradient_reaches_the_tool():
    """d tau / d (payload, tcp) by reverse mode against central differences (the tool is a pytree)."""
    q, qd, qdd = (x[0] for x in _states(9, 1))

    def f(tool):
        return jnp.sum(rnea(with_tool(ur5(), tool), q, qd, qdd) ** 2) + jnp.sum(fk(with_tool(ur5(), tool), q)[0])

    g = jax.jit(jax.grad(f))(TOOL)
    for name, i in (("payload", None), ("payload_com", 2), ("payload_inertia", 1), ("tcp", 4)):
        h = 1e-6
        x = np.array(getattr(TOOL, name), dtype=float)
        xp, xm = x.copy(), x.copy()
        if i is None:
            xp, xm = x + h, x - h
        else:
            xp[i] += h
            xm[i] -= h
        fd = (f(dataclasses.replace(TOOL, **{name: xp})) - f(dataclasses.replace(TOOL, **{name: xm}))) / (2 * h)
        gi = np.asarray(getattr(g, name)) if i is None else np.asarray(getattr(g, name))[i]
        assert np.isfinite(gi) and gi == pytest.approx(float(fd), rel=1e-6, abs=1e-6), name


def test_lumped_link_is_the_sum():
    """Mass, first moment and inertia of the lumped link against a direct sum (the payload's
    parallel-axis terms about the combined COM)."""
    r = lump_payload(ur5(), TOOL)
    m6, c6, I6 = 0.1879, np.array([0.0, 0.0, -0.001159]), np.asarray(ur5().inertia)[5]
    m_p, c_p = 2.0, np.array([0.01, -0.005, 0.06])
    assert float(r.mass[5]) == pytest.approx(m6 + m_p, rel=1e-15)
    np.testing.assert_allclose(r.mass[5] * np.asarray(r.com[5]), m6 * c6 + m_p * c_p, rtol=0, atol=1e-15)
    c = np.asarray(r.com[5])
    # about the base-frame origin of frame 6: I_O = I_c + m (|c|^2 1 - c c^T), additive
    S = lambda d: d @ d * np.eye(3) - np.outer(d, d)  # noqa: E731
    I_p = np.array([[0.012, 0.0005, -0.0008], [0.0005, 0.011, 0.0003], [-0.0008, 0.0003, 0.004]])
    np.testing.assert_allclose(np.asarray(r.inertia[5]) + r.mass[5] * S(c), I6 + m6 * S(c6) + I_p + m_p * S(c_p),
                               rtol=0, atol=1e-15)


# ---------------------------------------------------------------------------------------
# TCP: FK by hand, both IKs, Pinocchio's and MuJoCo's tool frame


def _fk_by_hand(robot, q, tool):
    """T_0,tcp = prod_i Rz(theta_i + q_i) Tz(d_i) Tx(a_i) Rx(alpha_i) @ [Rotation.from_rotvec(r) | p]."""
    T = np.eye(4)
    for i in range(6):
        th = float(robot.dh_theta[i]) + q[i]
        ct, st, ca, sa = math.cos(th), math.sin(th), math.cos(float(robot.dh_alpha[i])), math.sin(float(robot.dh_alpha[i]))
        a, d = float(robot.dh_a[i]), float(robot.dh_d[i])
        T = T @ np.array([[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st], [0, sa, ca, d], [0, 0, 0, 1]])
    tcp = np.asarray(tool.tcp, float)
    T_ft = np.eye(4)
    T_ft[:3, :3], T_ft[:3, 3] = Rotation.from_rotvec(tcp[3:]).as_matrix(), tcp[:3]
    T = T @ T_ft
    return T[:3, :3], T[:3, 3]


_fk_batch = jax.jit(lambda robot, Q: jax.vmap(lambda q: fk(robot, q))(Q))


def test_rotvec_matches_scipy(rng):
    r = np.concatenate([rng.normal(size=(32, 3)), 1e-6 * rng.normal(size=(8, 3)), np.zeros((1, 3))])
    for v in r:
        np.testing.assert_allclose(rotvec_to_matrix(v), Rotation.from_rotvec(v).as_matrix(), rtol=0, atol=1e-15)
    assert np.array_equal(rotvec_to_matrix(np.zeros(3)), np.eye(3))
    g = jax.jacfwd(lambda v: rotvec_to_matrix(v))(jnp.zeros(3))  # NaN-safe at zero: d R / d r = [e_k]_x
    assert np.all(np.isfinite(g))
    np.testing.assert_allclose(np.asarray(g)[:, :, 2], [[0, -1, 0], [1, 0, 0], [0, 0, 0]], atol=1e-15)


@pytest.mark.parametrize("name", ["ur5", "ur10e"])
def test_tcp_against_fk_by_hand(name):
    robot = with_tool(get_robot(name), TOOL)
    Q = _states(2)[0]
    R, p = jax.device_get(_fk_batch(dataclasses.replace(robot, name=""), Q))
    for k in range(len(Q)):
        R_ref, p_ref = _fk_by_hand(robot, Q[k], TOOL)
        np.testing.assert_allclose(R[k], R_ref, rtol=0, atol=KIN_TOL)
        np.testing.assert_allclose(p[k], p_ref, rtol=0, atol=KIN_TOL)


def test_tcp_site_of_the_mujoco_model():
    robot = with_tool(ur5(), TOOL)
    for q in _states(3, 8)[0]:
        R_ref, p_ref = _fk_by_hand(robot, q, TOOL)
        R, p = mj_site_pose(robot, q, "tool")
        np.testing.assert_allclose(R, R_ref, rtol=0, atol=KIN_TOL)
        np.testing.assert_allclose(p, p_ref, rtol=0, atol=KIN_TOL)


def test_mujoco_inverse_dynamics_carry_the_payload():
    bare = ur5()
    model = _pin_with_payload(bare, TOOL)
    data = model.createData()
    for q, qd, qdd in zip(*_states(4, 8)):
        ref = pin.rnea(model, data, q, qd, qdd)
        np.testing.assert_allclose(mj_inverse_torque(with_tool(bare, TOOL), q, qd, qdd), ref, rtol=0, atol=TORQUE_TOL)


@jax.jit
def _closed_form(robot, R, p):
    sol = ik.ik(robot, R, p)
    return sol.q, sol.valid, jax.vmap(lambda q: fk(robot, q))(sol.q)


@jax.jit
def _numeric(robot, R, p, q0):
    q = ik_numeric.solve_start(robot, R, p, q0)
    return q, ik_numeric.converged(robot, q, R, p)


def test_both_iks_reach_the_tcp():
    robot = with_tool(ur5(), TOOL)
    Q = _states(5, 6)[0] * 0.5
    for q in Q:
        R_t, p_t = _fk_by_hand(robot, q, TOOL)
        q_all, valid, (R_all, p_all) = jax.device_get(_closed_form(robot, R_t, p_t))
        assert valid.any()
        for k in np.flatnonzero(valid):
            np.testing.assert_allclose(R_all[k], R_t, rtol=0, atol=1e-9)
            np.testing.assert_allclose(p_all[k], p_t, rtol=0, atol=1e-9)
        # a branch is the given configuration (mod 2 pi)
        assert min(np.max(np.abs(ik.wrap_to_pi(jnp.asarray(qk - q)))) for qk in q_all[valid]) < 1e-7
        qn, ok = jax.device_get(_numeric(dataclasses.replace(robot, ik="numeric"), R_t, p_t, q + 0.05))
        assert ok
        R_n, p_n = _fk_by_hand(robot, qn, TOOL)
        np.testing.assert_allclose(R_n, R_t, rtol=0, atol=1e-9)
        np.testing.assert_allclose(p_n, p_t, rtol=0, atol=1e-9)


# ---------------------------------------------------------------------------------------
# A zero tool is no tool


@pytest.mark.parametrize("name", ROBOTS)
def test_zero_tool_is_the_bare_robot_bit_for_bit(name):
    bare = get_robot(name)
    for tool in (Tool(), loads_tool("[tool]\ntcp = [0, 0, 0, 0, 0, 0]\npayload = 0.0")):
        assert is_zero(tool)
        same = with_tool(bare, tool)
        assert same.tool_rotation is None
        for a, b in zip(jax.tree_util.tree_leaves(bare), jax.tree_util.tree_leaves(same)):
            assert np.asarray(a).dtype == np.asarray(b).dtype and np.asarray(a).tobytes() == np.asarray(b).tobytes()
        assert jax.tree_util.tree_structure(bare) == jax.tree_util.tree_structure(same)


@pytest.mark.slow  # one evaluate compile (~30 s); the robot's leaves are equal bit for bit above
def test_zero_tool_table_gives_the_same_evaluate_output(tmp_path):
    text = open(TC2).read().replace("dt = 0.001", "dt = 0.01")
    plain, zero = tmp_path / "plain.toml", tmp_path / "zero.toml"
    plain.write_text(text)
    zero.write_text(text + "\n[tool]\ntcp = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]\npayload = 0.0\n")
    outs = []
    for path in (plain, zero):
        buf = io.StringIO()
        with redirect_stdout(buf):
            assert main(["evaluate", os.fspath(path), "--json", "--no-cache"]) == 0
        outs.append(buf.getvalue())
    assert outs[0] == outs[1]
    assert is_zero(resolve_tool(os.fspath(plain))) and is_zero(resolve_tool(os.fspath(zero)))


# ---------------------------------------------------------------------------------------
# Bad [tool] tables: one line, exit 2


BAD_TOOLS = {
    "tcp-length": "tcp = [0.0, 0.0, 0.1]",
    "tcp-string": 'tcp = "0 0 0.1 0 0 0"',
    "tcp-bool": "tcp = [0.0, 0.0, 0.1, 0.0, 0.0, true]",
    "tcp-nan": "tcp = [0.0, 0.0, nan, 0.0, 0.0, 0.0]",
    "tcp-far": "tcp = [0.0, 0.0, 20.0, 0.0, 0.0, 0.0]",
    "payload-negative": "payload = -1.0",
    "payload-string": 'payload = "2 kg"',
    "payload-list": "payload = [2.0]",
    "payload-inf": "payload = inf",
    "payload-huge": "payload = 1e6",
    "com-length": "payload_com = [0.0, 0.05]",
    "com-nested": "payload_com = [[0.0], [0.0], [0.05]]",
    "inertia-length": "payload_inertia = [0.01, 0.01, 0.01]",
    "inertia-not-psd": "payload_inertia = [0.01, 0.01, 0.01, 0.02, 0.0, 0.0]",
    "inertia-negative": "payload_inertia = [-0.01, 0.01, 0.01, 0.0, 0.0, 0.0]",
    "inertia-nan": "payload_inertia = [0.01, 0.01, nan, 0.0, 0.0, 0.0]",
    "unknown-key": "mass = 2.0",
}


@pytest.mark.parametrize("case", sorted(BAD_TOOLS))
def test_bad_tool_table_is_one_line_exit_2(case, tmp_path):
    body = open(TC2).read()
    bad = "[tool]\n" + BAD_TOOLS[case] + "\n"
    with pytest.raises(TaskError) as e:
        loads_task(body + "\n" + bad, "t.toml")
    msg = str(e.value)
    assert "\n" not in msg and "[tool]" in msg and msg.startswith("task file t.toml: ")
    for args in ((body + "\n" + bad, None), (body, bad)):
        task = tmp_path / "t.toml"
        task.write_text(args[0])
        argv = ["evaluate", os.fspath(task)]
        if args[1] is not None:
            tool = tmp_path / "tool.toml"
            tool.write_text(args[1])
            argv += ["--tool", os.fspath(tool)]
        err, out = io.StringIO(), io.StringIO()
        with redirect_stderr(err), redirect_stdout(out):
            assert main(argv) == 2
        lines = [ln for ln in err.getvalue().splitlines() if ln.strip()]
        assert len(lines) == 1 and "[tool]" in lines[0], err.getvalue()
        assert out.getvalue() == ""


def test_tool_table_not_a_table():
    with pytest.raises(TaskError, match=r"tool = 3: expected a table \[tool\]"):
        loads_task("tool = 3\n" + open(TC2).read(), "t.toml")


def test_tool_file_forms(tmp_path):
    assert loads_tool("payload = 2.0\ntcp = [0, 0, 0.1, 0, 0, 0]").payload == 2.0  # keys at the top level
    t = loads_tool("[tool]\npayload = 1.5\npayload_com = [0, 0, 0.05]")
    np.testing.assert_array_equal(t.tcp, np.zeros(6))
    np.testing.assert_array_equal(t.payload_com, [0, 0, 0.05])
    path = tmp_path / "empty.toml"
    path.write_text("# nothing\n")
    with pytest.raises(TaskError, match="no \\[tool\\] table"):
        resolve_tool(TC2, os.fspath(path))


# ---------------------------------------------------------------------------------------
# URDF / MJCF fixed end frames as the TCP


# flange 0.04 m along the last axis, turned 0.5 rad; tool0 further out, tilted off the axis
URDF_END = ('<link name="flange"/><link name="tool0"/>'
            '<joint name="f" type="fixed"><parent link="l6"/><child link="flange"/>'
            '<origin xyz="0 0 0.04" rpy="0 0 0.5"/></joint>'
            '<joint name="t" type="fixed"><parent link="flange"/><child link="tool0"/>'
            '<origin xyz="0.02 0.01 0.1" rpy="0.3 0.2 0.1"/></joint>')


def _ur5_drive():
    r = ur5()
    return {k: np.asarray(getattr(r, k)) for k in ("gear_ratio", "motor_kt", "motor_kb", "motor_R", "motor_Jm",
                                                    "motor_Tc", "motor_fv", "reducer_Tc", "reducer_Jr", "reducer_eta",
                                                    "tau_peak", "tau_cont", "qd_max")}


def test_urdf_tool0_is_the_tcp(tmp_path):
    text = urdf_chain(URDF_END)
    path = tmp_path / "urdf6.urdf"
    path.write_text(text)
    robot = load_robot(path, _ur5_drive())
    assert robot.tool_rotation is not None  # tool0's z is off the last axis
    # reference: MuJoCo keeping the fixed links as bodies (fusestatic off), body "tool0"
    keep = text.replace('<link name="base"/>', '<mujoco><compiler fusestatic="false"/></mujoco><link name="base"/>')
    model = mujoco.MjModel.from_xml_string(keep)
    d = mujoco.MjData(model)
    bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "tool0")
    assert bid > 0
    for q in _states(6, 8)[0]:
        d.qpos[:] = q
        mujoco.mj_kinematics(model, d)
        R, p = fk(robot, jnp.asarray(q))
        np.testing.assert_allclose(np.asarray(p), d.xpos[bid], rtol=0, atol=KIN_TOL)
        np.testing.assert_allclose(np.asarray(R), d.xmat[bid].reshape(3, 3), rtol=0, atol=KIN_TOL)


def test_mjcf_fixed_end_body_is_the_tcp():
    text = open(os.path.join(HERE, "models", "arm6.xml")).read()
    text = text.replace('<site name="tool" pos="0.10 0.02 0" euler="0 1.5707963267948966 0"/>',
                        '<body name="tool0" pos="0.10 0.02 0" euler="0.1 1.2 0.3"/>')
    assert 'name="tool0"' in text
    model = mujoco.MjModel.from_xml_string(text)
    robot = load_robot(text, dict(_ur5_drive()))
    d = mujoco.MjData(model)
    bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "tool0")
    for q in _states(7, 8)[0]:
        d.qpos[:] = q
        mujoco.mj_kinematics(model, d)
        R, p = fk(robot, jnp.asarray(q))
        np.testing.assert_allclose(np.asarray(p), d.xpos[bid], rtol=0, atol=KIN_TOL)
        np.testing.assert_allclose(np.asarray(R), d.xmat[bid].reshape(3, 3), rtol=0, atol=KIN_TOL)


# ---------------------------------------------------------------------------------------
# Ratings, the payload flag, the singularity threshold


def test_ur_peak_torques_are_the_published_ones():
    # Universal_Robots_ROS2_Description config/<model>/joint_limits.yaml, max_effort
    assert tuple(get_robot("ur10e").tau_peak) == (330.0, 330.0, 150.0, 56.0, 56.0, 56.0)
    assert tuple(get_robot("ur3e").tau_peak) == (56.0, 56.0, 28.0, 12.0, 12.0, 12.0)
    assert tuple(get_robot("ur16e").tau_peak) == (330.0, 330.0, 150.0, 54.0, 54.0, 54.0)
    for name in ROBOTS:
        r = get_robot(name)
        np.testing.assert_array_equal(r.tau_peak, PEAK_TORQUE[name])
        # continuous motor torque: the UR5's T_cs per unit peak joint torque, per joint group
        np.testing.assert_allclose(np.asarray(r.tau_cont) / np.asarray(r.tau_peak),
                                   [2.87 / 150] * 3 + [1.41 / 28] * 3, rtol=1e-14)
    np.testing.assert_array_equal(get_robot("ur5").tau_cont, ur5().tau_cont)


def test_payload_over_rating_is_flagged():
    report = {"all_ok": True, "physical": {"ok": True}}
    for key in ("joint_position", "joint_speed", "joint_torque_peak", "motor_torque_rms"):
        report[key] = {"ok": True}
    assert RATED_PAYLOAD["ur5"] == 5.0 and RATED_PAYLOAD["ur10e"] == 12.5
    ok = add_payload_check(dict(report), ur5(), 5.0)
    assert ok["all_ok"] and ok["payload"] == {"ok": True, "payload_kg": 5.0, "rated_kg": 5.0}
    over = add_payload_check(dict(report), ur5(), 5.5)
    assert not over["all_ok"] and not over["payload"]["ok"]
    assert "payload 5.5 kg over the rated payload (5 kg)" in violations_text(over)
    assert "payload" not in add_payload_check(dict(report), ur5(), 0.0)
    assert add_payload_check(dict(report), get_robot("ur10e"), 12.0)["all_ok"]


_det = jax.jit(jax.vmap(det_jacobian_ur, in_axes=(None, 0)))


@pytest.mark.parametrize("name", ["ur5", "ur3e", "ur10e"])
def test_max_manipulability_closed_form(name):
    """The one-angle closed form against a maximisation of |det J| over all six joints."""
    robot = get_robot(name)
    m_max = max_manipulability_ur(robot)
    Q = np.random.default_rng(8).uniform(-np.pi, np.pi, (20_000, 6))
    m = np.abs(np.asarray(_det(robot, Q)))
    assert m.max() <= m_max * (1 + 1e-9)
    f = lambda q: -abs(float(det_jacobian_ur(robot, jnp.asarray(q))))  # noqa: E731
    best = minimize(f, Q[np.argmax(m)], method="Nelder-Mead", options=dict(xatol=1e-10, fatol=1e-14, maxiter=4000))
    assert -best.fun == pytest.approx(m_max, rel=1e-7)


def test_singularity_threshold_per_arm():
    assert singularity_threshold(ur5()) == SINGULARITY_THRESHOLD  # exactly the paper arm's
    for name in ROBOTS:
        r = get_robot(name)
        assert singularity_threshold(r) == pytest.approx(
            SINGULARITY_THRESHOLD * max_manipulability_ur(r) / max_manipulability_ur(ur5()), rel=1e-15)
    assert singularity_threshold(get_robot("ur3e")) < 0.2 * SINGULARITY_THRESHOLD
    arm6 = load_robot(os.path.join(HERE, "models", "arm6.xml"))  # no UR geometry: the default
    assert singularity_threshold(arm6) == SINGULARITY_THRESHOLD


# ---------------------------------------------------------------------------------------
# reproduce --tool: the paper's tasks with a user's tool, recorded, and verify honours it

REPRO_TOOL = Tool(payload=2.0, payload_com=(0.0, 0.0, 0.04))


@pytest.mark.parametrize("text, what", [("[tool]\npayload = -1.0\n", "[tool] payload"),
                                        ("[tool]\nmass = 2.0\n", "[tool] mass"), ("", "no [tool] table")])
def test_reproduce_tool_file_checked_before_any_work(tmp_path, capsys, text, what):
    tool = tmp_path / "tool.toml"
    tool.write_text(text)
    out = tmp_path / "study"
    rc = main(["reproduce", "--out", str(out), "--tool", str(tool), "--no-figures", "--verify", "none", "-q"])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and what in err and str(tool) in err, err
    assert not out.exists()
    assert main(["reproduce", "--out", str(out), "--tool", str(tmp_path / "none.toml"), "-q"]) == 2
    assert "cannot be read" in capsys.readouterr().err and not out.exists()


def test_reproduce_row_key_and_markdown_name_the_tool():
    from jaxenergy import paper as R
    from jaxenergy.electrical import EnergyOptions
    from jaxenergy.optimizer import OptimizerOptions
    from jaxenergy.taskfile import paper_tc1
    from jaxenergy.tool import NO_TOOL, tool_to_dict

    args = (paper_tc1(), "linear", "energy", OptimizerOptions(), EnergyOptions())
    assert R.row_key(*args) == R.row_key(*args, NO_TOOL) != R.row_key(*args, REPRO_TOOL)
    text = R.markdown({"rows": [], "findings": [], "tool": tool_to_dict(REPRO_TOOL), "optimizer_options": {}})
    assert "The UR5 carries a tool: " in text and "payload = 2.0" in text


@pytest.mark.slow  # one optimisation and two MuJoCo re-simulations with the tool (~60 s)
def test_reproduce_with_a_tool_records_it_and_verify_honours_it(tmp_path):
    import json

    from jaxenergy import paper as R
    from jaxenergy.optimizer import OptimizerOptions, baseline
    from jaxenergy.taskfile import paper_tc1
    from jaxenergy.tool import tool_to_dict

    quick = OptimizerOptions(candidates=16, candidates_4=16, n_starts=1, steps=3)
    out = tmp_path / "study"
    result = R.reproduce(str(out), cases=("paper-tc1",), objectives=("energy",), profiles=("constant",), opt=quick,
                         figures=False, tool=REPRO_TOOL)
    assert result["tool"] == tool_to_dict(REPRO_TOOL)
    rows = result["rows"]
    assert [r["profile"] for r in rows] == ["none", "constant"] and all(r["tool"] == result["tool"] for r in rows)
    # the payload costs energy: the nominal row is the loaded arm's, not the paper's bare flange
    bare = float(baseline(paper_tc1(), opt=quick).energy[0])
    assert rows[0]["energy_J"] > bare + 1.0
    assert rows[1]["limits"]["payload"] == {"ok": True, "payload_kg": 2.0, "rated_kg": 5.0}
    # verify rebuilds the loaded arm from the rows (C MuJoCo, independent of the plan's dynamics)
    path = out / "results.json"
    assert main(["verify", str(path), "--backend", "mujoco", "--json", "--no-cache", "-q"]) == 0
    # ... and the same rows without their tool disagree with their claimed energies
    data = json.loads(path.read_text())
    for r in data["rows"]:
        del r["tool"]
    stripped = tmp_path / "stripped.json"
    stripped.write_text(json.dumps(data))
    buf = io.StringIO()
    with redirect_stdout(buf):
        assert main(["verify", str(stripped), "--backend", "mujoco", "--json", "--no-cache", "-q"]) == 1
    report = json.loads(buf.getvalue())
    assert not report["claims_ok"] and not report["rows"][0]["claims"]["energy_J"]["ok"]
