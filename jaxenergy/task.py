"""Functionally redundant tasks: a tool path in time plus the free orientation angles.

A :class:`Task` is data. It is a pytree: its geometry and timing (start, end or the path's
points and blend, duration, ramp, jerk time, nominal orientation(s), angle bounds, sampling
step, IK reference) are leaves, so a
compiled function takes a task as an ordinary argument, one compiled kernel serves every
task of the same *shape*, a batch of tasks can be stacked (:func:`stack_tasks`) and
evaluated under ``jax.vmap``, and ``jax.grad`` reaches the task's scalars. Static (the
pytree's structure) is only what fixes shapes: the free angles, the number of samples, the
path kind and speed law, the number of points and which polyline corners are blended.
The name is a label outside the pytree: a task rebuilt from its leaves (inside ``jit``,
``vmap`` or ``tree_map``) is named ``""``.

Tasks are read from TOML files (:mod:`jaxenergy.taskfile`, which also validates tasks built
in Python); the paper's two test cases are the built-in files ``jaxenergy/tasks/*.toml``.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from jaxenergy import programs
from jaxenergy.errors import TaskError
from jaxenergy.path import build_tables

ANGLES = ("roll", "pitch", "yaw")

_DATA_FIELDS = ("start", "end", "duration", "ramp", "nominal", "lower", "upper", "dt", "ik_reference")
_POINT_FIELDS = ("points", "nominal_points")
_LABELS = ("name", "source")
COLLINEAR_ANGLE = 1e-9
"""A polyline corner turning by less than this [rad] is collinear: no blend arc."""


def corner_flags(kind, points) -> tuple:
    """Static flags of a polyline's inner corners: True where the corner carries a blend arc."""
    if kind != "polyline" or len(points) < 3:
        return ()
    try:
        P = np.asarray(points, dtype=float)
    except (TypeError, ValueError, jax.errors.TracerArrayConversionError):
        return (True,) * (len(points) - 2)
    d = np.diff(P, axis=0)
    n = np.linalg.norm(d, axis=1)
    if not np.all(n > 0):
        return (True,) * (len(points) - 2)
    u = d / n[:, None]
    cos = np.clip(np.sum(u[:-1] * u[1:], axis=1), -1.0, 1.0)
    return tuple(bool(np.arccos(c) > COLLINEAR_ANGLE) for c in cos)


def path_tables(kind, points, blend, corners) -> tuple:
    """The derived leaves of a path other than a line (:func:`jaxenergy.path.build_tables`),
    kept in the cache folder where one is on and the inputs are concrete (the same bits)."""
    least = {"polyline": 2, "arc": 3, "spline": 3, "points": 3}.get(kind)
    if least is None or len(points) < least or (kind == "arc" and len(points) != 3):
        return ()
    key = _tables_key(kind, points, blend, corners)
    if key is None or programs.cache_dir() is None:
        return _built_tables(kind, points, blend, corners)
    # concrete inputs and a cache folder: the tables a process built before for them, bit for bit
    # (built here op by op, some 50-90 small compilations, 1-4 s: the whole of a warm command's
    # compiling for a task of waypoints)
    arrays = programs.cached_arrays("path-tables", key,
                                    lambda: jax.device_get(_built_tables(kind, points, blend, corners)))
    return tuple(jax.device_put(arrays))


def _built_tables(kind, points, blend, corners) -> tuple:
    try:
        P = jnp.asarray(points)
        if P.ndim != 2 or P.shape[1] != 3:
            return ()
        return build_tables(kind, corners, P, jnp.asarray(blend, P.dtype))
    except (TypeError, ValueError):  # not numbers: validate_task names the value
        return ()


