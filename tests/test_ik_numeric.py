"""Numerical IK (jaxenergy.ik_numeric) against the closed form on UR arms: values, joint rates,
implicit-function derivatives, energies and the convergence error."""

import dataclasses
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxenergy import ik as ik_mod
from jaxenergy import ik_numeric
from jaxenergy.errors import IKConvergenceError, UnreachableError
from jaxenergy.optimizer import OptimizerOptions, optimize
from jaxenergy.pipeline import sample
from jaxenergy.profiles import nominal_params, orientation
from jaxenergy.reach import check_reachable
from jaxenergy.robot import ur5
from jaxenergy.robot_file import load_robot
from jaxenergy.robots import get_robot
from jaxenergy.taskfile import load_task, resolve_task
from jaxenergy.trajectory import joint_state, select_branch, tool_pose

MODELS = os.path.join(os.path.dirname(__file__), "models")

# Joint angles: the bound; measured ~1e-15 rad (Newton to machine precision).
Q_TOL = 1e-10
# qd [rad/s], qdd [rad/s^2]: the same relations J qd = v, J qdd = a - J' qd solved by LU in
# place of the closed form's jets; measured ~5e-15 and ~5e-14.
RATE_TOL = 1e-9
# dq/dparams (IFT against forward-mode through the closed form); measured ~1e-14.
GRAD_TOL = 1e-8
# drawn power [W]: rounding of torques of O(10 Nm) times speeds of O(1 rad/s); measured ~6e-13.
POWER_TOL = 1e-9

TIMES = np.linspace(0.0, 0.75, 7)


def _numeric(robot):
    return dataclasses.replace(robot, ik="numeric")


@jax.jit
def _states(robot, task, params, t):
    """Joint states and drawn power of a linear profile at times t, with dq/dparams."""
    def branch(fn):
        return select_branch(robot, task, fn, jnp.zeros(()))

    def one(p, ti):
        fn = orientation(task, "linear", p)
        s = sample(robot, task, fn, branch(fn), ti)
        return jnp.stack(s.q), jnp.stack(s.qd), jnp.stack(s.qdd), s.drawn, s.manipulability, s.valid

    def q_of(p, ti):  # the joint state alone: no dynamics traced through the Jacobian's tangents
        fn = orientation(task, "linear", p)
        return jnp.stack(joint_state(robot, task, fn, branch(fn), ti).q)

    def at(ti):
        return one(params, ti), jax.jacfwd(lambda p: q_of(p, ti))(params)

    return jax.vmap(at)(t)


@pytest.mark.parametrize("name", ["ur5", "ur10e"])
def test_numeric_equals_closed_form(name):
    task = resolve_task("paper-tc1")
    params = jnp.asarray(nominal_params(task, "linear")) + jnp.asarray([0.1, -0.15, 0.05, 0.2])
    closed = dataclasses.replace(get_robot(name), name="")  # one compile for both arms
    t = jnp.asarray(TIMES)
    (q, qd, qdd, drawn, m, valid), dq = jax.device_get(_states(closed, task, params, t))
    (qn, qdn, qddn, drawnn, mn, validn), dqn = jax.device_get(_states(_numeric(closed), task, params, t))
    assert valid.all() and validn.all()
    np.testing.assert_allclose(qn, q, atol=Q_TOL, rtol=0)
    np.testing.assert_allclose(qdn, qd, atol=RATE_TOL, rtol=0)
    np.testing.assert_allclose(qddn, qdd, atol=RATE_TOL * 10, rtol=0)
    np.testing.assert_allclose(dqn, dq, atol=GRAD_TOL, rtol=0)
    np.testing.assert_allclose(drawnn, drawn, atol=POWER_TOL, rtol=0)
    # |det J| by elimination against the UR closed-form determinant; measured ~1e-15 relative
    np.testing.assert_allclose(mn, m, rtol=1e-10, atol=0)


