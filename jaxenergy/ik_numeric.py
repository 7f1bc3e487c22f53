"""Numerical inverse kinematics of any 6-joint arm: Newton along the path, derivatives by the IFT.

For arms without the UR closed form (:mod:`jaxenergy.ik`), the ``"numeric"`` entry of
:data:`jaxenergy.trajectory.IK_STRATEGIES`. :func:`solve_start` finds the start configuration
from the task's IK reference at t = 0 (it fixes the branch); :func:`solve_path` follows the
path from it once per motion (a ``lax.scan`` over evenly spaced knots); :func:`seed_inverse`
interpolates that table at a sample's time (a warm start, no gradient); :func:`solve_pose`
polishes by chord steps (each iterate's cos/sin by angle sums from the seed's), with
derivatives by the IFT (``dq = -J^-1 (de/dx) dx``); :func:`joint_rates`: qd, qdd by ``J^-1``;
:func:`track` is per-sample continuation from t = 0 (the table's reference). A sample whose
residual exceeds :func:`residual_tol` is not ``valid``. The method in full: docs/ik_notes.md,
"Arms without the closed form".

One sample per function; batch with ``jax.vmap`` at the call site.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxenergy import _algebra as A
from jaxenergy.errors import IKConvergenceError
from jaxenergy.kinematics import fk, fk_cs, jacobian, jacobian_columns, jacobian_cs, link_frames_cs, tool_frame
from jaxenergy.robot import Robot

# Intervals of the path table (solve_path) and corrections per knot (each after a
# Newton-Schulz update of the carried inverse); chord steps per sample from the table's
# interpolated seed (solve_pose).
PATH_KNOTS = 64
PATH_STEPS = 2
POLISH_STEPS = 2
# Iterative-refinement steps of qd, qdd and the IFT tangents with the seed's inverse Jacobian.
RATE_REFINE = 2
# Rows of the path table's second axis (solve_path): q, qd, cos and sin of dh_theta + q,
# J^-1 (6 rows) and its time derivative (6 rows).
TABLE_Q, TABLE_QD, TABLE_COS, TABLE_SIN, TABLE_JINV, TABLE_JINV_D = 0, 1, 2, 3, 4, 10
# Largest |q - seed| [rad] of a solution: the chord steps' cos/sin polynomials are exact to
# rounding within it (_cos_sin_poly with SEED_TERMS terms).
SEED_RANGE = 0.05
SEED_TERMS = 4
# Continuation steps from t = 0 to one sample and Newton corrections per step (track).
TRACK_STEPS = 16
TRACK_NEWTON = 2
# The damped solve from the IK reference: at most START_ITERATIONS steps of at most
# START_MAX_STEP [rad], ended by a step below START_STEP_TOL [rad].
START_ITERATIONS = 60
START_MAX_STEP = 0.5
START_STEP_TOL = 1e-13


def residual_tol(dtype) -> float:
    """Largest residual norm [m, rad] that counts as converged."""
    return 1e-9 if jnp.dtype(dtype) == jnp.float64 else 1e-4


def pose_residual(robot: Robot, q, R_t, p_t):
    """(6,) pose error of ``q`` against the target (R_t (3, 3), p_t (3,)); zero at the target.

    Rows 0-2: tool point minus target [m]; rows 3-5: the small rotation from the target to
    the flange orientation [rad] (``1/2 sum_k r*_k x r_k``), so ``de/dq = J`` at a solution.
    """
    R, p = fk(robot, q)
    return jnp.stack(_pose_error(A.mat(R), A.vec(p), A.mat(R_t), A.vec(p_t)))


def _pose_error(R, p, R_t, p_t):
    """:func:`pose_residual` on tuples: (R, p) the tool pose, (R_t, p_t) the target."""
    er = (0.0, 0.0, 0.0)
    for k in range(3):
        er = A.add(er, A.cross(A.column(R_t, k), A.column(R, k)))
    return (*A.sub(p, p_t), *A.scale(0.5, er))


def _newton(robot: Robot, q, R_t, p_t, max_step=None):
    e = pose_residual(robot, q, R_t, p_t)
    dq = jnp.linalg.solve(jacobian(robot, q), e)
    if max_step is not None:
        dq = _limit(dq, max_step)
    q_new = q - dq
    # a singular step (non-finite) keeps the last iterate; the residual then flags it
    return jnp.where(jnp.all(jnp.isfinite(q_new)), q_new, q)


def _limit(dq, max_step):
    norm = jnp.sqrt(jnp.sum(dq * dq))
    return dq * jnp.minimum(1.0, max_step / jnp.maximum(norm, max_step * 1e-12))


def inverse_det(A):
    """(inverse (n, n), determinant ()) of a small square matrix by Gauss-Jordan elimination
    with partial pivoting, unrolled: elementwise work that ``jax.vmap`` batches into fused
    loops (no per-matrix LAPACK call). A singular matrix gives non-finite entries."""
    n = A.shape[0]
    idx = jnp.arange(n)
    M = jnp.concatenate([A, jnp.eye(n, dtype=A.dtype)], axis=1)
    det = jnp.ones((), A.dtype)
    for k in range(n):
        col = jnp.where(idx >= k, jnp.abs(M[:, k]), -1.0)
        is_p = idx == jnp.argmax(col)
        row_p = jnp.sum(jnp.where(is_p[:, None], M, 0.0), axis=0)
        swapped = jnp.any(is_p & (idx != k))
        M = jnp.where((idx == k)[:, None], row_p[None, :], jnp.where(is_p[:, None], M[k][None, :], M))
        pivot = row_p[k]
        det = det * jnp.where(swapped, -pivot, pivot)
        row_k = M[k] / pivot
        M = jnp.where((idx == k)[:, None], row_k[None, :], M - M[:, k:k + 1] * row_k[None, :])
    return M[:, n:], det


def det6(M):
    """Determinant of a 6x6 matrix given as row tuples of scalars, by Laplace expansion along
    rows 0-2 (20 products of 3x3 minors, each from 2x2 minors): elementwise, no pivoting."""
    def minors3(r0, r1, r2):
        m2 = {(b, c): r1[b] * r2[c] - r1[c] * r2[b] for b in range(6) for c in range(b + 1, 6)}
        return {(a, b, c): r0[a] * m2[b, c] - r0[b] * m2[a, c] + r0[c] * m2[a, b]
                for a in range(6) for b in range(a + 1, 6) for c in range(b + 1, 6)}

    top, bottom = minors3(*M[:3]), minors3(*M[3:])
    det = 0.0
    for S, m in top.items():
        rest = tuple(j for j in range(6) if j not in S)
        term = m * bottom[rest]
        det = det + term if (3 + sum(S)) % 2 == 0 else det - term
    return det


def _cos_sin_poly(d, terms=8):
    """``(cos d, sin d)`` by their Taylor polynomials to d^(2 terms) and d^(2 terms + 1)
    (Horner), no libm call: exact to rounding for ``|d| <= pi/4`` with 8 terms (the next term
    is below 2e-18), for ``|d| <= SEED_RANGE`` with ``SEED_TERMS`` (below 3e-20)."""
    x = d * d
    c = s = 1.0
    for k in range(terms, 0, -1):
        c = 1.0 - x * (1.0 / ((2 * k - 1) * (2 * k))) * c
        s = 1.0 - x * (1.0 / ((2 * k) * (2 * k + 1))) * s
    return c, d * s


def _cos_sin(robot: Robot, q):
    th = robot.dh_theta + q
    return jnp.cos(th), jnp.sin(th)


def _one(x):
    """A runtime 1.0 of x's dtype that XLA cannot fold (2 where x is NaN; x / 2 stays NaN)."""
    return jax.lax.stop_gradient(jnp.where(x == x, 1.0, 2.0).astype(jnp.result_type(x)))


