"""Command-line interface: ``jaxenergy evaluate|optimize|reproduce|verify|export|animate``.

All argument parsing and all printing of the package are here; the modules below compute and
write files. Exit statuses: :data:`EXIT_STATUS_HELP`. At module level only the standard library
and :mod:`jaxenergy.errors` are imported: keep library imports (tqdm too) inside functions, so
that ``--help`` and argument errors answer without JAX (docs/internals.md, "jaxenergy/cli.py").
"""

from __future__ import annotations

import argparse
import logging
import os
import re
import sys
import tempfile
import time

from jaxenergy import __version__
from jaxenergy.errors import JaxEnergyError, NumericalError

LOG = logging.getLogger("jaxenergy")

# Exit statuses (documented in --help's epilog, EXIT_STATUS_HELP, and README.md, "Command line").
EXIT_OK = 0
EXIT_VERIFY_FAILED = 1   # verify: a row failed its simulation or its claimed figures
EXIT_USAGE = 2           # bad input, an unreachable task, a file that cannot be written
EXIT_LIMITS = 3          # a physical motion beyond a rated limit ("limits (VIOLATED)"; --enforce-limits: none within)
EXIT_INFEASIBLE = 4      # a singular or non-physical motion (no energy reported), or no physical motion found
EXIT_INTERRUPTED = 130

EXIT_STATUS_HELP = (
    "Exit status: 0 done, the motion feasible; 1 verify: a row failed; 2 bad input, an unreachable task "
    "or an unwritable file; 3 limits violated: a rated joint limit is exceeded (the figures are printed; "
    "optimize --enforce-limits: no finalist satisfies the limits); 4 infeasible: a singular or non-physical "
    "motion (speeds or torques not finite or beyond 10 x the drive's ratings, a jump between samples, "
    "manipulability below 1e-9 m^3), whose energy is not reported, or no physical motion found; 130 interrupted. "
    "An outcome 3 or 4 says so in its first output line (stderr with --json) and in the JSON "
    "(\"feasible\": false, \"reason\").")

# Options whose value is a number or a comma-separated list of numbers (see join_negative_values).
NUMBER_OPTIONS = ("--params", "--singularity-threshold", "--seed", "--substeps", "--kp", "--kd")
# File formats of reproduce --format: jaxenergy.figures.FORMATS, named here because that module
# imports JAX and an argument error answers without it (tests/test_files_and_cli.py checks they agree).
FIGURE_FORMATS = ("png", "svg", "pdf")
# Backends and feedforward modes of verify: jaxenergy.simulate.BACKENDS and FEEDFORWARD (the same reason).
VERIFY_BACKENDS = ("mjx", "mujoco")
FEEDFORWARD_MODES = ("exact", "linear", "zoh")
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


def floats_argument(text: str) -> list[float]:
    """argparse ``type`` of ``--params``: ``"v1,v2,..."`` -> floats; one line naming the value
    otherwise (reported by argparse)."""
    values = []
    for item in text.split(",") if text.strip() else ():
        try:
            values.append(float(item))
        except ValueError:
            raise argparse.ArgumentTypeError(f"value {item!r} in {text!r}: expected a comma-separated list of "
                                             "numbers") from None
    return values


def int_argument(text: str, minimum: int, expected: str) -> int:
    """An argparse ``type``: an integer >= ``minimum``; else ``'<text>': expected <expected>``."""
    try:
        value = int(text)
    except ValueError:
        value = None
    if value is None or value < minimum:
        raise argparse.ArgumentTypeError(f"{text!r}: expected {expected}")
    return value


def prepare_task(spec: str, profile: str | None = None, params=None, robot=None):
    """Resolve and check a task before any evaluation or optimisation; returns the Task.

    Order (cheapest first, all before tracing): :func:`checked_task`, then reachability of the
    nominal path and of the bound box on ``robot`` (default UR5;
    :func:`jaxenergy.reach.check_reachable`, a small compiled IK check).

    Raises:
      TaskError, UnreachableError: one line each (printed by :func:`main`, exit status 2).
    """
    from jaxenergy.reach import check_reachable
    from jaxenergy.robot import default_robot

    task = checked_task(spec, profile, params)
    check_reachable(default_robot(robot), task)
    return task


def checked_task(spec: str, profile: str | None = None, params=None):
    """The task of ``spec`` checked in Python: the task file's rules
    (:func:`jaxenergy.taskfile.resolve_task`); the profile name and, when ``params`` is given,
    their count, finiteness and bounds (:func:`jaxenergy.taskfile.check_profile_params`)."""
    from jaxenergy.taskfile import check_profile_name, check_profile_params, resolve_task

    task = resolve_task(spec)
    if profile is not None:
        check_profile_name(profile)
        if params is not None:
            check_profile_params(task, profile, params)
    return task


def robot_argument(spec: str):
    """The robot ``--robot SPEC`` names: a built-in name (:func:`jaxenergy.robots.get_robot`) or
    an MJCF/URDF file with its drive TOML beside it (:func:`jaxenergy.robot_file.load_robot`);
    RobotError naming the known ones otherwise."""
    if is_robot_file(spec):
        from jaxenergy.robot_file import load_robot  # imports MuJoCo: only for a file

        return load_robot(spec)
    from jaxenergy.robots import get_robot

    return get_robot(spec)


def tool_robot(robot, args):
    """The robot carrying the run's tool: ``--tool FILE``, else the task file's ``[tool]`` table
    (:func:`jaxenergy.taskfile.resolve_tool`, :func:`jaxenergy.tool.with_tool`); and the tool."""
    from jaxenergy.taskfile import resolve_tool
    from jaxenergy.tool import with_tool

    tool = resolve_tool(args.task, getattr(args, "tool", None))
    return with_tool(robot, tool), tool


def is_robot_file(spec: str) -> bool:
    """``--robot SPEC`` names a model file (MJCF or URDF), not a built-in robot."""
    return spec.lower().endswith((".xml", ".urdf", ".mjcf"))


def robot_file_hash(model_path) -> str:
    """SHA-256 of a robot file's content: the model file and the drive TOML beside it."""
    import hashlib

    from jaxenergy.robot_file import drive_path

    h = hashlib.sha256()
    for path in (model_path, drive_path(model_path)):
        with open(path, "rb") as f:
            data = f.read()
        h.update(len(data).to_bytes(8, "little") + data)
    return h.hexdigest()


def robot_record(spec: str, results_path=None) -> dict:
    """How a results row names its robot: a built-in name as given; a model file by its path
    relative to the folder of ``results_path`` (absolute without one), so that ``verify`` finds
    it from any folder, and ``robot_sha256`` (:func:`robot_file_hash`)."""
    if not is_robot_file(spec):
        return {"robot": spec}
    model = os.path.abspath(spec)
    path = model if results_path is None else os.path.relpath(model, os.path.dirname(os.path.abspath(results_path)))
    return {"robot": path, "robot_sha256": robot_file_hash(model)}