@pytest.mark.slow  # ~10 s; the default-suite budget (forward derivatives stay default)
def test_reverse_mode_through_the_numeric_ik():
    """jax.grad of a scalar of q (reverse mode through the custom_jvp) equals the closed form's."""
    task = resolve_task("paper-tc1")
    p0 = jnp.asarray(nominal_params(task, "constant")) + jnp.asarray([0.1, -0.1])

    def f(robot):
        def g(p):
            fn = orientation(task, "constant", p)
            js = joint_state(robot, task, fn, select_branch(robot, task, fn, jnp.zeros(())), jnp.asarray(0.3))
            return jnp.sum(jnp.stack(js.q) ** 2) + jnp.sum(jnp.stack(js.qd))
        return jax.jit(jax.grad(g))(p0)

    np.testing.assert_allclose(f(_numeric(ur5())), f(ur5()), atol=GRAD_TOL, rtol=0)


def test_convergence_error():
    """A path out of reach: a clear IKConvergenceError (an UnreachableError) naming the time."""
    task = resolve_task("paper-tc2-as-printed")
    with pytest.raises(IKConvergenceError, match="did not converge at t = "):
        check_reachable(_numeric(ur5()), task, n_check=5, box=False)
    assert issubclass(IKConvergenceError, UnreachableError)


@pytest.mark.slow
def test_same_optimum_constant_family():
    """The optimiser on the UR5 with the numerical IK finds the closed form's optimum (constant
    family, tc1 on a 5 ms grid): the same parameters and energy to rounding of the path."""
    task = resolve_task("paper-tc1").with_samples(151)
    opt = OptimizerOptions(candidates=64, candidates_4=64, n_starts=2, steps=20)
    closed = optimize(task, "constant", "energy", robot=ur5(), opt=opt)
    numeric = optimize(task, "constant", "energy", robot=_numeric(ur5()), opt=opt)
    np.testing.assert_allclose(numeric.params, closed.params, atol=1e-8)
    assert abs(numeric.energy - closed.energy) <= 1e-8 * closed.energy


@jax.jit
def _table_and_reference(robot, task, params, t):
    """q (len(t), 6) of the pipeline's numerical IK (path table, seed, chord polish) beside the
    same samples each solved by continuation from the start configuration (ik_numeric.track)
    and 3 full Newton steps, and the pipeline's dq/dparams at t (forward mode, through the
    implicit-function JVP)."""
    def q_of(p, ti):
        fn = orientation(task, "linear", p)
        return jnp.stack(joint_state(robot, task, fn, select_branch(robot, task, fn, jnp.zeros(())), ti).q)

    fn = orientation(task, "linear", params)
    R0, p0 = tool_pose(task, fn, jnp.zeros(()))
    q0 = ik_numeric.solve_start(robot, R0, p0, jnp.asarray(task.ik_reference, t.dtype))

    def reference(ti):
        R, p = tool_pose(task, fn, ti)
        guess = ik_numeric.track(robot, lambda tau: tool_pose(task, fn, tau), q0, ti)
        q = jax.lax.fori_loop(0, 3, lambda _, x: ik_numeric._newton(robot, x, R, p), guess)  # 3 Newton steps
        return jnp.stack([ik_mod.unwrap_near(q[i], task.ik_reference[i]) for i in range(6)])

    q = jax.vmap(lambda ti: q_of(params, ti))(t)
    dq = jax.vmap(lambda ti: jax.jacfwd(lambda p: q_of(p, ti))(params))(t)
    return q, jax.vmap(reference)(t), dq


