"""Forward kinematics, geometric Jacobian and manipulability of a standard-DH serial arm.

One sample per function: ``q`` is ``(n,)``; batch with ``jax.vmap`` at the call site.
"""

from __future__ import annotations

import jax.numpy as jnp

from jaxenergy import _algebra as A
from jaxenergy.robot import Robot


def dh_transform_cs(a, d, alpha, ct, st):
    """Standard DH transform ``Rz(theta) Tz(d) Tx(a) Rx(alpha)`` as (R rows, p) tuples, from
    ``ct, st = cos(theta), sin(theta)``."""
    ca, sa = A.cis(alpha)  # alpha is a robot constant: computed once, not per fused sample
    zero = jnp.zeros_like(ct * ca)
    R = ((ct, -st * ca, st * sa), (st, ct * ca, -ct * sa), (zero, sa + zero, ca + zero))
    p = (a * ct, a * st, d + zero)
    return R, p


def link_frames(robot: Robot, q):
    """World poses (R_0i, p_0i) of DH frames 1..n as tuples."""
    return link_frames_cs(robot, *_cos_sin(robot, q))


def _cos_sin(robot: Robot, q):
    theta = [robot.dh_theta[i] + q[i] for i in range(robot.n_joints)]
    return [jnp.cos(t) for t in theta], [jnp.sin(t) for t in theta]


def link_frames_cs(robot: Robot, c, s):
    """:func:`link_frames` from ``c[i], s[i] = cos, sin`` of ``theta_i = dh_theta_i + q_i``."""
    frames = []
    R, p = None, None
    for i in range(robot.n_joints):
        Ri, pi = dh_transform_cs(robot.dh_a[i], robot.dh_d[i], robot.dh_alpha[i], c[i], s[i])
        if R is None:
            R, p = Ri, pi
        else:
            p = A.add(p, A.matvec(R, pi))
            R = A.matmul(R, Ri)
        frames.append((R, p))
    return frames


def fk_cs(robot: Robot, c, s):
    """:func:`fk` from cos and sin of ``dh_theta + q`` (n each; no trigonometry)."""
    R, p = link_frames_cs(robot, c, s)[-1]
    p_e = _tool(robot, R, p)
    if robot.tool_rotation is not None:
        R = A.matmul(R, A.mat(robot.tool_rotation))
    return A.mat_to_array(R), A.to_array(p_e)


def _tool(robot: Robot, R, p):
    """Tool centre point position from the flange pose."""
    return A.add(p, A.matvec(R, A.vec(robot.tool_offset)))


def fk_frames(robot: Robot, q):
    """Poses of all DH link frames 1..n in the base frame.

    Args:
      robot: parameters.
      q: (n,) joint angles [rad].

    Returns:
      R_0i: (n, 3, 3) orientations; p_0i: (n, 3) origins [m].
    """
    frames = link_frames(robot, q)
    return (jnp.stack([A.mat_to_array(R) for R, _ in frames]), jnp.stack([A.to_array(p) for _, p in frames]))


def fk(robot: Robot, q):
    """Tool pose in the base frame: flange orientation and tool centre point.

    Args:
      q: (n,) joint angles [rad].

    Returns:
      R_0e: (3, 3) TCP orientation (flange frame n turned by ``robot.tool_rotation``, if set);
      p_0e: (3,) tool point [m].
    """
    return fk_cs(robot, *_cos_sin(robot, q))


def jacobian(robot: Robot, q):
    """Geometric Jacobian of the tool point, base-frame axes.

    Returns:
      J: (6, n); rows 0-2 linear velocity of the tool point [m/s per rad/s],
      rows 3-5 angular velocity [rad/s per rad/s].
    """
    return jacobian_cs(robot, *_cos_sin(robot, q))


def jacobian_cs(robot: Robot, c, s):
    """:func:`jacobian` from cos and sin of ``dh_theta + q`` (n each; no trigonometry)."""
    cols = jacobian_columns(robot, link_frames_cs(robot, c, s))
    return jnp.stack([jnp.stack(col) for col in cols], axis=1)


