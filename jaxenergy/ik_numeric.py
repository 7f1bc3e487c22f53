"""Numerical inverse kinematics of any 6-joint arm: Newton along the path, derivatives by the IFT.

For arms without the UR closed form (:mod:`jaxenergy.ik`), the ``"numeric"`` entry of
:data:`jaxenergy.trajectory.IK_STRATEGIES`. :func:`solve_start` finds the start configuration
from the task's IK reference at t = 0 (it fixes the branch); :func:`solve_path` follows the
path from it once per motion (a ``lax.scan`` over evenly spaced knots: q, qd, qdd and the
cosines and sines there); :func:`joint_motion` gives one sample from that table: a Taylor seed
from the nearest knot, ``SAMPLE_NEWTON`` Newton steps with the cosines and sines carried by
angle-sum polynomials (no trigonometric call), qd and qdd through one LU of ``J``; derivatives
by the implicit function theorem (``dq = -J^-1 (de/dx) dx``). Written on tuples of scalars
(:mod:`jaxenergy._algebra`), so that under ``vmap`` a sample is elementwise work. A sample
whose residual exceeds :func:`residual_tol` is not ``valid``. :func:`track` is per-sample
continuation from t = 0 (the tests' reference). The method: docs/ik_notes.md.

One sample per function; batch with ``jax.vmap`` at the call site.
"""

from __future__ import annotations

import functools
import itertools
import math

import jax
import jax.numpy as jnp

from jaxenergy import _algebra as A
from jaxenergy.errors import IKConvergenceError
from jaxenergy.kinematics import fk, jacobian, jacobian_frames, link_frames_cs, tool_pose_frames
from jaxenergy.robot import Robot

# Intervals of the path table (solve_path) and Newton corrections per knot; Newton steps per
# sample from the table's Taylor seed (joint_motion).
PATH_KNOTS = 64
PATH_NEWTON = 5
# Knots of the path table solved side by side, from the same prediction (solve_path).
PATH_BLOCK = 8
CHORD_STEPS = 4
# Iterative-refinement steps of qd, qdd and the IFT tangents against J at the solution.
RATE_REFINE = 4
# Chord steps of solve_pose from its guess.
POLISH_STEPS = 5
# Continuation steps from t = 0 to one sample and Newton corrections per step (track).
TRACK_STEPS = 16
TRACK_NEWTON = 2
# Iterations and the largest joint step [rad] of the damped solve from the IK reference.
START_ITERATIONS = 60
START_MAX_STEP = 0.5
# A damped step below this [rad] ends the start's iterations (float64; float32: 1e3 times it).
START_STEP_TOL = 1e-12
# Largest angle [rad] by which a sample's q may differ from its knot's: the angle-sum
# polynomials (_cos_sin_poly) are exact to rounding within it.
SEED_MAX_ANGLE = math.pi / 4
# Rows of the path table's second axis (solve_path).
TABLE_Q, TABLE_QD, TABLE_QDD, TABLE_COS, TABLE_SIN = range(5)
TABLE_JINV, TABLE_JINV_DOT, TABLE_ROWS = 5, 11, 17


def residual_tol(dtype) -> float:
    """Largest residual norm [m, rad] that counts as converged."""
    return 1e-9 if jnp.dtype(dtype) == jnp.float64 else 1e-4


# ---------------------------------------------------------------------------------------
# Tuple forms: a 6-vector is a tuple of scalars, a 6x6 matrix a tuple of row tuples.


def _residual_frames(robot: Robot, frames, R_t, p_t):
    """(6-tuple) pose error (:func:`pose_residual`) from the link frames; R_t rows, p_t 3-tuple."""
    R, p = tool_pose_frames(robot, frames)
    e_rot = (0.0, 0.0, 0.0)
    for k in range(3):  # 1/2 sum_k r*_k x r_k over the columns
        e_rot = A.add(e_rot, A.cross(A.column(R_t, k), A.column(R, k)))
    return (*A.sub(p, p_t), *A.scale(0.5, e_rot))


