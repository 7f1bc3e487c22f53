"""Compiled, chunked batch evaluation of candidates: the optimiser's kernels.

A *work item* is (family index, padded profile parameters, a block of sample times); its kernel
runs the per-sample pipeline (:func:`jaxenergy.pipeline.sample`) at those times with the exact
energy model and the smoothed one. The family is a traced integer and the task a traced
argument, so one compiled kernel serves every family, objective, optimiser stage and task with
the same free angles. :class:`Evaluator` feeds the kernel fixed-size chunks (bounded memory, one
shape, one compile) and reduces the per-sample streams to figures in NumPy, outside the kernel,
so that XLA fuses the pipeline into one loop (docs/performance.md). Executables are cached per
process; :func:`enable_compilation_cache` adds JAX's persistent cache on disk.
"""

from __future__ import annotations

import concurrent.futures
import os
import threading
import time
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxenergy import grid
from jaxenergy import programs
from jaxenergy import limits as lim
from jaxenergy import profiles as prof
from jaxenergy import timelaw
from jaxenergy.electrical import EnergyOptions
from jaxenergy.errors import JaxEnergyError
from jaxenergy.pipeline import MIN_MANIPULABILITY, map_samples, power_from_link, sample
from jaxenergy.record import Figures, concatenate, figures
from jaxenergy.robot import Robot
from jaxenergy.task import Task, stack_tasks
from jaxenergy.trajectory import select_branch


class Streams(NamedTuple):
    """Per-sample outputs of the kernel for a batch of items.

    Inside the kernel every joint field is an n-tuple of (items, block) arrays (structure of
    arrays: the kernel stays one elementwise loop); :meth:`stacked` gives NumPy arrays with a
    last joint axis, (items, block, n).
    """

    drawn: jax.Array          # (items, block) power drawn, exact model [W]
    drawn_smooth: jax.Array   # (items, block) power drawn, smoothed model [W]
    manipulability: jax.Array  # (items, block)
    valid: jax.Array          # (items, block) bool
    rpy: tuple                # 3 x (items, block) task angles [rad]
    q: tuple                  # n x (items, block) joint angles [rad]
    qd: tuple                 # n x (items, block) joint speeds [rad/s]
    tau_m: tuple              # n x (items, block) motor torques [Nm]
    power: tuple              # n x (items, block) per-motor electrical power [W]

    def stacked(self) -> "Streams":
        """NumPy arrays, the tuple fields stacked along a last axis."""
        return Streams(*(np.stack([np.asarray(x) for x in f], axis=-1) if isinstance(f, tuple) else np.asarray(f)
                         for f in self))


class Partial(NamedTuple):
    """Figures of items: sums (and extrema) over each item's block of samples (NumPy (items,))."""

    energy: np.ndarray
    energy_smooth: np.ndarray
    inverse_manipulability: np.ndarray
    manipulability_index: np.ndarray
    min_manipulability: np.ndarray
    peak_joint_speed: np.ndarray
    peak_motor_torque: np.ndarray
    valid: np.ndarray
    finite: np.ndarray
    penalty: np.ndarray        # limit penalty (zeros without a penalty)
    within_limits: np.ndarray  # every limit ratio <= 1 on the block (True without a penalty)


# ---------------------------------------------------------------------------------------
# Kernels (one work item; vmapped over a chunk and compiled by the Evaluator).


def split_law(task: Task, params, law: int = 0):
    """(profile parameters, progress function) of an item's parameters: with ``law`` = K > 0 the
    last K entries are a co-designed time law's raw parameters (:mod:`jaxenergy.timelaw`);
    ``law = 0``: all of them are the profile's, on the task's own speed law (None)."""
    if not law:
        return params, None
    return params[..., :-law], timelaw.progress_fn(task.duration, params[..., -law:])


