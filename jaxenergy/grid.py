"""The time grid of a task and its quadrature (the trapezoidal rule of Eq. 6).

Every integral over a task (energy, manipulability index, RMS torque) is the trapezoidal rule
on the task's uniform grid of ``task.samples`` points, both ends included (docs/model.md,
"Integration"): weight ``h`` inside and ``h / 2`` at both ends, ``h = task.step``. The
optimiser splits a grid into fixed-size blocks (:func:`blocks`) or uses a coarse screening grid
(:func:`uniform`); both carry the same rule as explicit weights.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np


def time_grid(task, dtype=None):
    """(N,) sample times from 0 to the duration, both included (``task.duration`` may be traced)."""
    return jnp.linspace(0.0, task.duration, task.samples, dtype=dtype)


def is_end(n: int, xp=jnp):
    """(n,) bool: the first and the last sample (the points of weight 1/2)."""
    i = xp.arange(n)
    return (i == 0) | (i == n - 1)


def trapezoid_weights(n: int, dtype=None, xp=jnp):
    """(n,) weights of the trapezoidal rule in units of the step: 1/2 at both ends, 1 inside."""
    return xp.where(is_end(n, xp), 0.5, 1.0).astype(dtype or xp.float64)


def trapezoid(values, h):
    """Trapezoidal rule on a uniform grid of step ``h``, both ends included: (N,) -> ().

    The end weights are applied by a select, not a product: XLA would turn ``sum(w * x)``
    into a dot product, which it does not fuse with the pipeline that produces ``x``
    (docs/performance.md).
    """
    return h * jnp.sum(jnp.where(is_end(values.shape[0]), 0.5 * values, values))


def uniform(duration: float, samples: int):
    """NumPy times (samples,) over [0, duration] and their trapezoid weights [s]."""
    t = np.linspace(0.0, duration, samples)
    return t, (duration / (samples - 1)) * trapezoid_weights(samples, xp=np)


def blocks(task, block: int):
    """The task's grid in blocks: times (nb, block) [s] and trapezoid weights (nb, block) [s].

    Blocks past the end repeat the final time with weight 0; the weights sum to the rule of
    :func:`trapezoid` (h, and h / 2 at both ends).
    """
    n = task.samples
    t, w = uniform(float(task.duration), n)
    nb = -(-n // block)
    tt = np.full(nb * block, float(task.duration))
    ww = np.zeros(nb * block)
    tt[:n], ww[:n] = t, w
    return tt.reshape(nb, block), ww.reshape(nb, block)
