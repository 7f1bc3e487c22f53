"""Tool paths: every kind's position, velocity and acceleration against finite differences and
closed forms, arc length, the junction rule, the double-S law, slerped nominal orientation,
gradients to the waypoints, and malformed [path] tables and CSV files."""

from __future__ import annotations

import math
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import quad
from scipy.interpolate import CubicSpline

from jaxenergy import path as P
from jaxenergy.errors import TaskError, UnreachableError
from jaxenergy.reach import check_reachable
from jaxenergy.robot import ur5
from jaxenergy.rotation import rpy_to_matrix
from jaxenergy.task import Task, stack_tasks
from jaxenergy.taskfile import load_builtin, load_task, loads_task, task_to_toml
from jaxenergy.trajectory import tool_pose, tool_pose_jet
from paths import Lazy

T, RAMP = 2.0, 0.4
BASE = dict(start=(0.0, 0.0, 0.0), end=(0.0, 0.0, 0.0), duration=T, ramp=RAMP, nominal=(0.0, 0.0, math.pi),
            free=(), lower=(0.0, 0.0, math.pi), upper=(0.0, 0.0, math.pi), dt=0.01)
POLY = ((0.3, 0.2, 0.1), (0.5, 0.2, 0.1), (0.5, 0.4, 0.1), (0.3, 0.4, 0.15))
ARC = ((0.4, 0.0, 0.2), (0.5, 0.1, 0.2), (0.4, 0.2, 0.25))
SPL = ((0.3, 0.2, 0.1), (0.4, 0.25, 0.12), (0.5, 0.2, 0.1), (0.55, 0.3, 0.2), (0.5, 0.4, 0.1))


def make(kind, points, **kw):
    return Task(**BASE, kind=kind, points=points, **kw)


TASKS = Lazy({"polyline": lambda: make("polyline", POLY, blend=0.03), "arc": lambda: make("arc", ARC),
              "spline": lambda: make("spline", SPL), "double_s": lambda: make("spline", SPL, law="double_s", jerk_time=0.1)})


def jet(task, t):
    """(p, v, a) (3,) each, from the pipeline's tool pose jet."""
    _, p = tool_pose_jet(task, lambda u: jnp.asarray(task.nominal) + 0.0 * u, jnp.asarray(t))
    return tuple(jnp.stack([getattr(x, k) for x in p]) for k in ("v", "d", "dd"))


@pytest.fixture(scope="module")
def jets():
    """Jets of every task on one grid (one compiled program per kind)."""
    ts = jnp.linspace(0.013, T - 0.013, 97)
    return ts, {k: jax.jit(jax.vmap(lambda t, task=task: jet(task, t)))(ts) for k, task in TASKS.items()}


@pytest.mark.parametrize("kind", sorted(TASKS))
def test_jets_match_finite_differences(kind, jets):
    """Velocity and acceleration of the tool against central differences of its position."""
    task = TASKS[kind]
    ts, all_jets = jets
    p, v, a = (np.asarray(x) for x in all_jets[kind])
    pos = jax.jit(jax.vmap(lambda t: P.path_position(task, t)))
    h = 1e-4
    # samples away from the speed law's switch instants and the path's junctions (jumps of a)
    fd_v = (np.asarray(pos(ts + h)) - np.asarray(pos(ts - h))) / (2 * h)
    fd_a = (np.asarray(pos(ts + h)) - 2 * np.asarray(pos(ts)) + np.asarray(pos(ts - h))) / h**2
    np.testing.assert_allclose(p, np.asarray(pos(ts)), atol=1e-15)
    np.testing.assert_allclose(v, fd_v, atol=1e-7)  # O(h^2) truncation of the central difference
    smooth = np.all(np.abs(fd_a - a) < 1e-3, axis=1)
    assert smooth.mean() > 0.9, f"{kind}: only {smooth.mean():.0%} of samples agree"  # jumps: few samples


@pytest.mark.parametrize("kind", sorted(TASKS))
def test_speed_is_L_times_s_dot_and_path_unit_speed(kind, jets):
    """|v| = L s'(t) for every kind (P is arc-length parametrised)."""
    task = TASKS[kind]
    ts, all_jets = jets
    v = np.asarray(all_jets[kind][1])
    L = float(P.path_length(task))
    sd = np.asarray(jax.vmap(jax.grad(lambda t: P.speed_law(task, t)))(ts))
    np.testing.assert_allclose(np.linalg.norm(v, axis=1), L * sd, rtol=1e-9, atol=1e-12)


