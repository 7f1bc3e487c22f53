"""Closed-form UR inverse kinematics (jaxenergy.ik): FK(IK(x)) = x, branches, gradients."""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxenergy.config import set_cpu_xla_flags

set_cpu_xla_flags()  # the CPU XLA flags jaxenergy is tuned for (4x faster compiles); no-op once JAX ran

from jaxenergy.ik import (  # noqa: E402
    BRANCHES, ik, ik_branch, nearest_branch, track_branches, unwrap_near, validate_ur_geometry,
    wrap_to_pi)
from jaxenergy.kinematics import fk, fk_frames  # noqa: E402
from jaxenergy.robot import ur5  # noqa: E402

if not jax.config.jax_enable_x64:  # tests/conftest.py normally switches float64 on
    jax.config.update("jax_enable_x64", True)

ROBOT = ur5()
FK_TOL = 1e-10   # FK(IK(pose)) = pose: metres for position, unitless for rotation entries
Q_TOL = 1e-8     # recovered branch = original q (wrapped) [rad]

_fk_batch = jax.jit(jax.vmap(fk, in_axes=(None, 0)))
_ik_batch = jax.jit(jax.vmap(ik, in_axes=(None, 0, 0)))
ik_branch_batch = jax.jit(jax.vmap(ik_branch, in_axes=(None, 0, 0, 0)))
ik_branch_jit = jax.jit(ik_branch)
ik_jit = jax.jit(ik)
_wrist_centre = jax.jit(jax.vmap(lambda r, q: fk_frames(r, q)[1][4], in_axes=(None, 0)))