def _tables_key(kind, points, blend, corners):
    """What a path's tables are computed from, or None when that is traced (a task built inside
    ``jit`` or ``grad``) or not plain numbers."""
    if any(isinstance(x, jax.core.Tracer) for x in jax.tree_util.tree_leaves((points, blend))):
        return None
    try:
        P, b = np.asarray(points), np.asarray(blend)
    except (TypeError, ValueError):
        return None
    if P.dtype.kind not in "biuf" or b.dtype.kind not in "biuf" or b.ndim:
        return None
    dtype = jax.dtypes.canonicalize_dtype(P.dtype)  # jnp.asarray's
    return (kind, tuple(bool(c) for c in corners), P.shape, str(dtype), P.astype(dtype).tobytes(),
            b.astype(dtype).tobytes())


def _sync_ends(task) -> None:
    """start and end of a path given by points: its first and last point."""
    if task.kind != "line" and len(task.points) >= 2:
        object.__setattr__(task, "start", tuple(task.points[0]))
        object.__setattr__(task, "end", tuple(task.points[-1]))


def _leaf_fields(kind: str, law: str, has_nominal_points: bool) -> tuple:
    """The task's pytree leaves, by kind: the line keeps the paper's fields exactly."""
    fields = _DATA_FIELDS if kind == "line" else tuple(f for f in _DATA_FIELDS if f not in ("start", "end")) + (
        "points",)
    if kind == "polyline":
        fields += ("blend",)
    if law == "double_s":
        fields += ("jerk_time",)
    if kind != "line":
        fields += ("tables",)
    if has_nominal_points:
        fields += ("nominal_points",)
    return fields


def sample_count(duration, dt) -> int:
    """Samples of the grid over [0, duration] with step at most ``dt``, both ends included.

    ``ceil(T / dt) + 1``; when dt divides T (to 1e-9 of a step) that is ``T / dt + 1``. Values
    no grid can be made of (non-numbers, non-finite, dt <= 0, T < 0) give 0: the task is then
    invalid, and :func:`jaxenergy.taskfile.validate_task` names the value.
    """
    try:
        duration, dt = float(duration), float(dt)
    except (TypeError, ValueError):
        return 0
    if not (math.isfinite(duration) and math.isfinite(dt) and dt > 0 and duration >= 0):
        return 0
    ratio = duration / dt
    return int(math.ceil(ratio - 1e-9)) + 1 if math.isfinite(ratio) else 0