def test_arc_closed_forms(jets):
    """Arc: radius to the circumcentre, length r * angle, normal acceleration (L s')^2 / r."""
    task = TASKS["arc"]
    a, b, c = (np.asarray(x) for x in ARC)
    # circumcentre by hand: equidistant from the three points, in their plane
    n = np.cross(b - a, c - a)
    centre = np.linalg.solve(np.array([2 * (b - a), 2 * (c - a), n]), np.array([b @ b - a @ a, c @ c - a @ a, n @ a]))
    r = np.linalg.norm(a - centre)
    ea, ec, ev = a - centre, c - centre, b - centre
    angle = lambda x, y: math.atan2(np.linalg.norm(np.cross(x, y)), x @ y)  # noqa: E731
    short = angle(ea, ec)
    # via on the short arc iff the angles a -> via and via -> c add up to the short angle
    ang = short if abs(angle(ea, ev) + angle(ev, ec) - short) < 1e-12 else 2 * math.pi - short
    L = float(P.path_length(task))
    assert L == pytest.approx(r * ang, rel=1e-13)
    ts, all_jets = jets
    p, v, acc = (np.asarray(x) for x in all_jets["arc"])
    np.testing.assert_allclose(np.linalg.norm(p - centre, axis=1), r, rtol=1e-12)
    sd = np.asarray(jax.vmap(jax.grad(lambda t: P.speed_law(task, t)))(ts))
    sdd = np.asarray(jax.vmap(jax.grad(jax.grad(lambda t: P.speed_law(task, t))))(ts))
    inward = (centre - p) / r
    np.testing.assert_allclose(np.sum(acc * inward, axis=1), (L * sd) ** 2 / r, rtol=1e-9, atol=1e-12)
    tangent = v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-300)
    moving = L * sd > 1e-6
    np.testing.assert_allclose(np.sum(acc * tangent, axis=1)[moving], (L * sdd)[moving], rtol=1e-9, atol=1e-10)
    # the path passes through the via point
    sigma_via = float(P.defining_arc_lengths(task)[1])
    np.testing.assert_allclose(np.asarray(P.path_point(task, sigma_via / L)), b, atol=1e-14)


def test_polyline_blend_geometry():
    """Tangent points at distance blend from each corner, arc radius blend / tan(phi / 2), length
    = segments - 2 blend + r phi per corner; straight pieces have zero acceleration."""
    task = TASKS["polyline"]
    blend = 0.03
    pts = np.asarray(POLY)
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    u = np.diff(pts, axis=0) / seg[:, None]
    phi = np.arccos(np.sum(u[:-1] * u[1:], axis=1))
    r = blend / np.tan(phi / 2)
    assert float(P.path_length(task)) == pytest.approx(seg.sum() - 2 * blend * len(phi) + np.sum(r * phi), rel=1e-14)
    pc = P.geometry(task)
    assert list(pc.is_arc) == [False, True, False, True, False]
    np.testing.assert_allclose(np.asarray(pc.radius)[[1, 3]], r, rtol=1e-13)
    L = float(P.path_length(task))
    for k in (1, 3):  # the arcs start and end at the tangent points
        s0, s1 = float(pc.sigma0[k]), float(pc.sigma0[k] + pc.length[k])
        c = k // 2 + 1
        np.testing.assert_allclose(np.asarray(P.path_point(task, s0 / L)), pts[c] - blend * u[c - 1], atol=1e-14)
        np.testing.assert_allclose(np.asarray(P.path_point(task, s1 / L)), pts[c] + blend * u[c], atol=1e-14)
        # mid-arc: normal acceleration of the unit-speed path = 1 / r
        _, _, N = P.path_frame(task, jnp.asarray(0.5 * (s0 + s1)))
        assert float(jnp.linalg.norm(N)) == pytest.approx(1 / r[c - 1], rel=1e-12)


