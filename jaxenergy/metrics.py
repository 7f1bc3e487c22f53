"""Figures of merit of one candidate motion: energy (Eq. 6), manipulability index and the
objective of Eq. 10, peaks and validity, reduced from the per-sample pipeline
(:mod:`jaxenergy.pipeline`) into the one record of a motion (:class:`jaxenergy.record.Figures`).

One candidate per call; batch candidates with ``jax.vmap`` at the call site. ``Metrics``, the
former record, is a deprecated alias of ``Figures`` for one release (CHANGELOG.md).
"""

from __future__ import annotations

import warnings

import jax
import jax.numpy as jnp

from jax import lax

from jaxenergy.electrical import EnergyOptions
from jaxenergy.grid import time_grid, trapezoid, trapezoid_weights
from jaxenergy.limits import LimitSummary
from jaxenergy.pipeline import MIN_MANIPULABILITY, Sample, map_samples, sample
from jaxenergy.record import Figures, figures
from jaxenergy.robot import Robot
from jaxenergy.task import Task
from jaxenergy.trajectory import OrientationFn, ProgressFn, joint_state, select_branch


def _max_abs(xs):
    out = jnp.abs(xs[0])
    for x in xs[1:]:
        out = jnp.maximum(out, jnp.abs(x))
    return out


def _streams(s: Sample):
    """The per-instant scalars the metrics need (drawn power, m, 1/m, peaks, validity)."""
    m = s.manipulability
    inv_m = 1.0 / jnp.maximum(m, MIN_MANIPULABILITY)
    return (s.drawn, m, inv_m, _max_abs(s.qd), _max_abs(s.tau_m), s.valid.astype(m.dtype))


def _reduce_primal(drawn, m, inv_m, qd_peak, tau_peak, valid):
    # One variadic reduce: XLA fuses the whole per-sample pipeline into its single loop
    # (separate reductions would each recompute it; docs/performance.md).
    w = trapezoid_weights(drawn.shape[0], drawn.dtype)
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
    out = _reduce_streams(*primals)  # (not the primal reduce: higher derivatives use this rule again)
    w = trapezoid_weights(drawn.shape[0], drawn.dtype)
    d_out = (jnp.sum(w * d_drawn), jnp.sum(w * d_m), jnp.sum(w * d_inv),
             _chooser_tangent(m, out[3], d_m), _chooser_tangent(qd_peak, out[4], d_qd),
             _chooser_tangent(tau_peak, out[5], d_tau), jnp.zeros_like(out[6]))
    return out, d_out


def _nan_where(bad, x):
    """``x``, NaN where ``bad``.

    XLA:CPU's max/min reductions skip NaN (an all-NaN series reduces to -inf/inf, measured
    with jax 0.10.2), so the peaks of a NaN series are poisoned from its energy sum, which
    does propagate NaN: a NaN candidate never reports a finite peak.
    """
    return jnp.where(bad, jnp.asarray(jnp.nan, x.dtype), x)


def _metrics(task: Task, ik_start, streams, q0, summary: LimitSummary | None = None) -> Figures:
    e, m_sum, inv_sum, m_min, qd_max, tau_max, valid = _reduce_streams(*streams)
    h = task.step
    energy, m_index = h * e, h * m_sum
    # all(isfinite) of the torques and m follows from their max / sum: inf propagates, and
    # NaN through the sums (the max/min reductions skip NaN: _nan_where).
    finite = jnp.isfinite(energy) & jnp.isfinite(tau_max) & jnp.isfinite(m_index)
    bad = jnp.isnan(energy) | jnp.isnan(m_index)
    # the physical check needs the whole series: the limit report's, else unchecked (record.Figures)
    physical = jnp.asarray(True) if summary is None else summary.physical.ok
    return figures(energy=energy, manipulability_index=m_index, inverse_manipulability=h * inv_sum,
                   min_manipulability=_nan_where(bad, m_min), peak_joint_speed=_nan_where(bad, qd_max),
                   peak_motor_torque=_nan_where(bad, tau_max), valid=valid > 0.5, finite=finite, physical=physical,
                   limits=summary, q0=q0, ik_start=ik_start)


def metrics_from_series(task: Task, ik_start, s: Sample, summary: LimitSummary | None = None) -> Figures:
    """Reduce a stacked sample series (:func:`jaxenergy.pipeline.series`) to the record of the
    motion (:class:`jaxenergy.record.Figures`), with its limit report ``summary`` when given
    (:func:`jaxenergy.limits.limit_summary`: the physical check, the RMS torques)."""
    n = s.qd.shape[-1]
    return _metrics(task, ik_start, _streams(s._replace(qd=tuple(s.qd[:, i] for i in range(n)),
                                                        tau_m=tuple(s.tau_m[:, i] for i in range(n)))),
                    s.q[0], summary)


def evaluate(robot: Robot, task: Task, rpy_fn: OrientationFn,
             options: EnergyOptions = EnergyOptions(), dtype=None, law_fn: ProgressFn | None = None) -> Figures:
    """Energy and figures of merit of one candidate orientation profile (its record, without
    the limit report: ``physical`` unchecked, :class:`jaxenergy.record.Figures`).

    Args:
      robot: parameters (a pytree: differentiate with respect to any field).
      task: the task (a pytree: its geometry and timing may be traced).
      rpy_fn: orientation function ``t -> [roll, pitch, yaw]`` (see :mod:`jaxenergy.profiles`).
      options: energy model options (exact by default; ``options.smooth()`` for gradients).
      dtype: float dtype of the time grid (default: JAX's default float).
      law_fn: progress function ``t -> s`` along the path (None: the task's trapezoidal
        speed law; :mod:`jaxenergy.timelaw`).
    """
    # The pipeline's per-instant scalars, reduced in one fused pass over the samples.
    t = time_grid(task, dtype)
    branch = select_branch(robot, task, rpy_fn, t[0], law_fn)
    streams = map_samples(lambda a, ti: _streams(sample(a[0], a[1], rpy_fn, branch, ti, options, law_fn)),
                          (robot, task), t)
    q0 = jnp.stack(joint_state(robot, task, rpy_fn, branch, t[0], law_fn).q)
    return _metrics(task, branch, streams, q0)


def candidate_energy(robot: Robot, task: Task, rpy_fn: OrientationFn,
                     options: EnergyOptions = EnergyOptions(), dtype=None, law_fn: ProgressFn | None = None):
    """The energy drawn by one candidate [J] (``evaluate(...).energy``), alone.

    The cheapest path to the objective and its gradient: one scalar per instant, summed by
    the trapezoidal rule (a plain ``sum``, so forward and reverse mode are both cheap).
    ``law_fn``: as in :func:`evaluate`.
    """
    t = time_grid(task, dtype)
    branch = select_branch(robot, task, rpy_fn, t[0], law_fn)
    drawn = map_samples(lambda a, ti: sample(a[0], a[1], rpy_fn, branch, ti, options, law_fn).drawn,
                        (robot, task), t)
    return trapezoid(drawn, task.step)


def __getattr__(name: str):
    if name == "Metrics":  # deprecated, one release (CHANGELOG.md)
        warnings.warn("jaxenergy: Metrics is deprecated and will be removed in the next release; use "
                      "jaxenergy.record.Figures (what evaluate returns)", DeprecationWarning, stacklevel=2)
        return Figures
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