def robot_of_record(name: str, sha256, results_path):
    """The robot a results row names (:func:`robot_record`): a built-in name, or a model file
    found relative to the results file's folder (else relative to the current folder) whose
    content hash, where recorded, is the row's; else a one-line JaxEnergyError."""
    if not is_robot_file(name):
        return robot_argument(name)
    here = os.path.join(os.path.dirname(os.path.abspath(results_path)), name)
    found = next((p for p in (here, name) if os.path.isfile(p)), None)
    if found is None:
        raise JaxEnergyError(f"robot file {name!r} of results file {os.fspath(results_path)!r}: not found (looked "
                             f"for {here} and {os.path.abspath(name)}): expected the model file the rows name, "
                             "relative to the results file")
    if sha256 is not None:
        got = robot_file_hash(found)
        if got != sha256:
            raise JaxEnergyError(f"robot file {found}: content hash {got[:16]}... differs from the one the results "
                                 f"file records ({str(sha256)[:16]}...): the model or its drive TOML changed since "
                                 "the rows were computed")
    return robot_argument(found)


def print_json(obj) -> None:
    from jaxenergy.results import dumps_json

    print(dumps_json(obj))


# ---------------------------------------------------------------------------------------
# Logging, XLA's own log lines, the compilation cache, output paths.


class _LogFormatter(logging.Formatter):
    """Progress and notes as they are; warnings, errors and debug notes prefixed like the
    error line (``jaxenergy: warning: ...``)."""

    def format(self, record):
        text = record.getMessage()
        if record.levelno != logging.INFO:
            text = f"jaxenergy: {record.levelname.lower()}: {text}"
        if record.exc_info:
            text += "\n" + self.formatException(record.exc_info)
        return text


def _tqdm():
    """tqdm's bar class, imported on first use (a command that draws no bar and logs no line
    never imports it)."""
    from tqdm import tqdm

    return tqdm


class _TqdmHandler(logging.StreamHandler):
    """Writes through ``tqdm.write`` so that a line does not tear a progress bar."""

    def emit(self, record):
        try:
            _tqdm().write(self.format(record), file=self.stream)
            self.flush()
        except Exception:  # pragma: no cover - logging's own policy
            self.handleError(record)


def configure_logging(verbosity: int = 0, stream=None) -> int:
    """Level of the ``jaxenergy`` logger from ``-q`` (``verbosity`` -1: warnings and errors),
    the default (0: + progress and notes) or ``-v`` (1: + debug notes); returns the level.
    Messages go to ``stream`` (default ``sys.stderr``), replacing the handler of an earlier
    call."""
    level = logging.WARNING if verbosity < 0 else logging.INFO if verbosity == 0 else logging.DEBUG
    for h in [h for h in LOG.handlers if isinstance(h, _TqdmHandler)]:
        LOG.removeHandler(h)
    handler = _TqdmHandler(sys.stderr if stream is None else stream)
    handler.setFormatter(_LogFormatter())
    LOG.addHandler(handler)
    LOG.setLevel(level)
    return level


def quiet_native_logs(verbosity: int = 0) -> None:
    """Hide XLA's and JAX's own log lines ("Very slow compile?", the absl banner) unless ``-v``;
    before the first JAX import (``TF_CPP_MIN_LOG_LEVEL=3`` and JAX's logger at CRITICAL, which
    maps to the same C++ level; docs/internals.md, "jaxenergy/cli.py"). A level the user set wins.
    """
    if verbosity > 0 or "TF_CPP_MIN_LOG_LEVEL" in os.environ or "JAX_LOGGING_LEVEL" in os.environ:
        return
    os.environ["TF_CPP_MIN_LOG_LEVEL"] = "3"
    logging.getLogger("jax").setLevel(logging.CRITICAL)


def check_output_path(path, folder: bool = False) -> str:
    """Check, before any work, that ``path`` can be written; returns ``path``.

    As :func:`jaxenergy.results.atomic_write` writes it: symbolic links followed, a
    temporary file created beside the destination, missing folders created. The nearest
    existing folder on the way receives a probe file, removed at once; nothing else is
    created. ``folder``: ``path`` is an output folder (its files are written inside).

    Raises:
      JaxEnergyError: one line naming the path and why it cannot be written.
    """
    path = os.fspath(path)
    what = "output folder" if folder else "output file"
    target = os.path.realpath(path)
    if os.path.exists(target):
        if folder and not os.path.isdir(target):
            raise JaxEnergyError(f"{what} {path}: exists and is not a folder")
        if not folder and os.path.isdir(target):
            raise JaxEnergyError(f"{what} {path}: is a folder, expected a file name")
        if not folder and not os.path.isfile(target):  # a device or FIFO, written in place
            if not os.access(target, os.W_OK):
                raise JaxEnergyError(f"{what} {path}: not writable")
            return path
    probe_dir = target if folder else os.path.dirname(target)
    while not os.path.exists(probe_dir) and os.path.dirname(probe_dir) != probe_dir:
        probe_dir = os.path.dirname(probe_dir)
    if not os.path.isdir(probe_dir):
        raise JaxEnergyError(f"{what} {path}: {probe_dir} is not a folder")
    try:
        fd, probe = tempfile.mkstemp(prefix=".jaxenergy-probe-", dir=probe_dir)
    except OSError as e:
        raise JaxEnergyError(f"{what} {path}: cannot create files in {probe_dir} ({e.strerror})") from None
    os.close(fd)
    os.unlink(probe)
    return path


def use_compilation_cache() -> str:
    """Switch on JAX's persistent compilation cache
    (:func:`jaxenergy.batch.enable_compilation_cache`: ``$JAXENERGY_CACHE_DIR``, else
    ``~/.cache/jaxenergy/xla``) once its folder is known to be writable; returns the folder.

    Raises:
      JaxEnergyError: the folder cannot be created or written (one line naming it).
    """
    from jaxenergy.batch import enable_compilation_cache

    hint = "set JAXENERGY_CACHE_DIR to a writable folder or pass --no-cache"
    try:
        path = enable_compilation_cache()
        check_output_path(path, folder=True)
    except OSError as e:
        name = e.filename or os.environ.get("JAXENERGY_CACHE_DIR", "")
        reason = ("exists and is not a folder" if isinstance(e, FileExistsError) else
                  "a part of the path is not a folder" if isinstance(e, NotADirectoryError) else e.strerror)
        raise JaxEnergyError(f"compilation cache folder {name}: {reason}; {hint}") from None
    except JaxEnergyError as e:
        raise JaxEnergyError(f"compilation cache: {e}; {hint}") from None
    LOG.debug("compilation cache: %s", path)
    return path


