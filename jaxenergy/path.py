"""Tool paths and their speed laws: line, blended polyline, arc, spline; trapezoid and double-S.

A path is the TCP's curve P(sigma) in the base frame, parametrised by its arc length sigma in
[0, L]; the speed law s(t) in [0, 1] moves the tool along it, ``p(t) = P(L s(t))``
(docs/model.md, "Tool paths"). Everything is computed from the task's leaves with ``jax.numpy``
(``jax.grad`` reaches the waypoints); the path kind, the number of points and which corners
carry a blend arc are static. One sample per call; vmap at the call site.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxenergy import _algebra as A
from jaxenergy.rotation import rpy_to_matrix

PATH_KINDS = ("line", "polyline", "arc", "spline", "points")
"""Path kinds of the ``[path]`` table (docs/model.md, "Tool paths")."""
SPEED_LAWS = ("trapezoid", "double_s")
"""Speed laws of the ``[path]`` table (``law``); the optimised time law is :mod:`jaxenergy.timelaw`."""
JUNCTION_TOL = 1e-9
"""A sample within this arc length [m] of a junction takes the junction rule's piece."""
SPLINE_SUBDIVISIONS = 8
"""Arc-length table of a spline: sub-intervals per knot interval (static)."""
_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(8)  # Gauss-Legendre on [-1, 1]


# ---------------------------------------------------------------------------------------
# Speed laws (normalised arc length s(t) in [0, 1], rest to rest).


def trapezoidal_law(t, duration, ramp):
    """Normalised arc length s(t) in [0, 1] of a symmetric trapezoidal speed law.

    Constant acceleration for ``ramp`` seconds, constant speed, constant deceleration for
    ``ramp`` seconds; rest to rest. Derivatives are exact under ``jax.jvp`` (piecewise
    polynomial). ``t`` outside [0, duration] is clamped.

    The acceleration jumps at the two switch instants; there the cruise phase (zero
    acceleration) is used: the cruise phase is the closed interval [ramp, T - ramp],
    widened by a few rounding units so that float32 and float64 grids pick the same
    phase at a grid point that falls on a switch (docs/model.md).

    Args:
      t: () time [s]; duration: T [s]; ramp: acceleration time [s], 0 < ramp <= T/2.
    """
    # Clamp with where, not clip: clip's derivative at exactly t = 0 and t = T is 1/2
    # (a tie of max/min), which would quarter qdd at the first and last sample.
    t = jnp.where(t < 0.0, 0.0, jnp.where(t > duration, duration, t))
    tol = 16 * jnp.finfo(jnp.result_type(t)).eps * duration  # rounding of a grid time
    v = 1.0 / (duration - ramp)  # cruise speed of s [1/s]
    acc = v / ramp
    s_up = 0.5 * acc * t**2
    s_mid = v * (t - 0.5 * ramp)
    s_down = 1.0 - 0.5 * acc * (duration - t) ** 2
    return jnp.where(t < ramp - tol, s_up, jnp.where(t <= duration - ramp + tol, s_mid, s_down))