def item_streams(robot: Robot, task: Task, family, params, t, exact: EnergyOptions, smooth: EnergyOptions,
                 group: str = prof.UNIFIED, law: int = 0) -> Streams:
    """The pipeline of one candidate at a block of sample times ``t`` (b,) [s] (``group``: static,
    the profile group of ``family``, :mod:`jaxenergy.profiles`; ``law``: static, :func:`split_law`)."""
    p0, law0 = split_law(task, params, law)
    branch = select_branch(robot, task, prof.unified_orientation(task, family, p0, group),
                           jnp.zeros((), dtype=t.dtype), law0)

    def one(args, ti):
        r, tk, p = args
        p, law_fn = split_law(tk, p, law)  # each sample's own row (map_samples' one broadcast)
        s = sample(r, tk, prof.unified_orientation(tk, family, p, group), branch, ti, exact, law_fn)
        _, drawn_s = power_from_link(r, s.tau_link, s.qd, s.qdd, smooth)
        return Streams(s.drawn, drawn_s, s.manipulability, s.valid, s.rpy, s.q, s.qd, s.tau_m, s.power)

    return map_samples(one, (robot, task, params), t)


def forward_kernel(exact: EnergyOptions, smooth: EnergyOptions, group: str = prof.UNIFIED, law: int = 0):
    """``run(robot, task (C,), family (C,), params (C, P), t (C, b)) -> Streams`` of a chunk (each
    item its own task: stacked Task leaves)."""

    def run(robot, task, family, params, t):
        return jax.vmap(lambda tk, f, p, ti: item_streams(robot, tk, f, p, ti, exact, smooth, group, law))(
            task, family, params, t)

    return run


def gradient_kernel(smooth: EnergyOptions, penalty, group: str = prof.UNIFIED, law: int = 0):
    """``run(robot, task, family, params, t, w, weights) -> (value, grad, valid)`` of a chunk.

    The smoothed objective ``w_E E + w_m integral 1/m`` (+ the limit penalty when ``penalty``
    is ``(scale, margin)``) of each item (its own task) on its grid ``t`` (C, b) with weights
    ``w`` (C, b), and its gradient with respect to the padded parameters (``jax.value_and_grad``).
    """

    def objective(robot, task, family, params, t, w, weights):
        st = item_streams(robot, task, family, params, t, smooth, smooth, group, law)
        value = (weights[0] * jnp.sum(w * st.drawn_smooth)
                 + weights[1] * jnp.sum(w / jnp.maximum(st.manipulability, MIN_MANIPULABILITY)))
        if penalty is not None:
            q, qd, tau = (jnp.stack(x, axis=-1) for x in (st.q, st.qd, st.tau_m))
            value = value + lim.limit_penalty_weighted(robot, q, qd, tau, w, penalty[0], penalty[1], xp=jnp)
        return value, jnp.all(st.valid | (w <= 0))

    def run(robot, task, family, params, t, w, weights):
        vg = jax.value_and_grad(lambda p, tk, f, ti, wi, wt: objective(robot, tk, f, p, ti, wi, wt), has_aux=True)
        (value, valid), g = jax.vmap(vg)(params, task, family, t, w, weights)
        return value, g, valid

    return run


def limits_kernel(threshold: float):
    """``run(robot, t (N,), q, qd, tau_m (C, N, n), m (C, N)) -> LimitSummary`` of a chunk
    (without the tool's peaks: they depend on the task alone, :func:`task_tool_peaks`)."""

    def run(robot, t, q, qd, tau_m, m):
        return jax.vmap(lambda *x: lim.limit_summary(robot, t, lim.LimitSeries(*x), threshold))(q, qd, tau_m, m)

    return run


def task_tool_peaks(task: Task, t_grid, n: int) -> lim.ToolPeaks:
    """The TCP's peaks of ``task`` over ``t_grid`` (one program per task shape), repeated for
    ``n`` candidates (NumPy): every candidate of a task follows the same path in the same time."""
    peaks = programs.run("tool_peaks", lim.tool_peaks, (task, np.asarray(t_grid)))
    return lim.ToolPeaks(*(np.broadcast_to(np.asarray(x), (n,)).copy() for x in peaks))