def test_junction_rule():
    """On a line/arc junction (to 1e-9 m) the line's values; between two arcs, the following arc's."""
    task = TASKS["polyline"]
    pc = P.geometry(task)
    for k in (1, 2, 3, 4):  # junctions: line|arc, arc|line, line|arc, arc|line
        s = float(pc.sigma0[k])
        for ds in (-5e-10, 0.0, 5e-10):
            _, _, N = P.path_frame(task, jnp.asarray(s + ds))
            assert float(jnp.linalg.norm(N)) == 0.0, (k, ds)  # the straight piece wins
        _, _, N = P.path_frame(task, jnp.asarray(s + (2e-9 if pc.is_arc[k] else -2e-9)))
        assert float(jnp.linalg.norm(N)) > 1.0  # beyond the tolerance: the arc
    # two arcs back to back (blend = half of the middle segment): the following arc
    pts = ((0.0, 0.0, 0.0), (0.1, 0.0, 0.0), (0.1, 0.1, 0.0), (0.2, 0.1, 0.0))
    t2 = make("polyline", pts, blend=0.05)
    pc2 = P.geometry(t2)
    assert float(pc2.length[2]) == pytest.approx(0.0, abs=1e-15)  # zero-length line between the arcs
    pts_arcs = ((0.0, 0.0, 0.0), (0.1, 0.0, 0.0), (0.1, 0.1, 0.0), (0.0, 0.1, 0.0))
    t3 = make("polyline", pts_arcs, blend=0.05)
    pc3 = P.geometry(t3)
    idx = jax.jit(lambda s: P._piece_index(pc3, s))
    assert int(idx(pc3.sigma0[2])) == 2  # line of length 0 at the junction wins, as the rule says
    # a real arc|arc junction from a piece table without the line between
    arcs = P.Pieces(sigma0=jnp.array([0.0, 1.0]), length=jnp.array([1.0, 1.0]), origin=jnp.zeros((2, 3)),
                    e1=jnp.eye(3)[:2], e2=jnp.eye(3)[1:], radius=jnp.ones(2), is_arc=np.array([True, True]))
    for ds in (-5e-10, 0.0, 5e-10):
        assert int(P._piece_index(arcs, jnp.asarray(1.0 + ds))) == 1


def test_collinear_corner_and_two_point_polyline_are_lines():
    t = loads_task(_toml('kind = "polyline"\npoints = [[0.3, 0.1, 0.2], [0.4, 0.1, 0.2], [0.5, 0.1, 0.2]]'))
    assert t.corners == (False,)
    assert float(P.path_length(t)) == pytest.approx(0.2, rel=1e-14)
    line = loads_task(_toml('start = [0.3, 0.1, 0.2]\nend = [0.5, 0.1, 0.2]'))
    two = loads_task(_toml('kind = "polyline"\npoints = [[0.3, 0.1, 0.2], [0.5, 0.1, 0.2]]'))
    assert two == line and two.kind == "line"
    assert jax.tree_util.tree_structure(two) == jax.tree_util.tree_structure(line)


def test_spline_matches_scipy_and_arc_length():
    """The spline is scipy's not-a-knot CubicSpline on chord-length knots; its length to 1e-9."""
    task = TASKS["spline"]
    pts = np.asarray(SPL)
    knots = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    cs = CubicSpline(knots, pts, bc_type="not-a-knot")
    sp = P.geometry(task)
    np.testing.assert_allclose(np.asarray(sp.slopes), cs(knots, 1), rtol=1e-12, atol=1e-13)
    L_ref = sum(quad(lambda u: np.linalg.norm(cs(u, 1)), knots[i], knots[i + 1], epsabs=1e-14, epsrel=1e-14)[0]
                for i in range(len(knots) - 1))
    L = float(P.path_length(task))
    assert abs(L - L_ref) < 1e-9 * L_ref
    # arc-length reparametrisation: position at sigma equals scipy's at the u whose length is sigma
    for frac in (0.1, 0.37, 0.5, 0.81):
        sigma = frac * L_ref
        from scipy.optimize import brentq
        u = brentq(lambda x: quad(lambda w: np.linalg.norm(cs(w, 1)), 0, x, epsabs=1e-14, epsrel=1e-14)[0] - sigma,
                   0, knots[-1], xtol=1e-15)
        Pp, Tt, N = (np.asarray(x) for x in P.path_frame(task, jnp.asarray(sigma)))
        np.testing.assert_allclose(Pp, cs(u), atol=1e-11)
        assert np.linalg.norm(Tt) == pytest.approx(1.0, abs=1e-12)
        assert abs(Tt @ N) < 1e-10  # unit speed: acceleration normal to the tangent
    # three points: the parabola through them (scipy's special case)
    t3 = make("spline", SPL[:3])
    knots3 = knots[:3]
    cs3 = CubicSpline(knots3, pts[:3], bc_type="not-a-knot")
    np.testing.assert_allclose(np.asarray(P.geometry(t3).slopes), cs3(knots3, 1), rtol=1e-12, atol=1e-13)


