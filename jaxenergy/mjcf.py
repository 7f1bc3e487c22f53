"""MJCF (MuJoCo XML) export of a standard-DH arm, for MuJoCo, MJX and the viewer.

One body per link (hinge on its local z axis), sites ``frame{i}`` (DH frame i) and ``tool``, the
drive's reflected inertia and viscous friction as joint armature and damping, one gear-1 motor per
joint (``ctrl`` is the joint torque [Nm]); the frame mapping: docs/internals.md. NumPy and
``mujoco`` only; nothing here is traced by JAX.
"""

from __future__ import annotations

import math
import os
from xml.sax.saxutils import quoteattr

import mujoco
import numpy as np

from jaxenergy.results import atomic_write
from jaxenergy.robot import Robot, validate_robot

# Visual capsule radius [m] (looks only; geoms carry no mass or inertia).
_VISUAL_RADIUS = 0.04
# MuJoCo refuses moving bodies whose principal inertias are below mjMINVAL (1e-15), so a
# point-mass (or rod-like) link gets this floor on each principal inertia [kg m^2] through
# <compiler boundinertia>; it leaves any real inertia untouched (UR5 smallest: 9.9e-5).
MIN_INERTIA = 1e-12


def _fmt(x) -> str:
    """Shortest round-trip decimal of a float (so MuJoCo reads back the same double)."""
    x = float(x)
    return "0" if x == 0.0 else repr(x)


def _vec(v) -> str:
    return " ".join(_fmt(x) for x in np.ravel(v))


def _dh_fixed(a: float, d: float, alpha: float, theta: float):
    """Fixed DH pose ``C = Rz(theta) Tz(d) Tx(a) Rx(alpha)``: (R (3, 3), p (3,), quat (4,) wxyz)."""
    ct, st = math.cos(theta), math.sin(theta)
    ca, sa = math.cos(alpha), math.sin(alpha)
    R = np.array([[ct, -st * ca, st * sa], [st, ct * ca, -ct * sa], [0.0, sa, ca]])
    p = np.array([a * ct, a * st, d])
    # quat(Rz(theta)) * quat(Rx(alpha))
    wz, zz = math.cos(theta / 2), math.sin(theta / 2)
    wx, xx = math.cos(alpha / 2), math.sin(alpha / 2)
    quat = np.array([wz * wx, wz * xx, zz * xx, zz * wx])
    return R, p, quat


def _mat_to_quat(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation matrix (MuJoCo's ``mju_mat2Quat``)."""
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=np.float64).reshape(9))
    return q


def _inertial_xml(com: np.ndarray, mass: float, I: np.ndarray) -> str:
    """``<inertial>`` element: ``fullinertia`` when positive definite, else principal axes.

    A singular tensor (point mass, thin rod) is written as ``diaginertia`` in its principal
    frame so that ``boundinertia`` can lift the zero moments to ``MIN_INERTIA``.
    """
    vals, vecs = np.linalg.eigh(I)
    if vals[0] > MIN_INERTIA:
        full = [I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]]
        return f'<inertial pos="{_vec(com)}" mass="{_fmt(mass)}" fullinertia="{_vec(full)}"/>'
    if not np.any(I):
        vals, vecs = np.zeros(3), np.eye(3)
    if np.linalg.det(vecs) < 0:
        vecs[:, 2] = -vecs[:, 2]
    diag = np.clip(vals, 0.0, None)
    quat = _mat_to_quat(vecs)
    return (f'<inertial pos="{_vec(com)}" quat="{_vec(quat)}" mass="{_fmt(mass)}"'
            f' diaginertia="{_vec(diag)}"/>')


def link_placements(robot: Robot):
    """Fixed DH poses ``C_i`` of frame i in the joint-i frame, for every link: a list of n
    tuples (R (3, 3), p (3,) [m], quat (4,) wxyz)."""
    a, d = np.asarray(robot.dh_a, float), np.asarray(robot.dh_d, float)
    alpha, theta = np.asarray(robot.dh_alpha, float), np.asarray(robot.dh_theta, float)
    return [_dh_fixed(a[i], d[i], alpha[i], theta[i]) for i in range(robot.n_joints)]


def link_inertials(robot: Robot):
    """Each link's COM (n, 3) [m] and inertia about the COM (n, 3, 3) [kg m^2] in its joint
    frame (body ``link{i}``)."""
    com = np.asarray(robot.com, float)
    inertia = np.asarray(robot.inertia, float)
    coms, inertias = [], []
    for i, (R, p, _) in enumerate(link_placements(robot)):
        coms.append(p + R @ com[i])
        I = R @ inertia[i] @ R.T
        inertias.append(0.5 * (I + I.T))
    return np.stack(coms), np.stack(inertias)


def drive_armature(robot: Robot) -> np.ndarray:
    """Reflected drive inertia at the joint, ``(J_m + J_r) n^2`` [kg m^2] (Tables 3-4)."""
    n = np.asarray(robot.gear_ratio, float)
    return (np.asarray(robot.motor_Jm, float) + np.asarray(robot.reducer_Jr, float)) * n**2


def drive_damping(robot: Robot) -> np.ndarray:
    """Joint-side viscous friction ``f_v n^2`` [Nm s/rad] from the motor-side ``f_v`` (Table 3)."""
    n = np.asarray(robot.gear_ratio, float)
    return np.asarray(robot.motor_fv, float) * n**2