def save_json(args, path, obj) -> bool:
    """Write ``obj`` as JSON to ``path`` (:func:`jaxenergy.results.write_json`); False when
    that fails, with the reason kept in ``args.unwritten`` for :func:`main`, which prints
    one error line naming the path after the command has printed its result."""
    from jaxenergy.results import write_json

    try:
        write_json(path, obj)
        return True
    except OSError as e:
        args.unwritten = getattr(args, "unwritten", []) + [f"{path}: {e.strerror or e}"]
        return False


def common_options() -> argparse.ArgumentParser:
    """The options of every sub-command: ``-q/--quiet``, ``-v/--verbose``, ``--no-cache``."""
    p = argparse.ArgumentParser(add_help=False)
    g = p.add_mutually_exclusive_group()
    g.add_argument("-q", "--quiet", action="store_true", help="warnings and errors only (no progress)")
    g.add_argument("-v", "--verbose", action="store_true",
                   help="also debug notes (cache folder, timings) and XLA's own log lines")
    p.add_argument("--no-cache", action="store_true", help="do not use the persistent compilation cache "
                                                           "($JAXENERGY_CACHE_DIR, else ~/.cache/jaxenergy/xla)")
    return p


def progress_reporter(total_rows: int = 0, label: str = "") -> Progress | None:
    """A :class:`Progress` on stderr when the ``jaxenergy`` logger shows progress (not ``-q``)."""
    return Progress(total_rows, label=label) if LOG.isEnabledFor(logging.INFO) else None


class Progress:
    """Progress of long work on stderr, drawn by tqdm: the reporter that
    :func:`jaxenergy.paper.reproduce` calls and the optimiser's progress callback.

    On a terminal a tqdm bar per stage under a bar of the study's rows; on any other stream
    nothing is redrawn. Either way one line per finished stage (count, wall time, rate), per
    new stage of the study and per finished row (rows done, elapsed time, ETA).

    Args:
      total_rows: rows of the study (0: none to count, e.g. ``jaxenergy optimize``).
      stream: where to write (default ``sys.stderr``).
      label: prefix of the stage names (e.g. the task, profile and objective).
      tty: draw bars (default: whether ``stream`` is a terminal).
    """

    # the optimiser's stages, then verify's (jaxenergy.verify.verify_rows), which count rows
    UNITS = {"screening": "candidates", "descent": "steps", "final": "checks",
             "plan": "rows", "rollout": "rows", "inverse": "rows", "metrics": "rows", "claims": "rows"}

    def __init__(self, total_rows: int = 0, stream=None, label: str = "", tty: bool | None = None):
        self.stream = sys.stderr if stream is None else stream
        self.tty = (hasattr(self.stream, "isatty") and self.stream.isatty()) if tty is None else tty
        self.total = total_rows
        self.done = 0
        self.t0 = time.perf_counter()
        self.label = label
        self._rows = (_tqdm()(total=total_rows, desc="rows", unit="row", file=self.stream, dynamic_ncols=True)
                      if self.tty and total_rows else None)
        self._bar = None         # tqdm bar of the stage in progress (terminal)
        self._stage = None       # (label, stage) in progress
        self._ended = None       # (label, stage) last ended: a repeated "done" of it is ignored
        self._stage_t0 = 0.0
        self._count = (0, 0)     # (done, total) of the stage in progress

    def _line(self, text: str) -> None:
        elapsed = time.perf_counter() - self.t0
        if self.total:
            eta = ""
            if 0 < self.done < self.total:
                eta = f", ETA {_tqdm().format_interval(elapsed / self.done * (self.total - self.done))}"
            head = f"[{self.done:2d}/{self.total} rows, {elapsed:6.1f} s{eta}]"
        else:
            head = f"[{elapsed:6.1f} s]"
        if self.tty:
            _tqdm().write(f"{head} {text}", file=self.stream)
        else:
            self.stream.write(f"{head} {text}\n")
        self.stream.flush()

    def _end_stage(self) -> None:
        if self._stage is None:
            return
        (label, stage), (done, total) = self._stage, self._count
        if self._bar is not None:
            self._bar.close()
            self._bar = None
        elapsed = time.perf_counter() - self._stage_t0
        rate = f", {done / elapsed:.4g} {self.UNITS.get(stage, 'it')}/s" if elapsed > 0 and done else ""
        self._line(f"{label} {stage}: {done}/{total} in {elapsed:.1f} s{rate}".strip())
        self._ended, self._stage = self._stage, None

    def stage(self, label: str) -> None:
        """A new stage of the study begins."""
        self._end_stage()
        self.label = label
        self._line(label)

    def __call__(self, stage: str, done: int, total: int) -> None:
        """The optimiser's progress callback (:func:`jaxenergy.optimizer.optimize_many`)."""
        key = (self.label, stage)
        if key != self._stage:
            if done >= total and key == self._ended:
                return
            self._end_stage()
            self._stage, self._stage_t0 = key, time.perf_counter()
            if self.tty:
                self._bar = _tqdm()(total=total, desc=f"{self.label} {stage}".strip(),
                                 unit=" " + self.UNITS.get(stage, "it"), file=self.stream, leave=False,
                                 dynamic_ncols=True)
        self._count = (done, total)
        if self._bar is not None:
            self._bar.total = total
            self._bar.update(done - self._bar.n)
        if done >= total:
            self._end_stage()

    def row_done(self, n: int = 1, text: str = "") -> None:
        """``n`` more rows finished."""
        self._end_stage()
        self.done += n
        if self._rows is not None:
            self._rows.update(n)
        self._line(text or self.label)

    def finish(self, text: str) -> None:
        """The last line of the run."""
        self.close()
        self._line(text)

    def close(self) -> None:
        """End the stage in progress and remove the bars (the work ended or failed)."""
        self._end_stage()
        if self._rows is not None:
            self._rows.close()
            self._rows = None


# ---------------------------------------------------------------------------------------
# evaluate, optimize


def outcome_status(status: str, line: str, energy=0.0) -> tuple[str, str, int]:
    """(status, first line, exit status) of a motion's outcome (:func:`jaxenergy.results.outcome`);
    an energy that is not finite makes a motion infeasible whatever its report says."""
    import math

    if status != "infeasible" and not math.isfinite(energy):
        status, line = "infeasible", f"non-physical motion: the energy is not finite ({energy})"
    if status == "infeasible":
        return status, f"INFEASIBLE: {line}; no energy reported", EXIT_INFEASIBLE
    if status == "limits":
        return status, f"LIMITS VIOLATED: {line}", EXIT_LIMITS
    return status, "", EXIT_OK


