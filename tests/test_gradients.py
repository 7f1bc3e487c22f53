"""Gradients through the whole pipeline: every Robot leaf, the profile parameters and the task's
scalars, by ``jax.grad`` / ``jax.vjp`` / ``jax.jacfwd`` / ``jax.vmap`` as a user calls them.

References: central finite differences of the forward pass (to 1e-6 of each leaf group's
largest component; the smoothed energy is C-infinity, the step 1e-6 relative), and jax's own
AD of the plain forward pass, run op by op (``A.keep`` replaced by the identity, a plain
``vmap`` over the samples and no jit: none of the library's derivative structure) to 1e-10.
States: the nominal motion of test case 1 (joint 6 stands still: the smooth sign at rest), a
poly5 candidate on a corner of the angle box, and a constant orientation near the wrist
singularity (min manipulability 1/50 of the nominal's). Derivatives with respect to the
duration use T = 0.7537 s, where no grid point sits on a switch instant of the speed law
(there the sampled energy jumps).
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxenergy as je
from jaxenergy import _algebra as A
from jaxenergy import profiles as prof
from jaxenergy.metrics import evaluate
from jaxenergy.grid import time_grid, trapezoid
from jaxenergy.pipeline import sample
from jaxenergy.trajectory import select_branch

ROBOT = je.ur5()
TASK = je.paper_tc1()
SMOOTH = je.EnergyOptions().smooth(temperature=0.5, sign_eps=0.05)
NOMINAL = ("linear", (0.0, 0.0, 1.5 * math.pi, 1.5 * math.pi))
CORNER = ("poly5", (-math.pi / 9, math.pi / 9, 1.5 * math.pi + math.pi / 9, 1.5 * math.pi - math.pi / 9))
NEAR_SINGULAR = ("constant", (-0.5, 1.5 * math.pi))  # wrist: min m(q) 9.5e-4 (nominal 4.6e-2)
STATES = {"nominal": NOMINAL, "corner": CORNER, "near_singular": NEAR_SINGULAR}
GROUPS = {  # leaf groups of the Robot
    "inertial": ("mass", "com", "inertia"),
    "drive": ("gear_ratio", "motor_kt", "motor_kb", "motor_R", "motor_Jm", "motor_Tc", "motor_fv", "reducer_Tc",
              "reducer_Jr", "reducer_eta"),
    "geometry": ("dh_a", "dh_d", "dh_alpha", "dh_theta", "tool_offset", "gravity"),
}


def energy(robot, task, kind, params, options=SMOOTH):
    return evaluate(robot, task, je.orientation(task, kind, params), options).energy


def energy_u(robot, task, family, padded, options=SMOOTH):
    """:func:`energy` of any family with the family traced: one compilation serves every state."""
    return evaluate(robot, task, prof.unified_orientation(task, family, padded), options).energy


def _padded(kind, p):
    return jnp.asarray(prof.family_index(kind)), jnp.asarray(prof.pad_params(TASK, kind, np.asarray(p)))


def plain_energy(robot, task, kind, params, options=SMOOTH):
    """The forward pass with none of the library's derivative structure (plain vmap, no keep)."""
    rpy = je.orientation(task, kind, params)
    t = time_grid(task)
    branch = select_branch(robot, task, rpy, t[0])
    return trapezoid(jax.vmap(lambda ti: sample(robot, task, rpy, branch, ti, options).drawn)(t), task.step)


# Gradient programs compiled for a few calls: XLA's lowest backend optimisation level (the
# README's one-shot gradient: a third of the compile's CPU time, values equal to 1e-15; the
# README's test compares it with the default compile, and the forward programs that finite
# differences call hundreds of times keep the default)
ONE_SHOT = {"xla_backend_optimization_level": 0}
GRAD_U = jax.jit(jax.value_and_grad(lambda r, f, x: energy_u(r, TASK, f, x), argnums=(0, 2)), compiler_options=ONE_SHOT)
FORWARD_U = jax.jit(lambda r, f, x: energy_u(r, TASK, f, x))


class _Grads(dict):
    """dE/d(robot) and dE/d(params) per state, computed on first use (the nominal state by its
    own compilation, the others by one shared one with the family traced)."""

    def __missing__(self, name):
        kind, p = STATES[name]
        if name == "nominal":
            f = jax.jit(jax.value_and_grad(lambda r, q: energy(r, TASK, kind, q), argnums=(0, 1)), compiler_options=ONE_SHOT)
            e, (gr, gp) = f(ROBOT, jnp.asarray(p))
            self[name] = (float(e), gr, np.asarray(gp))
        else:
            fam, x = _padded(kind, p)
            e, (gr, gx) = GRAD_U(ROBOT, fam, x)
            self[name] = (float(e), gr, prof.unpad_params(TASK, kind, np.asarray(gx)))
        return self[name]