def _det3(M, rows, cols):
    """Determinant of the 3x3 minor of M (column tuples) on ``rows`` x ``cols``."""
    (a, b, c), (d, e, f), (g, h, i) = (tuple(M[k][r] for k in cols) for r in rows)
    return a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)


def det6(cols):
    """Determinant of a 6x6 matrix given as column 6-tuples, by Laplace expansion along the
    first three rows (20 products of complementary 3x3 minors): no pivot, no division, no
    data-dependent control (elementwise under ``jax.vmap``)."""
    out = 0.0
    for S in itertools.combinations(range(6), 3):
        rest = tuple(k for k in range(6) if k not in S)
        sign = -1.0 if (sum(S) - 3) % 2 else 1.0  # (-1)^(sum of rows + sum of columns), 0-based
        out = out + sign * _det3(cols, (0, 1, 2), S) * _det3(cols, (3, 4, 5), rest)
    return out


def _cos_sin_poly(d):
    """``(cos d, sin d)`` by their Taylor polynomials to d^16 and d^17 (Horner): exact to
    rounding for ``|d| <= SEED_MAX_ANGLE`` (the next term is below 2e-18), no libm call."""
    x = d * d
    c = s = 1.0
    for k in range(8, 0, -1):
        c = 1.0 - x * (1.0 / ((2 * k - 1) * (2 * k))) * c
        s = 1.0 - x * (1.0 / ((2 * k) * (2 * k + 1))) * s
    return c, d * s


def _rotate(c, s, d):
    """cos and sin (tuples) of the angles ``theta + d`` from those of ``theta`` (small d)."""
    out_c, out_s = [], []
    for ci, si, di in zip(c, s, d):
        cd, sd = _cos_sin_poly(di)
        out_c.append(ci * cd - si * sd)
        out_s.append(si * cd + ci * sd)
    return tuple(out_c), tuple(out_s)


def _vsub(a, b):
    return tuple(x - y for x, y in zip(a, b))


def _matvec(M, v):
    """``M v`` on tuples (M row tuples)."""
    return tuple(sum((m * x for m, x in zip(row, v)), 0.0) for row in M)


def _refine(M, cols, b, x):
    """``RATE_REFINE`` steps ``x <- x + M (b - J x)`` of iterative refinement towards
    ``J x = b`` (J given by its column tuples ``cols``, M an approximate inverse of J)."""
    def step(_, x):
        Jx = tuple(sum((col[i] * xj for col, xj in zip(cols, x)), 0.0) for i in range(len(b)))
        return tuple(xi + di for xi, di in zip(x, _matvec(M, _vsub(b, Jx))))

    return jax.lax.fori_loop(0, RATE_REFINE, step, x)


@jax.custom_jvp
def _solve_cs(robot: Robot, R_t, p_t, knot, q0, M):
    """(q, cos theta, sin theta) tuples at the pose (R_t rows, p_t) by ``CHORD_STEPS`` chord
    steps ``q <- q - M e(q)`` from ``q0``, ``M`` (row tuples) the path table's inverse Jacobian
    at the sample's time; ``knot = (q, cos, sin)`` of a nearby solution (the angle-sum base)."""
    q_k, c_k, s_k = knot

    def step(_, x):
        q, c, s = x
        e = _residual_frames(robot, link_frames_cs(robot, tuple(zip(c, s))), R_t, p_t)
        q = _vsub(q, _matvec(M, e))
        return (q, *_rotate(c_k, s_k, _vsub(q, q_k)))

    return jax.lax.fori_loop(0, CHORD_STEPS, step, (q0, *_rotate(c_k, s_k, _vsub(q0, q_k))))


