"""Independent reference implementations (Pinocchio, MuJoCo) of the same Robot, for tests.

Pinocchio model. Joint i is a ``JointModelRZ`` whose frame is DH frame ``i-1`` turned by
``q_i`` (its axis is z_{i-1}). With ``T_{i-1,i} = Rz(q_i) C_i``, ``C_i = Rz(theta_i) Tz(d_i)
Tx(a_i) Rx(alpha_i)``, joint ``i+1`` is placed in joint ``i``'s frame at ``C_i`` (joint 1 at
the base). Link i (given in DH frame i) is appended to joint i with COM ``p_Ci + R_Ci com_i``
and inertia ``R_Ci I_i R_Ci^T``. Frames ``frame{i}`` (DH frame i, at ``C_i`` on joint i) and
``tool`` (flange frame moved to the tool point) are added as operational frames.

MuJoCo references go through :func:`jaxenergy.mjcf.mj_model` (the same frame mapping,
built independently as XML and compiled by MuJoCo).

Everything here is numpy float64, one sample per call.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pinocchio as pin

from jaxenergy.mjcf import mj_model
from jaxenergy.robot import Robot, ur5



def urdf_chain(end_links: str = "") -> str:
    """A 6-joint URDF test arm (offsets, a wrist whose axes do not meet, products of inertia),
    with ``end_links`` (fixed links and joints after the last link ``l6``) appended."""
    axes = ["0 0 1", "0 1 0", "0 1 0", "1 0 0", "0 1 0", "0 0 1"]
    origins = [("0 0 0.2", "0 0 0"), ("0.05 0 0.1", "0 0 0.3"), ("0 0 0.5", "0 0 0"),
               ("0.1 0 0.05", "0.2 0 0"), ("0.3 0 0", "0 0 0"), ("0.05 0.02 0", "0 1.5707963267948966 0")]
    parts, parent = [], "base"
    for i, (axis, (xyz, rpy)) in enumerate(zip(axes, origins), start=1):
        parts.append(
            f'<link name="l{i}"><inertial><origin xyz="0.01 0.0 0.02" rpy="0 0 0"/><mass value="{2.0 / i}"/>'
            f'<inertia ixx="0.01" ixy="0.001" ixz="0" iyy="0.012" iyz="0" izz="0.008"/></inertial></link>'
            f'<joint name="j{i}" type="revolute"><parent link="{parent}"/><child link="l{i}"/>'
            f'<origin xyz="{xyz}" rpy="{rpy}"/><axis xyz="{axis if i < 6 else "0 0 1"}"/>'
            '<limit lower="-3" upper="3" effort="100" velocity="3"/></joint>')
        parent = f"l{i}"
    links = "\n  ".join(parts + ([end_links] if end_links else []))
    return f'<robot name="urdf6">\n  <link name="base"/>\n  {links}\n</robot>'

def _key(robot: Robot):
    """Hashable snapshot of a robot's parameters (for caching built models)."""
    leaves = [np.asarray(getattr(robot, f.name)) for f in robot.__dataclass_fields__.values()
              if f.name not in ("name", "ik") and getattr(robot, f.name) is not None]
    return robot.name, tuple((x.shape, x.astype(np.float64).tobytes()) for x in leaves)


class _Cache:
    """Build each reference model once per distinct parameter set."""

    def __init__(self, build):
        self._build = build
        self._store = {}

    def __call__(self, robot: Robot, *args):
        key = (_key(robot), args)
        if key not in self._store:
            self._store[key] = self._build(robot, *args)
        return self._store[key]


def _dh_fixed(robot: Robot, i: int) -> pin.SE3:
    """Constant part of the DH transform, ``C_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``."""
    rot = lambda axis, angle: pin.SE3(pin.utils.rotate(axis, float(angle)), np.zeros(3))  # noqa: E731
    trans = lambda v: pin.SE3(np.eye(3), np.asarray(v, float))  # noqa: E731
    return (rot("z", robot.dh_theta[i]) * trans([0.0, 0.0, robot.dh_d[i]])
            * trans([robot.dh_a[i], 0.0, 0.0]) * rot("x", robot.dh_alpha[i]))


