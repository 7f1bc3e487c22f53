"""Task files: tasks as hand-written TOML data, validated in Python before any tracing.

:func:`load_task` / :func:`loads_task` read a file, :func:`validate_task` applies the same rules
to a :class:`Task` built in Python, :func:`tool_table` reads a ``[tool]`` table; a violated rule
is a :class:`TaskError`, one line naming the file, the key, the value and what was expected. The
format: docs/internals.md, "Task files"; path kinds and speed laws: docs/model.md, "Tool paths".
Built-in task files ship in ``jaxenergy/tasks/`` (:func:`load_builtin`).
"""

from __future__ import annotations

import datetime
import math
import os
import tomllib
from importlib import resources

import numpy as np

from jaxenergy.errors import RobotError, TaskError
from jaxenergy.path import PATH_KINDS, SPEED_LAWS
from jaxenergy.profiles import expected_profiles, get_profile, is_profile
from jaxenergy.rotation import rpy_to_matrix
from jaxenergy.task import ANGLES, Task, corner_flags, symmetric_bounds
from jaxenergy.tool import NO_TOOL, Tool, validate_tool

MAX_DURATION = 1.0e4
"""Longest accepted task duration [s]."""
MAX_SAMPLES = 1_000_000
"""Most samples of the time grid (duration / dt + 1) a task may have."""
MAX_COORDINATE = 1.0e3
"""Largest accepted |coordinate| of a path point [m] (anything beyond is a typo, not a task)."""
MAX_NAME = 200
MAX_POINTS = 10_000
"""Most defining points of a path (a ``points`` file's rows)."""
MIN_SEGMENT = 1e-6
"""Shortest segment between consecutive points [m] (coincident points are an error)."""
SLERP_MAX_ANGLE = math.pi - 1e-6
"""Largest rotation [rad] between consecutive nominal points (a half turn has no unique slerp)."""
_KIND_KEYS = {
    "line": ("start", "end"),
    "polyline": ("points", "blend"),
    "arc": ("start", "via", "end"),
    "spline": ("points",),
    "points": ("file",),
}
_COMMON_PATH_KEYS = ("kind", "duration", "ramp", "law", "jerk_time")
DEFAULT_DT = 1.0e-3
N_JOINTS = 6

SECTIONS = {
    "path": ("kind", "start", "end", "duration", "ramp", "points", "blend", "via", "file", "law", "jerk_time"),
    "orientation": ("nominal", "nominal_points", "free", "bound", "lower", "upper"),
    "sampling": ("dt",),
    "ik": ("reference",),
}
REQUIRED_SECTIONS = ("path", "orientation")
TOP_KEYS = ("name",)

_EXPECTED_TOP = "expected the key name and the tables [path], [orientation], [sampling], [ik], [tool]"


# ---------------------------------------------------------------------------------------
# Formatting of values in messages (TOML-like, one line, ASCII, bounded length).


def _fmt(value, depth: int = 0) -> str:
    if depth > 4:
        return "..."
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, int):
        s = str(value) if abs(value) < 10**30 else f"<integer with {len(str(abs(value)))} digits>"
        return s
    if isinstance(value, str):
        return _quote(value if len(value) <= 60 else value[:57] + "...")
    if isinstance(value, (list, tuple)):
        items = [_fmt(v, depth + 1) for v in value[:8]]
        if len(value) > 8:
            items.append("...")
        return "[" + ", ".join(items) + "]"
    if isinstance(value, dict):
        items = [f"{_fmt_key(k)} = {_fmt(v, depth + 1)}" for k, v in list(value.items())[:6]]
        if len(value) > 6:
            items.append("...")
        return "{" + ", ".join(items) + "}"
    if isinstance(value, (datetime.date, datetime.time)):
        return value.isoformat()
    return _quote(repr(value))


format_value = _fmt
"""A value as a message shows it: TOML-like, one line, ASCII, bounded (also the drive files')."""


def _quote(s: str) -> str:
    """A TOML basic string (ASCII: every non-printable or non-ASCII character escaped)."""
    out = ['"']
    for ch in s:
        o = ord(ch)
        if ch == '"':
            out.append('\\"')
        elif ch == "\\":
            out.append("\\\\")
        elif 0x20 <= o < 0x7F:
            out.append(ch)
        elif o <= 0xFFFF:
            out.append(f"\\u{o:04X}")
        else:
            out.append(f"\\U{o:08X}")
    out.append('"')
    return "".join(out)


def _fmt_key(k) -> str:
    k = str(k)
    if k and len(k) <= 40 and all(c.isascii() and (c.isalnum() or c in "-_") for c in k):
        return k
    return _quote(k if len(k) <= 40 else k[:37] + "...")


def _num(x: float) -> str:
    """Short human form of a number in an expectation (``0.375``, ``4.7124``)."""
    return f"{x:.6g}"


# ---------------------------------------------------------------------------------------
# Where an error is: a file (TOML keys) or a Python Task (field names).


class _Where:
    """Labels of keys in messages: ``[path] duration`` (file) or ``duration`` (Task)."""

    def __init__(self, prefix: str, file: bool):
        self.prefix = prefix
        self.file = file

    _FIELD_SECTION = {"start": "path", "end": "path", "duration": "path", "ramp": "path",
                      "nominal": "orientation", "free": "orientation", "lower": "orientation",
                      "upper": "orientation", "bound": "orientation", "dt": "sampling",
                      "ik_reference": "ik", "name": None, "kind": "path", "points": "path", "blend": "path",
                      "via": "path", "file": "path", "law": "path", "jerk_time": "path",
                      "nominal_points": "orientation"}
    _FIELD_KEY = {"ik_reference": "reference"}

    def label(self, field: str, index=None) -> str:
        key = self._FIELD_KEY.get(field, field) if self.file else field
        section = self._FIELD_SECTION.get(field) if self.file else None
        s = f"[{section}] {key}" if section else key
        if index is not None:
            s += f"[{index}]"
            if field in ("nominal", "lower", "upper") and isinstance(index, int) and 0 <= index < 3:
                s += f" ({ANGLES[index]})"
        return s

    def fail(self, label: str, value, expected: str, has_value: bool = True):
        body = f"{label} = {_fmt(value)}" if has_value else label
        raise TaskError(f"{self.prefix}: {body}: {expected}")