@pytest.fixture(scope="module")
def grads():
    return _Grads()


@pytest.fixture(scope="module")
def forward():
    def make(kind):
        if kind == NOMINAL[0]:
            return jax.jit(lambda r, q: energy(r, TASK, kind, q))

        def f(r, q):
            fam, x = _padded(kind, q)
            return FORWARD_U(r, fam, x)
        return f
    return {kind: make(kind) for kind, _ in STATES.values()}


# the nominal state in the default suite; the others (each a few minutes of compilation on the
# 2-core CPU) in the slow suite, which CI runs too
PARAM_STATES = ["nominal", pytest.param("corner", marks=pytest.mark.slow),
                pytest.param("near_singular", marks=pytest.mark.slow)]


def _fd_leaf(f, robot, name, h_rel=1e-6):
    """Central differences of f(robot) for every scalar of one Robot leaf."""
    x = np.asarray(getattr(robot, name), dtype=float)
    g = np.zeros_like(x)
    for idx in np.ndindex(x.shape):
        h = h_rel * max(abs(x[idx]), 1e-2)
        xp, xm = x.copy(), x.copy()
        xp[idx] += h
        xm[idx] -= h
        g[idx] = (float(f(dataclasses.replace(robot, **{name: xp}))) - float(f(dataclasses.replace(robot, **{name: xm})))) / (2 * h)
    return g


def _close_to_group(got: dict, want: dict, rel):
    scale = max(np.max(np.abs(np.asarray(v))) for v in want.values())
    assert scale > 0
    for k in want:
        np.testing.assert_allclose(np.asarray(got[k]), np.asarray(want[k]), rtol=0, atol=rel * scale, err_msg=k)


@pytest.mark.parametrize("state", PARAM_STATES)
def test_robot_gradient_is_finite_and_equals_central_differences(grads, forward, state):
    kind, p = STATES[state]
    e, gr, _ = grads[state]
    assert np.isfinite(e)
    for leaf in jax.tree_util.tree_leaves(gr):
        assert np.all(np.isfinite(np.asarray(leaf)))
    f = lambda r: forward[kind](r, jnp.asarray(p))  # noqa: E731
    # limits (q_min ... tau_cont) do not enter the energy: exactly zero
    for name in ("q_min", "q_max", "qd_max", "tau_peak", "tau_cont"):
        assert np.all(np.asarray(getattr(gr, name)) == 0.0), name
    for group, names in GROUPS.items():
        fd = {n: _fd_leaf(f, ROBOT, n) for n in names}
        _close_to_group({n: getattr(gr, n) for n in names}, fd, 1e-6)


@pytest.mark.parametrize("state", PARAM_STATES)
def test_profile_gradient_equals_central_differences(grads, forward, state):
    kind, p = STATES[state]
    _, _, gp = grads[state]
    p = np.asarray(p)
    fd = np.zeros_like(p)
    for i in range(p.size):
        h = 1e-7 * max(abs(p[i]), 1.0)  # near the singularity the curvature is large
        a, b = p.copy(), p.copy()
        a[i] += h
        b[i] -= h
        fd[i] = (float(forward[kind](ROBOT, jnp.asarray(a))) - float(forward[kind](ROBOT, jnp.asarray(b)))) / (2 * h)
    _close_to_group({"p": gp}, {"p": fd}, 1e-6)


LIMITS = ("q_min", "q_max", "qd_max", "tau_peak", "tau_cont")  # do not enter the energy
ALL_LEAVES = tuple(n for names in GROUPS.values() for n in names) + LIMITS


def _plain_reference(grads, states):
    """jax.grad of the plain forward pass with respect to every Robot leaf and the profile, run
    op by op (no jit): neither the library's materialisation points nor XLA's fusion of the
    whole are in the reference, and it costs seconds where a compiled plain AD of the whole
    robot took minutes and GBs to compile."""
    def plain(leaves, q, kind):
        return plain_energy(dataclasses.replace(ROBOT, **dict(zip(ALL_LEAVES, leaves))), TASK, kind, q)

    keep = A.keep
    A.keep = lambda x: x  # the identity: no materialisation points in this reference
    try:
        for state in states:
            kind, p = STATES[state]
            ref, ref_p = jax.grad(plain, argnums=(0, 1))(tuple(getattr(ROBOT, n) for n in ALL_LEAVES), jnp.asarray(p), kind)
            ref = dict(zip(ALL_LEAVES, ref))
            _, gr, gp = grads[state]
            for names in GROUPS.values():
                _close_to_group({n: getattr(gr, n) for n in names}, {n: ref[n] for n in names}, 1e-10)
            for n in LIMITS:
                assert np.all(np.asarray(ref[n]) == 0.0) and np.all(np.asarray(getattr(gr, n)) == 0.0), n
            _close_to_group({"p": gp}, {"p": ref_p}, 1e-10)
    finally:
        A.keep = keep


