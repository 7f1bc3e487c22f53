"""The fused fast paths of the pipeline equal the plain formulations (docs/performance.md).

* closed-form det J of the UR geometry vs ``jnp.linalg.det`` of the geometric Jacobian;
* the IK's trigonometry-free ``(cos, sin)`` pairs vs ``cos``/``sin`` of its angles;
* ``rnea_cs`` fed with the IK's pairs vs ``rnea`` of the angles;
* the trajectory's Taylor jets vs nested ``jax.jvp`` of the plain pose and IK;
* ``evaluate`` (one fused variadic reduction, custom JVP) vs ``metrics_from_series`` of the
  sample series, values and gradients (forward and reverse mode);
* ``candidate_energy`` vs ``evaluate(...).energy``.
"""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxenergy import _algebra as A
from jaxenergy import ik, kinematics, profiles
from jaxenergy.dynamics import rnea, rnea_cs
from jaxenergy.electrical import EnergyOptions
from jaxenergy.metrics import candidate_energy, evaluate, metrics_from_series
from jaxenergy.record import SCALARS
from jaxenergy.pipeline import series
from jaxenergy.robot import ur5
from jaxenergy.taskfile import paper_tc1


def random_ur(rng):
    """A UR-geometry arm with random lengths, offsets and tool (still Hawkins-solvable)."""
    r = ur5()
    return dataclasses.replace(
        r, dh_a=np.array([0.0, -0.3 - rng.random(), -0.2 - rng.random(), 0.0, 0.0, 0.0]),
        dh_d=np.array([rng.random(), 0.0, 0.0, 0.05 + rng.random(), 0.05 + rng.random(), rng.random()]),
        dh_theta=rng.uniform(-1.0, 1.0, 6), tool_offset=rng.normal(size=3) * 0.1)


def test_closed_form_det_matches_lu_determinant(rng):
    det_lu = jax.jit(jax.vmap(lambda r, q: jnp.linalg.det(kinematics.jacobian(r, q)), in_axes=(None, 0)))
    det_cf = jax.jit(jax.vmap(kinematics.det_jacobian_ur, in_axes=(None, 0)))
    for robot in (ur5(), random_ur(rng), random_ur(rng)):
        q = rng.uniform(-np.pi, np.pi, (500, 6))
        a, b = np.asarray(det_lu(robot, q)), np.asarray(det_cf(robot, q))
        # LU of a 6x6 with entries O(1 m): rounding ~1e-15 absolute
        np.testing.assert_allclose(b, a, rtol=1e-10, atol=1e-14)
        assert np.max(np.abs(a)) > 0.05  # the configurations are not all singular


def test_manipulability_is_the_generic_determinant_and_the_closed_form_agrees_on_ur_geometry(rng):
    q = rng.uniform(-np.pi, np.pi, 6)
    robot = ur5()
    ref = abs(np.linalg.det(np.asarray(kinematics.jacobian(robot, q))))
    np.testing.assert_allclose(float(kinematics.manipulability(robot, q)), ref, rtol=1e-12)
    np.testing.assert_allclose(float(kinematics.manipulability_ur(robot, q)), ref, rtol=1e-12)
    # traced robot (jit argument): same value
    np.testing.assert_allclose(float(jax.jit(kinematics.manipulability)(robot, q)), ref, rtol=1e-12)
    # a non-UR arm (a4 != 0): the generic determinant is right, the closed form would be wrong
    bent = dataclasses.replace(robot, dh_a=np.array([0.0, -0.425, -0.39225, 0.05, 0.0, 0.0]))
    ref_bent = abs(np.linalg.det(np.asarray(kinematics.jacobian(bent, q))))
    np.testing.assert_allclose(float(kinematics.manipulability(bent, q)), ref_bent, rtol=1e-12)
    assert abs(float(kinematics.manipulability_ur(bent, q)) - ref_bent) > 1e-4