# ---------------------------------------------------------------------------------------
# Typed readers of TOML values.


def is_number(x) -> bool:
    """A TOML or JSON number: an int or a float, not a bool."""
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _to_float(where: _Where, label: str, x, what: str) -> float:
    if not is_number(x):
        where.fail(label, x, f"expected {what}")
    try:
        f = float(x)
    except OverflowError:
        f = math.inf
    if not math.isfinite(f):
        where.fail(label, x, f"expected {what} (a finite number, not nan or inf)")
    return f


def _vector(where: _Where, field: str, x, n: int, what: str) -> tuple:
    label = where.label(field)
    if not isinstance(x, (list, tuple)) or len(x) != n:
        where.fail(label, x, f"expected a list of {n} {what}")
    item = {"coordinates [m]": "a coordinate [m]", "angles [rad]": "an angle [rad]",
            "joint angles [rad]": "a joint angle [rad]"}.get(what, "a number")
    return tuple(_to_float(where, where.label(field, i), v, item) for i, v in enumerate(x))


# ---------------------------------------------------------------------------------------
# Value rules shared by files and Python tasks.


def _check_values(where: _Where, task: Task) -> None:
    """Every value rule on a structurally sound task (floats and tuples of the right sizes)."""
    lab = where.label
    for field in ("start", "end") if task.kind == "line" else ():
        for i, v in enumerate(getattr(task, field)):
            if abs(v) > MAX_COORDINATE:
                where.fail(lab(field, i), v, f"expected a coordinate within +/- {MAX_COORDINATE:g} m")
    _check_path(where, task)
    T = task.duration
    if not T > 0:
        where.fail(lab("duration"), T, "expected a positive number of seconds")
    if T > MAX_DURATION:
        where.fail(lab("duration"), T, f"expected at most {MAX_DURATION:g} s")
    dt = task.dt
    if not 0 < dt < T:
        where.fail(lab("dt"), dt, f"expected 0 < dt < duration = {_num(T)} s")
    ratio = T / dt
    if not ratio <= MAX_SAMPLES - 1:
        where.fail(lab("dt"), dt, f"expected at most {MAX_SAMPLES} samples, i.e. dt >= duration / "
                                  f"{MAX_SAMPLES - 1} = {_num(T / (MAX_SAMPLES - 1))} s")
    ramp = task.ramp
    if not dt <= ramp <= 0.5 * T:
        where.fail(lab("ramp"), ramp, f"expected dt = {_num(dt)} <= ramp <= duration / 2 = {_num(0.5 * T)} s "
                                      "(the speed ramp must span a sample and fit twice in the motion)")
    if task.law == "double_s":
        jt = task.jerk_time
        if not 0.0 < jt <= 0.5 * ramp:
            where.fail(lab("jerk_time"), jt, f"expected 0 < jerk_time <= ramp / 2 = {_num(0.5 * ramp)} s "
                                             "(two jerk phases fit in the acceleration phase)")
    free = task.free
    for j, a in enumerate(free):
        if a not in ANGLES:
            where.fail(lab("free", j), a, 'expected one of "roll", "pitch", "yaw"')
        if a in free[:j]:
            where.fail(lab("free", j), a, "expected distinct angle names (duplicate)")
    for i, a in enumerate(ANGLES):
        lo, nom, up = task.lower[i], task.nominal[i], task.upper[i]
        if a not in free:
            for field, v in (("lower", lo), ("upper", up)):
                if v != nom:
                    where.fail(lab(field, i), v, f"{a} is not free: expected its nominal value {nom!r}")
            continue
        if lo > up:
            where.fail(lab("upper", i), up, f"expected upper >= lower = {_num(lo)} rad (bounds reversed)")
        if up - lo > 2.0 * math.pi + 1e-9:
            where.fail(lab("upper", i), up, f"expected upper - lower <= 2 pi (lower = {_num(lo)} rad)")
        if not lo <= nom <= up:
            where.fail(lab("nominal", i), nom, f"expected the nominal {a} within its bounds "
                                               f"[{_num(lo)}, {_num(up)}] rad")
    if not isinstance(task.name, str) or not task.name:
        where.fail(lab("name"), task.name, "expected a non-empty string")
    if len(task.name) > MAX_NAME:
        where.fail(lab("name"), task.name, f"expected at most {MAX_NAME} characters")
    if any(not ch.isprintable() for ch in task.name):
        where.fail(lab("name"), task.name, "expected printable characters only (no newline, tab or control)")


def _floats(p) -> list:
    return [float(x) for x in p]


def _fmt3(p) -> str:
    return "[" + ", ".join(_num(float(x)) for x in p) + "]"


