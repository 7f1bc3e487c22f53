"""Closed-form inverse kinematics of the UR-family arms, all 8 branches (Hawkins 2013).

Source: K. P. Hawkins, "Analytic inverse kinematics for the Universal Robots UR-5/UR-10 arms",
Georgia Tech technical report, 2013. The geometry it assumes is checked by
:func:`validate_ur_geometry` (standard DH, ``a1 = a4 = a5 = a6 = 0``, ``d2 = d3 = 0``, the UR
twists); lengths and offsets are robot leaves, so gradients with respect to them flow. A branch
is a sign triple ``(s1, s5, s3)`` (shoulder, wrist, elbow; :data:`BRANCHES`). Values and
derivatives are finite for every input (guarded ``acos``/``atan2``/square roots), singularities
included; ``valid`` is False only where an ``acos`` argument leaves ``[-1, 1]`` by more than
:func:`reach_tol`. Conventions, singularities and tolerances: docs/ik_notes.md.

One sample per function, scalar (tuple-of-scalars) arithmetic; batch with ``jax.vmap``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxenergy import _algebra as A
from jaxenergy.errors import RobotError
from jaxenergy.robot import Robot

PI = math.pi
TWO_PI = 2.0 * math.pi

# Branch order: shoulder s1 outermost, then wrist s5, then elbow s3; "+1" before "-1".
# Row k is (s1, s5, s3); index k = 4 * (s1 < 0) + 2 * (s5 < 0) + (s3 < 0).
BRANCHES = np.array(
    [[s1, s5, s3] for s1 in (1, -1) for s5 in (1, -1) for s3 in (1, -1)], dtype=np.int32)
BRANCHES.setflags(write=False)


class IKSolution(NamedTuple):
    """All 8 inverse-kinematics branches of one pose."""

    q: jax.Array      # (8, 6) joint angles [rad], wrapped to (-pi, pi]; row k: branch BRANCHES[k]
    valid: jax.Array  # (8,) True where the branch reaches the pose


def reach_tol(dtype) -> float:
    """Tolerance on ``|acos argument| - 1`` before a branch counts as unreachable."""
    return max(1e-9, 10.0 * float(jnp.finfo(dtype).eps))


def singular_tol(dtype) -> float:
    """``|sin theta5|`` at or below which the wrist is treated as singular (theta6 := 0)."""
    return 1e-12 if jnp.finfo(dtype).bits >= 64 else 1e-6


def validate_ur_geometry(robot: Robot, atol: float = 1e-12) -> None:
    """Check in Python (before tracing) that ``robot`` has the UR geometry the IK assumes.

    Raises:
      RobotError: naming the DH entry that differs and the expected value.
    """
    if robot.n_joints != 6:
        raise RobotError(f"robot {robot.name!r}: UR inverse kinematics needs 6 joints, got {robot.n_joints}")
    a = np.asarray(robot.dh_a)
    d = np.asarray(robot.dh_d)
    alpha = np.asarray(robot.dh_alpha)
    expected = [("dh_a", a, i, 0.0) for i in (0, 3, 4, 5)]
    expected += [("dh_d", d, i, 0.0) for i in (1, 2)]
    expected += [("dh_alpha", alpha, i, v) for i, v in enumerate((PI / 2, 0.0, 0.0, PI / 2, -PI / 2, 0.0))]
    for name, arr, i, value in expected:
        if abs(float(arr[i]) - value) > atol:
            raise RobotError(f"robot {robot.name!r}: {name}[{i}] = {float(arr[i])}, UR IK expects {value}")
    for name, arr, i in (("dh_a", a, 1), ("dh_a", a, 2), ("dh_d", d, 5)):
        if float(arr[i]) == 0.0:
            raise RobotError(f"robot {robot.name!r}: {name}[{i}] = 0, UR IK expects a nonzero length")


# ---------------------------------------------------------------------------------------
# NaN-safe scalar primitives (double-where).


def _safe_sqrt(x):
    """sqrt(max(x, 0)) with gradient 0 (not inf/NaN) where x <= 0; NaN stays NaN.

    The guards of this module fall back to ``0 * x`` rather than a constant, so that a NaN
    input (a NaN parameter, pose or robot leaf) propagates to the energy instead of being
    silently replaced by a finite value.
    """
    ok = x > 0
    return jnp.where(ok, jnp.sqrt(jnp.where(ok, x, 1.0)), 0.0 * x)


def _safe_atan2(y, x):
    """atan2(y, x), 0 with zero gradient at y = x = 0."""
    r2 = x * x + y * y
    ok = r2 > 0
    return jnp.where(ok, jnp.arctan2(jnp.where(ok, y, 0.0), jnp.where(ok, x, 1.0)), 0.0 * r2)


def _unit(x, y):
    """``(cos, sin)`` of ``_safe_atan2(y, x)`` without trigonometry: ``(x, y) / |(x, y)|``.

    ``(1, 0)`` (angle 0) where ``x = y = 0``; gradients finite there (double-where).
    """
    r2 = x * x + y * y
    ok = r2 > 0
    inv = jnp.where(ok, jax.lax.rsqrt(jnp.where(ok, r2, 1.0)), 0.0)
    nan0 = 0.0 * r2  # NaN stays NaN (see _safe_sqrt)
    return jnp.where(ok, x * inv, 1.0 + nan0), jnp.where(ok, y * inv, nan0)


def wrap_to_pi(x):
    """Angles wrapped to (-pi, pi] (elementwise, gradient 1).

    Args:
      x: angles [rad], any shape.
    """
    return x - TWO_PI * jnp.ceil((x - PI) / TWO_PI)


def unwrap_near(q, q_ref):
    """The representative ``q + 2 pi k`` (integer k per joint) nearest ``q_ref``.

    Args:
      q: (n,) joint angles [rad]; q_ref: (n,) reference angles [rad].
    """
    return q + TWO_PI * jnp.round((q_ref - q) / TWO_PI)


# ---------------------------------------------------------------------------------------
# The three stages of Hawkins' solution, on tuple-of-scalar vectors.


def _flange_frame(robot: Robot, R_0e, p_0e):
    """Columns x6, y6, z6 and origin o6 of the flange frame from the tool pose.

    ``R_0e`` and ``p_0e`` may be arrays ((3, 3), (3,)) or the equivalent tuples.
    """
    R = A.mat(R_0e)
    p = A.vec(p_0e)
    if robot.tool_rotation is not None:  # flange orientation R_06 = R_0e R_6e^T
        R = A.matmul(R, A.transpose(A.mat(robot.tool_rotation)))
    # o6 = p - R @ tool_offset
    o6 = A.sub(p, A.matvec(R, A.vec(robot.tool_offset)))
    return A.column(R, 0), A.column(R, 1), A.column(R, 2), o6


# Each stage is written once for two arithmetics: plain scalars (the IK itself) and
# second-order Taylor jets along time (``A.J2``: value, d/dt, d2/dt2; the trajectory's qd,
# qdd). The helpers below dispatch on the type at trace time; the values are computed by the
# same operations either way.


def _is_jet(*xs):
    return any(isinstance(x, A.J2) for x in xs)


def _sqrt0(x):
    return A.jet_sqrt0(x) if _is_jet(x) else _safe_sqrt(x)


def _angle(y, x):
    """``_safe_atan2(y, x)`` (a ``J2`` if y or x is one)."""
    theta = _safe_atan2(A.jet_value(y), A.jet_value(x))
    return A.jet_angle(y, x, theta) if _is_jet(y, x) else theta


def _cos_sin(x, y, theta):
    """(cos, sin) of ``theta = _angle(y, x)`` without trigonometry (``J2`` pair for a jet)."""
    c, s = _unit(A.jet_value(x), A.jet_value(y))
    return A.jet_cos_sin(c, s, theta) if _is_jet(theta) else (c, s)


def _select(c, a, b):
    return A.jet_where(c, a, b) if _is_jet(a, b) else jnp.where(c, a, b)


def _clip_unit(x):
    """``clip(x, -1, 1)``; for a jet, derivatives 0 outside (-1, 1)."""
    if _is_jet(x):
        return A.jet_where(jnp.abs(x.v) < 1.0, x, jnp.clip(x.v, -1.0, 1.0))
    return jnp.clip(x, -1.0, 1.0)


def _shoulder(robot: Robot, z6, o6, s1, tol):
    """theta1, its (cos, sin) and its reachability for shoulder sign s1."""
    d4, d6 = robot.dh_d[3], robot.dh_d[5]
    # wrist centre o5 = o6 - d6 z6
    px = o6[0] - d6 * z6[0]
    py = o6[1] - d6 * z6[1]
    r2 = px * px + py * py
    # theta1 = phi + pi/2 + s1 acos(d4/r) = arg((px + i py) (-s1 w + i d4)), w = sqrt(r^2 - d4^2)
    w = _sqrt0(r2 - d4 * d4)
    re = px * (-s1 * w) - py * d4
    im = px * d4 + py * (-s1 * w)
    theta1 = _angle(im, re)
    valid = d4 * d4 <= (1.0 + tol) ** 2 * A.jet_value(r2)
    return theta1, _cos_sin(re, im, theta1), valid


def _wrist(robot: Robot, c1, sn1, x6, y6, z6, o6, s5, sing_tol):
    """theta5, theta6, their (cos, sin), axis x4 and origin o4 for wrist sign s5."""
    d5, d6 = robot.dh_d[4], robot.dh_d[5]
    # z1 = (sin theta1, -cos theta1, 0); z1 . (x6, y6, z6) = (c6 s5, -s6 s5, c5)
    a = sn1 * x6[0] - c1 * x6[1]
    b = sn1 * y6[0] - c1 * y6[1]
    cos5 = sn1 * z6[0] - c1 * z6[1]
    h2 = a * a + b * b
    sin5 = s5 * _sqrt0(h2)
    theta5 = _angle(sin5, cos5)
    # theta6 = atan2(-b / sin5, a / sin5); undefined at sin5 = 0: choose theta6 = 0 there.
    regular = A.jet_value(h2) > sing_tol * sing_tol
    y6a, x6a = _select(regular, -s5 * b, 0.0), _select(regular, s5 * a, 1.0)
    theta6 = _select(regular, _angle(y6a, x6a), 0.0)
    # (cos, sin) of theta6 from the same arguments, without trigonometry (theta6 = 0 if singular)
    c6r, sn6r = _cos_sin(x6a, y6a, theta6)
    c6, sn6 = _select(regular, c6r, 1.0), _select(regular, sn6r, 0.0)
    # x4 = c5 x5 - s5 z5 with x5 = c6 x6 - s6 y6, z5 = z6
    x5 = A.sub(A.scale(c6, x6), A.scale(sn6, y6))
    x4 = A.sub(A.scale(cos5, x5), A.scale(sin5, z6))
    # o4 = o5 - d5 z4 = o6 - d6 z6 + d5 y5 with y5 = s6 x6 + c6 y6
    y5 = A.add(A.scale(sn6, x6), A.scale(c6, y6))
    o4 = A.add(A.sub(o6, A.scale(d6, z6)), A.scale(d5, y5))
    # (cos5, sin5) is a unit vector: (a, b, cos5) are the components of the unit z1 in frame 6
    return theta5, theta6, (cos5, sin5), (c6, sn6), x4, o4


def _elbow(robot: Robot, c1, sn1, x4, o4, s3, tol):
    """theta2, theta3, theta4, their (cos, sin) and elbow reachability for elbow sign s3."""
    a2, a3, d1 = robot.dh_a[1], robot.dh_a[2], robot.dh_d[0]
    # o4 in the plane of frame 1: x1 = (c1, s1, 0), y1 = (0, 0, 1), origin (0, 0, d1)
    X = c1 * o4[0] + sn1 * o4[1]
    Y = o4[2] - d1
    # X + iY = e^{i theta2} (a2 + a3 e^{i theta3});  c3 = (X^2 + Y^2 - a2^2 - a3^2) / (2 a2 a3)
    c3 = (X * X + Y * Y - a2 * a2 - a3 * a3) / (2.0 * a2 * a3)
    valid = jnp.abs(A.jet_value(c3)) <= 1.0 + tol
    cos3 = _clip_unit(c3)
    sin3 = s3 * _sqrt0(1.0 - c3 * c3)
    theta3 = _angle(sin3, cos3)  # (sin3, cos3) never both 0
    # theta2 = arg((X + iY) conj(k)), k = a2 + a3 cos3 + i a3 sin3
    kx = a2 + a3 * cos3
    ky = a3 * sin3
    theta2 = _angle(Y * kx - X * ky, X * kx + Y * ky)
    # theta2 + theta3 + theta4 = angle of x4 in the (x1, y1) plane
    u4, v4 = c1 * x4[0] + sn1 * x4[1], x4[2]
    theta234 = _angle(v4, u4)
    theta4 = theta234 - theta2 - theta3
    # (cos, sin) of theta2, theta3, theta4 without trigonometry (angle-difference formulas)
    c2, s2 = _unit(A.jet_value(X * kx + Y * ky), A.jet_value(Y * kx - X * ky))
    c234, s234 = _unit(A.jet_value(u4), A.jet_value(v4))
    cv3, sv3 = A.jet_value(cos3), A.jet_value(sin3)
    c23, s23 = c2 * cv3 - s2 * sv3, s2 * cv3 + c2 * sv3
    cs4 = (c234 * c23 + s234 * s23, s234 * c23 - c234 * s23)
    return theta2, theta3, theta4, (c2, s2), (cv3, sv3), cs4, valid


def joint_angles(robot: Robot, thetas):
    """q_i = wrap(theta_i - dh_theta_i) as a 6-tuple of scalars."""
    return tuple(wrap_to_pi(th - robot.dh_theta[i]) for i, th in enumerate(thetas))


def ik_solve_branch(robot: Robot, R_0e, p_0e, s1, s5, s3):
    """DH angles ``theta_1..6``, their ``(cos, sin)`` pairs and validity of one branch.

    The tuple-of-scalars core of :func:`ik_branch` (pose as arrays or tuples, signs as
    scalars of the pose's dtype). The ``(cos, sin)`` pairs are normalised ``atan2`` argument
    pairs (no trigonometric call; docs/performance.md). A pose of second-order Taylor jets
    along time (``A.J2`` entries) gives the angles as jets (value, d/dt, d2/dt2; the pairs as
    values): the trajectory's exact qd, qdd.

    Returns:
      thetas: 6-tuple of DH joint angles [rad] (not wrapped); cs: 6-tuple of
      ``(cos theta_i, sin theta_i)``; valid: () bool.
    """
    dtype = jnp.result_type(*[A.jet_value(x) for x in A.vec(p_0e)])
    tol, sing_tol = reach_tol(dtype), singular_tol(dtype)
    x6, y6, z6, o6 = _flange_frame(robot, R_0e, p_0e)
    theta1, cs1, valid1 = _shoulder(robot, z6, o6, s1, tol)
    c1, sn1 = cs1
    theta5, theta6, cs5, cs6, x4, o4 = _wrist(robot, c1, sn1, x6, y6, z6, o6, s5, sing_tol)
    theta2, theta3, theta4, cs2, cs3, cs4, valid3 = _elbow(robot, c1, sn1, x4, o4, s3, tol)
    cs = tuple((A.jet_value(c), A.jet_value(s)) for c, s in (cs1, cs2, cs3, cs4, cs5, cs6))
    return (theta1, theta2, theta3, theta4, theta5, theta6), cs, valid1 & valid3


# ---------------------------------------------------------------------------------------
# Public API.


def ik_branch(robot: Robot, R_0e, p_0e, branch):
    """One closed-form IK branch of a UR-geometry arm (Hawkins 2013).

    Args:
      robot: parameters with UR geometry (see :func:`validate_ur_geometry`).
      R_0e: (3, 3) flange orientation in the base frame (same as :func:`kinematics.fk`).
      p_0e: (3,) tool point in the base frame [m].
      branch: (3,) signs ``(s1, s5, s3)`` in {+1, -1}, e.g. ``BRANCHES[k]``; may be traced.

    Returns:
      q: (6,) joint angles [rad] wrapped to (-pi, pi]; always finite.
      valid: () bool, False where the pose is out of reach for this branch.
    """
    dtype = jnp.result_type(p_0e)
    branch = jnp.asarray(branch).astype(dtype)
    thetas, _, valid = ik_solve_branch(robot, R_0e, p_0e, branch[0], branch[1], branch[2])
    return jnp.stack(joint_angles(robot, thetas)), valid


def ik(robot: Robot, R_0e, p_0e) -> IKSolution:
    """All 8 closed-form IK branches, in the order of :data:`BRANCHES`.

    ``ik_branch`` mapped over the rows of ``BRANCHES`` (one small graph, batched 8 wide;
    docs/ik_notes.md says why).

    Args:
      robot: parameters with UR geometry.
      R_0e: (3, 3) flange orientation in the base frame.
      p_0e: (3,) tool point in the base frame [m].

    Returns:
      IKSolution with ``q`` (8, 6) [rad] wrapped to (-pi, pi] and ``valid`` (8,) bool.
    """
    branches = jnp.asarray(BRANCHES)
    q, valid = jax.vmap(ik_branch, in_axes=(None, None, None, 0))(robot, R_0e, p_0e, branches)
    return IKSolution(q=q, valid=valid)


def nearest_branch(q_all, valid, q_ref):
    """Index of the valid branch nearest ``q_ref`` by wrapped angular distance.

    Distance: ``sum(wrap_to_pi(q - q_ref)^2)``. If no branch is valid, the nearest branch
    overall is returned (check ``valid[index]``).

    Args:
      q_all: (m, n) candidate joint angles [rad] (e.g. ``IKSolution.q``).
      valid: (m,) bool.
      q_ref: (n,) reference joint angles [rad].

    Returns:
      index: () int32.
    """
    dist = jnp.sum(wrap_to_pi(q_all - q_ref[None, :]) ** 2, axis=-1)
    # any wrapped distance is <= n pi^2, so this penalty ranks every valid branch first
    penalty = q_all.shape[-1] * PI * PI + 1.0
    return jnp.argmin(jnp.where(valid, dist, dist + penalty)).astype(jnp.int32)


def track_branches(q_all_path, valid_path, q_ref):
    """Follow one continuous IK solution along a path of poses (``jax.lax.scan``).

    Sample 0 takes the valid branch nearest ``q_ref``; sample i the valid branch nearest the
    joint angles chosen at sample i-1. The chosen angles are unwrapped (``unwrap_near``)
    towards the previous sample (``q_ref`` for sample 0), so ``q_path`` has no 2 pi jumps.

    Args:
      q_all_path: (N, m, n) IK branches along the path [rad] (e.g. ``vmap(ik)`` output).
      valid_path: (N, m) bool.
      q_ref: (n,) joint angles to start from [rad].

    Returns:
      q_path: (N, n) continuous joint angles [rad]; valid: (N,) bool (the chosen branch's
      flag); index: (N,) int32 chosen branch.
    """

    def step(q_prev, inputs):
        q_all, valid = inputs
        index = nearest_branch(q_all, valid, q_prev)
        q = unwrap_near(q_all[index], q_prev)
        return q, (q, valid[index], index)

    q_ref = jnp.asarray(q_ref, dtype=jnp.result_type(q_all_path))
    _, (q_path, valid, index) = jax.lax.scan(step, q_ref, (q_all_path, valid_path))
    return q_path, valid, index
