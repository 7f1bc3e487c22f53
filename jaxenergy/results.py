"""The files jaxenergy writes: atomic writes, JSON, the rows of a results file, the limits report.

:func:`atomic_write` writes every file the package produces and :func:`dumps_json` is its one
JSON encoding; a results file's rows (:func:`load_rows`); the record of a motion as a row's JSON
keys and back (:func:`figures_to_json`, :func:`figures_from_json`); the limits report as JSON and
text (:func:`limits_report_dict`, :func:`outcome`, :func:`format_limits`). docs/internals.md.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import stat

import numpy as np

from jaxenergy.errors import JaxEnergyError, TaskError
from jaxenergy import limits as lim
from jaxenergy.limits import (CHECKS, MANIPULABILITY_FLOOR, PHYSICAL_CAUSES, PHYSICAL_FACTOR, PHYSICAL_UNITS, Check,
                              LimitSummary, PhysicalSummary, SingularitySummary, ToolPeaks)
from jaxenergy.record import Figures, figures
from jaxenergy.task import Task
from jaxenergy.taskfile import (MAX_SAMPLES, check_profile_name, check_profile_params, is_number, param_names,
                                resolve_task, validate_task)

# ---------------------------------------------------------------------------------------
# Atomic files and JSON.


def atomic_write(path, data, mode: str = "w") -> None:
    """Write ``data`` (str, or bytes with ``mode="wb"``) to ``path`` atomically.

    A temporary file in the destination's folder (created if missing) receives the data, is
    flushed to disk, then renamed onto the destination (``os.replace``); on any error the
    destination keeps its old content. Text is UTF-8. Modes, owners, links and non-regular
    destinations are treated as ``open(path, "w")`` treats them (docs/internals.md,
    "jaxenergy/results.py").
    """
    path = os.fspath(path)
    target = os.path.realpath(path)  # a symbolic link: replace the file it points to
    encoding = {} if "b" in mode else {"encoding": "utf-8"}
    try:
        st = os.stat(target)
    except FileNotFoundError:
        st = None
    if st is not None and not (stat.S_ISREG(st.st_mode) or stat.S_ISDIR(st.st_mode)):
        with open(target, mode, **encoding) as f:  # a device or a FIFO: no rename onto it
            f.write(data)
        return
    folder = os.path.dirname(target)
    os.makedirs(folder, exist_ok=True)
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0)
    for _ in range(100):
        tmp = os.path.join(folder, f".{os.path.basename(target)}.{os.urandom(6).hex()}.tmp")
        try:
            # new file: 0o666 less the umask (applied by the kernel); existing: private until chmod
            fd = os.open(tmp, flags, 0o666 if st is None else 0o600)
            break
        except FileExistsError:
            continue
    else:
        raise FileExistsError(f"no free temporary name in {folder!r}")
    try:
        if st is not None:
            os.fchmod(fd, stat.S_IMODE(st.st_mode))
            if (st.st_uid, st.st_gid) != (os.getuid(), os.getgid()):
                try:
                    os.fchown(fd, st.st_uid, st.st_gid)
                except PermissionError:  # not ours to give away: the replacement is ours
                    pass
        with os.fdopen(fd, mode, **encoding) as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, target)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def json_default(x):
    """``json.dumps(default=...)``: NumPy arrays -> lists, NumPy scalars -> Python numbers."""
    if isinstance(x, (np.ndarray, np.generic)):
        return x.tolist()
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")


def dumps_json(obj) -> str:
    """The package's JSON text of ``obj`` (indent 2, NumPy values converted)."""
    return json.dumps(obj, indent=2, default=json_default)


def write_json(path, obj) -> None:
    """:func:`dumps_json` of ``obj`` written atomically to ``path`` (newline-terminated)."""
    atomic_write(path, dumps_json(obj) + "\n")


# ---------------------------------------------------------------------------------------
# Rows of a results file.


