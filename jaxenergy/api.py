"""The public entry points: one ``evaluate``, one ``time_series``, one ``optimize``.

Each takes ``(task, profile, params, *, robot, <options>)``; the robot defaults to the paper's UR5
(:func:`jaxenergy.robot.default_robot`). Inputs are validated in Python, then a compiled kernel
runs (this is where jaxenergy jit-compiles: the core modules never do); the task is a traced
argument, so tasks of one shape share a compilation. The old entry points stay one release as
deprecated aliases (CHANGELOG.md).
"""

from __future__ import annotations

import concurrent.futures
import functools
import importlib
import inspect
import warnings
from typing import TYPE_CHECKING, Callable

import jax
import jax.numpy as jnp
import numpy as np

from jaxenergy.electrical import EnergyOptions
from jaxenergy.errors import JaxEnergyError
from jaxenergy.limits import SINGULARITY_THRESHOLD, LimitOptions, limit_summary
from jaxenergy.limits import singularity_threshold as singularity_threshold_of
from jaxenergy.metrics import evaluate as _evaluate_core
from jaxenergy.metrics import metrics_from_series
from jaxenergy import programs
from jaxenergy.pipeline import series
from jaxenergy.profiles import orientation
from jaxenergy.record import Figures
from jaxenergy.robot import Robot, default_robot
from jaxenergy.task import Task
from jaxenergy.taskfile import check_profile_params

if TYPE_CHECKING:  # the optimiser's modules load with the first optimisation (evaluate needs none)
    from jaxenergy.optimizer import OptimizeResult, OptimizerOptions


def _dtype(robot: Robot):
    return jnp.result_type(robot.mass)


_STATIC = ("kind", "options")


def _compiled(fn):
    """``jax.jit(fn)`` with ``kind`` and ``options`` static, every argument bound by name with
    its default filled in: a call that omits ``options`` and one that passes the default share
    one compilation (``jax.jit`` alone keys them apart). Where the program cache is on
    (:func:`jaxenergy.programs.cache_dir`), the program comes from it: a later process skips
    the tracing and the compilation; ``.prepare(*args)`` reads a program the cache holds and
    starts loading its executable in the background (:func:`jaxenergy.programs.in_background`);
    the call of those shapes waits for it."""
    jitted = jax.jit(fn, static_argnames=_STATIC)
    signature = inspect.signature(fn)
    name = f"api.{fn.__name__}"
    kept: dict = {}

    def bind(args, kwargs):
        bound = signature.bind(*args, **kwargs)
        bound.apply_defaults()
        return bound.arguments

    def request(arguments, folder):
        static = tuple(arguments[k] for k in _STATIC)
        names = [k for k in arguments if k not in _STATIC]
        dynamic = tuple(arguments[k] for k in names)
        key = (folder, static, jax.tree_util.tree_structure(dynamic), programs.leaf_signature(dynamic))
        return key, static, names, dynamic

    def exported(static, names, dynamic, folder):
        def traced(*dyn):
            return fn(**dict(zip(names, dyn)), **dict(zip(_STATIC, static)))

        return programs.exported_program(name, traced, dynamic, folder, repr(static))[:2]

    @functools.wraps(fn)
    def call(*args, **kwargs):
        arguments = bind(args, kwargs)
        folder = programs.cache_dir()
        if folder is None:
            return jitted(**arguments)
        key, static, names, dynamic = request(arguments, folder)
        made = kept.get(key)
        if made is None:
            made = kept[key] = programs.executable(name, *exported(static, names, dynamic, folder), dynamic, folder)
        elif isinstance(made, concurrent.futures.Future):
            made = kept[key] = made.result()
        return made(*dynamic)

    def prepare(*args, **kwargs) -> None:
        folder = programs.cache_dir()
        if folder is None:
            return
        key, static, names, dynamic = request(bind(args, kwargs), folder)
        if key not in kept and programs.has_entry(name, dynamic, repr(static)):  # read here, loaded there
            kept[key] = programs.in_background(programs.executable, name, *exported(static, names, dynamic, folder),
                                               dynamic, folder)

    call.jitted = jitted
    call.prepare = prepare
    return call