@_solve_cs.defjvp
def _solve_cs_jvp(primals, tangents):
    robot, R_t, p_t, knot, q0, M = primals
    d_robot, dR, dp, _, _, _ = tangents
    q, c, s = _solve_cs(robot, R_t, p_t, knot, q0, M)

    def residual(r, R, p):
        # theta = dh_theta + q at fixed q: cos/sin turned by the change of dh_theta (zero here)
        cr, sr = _rotate(c, s, tuple(r.dh_theta[i] - robot.dh_theta[i] for i in range(len(q))))
        return _residual_frames(r, link_frames_cs(r, tuple(zip(cr, sr))), R, p)

    _, de = jax.jvp(residual, (robot, R_t, p_t), (d_robot, dR, dp))
    cols = jacobian_frames(robot, link_frames_cs(robot, tuple(zip(c, s))))
    dq = tuple(-x for x in _refine(M, cols, de, _matvec(M, de)))
    dth = tuple(dq[i] + d_robot.dh_theta[i] for i in range(len(q)))
    return (q, c, s), (dq, tuple(-si * di for si, di in zip(s, dth)), tuple(ci * di for ci, di in zip(c, dth)))


def _vee(S):
    """Axial vector of the skew part of a 3x3 (row tuples)."""
    return (0.5 * (S[2][1] - S[1][2]), 0.5 * (S[0][2] - S[2][0]), 0.5 * (S[1][0] - S[0][1]))


def _twist_jet(R, Rd, Rdd):
    """Angular velocity and acceleration (3-tuples) of the orientation R(t) (row tuples)."""
    Rt = A.transpose(R)
    w = _vee(A.matmul(Rd, Rt))
    wd = _vee(tuple(tuple(x + y for x, y in zip(r1, r2))
                    for r1, r2 in zip(A.matmul(Rdd, Rt), A.matmul(Rd, A.transpose(Rd)))))
    return w, wd


def _jacobian_dot(robot: Robot, c, s, qd):
    """Column tuples of ``J'`` along ``theta' = qd`` (cos' = -sin qd, sin' = cos qd)."""
    def jac(cc, ss):
        return jacobian_frames(robot, link_frames_cs(robot, tuple(zip(cc, ss))))

    return jax.jvp(jac, (c, s), (tuple(-si * v for si, v in zip(s, qd)), tuple(ci * v for ci, v in zip(c, qd))))[1]


def _as_tuples(R, p):
    return tuple(tuple(R[i, j] for j in range(3)) for i in range(3)), tuple(p[i] for i in range(3))


# ---------------------------------------------------------------------------------------
# Array forms.


def pose_residual(robot: Robot, q, R_t, p_t):
    """(6,) pose error of ``q`` against the target (R_t (3, 3), p_t (3,)); zero at the target.

    Rows 0-2: tool point minus target [m]; rows 3-5: the small rotation from the target to
    the flange orientation [rad] (``1/2 sum_k r*_k x r_k``), so ``de/dq = J`` at a solution.
    """
    R, p = fk(robot, q)
    e_rot = 0.5 * jnp.sum(jnp.cross(R_t.T, R.T), axis=0)
    return jnp.concatenate([p - p_t, e_rot])


def _newton(robot: Robot, q, R_t, p_t, max_step=None):
    """One Newton step (optionally limited to ``max_step`` rad) on arrays; a non-finite step
    keeps the last iterate (the residual then flags it)."""
    dq = jnp.linalg.solve(jacobian(robot, q), pose_residual(robot, q, R_t, p_t))
    if max_step is not None:
        norm = jnp.sqrt(jnp.sum(dq * dq))
        dq = dq * jnp.minimum(1.0, max_step / jnp.maximum(norm, max_step * 1e-12))
    q_new = q - dq
    return jnp.where(jnp.all(jnp.isfinite(q_new)), q_new, q)


@jax.custom_jvp
def solve_pose(robot: Robot, R_t, p_t, q_guess):
    """Joint angles (6,) [rad] reaching the pose (R_t, p_t) near ``q_guess`` (chord steps).

    ``POLISH_STEPS`` chord (simplified Newton) steps: the Jacobian at ``q_guess`` factored once
    and reused, the residual evaluated at every iterate; from a seed within ~1e-3 rad each
    step gains that factor, so the result is converged to rounding. Derivatives with respect
    to the pose and the robot's parameters by the implicit function theorem (module
    docstring); none with respect to ``q_guess``.
    """
    factors = jax.scipy.linalg.lu_factor(jacobian(robot, q_guess))

    def step(_, q):
        q_new = q - jax.scipy.linalg.lu_solve(factors, pose_residual(robot, q, R_t, p_t))
        return jnp.where(jnp.all(jnp.isfinite(q_new)), q_new, q)

    return jax.lax.fori_loop(0, POLISH_STEPS, step, q_guess)