def test_ik_cos_sin_pairs_equal_trig_of_angles(rng):
    robot = random_ur(rng)

    @jax.jit
    def pairs(q, branch):
        R, p = kinematics.fk(robot, q)
        thetas, cs, valid = ik.ik_solve_branch(robot, R, p, branch[0], branch[1], branch[2])
        return jnp.stack(thetas), jnp.array(cs), valid

    for q in rng.uniform(-np.pi, np.pi, (40, 6)):
        for branch in ik.BRANCHES.astype(float):
            th, cs, _ = pairs(q, branch)
            np.testing.assert_allclose(np.asarray(cs)[:, 0], np.cos(th), atol=2e-14)
            np.testing.assert_allclose(np.asarray(cs)[:, 1], np.sin(th), atol=2e-14)


def test_rnea_cs_equals_rnea(rng):
    robot = ur5()
    q, qd, qdd = rng.normal(size=(3, 6))
    cs = [(np.cos(q[i] + robot.dh_theta[i]), np.sin(q[i] + robot.dh_theta[i])) for i in range(6)]
    np.testing.assert_allclose(np.asarray(jnp.stack(rnea_cs(robot, cs, qd, qdd))),
                               np.asarray(rnea(robot, q, qd, qdd)), rtol=1e-13, atol=1e-13)


def test_cis_values_and_derivatives():
    x = jnp.linspace(-7.0, 7.0, 101)
    c, s = jax.vmap(A.cis)(x)
    np.testing.assert_allclose(c, np.cos(x), atol=4e-16)
    np.testing.assert_allclose(s, np.sin(x), atol=4e-16)
    d2 = jax.vmap(jax.grad(jax.grad(lambda u: A.cis(u)[0])))(x)
    np.testing.assert_allclose(d2, -np.cos(x), atol=1e-15)


def _jet_by_jvp(fn, t):
    one = jnp.ones_like(t)
    (v, d), (_, dd) = jax.jvp(lambda s: jax.jvp(fn, (s,), (one,)), (t,), (one,))
    return np.array([v, d, dd])


@pytest.mark.parametrize("t", [-0.7, 0.0, 0.3, 1.9])
def test_taylor_rules_equal_nested_jvp(t):
    """Each second-order rule of A.J2 equals jax.jvp twice of the plain function."""
    t = jnp.asarray(t)

    def lift(fn):  # a J2 expression of the curve x(t) = (t, 1, 0) -> (v, d, dd)
        out = fn(A.J2(t, jnp.ones_like(t), jnp.zeros_like(t)))
        return np.array([out.v, out.d, out.dd])

    def plain_sqrt0(u):
        ok = u > 0
        return jnp.where(ok, jnp.sqrt(jnp.where(ok, u, 1.0)), 0.0)

    cases = [
        (lambda x: x * x * 3.0 - x / 2.0 + 1.0, lambda u: u * u * 3.0 - u / 2.0 + 1.0),
        (lambda x: A.jet_recip(x * x + 0.5), lambda u: 1.0 / (u * u + 0.5)),
        (lambda x: A.jet_sqrt0(2.0 - x * x), lambda u: plain_sqrt0(2.0 - u * u)),
        (lambda x: A.jet_sqrt0(x * x * x), lambda u: plain_sqrt0(u * u * u)),  # 0 branch for t <= 0
        (lambda x: A.jet_angle(x * x - 0.3, 1.0 - x, jnp.arctan2(t * t - 0.3, 1.0 - t)),
         lambda u: jnp.arctan2(u * u - 0.3, 1.0 - u)),
        (lambda x: A.jet_cos_sin(jnp.cos(t * t), jnp.sin(t * t), x * x)[1], lambda u: jnp.sin(u * u)),
        (lambda x: A.jet_where(t > 0.2, x * x, -x), lambda u: jnp.where(u > 0.2, u * u, -u)),
    ]
    for jet_fn, plain in cases:
        np.testing.assert_allclose(lift(jet_fn), _jet_by_jvp(plain, t), rtol=1e-13, atol=1e-14)