def _padded(f, *args):
    """f(*args) on batches padded to a few fixed sizes, so each jitted batch compiles once."""
    n = len(args[-1])
    size = 512 if n <= 512 else 4096 * -(-n // 4096)
    padded = [np.concatenate([a, np.repeat(a[-1:], size - n, axis=0)]) for a in map(np.asarray, args[1:])]
    return jax.tree_util.tree_map(lambda x: x[:n], f(args[0], *padded))


def fk_batch(robot, q):
    return _padded(_fk_batch, robot, q)


def ik_batch(robot, R, p):
    return _padded(_ik_batch, robot, R, p)


def wrist_centre(robot, q):
    return _padded(_wrist_centre, robot, q)


def fk_batch2(robot, q_all):
    """FK of (N, m, 6) joint angles -> (N, m, 3, 3), (N, m, 3)."""
    N, m = q_all.shape[:2]
    R, p = fk_batch(robot, np.asarray(q_all).reshape(N * m, 6))
    return R.reshape(N, m, 3, 3), p.reshape(N, m, 3)


def rot_z(angle):
    c, s = jnp.cos(angle), jnp.sin(angle)
    zero, one = jnp.zeros_like(c), jnp.ones_like(c)
    return jnp.stack([jnp.stack([c, -s, zero]), jnp.stack([s, c, zero]), jnp.stack([zero, zero, one])])


def rot_x(angle):
    c, s = jnp.cos(angle), jnp.sin(angle)
    zero, one = jnp.zeros_like(c), jnp.ones_like(c)
    return jnp.stack([jnp.stack([one, zero, zero]), jnp.stack([zero, c, -s]), jnp.stack([zero, s, c])])


def pose_errors(robot, q_all, R, p):
    """Max |FK(q_all) - (R, p)| per branch: rotation entries and position [m]."""
    Rk, pk = fk_batch2(robot, q_all)
    return (np.abs(np.asarray(Rk) - np.asarray(R)[:, None]).max(axis=(2, 3)),
            np.abs(np.asarray(pk) - np.asarray(p)[:, None]).max(axis=2))


def wrapped_distance(q_all, q):
    """max_j |wrap(q_all - q)| per branch, (N, 8)."""
    return np.abs(np.asarray(wrap_to_pi(q_all - q[:, None, :]))).max(axis=2)


def regular_configs(rng, robot, n, margin=0.1):
    """n random configurations in [-pi, pi]^6 away from the wrist, elbow, shoulder singularities."""
    q = rng.uniform(-math.pi, math.pi, size=(8 * n, 6))
    theta = q + np.asarray(robot.dh_theta)[None, :]
    p5 = np.asarray(wrist_centre(robot, q))
    r = np.hypot(p5[:, 0], p5[:, 1])
    d4 = float(robot.dh_d[3])
    keep = (np.abs(np.sin(theta[:, 4])) > margin) & (np.abs(np.sin(theta[:, 2])) > margin) & (r - abs(d4) > 0.02)
    return q[keep][:n]


def shoulder_singular_config():
    """q with the wrist centre at horizontal distance exactly |d4| from the base axis."""
    a2, a3, d5 = ROBOT.dh_a[1], ROBOT.dh_a[2], ROBOT.dh_d[4]
    q1, q2, q3, q5, q6 = 0.4, -math.pi / 2 + 0.05, -0.1, 1.1, 0.3
    # wrist centre in the frame-1 plane: X = a2 c2 + a3 c23 + d5 sin(q234) = 0
    q234 = math.asin(-(a2 * math.cos(q2) + a3 * math.cos(q2 + q3)) / d5)
    return np.array([q1, q2, q3, q234 - q2 - q3, q5, q6])


# ---------------------------------------------------------------------------------------


def test_ur5_geometry_is_supported():
    validate_ur_geometry(ROBOT)
    bad = dataclasses.replace(ROBOT, dh_a=np.array([0.1, -0.425, -0.39225, 0.0, 0.0, 0.0]))
    with pytest.raises(ValueError, match=r"dh_a\[0\]"):
        validate_ur_geometry(bad)


def test_branch_table():
    assert BRANCHES.shape == (8, 3)
    assert {tuple(b) for b in BRANCHES.tolist()} == {(a, b, c) for a in (1, -1) for b in (1, -1) for c in (1, -1)}
    # documented order: s1 outermost, s5, s3 innermost; + before -
    assert BRANCHES[0].tolist() == [1, 1, 1] and BRANCHES[1].tolist() == [1, 1, -1]
    assert BRANCHES[2].tolist() == [1, -1, 1] and BRANCHES[4].tolist() == [-1, 1, 1]


@pytest.mark.parametrize("offsets", [False, True], ids=["ur5", "tool+theta-offsets"])
def test_fk_ik_roundtrip_random(rng, offsets):
    robot = ROBOT
    if offsets:  # honour dh_theta (subtracted) and a tool point off the flange
        robot = dataclasses.replace(
            ROBOT, dh_theta=np.array([0.1, -0.2, 0.3, 0.05, -0.4, 0.7]),
            tool_offset=np.array([0.01, -0.02, 0.12]))
    q = regular_configs(rng, robot, 400)
    assert len(q) == 400
    R, p = fk_batch(robot, q)
    sol = ik_batch(robot, R, p)
    q_all, valid = np.asarray(sol.q), np.asarray(sol.valid)
    assert np.all(np.isfinite(q_all))
    assert np.all((q_all > -math.pi) & (q_all <= math.pi))

    # all 8 branches exist for most poses (not every reachable pose has 8 solutions)
    all8 = valid.all(axis=1)
    assert all8.sum() >= 200, all8.sum()
    # validity comes in elbow pairs: (s1, s5, +) and (s1, s5, -) share one c3
    assert np.array_equal(valid[:, 0::2], valid[:, 1::2])

    # every valid branch reaches the pose; every invalid one does not (no false negatives)
    eR, ep = pose_errors(robot, sol.q, R, p)
    assert eR[valid].max() < FK_TOL and ep[valid].max() < FK_TOL
    assert np.maximum(eR, ep)[~valid].min() > 1e-6

    # one valid branch is the original q; its signs are (s1, sign sin q5, sign sin q3)
    dist = wrapped_distance(sol.q, q)
    k = dist.argmin(axis=1)
    rows = np.arange(len(q))
    assert dist[rows, k].max() < Q_TOL
    assert valid[rows, k].all()
    theta = q + np.asarray(robot.dh_theta)
    assert np.array_equal(BRANCHES[k, 1], np.sign(np.sin(theta[:, 4])))
    assert np.array_equal(BRANCHES[k, 2], np.sign(np.sin(theta[:, 2])))
    # theta1 = phi + pi/2 + s1 acos(d4 / r): cos(theta1 - phi) = -s1 sqrt(1 - (d4/r)^2)
    p5 = np.asarray(wrist_centre(robot, q))
    phi = np.arctan2(p5[:, 1], p5[:, 0])
    assert np.array_equal(BRANCHES[k, 0], -np.sign(np.cos(theta[:, 0] - phi)))


def test_ur5_reference_configuration():
    q = np.array([-0.864, -0.937, 1.031, -0.094, 2.277, -math.pi])
    R, p = fk(ROBOT, q)
    sol = ik_jit(ROBOT, R, p)
    dist = np.abs(np.asarray(wrap_to_pi(sol.q - q[None, :]))).max(axis=1)
    k = int(dist.argmin())
    assert dist[k] < Q_TOL and bool(sol.valid[k])
    # wrapped to (-pi, pi]: q6 = -pi comes back as +pi, and unwrap_near restores it
    assert abs(float(sol.q[k, 5]) - math.pi) < Q_TOL
    np.testing.assert_allclose(unwrap_near(sol.q[k], q), q, atol=Q_TOL, rtol=0)


def test_branch_by_traced_index(rng):
    q = regular_configs(rng, ROBOT, 16)
    R, p = fk_batch(ROBOT, q)
    sol = ik_batch(ROBOT, R, p)
    k = rng.integers(0, 8, size=len(q))
    pick = jax.jit(jax.vmap(lambda R, p, k: ik_branch(ROBOT, R, p, jnp.asarray(BRANCHES)[k])))
    qk, vk = pick(R, p, k)
    rows = np.arange(len(q))
    np.testing.assert_allclose(qk, sol.q[rows, k], atol=1e-12, rtol=0)
    np.testing.assert_array_equal(vk, sol.valid[rows, k])


UNREACHABLE = {
    "far": np.array([3.0, 0.0, 0.0]),           # beyond the reach of every branch
    "above": np.array([0.1, 0.2, 1.6]),         # shoulder fine, elbow too short
    "on_axis": np.array([0.0, 0.0, 0.3]),       # wrist centre inside the d4 cylinder
}


@pytest.mark.parametrize("name", sorted(UNREACHABLE))
def test_unreachable_poses_are_invalid_and_finite(rng, name):
    p = UNREACHABLE[name]
    for R in (np.eye(3), np.asarray(rot_z(0.7) @ rot_x(2.0))):
        sol = ik_jit(ROBOT, R, p)
        assert not np.any(np.asarray(sol.valid)), name
        assert np.all(np.isfinite(np.asarray(sol.q)))


# ---------------------------------------------------------------------------------------
# Gradients at singularities and at the workspace boundary


def singular_poses():
    wrist = np.array([0.3, -1.0, 1.2, -0.5, 0.0, 0.8])          # q5 = 0: q6 undefined
    boundary = np.array([0.2, -0.8, 0.0, 0.4, 1.0, -0.3])        # q3 = 0: arm stretched, c3 = 1
    poses = {name: fk(ROBOT, q) for name, q in
             (("wrist", wrist), ("shoulder", shoulder_singular_config()), ("boundary", boundary))}
    for name, p in UNREACHABLE.items():
        poses["unreachable_" + name] = (rot_z(0.7) @ rot_x(2.0), p)
    # plain float64 numpy, so the jitted derivative checks below compile once for all poses
    return {name: (np.asarray(R, dtype=np.float64), np.asarray(p, dtype=np.float64))
            for name, (R, p) in poses.items()}


SINGULAR = singular_poses()


def test_singular_configurations_are_singular():
    p5 = np.asarray(fk_frames(ROBOT, shoulder_singular_config())[1][4])
    assert abs(math.hypot(p5[0], p5[1]) - abs(float(ROBOT.dh_d[3]))) < 1e-12


@pytest.mark.parametrize("name", ["wrist", "shoulder", "boundary"])
def test_singular_poses_still_solved(name):
    R, p = SINGULAR[name]
    sol = ik_jit(ROBOT, R, p)
    valid = np.asarray(sol.valid)
    assert valid.any()
    eR, ep = pose_errors(ROBOT, sol.q[None], R[None], p[None])
    # shoulder/boundary: the sqrt of a rounding-level discriminant costs ~sqrt(eps) accuracy
    tol = FK_TOL if name == "wrist" else 1e-6
    assert eR[0][valid].max() < tol and ep[0][valid].max() < tol


def _q_of(p, angle, dh_d, R0, branch):
    """One branch's q at the pose (R0 Rz(angle), p) for a robot with lengths dh_d."""
    robot = dataclasses.replace(ROBOT, dh_d=dh_d)
    return ik_branch(robot, R0 @ rot_z(angle), p, branch)[0]


@jax.jit
def _reverse_grad_sum_q(R0, p0):
    """jax.grad of sum over all 8 branches of q wrt (p, orientation angle), at (p0, 0)."""
    f = lambda p, angle: jnp.sum(ik(ROBOT, R0 @ rot_z(angle), p).q)  # noqa: E731
    return jax.grad(f, argnums=(0, 1))(p0, jnp.zeros_like(p0[0]))


@jax.jit
def _forward_jacobians(R0, p0):
    """Per branch, forward mode: d q / d (p, angle, dh_d), each (8, 6, ...)."""
    jac = jax.jacfwd(_q_of, argnums=(0, 1, 2))
    return jax.vmap(jac, in_axes=(None, None, None, None, 0))(
        p0, jnp.zeros_like(p0[0]), jnp.asarray(ROBOT.dh_d), R0, jnp.asarray(BRANCHES))


@jax.jit
def _time_derivatives(R0, p0):
    """qd, qdd (8, 6) by nested jvp while the pose moves smoothly through (R0, p0) at t = 0."""
    v = jnp.array([0.05, -0.03, 0.02])

    def derivs(branch):
        def q_of_t(t):
            return ik_branch(ROBOT, R0 @ rot_z(0.4 * t) @ rot_x(-0.3 * t), p0 + v * t, branch)[0]

        qd_of_t = lambda t: jax.jvp(q_of_t, (t,), (jnp.ones_like(t),))[1]  # noqa: E731
        return jax.jvp(qd_of_t, (jnp.zeros_like(p0[0]),), (jnp.ones_like(p0[0]),))

    return jax.vmap(derivs)(jnp.asarray(BRANCHES))


@pytest.mark.parametrize("name", sorted(SINGULAR))
def test_gradients_at_singularities_are_finite_and_agree_across_modes(name):
    """At a singular pose the derivatives are the guarded ones (docs/ik_notes.md), finite, and the
    same whichever way they are taken: reverse mode of the sum over the 8 branches equals the sum
    of the forward-mode Jacobians of the branches (position and orientation angle). Shoulder and
    boundary: the sqrt of a rounding-level discriminant costs ~sqrt(eps) (measured 3.4e-9)."""
    R0, p0 = SINGULAR[name]
    g_p, g_angle = (np.asarray(x) for x in _reverse_grad_sum_q(R0, p0))
    jp, ja, jd = (np.asarray(x) for x in _forward_jacobians(R0, p0))   # (8, 6, 3), (8, 6), (8, 6, 6)
    for part in (g_p, g_angle, jp, ja, jd):
        assert np.all(np.isfinite(part)), name
    rtol = 1e-12 if name in ("wrist", "unreachable_far") else 1e-7
    np.testing.assert_allclose(g_p, jp.sum(axis=(0, 1)), rtol=rtol, atol=1e-12)
    np.testing.assert_allclose(float(g_angle), ja.sum(), rtol=rtol, atol=1e-12)
    qd, qdd = (np.asarray(x) for x in _time_derivatives(R0, p0))
    assert np.all(np.isfinite(qd)) and np.all(np.isfinite(qdd))


def test_gradients_match_finite_differences_at_regular_pose():
    q = np.array([0.5, -1.1, 1.3, -0.7, 1.2, 0.4])
    R0, p0 = fk(ROBOT, q)
    x0 = jnp.concatenate([p0, jnp.array([0.1]), jnp.asarray(ROBOT.dh_d)])

    def f(x):  # x = (p [m], orientation angle [rad], dh_d [m]) -> (8, 6) q
        return ik(dataclasses.replace(ROBOT, dh_d=x[4:]), R0 @ rot_z(x[3]), x[:3]).q

    @jax.jit
    def derivatives(x):
        h = 1e-6   # central differences: truncation ~ h^2, rounding ~ eps / h ~ 1e-10
        steps = h * jnp.eye(x.shape[0])
        fd = jax.vmap(lambda e: (f(x + e) - f(x - e)) / (2 * h))(steps)
        return jax.jacfwd(f)(x), jax.jacrev(f)(x), jnp.moveaxis(fd, 0, -1)

    J_fwd, J_rev, J_fd = derivatives(x0)
    np.testing.assert_allclose(J_fwd, J_rev, atol=1e-12, rtol=0)
    np.testing.assert_allclose(J_fwd, J_fd, atol=1e-6, rtol=0)


def test_ik_of_fk_is_invariant_to_robot_lengths():
    """q = IK(robot, FK(robot, q)) for every robot, so d q / d lengths = 0 on the solved branch."""
    q = np.array([0.5, -1.1, 1.3, -0.7, 1.2, 0.4])
    k = int(wrapped_distance(ik(ROBOT, *fk(ROBOT, q)).q[None], q[None]).argmin())

    def roundtrip(dh_a, dh_d):
        robot = dataclasses.replace(ROBOT, dh_a=dh_a, dh_d=dh_d)
        return jnp.sum(ik_branch(robot, *fk(robot, q), BRANCHES[k])[0])

    g_a, g_d = jax.jit(jax.grad(roundtrip, argnums=(0, 1)))(jnp.asarray(ROBOT.dh_a), jnp.asarray(ROBOT.dh_d))
    # the lengths the IK reads: a2, a3, d1, d4, d5, d6 (a1, a4, a5, a6, d2, d3 are assumed 0)
    np.testing.assert_allclose(np.asarray(g_a)[[1, 2]], 0.0, atol=1e-9)
    np.testing.assert_allclose(np.asarray(g_d)[[0, 3, 4, 5]], 0.0, atol=1e-9)


# ---------------------------------------------------------------------------------------
# Branch selection and tracking


def test_nearest_branch(rng):
    q = regular_configs(rng, ROBOT, 32)
    R, p = fk_batch(ROBOT, q)
    sol = ik_batch(ROBOT, R, p)
    nearest = jax.jit(jax.vmap(nearest_branch))
    truth = wrapped_distance(sol.q, q).argmin(axis=1)
    # q_ref = q + noise, with a 2 pi shift on one joint: wrapped distance ignores it
    q_ref = q + 0.02 * rng.standard_normal(q.shape)
    q_ref[:, 5] += 2 * math.pi
    np.testing.assert_array_equal(nearest(sol.q, sol.valid, q_ref), truth)

    # the true branch made invalid: the next nearest valid one is chosen
    rows = np.arange(len(q))
    valid = np.asarray(sol.valid).copy()
    valid[rows, truth] = False
    d = (np.asarray(wrap_to_pi(sol.q - q_ref[:, None, :])) ** 2).sum(axis=2)
    expect = np.where(valid, d, np.inf).argmin(axis=1)
    got = np.asarray(nearest(sol.q, valid, q_ref))
    np.testing.assert_array_equal(got, expect)
    assert valid[rows, got].all()

    # nothing valid: the nearest overall
    none = np.zeros_like(valid)
    np.testing.assert_array_equal(nearest(sol.q, none, q_ref), truth)


def test_wrap_and_unwrap():
    x = jnp.array([-3 * math.pi, -math.pi, -0.5, 0.0, math.pi, 3 * math.pi + 0.1, 7.0])
    w = np.asarray(wrap_to_pi(x))
    assert np.all((w > -math.pi) & (w <= math.pi))
    np.testing.assert_allclose(np.sin(w), np.sin(x), atol=1e-14)
    np.testing.assert_allclose(np.cos(w), np.cos(x), atol=1e-14)
    q_ref = jnp.array([10.0, -7.0, 0.1])
    u = np.asarray(unwrap_near(jnp.array([0.0, 3.0, 0.2]), q_ref))
    np.testing.assert_allclose(u, [4 * math.pi, 3.0 - 4 * math.pi, 0.2], atol=1e-14)
    np.testing.assert_array_less(np.abs(u - np.asarray(q_ref)), math.pi + 1e-12)


def _track_reference(q_all, valid, q_ref):
    """The tracking rule in plain numpy, sample by sample."""
    out, prev = [], np.asarray(q_ref, dtype=float)
    for qa, va in zip(np.asarray(q_all), np.asarray(valid)):
        d = (np.asarray(wrap_to_pi(qa - prev[None, :])) ** 2).sum(axis=1)
        k = int(np.where(va, d, d + 1e3).argmin())
        prev = qa[k] + 2 * math.pi * np.round((prev - qa[k]) / (2 * math.pi))
        out.append((prev, k))
    return np.stack([o[0] for o in out]), np.array([o[1] for o in out])


def test_track_branches_straight_line():
    q0 = np.array([-0.864, -0.937, 1.031, -0.094, 2.277, -math.pi])
    R0, p0 = fk(ROBOT, q0)
    n = 301
    s = jnp.linspace(0.0, 1.0, n)
    path_p = p0[None, :] + s[:, None] * jnp.array([0.25, -0.35, 0.2])[None, :]
    path_R = jax.vmap(lambda a: R0 @ rot_z(a))(0.8 * s)   # and a turn of 0.8 rad about z6
    sol = ik_batch(ROBOT, path_R, path_p)
    q_path, valid, index = jax.jit(track_branches)(sol.q, sol.valid, jnp.asarray(q0))
    q_path = np.asarray(q_path)

    assert np.asarray(valid).all()
    np.testing.assert_allclose(q_path[0], q0, atol=Q_TOL, rtol=0)   # unwrapped: q6 stays -pi
    assert np.abs(np.diff(q_path, axis=0)).max() < 0.05               # continuous
    assert len(set(np.asarray(index).tolist())) == 1                  # one branch all along
    eR, ep = pose_errors(ROBOT, q_path[:, None, :], path_R, path_p)
    assert eR.max() < FK_TOL and ep.max() < FK_TOL
    q_ref, k_ref = _track_reference(sol.q, sol.valid, q0)
    np.testing.assert_array_equal(index, k_ref)
    np.testing.assert_allclose(q_path, q_ref, atol=1e-12, rtol=0)

    # a start reference 2 pi away on joint 1: the whole path follows that representative
    shift = np.array([2 * math.pi, 0, 0, 0, 0, 0])
    q_path2, _, _ = jax.jit(track_branches)(sol.q, sol.valid, jnp.asarray(q0 + shift))
    np.testing.assert_allclose(q_path2, q_path + shift[None, :], atol=1e-12, rtol=0)


# ---------------------------------------------------------------------------------------
# vmap = loop, float32 and float64


@pytest.mark.parametrize("dtype,tol", [(np.float64, 1e-12), (np.float32, 2e-4)])
def test_jit_vmap_equals_loop(rng, dtype, tol):
    robot = ROBOT.astype(dtype)
    q = regular_configs(rng, ROBOT, 24, margin=0.3)
    R, p = fk_batch(ROBOT, q)
    R, p = np.asarray(R, dtype=dtype), np.asarray(p, dtype=dtype)
    branches = BRANCHES[rng.integers(0, 8, size=len(q))]
    qv, vv = ik_branch_batch(robot, R, p, branches)
    assert qv.dtype == dtype
    for i in range(len(q)):
        qi, vi = ik_branch_jit(robot, R[i], p[i], branches[i])
        assert qi.dtype == dtype
        np.testing.assert_allclose(np.asarray(wrap_to_pi(qv[i] - qi)), 0.0, atol=tol)
        assert bool(vv[i]) == bool(vi)
    # float32 still solves the pose, to float32 accuracy
    sol = ik_batch(robot, R, p)
    valid = np.asarray(sol.valid)
    eR, ep = pose_errors(robot, sol.q, R, p)
    assert eR[valid].max() < (1e-10 if dtype == np.float64 else 1e-4)
    assert ep[valid].max() < (1e-10 if dtype == np.float64 else 1e-4)
