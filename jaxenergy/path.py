"""Tool paths: straight line with the trapezoidal speed law (Section 4)."""

from __future__ import annotations

import jax.numpy as jnp


def trapezoidal_law(t, duration, ramp):
    """Normalised arc length s(t) in [0, 1] of a symmetric trapezoidal speed law.

    Constant acceleration for ``ramp`` seconds, constant speed, constant deceleration for
    ``ramp`` seconds; rest to rest. Derivatives are exact under ``jax.jvp`` (piecewise
    polynomial). ``t`` outside [0, duration] is clamped.

    The acceleration jumps at the two switch instants; there the cruise phase (zero
    acceleration) is used: the cruise phase is the closed interval [ramp, T - ramp],
    widened by a few rounding units so that float32 and float64 grids pick the same
    phase at a grid point that falls on a switch (docs/model.md).

    Args:
      t: () time [s]; duration: T [s]; ramp: acceleration time [s], 0 < ramp <= T/2.
    """
    # Clamp with where, not clip: clip's derivative at exactly t = 0 and t = T is 1/2
    # (a tie of max/min), which would quarter qdd at the first and last sample.
    t = jnp.where(t < 0.0, 0.0, jnp.where(t > duration, duration, t))
    tol = 16 * jnp.finfo(jnp.result_type(t)).eps * duration  # rounding of a grid time
    v = 1.0 / (duration - ramp)  # cruise speed of s [1/s]
    acc = v / ramp
    s_up = 0.5 * acc * t**2
    s_mid = v * (t - 0.5 * ramp)
    s_down = 1.0 - 0.5 * acc * (duration - t) ** 2
    return jnp.where(t < ramp - tol, s_up, jnp.where(t <= duration - ramp + tol, s_mid, s_down))


def line_point(start, end, s):
    """Point ``start + s (end - start)`` of a segment as a 3-tuple, for a path parameter ``s``.

    ``s`` may be a scalar, an array or a Taylor jet (:class:`jaxenergy._algebra.J2`); start and
    end are 3-sequences [m].
    """
    return tuple(start[i] + s * (end[i] - start[i]) for i in range(3))


def straight_line(t, start, end, duration, ramp):
    """Point (3,) on the straight line from ``start`` to ``end`` [m] at time t [s]."""
    return jnp.stack(line_point(start, end, trapezoidal_law(t, duration, ramp)))