# Figures a results row may state about its motion (key -> unit), each recomputed by
# jaxenergy.verify from the row's task and parameters: the exact figures of the motion, the
# task's nominal orientation ("baseline_*") and the changes against it (percent).
CLAIMS = {
    "energy_J": "J",
    "saving_percent": "%",
    "manipulability_index": "s",
    "manipulability_change_percent": "%",
    "inverse_manipulability_s": "s",
    "min_manipulability": "m^3",
    "peak_joint_speed_rad_s": "rad/s",
    "peak_motor_torque_Nm": "Nm",
    "baseline_energy_J": "J",
    "baseline_manipulability_index": "s",
}
# The claims a row written by `optimize --out` or `reproduce` always states.
REQUIRED_CLAIMS = ("energy_J", "saving_percent", "manipulability_index")


def describe(value, limit: int = 60) -> str:
    """Short text of a value for an error message (JSON-like, cut at ``limit`` characters)."""
    try:
        text = json.dumps(value, default=json_default, allow_nan=True)
    except (TypeError, ValueError, RecursionError):
        text = repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."


# Value kinds of a schema (see schema_problems): name -> (test, what is expected).
KINDS = {
    "str": (lambda v: isinstance(v, str), "a string"),
    "int": (lambda v: isinstance(v, int) and not isinstance(v, bool), "an integer"),
    "bool": (lambda v: isinstance(v, bool), "true or false"),
    "bool?": (lambda v: v is None or isinstance(v, bool), "true, false or null"),
    "number": (is_number, "a number"),
    "finite": (lambda v: is_number(v) and math.isfinite(v), "a finite number"),
    "numbers": (lambda v: isinstance(v, list) and all(is_number(x) and math.isfinite(x) for x in v),
                "a list of finite numbers"),
    "object": (lambda v: isinstance(v, dict), "an object"),
    "object?": (lambda v: v is None or isinstance(v, dict), "an object or null"),
}


def schema_problems(obj, schema: dict) -> list[str]:
    """What ``obj`` lacks against ``schema`` (key -> a kind of :data:`KINDS`); [] when it fits.

    Each problem is one phrase naming the key, the value found and the kind expected,
    e.g. ``"energy_J = \"abc\": expected a finite number"``.
    """
    if not isinstance(obj, dict):
        return [f"{describe(obj)}: expected an object"]
    out = []
    for key, kind in schema.items():
        test, expected = KINDS[kind]
        if key not in obj:
            out.append(f"{key}: missing, expected {expected}")
        elif not test(obj[key]):
            out.append(f"{key} = {describe(obj[key])}: expected {expected}")
    return out


@dataclasses.dataclass(frozen=True)
class Row:
    """One planned motion of a results file: a task, a profile kind and its parameters."""

    task: Task
    profile: str
    params: tuple
    extra: dict = dataclasses.field(default_factory=dict, hash=False, compare=False)


def _task_of(obj, index: int) -> Task:
    """The task a results row names (``task_spec`` object or ``task`` name), validated."""
    if "task_spec" in obj and obj["task_spec"] is not None:
        spec = obj["task_spec"]
        if not isinstance(spec, dict):
            raise JaxEnergyError(f"results row {index}: task_spec = {describe(spec)}: expected an object "
                                 "(Task.to_dict())")
        try:  # the rules of a task file (duration, sampling, bounds, ...) hold for a spec too
            task = validate_task(Task.from_dict(spec))
        except (TypeError, ValueError, OverflowError) as e:  # TaskError included
            raise JaxEnergyError(f"results row {index}: bad task_spec: {e}") from None
        if task.samples > MAX_SAMPLES:
            raise JaxEnergyError(f"results row {index}: bad task_spec: samples = {task.samples}: expected at most "
                                 f"{MAX_SAMPLES}")
        return task
    if "task" in obj:
        name = obj["task"]
        if not isinstance(name, str):
            raise JaxEnergyError(f"results row {index}: task = {describe(name)}: expected a built-in task name "
                                 "or the path of a TOML task file")
        try:
            return resolve_task(name)
        except TaskError as e:
            raise JaxEnergyError(f"results row {index}: {e}") from None
    raise JaxEnergyError(f"results row {index}: expected a 'task_spec' object or a 'task' name, "
                         f"got keys {sorted(map(str, obj))}")