def _check_path(where: _Where, task: Task) -> None:
    """Geometry rules of the path kinds (docs/model.md, "Tool paths")."""
    kind = task.kind
    if kind not in PATH_KINDS:
        where.fail(where.label("kind"), kind, f"expected one of {', '.join(map(repr, PATH_KINDS))}")
    if task.law not in SPEED_LAWS:
        where.fail(where.label("law"), task.law, f"expected one of {', '.join(map(repr, SPEED_LAWS))}")
    if kind == "line":
        if task.points:
            where.fail(where.label("points"), task.points, 'expected no points for kind = "line" (start, end)')
        _check_nominal_points(where, task, 2)
        return
    pts = np.asarray(task.points, dtype=float)
    label = where.label("points")
    if kind == "points" and task.source and where.file:
        label = f"[path] file = {_quote(task.source)}: points"
    least = {"arc": 3, "polyline": 2, "spline": 2, "points": 2}[kind]
    if pts.ndim != 2 or pts.shape[1] != 3 or not least <= pts.shape[0] <= MAX_POINTS:
        where.fail(label, task.points, f"expected {least} to {MAX_POINTS} points [x, y, z] [m]")
    if kind == "arc" and pts.shape[0] != 3:
        where.fail(label, task.points, "expected 3 points (start, via, end)")
    if not np.all(np.isfinite(pts)) or np.max(np.abs(pts)) > MAX_COORDINATE:
        i, j = np.argwhere(~(np.abs(pts) <= MAX_COORDINATE))[0]
        where.fail(f"{label}[{i}][{j}]", float(pts[i, j]), f"expected a finite coordinate within +/- "
                                                          f"{MAX_COORDINATE:g} m")
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    if kind == "arc":
        u, w = pts[1] - pts[0], pts[2] - pts[0]
        names = ("start", "via", "end")
        for a, b in ((0, 1), (1, 2), (0, 2)):
            if np.linalg.norm(pts[b] - pts[a]) < MIN_SEGMENT:
                where.fail(where.label(names[b]), _floats(pts[b]),
                           f"expected a point distinct from {names[a]} = {_fmt3(pts[a])} (coincident)")
        if np.linalg.norm(np.cross(u, w)) < 1e-9 * np.linalg.norm(u) * np.linalg.norm(w):
            where.fail(where.label("via"), _floats(pts[1]), f"expected a via point off the line through start = "
                                                         f"{_fmt3(pts[0])} and end = {_fmt3(pts[2])} (collinear: "
                                                         "no circle)")
        _check_nominal_points(where, task, 3)
        return
    k = int(np.argmin(seg))
    if seg[k] < MIN_SEGMENT:
        where.fail(f"{label}[{k + 1}]", _floats(pts[k + 1]), f"expected a point at least {MIN_SEGMENT:g} m from "
                                                         f"points[{k}] = {_fmt3(pts[k])} (coincident)")
    if kind == "polyline":
        u = np.diff(pts, axis=0) / seg[:, None]
        phi = np.arccos(np.clip(np.sum(u[:-1] * u[1:], axis=1), -1.0, 1.0))
        blend = task.blend
        corners = corner_flags(kind, task.points)
        if any(corners) and not blend > 0.0:
            where.fail(where.label("blend"), blend, "expected a blend radius > 0 [m] (the polyline has inner "
                                                    "corners: a corner without a blend stops the tool)")
        if blend < 0.0:
            where.fail(where.label("blend"), blend, "expected a blend radius >= 0 [m]")
        for c in range(len(phi)):
            if phi[c] > math.pi - 1e-9:
                where.fail(f"{label}[{c + 1}]", _floats(pts[c + 1]), f"corner {c + 1} reverses the path (turning "
                                                                   "angle pi): expected a corner that turns by less "
                                                                   "than pi")
            if corners[c]:
                half = 0.5 * min(seg[c], seg[c + 1])
                if blend > half * (1 + 1e-12):
                    where.fail(where.label("blend"), blend,
                               f"at corner {c + 1} (points[{c + 1}] = {_fmt3(pts[c + 1])}) expected a blend at most "
                               f"half of each adjacent segment, {_num(half)} m (blends would overlap)")
    _check_nominal_points(where, task, pts.shape[0])


def _check_nominal_points(where: _Where, task: Task, count: int) -> None:
    nps = task.nominal_points
    if not nps:
        return
    label = where.label("nominal_points")
    arr = np.asarray(nps, dtype=float)
    if arr.ndim != 2 or arr.shape != (count, 3):
        where.fail(label, nps, f"expected {count} orientations [roll, pitch, yaw] [rad], one per defining point "
                               f"of the {task.kind}")
    if not np.all(np.isfinite(arr)):
        where.fail(label, nps, "expected finite angles [rad]")
    if tuple(float(x) for x in arr[0]) != tuple(float(x) for x in task.nominal):
        where.fail(where.label("nominal"), task.nominal, f"expected the first nominal point {_fmt3(arr[0])} "
                                                         "(nominal_points set the nominal orientation)")
    Rs = [np.asarray(rpy_to_matrix(np.asarray(r))) for r in arr]
    for k in range(count - 1):
        c = 0.5 * (np.trace(Rs[k].T @ Rs[k + 1]) - 1.0)
        if np.arccos(np.clip(c, -1.0, 1.0)) > SLERP_MAX_ANGLE:
            where.fail(f"{label}[{k + 1}]", _floats(arr[k + 1]), f"expected an orientation less than a half turn "
                                                             f"from nominal_points[{k}] (a half turn has no unique "
                                                             "interpolation)")


def validate_task(task: Task) -> Task:
    """Check a :class:`Task` built in Python against the task-file rules; returns it.

    Raises:
      TaskError: ``task 'name': field = value: expected ...`` for the first violation.
    """
    name = getattr(task, "name", "task")
    where = _Where(f"task {name!r}" if isinstance(name, str) else "task", file=False)
    if not isinstance(task, Task):
        raise TaskError(f"task = {_fmt(task)}: expected a jaxenergy.task.Task")
    for field, n in (("start", 3), ("end", 3), ("nominal", 3), ("lower", 3), ("upper", 3),
                     ("ik_reference", N_JOINTS)):
        _vector(where, field, getattr(task, field), n, "numbers")
    for field in ("duration", "ramp", "dt"):
        _to_float(where, field, getattr(task, field), "a finite number")
    if not isinstance(task.free, tuple) or not all(isinstance(a, str) for a in task.free):
        where.fail("free", task.free, "expected a tuple of angle names")
    if not isinstance(name, str):
        where.fail("name", name, "expected a non-empty string")
    _check_values(where, task)
    return task