def _pin_build(robot: Robot):
    model = pin.Model()
    model.name = robot.name
    parent = 0  # universe
    for i in range(robot.n_joints):
        # joint i+1 sits at C_i in joint i's frame (joint 1 at the base)
        placement = pin.SE3.Identity() if i == 0 else _dh_fixed(robot, i - 1)
        jid = model.addJoint(parent, pin.JointModelRZ(), placement, f"joint{i + 1}")
        # link i is given in DH frame i = C_i in joint i's frame: the spatial inertia moves with it
        C = _dh_fixed(robot, i)
        inertia_dh = pin.Inertia(float(robot.mass[i]), np.asarray(robot.com[i], float),
                                 np.asarray(robot.inertia[i], float))
        model.appendBodyToJoint(jid, C.act(inertia_dh), pin.SE3.Identity())
        jframe = model.addJointFrame(jid, -1)
        model.addBodyFrame(f"link{i + 1}", jid, pin.SE3.Identity(), jframe)
        model.addFrame(pin.Frame(f"frame{i + 1}", jid, jframe, C, pin.FrameType.OP_FRAME))
        parent = jid
    C = _dh_fixed(robot, robot.n_joints - 1)
    R_tcp = np.eye(3) if robot.tool_rotation is None else np.asarray(robot.tool_rotation, float)
    tool = C * pin.SE3(R_tcp, np.asarray(robot.tool_offset, float))
    model.addFrame(pin.Frame("tool", parent, model.getFrameId(f"joint{robot.n_joints}"), tool,
                             pin.FrameType.OP_FRAME))
    model.gravity = pin.Motion(np.asarray(robot.gravity, float), np.zeros(3))
    model.lowerPositionLimit = np.asarray(robot.q_min, float)
    model.upperPositionLimit = np.asarray(robot.q_max, float)
    return model


_pin_cached = _Cache(_pin_build)
_mj_cached = _Cache(lambda robot, armature, damping: mj_model(robot, armature=armature, damping=damping))


def pin_model(robot: Robot) -> pin.Model:
    """Pinocchio model of ``robot`` built programmatically (a fresh copy each call)."""
    return pin.Model(_pin_cached(robot))


def _pin(robot: Robot):
    model = _pin_cached(robot)
    return model, model.createData()


def _f64(x) -> np.ndarray:
    return np.asarray(x, dtype=np.float64)


def pin_rnea(robot: Robot, q, qd, qdd) -> np.ndarray:
    """Pinocchio ``rnea``: link torques (n,) [Nm], gravity included, no drive terms."""
    model, data = _pin(robot)
    return pin.rnea(model, data, _f64(q), _f64(qd), _f64(qdd)).copy()


def pin_mass_matrix(robot: Robot, q) -> np.ndarray:
    """Pinocchio ``crba`` mass matrix (n, n) [kg m^2], symmetrised (crba fills the upper part)."""
    model, data = _pin(robot)
    M = pin.crba(model, data, _f64(q)).copy()
    return np.triu(M) + np.triu(M, 1).T


def pin_fk(robot: Robot, q):
    """Tool frame pose from Pinocchio: (R (3, 3), p (3,) [m]) in the base frame."""
    model, data = _pin(robot)
    pin.framesForwardKinematics(model, data, _f64(q))
    oMf = data.oMf[model.getFrameId("tool")]
    return oMf.rotation.copy(), oMf.translation.copy()


def pin_frames(robot: Robot, q):
    """Poses of DH frames 1..n from Pinocchio: (R (n, 3, 3), p (n, 3))."""
    model, data = _pin(robot)
    pin.framesForwardKinematics(model, data, _f64(q))
    ids = [model.getFrameId(f"frame{i + 1}") for i in range(robot.n_joints)]
    return (np.stack([data.oMf[k].rotation for k in ids]), np.stack([data.oMf[k].translation for k in ids]))


