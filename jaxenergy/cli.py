"""Command-line interface: ``jaxenergy evaluate|optimize|reproduce|verify``.

All argument parsing and all printing of the package are here; the modules below compute
and write files. Every user error is printed as one line naming the value and what was
expected, with exit status 2 and no traceback.

Options that take numbers accept negative values where users type them:
``--params -0.349,0.349,4.363,4.363`` and ``--kp -1e-3`` as well as ``--params=-0.349,...``
(:func:`join_negative_values`).
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import time

import numpy as np

from jaxenergy.api import evaluate_profile_with_limits
from jaxenergy.batch import enable_compilation_cache
from jaxenergy.config import enable_x64, set_cpu_xla_flags
from jaxenergy.errors import JaxEnergyError
from jaxenergy.limits import SINGULARITY_THRESHOLD, LimitOptions, check_finite_result
from jaxenergy.mjcf import write_mjcf
from jaxenergy.optimize import OptimizerOptions, baseline, optimize
from jaxenergy.profiles import nominal_params
from jaxenergy.reach import check_reachable
from jaxenergy.reproduce import reproduce, row_count
from jaxenergy.results import dumps_json, format_limits, limits_report_dict, load_rows, write_json
from jaxenergy.robot import ur5
from jaxenergy.simulate import BACKENDS, FEEDFORWARD
from jaxenergy.taskfile import check_profile_name, check_profile_params, resolve_task
from jaxenergy.verify import CLAIM_RTOL, verify_rows

EXIT_USAGE = 2

# Options whose value is a number or a comma-separated list of numbers (see join_negative_values).
NUMBER_OPTIONS = ("--params", "--singularity-threshold", "--seed", "--substeps", "--kp", "--kd")
# A value that starts like a negative number: -1, -0.349, -.5, -1e-3, -0.349,0.349,...
_NEGATIVE_VALUE = re.compile(r"-\.?\d")


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors and exit status 2."""

    def error(self, message):  # pragma: no cover - exercised through main()
        self.exit(EXIT_USAGE, f"jaxenergy: error: {message}\n")


def join_negative_values(argv, options=NUMBER_OPTIONS) -> list:
    """``[..., "--params", "-0.3,0.3", ...]`` -> ``[..., "--params=-0.3,0.3", ...]``.

    argparse reads a token that starts with ``-`` as an option unless it is a plain negative
    number (``-1``, ``-0.5``), so ``--params -0.349,0.349`` or ``--kp -1e-3`` would fail with
    "expected one argument"; the ``--option=value`` form is always read as a value. Only the
    options in ``options`` whose next token starts like a negative number are joined, and
    nothing after ``--``.
    """
    argv = list(argv)
    out, i = [], 0
    while i < len(argv):
        tok = argv[i]
        if tok == "--":
            out += argv[i:]
            break
        if tok in options and i + 1 < len(argv) and _NEGATIVE_VALUE.match(argv[i + 1]):
            out.append(f"{tok}={argv[i + 1]}")
            i += 2
            continue
        out.append(tok)
        i += 1
    return out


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


def prepare_task(spec: str, profile: str | None = None, params=None, robot=None):
    """Resolve and check a task before any evaluation or optimisation; returns the Task.

    Order (cheapest first, all before tracing): the task file's rules
    (:func:`jaxenergy.taskfile.resolve_task`); the profile name and, when ``params`` is
    given, their count, finiteness and bounds (:func:`jaxenergy.taskfile.check_profile_params`);
    then reachability of the nominal path and of the bound box on ``robot`` (default UR5;
    :func:`jaxenergy.reach.check_reachable`, a small compiled IK check, ~2 s on CPU).

    Raises:
      TaskError, UnreachableError: one line each (printed by :func:`main`, exit status 2).
    """
    task = resolve_task(spec)
    if profile is not None:
        check_profile_name(profile)
        if params is not None:
            check_profile_params(task, profile, params)
    check_reachable(ur5() if robot is None else robot, task)
    return task


def print_json(obj) -> None:
    print(dumps_json(obj))