@jax.custom_jvp
def _store1(x):
    return x / _one(x)


@_store1.defjvp
def _store1_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    return _store1(x), dx


def _stored(x):
    """``x`` (a scalar array or nested tuples of them), computed once and stored: divided by a
    runtime 1.0, so that XLA:CPU counts it expensive and does not recompute it in every fused
    loop that reads it (docs/performance.md, "What the profile showed"); the identity."""
    if isinstance(x, (tuple, list)):
        return type(x)(_stored(y) for y in x)
    return _store1(x)


def _dot(a, b):
    out = a[0] * b[0]
    for x, y in zip(a[1:], b[1:]):
        out = out + x * y
    return out


def _matvec(M, v):
    return tuple(_dot(row, v) for row in M)


def _rows(cols):
    return tuple(zip(*cols))


def _mat(M):
    return tuple(tuple(M[i, j] for j in range(M.shape[1])) for i in range(M.shape[0]))


class Seed(NamedTuple):
    """A sample's warm start from the path table (:func:`seed_at`), tuples of scalars.

    Attributes:
      q: (6) the interpolated solution [rad]; J_inv: 6 rows of 6, the interpolated ``J^-1``.
      c, s: (6) cos, sin of ``dh_theta + q`` (every iterate's by the angle sums from these).
    """

    q: tuple
    J_inv: tuple
    c: tuple
    s: tuple