def reduce_streams(st: Streams, w: np.ndarray) -> Partial:
    """Partial figures of items from their stacked streams and quadrature weights (items, b)."""
    live = w > 0
    m = st.manipulability
    tau = np.max(np.abs(st.tau_m), axis=-1)
    speed = np.max(np.abs(st.qd), axis=-1)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        finite = np.all((np.isfinite(st.drawn) & np.isfinite(st.drawn_smooth) & np.isfinite(tau)
                         & np.isfinite(m)) | ~live, axis=1)
        return Partial(
            energy=np.sum(np.where(live, w * st.drawn, 0.0), axis=1),
            energy_smooth=np.sum(np.where(live, w * st.drawn_smooth, 0.0), axis=1),
            inverse_manipulability=np.sum(np.where(live, w / np.maximum(m, MIN_MANIPULABILITY), 0.0), axis=1),
            manipulability_index=np.sum(np.where(live, w * m, 0.0), axis=1),
            min_manipulability=np.min(np.where(live, m, np.inf), axis=1),
            peak_joint_speed=np.max(np.where(live, speed, 0.0), axis=1),
            peak_motor_torque=np.max(np.where(live, tau, 0.0), axis=1),
            valid=np.all(st.valid | ~live, axis=1),
            finite=finite,
            penalty=np.zeros(w.shape[0]),
            within_limits=np.ones(w.shape[0], dtype=bool),
        )


# ---------------------------------------------------------------------------------------
# Compiled executables, cached per process.

_COMPILED: dict = {}
_COMPILE_SECONDS: dict = {}
_PENDING: dict = {}   # full key -> Future of a compile started by precompile()
_LOCK = threading.Lock()
_POOL = None


def _full_key(key, args):
    leaves, treedef = jax.tree_util.tree_flatten(args)
    return (key, treedef, tuple((np.shape(x), np.asarray(x).dtype.str) for x in leaves))


def _lower(full, build, args):
    """(compile, seconds): the kernel traced (or read) and lowered in this thread; ``compile()``
    returns the executable (XLA's compilation, without the GIL)."""
    t0 = time.perf_counter()
    key, sharded = full[0], full[0][-1] is not None  # a mesh's device ids end a sharded key
    if programs.cache_dir() is None or sharded:
        compile_ = jax.jit(build()).lower(*args).compile
    else:  # traced once per key and shapes on this machine, whatever the process
        compile_, _ = programs.lowered_program(repr(key), build(), args, programs.cache_dir())
    return compile_, time.perf_counter() - t0


def _compile(full, build, args, lowered=None):
    """Compile (``lowered``: :func:`_lower`'s outcome, else lowered here) and keep the executable."""
    compile_, dt = lowered or _lower(full, build, args)
    t0 = time.perf_counter()
    exe = compile_()
    dt += time.perf_counter() - t0
    with _LOCK:
        _COMPILED[full] = exe
        _COMPILE_SECONDS[full] = dt
    return exe


def executable(key, build, args):
    """``jax.jit(build())`` compiled for ``args`` once per (key, argument structure and shapes).

    Returns the executable and the seconds this call waited for compilation (0 when it was
    compiled before; the rest of a :func:`precompile` still running, when one was started).
    """
    full = _full_key(key, args)
    with _LOCK:
        exe, pending = _COMPILED.get(full), _PENDING.get(full)
    if exe is not None:
        return exe, 0.0
    t0 = time.perf_counter()
    exe = pending.result() if pending is not None else _compile(full, build, args)
    return exe, time.perf_counter() - t0