def test_points_csv_equals_spline(tmp_path):
    (tmp_path / "seam.csv").write_text("x,y,z\n" + "\n".join(",".join(map(repr, p)) for p in SPL) + "\n")
    text = _toml('kind = "points"\nfile = "seam.csv"')
    (tmp_path / "job.toml").write_text(text)
    t = load_task(tmp_path / "job.toml")
    s = loads_task(_toml('kind = "spline"\npoints = ' + str([list(p) for p in SPL])))
    assert t.kind == "points" and t.points == s.points
    assert float(P.path_length(t)) == float(P.path_length(s))
    # headerless, with roll, pitch, yaw columns
    rows = [f"{p[0]},{p[1]},{p[2]},0.0,0.0,{math.pi + 0.1 * i}" for i, p in enumerate(SPL)]
    (tmp_path / "seam6.csv").write_text("\n".join(rows))
    (tmp_path / "job6.toml").write_text(text.replace("seam.csv", "seam6.csv").replace(
        "nominal = [0.0, 0.0, 3.141592653589793]\n", ""))
    t6 = load_task(tmp_path / "job6.toml")
    assert len(t6.nominal_points) == 5 and t6.nominal == (0.0, 0.0, math.pi)


def test_double_s_law():
    """s(0) = 0, s(T) = 1, rest to rest, jerk +-j only, cruise speed 1 / (T - Ta); Tj -> 0: trapezoid."""
    Ta, Tj = 0.4, 0.1
    f = lambda t: P.double_s_law(t, T, Ta, Tj)  # noqa: E731
    ts = jnp.linspace(0.0, T, 2001)
    s = jax.vmap(f)(ts)
    v = jax.vmap(jax.grad(f))(ts)
    a = jax.vmap(jax.grad(jax.grad(f)))(ts)
    assert float(s[0]) == 0.0 and float(s[-1]) == pytest.approx(1.0, abs=1e-15)
    assert float(v[0]) == 0.0 and float(v[-1]) == pytest.approx(0.0, abs=1e-15)
    assert float(jnp.max(v)) == pytest.approx(1 / (T - Ta), rel=1e-12)
    amax = 1 / (T - Ta) / (Ta - Tj)
    assert float(jnp.max(a)) == pytest.approx(amax, rel=1e-12)
    j = jax.vmap(jax.grad(jax.grad(jax.grad(f))))(ts)
    assert float(jnp.max(jnp.abs(j))) == pytest.approx(amax / Tj, rel=1e-12)
    assert bool(jnp.all(jnp.abs(jnp.diff(a)) < 1.01 * (amax / Tj) * float(ts[1])))  # continuous: |da| <= j dt
    tr = jax.vmap(lambda t: P.trapezoidal_law(t, T, Ta))(ts)
    near = jax.vmap(lambda t: P.double_s_law(t, T, Ta, 1e-7))(ts)
    assert float(jnp.max(jnp.abs(near - tr))) < 1e-7