def parse_row(obj, index: int = 0) -> Row:
    """A :class:`Row` from a results-file row (``task_spec`` dict or ``task`` name, ``profile``,
    ``params``); other keys (objective, energy_J, ...) are kept in ``extra``.

    The task spec is checked against the task-file rules
    (:func:`jaxenergy.taskfile.validate_task`); the parameters for their kind (a list),
    count and finiteness (:func:`jaxenergy.taskfile.check_profile_params`), not against the
    task's bounds: any motion may be re-simulated. Claims are kept as they are (their
    checks are :mod:`jaxenergy.verify`'s).

    Raises:
      JaxEnergyError: one line naming the row (``index``), the value and what was expected.
    """
    if isinstance(obj, Row):
        return obj
    if not isinstance(obj, dict):
        raise JaxEnergyError(f"results row {index}: {describe(obj)}: expected an object")
    task = _task_of(obj, index)
    profile = obj.get("profile", "none")
    params = obj.get("params", [])
    try:
        check_profile_name(profile)
        if params is None:
            params = []
        if not isinstance(params, (list, tuple)):
            names = param_names(task, profile)
            raise TaskError(f"params = {describe(params)}: expected a list of {len(names)} numbers "
                            f"[{', '.join(names)}] [rad]")
        params = check_profile_params(task, profile, params, check_bounds=False)
    except TaskError as e:
        raise JaxEnergyError(f"results row {index}: {e}") from None
    extra = {k: v for k, v in obj.items() if k not in ("task_spec", "task", "profile", "params")}
    return Row(task, profile, tuple(params), extra)