def precompile(key, build, args, lower_here: bool = False) -> None:
    """Start compiling ``executable(key, build, args)`` in a background thread (no wait).

    XLA compiles without the GIL, so the compile overlaps the work the caller does next (the
    optimiser's screening, while the gradient kernel of its descent compiles); the first
    :func:`executable` call of that key waits for what is left. A compile error surfaces there.
    ``lower_here``: trace and lower in the calling thread first (Python work, holding the GIL),
    so that only XLA's compilation overlaps the caller's next work.
    """
    global _POOL
    full = _full_key(key, args)
    with _LOCK:
        if full in _COMPILED or full in _PENDING:
            return
    lowered = _lower(full, build, args) if lower_here else None
    with _LOCK:
        if full in _COMPILED or full in _PENDING:
            return
        if _POOL is None:  # two: the screening's kernel and the final stage's compile side by side
            _POOL = concurrent.futures.ThreadPoolExecutor(max_workers=2, thread_name_prefix="jaxenergy-compile")
        _PENDING[full] = _POOL.submit(_compile, full, build, args, lowered)


def compile_stats() -> dict:
    """Kernels compiled in this process: ``count`` and ``total_s`` (lowering included)."""
    return {"count": len(_COMPILE_SECONDS), "total_s": float(sum(_COMPILE_SECONDS.values())),
            "each_s": [round(v, 3) for v in _COMPILE_SECONDS.values()]}


def clear_compiled() -> None:
    """Forget the compiled kernels of this process (the next call compiles again)."""
    with _LOCK:
        for f in _PENDING.values():
            f.result()
        _PENDING.clear()
        _COMPILED.clear()
        _COMPILE_SECONDS.clear()


def enable_compilation_cache(path: str | None = None) -> str:
    """Switch on JAX's persistent compilation cache and the cache of exported programs
    (:mod:`jaxenergy.programs`, in ``programs/`` under it): a later process skips XLA's
    compilation and the kernels' tracing.

    Directory: ``path``, else ``$JAXENERGY_CACHE_DIR``, else ``~/.cache/jaxenergy/xla``.
    Returns the directory.
    """
    path = path or os.environ.get("JAXENERGY_CACHE_DIR") or os.path.join(
        os.path.expanduser("~"), ".cache", "jaxenergy", "xla")
    os.makedirs(path, exist_ok=True)
    programs.set_cache_dir(os.path.join(path, "programs"))
    jax.config.update("jax_compilation_cache_dir", path)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_CACHED_COMPILE_S)
    return path


# Chunks of one kernel dispatched before the oldest of them is read back: the next chunk's
# arguments are sliced, padded and handed over while XLA runs the ones before (warm `optimize
# paper-tc1 --profile poly5`: 0.93-0.98x the wall time of reading each chunk back at once,
# paired; the same numbers).
IN_FLIGHT = 2


# Compilations shorter than this are not written to XLA's cache (JAX's default: 1 s). The
# pre-flight's program compiles in about 0.8 s and a warm command should load it, not compile
# it; the dispatches of single operations (a few ms each) stay out of the folder.
MIN_CACHED_COMPILE_S = 0.2


# ---------------------------------------------------------------------------------------
# The evaluator.