def test_nominal_points_slerp():
    """At each defining point the nominal orientation is that point's; halfway, half the turn."""
    rpys = ((0.0, 0.0, -2.356194490192345), (0.0, 0.0, -math.pi), (0.0, 0.0, -3.9269908169872414))
    task = Task(**dict(BASE, nominal=rpys[0], lower=rpys[0], upper=rpys[0]), kind="arc", points=ARC,
                nominal_points=rpys)
    marks = np.asarray(P.defining_arc_lengths(task))
    L = marks[-1]
    fn = lambda u: jnp.asarray(task.nominal) + 0.0 * u  # noqa: E731
    law = lambda t: t  # noqa: E731  progress = t, to place s exactly
    for k in range(3):
        R, _ = tool_pose(task, fn, jnp.asarray(marks[k] / L), law)
        np.testing.assert_allclose(np.asarray(R), np.asarray(rpy_to_matrix(jnp.asarray(rpys[k]))), atol=1e-14)
    R, _ = tool_pose(task, fn, jnp.asarray(0.5 * (marks[0] + marks[1]) / L), law)
    mid = rpy_to_matrix(jnp.asarray((0.0, 0.0, 0.5 * (rpys[0][2] + rpys[1][2]))))
    np.testing.assert_allclose(np.asarray(R), np.asarray(mid), atol=1e-14)  # about a fixed axis: half the angle
    # an offset of roll turns about the tool axis of the interpolated nominal
    off = lambda u: jnp.asarray(task.nominal) + jnp.array([0.2, 0.0, 0.0]) + 0.0 * u  # noqa: E731
    R2, _ = tool_pose(task, off, jnp.asarray(marks[1] / L), law)
    want = np.asarray(rpy_to_matrix(jnp.asarray(rpys[1]))) @ np.asarray(rpy_to_matrix(jnp.array([0.2, 0.0, 0.0])))
    np.testing.assert_allclose(np.asarray(R2), want, atol=1e-14)
    # the rotation jet against finite differences
    t0, h = 0.3, 1e-5
    Rj, _ = tool_pose_jet(task, off, jnp.asarray(t0))
    d = np.array([[x.d for x in row] for row in Rj])
    Rf = lambda t: np.asarray(tool_pose(task, off, jnp.asarray(t))[0])  # noqa: E731
    np.testing.assert_allclose(d, (Rf(t0 + h) - Rf(t0 - h)) / (2 * h), atol=1e-8)


def test_builtin_tasks_load_and_round_trip():
    for name in ("weld-seam", "paint-arc"):
        t = load_builtin(name)
        back = loads_task(task_to_toml(t))
        assert back == t and name in load_builtin.__globals__["builtin_task_names"]()
    w = load_builtin("weld-seam")
    assert w.kind == "polyline" and w.corners == (True, True)
    p = load_builtin("paint-arc")
    assert p.kind == "arc" and len(p.nominal_points) == 3


def test_gradient_reaches_waypoints():
    """d(length)/d(points) of each kind against central differences."""
    for kind, task in TASKS.items():
        g = jax.jit(jax.grad(lambda pts, task=task: P.path_length(task.replace(points=pts))))(task.points)
        g = np.asarray(g)
        pts = np.asarray(task.points)
        h = 1e-6
        for i, j in ((0, 0), (1, 1), (len(pts) - 1, 2)):
            up, dn = pts.copy(), pts.copy()
            up[i, j] += h
            dn[i, j] -= h
            fd = (float(P.path_length(task.replace(points=tuple(map(tuple, up)))))
                  - float(P.path_length(task.replace(points=tuple(map(tuple, dn)))))) / (2 * h)
            assert g[i, j] == pytest.approx(fd, abs=1e-7), (kind, i, j)


def test_preflight_names_arc_length_and_time():
    """A polyline that leaves the workspace mid-way: the error names the time and arc length."""
    text = _toml('kind = "polyline"\npoints = [[0.3, 0.3, 0.2], [0.3, 1.5, 0.2], [0.5, 0.3, 0.2]]\nblend = 0.05')
    task = loads_task(text)
    with pytest.raises(UnreachableError) as e:
        check_reachable(ur5(), task, box=False)
    msg = str(e.value)
    assert "\n" not in msg and "arc length" in msg and " at t = " in msg
    sigma = float(msg.split("arc length ")[1].split(" m")[0])
    assert 0.4 < sigma < 0.8  # beyond the UR5's reach of ~0.95 m from the shoulder, on the way out


# ---------------------------------------------------------------------------------------
# Malformed [path] tables and CSV files: one line each, naming the value.


def _toml(path_body: str, orientation: str = "nominal = [0.0, 0.0, 3.141592653589793]\nfree = []") -> str:
    return f"[path]\n{path_body}\nduration = 2.0\nramp = 0.4\n\n[orientation]\n{orientation}\n"