def pin_jacobian(robot: Robot, q) -> np.ndarray:
    """Tool-point Jacobian (6, n) from Pinocchio, LOCAL_WORLD_ALIGNED: rows [v; w]."""
    model, data = _pin(robot)
    return pin.computeFrameJacobian(
        model, data, _f64(q), model.getFrameId("tool"), pin.ReferenceFrame.LOCAL_WORLD_ALIGNED).copy()


def _mj(robot: Robot, armature: bool = False, damping: bool = False):
    model = _mj_cached(robot, bool(armature), bool(damping))
    return model, mujoco.MjData(model)


def mj_inverse_torque(robot: Robot, q, qd, qdd, armature: bool = False, damping: bool = False) -> np.ndarray:
    """MuJoCo ``mj_inverse`` joint torques (n,) [Nm] of the exported MJCF.

    With ``armature``/``damping`` on, the torque also contains ``(J_m + J_r) n^2 qdd`` and
    ``f_v n^2 qd`` (joint side).
    """
    model, data = _mj(robot, armature, damping)
    data.qpos[:] = _f64(q)
    data.qvel[:] = _f64(qd)
    data.qacc[:] = _f64(qdd)
    mujoco.mj_inverse(model, data)
    return data.qfrc_inverse.copy()


def mj_mass_matrix(robot: Robot, q, armature: bool = False) -> np.ndarray:
    """MuJoCo joint-space inertia (n, n) [kg m^2] of the exported MJCF."""
    model, data = _mj(robot, armature, False)
    data.qpos[:] = _f64(q)
    mujoco.mj_forward(model, data)
    M = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, M)
    return M


def mj_site_pose(robot: Robot, q, site: str = "tool"):
    """World pose of an MJCF site: (R (3, 3), p (3,) [m])."""
    model, data = _mj(robot)
    data.qpos[:] = _f64(q)
    mujoco.mj_kinematics(model, data)
    sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site)
    return data.site_xmat[sid].reshape(3, 3).copy(), data.site_xpos[sid].copy()


def mj_tool_pose(robot: Robot, q):
    """World pose of the MJCF ``tool`` site: (R (3, 3), p (3,) [m])."""
    return mj_site_pose(robot, q, "tool")


def mj_jacobian(robot: Robot, q) -> np.ndarray:
    """MuJoCo ``mj_jacSite`` of the ``tool`` site (6, n), rows [v; w], world axes."""
    model, data = _mj(robot)
    data.qpos[:] = _f64(q)
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "tool")
    jacp, jacr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    mujoco.mj_jacSite(model, data, jacp, jacr, sid)
    return np.concatenate([jacp, jacr])


def random_robot(seed: int = 0) -> Robot:
    """A UR5 with every frame-relevant parameter perturbed, to exercise the general mapping.

    Random DH angle offsets ``dh_theta``, DH lengths and twists, COM positions, full
    (non-diagonal) inertia tensors of random boxes in random orientations, a tool offset
    and a tilted gravity vector. Drive parameters are the UR5's.
    """
    rng = np.random.default_rng(seed)
    base = ur5()
    n = base.n_joints

    def rotation():
        Q, R = np.linalg.qr(rng.normal(size=(3, 3)))
        Q = Q * np.sign(np.diag(R))
        return Q if np.linalg.det(Q) > 0 else -Q

    mass = np.asarray(base.mass) * rng.uniform(0.5, 1.5, n)
    inertia = []
    for m in mass:
        a, b, c = rng.uniform(0.03, 0.4, 3)  # box edges [m]: moments obey the triangle inequality
        box = m / 12.0 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])
        R = rotation()
        inertia.append(R @ box @ R.T)
    g = np.array([0.0, 0.0, -9.81]) + rng.normal(scale=2.0, size=3)
    return dataclasses.replace(
        base,
        dh_a=np.asarray(base.dh_a) + rng.uniform(-0.05, 0.05, n),
        dh_d=np.asarray(base.dh_d) + rng.uniform(-0.05, 0.05, n),
        dh_alpha=np.asarray(base.dh_alpha) + rng.uniform(-0.3, 0.3, n),
        dh_theta=rng.uniform(-np.pi, np.pi, n),
        mass=mass,
        com=np.asarray(base.com) + rng.uniform(-0.05, 0.05, (n, 3)),
        inertia=np.stack(inertia),
        gravity=g,
        tool_offset=rng.uniform(-0.1, 0.1, 3) + np.array([0.0, 0.0, 0.1]),
        name=f"random{seed}",
    )


