"""The one record of a motion: :class:`Figures`, a pytree of its figures of merit.

Every path that evaluates or optimises a motion (``evaluate``, the batch engine, the
optimiser, the sweeps, the studies) returns this record; :func:`jaxenergy.results.figures_to_json` and
:func:`jaxenergy.results.figures_from_json` are its one JSON mapping.
"""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import jax
import jax.numpy as jnp
import numpy as np

from jaxenergy import limits as lim


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Figures:
    """Figures of one motion, or of a batch (every leaf with the same leading axes ``...``).

    Arrays are leaves (JAX inside ``jit``/``vmap``, NumPy outside). ``physical`` needs the
    whole time series: a record made without the limit report by the fused one-pass reduction
    (``evaluate`` without ``limits=True``) states True, unchecked.
    """

    energy: jax.Array                  # (...) energy drawn, exact model (Eq. 6) [J]
    # (...) energy drawn, smoothed model (softplus power, tanh Coulomb sign; the optimiser's
    # stage 2) [J]; NaN where not computed
    energy_smooth: jax.Array
    manipulability_index: jax.Array    # (...) time integral of m(q) = |det J| [m^3 s] (Tables 5-8)
    inverse_manipulability: jax.Array  # (...) time integral of 1/m(q) [s / m^3] (Eq. 10)
    min_manipulability: jax.Array      # (...) smallest m(q) along the path [m^3]
    peak_joint_speed: jax.Array        # (...) max |qd| over joints and time [rad/s]
    peak_motor_torque: jax.Array       # (...) max |tau_m| over motors and time [Nm, motor side]
    rms_motor_torque: jax.Array        # (..., n) RMS motor torque of each joint [Nm, motor side]
    valid: jax.Array     # (...) bool, every sample has an IK solution (JSON ``reachable``)
    finite: jax.Array    # (...) bool, energy, torques and manipulability finite at every sample
    physical: jax.Array  # (...) bool, a physical motion, not singular (limits.physical_ok)
    # (...) int32 bitmask of :mod:`jaxenergy.limits` (``UNREACHABLE``, ``NONFINITE_*``,
    # ``NONPHYSICAL``, one bit per violated limit); 0 = feasible; text: limits.describe_reasons
    reason: jax.Array
    # (...) bool, ``reason == 0``: reachable, finite, physical and (with ``limits``) within
    # every rated limit
    feasible: jax.Array
    # with leading axes ``...``, or None (computed without the limit report: the reason then
    # carries no limit bit)
    limits: lim.LimitSummary | None = None
    q0: jax.Array | None = None        # (..., n) joint angles at t = 0 [rad] (not kept by batch)
    # (..., 3) the closed-form IK's sign triple, or (..., n) the numerical IK's start
    # configuration (jaxenergy.api.time_series), or None
    ik_start: jax.Array | None = None

    @property
    def admissible(self):
        """(...) bool: the energy of a motion (reachable, finite, physical), the rated limits
        aside: what the optimiser ranks."""
        return (self.reason & ~lim.LIMIT_VIOLATION) == 0

    def take(self, index) -> "Figures":
        """Item ``index`` (an int, slice or index array) of every leaf's leading axis."""
        return jax.tree_util.tree_map(lambda x: x[index], self)

    def numpy(self) -> "Figures":
        """The same record with NumPy leaves (``jax.device_get``)."""
        return jax.tree_util.tree_map(np.asarray, jax.device_get(self))

    def replace(self, **changes) -> "Figures":
        """A copy with ``changes`` (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)


SCALARS = ("energy", "energy_smooth", "manipulability_index", "inverse_manipulability", "min_manipulability",
           "peak_joint_speed", "peak_motor_torque", "valid", "finite", "physical", "reason", "feasible")
"""The fields of :class:`Figures` with one value per motion (no joint axis, not the limits)."""


def reason_of(valid, energy, finite, physical, summary: lim.LimitSummary | None = None, xp=jnp):
    """The reason bitmask (int32, any leading shape) of figures: :func:`jaxenergy.limits.reason_codes`
    plus ``NONPHYSICAL`` where ``physical`` is False (also without a limit summary)."""
    code = lim.reason_codes(SimpleNamespace(valid=valid, energy=energy, finite=finite), None, summary, xp=xp)
    return code | xp.where(xp.asarray(physical), 0, lim.NONPHYSICAL).astype(xp.int32)


def figures(*, energy, manipulability_index, inverse_manipulability, min_manipulability, peak_joint_speed,
            peak_motor_torque, valid, finite, physical, energy_smooth=None, rms_motor_torque=None,
            limits: lim.LimitSummary | None = None, q0=None, ik_start=None, xp=jnp) -> Figures:
    """A :class:`Figures` record with its ``reason`` and ``feasible`` derived from the figures.

    ``energy_smooth`` defaults to NaN; ``rms_motor_torque`` to the RMS of ``limits`` (its
    ``torque_rms.per_joint``), else an empty joint axis. ``xp``: ``jax.numpy`` (traced) or
    ``numpy`` (NumPy leaves).
    """
    energy = xp.asarray(energy)
    if energy_smooth is None:
        energy_smooth = xp.full(energy.shape, np.nan, dtype=energy.dtype)
    if rms_motor_torque is None:
        rms_motor_torque = (limits.torque_rms.per_joint if limits is not None
                            else xp.zeros(energy.shape + (0,), dtype=energy.dtype))
    reason = reason_of(valid, energy, finite, physical, limits, xp)
    return Figures(energy=energy, energy_smooth=xp.asarray(energy_smooth),
                   manipulability_index=xp.asarray(manipulability_index),
                   inverse_manipulability=xp.asarray(inverse_manipulability),
                   min_manipulability=xp.asarray(min_manipulability), peak_joint_speed=xp.asarray(peak_joint_speed),
                   peak_motor_torque=xp.asarray(peak_motor_torque), rms_motor_torque=xp.asarray(rms_motor_torque),
                   valid=xp.asarray(valid), finite=xp.asarray(finite), physical=xp.asarray(physical),
                   reason=reason, feasible=reason == 0, limits=limits, q0=q0, ik_start=ik_start)


def concatenate(records) -> Figures:
    """Records with one leading axis each, joined along it (NumPy)."""
    return jax.tree_util.tree_map(lambda *xs: np.concatenate([np.asarray(x) for x in xs]), *records)


__all__ = ["Figures", "SCALARS", "figures", "reason_of", "concatenate"]
