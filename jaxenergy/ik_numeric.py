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
PATH_NEWTON = 3
SAMPLE_NEWTON = 2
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


def _rows(cols):
    """Row tuples of a matrix given as column tuples."""
    return tuple(tuple(col[i] for col in cols) for i in range(len(cols[0])))


def lu_factor(M):
    """LU factors of a small square matrix (row tuples) by Gaussian elimination with partial
    pivoting, unrolled on scalars (elementwise under ``jax.vmap``: no LAPACK call per matrix).

    Returns ``(pivot rows, multipliers, U rows, 1 / pivots, det)`` for :func:`lu_solve`; a
    singular matrix gives non-finite entries.
    """
    n = len(M)
    M = [list(r) for r in M]
    piv, mult, inv = [], [], []
    det = jnp.ones_like(M[0][0])
    for k in range(n):
        p, best = jnp.zeros((), jnp.int32) + k, jnp.abs(M[k][k])
        for i in range(k + 1, n):
            a = jnp.abs(M[i][k])
            p, best = jnp.where(a > best, i, p), jnp.maximum(a, best)
        row = list(M[k][k:])
        for i in range(k + 1, n):
            take = p == i
            row = [jnp.where(take, M[i][j], r) for j, r in zip(range(k, n), row)]
            M[i][k:] = [jnp.where(take, M[k][j], M[i][j]) for j in range(k, n)]
        M[k][k:] = row
        det = det * jnp.where(p == k, row[0], -row[0])
        inv.append(1.0 / row[0])
        m = [M[i][k] * inv[k] for i in range(k + 1, n)]
        for i, mi in zip(range(k + 1, n), m):
            M[i][k + 1:] = [M[i][j] - mi * M[k][j] for j in range(k + 1, n)]
        piv.append(p)
        mult.append(m)
    return piv, mult, [tuple(r) for r in M], inv, det


def lu_solve(factors, b):
    """``x`` (tuple) with ``M x = b`` (tuple) from :func:`lu_factor`'s factors."""
    piv, mult, U, inv, _ = factors
    n = len(b)
    b = list(b)
    for k in range(n):
        bk = b[k]
        for i in range(k + 1, n):
            bk, b[i] = jnp.where(piv[k] == i, b[i], bk), jnp.where(piv[k] == i, b[k], b[i])
        b[k] = bk
        for i, mi in zip(range(k + 1, n), mult[k]):
            b[i] = b[i] - mi * bk
    x = [None] * n
    for k in reversed(range(n)):
        acc = b[k]
        for j in range(k + 1, n):
            acc = acc - U[k][j] * x[j]
        x[k] = acc * inv[k]
    return tuple(x)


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


def _newton_cs(robot: Robot, q, c, s, R_t, p_t, q_knot, c_knot, s_knot):
    """One Newton step on tuples: (q, cos, sin) -> the next, cos/sin by angle sums from the knot."""
    frames = link_frames_cs(robot, tuple(zip(c, s)))
    e = _residual_frames(robot, frames, R_t, p_t)
    dq = lu_solve(lu_factor(_rows(jacobian_frames(robot, frames))), e)
    q_new = tuple(qi - di for qi, di in zip(q, dq))
    c_new, s_new = _rotate(c_knot, s_knot, tuple(qn - qk for qn, qk in zip(q_new, q_knot)))
    return q_new, c_new, s_new


@jax.custom_jvp
def _solve_cs(robot: Robot, R_t, p_t, knot, q0):
    """(q, cos theta, sin theta) tuples at the pose (R_t rows, p_t) by ``SAMPLE_NEWTON`` Newton
    steps from ``q0``; ``knot = (q, cos, sin)`` of a nearby solution (the angle-sum base)."""
    q_k, c_k, s_k = knot
    c, s = _rotate(c_k, s_k, tuple(a - b for a, b in zip(q0, q_k)))
    q = q0
    for _ in range(SAMPLE_NEWTON):
        q, c, s = _newton_cs(robot, q, c, s, R_t, p_t, q_k, c_k, s_k)
    return q, c, s