def double_s_law(t, duration, ramp, jerk_time):
    """Normalised arc length s(t) of the symmetric jerk-limited (double-S) speed law.

    Rest to rest, acceleration phase of ``ramp`` seconds made of a jerk phase of
    ``jerk_time`` seconds, constant acceleration, and a jerk phase of ``jerk_time`` seconds;
    cruise; the mirror image to stop (Biagiotti and Melchiorri, "Trajectory Planning for
    Automatic Machines and Robots", Springer 2008, Sec. 3.4, with q0 = 0, q1 = 1, v0 = v1 = 0).
    The cruise speed is 1 / (T - ramp), as the trapezoid's (the acceleration phase is
    symmetric about its midpoint); ``jerk_time -> 0`` gives the trapezoid. Phases are closed
    on the side of the slower-varying phase, as the trapezoid's cruise phase is.

    Args:
      t: () time [s]; duration: T [s]; ramp: Ta [s], 0 < Ta <= T/2; jerk_time: Tj [s],
        0 < Tj <= Ta/2.
    """
    T, Ta, Tj = duration, ramp, jerk_time
    t = jnp.where(t < 0.0, 0.0, jnp.where(t > T, T, t))
    tol = 16 * jnp.finfo(jnp.result_type(t)).eps * T
    v = 1.0 / (T - Ta)
    a = v / (Ta - Tj)
    j = a / Tj

    def rise(x):  # s over the acceleration phase, x in [0, Ta]
        s1 = j * x**3 / 6.0
        s2 = a / 6.0 * (3.0 * x**2 - 3.0 * Tj * x + Tj**2)
        s3 = v * (x - 0.5 * Ta) + j * (Ta - x) ** 3 / 6.0
        return jnp.where(x < Tj - tol, s1, jnp.where(x <= Ta - Tj + tol, s2, s3))

    s_mid = v * (t - 0.5 * Ta)
    return jnp.where(t < Ta - tol, rise(t), jnp.where(t <= T - Ta + tol, s_mid, 1.0 - rise(T - t)))


def speed_law(task, t):
    """The task's own speed law s(t) (``task.law``: trapezoid or double_s) at time t [s]."""
    dtype = jnp.result_type(t)
    T, ramp = jnp.asarray(task.duration, dtype), jnp.asarray(task.ramp, dtype)
    if task.law == "double_s":
        return double_s_law(t, T, ramp, jnp.asarray(task.jerk_time, dtype))
    return trapezoidal_law(t, T, ramp)


# ---------------------------------------------------------------------------------------
# The straight line (the paper's path).


def line_point(start, end, s):
    """Point ``start + s (end - start)`` of a segment as a 3-tuple, for a path parameter ``s``.

    ``s`` may be a scalar, an array or a Taylor jet (:class:`jaxenergy._algebra.J2`); start and
    end are 3-sequences [m].
    """
    return tuple(start[i] + s * (end[i] - start[i]) for i in range(3))


def straight_line(t, start, end, duration, ramp):
    """Point (3,) on the straight line from ``start`` to ``end`` [m] at time t [s]."""
    return jnp.stack(line_point(start, end, trapezoidal_law(t, duration, ramp)))


# ---------------------------------------------------------------------------------------
# Geometry of the other kinds.


def _norm(x):
    """|x| along the last axis, gradient-safe at 0 (double where)."""
    sq = jnp.sum(x * x, axis=-1)
    ok = sq > 0
    return jnp.where(ok, jnp.sqrt(jnp.where(ok, sq, 1.0)), 0.0)


def _unit(x):
    n = _norm(x)
    return x / jnp.where(n > 0, n, 1.0)[..., None]


class Pieces(NamedTuple):
    """Lines and circular arcs laid end to end, (K, ...) arrays (K static)."""

    sigma0: jax.Array   # (K,) arc length at the start of each piece [m]
    length: jax.Array   # (K,) [m]
    origin: jax.Array   # (K, 3) start point (line) or centre (arc) [m]
    e1: jax.Array       # (K, 3) line: direction; arc: unit vector from the centre to the start
    e2: jax.Array       # (K, 3) line: unused; arc: unit vector along the motion at the start
    radius: jax.Array   # (K,) arc radius [m] (1 for lines, unused)
    is_arc: np.ndarray  # (K,) bool (static values)


def _safe_arccos(c):
    ok = (c > -1.0) & (c < 1.0)
    return jnp.where(ok, jnp.arccos(jnp.where(ok, c, 0.0)), jnp.where(c >= 1.0, 0.0, jnp.pi))


