"""Drive and electrical model: power balance, softplus limit, options, gradients."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads

from jaxenergy.drive import DriveOptions, motor_torque, motor_torque_from_link, reflected_inertia
from jaxenergy.dynamics import kinetic_energy, mass_matrix, potential_energy, rnea
from jaxenergy.electrical import EnergyOptions, positive_part
from jaxenergy.pipeline import joint_trajectory_energy as energy
from jaxenergy.pipeline import motor_state_at
from jaxenergy.robot import ur5


def poly_trajectory(rng, n_samples=2001, duration=1.0):
    """A smooth random joint trajectory q(t) = sum c_k t^k with exact qd, qdd."""
    c = rng.normal(scale=[[1.0], [1.5], [2.0], [1.0]], size=(4, 6))
    t = np.linspace(0.0, duration, n_samples)
    q = c[0] + c[1] * t[:, None] + c[2] * t[:, None] ** 2 + c[3] * t[:, None] ** 3
    qd = c[1] + 2 * c[2] * t[:, None] + 3 * c[3] * t[:, None] ** 2
    qdd = 2 * c[2] + 6 * c[3] * t[:, None]
    return t, q, qd, qdd


def ideal_robot():
    """k_b = k_t, R = 0, no friction, eta = 1: electrical power = mechanical power."""
    r = ur5()
    z = np.zeros(6)
    return dataclasses.replace(r, motor_kb=r.motor_kt, motor_R=z, motor_Tc=z, motor_fv=z,
                               reducer_Tc=z, reducer_eta=np.ones(6))


def test_ideal_drive_energy_equals_mechanical_energy_change(rng):
    robot = ideal_robot()
    t, q, qd, qdd = poly_trajectory(rng)
    dt = t[1] - t[0]
    e = energy(robot, q, qd, qdd, dt, EnergyOptions(mode="regeneration"))
    J = reflected_inertia(robot)

    def total(qi, qdi):  # links + rotors
        return kinetic_energy(robot, qi, qdi) + potential_energy(robot, qi) + 0.5 * jnp.sum(J * qdi**2)

    delta = total(q[-1], qd[-1]) - total(q[0], qd[0])
    # Trapezoidal rule error O(dt^2 * |d2P/dt2|): 1e-6 relative at dt = 0.5 ms.
    assert abs(float(e - delta)) < 1e-6 * max(1.0, abs(float(delta)))
    assert abs(float(delta)) > 1.0  # the trajectory does real work


def test_mass_matrix_symmetric_positive_definite(rng):
    robot = ur5()
    mm = jax.jit(mass_matrix)
    for q in rng.uniform(-np.pi, np.pi, size=(50, 6)):
        M = np.asarray(mm(robot, q))
        np.testing.assert_allclose(M, M.T, atol=1e-14)
        assert np.linalg.eigvalsh(M).min() > 0


def test_power_balance_is_instantaneous(rng):
    """d/dt (KE + PE) = qd . tau_link at every instant (to rounding)."""
    robot = ur5()
    q0, v0, a0 = rng.normal(size=(3, 6))

    def energy_at(t):
        q, v = q0 + v0 * t + 0.5 * a0 * t**2, v0 + a0 * t
        return kinetic_energy(robot, q, v) + potential_energy(robot, q)

    d_energy = jax.jit(jax.grad(energy_at))
    power = jax.jit(lambda q, v: jnp.dot(v, rnea(robot, q, v, a0)))
    for t in (0.0, 0.3, 1.1):
        q, v = q0 + v0 * t + 0.5 * a0 * t**2, v0 + a0 * t
        np.testing.assert_allclose(d_energy(t), power(q, v), rtol=1e-12, atol=1e-10)


def test_softplus_energy_converges_to_exact(rng):
    robot = ur5()
    t, q, qd, qdd = poly_trajectory(rng, n_samples=501)
    dt = t[1] - t[0]
    exact = float(energy(robot, q, qd, qdd, dt))
    errors = []
    for temp in (10.0, 1.0, 0.1, 0.01, 0.001):
        smooth = float(energy(robot, q, qd, qdd, dt, EnergyOptions(temperature=temp)))
        assert smooth >= exact - 1e-9  # softplus >= max
        errors.append(smooth - exact)
        # Bound: T log 2 per motor and instant, integrated over the duration.
        assert smooth - exact <= 6 * temp * np.log(2) * (t[-1] - t[0]) + 1e-9
    assert errors == sorted(errors, reverse=True)
    assert errors[-1] < 1e-3


def test_energy_modes_order(rng):
    """regeneration <= bus <= per motor (positive parts only remove negative power)."""
    robot = ur5()
    t, q, qd, qdd = poly_trajectory(rng, n_samples=501)
    dt = t[1] - t[0]
    per_motor = float(energy(robot, q, qd, qdd, dt))
    bus = float(energy(robot, q, qd, qdd, dt, EnergyOptions(mode="bus")))
    regen = float(energy(robot, q, qd, qdd, dt, EnergyOptions(mode="regeneration")))
    assert regen <= bus + 1e-12 <= per_motor + 2e-12
    assert per_motor > regen  # this trajectory has braking phases


def test_drive_equation_by_hand():
    """Eq. 1 on the motor side, term by term, for one joint state."""
    robot = ur5()
    q = np.array([0.1, -0.5, 0.7, 0.2, -0.3, 0.4])
    qd = np.array([0.5, -1.0, 0.0, 2.0, -0.2, 0.3])
    qdd = np.array([1.0, 2.0, -3.0, 0.5, 0.0, -1.0])
    tau_link = np.asarray(rnea(robot, q, qd, qdd))
    n, eta = 100.0, 0.75
    Jm = np.array([8.8e-5] * 3 + [2.0e-5] * 3)
    Jr = np.array([1.07e-4] * 3 + [0.19e-4] * 3)
    fv = np.array([6.6e-5] * 3 + [3.4e-5] * 3)
    Tc = np.array([7.4e-2 + 0.069] * 3 + [3.4e-2 + 0.029] * 3)
    expected = (Jm + Jr) * n * qdd + fv * n * qd + Tc * np.sign(qd) + tau_link / (n * eta)
    np.testing.assert_allclose(motor_torque(robot, q, qd, qdd), expected, rtol=1e-13)
    assert np.sign(0.0) == 0.0 and expected[2] == pytest.approx(
        (Jm[2] + Jr[2]) * n * qdd[2] + tau_link[2] / (n * eta))  # sign(0) = 0: no Coulomb term
    # Electrical model Eqs. 2-4
    kt = np.array([1.05] * 3 + [0.34] * 3)
    kb = np.array([0.61] * 3 + [0.20] * 3)
    R = np.array([9.0] * 3 + [2.9] * 3)
    current = expected / kt
    power = (R * current + kb * n * qd) * current
    np.testing.assert_allclose(motor_state_at(robot, q, qd, qdd).power, power, rtol=1e-12)


def test_directional_efficiency():
    robot = ur5()
    q = np.array([0.1, -0.5, 0.7, 0.2, -0.3, 0.4])
    qd = np.array([0.5, -1.0, 0.3, 2.0, -0.2, 0.3])
    qdd = np.zeros(6)
    tau_link = np.asarray(rnea(robot, q, qd, qdd))
    base = np.asarray(motor_torque(robot, q, qd, qdd))
    directional = np.asarray(motor_torque(robot, q, qd, qdd, DriveOptions(directional_efficiency=True)))
    driving = tau_link * qd >= 0
    np.testing.assert_allclose(directional[driving], base[driving], rtol=1e-13)
    np.testing.assert_allclose((directional - base)[~driving],
                               (tau_link * 0.75 / 100 - tau_link / 75)[~driving], rtol=1e-12)


def test_positive_part_gradients_finite_at_zero_power():
    g = jax.grad(lambda x: positive_part(x, 1.0))(0.0)
    assert np.isfinite(g) and g == pytest.approx(0.5)
    g = jax.grad(lambda x: positive_part(x))(0.0)
    assert np.isfinite(g)


@pytest.mark.slow  # ~25-47 s; the pipeline's gradients against central differences stay in the default suite (test_gradients)
def test_check_grads_energy_wrt_trajectory_and_params(rng):
    robot = ur5()
    t, q, qd, qdd = poly_trajectory(rng, n_samples=41)
    dt = float(t[1] - t[0])
    opts = EnergyOptions().smooth(temperature=1.0, sign_eps=1e-2)
    check_grads(jax.jit(lambda a, b, c: energy(robot, a, b, c, dt, opts)), (q, qd, qdd), order=1, modes=("fwd", "rev"))

    def e_of_robot(mass, com, motor_R, kt, eta):
        r = dataclasses.replace(robot, mass=mass, com=com, motor_R=motor_R, motor_kt=kt, reducer_eta=eta)
        return energy(r, q, qd, qdd, dt, opts)

    check_grads(jax.jit(e_of_robot), (robot.mass, robot.com, robot.motor_R, robot.motor_kt, robot.reducer_eta),
                order=1, modes=("fwd", "rev"))


def test_gradients_finite_at_rest():
    robot = ur5()
    q = np.zeros((11, 6))
    z = np.zeros((11, 6))
    opts = EnergyOptions().smooth()
    # Arrays as arguments, not closure constants: XLA constant-folds closures very slowly.
    grads = jax.jit(jax.grad(lambda r, a, b, c: energy(r, a, b, c, 1e-3, opts), argnums=(1, 2, 3)))(robot, q, z, z)
    assert all(np.all(np.isfinite(g)) for g in grads)

    # The exact model at rest, w.r.t. the parameters the sign and the drive act on. (All robot
    # leaves at once compile for ~150 s on the 2-core CPU: docs/performance.md; 4 leaves: ~7 s.)
    def exact(p, r, a, b):
        r = dataclasses.replace(r, mass=p[0], motor_Tc=p[1], reducer_Tc=p[2], motor_fv=p[3])
        return energy(r, a, b, b, 1e-3)

    p = (robot.mass, robot.motor_Tc, robot.reducer_Tc, robot.motor_fv)
    g = jax.jit(jax.grad(exact))(p, robot, q, z)
    assert all(np.all(np.isfinite(leaf)) for leaf in g)
    # at rest the Coulomb and viscous terms draw no power (the dead band and qd = 0): their
    # gradients vanish; the holding torque's copper loss depends on the masses
    np.testing.assert_allclose(np.asarray(g[3]), 0.0, atol=1e-12)
    assert np.abs(np.asarray(g[0])).max() > 0


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_vmap_equals_loop(rng, dtype):
    robot = ur5().astype(dtype)
    states = rng.normal(size=(20, 3, 6)).astype(dtype)
    f = jax.jit(jax.vmap(lambda s: motor_state_at(robot, s[0], s[1], s[2]).power))
    batched = np.asarray(f(states))
    single = jax.jit(lambda a, b, c: motor_state_at(robot, a, b, c).power)
    looped = np.stack([np.asarray(single(*s)) for s in states])
    assert batched.dtype == dtype
    tol = 1e-4 if dtype == np.float32 else 1e-11
    np.testing.assert_allclose(batched, looped, rtol=tol, atol=tol)


def test_exact_sign_dead_band():
    """|qd| <= rest_speed is rest (no Coulomb torque); above it the full Coulomb torque."""
    robot = ur5()
    tau_link = np.array([3.0, -40.0, 12.0, -1.5, 0.7, 0.0])
    qdd = np.zeros(6)
    tc = np.asarray(robot.motor_Tc) + np.asarray(robot.reducer_Tc)
    fv_n = np.asarray(robot.motor_fv) * np.asarray(robot.gear_ratio)

    def drive_terms(qd, options=DriveOptions()):  # tau_m less the link and viscous parts
        tau_m = np.asarray(motor_torque_from_link(robot, tau_link, qd, qdd, options))
        return tau_m - np.asarray(motor_torque_from_link(robot, tau_link, 0 * qd, qdd, options)) - fv_n * qd

    # rounding noise on a still joint (1e-16 rad/s: tc1 joint 6; up to 1e-5 in float32) is rest
    noise = np.array([1e-16, -1e-16, 5e-5, -5e-5, 0.0, 1e-9])
    np.testing.assert_allclose(drive_terms(noise), 0.0, atol=1e-15)
    # just above the band: the full Coulomb torque with the speed's sign
    moving = np.array([2e-4, -2e-4, 2e-4, -2e-4, 2e-4, -2e-4])
    np.testing.assert_allclose(drive_terms(moving), np.sign(moving) * tc, rtol=1e-12)
    # rest_speed = 0: the bare sign, which noise switches on
    bare = drive_terms(noise, DriveOptions(rest_speed=0.0))
    np.testing.assert_allclose(bare, np.sign(noise) * tc, rtol=1e-12)
    assert abs(bare[0]) > 0.01


@pytest.mark.parametrize("kwargs", [dict(rest_speed=-1e-4), dict(rest_speed=float("nan")),
                                    dict(rest_speed=float("inf")), dict(sign_eps=0.0), dict(sign_eps=-1.0)])
def test_drive_options_reject_bad_values(kwargs):
    name = next(iter(kwargs))
    with pytest.raises(ValueError, match=name):
        DriveOptions(**kwargs)