@solve_pose.defjvp
def _solve_pose_jvp(primals, tangents):
    robot, R_t, p_t, q_guess = primals
    d_robot, dR, dp, _ = tangents
    q = solve_pose(robot, R_t, p_t, q_guess)
    _, de = jax.jvp(lambda r, R, p: pose_residual(r, q, R, p), (robot, R_t, p_t), (d_robot, dR, dp))
    return q, -jnp.linalg.solve(jacobian(robot, q), de)


def converged(robot: Robot, q, R_t, p_t):
    """() bool: ``q`` reaches the pose within :func:`residual_tol` and is finite."""
    e = pose_residual(robot, q, R_t, p_t)
    return jnp.all(jnp.isfinite(q)) & (jnp.max(jnp.abs(e)) <= residual_tol(q.dtype))


def solve_start(robot: Robot, R_t, p_t, q_ref):
    """Start configuration (6,) [rad]: damped Newton from ``q_ref`` to the pose, then polish.

    At most ``START_ITERATIONS`` steps, until one is below ``START_STEP_TOL``; steps are limited
    to ``START_MAX_STEP`` rad, so the solution is the one the reference leads to (its branch).
    No derivative (a warm start; the pipeline solves every sample again).
    """
    R_t, p_t, q_ref = (jax.lax.stop_gradient(x) for x in (R_t, p_t, q_ref))
    robot = jax.lax.stop_gradient(robot)
    tol = START_STEP_TOL if q_ref.dtype == jnp.float64 else 1e3 * START_STEP_TOL

    def body(carry):
        i, q, _ = carry
        q_new = _newton(robot, q, R_t, p_t, START_MAX_STEP)
        return i + 1, q_new, jnp.max(jnp.abs(q_new - q))

    # until a step is below tol (the rest would change q by rounding), at most START_ITERATIONS
    _, q, _ = jax.lax.while_loop(lambda c: (c[0] < START_ITERATIONS) & (c[2] > tol), body,
                                 (jnp.zeros((), jnp.int32), q_ref, jnp.asarray(jnp.inf, q_ref.dtype)))
    return solve_pose(robot, R_t, p_t, q)


def track(robot: Robot, pose_fn, q0, t):
    """Warm start (6,) at time ``t`` by continuation from ``q0`` at t = 0 (module docstring).

    Args:
      pose_fn: ``tau -> (R (3, 3), p (3,))`` the target pose along the path.
      q0: (6,) start configuration (:func:`solve_start`).
      t: () time [s].
    """
    robot, q0, t = (jax.lax.stop_gradient(x) for x in (robot, q0, t))

    def step(carry, j):
        q_prev, q = carry
        R, p = pose_fn(t * (j + 1) / TRACK_STEPS)
        q_new = jax.lax.fori_loop(0, TRACK_NEWTON, lambda _, x: _newton(robot, x, R, p, START_MAX_STEP),
                                  2.0 * q - q_prev)  # secant predictor, then Newton
        return (q, q_new), None

    (_, q), _ = jax.lax.scan(step, (q0, q0), jnp.arange(TRACK_STEPS, dtype=t.dtype))
    return jax.lax.stop_gradient(q)