def polyline_pieces(points, blend, corners) -> Pieces:
    """Pieces of a polyline with UR blends (docs/model.md, "Tool paths").

    Args:
      points: (n, 3) corner points [m]; blend: () blend radius [m];
      corners: (n - 2,) static bools: the inner corner carries a blend arc (not collinear).
    """
    P = jnp.asarray(points)
    d = P[1:] - P[:-1]
    seg = _norm(d)
    u = d / seg[:, None]
    n = P.shape[0]
    pieces = []  # (origin, e1, e2, radius, length, is_arc)
    one = jnp.ones((), P.dtype)
    for i in range(n - 1):
        trim0 = blend if i > 0 and corners[i - 1] else 0.0
        trim1 = blend if i < n - 2 and corners[i] else 0.0
        pieces.append((P[i] + trim0 * u[i], u[i], u[i], one, seg[i] - trim0 - trim1, False))
        if i < n - 2 and corners[i]:
            a, b = u[i], u[i + 1]
            phi = _safe_arccos(jnp.dot(a, b))
            half = 0.5 * phi
            r = blend / jnp.tan(half)
            centre = P[i + 1] + _unit(b - a) * (blend / jnp.sin(half))
            t1 = P[i + 1] - blend * a
            pieces.append((centre, (t1 - centre) / r, a, r, r * phi, True))
    return _stack_pieces(pieces)


def _stack_pieces(pieces) -> Pieces:
    length = jnp.stack([jnp.asarray(p[4]) for p in pieces])
    sigma0 = jnp.concatenate([jnp.zeros((1,), length.dtype), jnp.cumsum(length)[:-1]])
    return Pieces(sigma0=sigma0, length=length, origin=jnp.stack([p[0] for p in pieces]),
                  e1=jnp.stack([p[1] for p in pieces]), e2=jnp.stack([p[2] for p in pieces]),
                  radius=jnp.stack([jnp.asarray(p[3]) for p in pieces]),
                  is_arc=np.array([p[5] for p in pieces], dtype=bool))


def circle_through(a, b, c):
    """Centre (3,), radius (), unit normal (3,) of the circle through three points (3,).

    Circumcentre ``a + ((|u|^2 w - |w|^2 u) x n) / (2 |n|^2)``, u = b - a, w = c - a,
    n = u x w; the normal ``n / |n|`` orients a -> b -> c counter-clockwise.
    """
    u, w = b - a, c - a
    n = jnp.cross(u, w)
    n2 = jnp.dot(n, n)
    off = (jnp.dot(w, w) * jnp.cross(n, u) + jnp.dot(u, u) * jnp.cross(w, n)) / (2.0 * n2)
    return a + off, _norm(off), n / jnp.sqrt(n2)


def arc_geometry(start, via, end):
    """(centre, radius, e1, e2, angle to via, total angle) of the arc start -> via -> end."""
    a, b, c = (jnp.asarray(x) for x in (start, via, end))
    centre, r, n = circle_through(a, b, c)
    e1 = (a - centre) / r
    e2 = jnp.cross(n, e1)

    def angle(x):
        y = x - centre
        ang = jnp.arctan2(jnp.dot(y, e2), jnp.dot(y, e1))
        return jnp.where(ang < 0.0, ang + 2.0 * jnp.pi, ang)

    return centre, r, e1, e2, angle(b), angle(c)


def arc_pieces(points) -> Pieces:
    """One arc piece from start, via, end (rows of ``points``, (3, 3))."""
    P = jnp.asarray(points)
    centre, r, e1, e2, _, total = arc_geometry(P[0], P[1], P[2])
    return _stack_pieces([(centre, e1, e2, r, r * total, True)])


