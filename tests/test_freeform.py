"""Free-form B-spline profiles, speed caps and the drive's return efficiency.

The spline is checked against an independent evaluation (scipy.interpolate.BSpline, de
Boor's algorithm in Fortran/C), with time derivatives from the library's nested jvp.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.interpolate as scipy_interpolate  # a dev dependency: missing is an error, not a skip

from jaxenergy import limits as lim
from jaxenergy import profiles as prof
from jaxenergy.electrical import EnergyOptions, drawn_power
from jaxenergy.errors import JaxEnergyError, OptionsError
from jaxenergy.robot import ur5
from jaxenergy.taskfile import check_profile_params, resolve_task

# one xdist worker with test_freeform.py / test_optimize.py: both compile the optimiser's stage programs
pytestmark = pytest.mark.xdist_group("optimiser-stages")


TC1 = resolve_task("paper-tc1")
ONE = jnp.asarray(1.0)


def _derivs(fn, t):
    """Value, first and second time derivative of a scalar function by nested jvp, at times t (K,)."""
    def one(s):
        d1 = lambda u: jax.jvp(fn, (u,), (ONE,))[1]  # noqa: E731
        return fn(s), d1(s), jax.jvp(d1, (s,), (ONE,))[1]

    return tuple(np.asarray(x) for x in jax.jit(jax.vmap(one))(jnp.atleast_1d(jnp.asarray(t))))


@pytest.mark.parametrize("kind", ["bspline4", "bspline8", "bspline5f", "bspline16", "bspline32f"])
def test_bspline_equals_scipy_with_exact_time_derivatives(rng, kind):
    p = prof.get_profile(kind)
    m, rest = p.n_params, not kind.endswith("f")
    params = rng.uniform(-1.0, 1.0, m)
    ctrl = np.concatenate([params[:1], params, params[-1:]]) if rest else params
    T = float(TC1.duration)
    ref = scipy_interpolate.BSpline(prof.bspline_knots(ctrl.size), ctrl, 3)
    knots = np.unique(prof.bspline_knots(ctrl.size)) * T
    # random times, the knots themselves (span switches) and the two ends
    times = np.concatenate([rng.uniform(0.0, T, 12), knots])
    fn = lambda t: p.angle(TC1, jnp.asarray(params), t)  # noqa: E731
    v, d, dd = _derivs(fn, times)
    x = times / T
    # 1e-12: float64 round-off of a cubic in [0, 1] with O(1) points, derivatives scaled by S/T
    np.testing.assert_allclose(v, ref(x), rtol=0, atol=1e-12)
    np.testing.assert_allclose(d, ref(x, nu=1) / T, rtol=0, atol=1e-10)
    inner = ~np.any(np.isclose(times[:, None], knots[None, 1:-1]), axis=1)  # qdd is one-sided at a knot
    np.testing.assert_allclose(dd[inner], ref(x[inner], nu=2) / T**2, rtol=0, atol=1e-8)
    # at an interior knot it is the value of the span that starts there (scipy: the same convention)
    np.testing.assert_allclose(dd[~inner], ref(x[~inner], nu=2) / T**2, rtol=0, atol=1e-6)


@pytest.mark.parametrize("m", [4, 8, 16])
def test_rest_to_rest_and_end_values(rng, m):
    params = rng.uniform(-1.0, 1.0, m)
    for kind, rest in ((prof.bspline_name(m), True), (prof.bspline_name(m, rest=False), False)):
        fn = lambda t: prof.get_profile(kind).angle(TC1, jnp.asarray(params), t)  # noqa: E731
        (v0, v1), (d0, d1), _ = _derivs(fn, jnp.asarray([0.0, TC1.duration]))
        assert v0 == pytest.approx(params[0], abs=1e-14) and v1 == pytest.approx(params[-1], abs=1e-14)
        if rest:
            assert abs(d0) < 1e-12 and abs(d1) < 1e-12
        else:  # clamped end rate 3 S (c1 - c0) / T, S = m - 3 spans
            assert d0 == pytest.approx(3 * (m - 3) * (params[1] - params[0]) / float(TC1.duration), rel=1e-10)


def test_curve_stays_in_the_bounds_of_clipped_control_points(rng):
    """Convex hull: basis non-negative, partition of unity, so clipped points bound the curve."""
    kind = "bspline16"
    lo, hi = (np.asarray(b) for b in prof.param_bounds(TC1, kind))
    raw = rng.uniform(lo - 1.0, hi + 1.0)
    params = np.clip(raw, lo, hi)
    fn = prof.orientation(TC1, kind, jnp.asarray(params))
    t = np.linspace(0.0, float(TC1.duration), 2001)
    rpy = np.asarray(jax.vmap(fn)(jnp.asarray(t)))
    for j, i in enumerate(TC1.free_index):
        assert rpy[:, i].min() >= TC1.lower[i] - 1e-12 and rpy[:, i].max() <= TC1.upper[i] + 1e-12
    knots = prof.bspline_knots(18)
    N = np.asarray(jax.vmap(lambda x: prof.bspline_basis(knots, 3, x))(jnp.asarray(t / t[-1])))
    assert N.min() >= -1e-15
    np.testing.assert_allclose(N.sum(axis=1), 1.0, atol=1e-14)


def test_paper_families_keep_their_unified_kernel():
    """Registering free-form families leaves the paper's padded vector and family codes as they were."""
    assert prof.family_names() == ("constant", "linear", "trapezoidal", "poly3", "poly5")
    assert prof.max_params() == 2 and prof.padded_size(TC1) == 4
    assert prof.group_of("bspline8") == "bspline8" and prof.family_index("bspline8") == 0
    assert prof.padded_size(TC1, "bspline8") == 16
    assert "bspline8" in prof.profile_names()
    prof.get_profile("bspline12f")  # registers on first use
    assert prof.family_names() == ("constant", "linear", "trapezoidal", "poly3", "poly5")
    with pytest.raises(JaxEnergyError, match="bspline<M>"):
        prof.get_profile("bspline33")
    with pytest.raises(JaxEnergyError, match=r"\[4, 32\]"):
        prof.register_bspline(3)