def _knot(robot: Robot, pose_jet_fn, steps, tau, q):
    """One row (TABLE_ROWS, 6) of the path table at ``tau`` by ``steps`` damped Newton steps
    from ``q``; qd, qdd by ``J^-1`` and one refinement step each."""
    R, Rd, Rdd, p, pd, pdd = pose_jet_fn(tau)
    Rt, pt = _as_tuples(R, p)
    th = robot.dh_theta + q
    base = (q, tuple(jnp.cos(th)), tuple(jnp.sin(th)))

    def newton(_, x):  # on cos/sin turned from the seed's by the angle sums (no libm call)
        q, c, s = x
        frames = link_frames_cs(robot, tuple(zip(c, s)))
        e = jnp.stack(_residual_frames(robot, frames, Rt, pt))
        dq = jnp.linalg.solve(jnp.stack([jnp.stack(col) for col in jacobian_frames(robot, frames)], axis=1), e)
        dq = dq * jnp.minimum(1.0, START_MAX_STEP / jnp.maximum(jnp.sqrt(jnp.sum(dq * dq)), START_MAX_STEP * 1e-12))
        q_new = q - dq
        q_new = jnp.where(jnp.all(jnp.isfinite(q_new)), q_new, q)
        return (q_new, *_rotate(base[1], base[2], tuple(q_new - base[0])))

    q = jax.lax.fori_loop(0, steps, newton, base)[0]
    th = robot.dh_theta + q
    c, s = jnp.cos(th), jnp.sin(th)
    cols = jacobian_frames(robot, link_frames_cs(robot, tuple(zip(c, s))))
    J = jnp.stack([jnp.stack(col) for col in cols], axis=1)
    Jinv = jnp.linalg.inv(J)
    w, wd = _twist_jet(*(_as_tuples(X, p)[0] for X in (R, Rd, Rdd)))
    v = jnp.concatenate([pd, jnp.stack(w)])
    qd = Jinv @ v
    qd = qd + Jinv @ (v - J @ qd)
    Jd = jnp.stack([jnp.stack(col) for col in _jacobian_dot(robot, tuple(c), tuple(s), tuple(qd))], axis=1)
    a = jnp.concatenate([pdd, jnp.stack(wd)]) - Jd @ qd
    qdd = Jinv @ a
    qdd = qdd + Jinv @ (a - J @ qdd)
    return jnp.concatenate([jnp.stack([q, qd, qdd, c, s]), Jinv, -Jinv @ Jd @ Jinv])


def solve_path(robot: Robot, pose_jet_fn, q0, duration):
    """Path table (PATH_KNOTS + 1, TABLE_ROWS, 6) at the knots ``tau_j = j duration / PATH_KNOTS``:
    per knot the rows q [rad], qd [rad/s], qdd [rad/s^2], cos theta and sin theta
    (``theta = dh_theta + q``), then the six rows of ``J^-1`` and the six of its time derivative
    ``-J^-1 J' J^-1`` (rows ``TABLE_*``); ``table[0, TABLE_Q]`` is ``q0``.

    A ``lax.scan`` over blocks of ``PATH_BLOCK`` consecutive knots, solved side by side: each
    knot of a block starts from the second-order Taylor prediction of the last knot of the
    block before (knot 0: ``q0``), then ``PATH_NEWTON`` Newton steps limited to
    ``START_MAX_STEP`` rad, so the table stays on the start's branch. No derivative (warm
    starts and preconditioners; every sample is solved again by :func:`joint_motion`).

    Args:
      pose_jet_fn: ``tau -> (R, R', R'', p, p', p'')`` the target pose along the path and its
        first two time derivatives ((3, 3) and (3,) arrays).
      q0: (6,) start configuration (:func:`solve_start`).
      duration: () the path's duration [s].
    """
    robot, q0, duration = (jax.lax.stop_gradient(x) for x in (robot, q0, duration))
    taus = duration * jnp.arange(1, PATH_KNOTS + 1, dtype=q0.dtype).reshape(-1, PATH_BLOCK) / PATH_KNOTS
    knot = functools.partial(_knot, robot, pose_jet_fn, PATH_NEWTON)
    first = _knot(robot, pose_jet_fn, 1, jnp.zeros_like(duration), q0)

    def block(last, tau):
        tau0 = last[0]
        q, qd, qdd = last[1][TABLE_Q], last[1][TABLE_QD], last[1][TABLE_QDD]
        dt = (tau - tau0)[:, None]
        rows = jax.vmap(knot)(tau, q[None] + dt * qd[None] + 0.5 * dt * dt * qdd[None])
        return (tau[-1], rows[-1]), rows

    _, rows = jax.lax.scan(block, (jnp.zeros_like(duration), first), taus)
    return jax.lax.stop_gradient(jnp.concatenate([first[None], rows.reshape(PATH_KNOTS, TABLE_ROWS, -1)]))


