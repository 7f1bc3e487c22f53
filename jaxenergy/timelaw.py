"""Co-designed time laws: a smooth monotone speed law along the task's straight path.

The progress ``s(t)`` (normalised arc length, the same path in the same total time T) is a
clamped uniform cubic B-spline of t / T with control points ``[0, 0, c_1, ..., c_K, 1]``,
``c_j`` the normalised cumulative sums of ``softplus(raw)``: monotone, rest to rest, ``s(0) = 0``,
``s(T) = 1`` exactly, C2. K = n_ctrl - 3 raw parameters, boxed by ``|raw| <= RAW_BOUND``; the
pipeline takes its exact jets along t (:func:`jaxenergy.trajectory.tool_pose_jet`). The choice:
docs/model.md, "Time-law co-design". One law per call; vmap at the call site.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxenergy.errors import JaxEnergyError
from jaxenergy.path import trapezoidal_law
from jaxenergy.profiles import BSPLINE_DEGREE, bspline_basis, bspline_knots

CTRL_MIN, CTRL_MAX = 5, 32
DEFAULT_CTRL = 12
RAW_BOUND = 6.0
"""Box of the raw parameters (projected descent): increments within a ratio of ~400 of each other."""


def check_n_ctrl(n_ctrl) -> int:
    """``n_ctrl`` as an int, or :class:`JaxEnergyError` naming it."""
    if isinstance(n_ctrl, bool) or not isinstance(n_ctrl, (int, np.integer)) or not CTRL_MIN <= n_ctrl <= CTRL_MAX:
        raise JaxEnergyError(f"time-law control points n_ctrl = {n_ctrl!r}: expected an integer in "
                             f"[{CTRL_MIN}, {CTRL_MAX}]")
    return int(n_ctrl)


def n_law_params(n_ctrl: int = DEFAULT_CTRL) -> int:
    """Number of raw parameters of a law with ``n_ctrl`` control points (n_ctrl - 3)."""
    return check_n_ctrl(n_ctrl) - 3


def n_ctrl_of(raw) -> int:
    """Control points of the law whose raw parameter vector is ``raw`` (its length + 3)."""
    return int(np.shape(raw)[-1]) + 3


def control_points(raw):
    """Control points (K + 3,) of the progress spline from its raw parameters (K,)."""
    d = jax.nn.softplus(raw)
    c = jnp.cumsum(d) / jnp.sum(d)
    c = c.at[-1].set(1.0)  # exactly 1 (the last partial sum is 1 to rounding)
    zero = jnp.zeros((2,), c.dtype)
    return jnp.concatenate([zero, c, jnp.ones((1,), c.dtype)])


def progress_fn(duration, raw):
    """The progress function ``law_fn(t) -> s`` in [0, 1] of raw parameters (K,), K >= 2.

    ``t`` outside [0, duration] is clamped (with ``where``, as the trapezoid: the derivative
    at exactly 0 and T is the one-sided one, 0).
    """
    raw = jnp.asarray(raw)
    if raw.ndim != 1:
        raise JaxEnergyError(f"time-law parameters of shape {tuple(raw.shape)}: expected a vector (K,)")
    n_ctrl = n_ctrl_of(raw)
    check_n_ctrl(n_ctrl)
    knots = bspline_knots(n_ctrl)

    def law(t):
        T = jnp.asarray(duration, jnp.result_type(t))
        x = jnp.where(t < 0.0, 0.0, jnp.where(t > T, T, t)) / T
        return jnp.dot(bspline_basis(knots, BSPLINE_DEGREE, x), control_points(raw).astype(x.dtype))

    return law


def trapezoid_fn(task):
    """The task's own trapezoidal law as a progress function (the default ``law_fn=None``)."""
    return lambda t: trapezoidal_law(t, jnp.asarray(task.duration, jnp.result_type(t)),
                                     jnp.asarray(task.ramp, jnp.result_type(t)))


def trapezoid_params(task, n_ctrl: int = DEFAULT_CTRL) -> np.ndarray:
    """Raw parameters (K,) of a law close to the task's trapezoid (the warm start).

    Control points at the trapezoid's values at the Greville abscissae (Schoenberg's
    variation-diminishing approximation: monotone since the trapezoid is), the increments
    inverted through the softplus and clipped to the box.
    """
    n_ctrl = check_n_ctrl(n_ctrl)
    u = bspline_knots(n_ctrl)
    grev = np.array([u[i + 1:i + 1 + BSPLINE_DEGREE].mean() for i in range(n_ctrl)])
    s = np.asarray(jax.vmap(trapezoid_fn(task))(jnp.asarray(grev * float(task.duration))))
    c = np.concatenate([[0.0], s[2:n_ctrl - 2], [1.0]])  # P_1 = 0 ... P_{n-2} = 1
    d = np.maximum(np.diff(c), 1e-6)
    d = d / d.mean()
    raw = np.log(np.expm1(d))  # softplus^-1
    return np.clip(raw, -RAW_BOUND, RAW_BOUND)


__all__ = ["progress_fn", "trapezoid_fn", "trapezoid_params", "control_points", "n_law_params", "n_ctrl_of",
           "check_n_ctrl", "RAW_BOUND", "DEFAULT_CTRL"]