def _num_text(x, spec: str) -> str:
    """A figure for the screen: ``nan`` for a figure that is not finite (null in the JSON)."""
    return "nan" if x is None else format(x, spec)


def print_first_line(args, line: str) -> None:
    """The outcome's line ("" for a feasible one: nothing): the first line of the output (on
    stderr with --json, whose stdout is one JSON object)."""
    if line:
        print(line, file=sys.stderr if args.json else sys.stdout, flush=True)


def report_motion(args, out: dict, robot, tool, energy, heading: str, lines, line: str | None = None) -> int:
    """The end of ``evaluate`` and ``optimize``: the payload check and the tool into the row
    ``out``, its outcome (:func:`outcome_status`; ``line``: the note of a motion beyond a rated
    limit, else the report's), ``--out`` written, then the outcome's line and the JSON, or the
    text: ``task <name>  <heading>``, ``lines`` (figures of ``out``), the limits and the note."""
    from jaxenergy.limits import add_payload_check
    from jaxenergy.results import format_limits, outcome
    from jaxenergy.tool import is_zero, tool_to_dict

    add_payload_check(out["limits"], robot, tool.payload)
    if not is_zero(tool):
        out["tool"] = tool_to_dict(tool)
    status, text = outcome(out["limits"])
    status, text, rc = outcome_status(status, line if status == "limits" and line is not None else text, energy)
    out.update(status=status, feasible=status == "feasible", reason=text)
    if status == "infeasible":
        out["energy_J"] = None  # not the energy of a motion
    if getattr(args, "out", None):
        save_json(args, args.out, out)  # a failure: the result is printed, then one error line (main)
    print_first_line(args, text)
    if args.json:
        print_json(out)
        return rc
    arm = "" if args.robot == "ur5" else f"  robot {robot.name}"  # the paper's UR5: as before
    print(f"task {out['task']}{arm}  {heading}")
    print("\n".join(lines(out)))
    print(format_limits(out["limits"]))
    if out.get("infeasible_reason"):
        print(f"  note: {out['infeasible_reason']}")
    return rc


def cmd_evaluate(args) -> int:
    import numpy as np

    from jaxenergy import api
    from jaxenergy.electrical import EnergyOptions
    from jaxenergy.limits import singularity_threshold
    from jaxenergy.profiles import nominal_params

    params = args.params  # a list of floats (floats_argument) or None
    robot, tool = tool_robot(robot_argument(args.robot), args)
    task = checked_task(args.task, args.profile, params)
    if params is None:
        params = nominal_params(task, args.profile)
    threshold = singularity_threshold(robot) if args.singularity_threshold is None else args.singularity_threshold
    options = EnergyOptions(mode=args.energy_mode, return_efficiency=args.return_efficiency)
    request = dict(robot=robot, energy=options, limits=True, singularity_threshold=threshold)
    api.prepare_evaluate(task, args.profile, params, **request)  # a kept program loads during the pre-flight
    from jaxenergy.reach import check_reachable  # imported while it loads
    from jaxenergy.results import figures_to_json

    check_reachable(robot, task)  # prepare_task's pre-flight
    rec = api.evaluate(task, args.profile, params, **request)
    fig, start = figures_to_json(rec), np.asarray(rec.ik_start)   # the record's keys, its grid and start
    out = {"task": task.name, **{k: fig[k] for k in ("energy_J", "manipulability_index", "inverse_manipulability_s",
                                                     "min_manipulability")},
           "duration_s": task.duration, "samples": task.samples, "q0": np.asarray(rec.q0).tolist(),
           # the closed form's sign triple; a numerical IK starts from a path table (q0 says where)
           **({"ik_branch": start.astype(int).tolist()} if start.shape == (3,) else {}),
           **{k: fig[k] for k in ("peak_joint_speed_rad_s", "peak_motor_torque_Nm", "reachable", "finite")}}
    if options != EnergyOptions():
        out["energy_options"] = {"mode": options.mode, "return_efficiency": options.return_efficiency}
    out.update(**robot_record(args.robot), profile=args.profile, params=list(params), limits=fig["limits"])
    if not out["reachable"]:
        raise JaxEnergyError(f"task {task.name!r}: the path leaves the arm's workspace on the chosen IK branch")

    def lines(o):
        energy = ("infeasible (a singular or non-physical motion)" if o["status"] == "infeasible"
                  else f"{_num_text(o['energy_J'], '.4f')} J")
        return [f"  energy                {energy}",
                f"  manipulability index  {_num_text(o['manipulability_index'], '.5f')}",
                f"  duration              {o['duration_s']} s, {o['samples']} samples",
                f"  peak joint speed      {_num_text(o['peak_joint_speed_rad_s'], '.3f')} rad/s",
                f"  peak motor torque     {_num_text(o['peak_motor_torque_Nm'], '.3f')} Nm",
                f"  q0                    {[round(v, 4) for v in o['q0']]}"]

    return report_motion(args, out, robot, tool, float(rec.energy), f"profile {args.profile}  params {list(params)}",
                         lines)


def optimize_dict(task, result, base, base_status: str | None = None) -> dict:
    """JSON-ready outcome of ``jaxenergy optimize`` (a results row ``jaxenergy verify`` reads):
    the optimum's record against the nominal's, ``base`` (:func:`jaxenergy.results.claims_of`;
    no energy for a singular or non-physical motion, no saving unless both are physical).
    ``base_status``: the nominal's outcome as ``evaluate`` finds it (:func:`nominal_status`);
    the nominal is feasible only if both it and ``base`` say so.
    """
    import math

    from jaxenergy.results import claims_of

    physical = bool(result.limits["physical"]["ok"]) and math.isfinite(result.energy)
    base_physical = bool(base.feasible[0]) and base_status != "infeasible"
    return {
        "task": task.name, "task_spec": task.to_dict(), "profile": result.profile, "objective": result.objective,
        "params": [float(x) for x in result.params],
        **claims_of(_record_of(result), base.energy[0], base.manipulability_index[0], physical, base_physical),
        "baseline_feasible": base_physical,
        "evaluations": result.evaluations,
        "converged": bool(result.winner_converged),
        "winner": result.winner,
        "stages": {k: v._asdict() for k, v in result.stages.items()},
        "wall_s": result.wall_s,
        "limits": result.limits,
        "feasible": result.feasible,
        "infeasible_reason": result.infeasible_reason,
    }


def _record_of(result):
    """The record of an optimum (``result.figures``; read from its fields and limits report for a
    result made without one, :func:`jaxenergy.results.figures_from_json`)."""
    from jaxenergy.results import FIGURE_KEYS, figures_from_json

    if result.figures is not None:
        return result.figures
    return figures_from_json({keys[0]: getattr(result, name) for name, keys in FIGURE_KEYS.items()
                              if hasattr(result, name)} | {"limits": result.limits})