class Progress:
    """One status line of ``jaxenergy reproduce`` on stderr (rewritten in place on a terminal,
    plain lines otherwise): the reporter :func:`jaxenergy.reproduce.reproduce` calls."""

    def __init__(self, total_rows: int, stream=None):
        self.stream = sys.stderr if stream is None else stream
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.total = total_rows
        self.done = 0
        self.t0 = time.perf_counter()
        self.label = ""
        self._last = None

    def _emit(self, text: str, final: bool = False):
        line = f"[{self.done:2d}/{self.total} rows, {time.perf_counter() - self.t0:6.1f} s] {text}"
        if self.tty:
            self.stream.write("\r\x1b[2K" + line + ("\n" if final else ""))
        elif final or text.split(" ")[:2] != (self._last or "").split(" ")[:2]:
            self.stream.write(line + "\n")
        self._last = text
        self.stream.flush()

    def stage(self, label: str):
        """A new stage of the study begins."""
        self.label = label
        self._emit(label)

    def __call__(self, stage: str, done: int, total: int):
        """The optimiser's progress callback (:func:`jaxenergy.optimize.optimize_many`)."""
        self._emit(f"{self.label} {stage} {done}/{total}")

    def row_done(self, n: int = 1, text: str = ""):
        """``n`` more rows finished."""
        self.done += n
        self._emit(text or self.label, final=True)

    def finish(self, text: str):
        """The last line of the run."""
        self._emit(text, final=True)


# ---------------------------------------------------------------------------------------
# evaluate, optimize


def metrics_dict(task, metrics) -> dict:
    """JSON-ready figures of one evaluated motion."""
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
    params = parse_floats(args.params) if args.params is not None else None
    task = prepare_task(args.task, args.profile, params)
    if params is None:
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
    t0 = time.perf_counter()
    task = prepare_task(args.task, args.profile)
    if args.profile == "none":
        raise JaxEnergyError("--profile none has no parameters to optimise: expected constant, linear, "
                             "trapezoidal, poly3 or poly5")
    if not args.no_cache:
        enable_compilation_cache()
    opt = OptimizerOptions(seed=args.seed)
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


# ---------------------------------------------------------------------------------------
# reproduce


