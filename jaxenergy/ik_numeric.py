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

import jax
import jax.numpy as jnp

from jaxenergy.errors import IKConvergenceError
from jaxenergy.kinematics import fk, fk_cs, jacobian, jacobian_columns, jacobian_cs, link_frames_cs
from jaxenergy.robot import Robot

# Intervals of the path table (solve_path) and corrections per knot (each after a
# Newton-Schulz update of the carried inverse); chord steps per sample from the table's
# interpolated seed (solve_pose).
PATH_KNOTS = 64
PATH_STEPS = 2
POLISH_STEPS = 5
# Iterative-refinement steps of qd, qdd with the seed's inverse Jacobian (joint_rates).
RATE_REFINE = 5
# Rows of the path table's second axis (solve_path).
TABLE_Q, TABLE_JINV = 0, 1
# Continuation steps from t = 0 to one sample and corrections per step (track).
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
    return _pose_error(*fk(robot, q), R_t, p_t)


def _pose_error(R, p, R_t, p_t):
    c = jnp.unstack(jnp.cross(R_t.T, R.T))  # rows r*_k x r_k; their sum written out (no batched reduction)
    return jnp.concatenate([p - p_t, 0.5 * (c[0] + c[1] + c[2])])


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
        term = m * bottom[tuple(j for j in range(6) if j not in S)]
        det = det + term if sum(S) % 2 == 1 else det - term  # sign (-1)^(0+1+2 + sum S)
    return det


def manipulability_cs(robot: Robot, c, s):
    """``|det J|`` (Yoshikawa's m of a 6-joint arm) from cos, sin of ``dh_theta + q`` (n-tuples
    of scalars; no trigonometry), by :func:`det6` of the Jacobian's columns."""
    cols = jacobian_columns(robot, link_frames_cs(robot, c, s))
    return jnp.abs(det6(tuple(zip(*cols))))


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


def _mv(M, v):
    """``M @ v`` for a small matrix (m, k) and vector (k,) as a fixed sum of scaled columns
    (elementwise: ``jax.vmap`` fuses it into the surrounding loop, where a ``dot`` would be
    one library call per batch, its operands transposed and stored for it). ``jnp.unstack``
    traces in less than half the time of indexing column by column."""
    cols, xs = jnp.unstack(M, axis=1), jnp.unstack(v)
    out = cols[0] * xs[0]
    for c, x in zip(cols[1:], xs[1:]):
        out = out + c * x
    return out


def _mm(A, B):
    """``A @ B`` of small matrices by :func:`_mv` of each column of ``B``."""
    return jnp.stack([_mv(A, b) for b in jnp.unstack(B, axis=1)], axis=1)


def _cos_sin_poly(d):
    """``(cos d, sin d)`` by their Taylor polynomials to d^16 and d^17 (Horner): exact to
    rounding for ``|d| <= pi/4`` (the next term is below 2e-18), no libm call."""
    x = d * d
    c = s = 1.0
    for k in range(8, 0, -1):
        c = 1.0 - x * (1.0 / ((2 * k - 1) * (2 * k))) * c
        s = 1.0 - x * (1.0 / ((2 * k) * (2 * k + 1))) * s
    return c, d * s


def guess_inverse(robot: Robot, q_guess):
    """cos, sin of ``dh_theta + q_guess`` ((n,) each) and ``J^-1`` (n, 6) there: the chord
    steps' matrix (:func:`solve_pose`), and the approximate inverse of :func:`joint_rates`."""
    c, s = _cos_sin(robot, q_guess)
    return c, s, inverse_det(jacobian_cs(robot, c, s))[0]


def _cos_sin(robot: Robot, q):
    th = robot.dh_theta + q
    return jnp.cos(th), jnp.sin(th)


def solve_pose(robot: Robot, R_t, p_t, q_guess, J_inv=None):
    """Joint angles (6,) [rad] reaching the pose (R_t, p_t) near ``q_guess`` (chord steps).

    ``POLISH_STEPS`` chord (simplified Newton) steps: ``J_inv`` (default: the Jacobian at
    ``q_guess`` inverted once) reused, the residual evaluated at every iterate; from a seed
    within ~1e-3 rad each step gains that factor, so the result is converged to rounding.
    Derivatives with respect to the pose and the robot's parameters by the implicit function
    theorem (module docstring); none with respect to ``q_guess`` or ``J_inv``.
    """
    if J_inv is None:
        J_inv = guess_inverse(robot, q_guess)[2]
    return _chord(robot, R_t, p_t, q_guess, jax.lax.stop_gradient(J_inv))