def to_mjcf(robot: Robot, *, armature: bool = True, damping: bool = True,
            timestep: float = 1e-3, integrator: str = "RK4") -> str:
    """MJCF XML of the arm (see the module docstring for the frame mapping).

    Args:
      robot: parameters (validated first).
      armature: add the reflected drive inertia ``(J_m + J_r) n^2`` to each joint.
      damping: add the joint-side viscous friction ``f_v n^2``.
      timestep: simulation step [s].
      integrator: MuJoCo integrator name ("Euler", "RK4", "implicit", "implicitfast").

    Returns:
      The XML document as a string.
    """
    validate_robot(robot)
    if not timestep > 0:
        raise ValueError(f"timestep = {timestep!r}, expected > 0")
    valid = ("Euler", "RK4", "implicit", "implicitfast")
    if integrator not in valid:
        raise ValueError(f"integrator = {integrator!r}, expected one of {valid}")
    n = robot.n_joints
    placements = link_placements(robot)
    coms, inertias = link_inertials(robot)
    mass = np.asarray(robot.mass, float)
    q_min, q_max = np.asarray(robot.q_min, float), np.asarray(robot.q_max, float)
    arm = drive_armature(robot) if armature else np.zeros(n)
    damp = drive_damping(robot) if damping else np.zeros(n)
    tool_R, tool_p, tool_quat = placements[-1]
    tool_pos = tool_p + tool_R @ np.asarray(robot.tool_offset, float)
    if robot.tool_rotation is not None:  # site "tool": the TCP frame, C_n T_n,tcp
        tool_quat = _mat_to_quat(tool_R @ np.asarray(robot.tool_rotation, float))

    lines = [
        f'<mujoco model={quoteattr(robot.name)}>',
        '  <compiler angle="radian" inertiafromgeom="false" autolimits="false"'
        f' boundinertia="{_fmt(MIN_INERTIA)}"/>',
        f'  <option timestep="{_fmt(timestep)}" integrator="{integrator}" gravity="{_vec(robot.gravity)}">',
        '    <flag contact="disable"/>',
        '  </option>',
        '  <default>',
        # hinge: no spring, no dry friction; limits are recorded but never enforced
        '    <joint type="hinge" axis="0 0 1" limited="false" stiffness="0" frictionloss="0"/>',
        # visual only: no collisions, no mass (inertiafromgeom="false" ignores them anyway)
        f'    <geom type="capsule" size="{_fmt(_VISUAL_RADIUS)}" mass="0" contype="0" conaffinity="0"'
        ' rgba="0.6 0.65 0.7 1"/>',
        '    <site size="0.01" rgba="1 0.3 0.3 1"/>',
        '  </default>',
        '  <worldbody>',
        '    <geom name="base" type="cylinder" size="0.06 0.02" pos="0 0 -0.02" rgba="0.3 0.3 0.3 1"/>',
    ]
    indent = "    "
    for i in range(n):
        _, p, quat = placements[i]
        if i == 0:
            lines.append(f'{indent}<body name="link1">')
        else:
            # body i+1 sits at the fixed DH pose C_i in body i
            _, pp, quatp = placements[i - 1]
            lines.append(f'{indent}<body name="link{i + 1}" pos="{_vec(pp)}" quat="{_vec(quatp)}">')
        indent += "  "
        lines.append(indent + _inertial_xml(coms[i], mass[i], inertias[i]))
        lines.append(
            f'{indent}<joint name="joint{i + 1}" range="{_fmt(q_min[i])} {_fmt(q_max[i])}"'
            f' armature="{_fmt(arm[i])}" damping="{_fmt(damp[i])}"/>')
        # visual link: from joint i along z by d_i to (0, 0, d_i), then by a_i to frame i's origin
        knee = np.array([0.0, 0.0, p[2]])
        for start, end in ((np.zeros(3), knee), (knee, p)):
            if np.linalg.norm(end - start) > 1e-9:
                lines.append(f'{indent}<geom fromto="{_vec(start)} {_vec(end)}"/>')
        lines.append(f'{indent}<site name="frame{i + 1}" pos="{_vec(p)}" quat="{_vec(quat)}"/>')
    lines.append(f'{indent}<site name="tool" pos="{_vec(tool_pos)}" quat="{_vec(tool_quat)}" size="0.015"'
                 ' rgba="0.2 0.8 0.2 1"/>')
    for _ in range(n):
        indent = indent[:-2]
        lines.append(f"{indent}</body>")
    lines += ["  </worldbody>", "  <actuator>"]
    for i in range(n):
        lines.append(f'    <motor name="motor{i + 1}" joint="joint{i + 1}" gear="1" ctrllimited="false"/>')
    lines += ["  </actuator>", "</mujoco>", ""]
    return "\n".join(lines)


def write_mjcf(robot: Robot, path, **kw) -> str:
    """Write :func:`to_mjcf` (``**kw`` forwarded) to ``path`` atomically; returns the path."""
    path = os.fspath(path)
    atomic_write(path, to_mjcf(robot, **kw))
    return path


def mj_model(robot: Robot, **kw):
    """Compiled ``mujoco.MjModel`` of :func:`to_mjcf` (``**kw`` forwarded)."""
    return mujoco.MjModel.from_xml_string(to_mjcf(robot, **kw))