def row_objects(path) -> list:
    """The row objects of a results file, as JSON values, not yet parsed: ``{"rows": [...]}``
    (of a schema version this package reads), a list of rows, or a single row object.

    Raises:
      JaxEnergyError: one line naming the file and what was wrong (unreadable, not UTF-8
        text, not JSON, not rows) or the row (:func:`parse_row`).
    """
    path = os.fspath(path)
    try:
        with open(path, "rb") as f:
            raw = f.read()
    except OSError as e:
        raise JaxEnergyError(f"results file {path!r}: {e.strerror or e}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise JaxEnergyError(f"results file {path!r}: not UTF-8 text (byte 0x{raw[e.start]:02x} at offset "
                             f"{e.start}): expected a JSON results file") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as e:
        raise JaxEnergyError(f"results file {path!r}: not valid JSON ({e})") from None
    except (ValueError, RecursionError) as e:  # e.g. nesting too deep, integers too long
        raise JaxEnergyError(f"results file {path!r}: not a JSON results file ({type(e).__name__}: "
                             f"{str(e)[:80]})") from None
    if isinstance(data, dict):
        problem = schema_version_problem(data)
        if problem:
            raise JaxEnergyError(f"results file {path!r}: {problem}")
    if isinstance(data, dict) and "rows" in data:
        data = data["rows"]
    elif isinstance(data, dict):
        data = [data]
    if not isinstance(data, list) or not data:
        raise JaxEnergyError(f"results file {path!r}: expected {{'rows': [...]}}, a list of rows or one row object")
    return data


def load_rows(path) -> list[Row]:
    """Rows of a results file (:func:`row_objects`), each parsed (:func:`parse_row`).

    Raises:
      JaxEnergyError: one line naming the file and what was wrong, or the row.
    """
    return [parse_row(r, i) for i, r in enumerate(row_objects(path))]


# ---------------------------------------------------------------------------------------
# The limits report (of jaxenergy.limits.limit_summary), as JSON and as text.

REPORT_KEYS = {"position": "joint_position", "speed": "joint_speed",
               "torque_peak": "joint_torque_peak", "torque_rms": "motor_torque_rms"}
"""JSON key of each check of :data:`jaxenergy.limits.CHECKS`."""
_UNITS = {"position": "rad", "speed": "rad/s", "torque_peak": "Nm", "torque_rms": "Nm"}
_LABELS = {"position": "joint position", "speed": "joint speed",
           "torque_peak": "peak joint torque", "torque_rms": "RMS motor torque"}


def _num(x):
    x = float(x)
    return x if math.isfinite(x) else None


_QUANTITIES = {"position": "q unwrapped along time vs [q_min, q_max]", "speed": "|qd| vs qd_max",
               "torque_peak": "n * eta * |tau_m| (motor torque at the joint) vs peak joint torque",
               "torque_rms": "RMS of tau_m over the motion vs continuous torque T_cs (motor side)"}


def _check_dict(name: str, c: Check) -> dict:
    ratios = np.asarray(c.per_joint_ratio, dtype=float)
    return {
        "ok": bool(c.ok),
        "worst_joint": int(c.joint) + 1,
        "peak": _num(c.peak),
        "limit": _num(c.limit),
        "ratio": _num(c.ratio),
        "time_s": None if name == "torque_rms" else _num(c.time),
        "unit": _UNITS[name],
        "per_joint_peak": [_num(v) for v in np.asarray(c.per_joint, dtype=float)],
        "per_joint_ratio": [_num(v) for v in ratios],
        "violating_joints": [int(i) + 1 for i in np.flatnonzero(~(ratios <= 1.0))],
        "quantity": _QUANTITIES[name],
    }


def _physical_dict(p: PhysicalSummary) -> dict:
    cause, joint, value = int(p.cause), int(p.joint), float(p.value)
    return {
        "ok": bool(p.ok),
        "cause": PHYSICAL_CAUSES[cause],
        "joint": None if joint < 0 else joint + 1,
        "time_s": _num(p.time),
        "value": _num(value),
        "value_text": f"{value:.6g}",
        "finite": math.isfinite(value),
        "limit": _num(p.limit),
        "ratio": _num(p.ratio),
        "unit": PHYSICAL_UNITS[cause],
        "factor": PHYSICAL_FACTOR,
        "manipulability_floor": MANIPULABILITY_FLOOR,
    }


# JSON key of each field of jaxenergy.limits.ToolPeaks, in its order.
_TOOL_KEYS = ("peak_speed_m_s", "peak_speed_time_s", "peak_acceleration_m_s2", "peak_acceleration_time_s")


def limits_report_dict(summary: LimitSummary) -> dict:
    """JSON-ready feasibility report of one candidate (joints 1-based, None for NaN).

    Keys: ``joint_position``, ``joint_speed``, ``joint_torque_peak``, ``motor_torque_rms``
    (each ``ok, worst_joint, peak, limit, ratio, time_s, unit, per_joint_peak,
    per_joint_ratio, violating_joints, quantity``), ``singularity`` (``ok, min_manipulability,
    time_s, threshold, below_threshold, first_time_below_s``: a near-singular pose, reported
    only), ``physical`` (the worst criterion of :func:`jaxenergy.limits.physical_summary`:
    ``ok, cause, joint, time_s, value, value_text, finite, limit, ratio, unit, factor,
    manipulability_floor``), ``tool`` (the TCP's ``peak_speed_m_s``, ``peak_acceleration_m_s2``
    and their times, where the summary has them: reported, not a limit) and ``all_ok`` (the
    motion is physical and the four limit checks pass).
    """
    out = {REPORT_KEYS[name]: _check_dict(name, getattr(summary, name)) for name in CHECKS}
    s = summary.singularity
    out["singularity"] = {
        "ok": bool(s.ok),
        "min_manipulability": _num(s.min),
        "time_s": _num(s.time),
        "threshold": _num(s.threshold),
        "below_threshold": bool(s.below),
        "first_time_below_s": _num(s.first_time) if bool(s.below) else None,
    }
    out["physical"] = _physical_dict(summary.physical)
    if summary.tool is not None:
        out["tool"] = {key: _num(v) for key, v in zip(_TOOL_KEYS, summary.tool)}
    out["all_ok"] = all(out[REPORT_KEYS[name]]["ok"] for name in CHECKS) and out["physical"]["ok"]
    return out


def active_constraints(report: dict, level: float = 0.97) -> list[str]:
    """The limits a motion runs at: ``"joint_speed[6]"`` etc. for every joint whose utilisation
    ratio in the report (:func:`limits_report_dict`) is at least ``level`` (1-based joints;
    an optimum under an exterior penalty with margin m sits near ratio 1 - m)."""
    out = []
    for key in (REPORT_KEYS[name] for name in CHECKS):
        for j, r in enumerate(report[key]["per_joint_ratio"]):
            if r is not None and r >= level:
                out.append(f"{key}[{j + 1}]")
    return out


def _fmt(x, digits=3):
    return "nan" if x is None else f"{x:.{digits}f}"


def physical_text(report: dict) -> str:
    """One line naming the worst violation of a singular / non-physical motion ("" if physical):
    the criterion, joint, time and value (:func:`limits_report_dict`'s ``physical``)."""
    p = report["physical"]
    if p["ok"]:
        return ""
    when = f"at t = {_fmt(p['time_s'], 4)} s"
    if p["cause"] == "manipulability":
        return (f"singular motion: manipulability {p['value_text']} m^3 {when}, below the floor "
                f"{p['manipulability_floor']:g} m^3 (on a singularity: the joint rates are not defined)")
    if p["cause"] == "singular passage between samples" and p["finite"]:
        return (f"singular motion: a singular pose passed between two samples {when}, joint {p['joint']} kinks "
                f"or flips there unresolved (relative curvature of the manipulability {float(p['value']):.3g}, "
                f"above {float(p['limit']):g})")
    if not p["finite"]:
        return f"non-physical motion: {p['cause']} not finite ({p['value_text']}) on joint {p['joint']} {when}"
    return (f"singular or non-physical motion: {p['cause']} {float(p['value']):.4g} {p['unit']} on joint "
            f"{p['joint']} {when}, over {float(p['limit']):.4g} {p['unit']} ({p['factor']:g} x the drive's rating)")


def outcome(report: dict) -> tuple[str, str]:
    """``(status, line)`` of a :func:`limits_report_dict` report: ``("feasible", "")``,
    ``("limits", what is violated)`` for a physical motion beyond a rated limit, or
    ``("infeasible", what is singular or non-physical)`` (its energy is not an energy)."""
    if not report["physical"]["ok"]:
        return "infeasible", physical_text(report)
    if not report["all_ok"]:
        return "limits", violations_text(report)
    return "feasible", ""


def violations_text(report: dict) -> str:
    """One line naming every violated limit of a :func:`limits_report_dict` report ("" if
    none), the singular or non-physical motion (:func:`physical_text`) first."""
    parts = [physical_text(report)] if not report["physical"]["ok"] else []
    for name in CHECKS:
        d = report[REPORT_KEYS[name]]
        if d["ok"]:
            continue
        joints = ", ".join(f"joint {j}: {_fmt(d['per_joint_peak'][j - 1])}" for j in d["violating_joints"])
        when = "" if d["time_s"] is None else f", worst at t = {_fmt(d['time_s'])} s"
        parts.append(f"{_LABELS[name]} over its limit ({joints} {d['unit']}; limit {_fmt(d['limit'])}{when})")
    p = report.get("payload")
    if p is not None and not p["ok"]:
        parts.append(f"payload {p['payload_kg']:g} kg over the rated payload ({p['rated_kg']:g} kg)")
    return "; ".join(parts)


def format_limits(report: dict) -> str:
    """Screen text of :func:`limits_report_dict` output (one line per check)."""
    lines = [f"limits ({'all ok' if report['all_ok'] else 'VIOLATED'})"]
    p = report.get("payload")
    if p is not None:
        lines.append(f"  {'ok  ' if p['ok'] else 'OVER'} payload            {p['payload_kg']:g} kg "
                     f"(rated {p['rated_kg']:g} kg)")
    if not report["physical"]["ok"]:
        lines.append(f"  INFEASIBLE {physical_text(report)}")
    for name in CHECKS:
        d = report[REPORT_KEYS[name]]
        status = "ok  " if d["ok"] else "OVER"
        when = "over the motion" if d["time_s"] is None else f"at t = {_fmt(d['time_s'])} s"
        line = (f"  {status} {_LABELS[name]:<18} joint {d['worst_joint']}: {_fmt(d['peak'])} {d['unit']}"
                f" (limit {_fmt(d['limit'])}, {_fmt(100 * d['ratio'] if d['ratio'] is not None else None, 0)}%) {when}")
        if d["violating_joints"]:
            over = ", ".join(f"{j}: {_fmt(d['per_joint_peak'][j - 1])}" for j in d["violating_joints"])
            line += f"; over on joints {over}"
        lines.append(line)
    s = report["singularity"]
    if s["below_threshold"]:
        lines.append(f"  NEAR singularity: manipulability {_fmt(s['min_manipulability'], 5)} at t = {_fmt(s['time_s'])} s"
                     f" (below {s['threshold']:g} from t = {_fmt(s['first_time_below_s'])} s)")
    else:
        lines.append(f"  ok   singularity: min manipulability {_fmt(s['min_manipulability'], 5)} at t = {_fmt(s['time_s'])} s"
                     f" (threshold {s['threshold']:g})")
    if "tool" in report:
        tp = report["tool"]
        lines.append(f"  tool peak speed {_fmt(tp['peak_speed_m_s'])} m/s at t = {_fmt(tp['peak_speed_time_s'])} s, "
                     f"peak acceleration {_fmt(tp['peak_acceleration_m_s2'])} m/s^2 at t = "
                     f"{_fmt(tp['peak_acceleration_time_s'])} s")
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------
# The record of a motion (jaxenergy.record.Figures) as JSON, and results files.

SCHEMA_VERSION = 2
"""Version of the results files written now (``"schema_version"``): 2 adds the record's keys
(:func:`figures_to_json`); a file without the key is version 1 and loads the same way."""


def schema_version_problem(data: dict) -> str:
    """"" when a results file's ``schema_version`` (absent: 1) is one this package reads, else
    a phrase naming the value and what was expected."""
    v = data.get("schema_version", 1)
    if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= SCHEMA_VERSION:
        return (f"schema_version = {describe(v)}: expected an integer from 1 to {SCHEMA_VERSION} "
                "(a newer jaxenergy wrote this file?)")
    return ""


def results_document(rows: list, **extra) -> dict:
    """The JSON object of a results file: ``{"schema_version": SCHEMA_VERSION, "rows": rows, **extra}``."""
    return {"schema_version": SCHEMA_VERSION, "rows": list(rows), **extra}


# JSON key of each scalar figure (unit in the name where the files had it) and the keys
# files written before the record used for it (study CSV rows: optimal_J, peak_joint_speed).
FIGURE_KEYS = {
    "energy": ("energy_J", "optimal_J"),
    "energy_smooth": ("energy_smooth_J",),
    "manipulability_index": ("manipulability_index",),
    "inverse_manipulability": ("inverse_manipulability_s",),
    "min_manipulability": ("min_manipulability",),
    "peak_joint_speed": ("peak_joint_speed_rad_s", "peak_joint_speed"),
    "peak_motor_torque": ("peak_motor_torque_Nm",),
}
_FLAG_KEYS = {"valid": "reachable", "finite": "finite", "physical": "physical"}


def figures_to_json(fig: Figures, duration=None) -> dict:
    """JSON-ready keys of one motion's record (scalar leaves; ``fig.take(k)`` of a batch).

    Keys: :data:`FIGURE_KEYS`' first names (``energy_J``, ``energy_smooth_J``,
    ``manipulability_index``, ``inverse_manipulability_s``, ``min_manipulability``,
    ``peak_joint_speed_rad_s``, ``peak_motor_torque_Nm``; None for a non-finite value, and
    ``energy_J`` None unless the motion is admissible: a singular or non-physical motion has
    no energy), ``rms_motor_torque_Nm`` (per joint), ``reachable``, ``finite``,
    ``physical``, ``feasible``, ``reason_code`` (the :mod:`jaxenergy.limits` bitmask),
    ``reasons`` (its text), ``limits`` (:func:`limits_report_dict`, None without a summary)
    and, when ``duration`` [s] is given, ``duration_s``.
    """
    f = fig.numpy()
    out = {FIGURE_KEYS[name][0]: _num(getattr(f, name)) for name in FIGURE_KEYS}
    if not bool(f.admissible):
        out["energy_J"] = None
    out["rms_motor_torque_Nm"] = [_num(v) for v in np.asarray(f.rms_motor_torque, dtype=float).reshape(-1)]
    out.update({key: bool(getattr(f, name)) for name, key in _FLAG_KEYS.items()})
    out["feasible"] = bool(f.feasible)
    out["reason_code"] = int(f.reason)
    out["reasons"] = lim.describe_reasons(int(f.reason))
    out["limits"] = None if f.limits is None else limits_report_dict(f.limits)
    if duration is not None:
        out["duration_s"] = float(duration)
    return out


def claims_of(rec: Figures, e0, m0, physical: bool = True, base_physical: bool = True) -> dict:
    """The :data:`CLAIMS` of a motion's (scalar) record ``rec`` against its nominal's energy ``e0``
    [J] and manipulability index ``m0``: the record's figures (:func:`figures_to_json`), the
    energy (None unless ``physical``), the saving (None unless both motions are physical) and the
    manipulability change [%] against the nominal, and the nominal's energy (None unless
    ``base_physical``) and index: what ``optimize --out``, ``reproduce`` and ``verify`` state."""
    fig = figures_to_json(rec)
    e, e0 = float(rec.energy), float(e0)
    m, m0 = float(rec.manipulability_index), float(m0)
    return {**{k: fig[k] for k in CLAIMS if k in fig}, "energy_J": e if physical else None,
            "saving_percent": 100.0 * (e0 - e) / e0 if physical and base_physical else None,
            "manipulability_index": m, "manipulability_change_percent": 100.0 * (m - m0) / m0,
            "baseline_energy_J": e0 if base_physical else None, "baseline_manipulability_index": m0}


def _figure_value(obj: dict, keys, default=math.nan) -> float:
    for key in keys:
        if key in obj:
            v = obj[key]
            if v is None or v == "":
                return math.nan
            try:
                return float(v)
            except (TypeError, ValueError):
                raise JaxEnergyError(f"results row: {key} = {describe(v)}: expected a number or null") from None
    return default


def _flag(v, key: str):
    if isinstance(v, str) and v in ("True", "False", "true", "false"):  # a study's CSV row
        return v.lower() == "true"
    if not isinstance(v, bool):
        raise JaxEnergyError(f"results row: {key} = {describe(v)}: expected true or false")
    return v


def _val(x):
    return math.nan if x is None else float(x)


def limits_from_report(report: dict, duration=math.nan) -> LimitSummary:
    """The :class:`jaxenergy.limits.LimitSummary` of a :func:`limits_report_dict` report (NumPy
    leaves; null values are NaN, the RMS check's time is ``duration``).

    Raises:
      JaxEnergyError: one line naming the key that is missing or malformed.
    """
    try:
        checks = {}
        for name in CHECKS:
            d = report[REPORT_KEYS[name]]
            time = duration if name == "torque_rms" else _val(d["time_s"])
            checks[name] = Check(peak=np.float64(_val(d["peak"])), limit=np.float64(_val(d["limit"])),
                                 joint=np.int32(int(d["worst_joint"]) - 1), time=np.float64(time),
                                 ok=np.bool_(d["ok"]), ratio=np.float64(_val(d["ratio"])),
                                 per_joint=np.array([_val(v) for v in d["per_joint_peak"]]),
                                 per_joint_ratio=np.array([_val(v) for v in d["per_joint_ratio"]]))
        s = report["singularity"]
        sing = SingularitySummary(min=np.float64(_val(s["min_manipulability"])), time=np.float64(_val(s["time_s"])),
                                  threshold=np.float64(_val(s["threshold"])), below=np.bool_(s["below_threshold"]),
                                  first_time=np.float64(_val(s["first_time_below_s"])), ok=np.bool_(s["ok"]))
        p = report["physical"]
        phys = PhysicalSummary(ok=np.bool_(p["ok"]), cause=np.int32(PHYSICAL_CAUSES.index(p["cause"])),
                               joint=np.int32(-1 if p["joint"] is None else int(p["joint"]) - 1),
                               time=np.float64(_val(p["time_s"])), value=np.float64(_val(p["value"])),
                               limit=np.float64(_val(p["limit"])), ratio=np.float64(_val(p["ratio"])))
        tp = report.get("tool")
        tool = None if tp is None else ToolPeaks(*(np.float64(_val(tp[k])) for k in _TOOL_KEYS))
    except (KeyError, TypeError, ValueError, AttributeError) as e:
        raise JaxEnergyError(f"limits report: {type(e).__name__} {e}: expected the keys of "
                             "jaxenergy.results.limits_report_dict") from None
    return LimitSummary(**checks, singularity=sing, duration=np.float64(duration), physical=phys,
                        tool=tool)


def figures_from_json(obj: dict) -> Figures:
    """The :class:`jaxenergy.record.Figures` (NumPy scalars) of a row's JSON keys.

    Reads what :func:`figures_to_json` writes and the rows of files written before it
    (``jaxenergy optimize --out``, ``reproduce``'s results.json, the studies' rows: a missing
    figure is NaN; ``reachable`` and ``finite`` missing are True, as every row those files
    hold is a motion the optimiser returned; ``physical`` missing is the limits report's or,
    without one, a finite ``energy_J``). ``reason`` is the row's ``reason_code``, else derived
    from the figures and the limits report; ``feasible`` is ``reason == 0``.

    Raises:
      JaxEnergyError: one line naming the key and what was expected.
    """
    if not isinstance(obj, dict):
        raise JaxEnergyError(f"results row: {describe(obj)}: expected an object")
    vals = {name: _figure_value(obj, keys) for name, keys in FIGURE_KEYS.items()}
    duration = _figure_value(obj, ("duration_s",))
    report = obj.get("limits")
    summary = None
    if report is not None:
        if not isinstance(report, dict):
            raise JaxEnergyError(f"results row: limits = {describe(report)}: expected an object or null")
        summary = limits_from_report(report, duration)
    flags = {name: _flag(obj[key], key) for name, key in _FLAG_KEYS.items() if key in obj}
    flags.setdefault("valid", True)
    flags.setdefault("finite", True)
    if "physical" not in flags:
        flags["physical"] = bool(summary.physical.ok) if summary is not None else math.isfinite(vals["energy"])
    rms = obj.get("rms_motor_torque_Nm")
    rms = None if rms is None else np.array([_val(v) for v in rms])
    with np.errstate(invalid="ignore"):
        fig = figures(**{k: np.float64(v) for k, v in vals.items()}, rms_motor_torque=rms,
                      **{k: np.bool_(v) for k, v in flags.items()}, limits=summary, xp=np)
    if "reason_code" in obj:  # the writer's own bitmask (a non-physical motion's energy_J is null)
        code = obj["reason_code"]
        if isinstance(code, bool) or not isinstance(code, int) or code < 0:
            raise JaxEnergyError(f"results row: reason_code = {describe(code)}: expected a non-negative integer")
        fig = fig.replace(reason=np.int32(code), feasible=np.bool_(code == 0))
    return fig


__all__ = ["atomic_write", "json_default", "dumps_json", "write_json", "CLAIMS", "REQUIRED_CLAIMS", "KINDS",
           "describe", "schema_problems", "Row", "parse_row", "load_rows",
           "REPORT_KEYS", "limits_report_dict", "active_constraints", "physical_text", "outcome", "violations_text", "format_limits",
           "SCHEMA_VERSION", "schema_version_problem", "results_document", "FIGURE_KEYS", "figures_to_json", "claims_of",
           "figures_from_json", "limits_from_report"]