def cmd_reproduce(args) -> int:
    if not args.no_cache:
        enable_compilation_cache()
    result = reproduce(args.out, figures=not args.no_figures, progress=None if args.quiet else Progress(row_count()),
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


# ---------------------------------------------------------------------------------------
# verify


def add_verify_arguments(p) -> None:
    """Arguments of ``jaxenergy verify`` (added to an argparse sub-parser)."""
    p.add_argument("results", help="results file (JSON) of optimize --out or reproduce: {'rows': [...]}, a list "
                                   "of rows or one row; a row has task_spec (or task), profile, params")
    p.add_argument("--json", action="store_true", help="print one JSON object {'rows': [...], 'ok': ...}")
    p.add_argument("--backend", choices=BACKENDS, default="mjx",
                   help="mjx (batched JAX, default) or mujoco (C MuJoCo, float64, Python loop)")
    p.add_argument("--dtype", choices=("float64", "float32"), default="float64", help="MJX precision")
    p.add_argument("--feedforward", choices=FEEDFORWARD, default="exact",
                   help="torque between plan samples: exact (at the RK4 stage times, default), linear or zoh")
    p.add_argument("--substeps", type=int, default=1, help="simulation steps per plan step (default 1)")
    p.add_argument("--kp", type=float, default=0.0, help="PD stiffness on the planned path [Nm/rad] (default 0)")
    p.add_argument("--kd", type=float, default=0.0, help="PD damping on the planned path [Nm s/rad] (default 0)")
    p.add_argument("--out", default=None, metavar="FILE", help="also write the JSON report to FILE")
    p.add_argument("--mjcf", default=None, metavar="FILE", help="write the simulated model's MJCF (for MuJoCo's viewer)")
    p.add_argument("--no-cache", action="store_true", help="do not use the persistent compilation cache")


def format_table(results: list[dict]) -> str:
    """Fixed-width text table of :func:`jaxenergy.verify.verify_rows` results."""
    head = (f"{'#':>3} {'task':<12} {'objective':<9} {'profile':<11} {'torque_err':>10} {'track_rad':>10} {'path_mm':>9} "
            f"{'orient_deg':>10} {'E_plan_J':>9} {'E_roll_J':>9} {'E_rel':>9}  ok")
    lines = [head]
    for i, r in enumerate(results):
        lines.append(
            f"{i:>3} {r['task'][:12]:<12} {str(r.get('objective', '-'))[:9]:<9} {r['profile'][:11]:<11} "
            f"{r['max_torque_error_Nm']:>10.2e} "
            f"{r['max_tracking_error_rad']:>10.2e} {r['max_path_deviation_mm']:>9.2e} "
            f"{r['max_orientation_error_deg']:>10.2e} {r['energy_planned_J']:>9.3f} {r['energy_rollout_J']:>9.3f} "
            f"{r['energy_rel_error']:>9.2e}  {'yes' if r['ok'] else 'NO (' + ', '.join(r['failed']) + ')'}")
    return "\n".join(lines)


def format_claims(results: list[dict]) -> str:
    """The claimed figures' check: one summary line, then one line per failed claim (row,
    claim, the value in the file and the recomputed one)."""
    from_rows = [r.get("claims", {}) for r in results]
    stated = sum(len(c) for c in from_rows)
    bad = [(i, k, c) for i, claims in enumerate(from_rows) for k, c in claims.items() if not c["ok"]]
    with_claims = sum(bool(c) for c in from_rows)
    head = (f"claims: {stated - len(bad)} of {stated} figures stated by {with_claims} of {len(results)} rows agree "
            f"with the recomputed ones (relative tolerance {CLAIM_RTOL:g})")
    lines = [head + ("" if not bad else f"; {len(bad)} DISAGREE:")]
    for i, k, c in bad:
        r = results[i]
        lines.append(f"  row {i} ({r['task']} {r.get('objective', '-')} {r['profile']}) {k}: {c['reason']}")
    return "\n".join(lines)


def cmd_verify(args) -> int:
    """``jaxenergy verify RESULTS.json``: exit 0 when every row passes (simulation and claimed
    figures), 1 when one fails (2: bad input)."""
    if args.substeps < 1:
        raise JaxEnergyError(f"--substeps {args.substeps}: expected an integer >= 1")
    rows = load_rows(args.results)
    if not args.no_cache:
        enable_compilation_cache()
    if args.mjcf:
        write_mjcf(ur5(), args.mjcf)
    t = time.perf_counter()
    results = verify_rows(rows, backend=args.backend, dtype=args.dtype, feedforward=args.feedforward,
                          substeps=args.substeps, kp=args.kp, kd=args.kd)
    elapsed = time.perf_counter() - t
    ok = all(r["ok"] for r in results)
    report = {"results": os.fspath(args.results), "ok": ok, "claims_ok": all(r["claims_ok"] for r in results),
              "seconds": elapsed, "rows": results}
    if args.out:
        write_json(args.out, report)
    if args.json:
        print_json(report)
    else:
        r0 = results[0]
        print(f"verify {args.results}: {len(results)} rows, backend {r0['backend']} {r0['dtype']}, feedforward "
              f"{r0['feedforward']}, step {r0['timestep_s'] * 1e3:g} ms, {elapsed:.1f} s")
        print(format_table(results))
        print(format_claims(results))
        print("all rows ok" if ok else f"{sum(not r['ok'] for r in results)} of {len(results)} rows FAILED")
    return 0 if ok else 1


# ---------------------------------------------------------------------------------------
# The parser and the entry point.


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

    p = sub.add_parser("verify", help="re-simulate planned motions with MuJoCo/MJX (torques, tracking, energy) and "
                                      "recompute the figures each row claims (energy, saving, manipulability)")
    add_verify_arguments(p)
    p.set_defaults(func=cmd_verify)
    return parser


def main(argv=None) -> int:
    set_cpu_xla_flags()
    enable_x64()
    parser = build_parser()
    args = parser.parse_args(join_negative_values(sys.argv[1:] if argv is None else argv))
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