# ---------------------------------------------------------------------------------------
# The energy model of Boscariol et al. 2020 (Section 2, Eqs. 1-6), written from the paper's
# equations and the drive-term placement of docs/model.md ("Dynamics", "Electrical model and
# energy", "Coulomb friction at rest"), one sample and one joint at a time, in plain Python
# floats. Link torques come from Pinocchio (``pin.rnea``), not from jaxenergy's RNEA. Used by
# tests/test_energy_reference.py and, for figures that were once pinned to the library's own
# output, by tests/test_limits.py, test_paper_tasks.py, test_optimize.py, test_verify.py.


def paper_sign(x: float, rest_speed: float) -> float:
    """sign(x) of Eq. 1's Coulomb term, zero in the dead band |x| <= rest_speed (at rest)."""
    if abs(x) <= rest_speed:
        return 0.0
    return 1.0 if x > 0.0 else -1.0


def paper_motor_sample(robot: Robot, tau_link, qd, qdd, options) -> dict:
    """Eqs. 1-4 at one instant, joint by joint: motor torque, current, voltage, power (n,) each.

    Per joint i, with n = gear ratio, eta = reducer efficiency (Tables 3-4; docs/model.md):
      tau_m = (J_m + J_r) n qdd + f_v n qd + (T_C,motor + T_C,reducer) sign(qd) + load,
      load  = tau_link / (n eta)          (constant efficiency, the default), or, with
              ``directional_efficiency``: tau_link / (n eta) while the motor drives the link
              (tau_link qd >= 0) and tau_link eta / n while the link back-drives the motor;
      I = tau_m / k_t  (Eq. 2),   V = R I + k_b (n qd)  (Eq. 3, motor speed n qd),   W = V I  (Eq. 4).

    ``options``: a ``jaxenergy.electrical.EnergyOptions`` of the exact model (read-only: mode,
    drive.directional_efficiency, drive.rest_speed).
    """
    drive = options.drive
    assert options.temperature is None and drive.sign_eps is None, "the reference is the exact model"
    f = lambda name, i: float(np.asarray(getattr(robot, name))[i])  # noqa: E731
    out = {k: np.zeros(robot.n_joints) for k in ("tau_m", "current", "voltage", "power")}
    for i in range(robot.n_joints):
        n, eta = f("gear_ratio", i), f("reducer_eta", i)
        w, a, tl = float(qd[i]), float(qdd[i]), float(tau_link[i])
        rotor_inertia = f("motor_Jm", i) + f("reducer_Jr", i)     # both quoted at the motor side
        coulomb = f("motor_Tc", i) + f("reducer_Tc", i)           # both at the motor side
        if drive.directional_efficiency and tl * w < 0.0:
            load = tl * eta / n                                   # back-driven: the reducer loss helps
        else:
            load = tl / (n * eta)                                 # driving: the motor pays the loss
        tau_m = rotor_inertia * n * a + f("motor_fv", i) * n * w + coulomb * paper_sign(w, drive.rest_speed) + load
        current = tau_m / f("motor_kt", i)
        voltage = f("motor_R", i) * current + f("motor_kb", i) * (n * w)
        out["tau_m"][i], out["current"][i], out["voltage"][i] = tau_m, current, voltage
        out["power"][i] = voltage * current
    return out