@dataclasses.dataclass(frozen=True)
class Task:
    """A task: a tool path with its speed law and the free orientation angles (Section 4, Eq. 7).

    Positions in the base frame [m], angles ``[roll, pitch, yaw]`` [rad] with
    ``R = Rx(yaw) Ry(pitch) Rz(roll)``; path kinds and speed laws: docs/model.md, "Tool paths".
    """

    start: tuple                    # (3,) tool position at t = 0
    end: tuple                      # (3,) tool position at t = duration
    duration: float                 # T [s]
    ramp: float                     # acceleration / deceleration time of the speed law [s]
    nominal: tuple                  # (3,) nominal angles
    free: tuple                     # static: the angles the optimiser may vary
    lower: tuple                    # (3,) bounds of the angles; a fixed angle's are its nominal
    upper: tuple
    dt: float = 1e-3                # requested sampling step [s] (the actual one: :attr:`step`)
    ik_reference: tuple = (0.0,) * 6  # (6,) joint angles: the IK branch nearest it at t = 0
    name: str = "task"              # label (not a pytree field)
    # static: "line" (start to end, the paper's path), "polyline", "arc", "spline" or "points"
    kind: str = "line"
    # ((3,), ...) the defining points of the other kinds (arc: start, via, end); ``start`` and
    # ``end`` are then its first and last
    points: tuple = ()
    blend: float = 0.0              # polyline blend radius [m] (UR's: a sphere about each corner)
    law: str = "trapezoid"          # static: "trapezoid" or "double_s" (jerk-limited)
    jerk_time: float = 0.0          # jerk phase of the double-S law [s]
    # ((3,), ...) a nominal orientation per defining point, slerped over the arc length (empty:
    # ``nominal`` throughout); with them the angles are offsets about the interpolated nominal,
    # ``R = R_n(sigma) R(nominal)^T R(rpy)``, and ``nominal`` is the first
    nominal_points: tuple = ()
    source: str = ""                # label of a ``points`` path's file (not a pytree field)
    # static: N = sample_count(duration, dt), derived (``dataclasses.replace`` recomputes it,
    # :meth:`replace` keeps it for traced values, :meth:`with_samples` sets it)
    samples: int = dataclasses.field(init=False)
    # static, derived from the points: which inner polyline corners carry a blend arc
    corners: tuple = dataclasses.field(init=False, default=())
    # leaves derived from ``points`` and ``blend`` when built (jaxenergy.path.build_tables): the
    # piece table or spline tables, so that a sample does not rebuild them
    tables: tuple = dataclasses.field(init=False, default=(), compare=False, repr=False)

    def __post_init__(self):
        object.__setattr__(self, "samples", sample_count(self.duration, self.dt))
        object.__setattr__(self, "corners", corner_flags(self.kind, self.points))
        _sync_ends(self)
        object.__setattr__(self, "tables", path_tables(self.kind, self.points, self.blend, self.corners))

    def replace(self, **changes) -> "Task":
        """A copy with some fields changed and the same sample count (shape): works on traced
        values (inside ``jit``/``vmap``/``grad``), e.g. ``task.replace(duration=T)``."""
        if "samples" in changes:
            raise TaskError("Task.replace keeps the sample count: use with_samples(n) to change it")
        values = dict(_fields(self), **changes)
        if {"points", "blend", "kind"} & set(changes):
            values.pop("tables")  # derived from the new points
        return _build(values)

    def with_samples(self, samples: int) -> "Task":
        """The task on a grid of ``samples`` points (dt = duration / (samples - 1)); concrete values."""
        if isinstance(samples, bool) or not isinstance(samples, int) or samples < 2:
            raise TaskError(f"samples = {samples!r}: expected an integer >= 2")
        return _build(dict(_fields(self), dt=float(self.duration) / (samples - 1), samples=samples))

    def to_dict(self) -> dict:
        """JSON-ready dict (lists for tuples); inverse of :meth:`from_dict`."""
        out = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.name == "tables":
                continue  # derived from the points
            if f.name in _EXTRA_DEFAULTS:
                if v == _EXTRA_DEFAULTS[f.name]:
                    continue  # a line task's dict is the paper's
                if f.name in _POINT_FIELDS:
                    v = [[float(x) for x in row] for row in v]
                elif f.name in ("blend", "jerk_time"):
                    v = float(v)
                out[f.name] = v
                continue
            out[f.name] = [float(x) for x in v] if f.name in _DATA_FIELDS and isinstance(v, (tuple, list)) else (
                list(v) if isinstance(v, tuple) else v)
        return out

    @classmethod
    def from_dict(cls, d: dict) -> "Task":
        """Rebuild a task from :meth:`to_dict` output (lists become tuples; ``samples`` kept)."""
        fields = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - fields
        if unknown:
            raise TaskError(f"task dict has unknown keys {sorted(unknown)}: expected a subset of {sorted(fields)}")
        kw = {k: tuple(float(x) if not isinstance(x, str) else x for x in v) if isinstance(v, list) else v
              for k, v in d.items() if k not in ("samples", "corners", "tables") and k not in _POINT_FIELDS}
        for k in _POINT_FIELDS:
            if k in d:
                kw[k] = tuple(tuple(float(x) for x in row) for row in d[k])
        task = cls(**kw)
        n = d.get("samples", task.samples)
        if isinstance(n, bool) or not isinstance(n, int) or n < 2:
            raise TaskError(f"task dict: samples = {n!r}: expected an integer >= 2")
        return _build(dict(_fields(task), samples=n))

    @property
    def step(self):
        """Actual grid step duration / (N - 1) [s] (equals dt when dt divides duration)."""
        return self.duration / (self.samples - 1)

    @property
    def free_index(self) -> tuple:
        """Indices (into roll, pitch, yaw) of the free angles."""
        return tuple(ANGLES.index(a) for a in self.free)

    @property
    def free_lower(self) -> tuple:
        return tuple(self.lower[i] for i in self.free_index)

    @property
    def free_upper(self) -> tuple:
        return tuple(self.upper[i] for i in self.free_index)

    @property
    def free_nominal(self) -> tuple:
        return tuple(self.nominal[i] for i in self.free_index)

    @property
    def shape_key(self) -> tuple:
        """What fixes the shapes of a compiled function of this task: (free, samples, path kind,
        speed law, number of points, blended corners, number of nominal points)."""
        return (self.free, self.samples, self.kind, self.law, len(self.points), self.corners,
                len(self.nominal_points))