def _turn(c0, s0, q0, q, terms, dth=None):
    """cos, sin of ``theta0 + (q - q0)`` from ``c0, s0`` of theta0 by the angle sums."""
    out_c, out_s = [], []
    for i in range(len(q)):
        d = q[i] - q0[i] if dth is None else q[i] - q0[i] + dth[i]
        cd, sd = _cos_sin_poly(d, terms)
        out_c.append(c0[i] * cd - s0[i] * sd)
        out_s.append(s0[i] * cd + c0[i] * sd)
    return tuple(out_c), tuple(out_s)


def cos_sin(robot: Robot, seed: Seed, q):
    """cos, sin (6-tuples) of ``dh_theta + q`` by the angle sums from the seed's (Taylor
    polynomials of the difference, exact to rounding within ``SEED_RANGE`` of it; no libm
    call). The derivative with respect to ``q`` and ``robot.dh_theta`` is exact."""
    dth = robot.dh_theta - jax.lax.stop_gradient(robot.dh_theta)  # zero, with the offsets' tangent
    return _turn(seed.c, seed.s, seed.q, q, SEED_TERMS, dth)


def _tool_error(robot: Robot, c, s, R_t, p_t):
    return _pose_error(*tool_frame(robot, *link_frames_cs(robot, c, s)[-1]), R_t, p_t)


def _refine(M, J, b):
    """``J^-1 b`` by ``RATE_REFINE`` steps of iterative refinement ``x <- x + M (b - J x)``
    from ``M b`` (M an approximate inverse; tuples)."""
    x = _matvec(M, b)
    for _ in range(RATE_REFINE):
        r = tuple(bi - ji for bi, ji in zip(b, _matvec(J, x)))
        x = tuple(xi + di for xi, di in zip(x, _matvec(M, r)))
    return x


def _finite(q):
    ok = jnp.isfinite(q[0])
    for x in q[1:]:
        ok = ok & jnp.isfinite(x)
    return ok


def solve_pose(robot: Robot, R_t, p_t, seed: Seed):
    """Joint angles (6-tuple) [rad] reaching the pose (R_t row tuples, p_t 3-tuple) from
    ``seed`` (:func:`seed_at`) by ``POLISH_STEPS`` chord (simplified Newton) steps with the
    seed's ``J^-1``, the residual evaluated at every iterate (cos, sin by :func:`cos_sin`);
    from a seed within ~1e-3 rad each step gains that factor, so the result is converged to
    rounding. Derivatives with respect to the pose and the robot's parameters by the implicit
    function theorem (module docstring); none with respect to the seed."""
    return _chord(robot, R_t, p_t, jax.lax.stop_gradient(seed))


@jax.custom_jvp
def _chord(robot: Robot, R_t, p_t, seed):
    q = seed.q
    for _ in range(POLISH_STEPS):
        dq = _matvec(seed.J_inv, _tool_error(robot, *cos_sin(robot, seed, q), R_t, p_t))
        q_new = tuple(x - d for x, d in zip(q, dq))
        # a singular step (non-finite) keeps the last iterate; the residual then flags it
        ok = _finite(q_new)
        q = _stored(tuple(jnp.where(ok, a, b) for a, b in zip(q_new, q)))
    return q