def _piece_index(pc: Pieces, sigma):
    """Index of the piece that holds arc length ``sigma``, with the junction rule.

    At a junction (to :data:`JUNCTION_TOL`) a line piece wins (lines are closed intervals);
    between two arcs, the following arc.
    """
    K = pc.length.shape[0]
    if K == 1:
        return jnp.zeros((), jnp.int32)
    idx = jnp.sum(sigma >= pc.sigma0[1:]).astype(jnp.int32)  # the containing piece (following at a tie)
    is_arc = jnp.asarray(pc.is_arc)
    start = pc.sigma0[idx]
    end = start + pc.length[idx]
    prev_line = (idx > 0) & ~is_arc[jnp.maximum(idx - 1, 0)]
    take_prev = (sigma - start <= JUNCTION_TOL) & prev_line
    take_next = (end - sigma <= JUNCTION_TOL) & (idx < K - 1) & is_arc[idx]
    return jnp.where(take_prev, idx - 1, jnp.where(take_next, idx + 1, idx))


def pieces_frame(pc: Pieces, sigma):
    """P, dP/dsigma, d2P/dsigma2 (each (3,)) at arc length ``sigma`` [m] of a piece table."""
    k = _piece_index(pc, sigma)
    x = sigma - pc.sigma0[k]
    o, e1, e2, r = pc.origin[k], pc.e1[k], pc.e2[k], pc.radius[k]
    psi = x / r
    c, s = jnp.cos(psi), jnp.sin(psi)
    radial = c * e1 + s * e2
    arc = (o + r * radial, -s * e1 + c * e2, -radial / r)
    line = (o + x * e1, e1, jnp.zeros_like(e1))
    is_arc = jnp.asarray(pc.is_arc)[k]
    return tuple(jnp.where(is_arc, a, b) for a, b in zip(arc, line))


# ---------------------------------------------------------------------------------------
# C2 cubic spline through points, chord-length knots, not-a-knot ends, by arc length.


class Spline(NamedTuple):
    """Cubic spline C(u) in Hermite form with its arc-length table."""

    knots: jax.Array        # (n,) chord-length knots u_i [m]
    points: jax.Array       # (n, 3)
    slopes: jax.Array       # (n, 3) C'(u_i)
    # (M + 1,) parameter and arc length of the table nodes (SPLINE_SUBDIVISIONS per interval)
    table_u: jax.Array
    table_sigma: jax.Array


def spline_slopes(x, y):
    """Slopes (n, 3) of the C2 cubic spline through y (n, 3) at knots x (n,), not-a-knot ends.

    The linear system of ``scipy.interpolate.CubicSpline(bc_type="not-a-knot")``
    (scipy/interpolate/_cubic.py), dense; 3 points give the parabola through them.
    """
    n = x.shape[0]
    dx = jnp.diff(x)
    slope = jnp.diff(y, axis=0) / dx[:, None]
    if n == 3:
        Am = jnp.array([[1.0, 1.0, 0.0], [0.0, 0.0, 0.0], [0.0, 1.0, 1.0]], dtype=x.dtype)
        Am = Am.at[1].set(jnp.stack([dx[1], 2.0 * (dx[0] + dx[1]), dx[0]]))
        b = jnp.stack([2.0 * slope[0], 3.0 * (dx[0] * slope[1] + dx[1] * slope[0]), 2.0 * slope[1]])
        return jnp.linalg.solve(Am, b)
    Am = jnp.zeros((n, n), x.dtype)
    rows = jnp.arange(1, n - 1)
    Am = Am.at[rows, rows].set(2.0 * (dx[:-1] + dx[1:]))
    Am = Am.at[rows, rows + 1].set(dx[:-1])
    Am = Am.at[rows, rows - 1].set(dx[1:])
    b = jnp.zeros((n, y.shape[1]), y.dtype)
    b = b.at[1:-1].set(3.0 * (dx[1:, None] * slope[:-1] + dx[:-1, None] * slope[1:]))
    d0 = x[2] - x[0]
    Am = Am.at[0, 0].set(dx[1]).at[0, 1].set(d0)
    b = b.at[0].set(((dx[0] + 2.0 * d0) * dx[1] * slope[0] + dx[0] ** 2 * slope[1]) / d0)
    d1 = x[-1] - x[-3]
    Am = Am.at[-1, -1].set(dx[-2]).at[-1, -2].set(d1)
    b = b.at[-1].set((dx[-1] ** 2 * slope[-2] + (2.0 * d1 + dx[-1]) * dx[-2] * slope[-1]) / d1)
    return jnp.linalg.solve(Am, b)