@_solve_cs.defjvp
def _solve_cs_jvp(primals, tangents):
    robot, R_t, p_t, knot, q0 = primals
    d_robot, dR, dp, _, _ = tangents
    q, c, s = _solve_cs(robot, R_t, p_t, knot, q0)

    def residual(r, R, p):
        # theta = dh_theta + q at fixed q: cos/sin turned by the change of dh_theta (zero here)
        cr, sr = _rotate(c, s, tuple(r.dh_theta[i] - robot.dh_theta[i] for i in range(len(q))))
        return _residual_frames(r, link_frames_cs(r, tuple(zip(cr, sr))), R, p)

    _, de = jax.jvp(residual, (robot, R_t, p_t), (d_robot, dR, dp))
    frames = link_frames_cs(robot, tuple(zip(c, s)))
    dq = tuple(-x for x in lu_solve(lu_factor(_rows(jacobian_frames(robot, frames))), de))
    dth = tuple(dq[i] + d_robot.dh_theta[i] for i in range(len(q)))
    return (q, c, s), (dq, tuple(-si * di for si, di in zip(s, dth)), tuple(ci * di for ci, di in zip(c, dth)))


def _vee(S):
    """Axial vector of the skew part of a 3x3 (row tuples)."""
    return (0.5 * (S[2][1] - S[1][2]), 0.5 * (S[0][2] - S[2][0]), 0.5 * (S[1][0] - S[0][1]))


def _rates(robot: Robot, c, s, R, Rd, Rdd, pd, pdd):
    """qd, qdd (tuples) and the factors of J at a solution given by its cos/sin (tuples)."""
    frames = link_frames_cs(robot, tuple(zip(c, s)))
    factors = lu_factor(_rows(jacobian_frames(robot, frames)))
    Rt = A.transpose(R)
    w = _vee(A.matmul(Rd, Rt))
    wd = _vee(tuple(tuple(x + y for x, y in zip(r1, r2))
                    for r1, r2 in zip(A.matmul(Rdd, Rt), A.matmul(Rd, A.transpose(Rd)))))
    qd = lu_solve(factors, (*pd, *w))

    def jac(cc, ss):
        return jacobian_frames(robot, link_frames_cs(robot, tuple(zip(cc, ss))))

    # J' qd: J along theta' = qd, i.e. cos' = -sin qd, sin' = cos qd
    _, Jd = jax.jvp(jac, (c, s), (tuple(-si * v for si, v in zip(s, qd)), tuple(ci * v for ci, v in zip(c, qd))))
    Jd_qd = tuple(sum((Jd[j][i] * qd[j] for j in range(len(qd))), 0.0) for i in range(6))
    qdd = lu_solve(factors, tuple(a - b for a, b in zip((*pdd, *wd), Jd_qd)))
    return qd, qdd, factors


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
    th = robot.dh_theta + q
    cs = tuple(zip(jnp.cos(th), jnp.sin(th)))
    frames = link_frames_cs(robot, cs)
    e = _residual_frames(robot, frames, *_as_tuples(R_t, p_t))
    dq = jnp.stack(lu_solve(lu_factor(_rows(jacobian_frames(robot, frames))), e))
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
    factors = lu_factor(_rows(jacobian_frames(robot, link_frames_cs(
        robot, tuple(zip(jnp.cos(robot.dh_theta + q_guess), jnp.sin(robot.dh_theta + q_guess)))))))
    Rt, pt = _as_tuples(R_t, p_t)

    def step(_, q):
        th = robot.dh_theta + q
        e = _residual_frames(robot, link_frames_cs(robot, tuple(zip(jnp.cos(th), jnp.sin(th)))), Rt, pt)
        q_new = q - jnp.stack(lu_solve(factors, e))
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