@_chord.defjvp
def _chord_jvp(primals, tangents):
    robot, R_t, p_t, seed = primals
    d_robot, dR, dp, _ = tangents
    q = _chord(robot, R_t, p_t, seed)
    c, s = cos_sin(robot, seed, q)
    _, de = jax.jvp(lambda r, R, p: _tool_error(r, *cos_sin(r, seed, q), R, p), (robot, R_t, p_t), (d_robot, dR, dp))
    J = _rows(jacobian_columns(robot, link_frames_cs(robot, c, s)))
    return q, tuple(-x for x in _refine(seed.J_inv, J, de))


def converged(robot: Robot, q, R_t, p_t, cs=None):
    """() bool: ``q`` reaches the pose within :func:`residual_tol` and is finite; ``cs``:
    optional ``(cos, sin)`` of ``dh_theta + q`` ((n,) each), used in place of trigonometry."""
    if cs is None:
        e = pose_residual(robot, q, R_t, p_t)
    else:
        R, p = fk_cs(robot, *cs)
        e = jnp.stack(_pose_error(A.mat(R), A.vec(p), A.mat(R_t), A.vec(p_t)))
    return jnp.all(jnp.isfinite(q)) & (jnp.max(jnp.abs(e)) <= residual_tol(q.dtype))


def solve_start(robot: Robot, R_t, p_t, q_ref):
    """Start configuration (6,) [rad]: damped Newton from ``q_ref`` to the pose.

    Steps are limited to ``START_MAX_STEP`` rad, so the solution is the one the reference
    leads to (its branch); they end once a step is below ``START_STEP_TOL`` (at most
    ``START_ITERATIONS``). No derivative (a warm start; the pipeline solves every sample
    again with :func:`solve_pose`).
    """
    R_t, p_t, q_ref = (jax.lax.stop_gradient(x) for x in (R_t, p_t, q_ref))
    robot = jax.lax.stop_gradient(robot)

    def body(state):
        k, q, _ = state
        q_new = _newton(robot, q, R_t, p_t, START_MAX_STEP)
        return k + 1, q_new, jnp.max(jnp.abs(q_new - q))

    def cond(state):
        k, _, step = state
        return (k < START_ITERATIONS) & (step > START_STEP_TOL)

    inf = jnp.asarray(jnp.inf, q_ref.dtype)
    return jax.lax.while_loop(cond, body, (jnp.zeros((), jnp.int32), q_ref, inf))[1]


def track(robot: Robot, pose_fn, q0, t):
    """Warm start (6,) at time ``t`` by continuation from ``q0`` at t = 0 (module docstring).

    Args:
      pose_fn: ``tau -> (R (3, 3), p (3,))`` the target pose along the path.
      q0: (6,) start configuration (:func:`solve_start`).
      t: () time [s].
    """
    robot, q0, t = (jax.lax.stop_gradient(x) for x in (robot, q0, t))
    taus = t * (jnp.arange(TRACK_STEPS, dtype=t.dtype) + 1) / TRACK_STEPS
    return jax.lax.stop_gradient(_follow(robot, pose_fn, q0, taus, TRACK_NEWTON)[0][-1])


def _schulz(X, J):
    """One Newton-Schulz step ``X (2 I - J X)`` towards ``J^-1`` (the error squares)."""
    return 2.0 * X - X @ (J @ X)