def _hermite(sp_knots, sp_points, sp_slopes, i, u):
    """C, C', C'' (3,) of the spline's interval i at parameter u."""
    x0, h = sp_knots[i], sp_knots[i + 1] - sp_knots[i]
    y0, y1, m0, m1 = sp_points[i], sp_points[i + 1], sp_slopes[i], sp_slopes[i + 1]
    delta = (y1 - y0) / h
    c2 = (3.0 * delta - 2.0 * m0 - m1) / h
    c3 = (m0 + m1 - 2.0 * delta) / h**2
    x = u - x0
    return (y0 + x * (m0 + x * (c2 + x * c3)), m0 + x * (2.0 * c2 + 3.0 * x * c3), 2.0 * c2 + 6.0 * x * c3)


def _speed(sp_knots, sp_points, sp_slopes, i, u):
    return _norm(_hermite(sp_knots, sp_points, sp_slopes, i, u)[1])


def _integral(knots, points, slopes, i, a, b):
    """Arc length of interval i's cubic from parameter a to b (8-point Gauss-Legendre)."""
    mid, half = 0.5 * (a + b), 0.5 * (b - a)
    nodes = mid + half * jnp.asarray(_GL_NODES, knots.dtype)
    speeds = jax.vmap(lambda u: _speed(knots, points, slopes, i, u))(nodes)
    return half * jnp.dot(jnp.asarray(_GL_WEIGHTS, knots.dtype), speeds)


def spline_table(points) -> Spline:
    """The spline through ``points`` (n, 3), n >= 3, with its arc-length table."""
    P = jnp.asarray(points)
    chords = _norm(jnp.diff(P, axis=0))
    knots = jnp.concatenate([jnp.zeros((1,), P.dtype), jnp.cumsum(chords)])
    slopes = spline_slopes(knots, P)
    n, S = P.shape[0], SPLINE_SUBDIVISIONS
    frac = jnp.arange(S + 1, dtype=P.dtype) / S
    us, lengths = [knots[:1]], []
    for i in range(n - 1):
        ui = knots[i] + frac * (knots[i + 1] - knots[i])
        lengths.append(jax.vmap(lambda a, b: _integral(knots, P, slopes, i, a, b))(ui[:-1], ui[1:]))
        us.append(ui[1:])
    table_sigma = jnp.concatenate([jnp.zeros((1,), P.dtype), jnp.cumsum(jnp.concatenate(lengths))])
    return Spline(knots=knots, points=P, slopes=slopes, table_u=jnp.concatenate(us), table_sigma=table_sigma)


SPLINE_NEWTON = 3
"""Newton steps of the arc-length inversion (from the table's cubic Hermite guess)."""


def spline_parameter(sp: Spline, sigma):
    """Spline parameter u and its knot interval at arc length ``sigma`` [m].

    Table node j below sigma, cubic Hermite guess of u(sigma) on [sigma_j, sigma_j+1] (exact
    slopes du/dsigma = 1 / |C'|), then Newton on ``sigma_j + int_{u_j}^u |C'| - sigma = 0``;
    the last step is differentiated (implicit function theorem), the others are not.
    """
    S = SPLINE_SUBDIVISIONS
    M = sp.table_u.shape[0] - 1
    j = jnp.clip(jnp.sum(sigma >= sp.table_sigma[1:-1]).astype(jnp.int32), 0, M - 1)
    i = j // S
    u0, u1 = sp.table_u[j], sp.table_u[j + 1]
    s0, s1 = sp.table_sigma[j], sp.table_sigma[j + 1]
    args = (sp.knots, sp.points, sp.slopes, i)
    h = s1 - s0
    x = (sigma - s0) / h
    g0, g1 = h / _speed(*args, u0), h / _speed(*args, u1)
    # cubic Hermite of u over x in [0, 1]
    u = (u0 * (1 + 2 * x) * (1 - x) ** 2 + g0 * x * (1 - x) ** 2 + u1 * x**2 * (3 - 2 * x) - g1 * x**2 * (1 - x))

    def newton(u):
        return u - (s0 + _integral(*args, u0, u) - sigma) / _speed(*args, u)

    ug = jax.lax.stop_gradient(u)
    for _ in range(SPLINE_NEWTON - 1):
        ug = jax.lax.stop_gradient(newton(ug))
    return newton(ug), i