@jax.custom_jvp
def _chord(robot: Robot, R_t, p_t, q_guess, J_inv):
    c0, s0 = _cos_sin(robot, q_guess)

    def step(_, q):
        # cos, sin of the iterate from the guess's by the angle sums (no libm call per step)
        cd, sd = _cos_sin_poly(q - q_guess)
        e = _pose_error(*fk_cs(robot, c0 * cd - s0 * sd, s0 * cd + c0 * sd), R_t, p_t)
        q_new = q - _mv(J_inv, e)
        # a singular step (non-finite) keeps the last iterate; the residual then flags it
        return jnp.where(jnp.all(jnp.isfinite(q_new)), q_new, q)

    return jax.lax.fori_loop(0, POLISH_STEPS, step, q_guess)


@_chord.defjvp
def _chord_jvp(primals, tangents):
    robot, R_t, p_t, q_guess, J_inv = primals
    d_robot, dR, dp, _, _ = tangents
    q = _chord(robot, R_t, p_t, q_guess, J_inv)
    _, de = jax.jvp(lambda r, R, p: pose_residual(r, q, R, p), (robot, R_t, p_t), (d_robot, dR, dp))
    return q, -jnp.linalg.solve(jacobian(robot, q), de)


def converged(robot: Robot, q, R_t, p_t, cs=None):
    """() bool: ``q`` reaches the pose within :func:`residual_tol` and is finite; ``cs``:
    optional ``(cos, sin)`` of ``dh_theta + q`` ((n,) each), used in place of trigonometry."""
    if cs is None:
        e = pose_residual(robot, q, R_t, p_t)
    else:
        e = _pose_error(*fk_cs(robot, *cs), R_t, p_t)
    return jnp.all(jnp.isfinite(q)) & (jnp.max(jnp.abs(e)) <= residual_tol(q.dtype))