BAD_PATHS = [
    ('kind = "circle"\nstart = [0, 0, 0]\nend = [1, 0, 0]', '[path] kind = "circle"'),
    ("kind = 3\nstart = [0, 0, 0]\nend = [1, 0, 0]", "[path] kind = 3"),
    ('kind = "line"\nstart = [0.3, 0, 0]\nvia = [0.4, 0.1, 0]\nend = [0.5, 0, 0]', "[path] via"),
    ('start = [0.3, 0, 0]\nend = [0.5, 0, 0]\npoints = [[0, 0, 0], [1, 0, 0]]', "[path] points"),
    ('kind = "polyline"\npoints = [[0.3, 0, 0]]', "[path] points"),
    ('kind = "polyline"', "[path] points: missing"),
    ('kind = "polyline"\npoints = [[0.3, 0, 0], [0.4, 0]]', "[path] points[1]"),
    ('kind = "polyline"\npoints = [[0.3, 0, 0], [0.4, 0, "a"]]', "[path] points[1][2]"),
    ('kind = "polyline"\npoints = [[0.3, 0, 0], [0.5, 0, 0], [0.5, 0.2, 0]]', "[path] blend = 0.0"),
    ('kind = "polyline"\npoints = [[0.3, 0, 0], [0.5, 0, 0], [0.5, 0.2, 0]]\nblend = -0.01', "[path] blend"),
    ('kind = "polyline"\npoints = [[0.3, 0, 0], [0.5, 0, 0], [0.5, 0.2, 0]]\nblend = 0.15', "corner 1"),
    ('kind = "polyline"\npoints = [[0.3, 0, 0], [0.5, 0, 0], [0.4, 0, 0]]\nblend = 0.01', "reverses the path"),
    ('kind = "polyline"\npoints = [[0.3, 0, 0], [0.3, 0, 0], [0.5, 0, 0]]\nblend = 0.01', "coincident"),
    ('kind = "polyline"\npoints = [[0.3, 0, 0], [0.5, 0, 0]]\nvia = [0, 0, 0]', "[path] via"),
    ('kind = "polyline"\npoints = [[0.3, 0, 0], [5000.0, 0, 0]]', "within +/- 1000 m"),
    ('kind = "arc"\nstart = [0.3, 0, 0]\nend = [0.5, 0, 0]', "[path] via: missing"),
    ('kind = "arc"\nstart = [0.3, 0, 0]\nvia = [0.4, 0, 0]\nend = [0.5, 0, 0]', "collinear"),
    ('kind = "arc"\nstart = [0.3, 0, 0]\nvia = [0.3, 0, 0]\nend = [0.5, 0, 0]', "coincident"),
    ('kind = "arc"\nstart = [0.3, 0, 0]\nvia = [0.4, 0.1, 0]\nend = [0.3, 0, 0]', "coincident"),
    ('kind = "arc"\nstart = [0.3, 0, 0]\nvia = [0.4, 0.1, 0]\nend = [0.5, 0, 0]\nblend = 0.1', "[path] blend"),
    ('kind = "spline"\npoints = "a.csv"', "[path] points"),
    ('kind = "spline"\npoints = [[0.3, 0, 0], [0.4, 0, 0], [0.4, 0, 0]]', "coincident"),
    ('kind = "points"', "[path] file: missing"),
    ('kind = "points"\nfile = 7', "[path] file = 7"),
    ('kind = "points"\nfile = "no-such-file.csv"', "not found"),
    ('start = [0.3, 0, 0]\nend = [0.5, 0, 0]\nlaw = "scurve"', '[path] law = "scurve"'),
    ('start = [0.3, 0, 0]\nend = [0.5, 0, 0]\nlaw = "double_s"', "[path] jerk_time: missing"),
    ('start = [0.3, 0, 0]\nend = [0.5, 0, 0]\nlaw = "double_s"\njerk_time = 0.3', "jerk_time = 0.3"),
    ('start = [0.3, 0, 0]\nend = [0.5, 0, 0]\njerk_time = 0.1', "only with law"),
]