def spline_frame(sp: Spline, sigma):
    """P, dP/dsigma, d2P/dsigma2 (each (3,)) of the arc-length spline at ``sigma`` [m]."""
    u, i = spline_parameter(sp, sigma)
    C, C1, C2 = _hermite(sp.knots, sp.points, sp.slopes, i, u)
    speed = _norm(C1)
    T = C1 / speed
    return C, T, (C2 - jnp.dot(C2, T) * T) / speed**2


# ---------------------------------------------------------------------------------------
# A task's path: geometry, length, frame, position jet.


def pieces_is_arc(kind, corners) -> np.ndarray:
    """Static (K,) flags of a polyline's or an arc's pieces: which are arcs."""
    if kind == "arc":
        return np.array([True])
    flags = [False]
    for has_arc in corners:
        flags += [True, False] if has_arc else [False]
    return np.array(flags, dtype=bool)


def build_tables(kind, corners, points, blend):
    """The derived leaves of a path (arrays): a polyline's or an arc's piece table (without the
    static ``is_arc``), a spline's :class:`Spline`; () for a line."""
    if kind == "polyline":
        return tuple(polyline_pieces(points, blend, corners))[:-1]
    if kind == "arc":
        return tuple(arc_pieces(points))[:-1]
    if kind in ("spline", "points"):
        return tuple(spline_table(points))
    return ()


@functools.partial(jax.custom_jvp, nondiff_argnums=(0, 1))
def _stored(kind, corners, inputs, stored):
    """``stored`` (the task's precomputed :func:`build_tables` of ``inputs``), differentiable in
    ``inputs`` (points, blend) as :func:`build_tables` is: the value costs nothing per sample; a
    derivative pass with respect to the points differentiates the table's construction."""
    del inputs
    return stored


@_stored.defjvp
def _stored_jvp(kind, corners, primals, tangents):
    inputs, stored = primals
    _, out_dot = jax.jvp(lambda x: build_tables(kind, corners, *x), (inputs,), (tangents[0],))
    return stored, out_dot


def geometry(task, dtype=jnp.float64):
    """The task's path data (line: None; polyline/arc: :class:`Pieces`; spline: :class:`Spline`).

    The tables are the task's own (``task.tables``, built with the task), cast to ``dtype``.
    """
    if task.kind == "line":
        return None
    inputs = (jnp.asarray(task.points, dtype), jnp.asarray(task.blend, dtype))
    if task.tables:
        stored = tuple(jnp.asarray(x, dtype) for x in task.tables)
        tables = _stored(task.kind, task.corners, inputs, stored)
    else:
        tables = build_tables(task.kind, task.corners, *inputs)
    if task.kind in ("polyline", "arc"):
        return Pieces(*tables, is_arc=pieces_is_arc(task.kind, task.corners))
    return Spline(*tables)


def path_length(task, dtype=jnp.float64, geo=None):
    """Arc length L [m] of the task's path."""
    if task.kind == "line":
        a, b = jnp.asarray(task.start, dtype), jnp.asarray(task.end, dtype)
        return _norm(b - a)
    geo = geometry(task, dtype) if geo is None else geo
    if isinstance(geo, Pieces):
        return jnp.sum(geo.length)
    return geo.table_sigma[-1]


