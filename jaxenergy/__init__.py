"""jaxenergy: energy-optimal motions of functionally redundant robot arms, in JAX.

The public API (each name is documented in docs/api.md with a runnable example). Switch on
float64 first with :func:`enable_x64` (never a side effect of this import). Three entry points
share their module's name and are called through it, so that no name here hides a module:
``jaxenergy.metrics.evaluate``, ``jaxenergy.optimizer.optimize`` and
``jaxenergy.paper.reproduce``.

The names are imported on first use (PEP 562 ``__getattr__``): ``import jaxenergy`` itself
imports neither JAX nor MuJoCo, so that ``jaxenergy --help`` and argument errors answer at
once; the first access of any public name imports the API. The import adds the CPU XLA flag
of :func:`set_cpu_xla_flags` to ``XLA_FLAGS`` while JAX has no backend (it halves the compile of
the gradients; opt out with ``JAXENERGY_NO_CPU_FLAGS=1``). ``__version__`` is the installed
package's version (its metadata).
"""

import importlib
from importlib import metadata as _metadata

from jaxenergy import _xla_flags

# XLA reads XLA_FLAGS when JAX creates its first backend: add the CPU flags the kernels are
# tuned for now, unless a backend exists or JAXENERGY_NO_CPU_FLAGS is set (_xla_flags.py).
_xla_flags.apply_default()

try:
    __version__ = _metadata.version("jaxenergy")
except _metadata.PackageNotFoundError:  # a source tree that was never installed
    __version__ = "0+unknown"

# Public names bound to modules (public name -> module), see above.
_MODULES = {"evaluate": "metrics", "optimize": "optimizer", "reproduce": "paper"}


def _import_api() -> dict:
    """The public API, name -> object (all but the modules)."""
    from jaxenergy.api import (evaluate_batch, evaluate_batch_with_limits, evaluate_params, evaluate_profile,
                               evaluate_profile_with_limits, evaluate_with_limits, time_series)
    from jaxenergy.config import enable_x64, set_cpu_xla_flags
    from jaxenergy.drive import DriveOptions
    from jaxenergy.electrical import EnergyOptions
    from jaxenergy.errors import (IKConvergenceError, JaxEnergyError, NumericalError, OptionsError, RobotError,
                                  TaskError, UnreachableError)
    from jaxenergy.metrics import Metrics, candidate_energy, metrics_from_series
    from jaxenergy.limits import LimitOptions, limit_summary
    from jaxenergy.optimizer import OptimizeResult, OptimizerOptions, baseline, evaluate_candidates, optimize_many
    from jaxenergy.pipeline import Sample, joint_trajectory_energy, power_from_link, sample, series
    from jaxenergy.profiles import orientation, param_bounds, nominal_params, register_profile
    from jaxenergy.robot import Robot, ur5
    from jaxenergy.robot_file import load_robot
    from jaxenergy.robots import ROBOTS, get_robot
    from jaxenergy.sweep import device_mesh, init_distributed, nominal_energies, optimize_tasks
    from jaxenergy.task import Task, stack_tasks
    from jaxenergy.taskfile import load_builtin, load_task, loads_task, paper_tc1, paper_tc2, validate_task
    from jaxenergy.verify import Tolerances, verify_results_file, verify_rows

    return {name: value for name, value in locals().items() if name in __all__}


__all__ = [
    "DriveOptions", "EnergyOptions", "IKConvergenceError", "JaxEnergyError", "LimitOptions", "Metrics", "NumericalError",
    "OptimizeResult", "OptimizerOptions", "OptionsError", "ROBOTS", "Robot", "RobotError", "Sample", "Task", "TaskError",
    "Tolerances", "UnreachableError", "baseline", "candidate_energy", "device_mesh", "enable_x64", "evaluate", "evaluate_batch",
    "evaluate_batch_with_limits", "evaluate_candidates", "evaluate_params", "evaluate_profile",
    "evaluate_profile_with_limits", "evaluate_with_limits", "get_robot", "init_distributed", "joint_trajectory_energy",
    "limit_summary", "load_builtin", "load_robot", "load_task", "loads_task", "metrics_from_series",
    "nominal_energies", "nominal_params", "optimize", "optimize_many", "optimize_tasks",
    "orientation", "paper_tc1", "paper_tc2", "param_bounds", "power_from_link", "register_profile", "reproduce",
    "sample", "series", "set_cpu_xla_flags", "stack_tasks", "time_series", "ur5", "validate_task",
    "verify_results_file", "verify_rows",
]


def __getattr__(name: str):
    if name in _MODULES:
        return importlib.import_module(f"{__name__}.{_MODULES[name]}")
    if name in __all__:
        api = _import_api()
        globals().update(api)
        return api[name]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))