def test_taylor_joint_state_equals_nested_jvp(rng):
    """The trajectory's qd, qdd by Taylor jets equal jax.jvp twice of the IK (any profile)."""
    from jaxenergy import trajectory
    from jaxenergy.path import straight_line
    from jaxenergy.rotation import rpy_to_matrix

    robot = random_ur(rng)
    task = dataclasses.replace(paper_tc1(), ik_reference=(0.0,) * 6)
    t = jnp.linspace(0.0, task.duration, 61)

    @jax.jit
    def both(p):
        rpy = profiles.orientation(task, "trapezoidal", p)
        branch = jnp.asarray(ik.BRANCHES[3], dtype=jnp.float64)
        def q_of_t(s):  # the plain pose and IK, differentiated twice by jax.jvp (the reference)
            R, p = rpy_to_matrix(rpy(s)), straight_line(s, task.start, task.end, task.duration, task.ramp)
            thetas, cs, valid = ik.ik_solve_branch(robot, R, p, branch[0], branch[1], branch[2])
            q = ik.joint_angles(robot, thetas)
            return tuple(ik.unwrap_near(q[i], task.ik_reference[i]) for i in range(6)), (cs, valid)

        def q_and_qd(s):
            q, qd, aux = jax.jvp(q_of_t, (s,), (jnp.ones_like(s),), has_aux=True)
            return (q, qd), aux

        def reference(s):
            (q, qd), (_, qdd), (cs, valid) = jax.jvp(q_and_qd, (s,), (jnp.ones_like(s),), has_aux=True)
            return q, qd, qdd, cs, valid

        a = jax.vmap(reference)(t)
        b = jax.vmap(lambda s: tuple(trajectory.joint_state(robot, task, rpy, branch, s)))(t)
        return a, b

    lo, hi = map(np.asarray, profiles.param_bounds(task, "trapezoidal"))
    for p in rng.uniform(lo, hi, (3, lo.size)):
        a, b = both(jnp.asarray(p))
        for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)):
            x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
            np.testing.assert_allclose(y, x, rtol=1e-11, atol=1e-11 * (1.0 + np.max(np.abs(x))))


TASK = paper_tc1()
KIND = "poly5"
SMOOTH = EnergyOptions().smooth(temperature=0.5, sign_eps=0.05)


def _fused_and_reference(robot, params, options):
    rpy = profiles.orientation(TASK, KIND, params)
    fused = evaluate(robot, TASK, rpy, options, dtype=jnp.float64)
    _, branch, s = series(robot, TASK, rpy, options, dtype=jnp.float64)
    return fused, metrics_from_series(TASK, branch, s)


NAMES = ("energy", "manipulability_index", "inverse_manipulability", "min_manipulability",
         "peak_joint_speed", "peak_motor_torque")


def _figs(robot, p, which):
    m = _fused_and_reference(robot, p, SMOOTH)[which]
    return jnp.stack([getattr(m, k) for k in NAMES])


def _params(n=2):
    rng = np.random.default_rng(3)
    lo, hi = map(np.asarray, profiles.param_bounds(TASK, KIND))
    return [jnp.asarray(rng.uniform(lo, hi)) for _ in range(n)]


@pytest.fixture(scope="module")
def values():
    """One compile: fused vs series metrics (exact model), candidate_energy (smoothed)."""
    robot = ur5()

    @jax.jit
    def run(p):
        fused, ref = _fused_and_reference(robot, p, EnergyOptions())
        e = candidate_energy(robot, TASK, profiles.orientation(TASK, KIND, p), SMOOTH, dtype=jnp.float64)
        return fused, ref, e, _figs(robot, p, 0)

    return [run(p) for p in _params()]


def test_fused_metrics_equal_series_metrics(values):
    for fused, ref, _, _ in values:
        for k in SCALARS + ("q0", "ik_start"):
            a, b = np.asarray(getattr(fused, k)), np.asarray(getattr(ref, k))
            if a.dtype == bool:
                assert (a == b).all(), k
            else:
                # summation order of the trapezoid differs: rounding only
                np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-15, err_msg=k)