def path_frame(task, sigma, geo=None):
    """P, dP/dsigma, d2P/dsigma2 (each (3,)) at arc length ``sigma`` [m] of the task's path."""
    dtype = jnp.result_type(sigma)
    geo = geometry(task, dtype) if geo is None else geo
    if task.kind == "line":
        a, b = jnp.asarray(task.start, dtype), jnp.asarray(task.end, dtype)
        L = _norm(b - a)
        T = (b - a) / L
        return a + sigma * T, T, jnp.zeros_like(T)
    if isinstance(geo, Pieces):
        return pieces_frame(geo, sigma)
    return spline_frame(geo, sigma)


def position_jet(task, s):
    """Tool position (3-tuple of ``A.J2``) at the progress jet ``s`` (``A.J2`` of s(t)).

    The line is ``start + s (end - start)`` (:func:`line_point`, the paper's formula); the
    other kinds ``P(L s)`` with ``d/dt = P' L s'`` and ``d2/dt2 = P'' (L s')^2 + P' L s''``.
    """
    dtype = jnp.result_type(s.v)
    if task.kind == "line":
        return line_point(tuple(jnp.asarray(v, dtype) for v in task.start),
                          tuple(jnp.asarray(v, dtype) for v in task.end), s)
    geo = geometry(task, dtype)
    L = path_length(task, dtype, geo)
    sig = s * L
    P, T, N = path_frame(task, sig.v, geo)
    return tuple(A.J2(P[i], T[i] * sig.d, N[i] * sig.d * sig.d + T[i] * sig.dd) for i in range(3))


def path_point(task, s):
    """Tool position (3,) [m] at normalised arc length s (a scalar) of the task's path."""
    p = position_jet(task, A.jet_const(jnp.asarray(s)))
    return jnp.stack([x.v for x in p])


def path_position(task, t):
    """Tool position (3,) [m] at time t [s] under the task's own speed law."""
    return path_point(task, speed_law(task, t))


def defining_arc_lengths(task, dtype=jnp.float64):
    """(m,) arc lengths [m] of the defining points that ``nominal_points`` attach to.

    line: start, end; arc: start, via, end; polyline: each point (a blended corner at the
    middle of its arc); spline and points: each point.
    """
    geo = geometry(task, dtype)
    L = path_length(task, dtype, geo)
    zero = jnp.zeros((1,), dtype)
    if task.kind == "line":
        return jnp.concatenate([zero, L[None]])
    if task.kind == "arc":
        P = jnp.asarray(task.points, dtype)
        _, r, _, _, via, _ = arc_geometry(P[0], P[1], P[2])
        return jnp.concatenate([zero, (r * via)[None], L[None]])
    if task.kind == "polyline":
        inner, k = [], 0
        for has_arc in task.corners:
            k += 1  # the line piece before the corner
            end_line = geo.sigma0[k - 1] + geo.length[k - 1]
            if has_arc:
                inner.append(end_line + 0.5 * geo.length[k])
                k += 1
            else:
                inner.append(end_line)
        return jnp.concatenate([zero] + [jnp.stack(inner)] * bool(inner) + [L[None]])
    # spline: table node at each knot
    return geo.table_sigma[::SPLINE_SUBDIVISIONS]


# ---------------------------------------------------------------------------------------
# Nominal orientation along the path (slerp between the defining points' orientations).