@pytest.mark.slow
def test_gradients_equal_plain_autodiff(grads):
    """The library's derivative structure changes no value: dE/d(every Robot leaf) and
    dE/d(profile) equal jax's plain AD to 1e-10 of each leaf group's largest component, at the
    nominal motion."""
    _plain_reference(grads, ("nominal",))


@pytest.mark.slow
def test_gradients_equal_plain_autodiff_every_group(grads):
    """As above on a corner of the box and near the wrist singularity."""
    _plain_reference(grads, ("corner", "near_singular"))


@pytest.mark.slow
def test_batch_vmap_vjp_and_jacfwd():
    """A batch of candidates (vmap of grad) equals one by one; vjp and jacfwd equal grad."""
    kind = "poly5"
    rng = np.random.default_rng(4)
    lo, hi = map(np.asarray, je.param_bounds(TASK, kind))
    fam = jnp.asarray(prof.family_index(kind))
    X = jnp.asarray(np.stack([prof.pad_params(TASK, kind, x) for x in rng.uniform(lo, hi, (3, lo.size))]))
    f = lambda x: energy_u(ROBOT, TASK, fam, x)  # noqa: E731
    g_batch = np.asarray(jax.jit(jax.vmap(jax.grad(f)), compiler_options=ONE_SHOT)(X))
    g_one = np.stack([np.asarray(GRAD_U(ROBOT, fam, x)[1][1]) for x in X])  # the fixture's compilation
    np.testing.assert_allclose(g_batch, g_one, rtol=1e-12, atol=1e-12)
    pull = jax.jit(lambda x: jax.vjp(f, x)[1](jnp.ones(()))[0], compiler_options=ONE_SHOT)(X[0])
    np.testing.assert_allclose(np.asarray(pull), g_one[0], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(np.asarray(jax.jit(jax.jacfwd(f), compiler_options=ONE_SHOT)(X[0])), g_one[0], rtol=1e-10, atol=1e-10)


@pytest.mark.slow
def test_task_scalar_derivatives():
    """d/d(duration) and d/d(ramp) by jacfwd and grad agree with central differences."""
    base = TASK.replace(duration=0.7537)
    kind, p = NOMINAL

    def e(x):
        return energy(ROBOT, base.replace(duration=x[0], ramp=x[1]), kind, jnp.asarray(p))

    x0 = jnp.asarray([0.7537, 0.15])
    g = np.asarray(jax.jit(jax.grad(e), compiler_options=ONE_SHOT)(x0))
    jf = np.asarray(jax.jit(jax.jacfwd(e), compiler_options=ONE_SHOT)(x0))
    np.testing.assert_allclose(jf, g, rtol=1e-10)
    fe = jax.jit(e)
    fd = [(float(fe(x0.at[i].add(h))) - float(fe(x0.at[i].add(-h)))) / (2 * h) for i, h in ((0, 1e-6), (1, 1e-6))]
    np.testing.assert_allclose(g, fd, rtol=1e-5)
    assert g[0] < 0  # more time, less energy


@pytest.mark.slow
def test_hessian_vector_product_equals_difference_of_gradients():
    """Forward-over-reverse HVP of the smoothed energy w.r.t. the profile parameters (slow: its
    compilation took 3.5 min on the loaded 2-core CPU)."""
    kind, p = CORNER
    p = jnp.asarray(p) * 0.999 + 0.001 * jnp.asarray(NOMINAL[1])  # inside the box
    v = jnp.asarray([0.3, -0.2, 0.5, 0.1])
    grad = jax.grad(lambda q: energy(ROBOT, TASK, kind, q))
    hvp = np.asarray(jax.jit(lambda q, u: jax.jvp(grad, (q,), (u,))[1], compiler_options=ONE_SHOT)(p, v))
    g = jax.jit(grad, compiler_options=ONE_SHOT)
    h = 1e-5
    fd = (np.asarray(g(p + h * v)) - np.asarray(g(p - h * v))) / (2 * h)
    np.testing.assert_allclose(hvp, fd, rtol=0, atol=1e-6 * np.max(np.abs(fd)))
    assert np.all(np.isfinite(hvp))


def test_exact_energy_gradient_at_rest_equals_central_differences():
    """The exact model (sign with its dead band, max(W, 0)) at the nominal motion, where joint 6
    stands still: its gradient equals central differences (a still joint inside the dead band
    has no Coulomb torque, so nothing jumps), to 1e-6 of the largest component."""
    kind, p = NOMINAL
    f = lambda q: energy(ROBOT, TASK, kind, q, je.EnergyOptions())  # noqa: E731
    g = np.asarray(jax.jit(jax.grad(f), compiler_options=ONE_SHOT)(jnp.asarray(p)))
    fd = _central(jax.jit(f), p, 1e-6)
    assert np.max(np.abs(fd)) > 1.0
    np.testing.assert_allclose(g, fd, rtol=0, atol=1e-6 * np.max(np.abs(fd)))


def _central(f, x, h):
    x = np.asarray(x, dtype=float)
    return np.array([(float(f(jnp.asarray(x + h * e))) - float(f(jnp.asarray(x - h * e)))) / (2 * h)
                     for e in np.eye(x.size)])


def test_manipulability_objective_gradient_equals_central_differences():
    """Eq. 10's objective (the integral of 1/m) w.r.t. the profile parameters and the wrist
    offset d5 (which scales det J): reverse mode equals central differences to 1e-6."""
    kind, p = CORNER
    p = np.asarray(p) * 0.99 + 0.01 * np.asarray(NOMINAL[1])

    def inv_m(q, d5=ROBOT.dh_d[4]):
        r = dataclasses.replace(ROBOT, dh_d=jnp.asarray(ROBOT.dh_d).at[4].set(d5))
        return evaluate(r, TASK, je.orientation(TASK, kind, q), SMOOTH).inverse_manipulability

    g = jax.jit(jax.grad(inv_m, argnums=(0, 1)), compiler_options=ONE_SHOT)
    gq, gd5 = (np.asarray(x) for x in g(jnp.asarray(p), ROBOT.dh_d[4]))
    f = jax.jit(inv_m)
    fd_q = _central(f, p, 1e-6)
    np.testing.assert_allclose(gq, fd_q, rtol=0, atol=1e-6 * np.max(np.abs(fd_q)))
    d5 = float(ROBOT.dh_d[4])
    fd_d5 = (float(f(jnp.asarray(p), d5 * (1 + 1e-6))) - float(f(jnp.asarray(p), d5 * (1 - 1e-6)))) / (2e-6 * d5)
    np.testing.assert_allclose(float(gd5), fd_d5, rtol=1e-6)
    assert abs(float(gd5)) > 1.0  # d5 enters det J (the wrist-centre term of the UR closed form)


@pytest.mark.slow
def test_limit_penalty_gradient_equals_central_differences():
    """The smooth limit penalty (squared hinges of the speed, torque and RMS ratios) of the
    nominal test-case-1 motion, which exceeds the UR5's pi rad/s on a joint (4.06 rad/s): its
    gradient w.r.t. the profile parameters and the speed limits qd_max equals central
    differences, and is non-zero (the penalty is active). Slow: 36 s on the loaded 2-core CPU."""
    from jaxenergy.limits import limit_penalty
    from jaxenergy.pipeline import series

    kind, p = NOMINAL
    p = np.asarray(p) + np.array([0.02, -0.03, 0.01, 0.02])

    def pen(q, qd_max=ROBOT.qd_max):
        r = dataclasses.replace(ROBOT, qd_max=qd_max)
        _, _, s = series(r, TASK, je.orientation(TASK, kind, q), SMOOTH)
        return limit_penalty(r, s, scale=1.0, margin=0.02)

    g = jax.jit(jax.grad(pen, argnums=(0, 1)), compiler_options=ONE_SHOT)
    gq, gl = (np.asarray(x) for x in g(jnp.asarray(p), ROBOT.qd_max))
    f = jax.jit(pen)
    assert float(f(jnp.asarray(p))) > 0
    fd_q = _central(f, p, 1e-6)
    np.testing.assert_allclose(gq, fd_q, rtol=0, atol=1e-6 * np.max(np.abs(fd_q)))
    fd_l = _central(lambda x: f(jnp.asarray(p), x), np.asarray(ROBOT.qd_max), 1e-6)
    np.testing.assert_allclose(gl, fd_l, rtol=0, atol=1e-6 * np.max(np.abs(fd_l)))
    assert np.max(np.abs(gq)) > 0 and np.min(gl) <= 0 and np.max(np.abs(gl)) > 0