def nominal_status(task, robot, record=None) -> str:
    """The outcome of the task's nominal motion as ``jaxenergy evaluate`` reports it
    (``"feasible"``, ``"limits"`` or ``"infeasible"``; :func:`outcome_status`), from ``record``
    (the nominal's record with its limits report, ``baseline(..., limits=True)``: no program
    beyond the optimiser's) or else by :func:`jaxenergy.api.evaluate`."""
    from jaxenergy.api import evaluate
    from jaxenergy.results import limits_report_dict, outcome

    rec = evaluate(task, "none", robot=robot, limits=True) if record is None else record.take(0)
    if not bool(rec.valid):
        return "infeasible"
    return outcome_status(*outcome(limits_report_dict(rec.limits)), float(rec.energy))[0]


def cmd_optimize(args) -> int:
    from jaxenergy.limits import LimitOptions
    from jaxenergy.optimizer import OptimizerOptions, baseline, optimize

    t0 = time.perf_counter()
    robot, tool = tool_robot(robot_argument(args.robot), args)
    task = prepare_task(args.task, args.profile, robot=robot)
    if args.profile == "none":
        raise JaxEnergyError("--profile none has no parameters to optimise: expected constant, linear, "
                             "trapezoidal, poly3 or poly5")
    opt = OptimizerOptions(seed=args.seed)
    limits = LimitOptions(enforce=args.enforce_limits)
    progress = progress_reporter(label=f"{task.name} {args.profile} {args.objective}")
    try:
        result = optimize(task, args.profile, args.objective, robot=robot, opt=opt, progress=progress, limits=limits)
        base = baseline(task, robot=robot, opt=opt)
        base_status = nominal_status(task, robot, baseline(task, robot=robot, opt=opt, limits=True))
    finally:
        if progress:
            progress.close()
    out = {**robot_record(args.robot, args.out), **optimize_dict(task, result, base, base_status)}
    out["wall_s"] = time.perf_counter() - t0

    def lines(o):
        if o["saving_percent"] is not None:
            energy = (f"{o['energy_J']:.4f} J  (nominal {o['baseline_energy_J']:.4f} J, "
                      f"saving {o['saving_percent']:.2f} %)")
        else:
            nominal = ("infeasible: a singular or non-physical motion (jaxenergy evaluate names where)"
                       if o["baseline_energy_J"] is None else f"{o['baseline_energy_J']:.4f} J")
            energy = ("infeasible" if o["energy_J"] is None else f"{o['energy_J']:.4f} J") + \
                f"  (nominal {nominal}, saving infeasible)"
        return [f"  params                {[round(v, 6) for v in o['params']]} rad",
                f"  energy                {energy}",
                f"  manipulability index  {_num_text(o['manipulability_index'], '.5f')}  (nominal "
                f"{o['baseline_manipulability_index']:.5f})",
                f"  integral of 1/m       {_num_text(o['inverse_manipulability_s'], '.4f')} s",
                f"  evaluations           {o['evaluations']}  (converged: {o['converged']}, winner: {o['winner']})",
                f"  wall time             {o['wall_s']:.2f} s"]

    # beyond a rated limit: the optimiser's own note (enforced, no finalist within, or not)
    return report_motion(args, out, robot, tool, result.energy, f"profile {args.profile}  objective {args.objective}",
                         lines, line=result.infeasible_reason)


# ---------------------------------------------------------------------------------------
# reproduce


def cmd_reproduce(args) -> int:
    from jaxenergy.paper import TEST_CASES, reproduce, row_count
    from jaxenergy.robot import default_robot
    from jaxenergy.taskfile import load_tool
    from jaxenergy.tool import NO_TOOL, with_tool

    tool = NO_TOOL if args.tool is None else load_tool(args.tool)
    if args.tool is not None:  # the paper's tasks within reach of the tool's TCP, before any work
        for case in TEST_CASES:
            prepare_task(case, robot=with_tool(default_robot(), tool))
    progress = progress_reporter(row_count())
    try:
        result = reproduce(args.out, figures=not args.no_figures, progress=progress,
                           verify=None if args.verify == "none" else args.verify, figure_format=args.format, tool=tool)
    finally:
        if progress:
            progress.close()
    bad = [r for r in result["rows"] if r.get("physical") is False]
    if bad:  # never in the paper's study; a saving of such a row reads "infeasible"
        first = bad[0]
        print(f"INFEASIBLE: {len(bad)} rows are singular or non-physical motions (energy and saving not reported), "
              f"e.g. {first['test_case']} {first['objective']} {first['profile']}: {first.get('physical_note', '')}",
              flush=True)
    t = result["timing"]
    print(f"wrote {args.out}/results.json, results.md and {len(result.get('figures', []))} figures "
          f"({len([r for r in result['rows'] if r['profile'] != 'none'])} optimisations, {t['total_s']:.1f} s)")
    checked = [r["verified"] for r in result["rows"] if r.get("verified")]
    if checked:
        failed = [f"{r['test_case']} {r['objective']} {r['profile']}" for r in result["rows"]
                  if r.get("verified") and not r["verified"]["ok"]]
        print(f"verified by simulation ({checked[0]['backend']}, {t.get('verify_s', 0.0):.1f} s): "
              f"{len(checked) - len(failed)} of {len(checked)} rows pass"
              + (f"; FAILED: {'; '.join(failed)}" if failed else ""))
    return EXIT_INFEASIBLE if bad else EXIT_OK


# ---------------------------------------------------------------------------------------
# verify


def add_arm_arguments(p, robot: bool = True) -> None:
    """``--robot`` (when ``robot``) and ``--tool`` (added to an argparse sub-parser)."""
    if robot:
        p.add_argument("--robot", default="ur5", metavar="NAME",
                       help="built-in robot: ur5 (the paper's, default), ur3, ur10, ur3e, ur5e, ur10e, ur16e; or an "
                            "MJCF/URDF file (.xml, .urdf) with its drive data in the .toml beside it")
    p.add_argument("--tool", default=None, metavar="FILE",
                   help="TOML file with a [tool] table (tcp, payload, payload_com, payload_inertia); replaces the "
                        "task file's [tool] (default: the task's, else the bare flange)")