def _axis_angle(R):
    """Unit axis (3,) and angle () in [0, pi) of a rotation matrix; axis x for the identity."""
    w = jnp.stack([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    s = _norm(w)  # 2 sin(angle)
    c = jnp.trace(R) - 1.0  # 2 cos(angle)
    angle = jnp.arctan2(s, c)
    ok = s > 1e-12
    axis = jnp.where(ok, w / jnp.where(ok, s, 1.0), jnp.array([1.0, 0.0, 0.0], R.dtype))
    return axis, angle


def _skew(k):
    z = jnp.zeros((), k.dtype)
    return jnp.stack([jnp.stack([z, -k[2], k[1]]), jnp.stack([k[2], z, -k[0]]), jnp.stack([-k[1], k[0], z])])


def nominal_rotation_jet(task, s, rotations):
    """Nominal tool orientation (row tuples of ``A.J2``) at the progress jet ``s``: slerp.

    ``R_k exp(u [w_k])``, u the fraction of the arc length between defining points k and k+1,
    ``w_k`` the rotation vector of ``R_k^T R_{k+1}`` (Shoemake, "Animating rotation with
    quaternion curves", SIGGRAPH 1985). Relative rotations of pi (ambiguous) are rejected by
    the task-file check.

    Args:
      s: ``A.J2`` of the normalised arc length; rotations: (m, 3, 3) the defining points'
        nominal orientations.
    """
    dtype = jnp.result_type(s.v)
    marks = defining_arc_lengths(task, dtype)
    L = marks[-1]
    sig = s * L
    m = marks.shape[0]
    k = jnp.clip(jnp.sum(sig.v >= marks[1:-1]).astype(jnp.int32), 0, m - 2)
    Ra, Rb = rotations[k], rotations[k + 1]
    axis, angle = _axis_angle(Ra.T @ Rb)
    frac = (sig - marks[k]) / (marks[k + 1] - marks[k])
    a = frac * angle
    c, sn = jnp.cos(a.v), jnp.sin(a.v)
    cj, sj = A.jet_cos_sin(c, sn, a)
    K = _skew(axis)
    K2 = K @ K
    eye = jnp.eye(3, dtype=dtype)
    rot = tuple(tuple(eye[i, j] + sj * K[i, j] + (1.0 - cj) * K2[i, j] for j in range(3)) for i in range(3))
    return tuple(tuple(sum((rot[l][j] * Ra[i, l] for l in range(3)), A.jet_const(jnp.zeros((), dtype)))
                       for j in range(3)) for i in range(3))


def nominal_frame(task, t):
    """(3, 3) ``R_n(sigma(t)) R(nominal)^T``: what turns a constant orientation ``R(rpy)`` into
    the one about the slerped nominal at time t (identity without ``nominal_points``)."""
    dtype = jnp.result_type(t)
    if not task.nominal_points:
        return jnp.eye(3, dtype=dtype)
    s = A.jet_const(speed_law(task, t))
    rotations = jax.vmap(rpy_to_matrix)(jnp.asarray(task.nominal_points, dtype))
    Rn = A.mat_to_array(tuple(tuple(x.v for x in row) for row in nominal_rotation_jet(task, s, rotations)))
    return Rn @ rpy_to_matrix(jnp.asarray(task.nominal, dtype)).T


def tool_motion(task, t):
    """Tool speed |p'| [m/s] and acceleration |p''| [m/s^2] at time t under the task's own law."""
    s = A.J2(*A.jet_of(lambda u: speed_law(task, u), t))
    p = position_jet(task, s)
    v = jnp.sqrt(sum(x.d * x.d for x in p))
    a = jnp.sqrt(sum(x.dd * x.dd for x in p))
    return v, a


def arc_length_at(task, t):
    """Arc length [m] travelled at time t [s] under the task's own speed law."""
    dtype = jnp.result_type(t)
    return path_length(task, dtype) * speed_law(task, t)


__all__ = ["tool_motion", "nominal_frame", "arc_length_at", "trapezoidal_law", "double_s_law", "speed_law", "line_point", "straight_line", "path_length",
           "path_frame", "position_jet", "path_point", "path_position", "defining_arc_lengths",
           "nominal_rotation_jet", "geometry", "polyline_pieces", "arc_geometry", "spline_table",
           "spline_slopes", "circle_through", "PATH_KINDS", "SPEED_LAWS", "JUNCTION_TOL"]