BAD_ORIENTATION = [
    ('start = [0.3, 0, 0]\nend = [0.5, 0, 0]', "nominal_points = [[0, 0, 0]]\nfree = []", "nominal_points"),
    ('start = [0.3, 0, 0]\nend = [0.5, 0, 0]', "nominal = [0, 0, 0]\nnominal_points = [[0, 0, 0], [0, 0, 1]]\n"
                                                "free = []", "[orientation] nominal"),
    ('start = [0.3, 0, 0]\nend = [0.5, 0, 0]', "nominal_points = [[0, 0, 0], [0, 0, 3.141592653589793]]\nfree = []",
     "half turn"),
]


@pytest.mark.parametrize("body, needle", BAD_PATHS)
def test_bad_path_tables(body, needle, tmp_path):
    with pytest.raises(TaskError) as e:
        loads_task(_toml(body), base_dir=str(tmp_path))
    msg = str(e.value)
    assert "\n" not in msg and needle in msg, msg


@pytest.mark.parametrize("body, orient, needle", BAD_ORIENTATION)
def test_bad_orientation_tables(body, orient, needle):
    with pytest.raises(TaskError) as e:
        loads_task(_toml(body, orient))
    assert "\n" not in str(e.value) and needle in str(e.value), str(e.value)


BAD_CSV = [
    ("", "is empty"),
    ("# only a comment\n", "is empty"),
    ("x,y,z\n", "0 data rows"),
    ("x,y,z\n0.3,0,0\n", "1 data rows"),
    ("a,b,c\n0.3,0,0\n0.4,0,0\n", "header"),
    ("0.3,0,0\n0.4,0\n", "line 2"),
    ("0.3,0,0,1\n0.4,0,0,1\n", "3 columns"),
    ("0.3,0,0\n0.4,zero,0\n", '"zero"'),
    ("0.3,0,0\n0.4,nan,0\n", '"nan"'),
    ("0.3,0,0\n0.4,inf,0\n", '"inf"'),
    ("0.3,0,0\n0.3,0,0\n0.5,0,0\n", "coincident"),
    ("0.3,0,0\n1e9,0,0\n", "within +/- 1000 m"),
    (b"\xff\xfe0.3,0,0\n", "not UTF-8"),
]


@pytest.mark.parametrize("content, needle", BAD_CSV)
def test_bad_csv_files(content, needle, tmp_path):
    f = tmp_path / "seam.csv"
    f.write_bytes(content if isinstance(content, bytes) else content.encode())
    with pytest.raises(TaskError) as e:
        loads_task(_toml('kind = "points"\nfile = "seam.csv"'), base_dir=str(tmp_path))
    msg = str(e.value)
    assert "\n" not in msg and needle in msg and "seam.csv" in msg, msg