def _one(robot, params, task, kind, options, threshold=None) -> Figures:
    """The record of one candidate (P,) or of each of (K, P) candidates, with the limit report
    unless ``threshold`` is None (the fused one-pass figures)."""
    if params.ndim == 2:
        return jax.vmap(lambda p: _one(robot, p, task, kind, options, threshold))(params)
    fn = orientation(task, kind, params)
    if threshold is None:
        return _evaluate_core(robot, task, fn, options, dtype=_dtype(robot))
    t, ik_start, s = series(robot, task, fn, options, dtype=_dtype(robot))
    return metrics_from_series(task, ik_start, s, limit_summary(robot, t, s, threshold, task=task))


@_compiled
def _evaluate(robot: Robot, params, task: Task, kind: str, options: EnergyOptions = EnergyOptions()) -> Figures:
    return _one(robot, params, task, kind, options)


@_compiled
def _with_limits(robot: Robot, params, task: Task, kind: str, options: EnergyOptions = EnergyOptions(),
                 threshold=SINGULARITY_THRESHOLD) -> Figures:
    return _one(robot, params, task, kind, options, threshold)


@_compiled
def _series(robot: Robot, params, task: Task, kind: str, options: EnergyOptions = EnergyOptions()):
    return series(robot, task, orientation(task, kind, params), options, dtype=_dtype(robot))


def check_params(task: Task, kind: str, params) -> np.ndarray:
    """A profile's parameters validated in Python (:func:`jaxenergy.taskfile.check_profile_params`:
    name, count, finite values; bounds not enforced), as a float array: (P,), or (K, P) for a
    batch of K candidates (each row checked)."""
    arr = np.asarray(params, dtype=object)
    if arr.ndim == 2:
        rows = [check_profile_params(task, kind, row.tolist(), check_bounds=False) for row in arr]
        return np.asarray(rows, dtype=float).reshape(len(rows), -1)
    values = arr.reshape(-1).tolist() if arr.ndim else params
    return np.asarray(check_profile_params(task, kind, values, check_bounds=False), dtype=float)


def _threshold(value) -> jax.Array:
    if not (np.isfinite(value) and value >= 0):
        raise JaxEnergyError(f"singularity threshold {value!r}: expected a non-negative manipulability [m^3]")
    return jax.device_put(float(value))  # as jnp.asarray, without compiling a conversion


def evaluate(task: Task, profile: str = "none", params=(), *, robot: Robot | None = None,
             energy: EnergyOptions = EnergyOptions(), limits: bool = False,
             singularity_threshold: float | None = None):
    """Energy and figures of merit of a profile on a task (validated, compiled, cached).

    Args:
      task: the task (:func:`jaxenergy.taskfile.load_task`, :func:`jaxenergy.taskfile.paper_tc1`).
      profile: a registered profile family; ``"none"`` keeps the nominal orientation.
      params: its parameters, (P,) for one candidate or (K, P) for K candidates (one vmapped kernel).
      robot: the arm (default: :func:`jaxenergy.robot.default_robot`, the paper's UR5).
      energy: the energy model (:class:`jaxenergy.electrical.EnergyOptions`).
      limits: also return the feasibility report (:func:`jaxenergy.limits.limit_summary`).
      singularity_threshold: the manipulability [m^3] under which ``limits`` flags a singularity
        (None: the arm's own, :func:`jaxenergy.limits.singularity_threshold`).

    Returns:
      The record of the motion, :class:`jaxenergy.record.Figures` (batched fields for (K, P)
      params; ``q0`` and ``ik_start`` its start), with its report in ``.limits`` (and the
      physical check, the RMS torques) when ``limits=True``.
    """
    kernel, args = _evaluation(task, profile, params, robot, energy, limits, singularity_threshold)
    return kernel(*args)