def paper_drawn(power_row, mode: str, return_efficiency: float = 1.0) -> float:
    """Power drawn from the supply at one instant from the per-motor powers (Eq. 5, Section 2).

    "per_motor": only positive motor powers count (no regenerative drives, no sharing: a
    motor's braking power goes to its resistor); "regeneration": the plain sum of Eq. 5;
    "bus": the motors share a bus, the sum is drawn when positive. ``return_efficiency``
    eta_r < 1 (regeneration, bus): a motor's negative power counts at eta_r of its size
    (docs/model.md, "Drive variants").
    """
    if mode == "per_motor":
        assert return_efficiency == 1.0
        total = 0.0
        for w in power_row:
            total += w if w > 0.0 else 0.0
        return total
    total = 0.0
    for w in power_row:
        total += w if w > 0.0 else return_efficiency * w
    if mode == "regeneration":
        return total
    assert mode == "bus", mode
    return total if total > 0.0 else 0.0


def paper_trapezoid(t, values) -> float:
    """Eq. 6's integral by the trapezoidal rule, interval by interval: sum (t_k+1 - t_k)(f_k + f_k+1)/2."""
    total = 0.0
    for k in range(len(t) - 1):
        total += 0.5 * (float(t[k + 1]) - float(t[k])) * (float(values[k]) + float(values[k + 1]))
    return total


def paper_grid(task) -> np.ndarray:
    """The sample times of a task whose dt divides its duration: 0, dt, ..., T (both ends)."""
    steps = int(round(task.duration / task.dt))
    assert abs(steps * task.dt - task.duration) < 1e-12 * task.duration, "dt must divide the duration here"
    return np.linspace(0.0, task.duration, steps + 1)


def paper_link_torques(robot: Robot, q, qd, qdd) -> np.ndarray:
    """(N, n) link torques of a joint trajectory, sample by sample, from Pinocchio's ``rnea``."""
    return np.stack([pin_rnea(robot, q[k], qd[k], qdd[k]) for k in range(len(q))])


def paper_series(robot: Robot, qd, qdd, tau_link, options) -> dict:
    """Eqs. 1-5 along a trajectory: (N, n) tau_m, current, voltage, power and (N,) drawn."""
    rows = [paper_motor_sample(robot, tau_link[k], qd[k], qdd[k], options) for k in range(len(qd))]
    out = {key: np.stack([r[key] for r in rows]) for key in rows[0]}
    out["drawn"] = np.array([paper_drawn(r["power"], options.mode, options.return_efficiency) for r in rows])
    return out


def drive_variants() -> dict:
    """experiments/beyond.py's drive variants (its ``DRIVES``), spelled out again: the
    ``drive_mode`` of a committed row -> its energy options."""
    from jaxenergy.electrical import EnergyOptions

    return {"per_motor": EnergyOptions(), "regeneration": EnergyOptions(mode="regeneration"),
            "regeneration_eta0.7": EnergyOptions(mode="regeneration", return_efficiency=0.7),
            "bus": EnergyOptions(mode="bus")}


def paper_drawn_vectorized(robot: Robot, qd, qdd, tau_link, options) -> np.ndarray:
    """:func:`paper_series`'s drawn power (N,) with each joint's Eqs. 1-5 as NumPy array
    arithmetic over the samples instead of a Python loop (the same formulas, term by term; for
    the thousands of committed rows; tests/test_committed_rows.py checks the two agree)."""
    drive = options.drive
    assert options.temperature is None and drive.sign_eps is None, "the reference is the exact model"
    g = lambda name: np.asarray(getattr(robot, name), dtype=np.float64)  # noqa: E731
    n, eta = g("gear_ratio"), g("reducer_eta")
    w, a, tl = (np.asarray(x, dtype=np.float64) for x in (qd, qdd, tau_link))
    sign = np.where(np.abs(w) <= drive.rest_speed, 0.0, np.sign(w))
    if drive.directional_efficiency:
        load = np.where(tl * w < 0.0, tl * eta / n, tl / (n * eta))
    else:
        load = tl / (n * eta)
    tau_m = (g("motor_Jm") + g("reducer_Jr")) * n * a + g("motor_fv") * n * w \
        + (g("motor_Tc") + g("reducer_Tc")) * sign + load
    current = tau_m / g("motor_kt")
    power = (g("motor_R") * current + g("motor_kb") * (n * w)) * current
    if options.mode == "per_motor":
        return np.maximum(power, 0.0).sum(axis=1)
    total = np.where(power > 0.0, power, options.return_efficiency * power).sum(axis=1)
    return total if options.mode == "regeneration" else np.maximum(total, 0.0)