def test_candidate_energy_equals_evaluate_energy(values):
    for _, _, e, smooth_figs in values:
        np.testing.assert_allclose(float(e), float(smooth_figs[0]), rtol=1e-13)


def _check_jacobians(a, b):
    for j, k in enumerate(NAMES):
        scale = np.max(np.abs(np.asarray(b[j]))) + 1e-30
        np.testing.assert_allclose(a[j], b[j], rtol=1e-9, atol=1e-12 * scale, err_msg=k)
    assert np.all(np.isfinite(a))
    assert np.max(np.abs(a[0])) > 1.0  # the energy depends on the profile


def test_fused_reduction_derivatives_equal_plain_reductions(rng):
    """The custom JVP of the one-pass reduction equals JAX's rules for sum / min / max."""
    from jaxenergy.metrics import _reduce_streams
    from jaxenergy.grid import trapezoid_weights

    n = 37
    x = [jnp.asarray(rng.uniform(0.1, 2.0, n)) for _ in range(5)]
    x[3] = x[3].at[5].set(x[3][9])  # a tie of the maximum
    x[3] = x[3].at[9].set(jnp.max(x[3]) + 1.0).at[5].set(jnp.max(x[3]) + 1.0)
    valid = jnp.ones(n)

    def fused(*a):
        return jnp.stack(_reduce_streams(*a, valid)[:6])

    def plain(*a):
        w = trapezoid_weights(n, a[0].dtype)
        return jnp.stack([jnp.sum(w * a[0]), jnp.sum(w * a[1]), jnp.sum(w * a[2]), jnp.min(a[1]),
                          jnp.max(a[3]), jnp.max(a[4])])

    np.testing.assert_allclose(fused(*x), plain(*x), rtol=1e-14)
    for argnum in range(5):
        np.testing.assert_allclose(jax.jacrev(fused, argnum)(*x), jax.jacrev(plain, argnum)(*x), atol=1e-15)
        np.testing.assert_allclose(jax.jacfwd(fused, argnum)(*x), jax.jacfwd(plain, argnum)(*x), atol=1e-15)


@pytest.mark.slow
def test_fused_metrics_forward_gradients_equal_series_gradients():
    """Forward mode through the whole pipeline, fused vs series (slow: minutes of compile)."""
    robot = ur5()
    jac = jax.jit(lambda p: (jax.jacfwd(_figs, argnums=1)(robot, p, 0), jax.jacfwd(_figs, argnums=1)(robot, p, 1)))
    for p in _params(1):
        _check_jacobians(*jac(p))


@pytest.mark.slow
def test_fused_metrics_reverse_gradients_equal_series_gradients():
    """Reverse mode through the custom JVP of the fused reduction (slow: ~2 min of compile)."""
    robot = ur5()

    @jax.jit
    def jac(p):
        de = jax.grad(lambda u: candidate_energy(robot, TASK, profiles.orientation(TASK, KIND, u), SMOOTH,
                                                 dtype=jnp.float64))(p)
        return jax.jacrev(_figs, argnums=1)(robot, p, 0), jax.jacrev(_figs, argnums=1)(robot, p, 1), de

    for p in _params(1):
        rev_fused, rev_ref, de = jac(p)
        _check_jacobians(rev_fused, rev_ref)
        np.testing.assert_allclose(de, rev_fused[0], rtol=1e-9, atol=1e-12)


def test_nan_parameter_gives_nan_figures_not_finite_ones():
    """A NaN parameter propagates through the IK guards and the fused reduction: every
    figure is NaN (XLA:CPU's max reductions skip NaN; the guards used to fall back to
    constants, which turned a NaN candidate into a finite energy of a frozen arm)."""
    import math

    from jaxenergy import api
    from jaxenergy.taskfile import paper_tc1

    m = api.evaluate_params(ur5(), jnp.array([math.nan, 0.1]), paper_tc1(), "constant")
    for name in ("energy", "manipulability_index", "inverse_manipulability", "min_manipulability",
                 "peak_joint_speed", "peak_motor_torque"):
        assert np.isnan(float(getattr(m, name))), name
    assert not bool(m.finite)