# ---------------------------------------------------------------------------------------
# Loading.


def _table(where: _Where, doc: dict, section: str, required: bool) -> dict:
    if section not in doc:
        if required:
            keys = ", ".join(SECTIONS[section])
            where.fail(f"[{section}]", None, f"missing table, expected [{section}] with {keys}", has_value=False)
        return {}
    value = doc[section]
    if not isinstance(value, dict):
        where.fail(section, value, f"expected a table [{section}] with keys {', '.join(SECTIONS[section])}")
    for key, v in value.items():
        if key not in SECTIONS[section]:
            where.fail(f"[{section}] {_fmt_key(key)}", v,
                       f"unknown key, expected one of {', '.join(SECTIONS[section])}")
    return value


def _required(where: _Where, table: dict, section: str, key: str, expected: str):
    if key not in table:
        where.fail(f"[{section}] {key}", None, f"missing, expected {expected}", has_value=False)
    return table[key]


def _free(where: _Where, x) -> tuple:
    label = where.label("free")
    if not isinstance(x, list):
        where.fail(label, x, 'expected a list of angle names, e.g. ["pitch", "yaw"]')
    if len(x) > 3:
        where.fail(label, x, 'expected at most 3 distinct names of "roll", "pitch", "yaw"')
    out = []
    for j, a in enumerate(x):
        if not isinstance(a, str) or a not in ANGLES:
            where.fail(where.label("free", j), a, 'expected one of "roll", "pitch", "yaw"')
        if a in out:
            where.fail(where.label("free", j), a, "expected distinct angle names (duplicate)")
        out.append(a)
    return tuple(out)


def _bounds(where: _Where, table: dict, nominal: tuple, free: tuple):
    """(lower, upper) from ``bound`` (number or table) or ``lower``/``upper`` lists."""
    has_bound = "bound" in table
    has_lu = "lower" in table or "upper" in table
    if has_bound and has_lu:
        where.fail("[orientation] bound", table["bound"], "expected either bound or lower and upper, not both")
    if has_lu:
        for key in ("lower", "upper"):
            if key not in table:
                other = "upper" if key == "lower" else "lower"
                where.fail(f"[orientation] {key}", None,
                           f"missing, expected it together with {other} (a list of 3 angles [rad])", has_value=False)
        lower = _vector(where, "lower", table["lower"], 3, "angles [rad]")
        upper = _vector(where, "upper", table["upper"], 3, "angles [rad]")
        return lower, upper
    if not has_bound:
        if free:
            where.fail("[orientation] bound", None,
                       "missing, expected bound = <angle [rad]> (either side of nominal) or lower and upper",
                       has_value=False)
        return tuple(nominal), tuple(nominal)
    bound = table["bound"]
    expected = "expected an angle 0 <= bound <= pi [rad]"
    if isinstance(bound, dict):
        per = {}
        for key, v in bound.items():
            if key not in free:
                where.fail(f"[orientation] bound.{_fmt_key(key)}", v,
                           f"not a free angle, expected keys {', '.join(free) or '(none: free is empty)'}")
            per[key] = _to_float(where, f"[orientation] bound.{key}", v, "an angle 0 <= bound <= pi [rad]")
            if not 0.0 <= per[key] <= math.pi:
                where.fail(f"[orientation] bound.{key}", v, expected)
        for a in free:
            if a not in per:
                where.fail(f"[orientation] bound.{a}", None, "missing, expected one bound per free angle",
                           has_value=False)
        lower, upper = [], []
        for a, n in zip(ANGLES, nominal):
            b = per.get(a, 0.0)
            lower.append(n - b if a in free else n)
            upper.append(n + b if a in free else n)
        return tuple(lower), tuple(upper)
    b = _to_float(where, "[orientation] bound", bound, "an angle 0 <= bound <= pi [rad] or a table per free angle")
    if not 0.0 <= b <= math.pi:
        where.fail("[orientation] bound", bound, expected)
    return symmetric_bounds(nominal, free, b)


def _name_from(source: str) -> str:
    base = os.path.basename(source)
    stem = base[:-5] if base.lower().endswith(".toml") else base
    stem = "".join(ch for ch in stem if ch.isprintable())[:MAX_NAME]
    return stem or "task"