def _follow(robot: Robot, pose_fn, q0, taus, steps):
    """q and an approximate ``J^-1`` there at every ``taus[j]`` (one ``lax.scan``): from the
    secant prediction ``2 q_j - q_(j-1)`` (q0 twice at the start), ``steps`` corrections, each
    a Newton-Schulz step of the carried inverse to the iterate's Jacobian, then a step
    ``-J^-1 e`` limited to ``START_MAX_STEP`` rad (the start's inverse by LAPACK)."""
    def step(carry, tau):
        q_prev, q, X = carry
        R, p = pose_fn(tau)
        x = 2.0 * q - q_prev
        for _ in range(steps):
            c, s = _cos_sin(robot, x)
            X = _schulz(X, jacobian_cs(robot, c, s))
            Rx, px = fk_cs(robot, c, s)
            e = jnp.stack(_pose_error(A.mat(Rx), A.vec(px), A.mat(R), A.vec(p)))
            x_new = x - _limit(X @ e, START_MAX_STEP)
            x = jnp.where(jnp.all(jnp.isfinite(x_new)), x_new, x)
        return (q, x, X), (x, X)

    X0 = jnp.linalg.inv(jacobian(robot, q0))
    return jax.lax.scan(step, (q0, q0, X0), taus)[1]


def solve_path(robot: Robot, pose_fn, q0, duration):
    """Path table (PATH_KNOTS + 1, 16, 6) at ``tau_j = j duration / PATH_KNOTS``: per knot the
    solution q [rad] and qd [rad/s] (rows ``TABLE_Q``, ``TABLE_QD``), cos and sin of
    ``dh_theta + q`` (``TABLE_COS``, ``TABLE_SIN``), ``J^-1`` there (6 rows from
    ``TABLE_JINV``) and its time derivative ``-J^-1 J' J^-1`` (6 rows from ``TABLE_JINV_D``).

    One ``lax.scan`` along the knots from the start configuration ``q0`` (:func:`_follow`:
    secant prediction, ``PATH_STEPS`` corrections with a Newton-Schulz-updated inverse, steps
    limited to ``START_MAX_STEP`` rad, so the table stays on the start's branch), then one
    more Newton-Schulz step of every knot's inverse at its q, and qd = ``J^-1 [p'; w]`` from
    the pose's time derivative (``jax.jvp`` of ``pose_fn``). No derivative (warm starts;
    every sample is solved again by :func:`solve_pose`).

    Args:
      pose_fn: ``tau -> (R (3, 3), p (3,))`` the target pose along the path.
      q0: (6,) start configuration (:func:`solve_start`).
      duration: () the path's duration [s].
    """
    robot, q0, duration = (jax.lax.stop_gradient(x) for x in (robot, q0, duration))
    taus = duration * jnp.arange(PATH_KNOTS + 1, dtype=q0.dtype) / PATH_KNOTS
    q, X = _follow(robot, pose_fn, q0, taus, PATH_STEPS)

    def knot(tau, q, X):
        c, s = _cos_sin(robot, q)
        X = _schulz(X, jacobian_cs(robot, c, s))
        (R, p), (Rd, pd) = jax.jvp(pose_fn, (tau,), (jnp.ones_like(tau),))
        qd = X @ jnp.concatenate([pd, jnp.stack(_vee(_mul_t(A.mat(Rd), A.mat(R))))])
        _, Jd = jax.jvp(lambda a, b: jacobian_cs(robot, a, b), (c, s), (-s * qd, c * qd))
        return jnp.concatenate([q[None], qd[None], c[None], s[None], X, -X @ Jd @ X])

    return jax.lax.stop_gradient(jax.vmap(knot)(taus, q, X))


def seed_at(table, t, duration) -> Seed:
    """The warm start of the sample at time ``t`` [s]: the path table's q and inverse
    Jacobians (:func:`solve_path`) by cubic Hermite interpolation between the two knots around
    ``t`` (clamped to the path; their time derivatives from the table), its cos, sin by the
    angle sums from the left knot's; no gradient."""
    table, t, duration = (jax.lax.stop_gradient(x) for x in (table, t, duration))
    m = table.shape[0] - 1
    u = jnp.clip(t / duration * m, 0.0, float(m))
    j = jnp.clip(jnp.floor(u), 0, m - 1).astype(jnp.int32)
    w = u - j
    h = duration / m
    a, b = _mat(table[j]), _mat(table[j + 1])
    v = 1.0 - w
    h00, h10, h01, h11 = (1.0 + 2.0 * w) * v * v, h * w * v * v, w * w * (3.0 - 2.0 * w), -h * w * w * v

    def hermite(r, rd):
        return tuple(h00 * x0 + h10 * d0 + h01 * x1 + h11 * d1 for x0, d0, x1, d1 in zip(a[r], a[rd], b[r], b[rd]))

    q = _stored(hermite(TABLE_Q, TABLE_QD))
    J_inv = _stored(tuple(hermite(TABLE_JINV + i, TABLE_JINV_D + i) for i in range(6)))
    c, s = _stored(_turn(a[TABLE_COS], a[TABLE_SIN], a[TABLE_Q], q, 8))
    return Seed(q, J_inv, c, s)