def add_verify_arguments(p) -> None:
    """Arguments of ``jaxenergy verify`` (added to an argparse sub-parser)."""
    p.add_argument("results", help="results file (JSON) of optimize --out or reproduce: {'rows': [...]}, a list "
                                   "of rows or one row; a row has task_spec (or task), profile, params")
    p.add_argument("--json", action="store_true", help="print one JSON object {'rows': [...], 'ok': ...}")
    p.add_argument("--backend", choices=VERIFY_BACKENDS, default="mjx",
                   metavar="NAME",
                   help="mjx (batched JAX, default) or mujoco (C MuJoCo, float64, Python loop)")
    p.add_argument("--dtype", choices=("float64", "float32"), default="float64", help="MJX precision")
    p.add_argument("--feedforward", choices=FEEDFORWARD_MODES, default="exact",
                   metavar="MODE",
                   help="torque between plan samples: exact (at the RK4 stage times, default), linear or zoh")
    p.add_argument("--substeps", type=int, default=1, help="simulation steps per plan step (default 1)")
    p.add_argument("--kp", type=float, default=0.0, help="PD stiffness on the planned path [Nm/rad] (default 0)")
    p.add_argument("--kd", type=float, default=0.0, help="PD damping on the planned path [Nm s/rad] (default 0)")
    p.add_argument("--out", default=None, metavar="FILE", help="also write the JSON report to FILE")
    p.add_argument("--mjcf", default=None, metavar="FILE", help="write the simulated model's MJCF (for MuJoCo's viewer)")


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
    """The claimed figures' and stated outcomes' check: one summary line each, then one line per
    failed claim or statement (row, name, the value in the file and the recomputed one)."""
    from jaxenergy.verify import CLAIM_RTOL

    lines = []
    for key in ("claims", "statements"):
        from_rows = [r.get(key, {}) for r in results]
        stated = sum(len(c) for c in from_rows)
        bad = [(i, k, c) for i, claims in enumerate(from_rows) for k, c in claims.items() if not c["ok"]]
        with_claims = sum(bool(c) for c in from_rows)
        if key == "claims":
            text = (f"claims: {stated - len(bad)} of {stated} figures stated by {with_claims} of "
                    f"{len(results)} rows agree with the recomputed ones (relative tolerance "
                    f"{CLAIM_RTOL:g})")
        elif stated:
            text = (f"statements: {stated - len(bad)} of {stated} (outcome, bounds, time grid) of {with_claims} rows "
                    "agree with the recomputed ones")
        else:
            continue
        lines.append(text + ("" if not bad else f"; {len(bad)} DISAGREE:"))
        for i, k, c in bad:
            r = results[i]
            lines.append(f"  row {i} ({r['task']} {r.get('objective', '-')} {r['profile']}) {k}: {c['reason']}")
    return "\n".join(lines)


def cmd_verify(args) -> int:
    """``jaxenergy verify RESULTS.json``: exit 0 when every row passes (simulation and claimed
    figures), 1 when one fails (2: bad input, or ``--out`` could not be written: the report is
    printed all the same). Shows the progress of each stage (plan, rollout, inverse, metrics,
    claims) unless ``-q``."""
    from jaxenergy.batch import enable_compilation_cache
    from jaxenergy.mjcf import write_mjcf
    from jaxenergy.results import load_rows
    from jaxenergy.verify import verify_rows

    if args.substeps < 1:
        raise JaxEnergyError(f"--substeps {args.substeps}: expected an integer >= 1")
    rows = load_rows(args.results)
    names = sorted({(str(r.extra.get("robot", "ur5")), r.extra.get("robot_sha256")) for r in rows}, key=str)
    if len(names) > 1:
        raise JaxEnergyError(f"results file {args.results!r}: rows of several robots {[n for n, _ in names]}: "
                             "expected one")
    robot = robot_of_record(*names[0], args.results)
    tools = {repr(r.extra.get("tool")) for r in rows}
    if len(tools) > 1:
        raise JaxEnergyError(f"results file {args.results!r}: rows with several tools: expected one")
    if rows and rows[0].extra.get("tool"):  # the row's [tool]: the robot that planned it
        from jaxenergy.taskfile import tool_table
        from jaxenergy.tool import with_tool

        robot = with_tool(robot, tool_table(f"results file {args.results}", {"tool": rows[0].extra["tool"]}))
    if not args.no_cache:
        enable_compilation_cache()
    if args.mjcf:
        write_mjcf(robot, args.mjcf)
    t = time.perf_counter()
    progress = progress_reporter(label=f"verify ({args.backend})")
    try:
        results = verify_rows(rows, robot, backend=args.backend, dtype=args.dtype, feedforward=args.feedforward,
                              substeps=args.substeps, kp=args.kp, kd=args.kd, progress=progress)
    finally:
        if progress:
            progress.close()
    elapsed = time.perf_counter() - t
    ok = all(r["ok"] for r in results)
    report = {"results": os.fspath(args.results), "ok": ok, "claims_ok": all(r["claims_ok"] for r in results),
              "seconds": elapsed, "rows": results}
    if args.out:
        save_json(args, args.out, report)  # a failure: the report is printed, then one error line (main)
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
# export, animate, verify FILE.csv


def add_export_arguments(p) -> None:
    """Arguments of ``jaxenergy export`` (added to an argparse sub-parser)."""
    p.add_argument("results", help="results file (JSON) of optimize --out, reproduce or a study: a row names its "
                                   "task, robot, profile and params")
    p.add_argument("--row", type=int, default=None, metavar="N", help="the row to export (needed when the file "
                                                                      "has several)")
    p.add_argument("--format", required=True, choices=("csv", "urscript", "ros2"),
                   help="csv (t,q1..q6,qd1..qd6,qdd1..qdd6), urscript (movej to the start, servoj per tick) or "
                        "ros2 (trajectory_msgs/JointTrajectory, YAML or JSON by the --out extension)")
    p.add_argument("--rate", type=float, default=None, metavar="HZ",
                   help="control rate [Hz] (default the robot's controller: UR CB3 125 Hz, e-Series 500 Hz)")
    p.add_argument("--out", required=True, metavar="FILE", help="the file to write (atomically)")
    p.add_argument("--force", action="store_true", help="export a motion beyond the limits or singular anyway "
                                                        "(the file says so; the exit status still tells)")
    p.add_argument("--lookahead", type=float, default=0.1, metavar="S",
                   help="urscript: servoj lookahead_time [s], 0.03-0.2 (default 0.1)")
    p.add_argument("--gain", type=float, default=300.0, help="urscript: servoj gain, 100-2000 (default 300)")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def cmd_export(args) -> int:
    """``jaxenergy export RESULT.json``: the row's joint trajectory at the control rate. A row
    beyond a rated limit (3) or singular (4) is written only with ``--force``."""
    from jaxenergy import export as X
    from jaxenergy.results import atomic_write

    if args.format == "ros2":
        X.ros2_format(args.out)
    if args.format == "urscript":
        X.check_servoj(args.lookahead, args.gain)
    motion = X.read_motion(args.results, args.row)
    rate = X.control_rate(motion.robot, args.rate)
    X.tick_times(float(motion.task.duration), rate)  # the tick count, checked before any work
    status, line, _ = X.feasibility(motion)
    traj = X.control_trajectory(motion, rate)
    if status == "feasible":
        ticks = X.tick_limits(traj, motion.robot)
        if ticks:
            status, line = "limits", ticks
    status, line, rc = outcome_status(status, line)
    out = {"results": os.fspath(args.results), "robot": motion.robot_name, "format": args.format,
           "row": 0 if args.row is None else args.row, "out": os.fspath(args.out), "rate_hz": rate, "ticks": int(traj.t.size), "duration_s": float(traj.t[-1]),
           "energy_ticks_J": traj.energy_J, "energy_row_J": motion.energy_J, "status": status,
           "feasible": status == "feasible", "reason": line, "written": False}
    if rc != EXIT_OK and not args.force:
        print_first_line(args, f"{line}; not exported (--force writes it anyway, saying so in the file)")
        if args.json:
            print_json(out)
        return rc
    import dataclasses

    traj = dataclasses.replace(traj, note=line)
    atomic_write(args.out, X.export_text(traj, args.format, args.out, motion.source, args.lookahead, args.gain))
    out["written"] = True
    print_first_line(args, f"{line}; exported with --force" if line else "")
    if args.json:
        print_json(out)
    else:
        row = "" if motion.energy_J is None else f" (the row: {motion.energy_J:.4f} J)"
        print(f"wrote {args.out}: {args.format}, {out['ticks']} ticks at {rate:g} Hz over {out['duration_s']:g} s, "
              f"energy at the ticks {traj.energy_J:.4f} J{row}")
    return rc