def loads_task(text: str, source: str = "<string>", default_name: str | None = None, base_dir=None) -> Task:
    """Parse and validate a task file's text.

    Args:
      text: TOML text.
      source: name used in error messages (the path for files).
      default_name: task name when the file has no ``name`` key (default: the stem of
        ``source``, ``"task"`` for ``"<string>"``).
      base_dir: folder that a ``points`` path's ``file`` is relative to (default: the folder
        of ``source``; the working directory for ``"<string>"``).

    Raises:
      TaskError: one line naming the source, key, value and the expectation.
    """
    where = _Where(f"task file {source}", file=True)
    if not isinstance(text, str):
        raise TaskError(f"task file {source}: expected TOML text, got {type(text).__name__}")
    try:
        doc = tomllib.loads(text)
    except RecursionError:
        raise TaskError(f"task file {source}: invalid TOML: nested too deeply") from None
    except ValueError as e:  # TOMLDecodeError, and int() limits inside tomllib
        msg = " ".join(str(e).split())
        raise TaskError(f"task file {source}: invalid TOML: {msg}") from None
    for key, v in doc.items():
        if key not in SECTIONS and key not in TOP_KEYS and key != TOOL_SECTION:
            kind = "table" if isinstance(v, dict) else "key"
            label = f"[{_fmt_key(key)}]" if isinstance(v, dict) else _fmt_key(key)
            where.fail(label, v, f"unknown {kind}, {_EXPECTED_TOP}", has_value=not isinstance(v, dict))
    if "name" in doc:
        name = doc["name"]
        if not isinstance(name, str):
            where.fail("name", name, "expected a non-empty string")
    else:
        name = default_name if default_name is not None else ("task" if source == "<string>" else _name_from(source))

    path = _table(where, doc, "path", True)
    geo = _path_geometry(where, path, source, base_dir)
    start, end = geo["start"], geo["end"]
    duration = _to_float(where, "[path] duration",
                         _required(where, path, "path", "duration", "a positive number of seconds"),
                         "a positive number of seconds")
    ramp = _to_float(where, "[path] ramp", _required(where, path, "path", "ramp", "the speed ramp time [s]"),
                     "the speed ramp time [s] (a number)")

    law, jerk_time = "trapezoid", 0.0
    if "law" in path:
        law = path["law"]
        if not isinstance(law, str) or law not in SPEED_LAWS:
            where.fail("[path] law", law, f"expected one of {', '.join(map(_quote, SPEED_LAWS))}")
    if law == "double_s":
        jerk_time = _to_float(where, "[path] jerk_time",
                              _required(where, path, "path", "jerk_time", 'the jerk phase [s] of law = "double_s"'),
                              "the jerk phase [s] (a number)")
    elif "jerk_time" in path:
        where.fail("[path] jerk_time", path["jerk_time"], 'expected it only with law = "double_s"')

    orient = _table(where, doc, "orientation", True)
    count = len(geo["points"]) if geo["kind"] != "line" else 2
    nominal_points = geo.pop("nominal_points", ())
    if "nominal_points" in orient:
        if nominal_points:
            where.fail("[orientation] nominal_points", orient["nominal_points"],
                       f"expected either nominal_points or the roll, pitch, yaw columns of {geo['source']}, not both")
        nominal_points = _point_list(where, "nominal_points", orient["nominal_points"], count, count,
                                     "orientations [roll, pitch, yaw] [rad]", f"one per defining point of the "
                                     f"{geo['kind']}")
    if nominal_points:
        if "nominal" in orient:
            where.fail("[orientation] nominal", orient["nominal"],
                       "expected either nominal or nominal_points, not both")
        nominal = tuple(nominal_points[0])
    else:
        nominal = _vector(where, "nominal", _required(where, orient, "orientation", "nominal",
                                                      "[roll, pitch, yaw] [rad] (or nominal_points)"), 3,
                          "angles [rad]")
    free = _free(where, _required(where, orient, "orientation", "free",
                                  'a list of free angle names, e.g. ["pitch", "yaw"] (or [])'))
    lower, upper = _bounds(where, orient, nominal, free)

    sampling = _table(where, doc, "sampling", False)
    dt = DEFAULT_DT
    if "dt" in sampling:
        dt = _to_float(where, "[sampling] dt", sampling["dt"], "a sampling step [s] (a number)")

    ik = _table(where, doc, "ik", False)
    reference = (0.0,) * N_JOINTS
    if "reference" in ik:
        reference = _vector(where, "ik_reference", ik["reference"], N_JOINTS, "joint angles [rad]")

    extra = {} if geo["kind"] == "line" else dict(kind=geo["kind"], points=geo["points"], blend=geo["blend"],
                                                  source=geo["source"])
    if law != "trapezoid":
        extra.update(law=law, jerk_time=jerk_time)
    if nominal_points:
        extra["nominal_points"] = nominal_points
    task = Task(start=start, end=end, duration=duration, ramp=ramp, nominal=nominal, free=free,
                lower=lower, upper=upper, dt=dt, ik_reference=reference, name=name, **extra)
    _check_values(where, task)
    tool_table(where.prefix, doc)  # validated with the task; read by load_tool
    return task


def _point_list(where: _Where, field: str, x, least: int, most: int, what: str, why: str = "") -> tuple:
    """A list of [a, b, c] rows (least..most of them) as a tuple of 3-tuples of floats."""
    label = where.label(field)
    count = f"{least}" if least == most else f"{least} to {most}"
    if not isinstance(x, list) or not least <= len(x) <= most:
        where.fail(label, x, f"expected a list of {count} {what}" + (f" ({why})" if why else ""))
    rows = []
    for k, row in enumerate(x):
        if not isinstance(row, list) or len(row) != 3:
            where.fail(f"{label}[{k}]", row, f"expected a list of 3 numbers ({what})")
        rows.append(tuple(_to_float(where, f"{label}[{k}][{i}]", v, "a number") for i, v in enumerate(row)))
    return tuple(rows)


def _path_geometry(where: _Where, path: dict, source: str, base_dir) -> dict:
    """kind, start, end, points, blend (and a points file's nominal_points) of a [path] table."""
    kind = path.get("kind", "line")
    if not isinstance(kind, str) or kind not in PATH_KINDS:
        where.fail("[path] kind", kind, f"expected one of {', '.join(map(_quote, PATH_KINDS))}")
    allowed = _KIND_KEYS[kind] + _COMMON_PATH_KEYS
    for key, v in path.items():
        if key not in allowed:
            keys = ", ".join(_KIND_KEYS[kind])
            where.fail(f"[path] {key}", v, f"not a key of kind = {_quote(kind)}, expected {keys} (and duration, "
                                           "ramp, law, jerk_time)")
    geo = dict(kind=kind, points=(), blend=0.0, source="")
    if kind in ("line", "arc"):
        need = "a list of 3 coordinates [m]"
        pts = tuple(_vector(where, k, _required(where, path, "path", k, need), 3, "coordinates [m]")
                    for k in _KIND_KEYS[kind])
        if kind == "arc":
            geo["points"] = pts
        return dict(geo, start=pts[0], end=pts[-1])
    if kind == "points":
        points, nominal_points, src = _read_points_file(where, path, source, base_dir)
        geo.update(points=points, source=src, nominal_points=nominal_points)
    else:
        points = _point_list(where, "points", _required(where, path, "path", "points",
                                                        "a list of points [[x, y, z], ...] [m]"),
                             2, MAX_POINTS, "points [x, y, z] [m]")
        geo["points"] = points
        if kind == "polyline" and "blend" in path:
            geo["blend"] = _to_float(where, "[path] blend", path["blend"], "a blend radius [m] (a number)")
    if len(points) == 2 and kind in ("polyline", "spline"):  # two points: the line, bit for bit
        return dict(kind="line", points=(), blend=0.0, source="", start=points[0], end=points[1])
    return dict(geo, start=points[0], end=points[-1])