def test_unified_form_of_a_group_and_fit(rng):
    kind = "bspline8"
    lo, hi = (np.asarray(b) for b in prof.param_bounds(TC1, kind))
    x = rng.uniform(lo, hi)
    uni = prof.unified_orientation(TC1, jnp.asarray(prof.family_index(kind)),
                                   jnp.asarray(prof.pad_params(TC1, kind, x)), prof.group_of(kind))
    plain = prof.orientation(TC1, kind, jnp.asarray(x))
    for t in (0.0, 0.2, 0.5, 0.75):
        np.testing.assert_array_equal(np.asarray(uni(jnp.asarray(t))), np.asarray(plain(jnp.asarray(t))))
    # the least-squares fit recovers a spline of its own family exactly
    np.testing.assert_allclose(prof.fit_params(TC1, kind, plain), x, atol=1e-10)
    # and a bspline4 fitted to poly3 is exact: poly3 is a cubic Bezier with doubled ends, inside the span
    p3 = prof.orientation(TC1, "poly3", jnp.asarray([-0.3, 0.3, 4.5, 4.9]))
    fit = prof.fit_params(TC1, "bspline4", p3)
    t = jnp.linspace(0.0, TC1.duration, 50)
    np.testing.assert_allclose(np.asarray(jax.vmap(prof.orientation(TC1, "bspline4", jnp.asarray(fit)))(t)),
                               np.asarray(jax.vmap(p3)(t)), atol=1e-10)
    assert check_profile_params(TC1, kind, list(x)) == list(x)


def test_return_efficiency():
    w = jnp.asarray([3.0, -2.0, 0.5, -1.0, 0.0, 4.0])
    pos, neg = 7.5, 3.0
    assert float(drawn_power(w, EnergyOptions("regeneration", return_efficiency=0.7))) == pytest.approx(pos - 0.7 * neg)
    assert float(drawn_power(w, EnergyOptions("bus", return_efficiency=0.5))) == pytest.approx(pos - 0.5 * neg)
    assert float(drawn_power(-w, EnergyOptions("bus", return_efficiency=0.5))) == 0.0  # surplus dumped
    assert float(drawn_power(w, EnergyOptions("regeneration", return_efficiency=0.0))) == pytest.approx(
        float(drawn_power(w, EnergyOptions())))
    assert float(drawn_power(w, EnergyOptions("regeneration", return_efficiency=1.0))) == pytest.approx(pos - neg)
    # the smoothed form: softplus on both parts, tends to the exact one
    sm = float(drawn_power(w, EnergyOptions("regeneration", temperature=1e-3, return_efficiency=0.7)))
    assert sm == pytest.approx(pos - 0.7 * neg, abs=1e-2)
    with pytest.raises(OptionsError, match="per_motor"):
        EnergyOptions(return_efficiency=0.5)
    with pytest.raises(OptionsError, match=r"\[0, 1\]"):
        EnergyOptions("bus", return_efficiency=1.5)


def test_speed_caps():
    robot = ur5()
    caps = lim.speed_caps(robot, [4.0, 1.0, 3.5, 0.0, 5.0, 3.0])
    np.testing.assert_allclose(caps, [4.0, np.pi, 3.5, np.pi, 5.0, np.pi])
    capped = lim.with_speed_caps(robot, caps)
    np.testing.assert_allclose(np.asarray(capped.qd_max), caps)
    np.testing.assert_array_equal(np.asarray(capped.mass), np.asarray(robot.mass))
    with pytest.raises(JaxEnergyError, match="speed caps"):
        lim.with_speed_caps(robot, [1.0, 2.0])