@pytest.mark.parametrize("which", ["ur5", "ur10e", "arm6"])
def test_path_table_equals_per_sample_continuation(which):
    """The path table's warm starts reach the solution that per-sample continuation from the
    start configuration reaches, to 1e-12 rad (both Newton-converged), on the UR5, the UR10e
    and the non-UR arm of tests/models; dq/dparams finite."""
    if which == "arm6":
        robot = load_robot(os.path.join(MODELS, "arm6.xml"))
        task = load_task(os.path.join(MODELS, "arm6-line.toml"))
    else:
        robot = _numeric(dataclasses.replace(get_robot(which), name=""))  # one compile for both
        task = resolve_task("paper-tc1")
    assert robot.ik == "numeric"
    p0 = jnp.asarray(nominal_params(task, "linear"))
    params = p0 + 0.5 * jnp.asarray([0.1, -0.15, 0.05, 0.2])[:p0.size]
    t = jnp.linspace(0.0, task.duration, 9)
    q, q_ref, dq = jax.device_get(_table_and_reference(robot, task, params, t))
    np.testing.assert_allclose(q, q_ref, atol=1e-12, rtol=0)
    assert np.isfinite(dq).all()


def test_trigonometry_free_forms_against_the_angle_forms():
    """fk_cs and jacobian_cs from cos/sin equal fk and jacobian (UR10e, random q), and the
    chord steps' angle-sum polynomials equal NumPy's cos and sin within pi/4 to 2 ulp."""
    from jaxenergy.kinematics import fk, fk_cs, jacobian, jacobian_cs

    robot = get_robot("ur10e")
    qs = np.random.default_rng(5).uniform(-np.pi, np.pi, (16, 6))

    @jax.jit
    def run(q, d):
        th = robot.dh_theta + q
        c, s = jnp.cos(th), jnp.sin(th)
        return fk(robot, q), fk_cs(robot, c, s), jacobian(robot, q), jacobian_cs(robot, c, s), \
            ik_numeric._cos_sin_poly(d)

    d = np.linspace(-np.pi / 4, np.pi / 4, 4001)
    for q in qs:
        (R, p), (Rc, pc), J, Jc, (cd, sd) = jax.device_get(run(jnp.asarray(q), jnp.asarray(d)))
        np.testing.assert_allclose(Rc, R, atol=1e-15, rtol=0)
        np.testing.assert_allclose(pc, p, atol=1e-15, rtol=0)
        np.testing.assert_allclose(Jc, J, atol=1e-15, rtol=0)
    np.testing.assert_allclose(cd, np.cos(d), atol=2.3e-16, rtol=0)
    np.testing.assert_allclose(sd, np.sin(d), atol=2.3e-16, rtol=0)


def test_det6_and_manipulability_against_numpy():
    """det6 (Laplace expansion) equals NumPy's LU determinant on random 6x6 matrices, a singular
    one gives 0, and manipulability_cs equals |det| of the Jacobian on the non-UR arm."""
    from jaxenergy.kinematics import jacobian

    rng = np.random.default_rng(7)
    Ms = rng.normal(size=(8, 6, 6))
    Ms[0, 5] = Ms[0, 1] + 2.0 * Ms[0, 3]  # rank 5
    dets = jax.device_get(jax.jit(jax.vmap(lambda M: ik_numeric.det6(tuple(tuple(M[i, j] for j in range(6))
                                                                            for i in range(6)))))(jnp.asarray(Ms)))
    ref = np.linalg.det(Ms)
    np.testing.assert_allclose(dets[1:], ref[1:], rtol=1e-12, atol=0)
    assert abs(dets[0]) <= 1e-12 * np.abs(Ms[0]).max() ** 6
    robot = load_robot(os.path.join(MODELS, "arm6.xml"))
    qs = jnp.asarray(rng.uniform(-np.pi, np.pi, (8, 6)))

    @jax.jit
    def both(q):
        th = robot.dh_theta + q
        m = ik_numeric.manipulability_cs(robot, tuple(jnp.cos(th)), tuple(jnp.sin(th)))
        return m, jnp.abs(jnp.linalg.det(jacobian(robot, q)))

    m, m_ref = jax.device_get(jax.vmap(both)(qs))
    np.testing.assert_allclose(m, m_ref, rtol=1e-10, atol=1e-15)