def paper_energy(robot: Robot, t, q, qd, qdd, options, tau_link=None) -> float:
    """Eq. 6: energy [J] drawn along a sampled joint trajectory on the time grid ``t``."""
    tau_link = paper_link_torques(robot, q, qd, qdd) if tau_link is None else tau_link
    return paper_trapezoid(t, paper_series(robot, qd, qdd, tau_link, options)["drawn"])


# Independent joint rates of a task at constant orientation (its "none" profile): from the
# paper's trapezoidal speed law of the tool (Section 4) and Pinocchio's tool Jacobian, not
# from jaxenergy's differentiated inverse kinematics.


def paper_speed_law(t: float, duration: float, ramp: float):
    """Arc length s, speed and acceleration (s in [0, 1]) of the symmetric trapezoidal law.

    Constant acceleration for ``ramp`` seconds, cruise at 1 / (T - ramp), constant
    deceleration; at a switch instant (to 1e-12 s) the cruise value is taken, the convention
    of docs/model.md ("a grid point that falls on a switch takes the cruise-phase value").
    """
    cruise = 1.0 / (duration - ramp)
    acc = cruise / ramp
    eps = 1e-12
    if t < ramp - eps:
        return 0.5 * acc * t * t, acc * t, acc
    if t <= duration - ramp + eps:
        return cruise * (t - 0.5 * ramp), cruise, 0.0
    r = duration - t
    return 1.0 - 0.5 * acc * r * r, acc * r, -acc


def pin_tool_drift(robot: Robot, q, qd) -> np.ndarray:
    """Classical acceleration [a; alpha] (6,) of the tool frame at qdd = 0 (J' qd), world axes."""
    model, data = _pin(robot)
    pin.forwardKinematics(model, data, _f64(q), _f64(qd), np.zeros(model.nv))
    pin.updateFramePlacements(model, data)
    acc = pin.getFrameClassicalAcceleration(model, data, model.getFrameId("tool"),
                                            pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    return np.concatenate([acc.linear, acc.angular])


def path_joint_rates(robot: Robot, task, t, q):
    """Joint speeds and accelerations (N, n) of a constant-orientation straight-line task.

    At each sample, with u = end - start and the speed law s(t): the tool moves at
    v = s' u with no rotation, so J(q) qd = [s' u; 0] and J(q) qdd = [s'' u; 0] - J'(q, qd) qd
    (Pinocchio's LOCAL_WORLD_ALIGNED tool Jacobian and drift). ``q`` (N, n) are joint angles
    on the path (checked here against Pinocchio's forward kinematics to 1e-9 m).
    """
    u = np.asarray(task.end, float) - np.asarray(task.start, float)
    qd, qdd = np.zeros_like(q), np.zeros_like(q)
    for k, tk in enumerate(t):
        s, sd, sdd = paper_speed_law(float(tk), task.duration, task.ramp)
        _, p = pin_fk(robot, q[k])
        assert np.abs(p - (np.asarray(task.start, float) + s * u)).max() < 1e-9, (k, tk)
        J = pin_jacobian(robot, q[k])
        qd[k] = np.linalg.solve(J, np.concatenate([sd * u, np.zeros(3)]))
        qdd[k] = np.linalg.solve(J, np.concatenate([sdd * u, np.zeros(3)]) - pin_tool_drift(robot, q[k], qd[k]))
    return qd, qdd


def paper_energy_from_q(robot: Robot, task, q, options) -> float:
    """Eq. 6 of a constant-orientation task from its joint angles alone (N, n) [J].

    Joint rates from :func:`path_joint_rates` (speed law + Pinocchio Jacobian), link torques
    from Pinocchio, Eqs. 1-6 from :func:`paper_series`, on :func:`paper_grid`."""
    t = paper_grid(task)
    q = np.asarray(q, dtype=np.float64)
    qd, qdd = path_joint_rates(robot, task, t, q)
    return paper_energy(robot, t, q, qd, qdd, options)
