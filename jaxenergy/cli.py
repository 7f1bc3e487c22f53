"""Command-line interface: ``jaxenergy evaluate|optimize|reproduce|verify``.

Every user error is printed as one line naming the value and what was expected, with exit
status 2 and no traceback.
"""

from __future__ import annotations

import argparse
import json
import sys

from jaxenergy.config import enable_x64, set_cpu_xla_flags
from jaxenergy.errors import JaxEnergyError

EXIT_USAGE = 2


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors and exit status 2."""

    def error(self, message):  # pragma: no cover - exercised through main()
        self.exit(EXIT_USAGE, f"jaxenergy: error: {message}\n")


def parse_floats(text: str) -> list[float]:
    """``"v1,v2,..."`` -> floats; a clear error otherwise."""
    if text.strip() == "":
        return []
    values = []
    for item in text.split(","):
        try:
            values.append(float(item))
        except ValueError:
            raise JaxEnergyError(f"--params value {item!r} in {text!r}: expected a comma-separated list of numbers") from None
    return values


def resolve_task(spec: str):
    """A built-in task name (``paper-tc1``, ``paper-tc2``, ``paper-tc2-as-printed``) or a TOML path.

    Validated (:mod:`jaxenergy.taskfile`), no JAX computation; see :func:`prepare_task`.
    """
    from jaxenergy.task import BUILTIN_TASKS
    from jaxenergy.taskfile import builtin_task_names, load_builtin, load_task

    if spec in BUILTIN_TASKS:
        return BUILTIN_TASKS[spec]()
    if spec in builtin_task_names():
        return load_builtin(spec)
    return load_task(spec)


def prepare_task(spec: str, profile: str | None = None, params=None, robot=None):
    """Resolve and check a task before any evaluation or optimisation; returns the Task.

    Order (cheapest first, all before tracing): the task file's rules
    (:func:`resolve_task`); the profile name and, when ``params`` is given, their count,
    finiteness and bounds (:func:`jaxenergy.taskfile.check_profile_params`); then
    reachability of the nominal path and of the bound box on ``robot`` (default UR5;
    :func:`jaxenergy.reach.check_reachable`, a small compiled IK check, ~2 s on CPU).

    Raises:
      TaskError, UnreachableError: one line each (printed by :func:`main`, exit status 2).
    """
    from jaxenergy.reach import check_reachable
    from jaxenergy.robot import ur5
    from jaxenergy.taskfile import check_profile_name, check_profile_params

    task = resolve_task(spec)
    if profile is not None:
        check_profile_name(profile)
        if params is not None:
            check_profile_params(task, profile, params)
    check_reachable(ur5() if robot is None else robot, task)
    return task


def _json_default(x):
    import numpy as np

    if isinstance(x, (np.ndarray, np.generic)):
        return x.tolist()
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")


def print_json(obj) -> None:
    print(json.dumps(obj, indent=2, default=_json_default))


def metrics_dict(task, metrics) -> dict:
    """JSON-ready figures of one evaluated motion."""
    import numpy as np

    m = {k: np.asarray(v) for k, v in metrics._asdict().items()}
    return {
        "task": task.name,
        "energy_J": float(m["energy"]),
        "manipulability_index": float(m["manipulability_index"]),
        "inverse_manipulability_s": float(m["inverse_manipulability"]),
        "min_manipulability": float(m["min_manipulability"]),
        "duration_s": task.duration,
        "samples": task.samples,
        "q0": m["q0"].tolist(),
        "ik_branch": m["branch"].astype(int).tolist(),
        "peak_joint_speed_rad_s": float(m["peak_joint_speed"]),
        "peak_motor_torque_Nm": float(m["peak_motor_torque"]),
        "reachable": bool(m["valid"]),
        "finite": bool(m["finite"]),
    }


def cmd_evaluate(args) -> int:
    from jaxenergy.api import evaluate_profile_with_limits
    from jaxenergy.limits import SINGULARITY_THRESHOLD, check_finite_result, format_limits, limits_report_dict

    params = parse_floats(args.params) if args.params is not None else None
    task = prepare_task(args.task, args.profile, params)
    if params is None:
        from jaxenergy.profiles import nominal_params

        params = nominal_params(task, args.profile)
    threshold = SINGULARITY_THRESHOLD if args.singularity_threshold is None else args.singularity_threshold
    metrics, limits = evaluate_profile_with_limits(task, args.profile, params, threshold=threshold)
    out = metrics_dict(task, metrics)
    out.update(profile=args.profile, params=list(params))
    out["limits"] = limits_report_dict(limits)
    if not out["reachable"]:
        raise JaxEnergyError(f"task {task.name!r}: the path leaves the arm's workspace on the chosen IK branch")
    check_finite_result("evaluate (energy model)", energy=out["energy_J"], peak_motor_torque=out["peak_motor_torque_Nm"])
    if args.json:
        print_json(out)
    else:
        print(f"task {task.name}  profile {args.profile}  params {list(params)}")
        print(f"  energy                {out['energy_J']:.4f} J")
        print(f"  manipulability index  {out['manipulability_index']:.5f}")
        print(f"  duration              {out['duration_s']} s, {out['samples']} samples")
        print(f"  peak joint speed      {out['peak_joint_speed_rad_s']:.3f} rad/s")
        print(f"  peak motor torque     {out['peak_motor_torque_Nm']:.3f} Nm")
        print(f"  q0                    {[round(v, 4) for v in out['q0']]}")
        print(format_limits(out["limits"]))
    return 0


def optimize_dict(task, result, base) -> dict:
    """JSON-ready outcome of ``jaxenergy optimize`` (a results row ``jaxenergy verify`` reads)."""
    e0 = float(base.energy[0])
    return {
        "task": task.name, "task_spec": task.to_dict(), "profile": result.profile, "objective": result.objective,
        "params": [float(x) for x in result.params],
        "energy_J": result.energy,
        "baseline_energy_J": e0,
        "saving_percent": 100.0 * (e0 - result.energy) / e0,
        "manipulability_index": result.manipulability_index,
        "baseline_manipulability_index": float(base.manipulability_index[0]),
        "inverse_manipulability_s": result.inverse_manipulability,
        "min_manipulability": result.min_manipulability,
        "peak_joint_speed_rad_s": result.peak_joint_speed,
        "peak_motor_torque_Nm": result.peak_motor_torque,
        "evaluations": result.evaluations,
        "converged": bool(result.winner_converged),
        "winner": result.winner,
        "stages": {k: v._asdict() for k, v in result.stages.items()},
        "wall_s": result.wall_s,
        "limits": result.limits,
        "feasible": result.feasible,
        "infeasible_reason": result.infeasible_reason,
    }


def cmd_optimize(args) -> int:
    import time

    from jaxenergy.optimize import OptimizerOptions, baseline, enable_compilation_cache, optimize

    t0 = time.perf_counter()
    task = prepare_task(args.task, args.profile)
    if args.profile == "none":
        raise JaxEnergyError("--profile none has no parameters to optimise: expected constant, linear, "
                             "trapezoidal, poly3 or poly5")
    if not args.no_cache:
        enable_compilation_cache()
    opt = OptimizerOptions(seed=args.seed)
    from jaxenergy.limits import LimitOptions, format_limits

    limits = LimitOptions(enforce=args.enforce_limits)
    progress = None
    if not args.quiet and sys.stderr.isatty():
        def progress(stage, done, total):
            print(f"\r\x1b[2K{task.name} {args.profile} {args.objective}: {stage} {done}/{total} "
                  f"({time.perf_counter() - t0:.1f} s)", end="", file=sys.stderr, flush=True)
    result = optimize(task, args.profile, args.objective, opt=opt, progress=progress, limits=limits)
    base = baseline(task, opt=opt)
    if progress:
        print("\r\x1b[2K", end="", file=sys.stderr, flush=True)
    out = optimize_dict(task, result, base)
    out["wall_s"] = time.perf_counter() - t0
    if args.out:
        from jaxenergy.reproduce import write_json

        write_json(args.out, out)
    if args.json:
        print_json(out)
    else:
        print(f"task {task.name}  profile {args.profile}  objective {args.objective}")
        print(f"  params                {[round(v, 6) for v in out['params']]} rad")
        print(f"  energy                {out['energy_J']:.4f} J  (nominal {out['baseline_energy_J']:.4f} J, "
              f"saving {out['saving_percent']:.2f} %)")
        print(f"  manipulability index  {out['manipulability_index']:.5f}  (nominal "
              f"{out['baseline_manipulability_index']:.5f})")
        print(f"  integral of 1/m       {out['inverse_manipulability_s']:.4f} s")
        print(f"  evaluations           {out['evaluations']}  (converged: {out['converged']}, winner: {out['winner']})")
        print(f"  wall time             {out['wall_s']:.2f} s")
        print(format_limits(out["limits"]))
        if out["infeasible_reason"]:
            print(f"  note: {out['infeasible_reason']}")
    return 0


def cmd_reproduce(args) -> int:
    from jaxenergy.optimize import enable_compilation_cache
    from jaxenergy.reproduce import reproduce

    if not args.no_cache:
        enable_compilation_cache()
    result = reproduce(args.out, figures=not args.no_figures, progress=not args.quiet,
                       verify=None if args.verify == "none" else args.verify)
    t = result["timing"]
    print(f"wrote {args.out}/results.json, results.md and {len(result.get('figures', []))} figures "
          f"({len([r for r in result['rows'] if r['profile'] != 'none'])} optimisations, {t['total_s']:.1f} s)")
    checked = [r["verified"] for r in result["rows"] if r.get("verified")]
    if checked:
        bad = [f"{r['test_case']} {r['objective']} {r['profile']}" for r in result["rows"]
               if r.get("verified") and not r["verified"]["ok"]]
        print(f"verified by simulation ({checked[0]['backend']}, {t.get('verify_s', 0.0):.1f} s): "
              f"{len(checked) - len(bad)} of {len(checked)} rows pass" + (f"; FAILED: {'; '.join(bad)}" if bad else ""))
    return 0


def cmd_verify(args) -> int:
    """``jaxenergy verify RESULTS.json``: see :func:`jaxenergy.mjx_verify.cli_verify`."""
    from jaxenergy.mjx_verify import cli_verify

    return cli_verify(args)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="jaxenergy", description="Energy-optimal motions of functionally redundant robot arms.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("evaluate", help="energy and figures of one motion")
    p.add_argument("task", help="task file (TOML) or built-in name: paper-tc1, paper-tc2, paper-tc2-as-printed")
    p.add_argument("--profile", default="none", help="orientation profile: none, constant, linear, trapezoidal, poly3, poly5")
    p.add_argument("--params", default=None, help="profile parameters v1,v2,... [rad] (default: nominal orientation)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--singularity-threshold", type=float, default=None, metavar="M",
                   help="report samples with manipulability below M [m^3] (default 0.01)")
    p.set_defaults(func=cmd_evaluate)

    p = sub.add_parser("optimize", help="optimise a profile's parameters (energy or manipulability)")
    p.add_argument("task", help="task file (TOML) or built-in name: paper-tc1, paper-tc2")
    p.add_argument("--profile", required=True, help="profile family: constant, linear, trapezoidal, poly3, poly5")
    p.add_argument("--objective", default="energy", choices=("energy", "manipulability"),
                   help="energy (Eq. 8) or manipulability (Eq. 10: minimise the integral of 1/m)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--out", default=None, metavar="FILE", help="also write the JSON object to FILE (atomically)")
    p.add_argument("--seed", type=int, default=0, help="seed of the quasi-random screening (default 0)")
    p.add_argument("--quiet", action="store_true", help="no progress display")
    p.add_argument("--no-cache", action="store_true", help="do not use the persistent compilation cache")
    p.add_argument("--enforce-limits", action="store_true",
                   help="constrain the optimum to the joint position, speed and torque limits (default: report them)")
    p.set_defaults(func=cmd_optimize)

    p = sub.add_parser("reproduce", help="the 20 optimisations of the paper's Tables 5-8, tables and figures")
    p.add_argument("--out", default="results", metavar="DIR", help="output folder (default: results)")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--verify", choices=("mujoco", "mjx", "none"), default="mujoco",
                   help="re-simulate every row (C MuJoCo float64 by default, mjx, or none) and add a Verified column")
    p.add_argument("--quiet", action="store_true", help="no progress display")
    p.add_argument("--no-cache", action="store_true", help="do not use the persistent compilation cache")
    p.set_defaults(func=cmd_reproduce)

    from jaxenergy.mjx_verify import add_arguments as add_verify_arguments

    p = sub.add_parser("verify", help="re-simulate planned motions with MuJoCo/MJX (torques, tracking, energy)")
    add_verify_arguments(p)
    p.set_defaults(func=cmd_verify)
    return parser


def main(argv=None) -> int:
    set_cpu_xla_flags()
    enable_x64()
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except JaxEnergyError as e:
        print(f"jaxenergy: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("jaxenergy: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