_CSV_COLUMNS = ("x", "y", "z", "roll", "pitch", "yaw")


def _read_points_file(where: _Where, path: dict, source: str, base_dir):
    """Points (and optional roll, pitch, yaw per row) of a ``points`` path's CSV file."""
    name = _required(where, path, "path", "file", 'the CSV file of the points, e.g. "seam.csv"')
    if not isinstance(name, str) or not name.strip():
        where.fail("[path] file", name, "expected the name of a CSV file (a string), relative to the task file")
    if base_dir is None:
        base_dir = os.path.dirname(source) if source != "<string>" else os.getcwd()
    full = os.path.join(base_dir, name)
    lab = f"[path] file = {_quote(name)}"
    try:
        with open(full, "rb") as f:
            raw = f.read(64 * 1024 * 1024 + 1)
    except FileNotFoundError:
        where.fail(lab, None, f"not found (looked for {full}; the path is relative to the task file)", has_value=False)
    except IsADirectoryError:
        where.fail(lab, None, "is a directory, expected a CSV file of x, y, z rows", has_value=False)
    except OSError as e:
        where.fail(lab, None, f"cannot be read: {e.strerror or e}", has_value=False)
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        where.fail(lab, None, f"byte {e.start} is not UTF-8: expected a UTF-8 CSV file", has_value=False)
    rows = [(n + 1, line.strip()) for n, line in enumerate(text.splitlines())]
    rows = [(n, line) for n, line in rows if line and not line.startswith("#")]
    if not rows:
        where.fail(lab, None, "is empty: expected rows of x, y, z [m] (header optional)", has_value=False)
    cells = [(n, [c.strip() for c in line.split(",")]) for n, line in rows]
    ncol = len(cells[0][1])
    header = None
    first = cells[0][1]
    if not all(_is_float_text(c) for c in first):
        header = [c.lower() for c in first]
        if tuple(header) not in (_CSV_COLUMNS[:3], _CSV_COLUMNS):
            where.fail(f"{lab} line {cells[0][0]}", ",".join(first)[:60],
                       "expected the header x,y,z or x,y,z,roll,pitch,yaw (or no header)")
        cells = cells[1:]
    if ncol not in (3, 6):
        where.fail(f"{lab} line {cells[0][0] if header is None else rows[0][0]}", ",".join(first)[:60],
                   "expected 3 columns x, y, z [m] or 6 with roll, pitch, yaw [rad]")
    if not 2 <= len(cells) <= MAX_POINTS:
        where.fail(lab, None, f"has {len(cells)} data rows: expected 2 to {MAX_POINTS} rows of x, y, z [m]",
                   has_value=False)
    values = []
    for n, row in cells:
        if len(row) != ncol:
            where.fail(f"{lab} line {n}", ",".join(row)[:60], f"expected {ncol} comma-separated numbers")
        for c in row:
            if not (_is_float_text(c) and math.isfinite(float(c))):
                where.fail(f"{lab} line {n}", c[:60], "expected a finite number")
        values.append(tuple(float(c) for c in row))
    points = tuple(v[:3] for v in values)
    nominal_points = tuple(v[3:] for v in values) if ncol == 6 else ()
    return points, nominal_points, name


def _is_float_text(c: str) -> bool:
    try:
        float(c)
    except ValueError:
        return False
    return True


def load_task(path) -> Task:
    """Read and validate a TOML task file (see the module docstring for the format).

    Raises:
      TaskError: unreadable file, invalid TOML or any rule violated (one line).
    """
    source = os.fspath(path)
    text = _read_toml_text(source, "task", "not found (expected a TOML task file or a built-in name: "
                           f"{', '.join(builtin_task_names())})")
    return loads_task(text, source=source, default_name=_name_from(source))


def _read_toml_text(source: str, kind: str, not_found: str | None = None) -> str:
    """The text of the UTF-8 ``kind`` file ``source``, or a one-line TaskError; ``not_found``:
    what a missing file is told (None: as any file that cannot be read)."""
    try:
        with open(source, "rb") as f:
            return f.read().decode("utf-8")
    except FileNotFoundError as e:
        why = not_found or f"cannot be read: {e.strerror or e}"
    except IsADirectoryError:
        why = f"is a directory, expected a TOML {kind} file"
    except OSError as e:
        why = f"cannot be read: {e.strerror or e}"
    except UnicodeDecodeError as e:
        why = f"byte {e.start} is not UTF-8: expected a UTF-8 TOML file"
    raise TaskError(f"{kind} file {source}: {why}")


# ---------------------------------------------------------------------------------------
# Profile parameters (command-line ``--params``, optimiser starts).

BOUND_SLACK = 1e-9
"""Parameters may exceed the task's bounds by this much [rad] (typed-in rounding)."""


