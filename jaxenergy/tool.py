"""The tool on the flange: its tool centre point (TCP) and its payload, as UR's controller sets them.

A :class:`Tool` is a frozen pytree of the two settings of a UR teach pendant (``set_tcp``,
``set_payload``): the TCP as ``[x, y, z, rx, ry, rz]`` in the flange frame (position [m],
rotation vector [rad]) and the payload's mass, centre of mass and inertia. The tool acts on a
robot through :func:`with_tool`, which returns a new :class:`jaxenergy.robot.Robot`: the
payload lumped into the last link, the TCP as the robot's flange -> TCP transform
(``tool_offset``, ``tool_rotation``). The flange frame is the last DH frame (docs/model.md,
"Tool and payload").
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxenergy.errors import RobotError
from jaxenergy.robot import Robot

Array = Any

_FIELDS = ("tcp", "payload", "payload_com", "payload_inertia")
_SHAPES = {"tcp": (6,), "payload": (), "payload_com": (3,), "payload_inertia": (6,)}
# Largest accepted payload [kg] and |coordinate| of the TCP and payload COM [m]: beyond them a
# value is a typo (the largest UR arm carries 30 kg; a tool reaching 10 m is not a tool).
MAX_PAYLOAD = 1.0e3
MAX_LENGTH = 10.0
# Tolerance on the smallest eigenvalue of the payload inertia [kg m^2] (rounding of a PSD tensor).
PSD_TOL = 1e-12


@dataclasses.dataclass(frozen=True, eq=False)
class Tool:
    """The TCP and payload of a tool on the flange (SI units; every field a pytree leaf)."""

    # (6,) [x, y, z, rx, ry, rz]: TCP position [m] and orientation as a rotation vector [rad]
    # (axis times angle), both in the flange frame (UR set_tcp)
    tcp: Array = (0.0,) * 6
    payload: Array = 0.0               # () payload mass [kg] (UR set_payload)
    payload_com: Array = (0.0,) * 3    # (3,) its centre of mass in the flange frame [m] (UR's CoG)
    # (6,) [Ixx, Iyy, Izz, Ixy, Ixz, Iyz] [kg m^2] about the payload's centre of mass, flange
    # axes; zero: a point mass
    payload_inertia: Array = (0.0,) * 6

    def __post_init__(self):
        # Python numbers and sequences become float64 arrays; arrays and tracers are kept
        for name in _FIELDS:
            value = getattr(self, name)
            if isinstance(value, (tuple, list, int, float)) and not isinstance(value, bool):
                try:
                    object.__setattr__(self, name, np.asarray(value, dtype=np.float64))
                except (TypeError, ValueError):
                    pass  # validate_tool names it


jax.tree_util.register_dataclass(Tool, data_fields=list(_FIELDS), meta_fields=[])

NO_TOOL = Tool()


def _is_traced(x) -> bool:
    return any(isinstance(v, jax.core.Tracer) for v in jax.tree_util.tree_leaves(x))


def validate_tool(tool: Tool, where: str = "tool") -> Tool:
    """Check shapes, finiteness, a non-negative mass and a positive semi-definite inertia.

    Args:
      where: prefix of the message (e.g. ``"task file x.toml: [tool]"``).

    Raises:
      RobotError: one line naming the field, its value and what was expected.
    """
    for name in _FIELDS:
        value = np.asarray(getattr(tool, name), dtype=float)
        if value.shape != _SHAPES[name]:
            raise RobotError(f"{where} {name} has shape {value.shape}, expected {_SHAPES[name]}")
        if not np.all(np.isfinite(value)):
            raise RobotError(f"{where} {name} = {value.tolist()}: expected finite numbers")
    m = float(np.asarray(tool.payload))
    if not 0.0 <= m <= MAX_PAYLOAD:
        raise RobotError(f"{where} payload = {m!r}: expected a mass 0 <= payload <= {MAX_PAYLOAD:g} kg")
    for name, values in (("tcp", np.asarray(tool.tcp, float)[:3]), ("payload_com", np.asarray(tool.payload_com))):
        if np.any(np.abs(values) > MAX_LENGTH):
            raise RobotError(f"{where} {name} = {np.asarray(getattr(tool, name)).tolist()}: "
                             f"expected positions within +/- {MAX_LENGTH:g} m of the flange")
    I = np.asarray(inertia_matrix(np.asarray(tool.payload_inertia, float)))
    if np.linalg.eigvalsh(I)[0] < -PSD_TOL:
        raise RobotError(f"{where} payload_inertia = {np.asarray(tool.payload_inertia).tolist()}: expected a "
                         "positive semi-definite inertia [Ixx, Iyy, Izz, Ixy, Ixz, Iyz] [kg m^2]")
    return tool


def inertia_matrix(six):
    """``[Ixx, Iyy, Izz, Ixy, Ixz, Iyz]`` -> the symmetric (3, 3) tensor (NumPy or JAX)."""
    xp = jnp if _is_traced(six) or isinstance(six, jax.Array) else np
    ixx, iyy, izz, ixy, ixz, iyz = (six[i] for i in range(6))
    return xp.stack([xp.stack([ixx, ixy, ixz]), xp.stack([ixy, iyy, iyz]), xp.stack([ixz, iyz, izz])])


def rotvec_to_matrix(r):
    """Rotation matrix (3, 3) of a rotation vector ``r`` (3,) [rad] (Rodrigues; UR's convention).

    ``R = I + (sin t / t) K + ((1 - cos t) / t^2) K^2`` with ``K = [r]_x``, ``t = |r|``; the
    coefficients take their limits 1 and 1/2 below ``t = 1e-4`` (NaN-safe gradients, double
    ``where``), so a zero vector gives the identity exactly.
    """
    xp = jnp if _is_traced(r) or isinstance(r, jax.Array) else np
    r = xp.asarray(r)
    t2 = r[0] * r[0] + r[1] * r[1] + r[2] * r[2]
    small = t2 < 1e-8
    t = xp.sqrt(xp.where(small, 1.0, t2))
    a = xp.where(small, 1.0 - t2 / 6.0, xp.sin(t) / t)
    b = xp.where(small, 0.5 - t2 / 24.0, (1.0 - xp.cos(t)) / xp.where(small, 1.0, t2))
    zero = 0.0 * r[0]
    K = xp.stack([xp.stack([zero, -r[2], r[1]]), xp.stack([r[2], zero, -r[0]]), xp.stack([-r[1], r[0], zero])])
    return xp.eye(3, dtype=K.dtype) + a * K + b * (K @ K)


def tcp_transform(tool: Tool):
    """Flange -> TCP transform of the tool: (R_flange_tcp (3, 3), p_flange_tcp (3,) [m])."""
    xp = jnp if _is_traced(tool) else np
    tcp = xp.asarray(tool.tcp)
    return rotvec_to_matrix(tcp[3:]), tcp[:3]


def _parallel_axis(d):
    """``|d|^2 I - d d^T`` (the parallel-axis term of a unit mass at offset d)."""
    xp = jnp if _is_traced(d) or isinstance(d, jax.Array) else np
    return xp.dot(d, d) * xp.eye(3, dtype=d.dtype) - xp.outer(d, d)


def lump_payload(robot: Robot, tool: Tool) -> Robot:
    """The robot with the payload lumped into its last link (a new Robot).

    In the last DH frame (= the flange frame): mass ``m = m_n + m_p``; centre of mass
    ``c = c_n + (m_p / m) (c_p - c_n)``; inertia about ``c`` by the parallel-axis theorem,
    ``I = I_n + m_n S(c_n - c) + I_p + m_p S(c_p - c)``, ``S(d) = |d|^2 1 - d d^T``. A zero
    payload leaves the three fields unchanged bit for bit (every added term is an exact zero).
    """
    traced = _is_traced(robot) or _is_traced(tool)
    xp = jnp if traced else np
    mass, com, inertia = (xp.asarray(getattr(robot, f)) for f in ("mass", "com", "inertia"))
    m_p = xp.asarray(tool.payload, dtype=mass.dtype)
    c_p = xp.asarray(tool.payload_com, dtype=mass.dtype)
    I_p = inertia_matrix(xp.asarray(tool.payload_inertia, dtype=mass.dtype))
    m_n, c_n, I_n = mass[-1], com[-1], inertia[-1]
    m = m_n + m_p
    c = c_n + (m_p / m) * (c_p - c_n)
    I = I_n + m_n * _parallel_axis(c_n - c) + I_p + m_p * _parallel_axis(c_p - c)
    if traced:
        mass, com, inertia = mass.at[-1].set(m), com.at[-1].set(c), inertia.at[-1].set(I)
    else:
        mass, com, inertia = mass.copy(), com.copy(), inertia.copy()
        mass[-1], com[-1], inertia[-1] = m, c, I
    return dataclasses.replace(robot, mass=mass, com=com, inertia=inertia)


def _concrete_zero(x) -> bool:
    return not _is_traced(x) and not np.any(np.asarray(x) != 0)


def with_tool(robot: Robot, tool: Tool) -> Robot:
    """The robot carrying ``tool``: payload lumped into the last link, the TCP composed onto the flange.

    The robot's own flange -> TCP transform (``tool_offset``, ``tool_rotation``; e.g. a
    ``tool0`` frame of a URDF) is composed with the tool's: ``T = T_robot @ T_tool``. A
    concrete zero rotation vector keeps ``tool_rotation`` as it is (None: the identity, the
    same program), so a zero tool gives the same robot bit for bit.
    """
    if not _is_traced(tool):
        validate_tool(tool)
    robot = lump_payload(robot, tool)
    traced = _is_traced(robot) or _is_traced(tool)
    xp = jnp if traced else np
    R_ft, p_ft = tcp_transform(tool)
    offset = xp.asarray(robot.tool_offset)
    R_robot = robot.tool_rotation
    offset = offset + (p_ft if R_robot is None else xp.asarray(R_robot) @ p_ft)
    if not _is_traced(tool) and _concrete_zero(np.asarray(tool.tcp)[3:]):
        rotation = R_robot
    else:
        rotation = R_ft if R_robot is None else xp.asarray(R_robot) @ R_ft
    return dataclasses.replace(robot, tool_offset=offset, tool_rotation=rotation)


def tool_to_dict(tool: Tool) -> dict:
    """JSON-ready dict of the tool (the keys of the ``[tool]`` table)."""
    return {name: (float(np.asarray(getattr(tool, name))) if name == "payload"
                   else [float(x) for x in np.asarray(getattr(tool, name))]) for name in _FIELDS}


def is_zero(tool: Tool) -> bool:
    """True if every field of a concrete tool is zero (the bare flange)."""
    return all(_concrete_zero(getattr(tool, name)) for name in _FIELDS)


__all__ = ["NO_TOOL", "Tool", "inertia_matrix", "is_zero", "lump_payload",
           "rotvec_to_matrix", "tcp_transform", "tool_to_dict", "validate_tool", "with_tool"]