def jacobian_columns(robot: Robot, frames):
    """:func:`jacobian`'s columns, each a 6-tuple of scalars (linear, angular), from the link
    frames of :func:`link_frames_cs`."""
    R_e, p_e = frames[-1]
    p_e = _tool(robot, R_e, p_e)
    zero = jnp.zeros_like(p_e[0])
    z_prev, o_prev = (zero, zero, zero + 1.0), (zero, zero, zero)
    cols = []
    for i in range(robot.n_joints):
        jv = A.cross(z_prev, A.sub(p_e, o_prev))
        cols.append((*jv, *z_prev))
        R_i, o_prev = frames[i]
        z_prev = A.column(R_i, 2)
    return tuple(cols)


def det_jacobian_ur(robot: Robot, q):
    """``det J`` of a UR-geometry arm in closed form (the arms :mod:`jaxenergy.ik` solves).

    With ``theta_i = q_i + dh_theta_i`` and the UR geometry of
    :func:`jaxenergy.ik.validate_ur_geometry` (``a1 = a4 = a5 = a6 = 0``, ``d2 = d3 = 0``,
    ``alpha = [pi/2, 0, 0, pi/2, -pi/2, 0]``):

        det J = a2 a3 sin(theta3) sin(theta5) (a2 cos(theta2) + a3 cos(theta2 + theta3)
                                               + d5 sin(theta2 + theta3 + theta4))

    The three factors are the three known singularities of the UR arms: elbow
    (``sin theta3 = 0``), wrist (``sin theta5 = 0``) and shoulder (the wrist point on the
    axis of joint 1). It does not depend on d1, d4, d6, the tool offset (a change of
    reference point is a unimodular block-triangular transform of J) or the base pose.
    Verified against ``jnp.linalg.det`` of :func:`jacobian` on random UR-geometry arms and
    configurations to rounding (tests/test_fast_paths.py, docs/performance.md).

    Args:
      q: (6,) joint angles [rad] (array or 6-tuple of scalars).
    """
    th = [q[i] + robot.dh_theta[i] for i in range(6)]
    return det_jacobian_ur_cs(robot, [(jnp.cos(x), jnp.sin(x)) for x in th])


def det_jacobian_ur_cs(robot: Robot, cs):
    """:func:`det_jacobian_ur` from ``cs[i] = (cos theta_i, sin theta_i)`` (angle-sum formulas)."""
    (c2, s2), (c3, s3), (c4, s4), (_, s5) = cs[1], cs[2], cs[3], cs[4]
    a2, a3, d5 = robot.dh_a[1], robot.dh_a[2], robot.dh_d[4]
    c23, s23 = c2 * c3 - s2 * s3, s2 * c3 + c2 * s3
    s234 = s23 * c4 + c23 * s4
    return a2 * a3 * s3 * s5 * (a2 * c2 + a3 * c23 + d5 * s234)


def manipulability_ur(robot: Robot, q):
    """Manipulability ``|det J|`` of a UR-geometry arm, closed form (:func:`det_jacobian_ur`).

    What the trajectory pipeline uses: it already rests on the UR inverse kinematics, so it
    assumes the same geometry. About 10x cheaper than the LU determinant under ``vmap``.
    """
    return jnp.abs(det_jacobian_ur(robot, q))


def manipulability(robot: Robot, q):
    """Yoshikawa manipulability ``m = sqrt(det(J J^T))`` of the tool Jacobian (Eq. 9).

    For a 6-joint arm ``m = |det J|`` exactly, which keeps the gradient finite at
    singularities. For other joint counts a NaN-safe square root is used. Any arm; the
    closed form of a UR-geometry arm is :func:`manipulability_ur` (what the pipeline uses
    through its IK, :func:`jaxenergy.trajectory.ik_strategy`).
    """
    J = jacobian(robot, q)
    if robot.n_joints == 6:
        return jnp.abs(jnp.linalg.det(J))
    g = jnp.linalg.det(J @ J.T)
    positive = g > 0
    return jnp.where(positive, jnp.sqrt(jnp.where(positive, g, 1.0)), 0.0)