def param_names(task: Task, kind: str) -> list:
    """Names of the parameters of profile ``kind`` on ``task``, e.g. ``pitch0, pitch_f, ...``."""
    if kind == "none":
        return []
    k = get_profile(kind).n_params
    suffix = {1: ("",), 2: ("0", "_f")}.get(k, tuple(f"[{j}]" for j in range(k)))
    return [f"{a}{sfx}" for a in task.free for sfx in suffix]


def check_profile_name(kind) -> str:
    """The profile name if it exists (``none`` or a registered family), else :class:`TaskError`."""
    if not isinstance(kind, str) or (kind != "none" and not is_profile(kind)):
        raise TaskError(f"profile {_fmt(kind)}: unknown, expected {expected_profiles()}")
    return kind


def check_profile_params(task: Task, kind: str, params, check_bounds: bool = True) -> list:
    """Validate a profile name and its parameter vector in Python (before tracing).

    Checks: the profile exists; the count is ``n_params(task, kind)``; every value is a
    finite number; with ``check_bounds``, every value lies within the bounds of its angle
    (``task.lower/upper``, slack :data:`BOUND_SLACK`).

    Returns:
      the parameters as a list of floats.

    Raises:
      TaskError: one line naming the profile, the parameter (index and name), its value and
        the expectation.
    """
    check_profile_name(kind)
    names = param_names(task, kind)
    where = f"profile {kind!r} on task {task.name!r}"
    try:
        values = list(params)
    except TypeError:
        raise TaskError(f"{where}: params = {_fmt(params)}: expected a list of numbers") from None
    if len(values) != len(names):
        if not names:
            raise TaskError(f"{where}: params = {_fmt(values)}: expected no values (profile 'none' keeps the "
                            f"nominal orientation), got {len(values)}")
        free = ", ".join(task.free)
        raise TaskError(f"{where}: params = {_fmt(values)}: expected {len(names)} values [{', '.join(names)}] "
                        f"[rad] (free angles: {free}), got {len(values)}")
    out = []
    k = len(names) // max(len(task.free), 1)
    for j, (v, name) in enumerate(zip(values, names)):
        label = f"{where}: params[{j}] ({name})"
        try:
            is_num = not isinstance(v, (bool, str)) and math.isfinite(float(v))
        except (TypeError, ValueError, OverflowError):
            is_num = False
        if not is_num:
            raise TaskError(f"{label} = {_fmt(v)}: expected a finite angle [rad]")
        x = float(v)
        if check_bounds:
            i = task.free_index[j // k]
            lo, up = task.lower[i], task.upper[i]
            if not lo - BOUND_SLACK <= x <= up + BOUND_SLACK:
                raise TaskError(f"{label} = {x!r}: expected within the bounds of {ANGLES[i]} "
                                f"[{lo:.6g}, {up:.6g}] rad")
        out.append(x)
    return out


# ---------------------------------------------------------------------------------------
# Writing.


def _toml_float(x: float) -> str:
    s = repr(float(x))
    return s if ("." in s or "e" in s or "n" in s) else s + ".0"


def _toml_list(xs) -> str:
    return "[" + ", ".join(_toml_float(x) for x in xs) + "]"


def task_to_toml(task: Task) -> str:
    """The task as TOML text that :func:`loads_task` reads back to an equal (==) task.

    Symmetric bounds are written as ``bound``, others as ``lower``/``upper`` lists. A ``points``
    path is written as a ``spline`` with its points inline (the file's name is not kept).
    """
    validate_task(task)
    kind = "spline" if task.kind == "points" else task.kind
    if kind == "line":
        geometry = [f"start = {_toml_list(task.start)}", f"end = {_toml_list(task.end)}"]
    elif kind == "arc":
        geometry = ['kind = "arc"', f"start = {_toml_list(task.points[0])}", f"via = {_toml_list(task.points[1])}",
                    f"end = {_toml_list(task.points[2])}"]
    else:
        geometry = [f"kind = {_quote(kind)}", "points = [" + ", ".join(_toml_list(p) for p in task.points) + "]"]
        if kind == "polyline":
            geometry.append(f"blend = {_toml_float(task.blend)}")
    timing = [f"duration = {_toml_float(task.duration)}", f"ramp = {_toml_float(task.ramp)}"]
    if task.law != "trapezoid":
        timing += [f"law = {_quote(task.law)}", f"jerk_time = {_toml_float(task.jerk_time)}"]
    nominal = (["nominal_points = [" + ", ".join(_toml_list(p) for p in task.nominal_points) + "]"]
               if task.nominal_points else [f"nominal = {_toml_list(task.nominal)}"])
    lines = [f"name = {_quote(task.name)}", "", "[path]", *geometry, *timing, "",
             "[orientation]  # [roll, pitch, yaw], R = Rx(yaw) Ry(pitch) Rz(roll)", *nominal,
             "free = [" + ", ".join(_quote(a) for a in task.free) + "]"]
    if task.free:
        i = task.free_index[0]
        b = task.upper[i] - task.nominal[i]
        if 0.0 <= b <= math.pi and symmetric_bounds(task.nominal, task.free, b) == (task.lower, task.upper):
            lines.append(f"bound = {_toml_float(b)}  # either side of nominal")
        else:
            lines += [f"lower = {_toml_list(task.lower)}", f"upper = {_toml_list(task.upper)}"]
    lines += ["", "[sampling]", f"dt = {_toml_float(task.dt)}", "", "[ik]",
              f"reference = {_toml_list(task.ik_reference)}  # branch nearest this at t = 0", ""]
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------
# Built-in task files (package data).


def builtin_task_names() -> tuple:
    """Names of the task files shipped in ``jaxenergy/tasks/`` (sorted)."""
    try:
        files = resources.files("jaxenergy").joinpath("tasks").iterdir()
        return tuple(sorted(f.name[:-5] for f in files if f.name.endswith(".toml")))
    except (FileNotFoundError, NotADirectoryError):
        return ()


def load_builtin(name: str) -> Task:
    """Load a shipped task file by name (e.g. ``"paper-tc2-as-printed"``)."""
    if name not in builtin_task_names():
        raise TaskError(f"built-in task {name!r}: unknown, expected one of {', '.join(builtin_task_names())}")
    ref = resources.files("jaxenergy").joinpath("tasks", f"{name}.toml")
    return loads_task(ref.read_text(encoding="utf-8"), source=f"{name}.toml (built-in)", default_name=name)


def resolve_task(spec: str) -> Task:
    """The task a user names: a built-in task name (:func:`builtin_task_names`) or the path of
    a TOML task file, validated.

    Raises:
      TaskError: unknown name, unreadable file or any rule of the format violated (one line).
    """
    if spec in builtin_task_names():
        return load_builtin(spec)
    return load_task(spec)


def paper_tc1() -> Task:
    """Test case 1 of the paper (Section 4.1): the built-in file ``paper-tc1.toml``."""
    return load_builtin("paper-tc1")


def paper_tc2() -> Task:
    """Test case 2 of the paper (Section 4.2, y = 0.3 m): the built-in file ``paper-tc2.toml``."""
    return load_builtin("paper-tc2")


# ---------------------------------------------------------------------------------------
# The [tool] table (a task file's, or a tool file's: --tool FILE).

TOOL_SECTION = "tool"
TOOL_KEYS = {"tcp": 6, "payload": 0, "payload_com": 3, "payload_inertia": 6}
_TOOL_WHAT = {"tcp": "[x, y, z, rx, ry, rz] ([m], rotation vector [rad])", "payload": "a mass [kg] >= 0",
              "payload_com": "[x, y, z] [m]", "payload_inertia": "[Ixx, Iyy, Izz, Ixy, Ixz, Iyz] [kg m^2]"}


def tool_table(prefix: str, doc: dict):
    """The :class:`jaxenergy.tool.Tool` of a parsed TOML document's ``[tool]`` table, None if absent.

    Raises:
      TaskError: one line ``<prefix>: [tool] <key> = <value>: expected ...`` (unknown key, a
        wrong type or length, a non-finite number, a negative mass, a non-PSD inertia).
    """
    if TOOL_SECTION not in doc:
        return None
    where = _Where(prefix, file=True)
    table = doc[TOOL_SECTION]
    if not isinstance(table, dict):
        where.fail(TOOL_SECTION, table, f"expected a table [tool] with keys {', '.join(TOOL_KEYS)}")
    values = {}
    for key, v in table.items():
        if key not in TOOL_KEYS:
            where.fail(f"[tool] {_fmt_key(key)}", v, f"unknown key, expected one of {', '.join(TOOL_KEYS)}")
        n, label = TOOL_KEYS[key], f"[tool] {key}"
        if n == 0:
            values[key] = _to_float(where, label, v, _TOOL_WHAT[key])
            continue
        if not isinstance(v, list) or len(v) != n:
            where.fail(label, v, f"expected a list of {n} numbers {_TOOL_WHAT[key]}")
        values[key] = tuple(_to_float(where, f"{label}[{i}]", x, "a number") for i, x in enumerate(v))
    tool = Tool(**values)
    try:
        validate_tool(tool, where=f"{prefix}: [tool]")
    except RobotError as e:
        raise TaskError(str(e)) from None
    return tool


def loads_tool(text: str, source: str = "<string>"):
    """The tool of a TOML text: its ``[tool]`` table (a task file or a tool file), None if absent.

    A tool file may hold the ``[tool]`` table alone, or its keys at the top level.
    """
    prefix = f"tool file {source}"
    try:
        doc = tomllib.loads(text)
    except (RecursionError, ValueError) as e:
        raise TaskError(f"{prefix}: invalid TOML: {' '.join(str(e).split())}") from None
    if TOOL_SECTION not in doc and doc and all(k in TOOL_KEYS for k in doc):
        doc = {TOOL_SECTION: doc}
    return tool_table(prefix, doc)


def load_tool(path):
    """The tool of a TOML file (:func:`loads_tool`); a file without one is an error.

    Raises:
      TaskError: unreadable, not UTF-8, invalid TOML, no tool or any rule violated (one line).
    """
    source = os.fspath(path)
    tool = loads_tool(_read_toml_text(source, "tool"), source)
    if tool is None:
        raise TaskError(f"tool file {source}: no [tool] table, expected [tool] with keys {', '.join(TOOL_KEYS)}")
    return tool


def resolve_tool(task_spec: str, tool_file=None):
    """The tool of a run: ``--tool FILE`` when given, else the task file's ``[tool]`` table,
    else the bare flange (:data:`jaxenergy.tool.NO_TOOL`)."""
    if tool_file is not None:
        return load_tool(tool_file)
    if task_spec in builtin_task_names():
        ref = resources.files("jaxenergy").joinpath("tasks", f"{task_spec}.toml")
        tool = loads_tool(ref.read_text(encoding="utf-8"), f"{task_spec}.toml (built-in)")
    else:
        load_task(task_spec)  # the task file's own errors first, with its name
        with open(os.fspath(task_spec), "rb") as f:
            tool = loads_tool(f.read().decode("utf-8"), os.fspath(task_spec))
    return NO_TOOL if tool is None else tool


__all__ = ["load_task", "loads_task", "task_to_toml", "validate_task", "check_profile_params", "check_profile_name",
           "param_names", "builtin_task_names", "load_builtin", "resolve_task", "paper_tc1", "paper_tc2",
           "MAX_DURATION", "MAX_SAMPLES", "MAX_COORDINATE", "DEFAULT_DT", "format_value", "is_number"]