def solve_start(robot: Robot, R_t, p_t, q_ref):
    """Start configuration (6,) [rad]: damped Newton from ``q_ref`` to the pose, then polish.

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

    state = (jnp.zeros((), jnp.int32), q_ref, jnp.asarray(jnp.inf, q_ref.dtype))
    return solve_pose(robot, R_t, p_t, jax.lax.while_loop(cond, body, state)[1])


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
    """One Newton-Schulz step ``X (2 I - J X)`` towards ``J^-1`` (its error squares)."""
    return 2.0 * X - _mm(X, _mm(J, X))


def _follow(robot: Robot, pose_fn, q0, taus, steps):
    """q and an approximate ``J^-1`` there at every ``taus[j]`` (one ``lax.scan``): from the
    secant prediction ``2 q_j - q_(j-1)`` (q0 twice at the start), ``steps`` corrections, each
    a Newton-Schulz step of the carried inverse to the iterate's Jacobian (so no factorisation
    along the path; the start's inverse by LAPACK), then the step ``-J^-1 e`` limited to
    ``START_MAX_STEP`` rad."""
    def step(carry, tau):
        q_prev, q, X = carry
        R, p = pose_fn(tau)
        def correct(_, state):
            x, X = state
            c, s = _cos_sin(robot, x)
            X = _schulz(X, jacobian_cs(robot, c, s))
            x_new = x - _limit(_mv(X, _pose_error(*fk_cs(robot, c, s), R, p)), START_MAX_STEP)
            # a singular step (non-finite) keeps the last iterate; the residual then flags it
            return jnp.where(jnp.all(jnp.isfinite(x_new)), x_new, x), X

        x, X = jax.lax.fori_loop(0, steps, correct, (2.0 * q - q_prev, X))
        return (q, x, X), (x, X)

    X0 = jnp.linalg.inv(jacobian(robot, q0))
    return jax.lax.scan(step, (q0, q0, X0), taus)[1]


def solve_path(robot: Robot, pose_fn, q0, duration):
    """Path table (PATH_KNOTS + 1, 7, 6) at ``tau_j = j duration / PATH_KNOTS``: per knot the
    solution q [rad] (row ``TABLE_Q``) and ``J^-1`` there (rows ``TABLE_JINV:``).

    One ``lax.scan`` along the knots from the start configuration ``q0`` (:func:`_follow`: the
    secant prediction ``2 q_j - q_(j-1)``, then ``PATH_STEPS`` corrections limited to
    ``START_MAX_STEP`` rad, so the table stays on the start's branch), then one more
    Newton-Schulz step of each knot's inverse at its q (the knots side by side). No
    derivative (warm starts; every sample is solved again by :func:`solve_pose`).

    Args:
      pose_fn: ``tau -> (R (3, 3), p (3,))`` the target pose along the path.
      q0: (6,) start configuration (:func:`solve_start`).
      duration: () the path's duration [s].
    """
    robot, q0, duration = (jax.lax.stop_gradient(x) for x in (robot, q0, duration))
    taus = duration * jnp.arange(PATH_KNOTS + 1, dtype=q0.dtype) / PATH_KNOTS
    q, X = _follow(robot, pose_fn, q0, taus, PATH_STEPS)
    J_inv = jax.vmap(lambda x, X: _schulz(X, jacobian(robot, x)))(q, X)
    return jax.lax.stop_gradient(jnp.concatenate([q[:, None], J_inv], axis=1))


def seed_inverse(table, t, duration):
    """(warm start (6,), approximate ``J^-1`` (6, 6)) at time ``t`` [s]: the path table's q
    and inverse Jacobians (:func:`solve_path`) interpolated linearly between the two knots
    around ``t`` (clamped to the path); no gradient."""
    table, t, duration = (jax.lax.stop_gradient(x) for x in (table, t, duration))
    m = table.shape[0] - 1
    u = jnp.clip(t / duration * m, 0.0, float(m))
    j = jnp.clip(jnp.floor(u), 0, m - 1).astype(jnp.int32)
    w = u - j
    row = (1.0 - w) * table[j] + w * table[j + 1]
    return row[TABLE_Q], row[TABLE_JINV:]


def _vee_abt(A, B):
    """``vee`` of the skew part of ``A B^T`` (3, 3 each) from row dot products (no transpose)."""
    a, b = [jnp.unstack(r) for r in jnp.unstack(A)], [jnp.unstack(r) for r in jnp.unstack(B)]

    def d(i, j):  # a written-out sum: a batched reduction of 3 would be a library call
        return a[i][0] * b[j][0] + a[i][1] * b[j][1] + a[i][2] * b[j][2]
    return 0.5 * jnp.stack([d(2, 1) - d(1, 2), d(0, 2) - d(2, 0), d(1, 0) - d(0, 1)])


def joint_rates(robot: Robot, q, R, Rd, Rdd, pd, pdd, cs=None, J_inv=None):
    """qd, qdd (6,) from the pose's time derivatives at a solution ``q`` (module docstring).

    Args:
      R, Rd, Rdd: (3, 3) tool orientation and its first and second time derivatives.
      pd, pdd: (3,) tool point velocity [m/s] and acceleration [m/s^2].
      cs: optional ``(cos, sin)`` of ``dh_theta + q`` ((n,) each), used in place of
        trigonometry.
      J_inv: optional approximate inverse of J (the seed's, :func:`guess_inverse`): in place
        of an inversion at q, ``RATE_REFINE`` steps of iterative refinement against J at q.
    """
    c, s = _cos_sin(robot, q) if cs is None else cs
    J = jacobian_cs(robot, c, s)
    if J_inv is None:
        J_inv, _ = inverse_det(J)
        solve = lambda b: _mv(J_inv, b)  # noqa: E731
    else:  # iterative refinement x <- x + M (b - J x) with the approximate inverse M
        def solve(b):
            return jax.lax.fori_loop(0, RATE_REFINE, lambda _, x: x + _mv(J_inv, b - _mv(J, x)), _mv(J_inv, b))
    # w = vee(Rd R^T); wd = vee(Rdd R^T + Rd Rd^T) = vee(Rdd R^T) (Rd Rd^T is symmetric)
    w, wd = _vee_abt(Rd, R), _vee_abt(Rdd, R)
    qd = solve(jnp.concatenate([pd, w]))
    # J' along theta' = qd: cos' = -sin qd, sin' = cos qd
    _, Jd = jax.jvp(lambda a, b: jacobian_cs(robot, a, b), (c, s), (-s * qd, c * qd))
    qdd = solve(jnp.concatenate([pdd, wd]) - _mv(Jd, qd))
    return qd, qdd


__all__ = ["IKConvergenceError", "converged", "det6", "guess_inverse", "inverse_det", "manipulability_cs", "joint_rates", "pose_residual", "residual_tol", "seed_inverse",
           "solve_path", "solve_pose", "solve_start", "track"]