def add_animate_arguments(p) -> None:
    """Arguments of ``jaxenergy animate``."""
    p.add_argument("results", help="results file (JSON): a row names its task, robot, profile and params")
    p.add_argument("--row", type=int, default=None, metavar="N", help="the row (needed when the file has several)")
    p.add_argument("--out", required=True, metavar="FILE", help="motion.gif (Pillow) or motion.mp4 (needs ffmpeg)")
    p.add_argument("--fps", type=float, default=None, help="frames per second of the file (default 25)")
    p.add_argument("--frames", type=int, default=None, metavar="N",
                   help="number of frames (default duration x fps + 1: real time)")
    p.add_argument("--size", default="800x600", metavar="WxH", help="frame size in pixels (default 800x600)")
    p.add_argument("--renderer", choices=("auto", "matplotlib", "mujoco"), default="auto",
                   help="MuJoCo's offscreen renderer where an OpenGL context exists, else matplotlib (auto, default)")


def cmd_animate(args) -> int:
    """``jaxenergy animate RESULT.json --out motion.gif``."""
    from jaxenergy import animate as A
    from jaxenergy.export import read_motion

    A.check_output(args.out)
    size = A.check_size(args.size)
    motion = read_motion(args.results, args.row)
    A.frame_count(float(motion.task.duration), args.fps, args.frames)
    res = A.animate(motion, args.out, args.fps, args.frames, size, args.renderer)
    print(f"wrote {args.out}: {res['frames']} frames at {res['fps']:g} fps, {size[0]}x{size[1]} ({res['renderer']}); "
          f"energy {res['energy_J']:.4f} J, nominal {res['energy_nominal_J']:.4f} J")
    return EXIT_OK


def cmd_verify_csv(args) -> int:
    """``jaxenergy verify FILE.csv --robot NAME [--task T]``: the exported trajectory replayed in
    C MuJoCo, its energy reported (:func:`jaxenergy.export.verify_csv`)."""
    from jaxenergy.export import verify_csv
    from jaxenergy.taskfile import resolve_task

    if args.robot is None:
        raise JaxEnergyError(f"verify {args.results}: a CSV trajectory needs --robot NAME")
    robot = robot_argument(args.robot)
    task = None if args.task is None else resolve_task(args.task)
    res = verify_csv(args.results, robot, task, kp=args.kp, kd=args.kd)
    if args.out:
        save_json(args, args.out, res)
    if args.json:
        print_json(res)
    else:
        path = "" if task is None else f", tool path error {res['max_path_error_mm']:.3g} mm"
        print(f"verify {args.results}: {res['samples']} samples over {res['duration_s']:g} s on {robot.name} (C MuJoCo)"
              f"\n  energy (simulated)    {res['energy_J']:.4f} J\n  energy (file ticks)   {res['energy_file_J']:.4f} J"
              f"\n  tracking error        {res['max_tracking_error_rad']:.3g} rad{path}")
    return EXIT_OK


def cmd_verify_any(args) -> int:
    """``jaxenergy verify``: a CSV trajectory (:func:`cmd_verify_csv`) or a results file (:func:`cmd_verify`)."""
    if os.fspath(args.results).lower().endswith(".csv"):
        return cmd_verify_csv(args)
    if args.robot is not None or args.task is not None:
        raise JaxEnergyError("--robot and --task apply to a CSV trajectory: a results file names its own")
    return cmd_verify(args)


# ---------------------------------------------------------------------------------------
# The parser and the entry point.