def solve_path(robot: Robot, pose_jet_fn, q0, duration):
    """Path table (PATH_KNOTS + 1, 5, 6) at the knots ``tau_j = j duration / PATH_KNOTS``:
    per knot the rows q [rad], qd [rad/s], qdd [rad/s^2], cos theta and sin theta
    (``theta = dh_theta + q``; rows ``TABLE_*``); ``table[0, TABLE_Q]`` is ``q0``.

    One ``lax.scan`` along the knots from the start configuration ``q0``: each knot starts from
    the second-order Taylor prediction of the knot before it, then ``PATH_NEWTON`` Newton steps
    limited to ``START_MAX_STEP`` rad, so the table stays on the start's branch. No derivative
    (warm starts; every sample is solved again by :func:`joint_motion`).

    Args:
      pose_jet_fn: ``tau -> (R, R', R'', p, p', p'')`` the target pose along the path and its
        first two time derivatives ((3, 3) and (3,) arrays).
      q0: (6,) start configuration (:func:`solve_start`).
      duration: () the path's duration [s].
    """
    robot, q0, duration = (jax.lax.stop_gradient(x) for x in (robot, q0, duration))
    h = duration / PATH_KNOTS
    taus = duration * jnp.arange(PATH_KNOTS + 1, dtype=q0.dtype) / PATH_KNOTS
    steps = jnp.where(jnp.arange(PATH_KNOTS + 1) == 0, 0.0, h).astype(q0.dtype)

    def step(carry, x):
        tau, dt = x
        q, qd, qdd = carry
        R, Rd, Rdd, p, pd, pdd = pose_jet_fn(tau)
        q_new = jax.lax.fori_loop(0, PATH_NEWTON, lambda _, y: _newton(robot, y, R, p, START_MAX_STEP),
                                  q + dt * qd + 0.5 * dt * dt * qdd)
        th = robot.dh_theta + q_new
        c, s = jnp.cos(th), jnp.sin(th)
        Rt, pt = _as_tuples(R, p)
        (Rdt, pdt), (Rddt, pddt) = _as_tuples(Rd, pd), _as_tuples(Rdd, pdd)
        qd_new, qdd_new, _ = _rates(robot, tuple(c), tuple(s), Rt, Rdt, Rddt, pdt, pddt)
        qd_new, qdd_new = jnp.stack(qd_new), jnp.stack(qdd_new)
        return (q_new, qd_new, qdd_new), jnp.stack([q_new, qd_new, qdd_new, c, s])

    zero = jnp.zeros_like(q0)
    _, table = jax.lax.scan(step, (q0, zero, zero), (taus, steps))
    return jax.lax.stop_gradient(table)


def joint_motion(robot: Robot, R, p, table, t, duration):
    """q, qd, qdd, (cos, sin) of theta (n-tuples) and valid at time t [s] from the path table.

    The seed is the second-order Taylor expansion of the nearest knot of ``table``
    (:func:`solve_path`), with cos and sin of the knot turned by the angle-sum polynomials;
    ``SAMPLE_NEWTON`` Newton steps reach the pose (derivatives by the implicit function
    theorem; none through the table); qd, qdd by one LU of ``J`` at the solution:
    ``qd = J^-1 [p'; w]``, ``qdd = J^-1 ([p''; w'] - J' qd)``. ``valid``: the residual at q
    within :func:`residual_tol`, q finite and within ``SEED_MAX_ANGLE`` of the knot.

    Args:
      R: tool orientation as row tuples of :class:`jaxenergy._algebra.J2` (value, d/dt, d2/dt2).
      p: tool point as a 3-tuple of ``J2`` [m].
      table: (PATH_KNOTS + 1, 5, 6) the path table; t: () time; duration: () [s].
    """
    table, t_s, duration = (jax.lax.stop_gradient(x) for x in (table, t, duration))
    m = table.shape[0] - 1
    u = jnp.clip(t_s / duration * m, 0.0, float(m))
    j = jnp.clip(jnp.round(u), 0, m).astype(jnp.int32)
    row = table[j]
    dt = (u - j) * (duration / m)
    n = table.shape[-1]
    q_k, qd_k, qdd_k, c_k, s_k = (tuple(row[r, i] for i in range(n)) for r in range(5))
    q0 = tuple(q_k[i] + dt * (qd_k[i] + 0.5 * dt * qdd_k[i]) for i in range(n))

    def part(jets, k):
        return tuple(tuple(getattr(x, k) for x in r) for r in jets)

    Rv, Rd, Rdd = part(R, "v"), part(R, "d"), part(R, "dd")
    pv, pd, pdd = (tuple(getattr(x, k) for x in p) for k in ("v", "d", "dd"))
    q, c, s = _solve_cs(robot, Rv, pv, (q_k, c_k, s_k), q0)
    qd, qdd, _ = _rates(robot, c, s, Rv, Rd, Rdd, pd, pdd)
    e = _residual_frames(robot, link_frames_cs(robot, tuple(zip(c, s))), Rv, pv)
    tol = residual_tol(table.dtype)
    valid = functools.reduce(jnp.logical_and, [jnp.abs(x) <= tol for x in e]
                             + [jnp.abs(q[i] - q_k[i]) <= SEED_MAX_ANGLE for i in range(n)])
    return q, qd, qdd, tuple(zip(c, s)), valid


def manipulability_cs(robot: Robot, cs):
    """``|det J|`` (the manipulability of a 6-joint arm) from cos, sin of theta (tuples)."""
    return jnp.abs(lu_factor(_rows(jacobian_frames(robot, link_frames_cs(robot, cs))))[4])


__all__ = ["IKConvergenceError", "converged", "joint_motion", "lu_factor", "lu_solve",
           "manipulability_cs", "pose_residual", "residual_tol", "solve_path", "solve_pose", "solve_start", "track"]