def _evaluation(task, profile, params, robot, energy, limits, singularity_threshold):
    """(kernel, arguments) of :func:`evaluate`: the inputs validated and on the device."""
    robot = default_robot(robot)
    arr = jax.device_put(check_params(task, profile, params))  # as jnp.asarray, no compile
    if limits:
        threshold = singularity_threshold_of(robot) if singularity_threshold is None else singularity_threshold
        return _with_limits, (robot, arr, task, profile, energy, _threshold(threshold))
    return _evaluate, (robot, arr, task, profile, energy)


def prepare_evaluate(task: Task, profile: str = "none", params=(), *, robot: Robot | None = None,
                     energy: EnergyOptions = EnergyOptions(), limits: bool = False,
                     singularity_threshold: float | None = None) -> None:
    """Start loading the program of :func:`evaluate` for these arguments (the same arguments)
    in a background thread, where the program cache holds it: the work before the call (a
    command's pre-flight) hides the load, and the call waits for what is left. Else a no-op."""
    kernel, args = _evaluation(task, profile, params, robot, energy, limits, singularity_threshold)
    kernel.prepare(*args)


def time_series(task: Task, profile: str = "none", params=(), *, robot: Robot | None = None,
                energy: EnergyOptions = EnergyOptions()):
    """Time grid (N,), IK start and every pipeline quantity over time of one candidate.

    Arguments as :func:`evaluate` (one candidate). Returns ``(t, ik_start, samples)``: the IK
    start is the UR branch's sign triple (3,) or the numerical IK's start configuration (n,);
    ``samples`` a :class:`jaxenergy.pipeline.Sample` with (N, n) joint fields (plots, checks).
    The former order ``time_series(robot, params, task, kind, options)`` still works, with a
    DeprecationWarning, for one release.
    """
    robot = default_robot(robot)
    return _series(robot, jnp.asarray(check_params(task, profile, params)), task, profile, energy)


def _former_order(new: Callable, former: Callable, old: str) -> Callable:
    """``new``, also answering a call in the former order (a Robot first) by ``former``, with a warning."""
    @functools.wraps(new)
    def call(*args, **kwargs):
        if (args and isinstance(args[0], Robot)) or "kind" in kwargs:
            _warn(old, f"{new.__name__}(task, profile, params, robot=...)")
            return former(*args, **kwargs)
        return new(*args, **kwargs)

    return call


time_series = _former_order(time_series, _series, "time_series(robot, params, task, kind, options)")


def optimize(task: Task, profile: str, params=None, *, objective: str = "energy", robot: Robot | None = None,
             energy: EnergyOptions = EnergyOptions(), optimizer: OptimizerOptions | None = None,
             limits: LimitOptions = LimitOptions(), progress: Callable | None = None) -> OptimizeResult:
    """Optimise a profile family's parameters on a task (:func:`jaxenergy.optimizer.optimize`).

    Args:
      task, profile: as :func:`evaluate` (``profile`` not ``"none"``).
      params: warm starts, (P,) or (K, P), screened with the quasi-random candidates
        (e.g. :func:`jaxenergy.profiles.fit_params` of another family's optimum).
      objective: ``"energy"`` (Eq. 8) or ``"manipulability"`` (Eq. 10).
      robot: as :func:`evaluate`.
      energy: the energy model; optimizer: :class:`jaxenergy.optimizer.OptimizerOptions`
        (screening, local stage, stops; None: its defaults); limits: :class:`jaxenergy.limits.LimitOptions`
        (ratings enforced); progress: a callback.

    Returns:
      :class:`jaxenergy.optimizer.OptimizeResult`.
    """
    from jaxenergy import optimizer as engine

    opt = engine.OptimizerOptions() if optimizer is None else optimizer
    return engine.optimize(task, profile, objective, robot=default_robot(robot), options=energy, opt=opt,
                           progress=progress, limits=limits, x0=params)


