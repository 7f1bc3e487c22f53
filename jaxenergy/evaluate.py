"""The per-candidate pipeline: orientation profile -> tool pose -> IK -> q, qd, qdd ->
RNEA -> drive -> electrical power -> energy, plus the kinematic figures of merit.

One candidate per call; batch candidates with ``jax.vmap`` at the call site.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jax import lax

from jaxenergy.dynamics import rnea_cs
from jaxenergy.electrical import EnergyOptions, drawn_power_tuple, power_from_link_tuple, trapezoid
from jaxenergy.kinematics import det_jacobian_ur_cs
from jaxenergy.robot import Robot
from jaxenergy.task import Task
from jaxenergy.trajectory import OrientationFn, joint_state_cs, joint_state_tuple, select_branch, time_grid


class Metrics(NamedTuple):
    """Figures of one candidate motion (scalars unless noted).

    Attributes:
      energy: energy drawn [J] (exact, or smoothed when ``options.temperature`` is set).
      manipulability_index: time integral of m(q) [s] (the index of Tables 5-8).
      inverse_manipulability: time integral of 1/m(q) [s] (the objective of Eq. 10).
      min_manipulability: smallest m(q) along the path.
      peak_joint_speed: max |qd| over joints and time [rad/s].
      peak_motor_torque: max |tau_m| over motors and time [Nm].
      valid: every sample has an IK solution on the chosen branch.
      finite: energy, torques and manipulability are all finite.
      q0: (n,) joint angles at t = 0 [rad].
      branch: (3,) IK sign triple used.
    """

    energy: jax.Array
    manipulability_index: jax.Array
    inverse_manipulability: jax.Array
    min_manipulability: jax.Array
    peak_joint_speed: jax.Array
    peak_motor_torque: jax.Array
    valid: jax.Array
    finite: jax.Array
    q0: jax.Array
    branch: jax.Array


class Sample(NamedTuple):
    """Every quantity of the pipeline at one instant ((n,) arrays unless noted)."""

    q: jax.Array
    qd: jax.Array
    qdd: jax.Array
    tau_m: jax.Array       # motor torque [Nm]
    current: jax.Array     # [A]
    voltage: jax.Array     # [V]
    power: jax.Array       # per-motor electrical power [W]
    drawn: jax.Array       # () power drawn from the supply [W] (Eq. 5 with the options' mode)
    manipulability: jax.Array  # ()
    valid: jax.Array       # () bool


# Below this manipulability 1/m is capped (keeps Eq. 10 finite at exact singularities).
MIN_MANIPULABILITY = 1e-9


def sample(robot: Robot, task: Task, rpy_fn: OrientationFn, branch, t,
           options: EnergyOptions = EnergyOptions()) -> Sample:
    """The full pipeline at one time instant on a fixed IK branch.

    The manipulability is the UR closed form (:func:`jaxenergy.kinematics.manipulability_ur`):
    the pipeline rests on the UR inverse kinematics, so it assumes the UR geometry anyway.
    """
    q, qd, qdd, cs, valid = joint_state_cs(robot, task, rpy_fn, branch, t)
    power, tau_m, i_m, v_m = power_from_link_tuple(robot, rnea_cs(robot, cs, qd, qdd), qd, qdd, options)
    st = jnp.stack
    return Sample(st(q), st(qd), st(qdd), st(tau_m), st(i_m), st(v_m), st(power),
                  drawn_power_tuple(power, options), jnp.abs(det_jacobian_ur_cs(robot, cs)), valid)


def _max_abs(xs):
    out = jnp.abs(xs[0])
    for x in xs[1:]:
        out = jnp.maximum(out, jnp.abs(x))
    return out


def _streams(robot: Robot, task: Task, rpy_fn: OrientationFn, branch, t, options: EnergyOptions):
    """The per-instant scalars the metrics need (drawn power, m, 1/m, peaks, validity)."""
    _, qd, qdd, cs, valid = joint_state_cs(robot, task, rpy_fn, branch, t)
    power, tau_m, _, _ = power_from_link_tuple(robot, rnea_cs(robot, cs, qd, qdd), qd, qdd, options)
    m = jnp.abs(det_jacobian_ur_cs(robot, cs))
    inv_m = 1.0 / jnp.maximum(m, MIN_MANIPULABILITY)
    return (drawn_power_tuple(power, options), m, inv_m, _max_abs(qd), _max_abs(tau_m),
            valid.astype(m.dtype))


def _trapezoid_weights(n: int, dtype):
    """(n,) weights of the trapezoidal rule in units of the step: 1/2 at both ends, 1 inside."""
    i = jnp.arange(n)
    return jnp.where((i == 0) | (i == n - 1), 0.5, 1.0).astype(dtype)


def _reduce_primal(drawn, m, inv_m, qd_peak, tau_peak, valid):
    # One variadic reduce: XLA fuses the whole per-sample pipeline into its single loop
    # (separate reductions would each recompute it; docs/performance.md).
    w = _trapezoid_weights(drawn.shape[0], drawn.dtype)
    inf = jnp.asarray(jnp.inf, drawn.dtype)
    zero = jnp.zeros((), drawn.dtype)

    def combine(a, b):
        return (a[0] + b[0], a[1] + b[1], a[2] + b[2], lax.min(a[3], b[3]),
                lax.max(a[4], b[4]), lax.max(a[5], b[5]), lax.min(a[6], b[6]))

    return lax.reduce((w * drawn, w * m, w * inv_m, m, qd_peak, tau_peak, valid),
                      (zero, zero, zero, inf, -inf, -inf, inf), combine, (0,))


def _chooser_tangent(x, ans, dx):
    # JAX's rule for max/min: the tangent averaged over the locations of the extremum.
    loc = (x == ans).astype(x.dtype)
    return jnp.sum(loc * dx) / jnp.sum(loc)


@jax.custom_jvp
def _reduce_streams(drawn, m, inv_m, qd_peak, tau_peak, valid):
    """Trapezoid sums (in steps), min m, peaks and all-valid of (N,) streams, in one pass."""
    return _reduce_primal(drawn, m, inv_m, qd_peak, tau_peak, valid)


@_reduce_streams.defjvp
def _reduce_streams_jvp(primals, tangents):
    drawn, m, inv_m, qd_peak, tau_peak, valid = primals
    d_drawn, d_m, d_inv, d_qd, d_tau, _ = tangents
    out = _reduce_primal(*primals)
    w = _trapezoid_weights(drawn.shape[0], drawn.dtype)
    d_out = (jnp.sum(w * d_drawn), jnp.sum(w * d_m), jnp.sum(w * d_inv),
             _chooser_tangent(m, out[3], d_m), _chooser_tangent(qd_peak, out[4], d_qd),
             _chooser_tangent(tau_peak, out[5], d_tau), jnp.zeros_like(out[6]))
    return out, d_out


def samples(robot: Robot, task: Task, rpy_fn: OrientationFn,
            options: EnergyOptions = EnergyOptions(), dtype=None):
    """Time grid (N,) and the :class:`Sample` time series (leading axis N) of a candidate.

    ``q`` is continuous along time: each sample's IK angle lies within pi of the task's
    reference configuration, and ``jnp.unwrap`` along time removes the 2 pi steps of a joint
    that travels further than that (a step between samples is ~1e-2 rad, far below pi).
    ``q[0]`` is the start configuration near the reference.
    """
    t = time_grid(task, dtype)
    branch = select_branch(robot, task, rpy_fn, t[0])
    series = jax.vmap(lambda s: sample(robot, task, rpy_fn, branch, s, options))(t)
    return t, branch, series._replace(q=jnp.unwrap(series.q, axis=0))


def _nan_where(bad, x):
    """``x``, NaN where ``bad``.

    XLA:CPU's max/min reductions skip NaN (an all-NaN series reduces to -inf/inf, measured
    with jax 0.10.2), so the peaks of a NaN series are poisoned from its energy sum, which
    does propagate NaN: a NaN candidate never reports a finite peak.
    """
    return jnp.where(bad, jnp.asarray(jnp.nan, x.dtype), x)


def metrics_from_samples(task: Task, branch, s: Sample) -> Metrics:
    """Reduce a sample time series to :class:`Metrics`."""
    h = task.step
    m = s.manipulability
    energy = trapezoid(s.drawn, h)
    inv_m = 1.0 / jnp.maximum(m, MIN_MANIPULABILITY)
    peak_torque = jnp.max(jnp.abs(s.tau_m))
    finite = jnp.isfinite(energy) & jnp.all(jnp.isfinite(s.tau_m)) & jnp.all(jnp.isfinite(m))
    bad = jnp.isnan(energy) | jnp.isnan(jnp.sum(s.qd))
    return Metrics(
        energy=energy,
        manipulability_index=trapezoid(m, h),
        inverse_manipulability=trapezoid(inv_m, h),
        min_manipulability=_nan_where(bad, jnp.min(m)),
        peak_joint_speed=_nan_where(bad, jnp.max(jnp.abs(s.qd))),
        peak_motor_torque=_nan_where(bad, peak_torque),
        valid=jnp.all(s.valid),
        finite=finite,
        q0=s.q[0],
        branch=branch,
    )


def evaluate(robot: Robot, task: Task, rpy_fn: OrientationFn,
             options: EnergyOptions = EnergyOptions(), dtype=None) -> Metrics:
    """Energy and figures of merit of one candidate orientation profile.

    Args:
      robot: parameters (a pytree: differentiate with respect to any field).
      task: the task (static).
      rpy_fn: orientation function ``t -> [roll, pitch, yaw]`` (see :mod:`jaxenergy.profiles`).
      options: energy model options (exact by default; ``options.smooth()`` for gradients).
      dtype: float dtype of the time grid (default: JAX's default float).
    """
    # Same figures as ``metrics_from_samples(task, *samples(...)[1:])`` (to rounding: the
    # trapezoid is a weighted sum here), computed in one fused pass over the samples.
    t = time_grid(task, dtype)
    branch = select_branch(robot, task, rpy_fn, t[0])
    streams = jax.vmap(lambda s: _streams(robot, task, rpy_fn, branch, s, options))(t)
    e, m_sum, inv_sum, m_min, qd_max, tau_max, valid = _reduce_streams(*streams)
    h = task.step
    energy, m_index = h * e, h * m_sum
    q0, _, _, _ = joint_state_tuple(robot, task, rpy_fn, branch, t[0])
    # all(isfinite) of the torques and m follows from their max / sum: inf propagates, and
    # NaN through the sums (the max/min reductions skip NaN: _nan_where).
    finite = jnp.isfinite(energy) & jnp.isfinite(tau_max) & jnp.isfinite(m_index)
    bad = jnp.isnan(energy) | jnp.isnan(m_index)
    return Metrics(
        energy=energy,
        manipulability_index=m_index,
        inverse_manipulability=h * inv_sum,
        min_manipulability=_nan_where(bad, m_min),
        peak_joint_speed=_nan_where(bad, qd_max),
        peak_motor_torque=_nan_where(bad, tau_max),
        valid=valid > 0.5,
        finite=finite,
        q0=jnp.stack(q0),
        branch=branch,
    )


def candidate_energy(robot: Robot, task: Task, rpy_fn: OrientationFn,
                     options: EnergyOptions = EnergyOptions(), dtype=None):
    """The energy drawn by one candidate [J] (``evaluate(...).energy``), alone.

    The cheapest path to the objective and its gradient: one scalar per instant, summed by
    the trapezoidal rule (a plain ``sum``, so forward and reverse mode are both cheap).
    """
    t = time_grid(task, dtype)
    branch = select_branch(robot, task, rpy_fn, t[0])

    def drawn(s):
        _, qd, qdd, cs, _ = joint_state_cs(robot, task, rpy_fn, branch, s)
        return drawn_power_tuple(power_from_link_tuple(robot, rnea_cs(robot, cs, qd, qdd), qd, qdd, options)[0],
                                 options)

    # the end weights 1/2 by a select, not a product: XLA would turn sum(w * x) into a dot
    # product, which it does not fuse with the pipeline (docs/performance.md)
    x = jax.vmap(drawn)(t)
    i = jnp.arange(x.shape[0])
    return task.step * jnp.sum(jnp.where((i == 0) | (i == x.shape[0] - 1), 0.5 * x, x))