# The order of --params and of a result's params, for the help texts.
PARAMS_ORDER = ("Parameters [rad] come per free angle of the task, in its order (the paper's tasks: pitch, "
                "yaw): constant takes pitch,yaw; linear, trapezoidal, poly3 and poly5 take a start and an end "
                "value each, pitch0,pitch_f,yaw0,yaw_f; the free-form bspline<M> (rest to rest) and bspline<M>f "
                "(4 <= M <= 32) take M control points per angle, pitch[0..M-1],yaw[0..M-1].")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="jaxenergy", description="Energy-optimal motions of functionally redundant robot arms.",
                     epilog="Every command takes -q/--quiet, -v/--verbose and --no-cache; "
                            "'jaxenergy COMMAND --help' lists its options. " + EXIT_STATUS_HELP)
    parser.add_argument("--version", action="version", version=f"jaxenergy {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser, metavar="COMMAND")
    common = [common_options()]

    p = sub.add_parser("evaluate", parents=common, help="energy and figures of one motion",
                       epilog=PARAMS_ORDER + " " + EXIT_STATUS_HELP)
    p.add_argument("task", help="task file (TOML) or built-in name: paper-tc1, paper-tc2, paper-tc2-as-printed, weld-seam, paint-arc")
    p.add_argument("--profile", default="none", help="orientation profile: none, constant, linear, trapezoidal, poly3, poly5, "
                        "bspline<M>, bspline<M>f (4 <= M <= 32)")
    p.add_argument("--params", default=None, type=floats_argument, metavar="V1,V2,...",
                   help="profile parameters [rad], comma-separated: constant pitch,yaw; the other families "
                        "pitch0,pitch_f,yaw0,yaw_f (default: the nominal orientation)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    add_arm_arguments(p)
    p.add_argument("--singularity-threshold", type=float, default=None, metavar="M",
                   help="report samples with manipulability below M [m^3] (default: 0.01 on the UR5, the same "
                        "fraction of the arm's largest manipulability on other UR arms)")
    p.add_argument("--energy-mode", default="per_motor", choices=("per_motor", "regeneration", "bus"),
                   help="drive model of the energy: per_motor (the paper, default), regeneration, bus")
    p.add_argument("--return-efficiency", type=float, default=1.0, metavar="ETA",
                   help="share of regenerated power returned in the regeneration and bus modes (default 1)")
    p.set_defaults(func=cmd_evaluate, outputs=())

    p = sub.add_parser("optimize", parents=common, help="optimise a profile's parameters (energy or manipulability)",
                       epilog=PARAMS_ORDER + " The result's params are in this order. " + EXIT_STATUS_HELP)
    p.add_argument("task", help="task file (TOML) or built-in name: paper-tc1, paper-tc2, weld-seam, paint-arc")
    p.add_argument("--profile", required=True, help="profile family: constant (pitch,yaw), linear, trapezoidal, "
                                                    "poly3, poly5 (pitch0,pitch_f,yaw0,yaw_f), bspline<M>, "
                                                    "bspline<M>f (M control points per angle)")
    p.add_argument("--objective", default="energy", choices=("energy", "manipulability"),
                   help="energy (Eq. 8) or manipulability (Eq. 10: minimise the integral of 1/m)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--out", default=None, metavar="FILE",
                   help="also write the JSON object to FILE (atomically; checked before the optimisation)")
    add_arm_arguments(p)
    p.add_argument("--seed", type=lambda s: int_argument(s, 0, "an integer >= 0"), default=0,  # NumPy: no seed < 0
                   help="seed of the quasi-random screening, >= 0 (default 0)")
    p.add_argument("--enforce-limits", action="store_true",
                   help="constrain the optimum to the joint position, speed and torque limits (default: report them)")
    p.set_defaults(func=cmd_optimize, outputs=(("out", "file"),))

    p = sub.add_parser("reproduce", parents=common,
                       help="the 20 optimisations of the paper's Tables 5-8, tables and figures",
                       epilog=EXIT_STATUS_HELP + " reproduce: 4 when a row is singular or non-physical (never in "
                              "the paper's study); its rows beyond a rated limit are the paper's unconstrained optima "
                              "and listed in results.md, not an error.")
    p.add_argument("--out", default="results", metavar="DIR",
                   help="output folder (default: results; checked before the work)")
    p.add_argument("--no-figures", action="store_true", help="skip the figures")
    p.add_argument("--format", choices=FIGURE_FORMATS, default="png",
                   help="file format of the figures: png (default), svg or pdf (vector)")
    p.add_argument("--verify", choices=("mujoco", "mjx", "none"), default="mujoco",
                   help="re-simulate every row (C MuJoCo float64 by default, mjx, or none) and add a Verified column")
    add_arm_arguments(p, robot=False)
    p.set_defaults(func=cmd_reproduce, outputs=(("out", "folder"),))

    p = sub.add_parser("verify", parents=common,
                       help="re-simulate planned motions with MuJoCo/MJX (torques, tracking, energy) and "
                            "recompute the figures each row claims (energy, saving, manipulability)")
    add_verify_arguments(p)
    # the options of ``jaxenergy verify FILE.csv`` (an exported joint trajectory)
    p.add_argument("--robot", default=None, metavar="NAME",
                   help="FILE.csv: the arm that runs the trajectory (built-in name or MJCF/URDF file)")
    p.add_argument("--task", default=None, metavar="T",
                   help="FILE.csv: also compare the simulated tool point with this task's path")
    p.set_defaults(func=cmd_verify_any, outputs=(("out", "file"), ("mjcf", "file")))

    p = sub.add_parser("export", parents=common, help="a row's joint trajectory at the control rate: csv, urscript, "
                                                      "ros2", epilog=EXIT_STATUS_HELP)
    add_export_arguments(p)
    p.set_defaults(func=cmd_export, outputs=(("out", "file"),))

    p = sub.add_parser("animate", parents=common, help="the arm following a row's motion beside the nominal one, "
                                                       "with the drawn power (gif, mp4)")
    add_animate_arguments(p)
    p.set_defaults(func=cmd_animate, outputs=(("out", "file"),))
    return parser


def main(argv=None) -> int:
    """``jaxenergy ...``; returns the exit status (:data:`EXIT_STATUS_HELP`; 2: bad input or an
    unwritable file, one line on stderr; 4: :class:`~jaxenergy.errors.NumericalError`, no
    physical motion found). Parsing imports no JAX; the library is imported once the arguments are read."""
    parser = build_parser()
    try:
        args = parser.parse_args(join_negative_values(sys.argv[1:] if argv is None else argv))
    except SystemExit as e:  # --help and --version (0), argument errors (2): printed by argparse
        return e.code if isinstance(e.code, int) else EXIT_USAGE
    verbosity = 1 if args.verbose else -1 if args.quiet else 0
    quiet_native_logs(verbosity)  # before the first JAX import
    configure_logging(verbosity)
    args.unwritten = []
    t0 = time.perf_counter()
    try:
        for dest, kind in getattr(args, "outputs", ()):
            if getattr(args, dest, None):
                check_output_path(getattr(args, dest), folder=kind == "folder")
        from jaxenergy.config import collect_garbage_rarely, enable_x64, set_cpu_xla_flags

        set_cpu_xla_flags()  # before the first JAX computation
        enable_x64()
        if not args.no_cache:
            use_compilation_cache()
        collect_garbage_rarely()  # after the imports: they are frozen out of later collections
        rc = args.func(args)
    except NumericalError as e:  # no physical motion found (e.g. every finalist non-finite or non-physical)
        print(f"jaxenergy: infeasible: {e}", file=sys.stderr)
        return EXIT_INFEASIBLE
    except JaxEnergyError as e:
        print(f"jaxenergy: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as e:  # a file the work could not read or write
        LOG.debug("%s", e, exc_info=True)
        text = f"{e.filename}: {e.strerror}" if e.filename and e.strerror else e
        print(f"jaxenergy: error: {text}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("jaxenergy: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    LOG.debug("%s: %.2f s", args.command, time.perf_counter() - t0)
    for text in args.unwritten:
        print(f"jaxenergy: error: could not write {text} (the result is printed above)", file=sys.stderr)
    return EXIT_USAGE if args.unwritten and rc == 0 else rc


if __name__ == "__main__":
    sys.exit(main())
