"""High-level entry points: compiled, cached evaluation of tasks and profiles.

This is where jaxenergy jit-compiles (the core modules never do). The task is a traced
argument (a pytree, :class:`jaxenergy.task.Task`): each function compiles once per profile
kind, options, dtype and task *shape* (free angles, sample count), so tasks of one shape
share a compilation. Every function takes one task; for a batch of tasks, vmap the core
functions (:func:`jaxenergy.metrics.evaluate`) over :func:`jaxenergy.task.stack_tasks`.
"""

from __future__ import annotations

import functools
import inspect

import jax
import jax.numpy as jnp
import numpy as np

from jaxenergy.electrical import EnergyOptions
from jaxenergy.errors import JaxEnergyError
from jaxenergy.metrics import Metrics, evaluate, metrics_from_series
from jaxenergy.limits import SINGULARITY_THRESHOLD, limit_summary
from jaxenergy.pipeline import series
from jaxenergy.profiles import orientation
from jaxenergy.robot import Robot, ur5
from jaxenergy.task import Task
from jaxenergy.taskfile import check_profile_params


def _dtype(robot: Robot):
    return jnp.result_type(robot.mass)


def _compiled(fn):
    """``jax.jit(fn)`` with ``kind`` and ``options`` static, every argument bound by name with
    its default filled in: a call that omits ``options`` and one that passes the default share
    one compilation (``jax.jit`` alone keys them apart)."""
    jitted = jax.jit(fn, static_argnames=("kind", "options"))
    signature = inspect.signature(fn)

    @functools.wraps(fn)
    def call(*args, **kwargs):
        bound = signature.bind(*args, **kwargs)
        bound.apply_defaults()
        return jitted(**bound.arguments)

    call.jitted = jitted
    return call


@_compiled
def evaluate_params(robot: Robot, params, task: Task, kind: str, options: EnergyOptions = EnergyOptions()) -> Metrics:
    """Compiled :func:`jaxenergy.metrics.evaluate` of a profile's parameters (one candidate)."""
    return evaluate(robot, task, orientation(task, kind, params), options, dtype=_dtype(robot))


@_compiled
def evaluate_batch(robot: Robot, params, task: Task, kind: str, options: EnergyOptions = EnergyOptions()) -> Metrics:
    """:func:`evaluate_params` vmapped over a (K, P) batch of parameter vectors."""
    return jax.vmap(lambda p: evaluate(robot, task, orientation(task, kind, p), options, dtype=_dtype(robot)))(params)


@_compiled
def time_series(robot: Robot, params, task: Task, kind: str, options: EnergyOptions = EnergyOptions()):
    """Time grid (N,), IK branch (3,) and every pipeline quantity over time, stacked
    (:class:`jaxenergy.pipeline.Sample` with (N, n) joint fields; for plots and checks)."""
    return series(robot, task, orientation(task, kind, params), options, dtype=_dtype(robot))


def check_params(task: Task, kind: str, params) -> np.ndarray:
    """A profile's parameter vector validated in Python (:func:`jaxenergy.taskfile.check_profile_params`:
    name, count, finite values; bounds not enforced), as a float array."""
    return np.asarray(check_profile_params(task, kind, np.asarray(params, dtype=object).reshape(-1).tolist()
                                           if np.ndim(params) else params, check_bounds=False), dtype=float)


def evaluate_profile(task: Task, kind: str = "none", params=(), robot: Robot | None = None,
                     options: EnergyOptions = EnergyOptions()) -> Metrics:
    """Evaluate one profile on a task (validated, compiled, cached). Python floats in, Metrics out."""
    robot = ur5() if robot is None else robot
    return evaluate_params(robot, jnp.asarray(check_params(task, kind, params)), task, kind, options)


def _with_limits(robot, params, task, kind, options, threshold):
    t, branch, s = series(robot, task, orientation(task, kind, params), options, dtype=_dtype(robot))
    return metrics_from_series(task, branch, s), limit_summary(robot, t, s, threshold, task=task)


@_compiled
def evaluate_with_limits(robot: Robot, params, task: Task, kind: str, options: EnergyOptions = EnergyOptions(),
                         threshold=SINGULARITY_THRESHOLD):
    """:func:`evaluate_params` plus the feasibility report (:func:`jaxenergy.limits.limit_summary`).

    Returns:
      (Metrics, LimitSummary) of one candidate; ``threshold`` (manipulability [m^3]) is traced.
    """
    return _with_limits(robot, params, task, kind, options, threshold)


@_compiled
def evaluate_batch_with_limits(robot: Robot, params, task: Task, kind: str, options: EnergyOptions = EnergyOptions(),
                               threshold=SINGULARITY_THRESHOLD):
    """:func:`evaluate_with_limits` vmapped over a (K, P) batch of parameter vectors."""
    return jax.vmap(lambda p: _with_limits(robot, p, task, kind, options, threshold))(params)


def evaluate_profile_with_limits(task: Task, kind: str = "none", params=(), robot: Robot | None = None,
                                 options: EnergyOptions = EnergyOptions(), threshold: float = SINGULARITY_THRESHOLD):
    """:func:`evaluate_profile` plus the feasibility report: ``(Metrics, LimitSummary)``."""
    robot = ur5() if robot is None else robot
    arr = check_params(task, kind, params)
    if not (np.isfinite(threshold) and threshold >= 0):
        raise JaxEnergyError(f"singularity threshold {threshold!r}: expected a non-negative manipulability [m^3]")
    return evaluate_with_limits(robot, jnp.asarray(arr), task, kind, options, jnp.asarray(float(threshold)))