def joint_motion(robot: Robot, R, p, table, t, duration):
    """q, qd, qdd, (cos, sin) of theta (n-tuples) and valid at time t [s] from the path table.

    From the nearest knot of ``table`` (:func:`solve_path`): the seed is its second-order
    Taylor expansion in time, ``M = J^-1 + dt (J^-1)'`` the inverse Jacobian at t to second
    order; ``CHORD_STEPS`` chord steps ``q <- q - M e(q)`` reach the pose, with cos and sin of
    the knot turned by the angle-sum polynomials (derivatives by the implicit function theorem;
    none through the table). qd, qdd solve ``J qd = [p'; w]``, ``J qdd = [p''; w'] - J' qd``
    with J at the solution, by ``M`` and ``RATE_REFINE`` steps of iterative refinement (no
    factorisation per sample). ``valid``: the residual at q within :func:`residual_tol`, q
    finite and within ``SEED_MAX_ANGLE`` of the knot.

    Args:
      R: tool orientation as row tuples of :class:`jaxenergy._algebra.J2` (value, d/dt, d2/dt2).
      p: tool point as a 3-tuple of ``J2`` [m].
      table: (PATH_KNOTS + 1, TABLE_ROWS, 6) the path table; t: () time; duration: () [s].
    """
    table, t_s, duration = (jax.lax.stop_gradient(x) for x in (table, t, duration))
    m = table.shape[0] - 1
    u = jnp.clip(t_s / duration * m, 0.0, float(m))
    j = jnp.clip(jnp.round(u), 0, m).astype(jnp.int32)
    row = table[j]
    dt = (u - j) * (duration / m)
    n = table.shape[-1]
    q_k, qd_k, qdd_k, c_k, s_k = (tuple(row[r, i] for i in range(n)) for r in range(5))
    M = tuple(tuple(row[TABLE_JINV + i, k] + dt * row[TABLE_JINV_DOT + i, k] for k in range(n)) for i in range(n))
    q0 = tuple(q_k[i] + dt * (qd_k[i] + 0.5 * dt * qdd_k[i]) for i in range(n))

    def part(jets, k):
        return tuple(tuple(getattr(x, k) for x in r) for r in jets)

    Rv, Rd, Rdd = part(R, "v"), part(R, "d"), part(R, "dd")
    pv, pd, pdd = (tuple(getattr(x, k) for x in p) for k in ("v", "d", "dd"))
    q, c, s = _solve_cs(robot, Rv, pv, (q_k, c_k, s_k), q0, M)
    frames = link_frames_cs(robot, tuple(zip(c, s)))
    e = _residual_frames(robot, frames, Rv, pv)
    cols = jacobian_frames(robot, frames)
    w, wd = _twist_jet(Rv, Rd, Rdd)
    v = (*pd, *w)
    qd = _refine(M, cols, v, _matvec(M, v))
    Jd = _jacobian_dot(robot, c, s, qd)
    a = _vsub((*pdd, *wd), tuple(sum((col[i] * x for col, x in zip(Jd, qd)), 0.0) for i in range(6)))
    qdd = _refine(M, cols, a, _matvec(M, a))
    tol = residual_tol(table.dtype)
    valid = functools.reduce(jnp.logical_and, [jnp.abs(x) <= tol for x in e]
                             + [jnp.abs(q[i] - q_k[i]) <= SEED_MAX_ANGLE for i in range(n)])
    return q, qd, qdd, tuple(zip(c, s)), valid


def manipulability_cs(robot: Robot, cs):
    """``|det J|`` (the manipulability of a 6-joint arm) from cos, sin of theta (tuples)."""
    return jnp.abs(det6(jacobian_frames(robot, link_frames_cs(robot, cs))))


__all__ = ["IKConvergenceError", "converged", "det6", "joint_motion",
           "manipulability_cs", "pose_residual", "residual_tol", "solve_path", "solve_pose", "solve_start", "track"]