class Evaluator:
    """Batched, chunked, compiled evaluation of work items: (task, family, padded parameters).

    Args:
      robot: the robot (a traced argument of the kernels, replicated on every device).
      tasks: one :class:`~jaxenergy.task.Task` or a sequence of tasks with the same free
        angles (any durations, bounds, paths); an item names its task by ``task_index``
        (default 0: the first).
      options: the exact energy model; ``smooth`` its smoothed variant (optimiser stage 2).
      chunk: items per compiled call; block: samples per item (the screening grid's size).
      penalty: ``(scale, margin)`` of the limit penalty added to the partial figures
        (:func:`jaxenergy.limits.limit_penalty_weighted`), or None.
      group: the profile group whose families (and padded parameters) the kernels take
        (:mod:`jaxenergy.profiles`; default the paper's families).
      mesh: a 1-D :class:`jax.sharding.Mesh`: every chunk is split over its devices along
        the items (``chunk`` rounded up to a multiple of its size); None: one device.
      law: K > 0: every item's parameters end with K raw parameters of a co-designed time law
        (:func:`split_law`); 0: the tasks' own speed laws.
    """

    def __init__(self, robot: Robot, tasks, options: EnergyOptions, smooth: EnergyOptions,
                 chunk: int, block: int, penalty: tuple | None = None, group: str = prof.UNIFIED, mesh=None,
                 law: int = 0):
        self.law = int(law)
        self._law_key = (("law", self.law),) if self.law else ()  # law 0: the keys of the tasks' own laws
        self.tasks = [tasks] if isinstance(tasks, Task) else list(tasks)
        if not self.tasks:
            raise JaxEnergyError("Evaluator: expected at least one task")
        if len({t.free for t in self.tasks}) > 1:
            raise JaxEnergyError(f"Evaluator: tasks with different free angles {sorted({t.free for t in self.tasks})}: "
                                 "expected one set")
        self.robot, self.options, self.smooth = robot, options, smooth
        self.group, self.mesh = group, mesh
        self.index = {}
        for i, t in enumerate(self.tasks):
            self.index.setdefault(t, i)
        # The kernels take their sample times explicitly and never read a task's own grid, so
        # they get every task on a 2-point grid: one compiled kernel serves every task with the
        # same free angles, whatever its sample count (test cases 1 and 2 share it).
        self.kernel_tasks = stack_tasks([t.with_samples(2) for t in self.tasks])
        devices = 1 if mesh is None else int(mesh.devices.size)
        self.chunk, self.block, self.penalty = devices * -(-chunk // devices), block, penalty
        grids = [grid.uniform(float(t.duration), block) for t in self.tasks]
        self.screen_t = np.stack([g[0] for g in grids])   # (T, block) screening grid of each task [s]
        self.screen_w = np.stack([g[1] for g in grids])
        self.compile_s = 0.0   # compilation spent by this evaluator's calls [s]
        self.items = 0         # work items evaluated

    @property
    def task(self) -> Task:
        """The first task (the task of a one-task evaluator)."""
        return self.tasks[0]

    def task_of(self, task_index=None, n: int = 1) -> np.ndarray:
        """Task indices (n,) of items: ``task_index`` (an int or (n,) ints) or 0."""
        idx = np.zeros(n, dtype=np.int64) if task_index is None else np.asarray(task_index, dtype=np.int64)
        return np.broadcast_to(idx, (n,)) if idx.ndim == 0 else idx

    def _put(self, args, replicated: int):
        """Shard the per-item arguments over the mesh (the first ``replicated`` ones replicated)."""
        if self.mesh is None:
            return args
        from jax.sharding import NamedSharding, PartitionSpec
        axis = self.mesh.axis_names[0]
        rep, split = NamedSharding(self.mesh, PartitionSpec()), NamedSharding(self.mesh, PartitionSpec(axis))
        return tuple(jax.device_put(a, rep if i < replicated else split) for i, a in enumerate(args))

    def _chunked(self, key, build, n: int, args_of, replicated: int = 1):
        """Run the compiled kernel ``build()`` over ``n`` items in chunks of ``self.chunk``.

        ``args_of(take)`` gives the kernel's arguments, applying ``take`` to each per-item
        array (leading axis n): ``take`` slices one chunk, padding the last one by repeating
        its first item, so that every call has one shape (one compile). The first
        ``replicated`` arguments are the same for every item. Returns the outputs (a pytree),
        each leaf concatenated over the items (NumPy).
        """
        out, running = [], []
        key = key + (self._mesh_ids,)

        def collect():
            result, live = running.pop(0)
            out.append(jax.tree_util.tree_map(lambda x: np.asarray(x)[:live], jax.device_get(result)))

        for a in range(0, n, self.chunk):
            b = min(a + self.chunk, n)
            pad = self.chunk - (b - a)

            def take(x):
                x = np.asarray(x[a:b])
                return np.concatenate([x, np.repeat(x[:1], pad, axis=0)]) if pad else x

            args = self._put(args_of(take), replicated)
            exe, dt = executable(key, build, args)
            self.compile_s += dt
            running.append((exe(*args), b - a))  # dispatched: XLA runs it while the next chunk is prepared
            if len(running) > IN_FLIGHT:
                collect()
        while running:
            collect()
        self.items += n
        return jax.tree_util.tree_map(lambda *xs: np.concatenate(xs), *out)

    @property
    def _mesh_ids(self):
        """The devices of the mesh, ending every kernel's key (None: one device)."""
        return None if self.mesh is None else tuple(d.id for d in self.mesh.devices.flat)

    def _tasks(self, take, idx):
        """The stacked kernel tasks of a chunk of items (their task indices ``idx``)."""
        sel = take(idx)
        return jax.tree_util.tree_map(lambda x: np.asarray(x)[sel], self.kernel_tasks)

    def streams(self, family, params, t, task_index=None) -> Streams:
        """Items: family (n,), padded params (n, P), times (n, block), task indices (n,) ->
        stacked streams (NumPy)."""
        n = params.shape[0]
        idx = self.task_of(task_index, n)
        st = self._chunked(*self._forward_kernel(), n,
                           lambda take: (self.robot, self._tasks(take, idx), take(family).astype(np.int32),
                                         take(params), take(t)))
        return st.stacked()

    def _forward_kernel(self):
        """(key, build) of :meth:`streams`' kernel."""
        return (("forward", self.options, self.smooth, self.group) + self._law_key,
                lambda: forward_kernel(self.options, self.smooth, self.group, self.law))

    def prepare_streams(self, n_params: int) -> None:
        """Trace and lower :meth:`streams`' kernel for ``n_params`` padded parameters (on the
        screening grid's block) here, and compile it in the background (:func:`precompile`):
        the caller's next work (the screening's candidates) runs while XLA compiles."""
        key, build = self._forward_kernel()
        c = self.chunk
        idx = np.zeros(c, dtype=np.int64)
        precompile(key + (self._mesh_ids,), build,
                   self._put((self.robot, self._tasks(lambda x: x, idx), np.zeros(c, np.int32),
                              np.zeros((c, n_params)), self.screen_t[idx]), 1), lower_here=True)

    def run(self, family, params, t, w, task_index=None) -> Partial:
        """Partial figures of items (times and weights (n, block))."""
        st = self.streams(family, params, t, task_index)
        part = reduce_streams(st, np.asarray(w))
        if self.penalty is not None:  # smooth limit penalty of each item's block (one block: screening grid)
            scale, margin = self.penalty
            with np.errstate(invalid="ignore", over="ignore"):
                pen = lim.limit_penalty_weighted(self.robot, st.q, st.qd, st.tau_m, np.asarray(w), scale, margin)
                inside = lim.limit_penalty_weighted(self.robot, st.q, st.qd, st.tau_m, np.asarray(w), 1.0, 0.0) == 0
            part = part._replace(penalty=pen, within_limits=inside)
        return part

    def value_and_grad(self, family, padded, weights, task_index=None):
        """Smoothed objective, its gradient w.r.t. the padded parameters and validity (autodiff).

        Items (n,) of family, padded parameters (n, P), objective weights (n, 2) and task
        indices on their task's screening grid; chunked like :meth:`streams` (one more kernel).
        """
        n = padded.shape[0]
        idx = self.task_of(task_index, n)
        return self._chunked(
            *self._gradient_kernel(), n,
            lambda take: (self.robot, self._tasks(take, idx), take(family).astype(np.int32), take(padded),
                          take(self.screen_t[idx]), take(self.screen_w[idx]), take(weights)))

    def _gradient_kernel(self):
        """(key, build) of :meth:`value_and_grad`'s kernel."""
        return (("gradient", self.smooth, self.penalty, self.group) + self._law_key,
                lambda: gradient_kernel(self.smooth, self.penalty, self.group, self.law))

    def prepare_gradient(self, n_params: int) -> None:
        """Start compiling :meth:`value_and_grad`'s kernel for ``n_params`` padded parameters in
        the background (:func:`precompile`); its first call waits for what is left."""
        key, build = self._gradient_kernel()
        c = self.chunk
        idx = np.zeros(c, dtype=np.int64)
        precompile(key + (self._mesh_ids,), build,
                   self._put((self.robot, self._tasks(lambda x: x, idx), np.zeros(c, np.int32),
                              np.zeros((c, n_params)), self.screen_t[idx], self.screen_w[idx], np.zeros((c, 2))), 1))

    @staticmethod
    def _limits_kernel(threshold: float):
        """(key, build) of the limits report's kernel at singularity threshold ``threshold``."""
        return ("limits", float(threshold)), lambda: limits_kernel(float(threshold))

    def prepare_limits(self, threshold: float) -> None:
        """Start compiling :meth:`exact`'s limits report (``limits=threshold``) in the background:
        its kernel on every task's grid (:func:`precompile`, lowered here; its first call waits
        for what is left); then the tool's peaks, here (:func:`task_tool_peaks`, a small program
        compiled beside the background's, not queued behind another's in the program pool)."""
        key, build = self._limits_kernel(threshold)
        c, n = self.chunk, self.robot.n_joints
        first = {(t.samples, float(t.duration)): t for t in reversed(self.tasks)}  # as exact() groups them
        for task in first.values():
            t_grid, _ = grid.uniform(float(task.duration), task.samples)
            N = t_grid.shape[0]
            precompile(key + (self._mesh_ids,), build,
                       self._put((self.robot, t_grid, np.zeros((c, N, n)), np.zeros((c, N, n)), np.zeros((c, N, n)),
                                  np.zeros((c, N))), 2), lower_here=True)
        for task in first.values():
            task_tool_peaks(task, grid.uniform(float(task.duration), task.samples)[0], 0)

    def screen(self, family, padded, task_index=None) -> Partial:
        """Every padded candidate (n, P) of ``family`` (n,) on its task's screening grid."""
        idx = self.task_of(task_index, padded.shape[0])
        return self.run(family, padded, self.screen_t[idx], self.screen_w[idx], idx)

    def exact(self, family, padded, limits: float | None = None, task_index=None) -> Figures:
        """Exact figures of padded candidates (n, P) on their task's grid (every block of every one);
        ``limits``: the singularity threshold of a limit report to include (None: no report)."""
        n = padded.shape[0]
        idx = self.task_of(task_index, n)
        family = np.broadcast_to(np.asarray(family), (n,))
        blocks = [grid.blocks(t, self.block) for t in self.tasks]
        nb = np.array([blocks[i][0].shape[0] for i in idx])
        st = self.streams(np.repeat(family, nb), np.repeat(padded, nb, axis=0),
                          np.concatenate([blocks[i][0] for i in idx]), np.repeat(idx, nb))
        part = reduce_streams(st, np.concatenate([blocks[i][1] for i in idx]))
        stop = np.cumsum(nb)
        grids: dict = {}
        grid_of = np.array([grids.setdefault((self.tasks[i].samples, float(self.tasks[i].duration)), len(grids))
                            for i in idx])
        records, order = [], []
        for g in dict.fromkeys(grid_of.tolist()):  # candidates on one time grid: one series shape
            sel = np.flatnonzero(grid_of == g)
            rows = np.concatenate([np.arange(stop[k] - nb[k], stop[k]) for k in sel])
            records.append(self._figures(self.tasks[idx[sel[0]]], len(sel),
                                         jax.tree_util.tree_map(lambda x: x[rows], st),
                                         Partial(*(x[rows] for x in part)), limits, idx[sel])[0])
            order.append(sel)
        return concatenate(records).take(np.argsort(np.concatenate(order), kind="stable"))

    def exact_series(self, family, padded, limits: float | None = None):
        """:meth:`exact` of candidates of the first task and their stacked streams on its grid,
        (n, N, ...) each."""
        tb, wb = grid.blocks(self.task, self.block)
        nb = tb.shape[0]
        n = padded.shape[0]
        st = self.streams(np.repeat(family, nb), np.repeat(padded, nb, axis=0), np.tile(tb, (n, 1)))
        return self._figures(self.task, n, st, reduce_streams(st, np.tile(wb, (n, 1))), limits)

    def _figures(self, task: Task, n: int, st: Streams, part: Partial, limits, task_index=None):
        """The record of ``n`` candidates on ``task``'s time grid from their blocks' streams and
        partial figures; ``task_index`` (n,): each candidate's task (the tool's peaks follow its
        path), None: every one is ``task``'s."""
        N = task.samples
        nb = -(-N // self.block)
        series = Streams(*(np.asarray(x).reshape((n, nb * self.block) + np.shape(x)[2:])[:, :N] for x in st))

        def red(x, f):
            return f(x.reshape(n, nb), axis=1)

        summary = None
        if limits is not None:
            t_grid, _ = grid.uniform(float(task.duration), N)
            with np.errstate(invalid="ignore"):
                summary = self._chunked(*self._limits_kernel(limits), n,
                                        lambda take: (self.robot, t_grid, take(series.q), take(series.qd),
                                                      take(series.tau_m), take(series.manipulability)), replicated=2)
            if task_index is None:
                tool = task_tool_peaks(task, t_grid, n)
            else:  # one program run per task of the group, each candidate given its own task's
                own = {i: task_tool_peaks(self.tasks[i], t_grid, 1) for i in dict.fromkeys(task_index.tolist())}
                tool = lim.ToolPeaks(*(np.concatenate([np.asarray(own[i][k]) for i in task_index.tolist()])
                                       for k in range(len(lim.ToolPeaks._fields))))
            summary = summary._replace(tool=tool)
        w = grid.trapezoid_weights(N, series.tau_m.dtype, xp=np)
        with np.errstate(invalid="ignore", over="ignore"):
            rms = np.sqrt(np.sum(w[None, :, None] * series.tau_m**2, axis=1) / np.sum(w))
        record = figures(
            energy=red(part.energy, np.sum), energy_smooth=red(part.energy_smooth, np.sum),
            inverse_manipulability=red(part.inverse_manipulability, np.sum),
            manipulability_index=red(part.manipulability_index, np.sum),
            min_manipulability=red(part.min_manipulability, np.min),
            peak_joint_speed=red(part.peak_joint_speed, np.max),
            peak_motor_torque=red(part.peak_motor_torque, np.max), rms_motor_torque=rms,
            valid=red(part.valid, np.all), finite=red(part.finite, np.all),
            physical=lim.physical_ok(self.robot, float(task.step), series.q, series.qd, series.tau_m,
                                     series.manipulability), limits=summary, xp=np)
        return record, series

    def series(self, kind: str, params) -> dict:
        """Time series of one candidate on the task's exact grid (for plots), NumPy arrays.

        Keys: ``t`` (N,) [s], ``rpy`` (N, 3) [rad], ``qd`` (N, n) [rad/s], ``motor_speed``
        (N, n) [rad/s] (``gear_ratio * qd``), ``tau_m`` (N, n) [Nm], ``power`` (N, n) [W],
        ``drawn`` (N,) [W], ``manipulability`` (N,).
        """
        if prof.group_of(kind) != self.group:
            raise JaxEnergyError(f"profile {kind!r} is in kernel group {prof.group_of(kind)!r}: this evaluator "
                                 f"serves group {self.group!r}")
        padded = prof.pad_params(self.task, kind, params)[None]
        _, st = self.exact_series(np.array([prof.family_index(kind)]), padded)
        t, _ = grid.uniform(float(self.task.duration), self.task.samples)
        qd = st.qd[0]
        return {"t": t, "rpy": st.rpy[0], "qd": qd,
                "motor_speed": qd * np.asarray(self.robot.gear_ratio)[None, :], "tau_m": st.tau_m[0],
                "power": st.power[0], "drawn": st.drawn[0], "manipulability": st.manipulability[0]}