def test_cli_bad_path_exit_2_nothing_written(tmp_path):
    """On the command line: one line on stderr, exit 2, no output file."""
    (tmp_path / "bad.toml").write_text(_toml('kind = "arc"\nstart = [0.3, 0, 0]\nvia = [0.4, 0, 0]\nend = [0.5, 0, 0]'))
    out = tmp_path / "out.json"
    r = subprocess.run([sys.executable, "-m", "jaxenergy", "optimize", str(tmp_path / "bad.toml"), "--profile", "constant",
                        "--out", str(out)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "collinear" in r.stderr
    assert not out.exists()


@pytest.mark.slow  # the gradient of the energy in the waypoints compiles for minutes on 2 cores
def test_api_placement_example():
    """docs/api.md, "Placing the workpiece": the block runs and its descent matches the grid."""
    import contextlib
    import io
    import os
    import re

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    text = open(os.path.join(root, "docs", "api.md"), encoding="utf-8").read()
    section = text.split("## Placing the workpiece")[1]
    code = re.findall(r"```py\n(.*?)```", section, flags=re.S)[0]
    out = io.StringIO()
    ns: dict = {}
    with contextlib.redirect_stdout(out):
        exec(compile(code, "docs/api.md placement", "exec"), ns)
    assert "descent" in out.getvalue()
    assert ns["e_best"] < ns["E_grid"][2, 2]  # better than the drawn placement


def test_task_pytree_round_trips():
    """Each kind: to_dict/from_dict, flatten/unflatten and stacking keep the task; the line's
    dict and leaves are the paper's (no new keys)."""
    line = loads_task(_toml("start = [0.3, 0, 0]\nend = [0.5, 0, 0]"))
    assert set(line.to_dict()) == {"start", "end", "duration", "ramp", "nominal", "free", "lower", "upper", "dt",
                                   "ik_reference", "name", "samples"}
    assert len(jax.tree_util.tree_leaves(line)) == 3 + 3 + 1 + 1 + 3 + 3 + 3 + 1 + 6
    for kind, task in TASKS.items():
        back = Task.from_dict(task.to_dict())
        assert back == task, kind
        leaves, tree = jax.tree_util.tree_flatten(task)
        again = jax.tree_util.tree_unflatten(tree, leaves)
        assert again.points == task.points and again.kind == task.kind and again.law == task.law
        batch = stack_tasks([task, task])
        assert np.asarray(batch.points[0][0]).shape == (2,)


def test_gradient_through_task_pytree_reaches_points():
    """jax.grad with respect to the task itself: the derived tables of every kind pass their
    derivative on to the points (custom JVP), equal to differentiating a rebuilt task."""
    f = lambda tk: jnp.sum(P.path_point(tk, 0.4) * jnp.array([1.0, 2.0, 3.0]))  # noqa: E731
    for kind, task in TASKS.items():
        g_task = jax.jit(jax.grad(f))(task)
        g_pts = jax.jit(jax.grad(lambda pts, task=task: f(task.replace(points=pts))))(task.points)
        np.testing.assert_allclose(np.asarray(g_task.points), np.asarray(g_pts), rtol=1e-10, atol=1e-12, err_msg=kind)
        assert np.abs(np.asarray(g_pts)).max() > 0.1, kind


@pytest.mark.parametrize("name", ["weld-seam", "paint-arc"])
def test_builtin_jobs_reachable_by_ur5_and_ur10e(name):
    """The pre-flight (every IK branch, nominal and the bound box, along the whole path) passes."""
    from jaxenergy.robots import get_robot

    task = load_builtin(name)
    for robot in ("ur5", "ur10e"):
        rep = check_reachable(get_robot(robot), task)
        assert rep.samples == task.samples and rep.max_distance < rep.reach, (name, robot)


@pytest.mark.parametrize("kind", ["polyline", "arc", "spline"])
def test_path_tables_kept_in_the_cache_folder_equal_the_built_ones(kind, tmp_path, monkeypatch):
    """A task of waypoints built with a cache folder keeps its path tables there: a later build
    reads them without building them (path.build_tables is not called), equal bit for bit to
    the tables built without a folder; a task built on traced points (inside jit) builds its own
    and keeps nothing; a damaged entry is built again."""
    from jaxenergy import programs
    from jaxenergy import task as task_mod

    points, extra = {"polyline": (POLY, {"blend": 0.03}), "arc": (ARC, {}), "spline": (SPL, {})}[kind]
    monkeypatch.setattr(programs, "_DIR", None)
    plain = make(kind, points, **extra).tables
    monkeypatch.setattr(programs, "_DIR", str(tmp_path))  # put back after the test (tests/conftest.py checks)

    def same(tables):
        assert len(tables) == len(plain) > 0
        for a, b in zip(tables, plain):
            assert isinstance(a, jax.Array) and a.dtype == b.dtype and not a.weak_type
            assert np.asarray(a).tobytes() == np.asarray(b).tobytes()

    same(make(kind, points, **extra).tables)
    (entry,) = (tmp_path / "arrays").iterdir()
    built = task_mod.build_tables
    monkeypatch.setattr(task_mod, "build_tables", lambda *a: pytest.fail("built again: the kept tables unread"))
    same(make(kind, points, **extra).tables)
    task = make(kind, points, **extra)
    monkeypatch.setattr(task_mod, "build_tables", built)
    moved = jax.jit(lambda P: task.replace(points=P).tables)(jnp.asarray(points) * 1.1)  # lengths 1.1x
    assert len(list((tmp_path / "arrays").iterdir())) == 1
    assert not all(np.allclose(np.asarray(a), np.asarray(b)) for a, b in zip(moved, plain))  # its own tables
    entry.write_bytes(entry.read_bytes()[:-5])
    same(make(kind, points, **extra).tables)
    assert len(entry.read_bytes()) > 40