def _vee(S):
    return tuple(0.5 * (S[i][j] - S[j][i]) for i, j in ((2, 1), (0, 2), (1, 0)))


def _mul_t(X, Y):
    """X @ Y.T of 3x3 row tuples."""
    return tuple(tuple(A.dot(X[i], Y[j]) for j in range(3)) for i in range(3))


def joint_motion(robot: Robot, table, duration, t, R, p):
    """The joint motion at time ``t`` [s] from the path table (:func:`solve_path`).

    Args:
      R: the tool orientation, 3 rows of 3 ``A.J2`` Taylor jets in t; p: 3 ``A.J2`` (the tool
        point [m]).

    Returns:
      q, qd, qdd (6-tuples) [rad, rad/s, rad/s^2], cs: ``(cos, sin)`` 6-tuples of
      ``dh_theta + q``, valid: () bool (finite, residual within :func:`residual_tol`).
      qd, qdd by ``RATE_REFINE`` refinement steps with the seed's ``J^-1`` against J at q:
      ``J qd = [p'; w]``, ``J qdd = [p''; w'] - J' qd``.
    """
    Rv, Rd, Rdd = (tuple(tuple(getattr(x, k) for x in row) for row in R) for k in ("v", "d", "dd"))
    pv, pd, pdd = (tuple(getattr(x, k) for x in p) for k in ("v", "d", "dd"))
    seed = seed_at(table, t, duration)
    q = solve_pose(robot, Rv, pv, seed)
    c, s = _stored(cos_sin(robot, seed, q))
    frames = link_frames_cs(robot, c, s)
    e = _pose_error(*tool_frame(robot, *frames[-1]), Rv, pv)
    tol = residual_tol(jnp.result_type(q[0]))
    valid = _finite(q)
    for x in e:
        valid = valid & (jnp.abs(x) <= tol)
    for x, x0 in zip(q, seed.q):  # the angle sums' range
        valid = valid & (jnp.abs(x - x0) <= SEED_RANGE)
    J = _rows(jacobian_columns(robot, frames))
    w = _vee(_mul_t(Rd, Rv))
    wd = _vee(tuple(tuple(a + b for a, b in zip(r1, r2)) for r1, r2 in zip(_mul_t(Rdd, Rv), _mul_t(Rd, Rd))))
    qd = _stored(_refine(seed.J_inv, J, (*pd, *w)))
    # J' qd along theta' = qd: cos' = -sin qd, sin' = cos qd
    _, Jd_qd = jax.jvp(lambda a, b: _matvec(_rows(jacobian_columns(robot, link_frames_cs(robot, a, b))), qd),
                       (c, s), (tuple(-x * y for x, y in zip(s, qd)), tuple(x * y for x, y in zip(c, qd))))
    qdd = _stored(_refine(seed.J_inv, J, tuple(a - b for a, b in zip((*pdd, *wd), Jd_qd))))
    return q, qd, qdd, (c, s), valid


def manipulability_cs(robot: Robot, c, s):
    """``|det J|`` (Yoshikawa's m of a 6-joint arm) from cos, sin of ``dh_theta + q``
    (6-tuples), by :func:`det6`."""
    return jnp.abs(det6(_rows(jacobian_columns(robot, link_frames_cs(robot, c, s)))))


__all__ = ["IKConvergenceError", "Seed", "converged", "cos_sin", "det6", "inverse_det", "joint_motion", "manipulability_cs",
           "pose_residual", "residual_tol", "seed_at", "solve_path", "solve_pose", "solve_start", "track"]