def _fields(task: Task) -> dict:
    return {f.name: getattr(task, f.name) for f in dataclasses.fields(task)}


_EXTRA_DEFAULTS = {"kind": "line", "points": (), "blend": 0.0, "law": "trapezoid", "jerk_time": 0.0,
                   "nominal_points": (), "source": "", "corners": (), "tables": ()}


def _build(values: dict) -> Task:
    """A Task from every field's value, ``samples`` included, without recomputing it."""
    task = object.__new__(Task)
    for k, v in _EXTRA_DEFAULTS.items():
        object.__setattr__(task, k, v)
    for k, v in values.items():
        object.__setattr__(task, k, v)
    if "corners" not in values:
        object.__setattr__(task, "corners", corner_flags(task.kind, task.points))
    if "tables" not in values:
        object.__setattr__(task, "tables", path_tables(task.kind, task.points, task.blend, task.corners))
    _sync_ends(task)
    return task


def _flatten(task: Task):
    fields = _leaf_fields(task.kind, task.law, bool(task.nominal_points))
    meta = (task.free, task.samples) if fields == _DATA_FIELDS else (
        task.free, task.samples, task.kind, task.law, task.corners, fields)
    return tuple(getattr(task, f) for f in fields), meta


def _unflatten(meta, leaves):
    if len(meta) == 2:
        free, samples = meta
        return _build(dict(zip(_DATA_FIELDS, leaves), free=free, samples=samples, name=""))
    free, samples, kind, law, corners, fields = meta
    return _build(dict(zip(fields, leaves), free=free, samples=samples, name="", kind=kind, law=law,
                       corners=corners))


jax.tree_util.register_pytree_node(Task, _flatten, _unflatten)


def stack_tasks(tasks) -> Task:
    """Tasks of one shape (free angles, sample count) stacked leaf by leaf, for ``jax.vmap``.

    Every leaf of the result has a leading axis of ``len(tasks)`` (NumPy arrays); the name is
    ``"batch"``. A batch of different durations must share the sample count
    (:meth:`Task.with_samples`).
    """
    tasks = list(tasks)
    if not tasks:
        raise TaskError("stack_tasks: expected at least one task")
    shapes = {t.shape_key for t in tasks}
    if len(shapes) > 1:
        raise TaskError(f"stack_tasks: tasks of different shapes (free angles, samples) {sorted(shapes)}: "
                         "expected one shape (group the tasks, or give them the same sample count)")
    stacked = jax.tree_util.tree_map(lambda *xs: np.asarray(xs, dtype=np.float64), *tasks)
    return _build(dict(_fields(stacked), name="batch"))


def symmetric_bounds(nominal, free, bound):
    """Lower/upper angle bounds ``nominal +/- bound`` on the free angles, fixed elsewhere."""
    lower = tuple(n - bound if a in free else n for a, n in zip(ANGLES, nominal))
    upper = tuple(n + bound if a in free else n for a, n in zip(ANGLES, nominal))
    return lower, upper