# --- deprecated, one release (CHANGELOG.md) -------------------------------------------------------

def _warn(old: str, new: str) -> None:
    warnings.warn(f"jaxenergy: {old} is deprecated and will be removed in the next release; use {new}",
                  DeprecationWarning, stacklevel=3)


def _deprecated(fn: Callable, old: str, new: str) -> Callable:
    @functools.wraps(fn)
    def call(*args, **kwargs):
        _warn(old, new)
        return fn(*args, **kwargs)

    call.jitted = getattr(fn, "jitted", None)
    return call


evaluate_params = _deprecated(_evaluate, "evaluate_params(robot, params, task, kind, options)",
                              "evaluate(task, profile, params, robot=..., energy=...)")
evaluate_batch = _deprecated(_evaluate, "evaluate_batch(robot, params, task, kind, options)",
                             "evaluate(task, profile, params_KxP, robot=..., energy=...)")


def _pair(fn: Callable) -> Callable:
    """The former return of the limit entry points: ``(record, record.limits)``."""
    @functools.wraps(fn)
    def call(*args, **kwargs):
        rec = fn(*args, **kwargs)
        return rec, rec.limits

    return call


evaluate_with_limits = _deprecated(_pair(_with_limits), "evaluate_with_limits(robot, params, task, kind, options, "
                                   "threshold)", "evaluate(task, profile, params, robot=..., limits=True)")
evaluate_batch_with_limits = _deprecated(
    _pair(_with_limits), "evaluate_batch_with_limits(robot, params, task, kind, options, threshold)",
    "evaluate(task, profile, params_KxP, robot=..., limits=True)")


def _profile(task, kind="none", params=(), robot=None, options=EnergyOptions()):
    return evaluate(task, kind, params, robot=robot, energy=options)


@_pair
def _profile_with_limits(task, kind="none", params=(), robot=None, options=EnergyOptions(), threshold=None):
    return evaluate(task, kind, params, robot=robot, energy=options, limits=True, singularity_threshold=threshold)


evaluate_profile = _deprecated(_profile, "evaluate_profile(task, kind, params, robot, options)",
                               "evaluate(task, profile, params, robot=..., energy=...)")
evaluate_profile_with_limits = _deprecated(
    _profile_with_limits, "evaluate_profile_with_limits(task, kind, params, robot, options, threshold)",
    "evaluate(task, profile, params, robot=..., energy=..., limits=True, singularity_threshold=...)")


class _FormerModule:
    """A public function under a name that was a module until this release (``je.evaluate``,
    ``je.optimize``, ``je.reproduce``): called, it is the function; an attribute of the former
    module (``je.optimize.OptimizerOptions``) still resolves, with a DeprecationWarning."""

    def __init__(self, fn: Callable, name: str, module: str):
        functools.update_wrapper(self, fn)
        self._fn, self._name, self._module = fn, name, module

    def __call__(self, *args, **kwargs):
        return self._fn(*args, **kwargs)

    def __getattr__(self, attr: str):
        if attr.startswith("_"):
            raise AttributeError(attr)
        _warn(f"jaxenergy.{self._name}.{attr} (jaxenergy.{self._name} was a module)", f"jaxenergy.{self._module}.{attr}")
        return getattr(importlib.import_module(f"jaxenergy.{self._module}"), attr)

    def __repr__(self) -> str:
        return f"<function jaxenergy.{self._name}>"


def reproduce(out: str = "results", **kwargs) -> dict:
    """Run the paper's study into folder ``out`` (:func:`jaxenergy.paper.reproduce`, its arguments)."""
    return importlib.import_module("jaxenergy.paper").reproduce(out, **kwargs)


public_evaluate = _FormerModule(evaluate, "evaluate", "metrics")
public_optimize = _FormerModule(optimize, "optimize", "optimizer")
public_reproduce = _FormerModule(reproduce, "reproduce", "paper")
