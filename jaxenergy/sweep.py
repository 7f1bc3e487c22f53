"""Sweeps: many tasks through the one engine, batched over tasks, sharded over devices.

:func:`optimize_tasks` (one family optimised for every task by
:func:`jaxenergy.optimizer.optimize_many`: a row equals ``optimize``'s), :func:`nominal_energies`,
and the devices and hosts (:func:`device_mesh`, :func:`init_distributed`, :func:`process_share`);
docs/internals.md.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from jaxenergy import grid
from jaxenergy import limits as lim
from jaxenergy import profiles as prof
from jaxenergy.batch import item_streams
from jaxenergy.electrical import EnergyOptions
from jaxenergy.errors import JaxEnergyError
from jaxenergy.metrics import candidate_energy
from jaxenergy.optimizer import OK, SINGULAR, UNREACHABLE, OptimizerOptions, optimize_many
from jaxenergy.robot import Robot, default_robot
from jaxenergy.task import Task, stack_tasks

AXIS = "tasks"


# ---------------------------------------------------------------------------------------
# Devices and hosts.


def device_mesh(devices=None) -> Mesh:
    """1-D mesh (axis ``"tasks"``) over ``devices`` (default: this process's local devices)."""
    devices = list(jax.local_devices() if devices is None else devices)
    if not devices:
        raise JaxEnergyError("device_mesh: expected at least one device")
    return Mesh(np.array(devices), (AXIS,))


def init_distributed() -> bool:
    """Join a multi-host run with ``jax.distributed.initialize`` when the environment asks for it.

    Environment: ``JAXENERGY_COORDINATOR`` (``host:port`` of process 0), ``JAXENERGY_NUM_PROCESSES``
    and ``JAXENERGY_PROCESS_ID`` (0-based); or ``JAXENERGY_DISTRIBUTED=auto`` to let JAX detect a
    cluster (SLURM, Open MPI, Cloud TPU). Nothing set: a single process, nothing done. Call it
    before the first computation. Returns whether this is a multi-process run.
    """
    addr = os.environ.get("JAXENERGY_COORDINATOR")
    if addr:
        try:
            n, pid = int(os.environ["JAXENERGY_NUM_PROCESSES"]), int(os.environ["JAXENERGY_PROCESS_ID"])
        except (KeyError, ValueError) as e:
            raise JaxEnergyError(f"JAXENERGY_COORDINATOR={addr!r} set: expected integer JAXENERGY_NUM_PROCESSES "
                                 f"and JAXENERGY_PROCESS_ID as well ({e})") from None
        jax.distributed.initialize(coordinator_address=addr, num_processes=n, process_id=pid)
    elif os.environ.get("JAXENERGY_DISTRIBUTED") == "auto":
        jax.distributed.initialize()
    return jax.process_count() > 1


def process_share(n: int, process_id: int | None = None, processes: int | None = None) -> list:
    """Indices of the ``n`` work units (chunks) this process runs: round robin over processes."""
    pid = jax.process_index() if process_id is None else process_id
    count = jax.process_count() if processes is None else processes
    return list(range(pid, n, count))


def _shard(mesh: Mesh, x):
    """Put a per-task array (leading axis a multiple of the mesh size) on the mesh, split on axis 0."""
    return jax.device_put(x, NamedSharding(mesh, PartitionSpec(AXIS)))


def _pad_rows(x: np.ndarray, size: int) -> np.ndarray:
    """Rows of ``x`` padded to ``size`` by repeating its first row (a real task: finite work)."""
    pad = size - x.shape[0]
    return np.concatenate([x, np.repeat(x[:1], pad, axis=0)]) if pad > 0 else x


def _batch_size(n: int, chunk: int, mesh: Mesh) -> int:
    """Tasks per compiled call: ``chunk`` rounded up to a multiple of the mesh size, whatever ``n``
    (a short last batch is padded: every call has one shape, so one compile serves a sweep)."""
    k = mesh.devices.size
    return k * -(-chunk // k)


def _task_chunk(tasks: list, lo: int, hi: int, size: int) -> Task:
    return jax.tree_util.tree_map(lambda x: _pad_rows(np.asarray(x), size), stack_tasks(tasks[lo:hi]))


# ---------------------------------------------------------------------------------------
# Nominal energies of many tasks.


@functools.lru_cache(maxsize=None)
def _nominal_grouped(options: EnergyOptions):
    def one(robot, task):
        return candidate_energy(robot, task, prof.orientation(task, "none", ()), options)

    return jax.jit(jax.vmap(one, in_axes=(None, 0)))


@functools.lru_cache(maxsize=None)
def _nominal_padded(options: EnergyOptions):
    family = prof.family_index("constant")

    def one(robot, task, params, t, w):
        st = item_streams(robot, task, jnp.asarray(family), params, t, options, options)
        return jnp.sum(jnp.where(w > 0, w * st.drawn, 0.0))

    return jax.jit(jax.vmap(one, in_axes=(None, 0, 0, 0, 0)))


def nominal_energies(tasks, robot: Robot | None = None, options: EnergyOptions = EnergyOptions(),
                     mode: str = "group", chunk: int = 256, mesh: Mesh | None = None) -> np.ndarray:
    """Exact energy [J] (len(tasks),) of each task's nominal orientation, batched over tasks.

    Args:
      tasks: tasks with the same free angles (any durations).
      mode: ``"group"``: ``vmap`` of :func:`jaxenergy.metrics.candidate_energy` over the tasks
        of each sample count (one compile per count); ``"pad"``: every task on its own grid
        padded to the largest count with zero weights (one compile).
      chunk: tasks per compiled call (bounds memory); mesh: devices (:func:`device_mesh`).
    """
    tasks = list(tasks)
    if mode not in ("group", "pad"):
        raise JaxEnergyError(f"nominal_energies mode = {mode!r}: expected 'group' or 'pad'")
    if not tasks:
        return np.zeros(0)
    robot = default_robot(robot)
    mesh = device_mesh() if mesh is None else mesh
    rob = jax.device_put(robot, NamedSharding(mesh, PartitionSpec()))  # replicated
    out = np.full(len(tasks), np.nan)
    if mode == "group":
        by_n: dict = {}
        for i, t in enumerate(tasks):
            by_n.setdefault(t.samples, []).append(i)
        fn = _nominal_grouped(options)
        for idx in by_n.values():
            group = [tasks[i] for i in idx]
            size = _batch_size(len(group), min(chunk, len(group)), mesh)  # (each count compiles anyway)
            for a in range(0, len(group), size):
                b = min(a + size, len(group))
                e = fn(rob, jax.tree_util.tree_map(lambda x: _shard(mesh, x), _task_chunk(group, a, b, size)))
                out[np.asarray(idx[a:b])] = np.asarray(jax.device_get(e))[:b - a]
        return out
    n_max = max(t.samples for t in tasks)
    fn = _nominal_padded(options)
    size = _batch_size(len(tasks), chunk, mesh)
    for a in range(0, len(tasks), size):
        b = min(a + size, len(tasks))
        part = tasks[a:b]
        tw = [grid.blocks(t, n_max) for t in part]  # one block of n_max samples per task
        t_ = _pad_rows(np.stack([x[0][0] for x in tw]), size)
        w_ = _pad_rows(np.stack([x[1][0] for x in tw]), size)
        kt = _task_chunk([t.with_samples(2) for t in part], 0, b - a, size)
        params = _pad_rows(np.stack([prof.pad_params(t, "constant", prof.nominal_params(t, "constant"))
                                     for t in part]), size)
        e = fn(rob, *(jax.tree_util.tree_map(lambda x: _shard(mesh, x), y) for y in (kt, params, t_, w_)))
        out[a:b] = np.asarray(jax.device_get(e))[:b - a]
    return out


# ---------------------------------------------------------------------------------------
# Optimisation of one family across tasks: the optimiser's own lockstep (jaxenergy.optimizer).


class SweepResult(NamedTuple):
    """Per-task outcome of :func:`optimize_tasks` (NumPy arrays, leading axis = tasks)."""

    kind: str                      # the profile family
    nominal_energy: np.ndarray     # exact energy of the nominal orientation [J] (NaN: no motion)
    energy: np.ndarray             # exact energy of the optimum [J] (NaN when skipped)
    params: np.ndarray             # (B, n_params) optimum, the family's layout [rad]
    saving_percent: np.ndarray     # ``100 (1 - energy / nominal_energy)``
    winner: np.ndarray             # "descent", "screening" or "nominal": the finalist that won
    feasible: np.ndarray           # the optimum is physical and within every limit
    nominal_feasible: np.ndarray   # the same for the nominal orientation
    peak_joint_speed: np.ndarray   # of the optimum [rad/s]
    min_manipulability: np.ndarray  # of the optimum [m^3]
    status: np.ndarray             # "ok", "unreachable" or "singular"
    reason: np.ndarray             # why ("" when ok), and for an ok task the violated limits
    stage_s: dict                  # wall seconds of each stage, compile included
    results: list = None           # the per-task OptimizeResult (each with its record)


def optimize_tasks(tasks, kind: str, robot: Robot | None = None, options: EnergyOptions = EnergyOptions(),
                   opt: OptimizerOptions = OptimizerOptions(), chunk: int = 64, mesh: Mesh | None = None,
                   threshold: float | None = None, progress: Callable | None = None) -> SweepResult:
    """Optimise profile family ``kind`` (energy) for every task: :func:`jaxenergy.optimizer.optimize_many`
    of the problems ``(task, kind, "energy")`` in lockstep, as rows (a row equals ``optimize``'s).

    Args:
      tasks: tasks with the same free angles (any durations, bounds, paths).
      kind: a registered profile family (not ``none``).
      options: the exact energy model (stage 2 uses its smoothed variant).
      opt: optimiser settings (:class:`jaxenergy.optimizer.OptimizerOptions`).
      chunk: tasks per compiled call: the work items of one call are ``chunk * opt.n_starts``
        (at least ``opt.chunk``; rounded up to a multiple of the devices; bounds memory).
      mesh: the devices (:func:`device_mesh`; default all local devices).
      threshold: manipulability threshold of the singularity report [m^3] (None: the arm's own,
        :func:`jaxenergy.limits.singularity_threshold`).
      progress: optional ``progress(stage, done, total)`` callback.
    """
    tasks = list(tasks)
    if not tasks:
        raise JaxEnergyError("optimize_tasks: expected at least one task")
    free = {t.free for t in tasks}  # the profile and the free angles: optimize_many's checks
    if len(free) > 1:
        raise JaxEnergyError(f"optimize_tasks: tasks with different free angles {sorted(free)}: expected one set")
    if isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1:
        raise JaxEnergyError(f"optimize_tasks: chunk = {chunk!r}: expected a positive integer")
    mesh = device_mesh() if mesh is None else mesh
    run = dataclasses.replace(opt, chunk=max(opt.chunk, chunk * opt.n_starts))
    res = optimize_many([(t, kind, "energy") for t in tasks], robot, options, run, progress,
                        lim.LimitOptions(singularity_threshold=None if threshold is None else float(threshold)),
                        mesh=None if mesh.devices.size == 1 else mesh, on_failure="status")
    B = len(tasks)
    nominal_ok = np.array([bool(r.nominal.admissible) for r in res])
    nominal = np.array([float(r.nominal.energy) for r in res])
    energy = np.array([r.energy for r in res])
    reason = []
    for r, ok in zip(res, nominal_ok):
        text = r.infeasible_reason
        if r.status == OK and not ok:
            text = ("nominal orientation not a physical motion on the branch; " + text).rstrip("; ")
        reason.append(text)
    with np.errstate(invalid="ignore", divide="ignore"):
        saving = 100.0 * (1.0 - energy / np.where(nominal_ok, nominal, np.nan))
    first = next((r for r in res if r.stages), None)
    stage_s = {k: (first.stages[k].wall_s if first else 0.0) for k in ("screening", "descent", "final")}
    return SweepResult(kind, np.where(nominal_ok, nominal, np.nan), energy, np.stack([r.params for r in res]),
                       saving, np.array([r.winner for r in res]).astype(str),
                       np.array([bool(r.feasible) for r in res]), np.array([bool(r.nominal.feasible) for r in res]),
                       np.array([r.peak_joint_speed for r in res]), np.array([r.min_manipulability for r in res]),
                       np.array([r.status for r in res]).astype(str), np.array(reason).astype(str), stage_s,
                       res if B else [])


def take_rows(result: SweepResult, index) -> SweepResult:
    """Tasks ``index`` of a :class:`SweepResult` (a slice, indices or mask)."""
    picked = None if result.results is None else [result.results[i] for i in np.arange(len(result.energy))[index]]
    return result._replace(results=picked, **{f: getattr(result, f)[index] for f in result._fields
                                              if isinstance(getattr(result, f), np.ndarray)})


def throughput(tasks: int, seconds: float) -> dict:
    """Tasks per second, the devices and the load average: the throughput line of a sweep's summary."""
    dev = jax.devices()
    try:
        load = [round(x, 2) for x in os.getloadavg()]
    except OSError:
        load = None
    return {"tasks": int(tasks), "seconds": round(float(seconds), 3),
            "tasks_per_s": float(tasks / seconds) if seconds > 0 else math.nan,
            "device": dev[0].device_kind, "platform": dev[0].platform, "devices": len(dev),
            "local_devices": jax.local_device_count(), "processes": jax.process_count(), "load_average": load,
            "cpu_count": os.cpu_count()}


__all__ = ["device_mesh", "init_distributed", "process_share", "nominal_energies", "optimize_tasks",
           "SweepResult", "take_rows", "throughput", "OK", "UNREACHABLE", "SINGULAR"]
