"""jaxenergy: energy-optimal motions of functionally redundant robot arms, in JAX.

    import jaxenergy as je
    je.enable_x64(); je.set_cpu_xla_flags()           # explicit set-up, never an import side effect
    task = je.paper_tc1()                             # or je.load_task("task.toml")
    m = je.evaluate(task, "linear", [0.1, 0.0, 0.0, 0.0])            # robot=je.get_robot("ur10e")
    result = je.optimize(task, "linear")

Every name below is documented in docs/api.md with a runnable example. The names load on first
use (PEP 562), so ``import jaxenergy`` imports neither JAX nor MuJoCo (``jaxenergy --help``
answers at once). ``__version__`` is the installed package's version.
"""

import importlib
from importlib import metadata as _metadata

try:
    __version__ = _metadata.version("jaxenergy")
except _metadata.PackageNotFoundError:  # a source tree that was never installed
    __version__ = "0+unknown"

# Public name -> (module, attribute): the whole public API, one line a name.
_API = {
    # evaluate and optimise a motion
    "evaluate": ("api", "public_evaluate"),
    "time_series": ("api", "time_series"),
    "optimize": ("api", "public_optimize"),
    "reproduce": ("api", "public_reproduce"),
    # tasks and robots
    "load_task": ("taskfile", "load_task"),
    "loads_task": ("taskfile", "loads_task"),
    "load_builtin": ("taskfile", "load_builtin"),
    "paper_tc1": ("taskfile", "paper_tc1"),
    "paper_tc2": ("taskfile", "paper_tc2"),
    "validate_task": ("taskfile", "validate_task"),
    "Task": ("task", "Task"),
    "stack_tasks": ("task", "stack_tasks"),
    "load_robot": ("robot_file", "load_robot"),
    "get_robot": ("robots", "get_robot"),
    "ROBOTS": ("robots", "ROBOTS"),
    "Robot": ("robot", "Robot"),
    "ur5": ("robot", "ur5"),
    "default_robot": ("robot", "default_robot"),
    # orientation profiles
    "orientation": ("profiles", "orientation"),
    "nominal_params": ("profiles", "nominal_params"),
    "param_bounds": ("profiles", "param_bounds"),
    "register_profile": ("profiles", "register_profile"),
    # option objects, each named for what it holds
    "EnergyOptions": ("electrical", "EnergyOptions"),
    "DriveOptions": ("drive", "DriveOptions"),
    "LimitOptions": ("limits", "LimitOptions"),
    "OptimizerOptions": ("optimizer", "OptimizerOptions"),
    "Tolerances": ("verify", "Tolerances"),
    # results
    "Figures": ("record", "Figures"),
    "OptimizeResult": ("optimizer", "OptimizeResult"),
    "metrics_from_series": ("metrics", "metrics_from_series"),
    "candidate_energy": ("metrics", "candidate_energy"),
    "limit_summary": ("limits", "limit_summary"),
    # the pipeline, for custom objectives (jax.grad, jax.vmap)
    "Sample": ("pipeline", "Sample"),
    "sample": ("pipeline", "sample"),
    "series": ("pipeline", "series"),
    "power_from_link": ("pipeline", "power_from_link"),
    "joint_trajectory_energy": ("pipeline", "joint_trajectory_energy"),
    # many tasks, devices, verification
    "baseline": ("optimizer", "baseline"),
    "evaluate_candidates": ("optimizer", "evaluate_candidates"),
    "optimize_many": ("optimizer", "optimize_many"),
    "optimize_tasks": ("sweep", "optimize_tasks"),
    "nominal_energies": ("sweep", "nominal_energies"),
    "device_mesh": ("sweep", "device_mesh"),
    "init_distributed": ("sweep", "init_distributed"),
    "verify_rows": ("verify", "verify_rows"),
    "verify_results_file": ("verify", "verify_results_file"),
    # numerical set-up, called explicitly
    "enable_x64": ("config", "enable_x64"),
    "set_cpu_xla_flags": ("_xla_flags", "set_cpu_xla_flags"),
    "collect_garbage_rarely": ("config", "collect_garbage_rarely"),
    # errors
    "JaxEnergyError": ("errors", "JaxEnergyError"),
    "TaskError": ("errors", "TaskError"),
    "RobotError": ("errors", "RobotError"),
    "OptionsError": ("errors", "OptionsError"),
    "NumericalError": ("errors", "NumericalError"),
    "UnreachableError": ("errors", "UnreachableError"),
    "IKConvergenceError": ("errors", "IKConvergenceError"),
}

# Deprecated names, kept one release (each warns when called; CHANGELOG.md names the replacement).
_DEPRECATED = {name: ("api", name) for name in (
    "evaluate_profile", "evaluate_params", "evaluate_batch", "evaluate_with_limits",
    "evaluate_profile_with_limits", "evaluate_batch_with_limits")} | {"Metrics": ("metrics", "Metrics")}

__all__ = sorted(_API)


def __getattr__(name: str):
    where = _API.get(name) or _DEPRECATED.get(name)
    if where is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{where[0]}"), where[1])
    if name in _API:  # a deprecated name warns at every use
        globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
