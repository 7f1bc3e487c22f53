"""Sweeps: many tasks through the one pipeline, batched over tasks, sharded over devices.

A sweep is a list of tasks that share the free angles and differ in their leaves.
:func:`nominal_energies` gives each task's nominal energy (``jax.vmap`` over stacked tasks;
different sample counts grouped per count or padded with zero weights). :func:`optimize_tasks`
runs the optimiser's three stages for one family over every task in lockstep (screening on each
task's coarse grid, projected descent on the smoothed energy, exact finals with the feasibility
report); a task with no reachable screening candidate or no physical finalist is skipped with its
reason. Batches are split over devices along their leading axis (``NamedSharding`` on a 1-D
mesh, :func:`device_mesh`; the sharded result equals the one-device one); several hosts join by
:func:`init_distributed` and take their share by :func:`process_share`. The stages in detail:
docs/internals.md. This module compiles its kernels (an entry point).
"""

from __future__ import annotations

import functools
import math
import os
import time
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from jaxenergy import grid
from jaxenergy import limits as lim
from jaxenergy import profiles as prof
from jaxenergy.batch import item_streams
from jaxenergy.electrical import EnergyOptions
from jaxenergy.errors import JaxEnergyError
from jaxenergy.metrics import candidate_energy, evaluate, metrics_from_series
from jaxenergy.optimizer import OptimizerOptions, Problem, candidates, descent_transform
from jaxenergy.pipeline import series
from jaxenergy.robot import Robot, ur5
from jaxenergy.task import Task, stack_tasks
from jaxenergy.trajectory import joint_state, select_branch

AXIS = "tasks"

# Status of a task in a sweep (column ``status``).
OK, UNREACHABLE, SINGULAR = "ok", "unreachable", "singular"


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


def _replicate(mesh: Mesh, x):
    return jax.device_put(x, NamedSharding(mesh, PartitionSpec()))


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
    robot = ur5() if robot is None else robot
    mesh = device_mesh() if mesh is None else mesh
    rob = _replicate(mesh, robot)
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
# Batched optimisation of one family across tasks.


class SweepResult(NamedTuple):
    """Per-task outcome of :func:`optimize_tasks` (NumPy arrays, leading axis = tasks).

    Attributes:
      kind: the profile family.
      nominal_energy: exact energy of the nominal orientation [J] (NaN when not a motion).
      energy: exact energy of the optimum [J] (NaN when skipped).
      params: (B, n_params) optimum in the family's native layout [rad] (NaN when skipped).
      saving_percent: ``100 (1 - energy / nominal_energy)``.
      winner: ``"descent"``, ``"screening"`` or ``"nominal"``: the finalist that won.
      feasible: the optimum satisfies the joint speed, torque and position limits and is
        physical (:func:`jaxenergy.limits.feasible`).
      nominal_feasible: the same for the nominal orientation.
      peak_joint_speed: of the optimum [rad/s]; min_manipulability: of the optimum.
      status: ``"ok"``, ``"unreachable"`` or ``"singular"``; reason: why (``""`` when ok), and for an
        ok task that violates limits, which.
      stage_s: wall seconds of each stage (``screening``, ``descent``, ``final``), compile included.
    """

    kind: str
    nominal_energy: np.ndarray
    energy: np.ndarray
    params: np.ndarray
    saving_percent: np.ndarray
    winner: np.ndarray
    feasible: np.ndarray
    nominal_feasible: np.ndarray
    peak_joint_speed: np.ndarray
    min_manipulability: np.ndarray
    status: np.ndarray
    reason: np.ndarray
    stage_s: dict


@functools.lru_cache(maxsize=None)
def _screen_kernel(options: EnergyOptions):
    def one(robot, task, lower, span, u_nominal, U, family):
        def cand(u):
            m = evaluate(robot, task, prof.unified_orientation(task, family, lower + span * u), options)
            return m.energy, m.valid & m.finite & jnp.isfinite(m.energy)

        return jax.vmap(cand)(jnp.concatenate([u_nominal[None], U]))

    return jax.jit(jax.vmap(one, in_axes=(None, 0, 0, 0, 0, None, None)))


@functools.lru_cache(maxsize=None)
def _descent_kernel(smooth: EnergyOptions, steps: int, learning_rate: float, final_learning_rate: float):
    """(init, step): the projected optax step of every start (B, S, P) of every task."""
    tx = descent_transform(steps, learning_rate, final_learning_rate)

    def objective(u, robot, task, lower, span, family):
        # the energy alone (its cheapest gradient), and whether every sample is on the IK branch
        rpy = prof.unified_orientation(task, family, lower + span * u)
        t = grid.time_grid(task)
        branch = select_branch(robot, task, rpy, t[0])
        valid = jnp.all(jax.vmap(lambda ti: joint_state(robot, task, rpy, branch, ti).valid)(t))
        return candidate_energy(robot, task, rpy, smooth), valid

    vg = jax.value_and_grad(objective, has_aux=True)
    per_task = jax.vmap(jax.vmap(vg, in_axes=(0, None, None, None, None, None)), in_axes=(0, None, 0, 0, 0, None))

    @jax.jit
    def step(state, u, best_u, best_J, active, robot, task, lower, span, mask, family):
        (J, ok), g = per_task(u, robot, task, lower, span, family)
        ok = ok & jnp.isfinite(J) & jnp.all(jnp.isfinite(g), axis=-1)
        active = active & ok
        better = active & (J < best_J)
        best_J = jnp.where(better, J, best_J)
        best_u = jnp.where(better[..., None], u, best_u)
        G = jnp.where(active[..., None], g * mask[:, None, :], 0.0)
        updates, state = tx.update(G, state, u)
        u_new = optax.projections.projection_box(optax.apply_updates(u, updates), 0.0, 1.0)
        return state, jnp.where(active[..., None], u_new, u), best_u, best_J, active

    return jax.jit(tx.init), step


@functools.lru_cache(maxsize=None)
def _final_kernel(options: EnergyOptions, threshold: float):
    def one(robot, task, families, X):
        def cand(family, x):
            t, branch, s = series(robot, task, prof.unified_orientation(task, family, x), options)
            return metrics_from_series(task, branch, s), lim.limit_summary(robot, t, s, threshold)

        return jax.vmap(cand)(families, X)

    return jax.jit(jax.vmap(one, in_axes=(None, 0, 0, 0)))


def _problems(tasks, kind: str):
    """Padded unit-box geometry of every task: lower, span, mask (B, P) and the nominal's u (B, P)."""
    probs = [Problem.of(t, kind, "energy") for t in tasks]
    lower = np.stack([p.lower for p in probs])
    span = np.stack([p.span for p in probs])
    mask = np.stack([p.mask for p in probs])
    u_nom = np.stack([np.clip((prof.pad_params(t, kind, prof.nominal_params(t, kind)) - p.lower) / p.span, 0, 1)
                      * p.mask for t, p in zip(tasks, probs)])
    return probs, lower, span, mask, u_nom


def _unit_candidates(task: Task, kind: str, n: int, seed: int) -> np.ndarray:
    """The optimiser's stage-1 candidates after the nominal (corners, Halton) in the padded unit box:
    the same for every task (a task's box maps them: ``x = lower + span u``)."""
    p = Problem.of(task, kind, "energy")
    native = candidates(task, kind, n, seed)[1:]
    return np.stack([np.clip((prof.pad_params(task, kind, x) - p.lower) / p.span, 0.0, 1.0) * p.mask
                     for x in native])


class _Rows(NamedTuple):
    """Task ``row`` of a chunk's batched LimitSummary (tasks, finalists), read lazily."""

    summary: object
    row: int

    def finalist(self, k: int):
        return jax.tree_util.tree_map(lambda x: x[self.row, k], self.summary)


def _physical_reason(summary: _Rows, k: int) -> str:
    ph = summary.finalist(k).physical
    joint = int(np.asarray(ph.joint))
    cause = int(np.asarray(ph.cause))
    name = lim.PHYSICAL_CAUSES[cause] if 0 <= cause < len(lim.PHYSICAL_CAUSES) else "non-finite"
    where = f"joint {joint + 1}, " if joint >= 0 else ""
    return f"singular or non-physical motion ({name}, {where}t = {float(ph.time):.4g} s)"


def _limit_text(summary: _Rows, k: int) -> str:
    s = summary.finalist(k)
    bad = [name for name in lim.CHECKS if not bool(getattr(s, name).ok)]
    return "violates " + ", ".join(f"{name} (joint {int(getattr(s, name).joint) + 1}, "
                                   f"{float(getattr(s, name).ratio):.3g} x limit)" for name in bad) if bad else ""


def optimize_tasks(tasks, kind: str, robot: Robot | None = None, options: EnergyOptions = EnergyOptions(),
                   opt: OptimizerOptions = OptimizerOptions(), chunk: int = 64, mesh: Mesh | None = None,
                   threshold: float = lim.SINGULARITY_THRESHOLD, progress: Callable | None = None) -> SweepResult:
    """Optimise profile family ``kind`` for every task, batched over tasks (module docstring).

    Args:
      tasks: tasks with the same free angles (any durations, bounds, paths).
      kind: a registered profile family (not ``none``).
      options: the exact energy model (stage 2 uses its smoothed variant).
      opt: optimiser settings (:class:`jaxenergy.optimizer.OptimizerOptions`): ``candidates`` or
        ``candidates_4`` (by the family's parameters per angle), ``n_starts``, ``steps``,
        ``learning_rate``, ``final_learning_rate``, ``temperature``, ``sign_eps``,
        ``screen_samples``, ``seed``; the gradient is always autodiff.
      chunk: tasks per compiled call (rounded up to a multiple of the devices; bounds memory).
      mesh: the devices (:func:`device_mesh`; default all local devices).
      threshold: manipulability threshold of the singularity report [m^3].
      progress: optional ``progress(stage, done, total)`` callback (tasks done per stage).
    """
    tasks = list(tasks)
    if not tasks:
        raise JaxEnergyError("optimize_tasks: expected at least one task")
    if kind == "none":
        raise JaxEnergyError("optimize_tasks: profile 'none' has no parameters: expected one of "
                             + ", ".join(prof.family_names()))
    free = {t.free for t in tasks}
    if len(free) > 1:
        raise JaxEnergyError(f"optimize_tasks: tasks with different free angles {sorted(free)}: expected one set")
    if not tasks[0].free:
        raise JaxEnergyError("optimize_tasks: the tasks have no free angle: nothing to optimise")
    robot = ur5() if robot is None else robot
    mesh = device_mesh() if mesh is None else mesh
    family = prof.family_index(kind)
    smooth = options.smooth(opt.temperature, opt.sign_eps)
    B = len(tasks)
    n_cand = opt.candidates if prof.get_profile(kind).n_params == 1 else opt.candidates_4
    U = _unit_candidates(tasks[0], kind, n_cand, opt.seed)                   # (C - 1, P)
    probs, lower, span, mask, u_nom = _problems(tasks, kind)
    S = opt.n_starts
    rob, Ur = _replicate(mesh, robot), _replicate(mesh, U)
    size = _batch_size(B, chunk, mesh)
    stage_s = {"screening": 0.0, "descent": 0.0, "final": 0.0}

    def sharded(*xs):
        return [jax.tree_util.tree_map(lambda y: _shard(mesh, y), x) for x in xs]

    # Stages 1-2 on the coarse grid (every task: opt.screen_samples samples).
    screen = _screen_kernel(options)
    init, step = _descent_kernel(smooth, opt.steps, float(opt.learning_rate), float(opt.final_learning_rate))
    fam_r = _replicate(mesh, np.int32(family))  # traced: one compile serves every family
    X_fin = np.full((B, S + 2, lower.shape[1]), np.nan)   # finalists: S descent bests, screening best, nominal
    src_ok = np.zeros((B, S + 2), dtype=bool)
    any_valid = np.zeros(B, dtype=bool)
    for a in range(0, B, size):
        b = min(a + size, B)
        t0 = time.perf_counter()
        coarse = _task_chunk([t.with_samples(opt.screen_samples) for t in tasks[a:b]], 0, b - a, size)
        lo, sp, mk, un = (_pad_rows(x[a:b], size) for x in (lower, span, mask, u_nom))
        c_s, lo_s, sp_s, mk_s, un_s = sharded(coarse, lo, sp, mk, un)
        E, ok = jax.device_get(screen(rob, c_s, lo_s, sp_s, un_s, Ur, fam_r))
        E, ok = np.asarray(E)[:b - a], np.asarray(ok)[:b - a]
        stage_s["screening"] += time.perf_counter() - t0
        t0 = time.perf_counter()
        allU = np.concatenate([np.broadcast_to(un[:b - a, None], (b - a, 1, U.shape[1])),
                               np.broadcast_to(U[None], (b - a,) + U.shape)], axis=1)
        val = np.where(ok, E, np.inf)
        order = np.argsort(val, axis=1, kind="stable")[:, :S]               # (b - a, S) best candidates
        any_valid[a:b] = ok.any(axis=1)
        u0 = np.take_along_axis(allU, order[..., None], axis=1)
        u0 = _pad_rows(u0, size)
        u_s, = sharded(u0)
        state = init(u_s)
        best_u, best_J = u_s, _shard(mesh, np.full((size, S), np.inf))
        active = _shard(mesh, np.repeat(_pad_rows(ok.any(axis=1), size)[:, None], S, axis=1))
        for k in range(opt.steps):
            state, u_s, best_u, best_J, active = step(state, u_s, best_u, best_J, active, rob, c_s, lo_s, sp_s, mk_s, fam_r)
        best_u, best_J = (np.asarray(x)[:b - a] for x in jax.device_get((best_u, best_J)))
        X_fin[a:b, :S] = lower[a:b, None] + span[a:b, None] * best_u
        src_ok[a:b, :S] = np.isfinite(best_J)
        X_fin[a:b, S] = lower[a:b] + span[a:b] * allU[np.arange(b - a), order[:, 0]]
        src_ok[a:b, S] = ok.any(axis=1)
        X_fin[a:b, S + 1] = lower[a:b] + span[a:b] * u_nom[a:b]
        src_ok[a:b, S + 1] = True
        stage_s["descent"] += time.perf_counter() - t0
        if progress:
            progress("optimise", b, B)
    X_fin = np.where(np.isfinite(X_fin), X_fin, lower[:, None, :])  # stopped-at-start rows: any point in the box

    # Stage 3: exact figures and limit reports on each task's own grid, grouped by sample count.
    t0 = time.perf_counter()
    final = _final_kernel(options, float(threshold))
    fam = np.full((B, S + 2), family, dtype=np.int32)
    fam[:, S + 1] = prof.family_index("constant")
    X_fin[:, S + 1] = np.stack([prof.pad_params(t, "constant", prof.nominal_params(t, "constant")) for t in tasks])
    energy = np.full((B, S + 2), np.nan)
    feasible_fin = np.zeros((B, S + 2), dtype=bool)
    within = np.zeros((B, S + 2), dtype=bool)
    speed = np.full((B, S + 2), np.nan)
    m_min = np.full((B, S + 2), np.nan)
    summaries: dict = {}
    by_n: dict = {}
    for i, t in enumerate(tasks):
        by_n.setdefault(t.samples, []).append(i)
    done = 0
    for idx in by_n.values():
        idx = np.asarray(idx)
        fsize = _batch_size(len(idx), chunk, mesh)
        for a in range(0, len(idx), fsize):
            sel = idx[a:a + fsize]
            tk = _task_chunk([tasks[i] for i in sel], 0, len(sel), fsize)
            args = sharded(tk, _pad_rows(fam[sel], fsize), _pad_rows(X_fin[sel], fsize))
            met, summ = jax.device_get(final(rob, *args))
            met = jax.tree_util.tree_map(lambda x: np.asarray(x)[:len(sel)], met)
            summ = jax.tree_util.tree_map(lambda x: np.asarray(x)[:len(sel)], summ)
            energy[sel] = met.energy
            phys = np.asarray(summ.physical.ok)
            feasible_fin[sel] = met.valid & met.finite & np.isfinite(met.energy) & phys
            within[sel] = np.asarray(lim.feasible(summ))
            speed[sel], m_min[sel] = met.peak_joint_speed, met.min_manipulability
            for j, i in enumerate(sel):
                summaries[int(i)] = (summ, j)
            done += len(sel)
            if progress:
                progress("final", done, B)
    stage_s["final"] += time.perf_counter() - t0

    n_native = prof.n_params(tasks[0], kind)
    out_E, out_nom = np.full(B, np.nan), np.full(B, np.nan)
    out_p = np.full((B, n_native), np.nan)
    winner = np.full(B, "", dtype=object)
    feas, nom_feas = np.zeros(B, dtype=bool), np.zeros(B, dtype=bool)
    out_speed, out_m = np.full(B, np.nan), np.full(B, np.nan)
    status, reason = np.full(B, OK, dtype=object), np.full(B, "", dtype=object)
    names = ["descent"] * S + ["screening", "nominal"]
    for i, t in enumerate(tasks):
        chunk_summ, j = summaries[i]
        summ = _Rows(chunk_summ, j)
        nominal_ok = feasible_fin[i, S + 1]
        out_nom[i] = energy[i, S + 1] if nominal_ok else np.nan
        nom_feas[i] = bool(within[i, S + 1])
        if not any_valid[i]:
            status[i] = UNREACHABLE
            reason[i] = (f"no screening candidate of {kind} keeps the path on the IK branch of the reference "
                         "configuration (stage 1)")
            continue
        cand = feasible_fin[i] & src_ok[i]
        if not cand.any():
            status[i] = SINGULAR
            k = int(np.argmin(np.where(src_ok[i], energy[i], np.inf)))
            reason[i] = "every finalist is singular or non-physical; best: " + _physical_reason(summ, k)
            continue
        k = int(np.argmin(np.where(cand, energy[i], np.inf)))
        out_E[i] = energy[i, k]
        winner[i] = names[k]
        x = X_fin[i, k] if k < S + 1 else prof.pad_params(t, kind, prof.nominal_params(t, kind))
        out_p[i] = np.clip(prof.unpad_params(t, kind, x), probs[i].lower_n, probs[i].upper_n)
        feas[i] = bool(within[i, k])
        out_speed[i], out_m[i] = speed[i, k], m_min[i, k]
        if not feas[i]:
            reason[i] = "optimum " + _limit_text(summ, k)
        if not nominal_ok:
            reason[i] = ("nominal orientation not a physical motion on the branch; " + reason[i]).rstrip("; ")
    with np.errstate(invalid="ignore", divide="ignore"):
        saving = 100.0 * (1.0 - out_E / out_nom)
    return SweepResult(kind, out_nom, out_E, out_p, saving, winner.astype(str), feas, nom_feas, out_speed, out_m,
                       status.astype(str), reason.astype(str), stage_s)


def take_rows(result: SweepResult, index) -> SweepResult:
    """Tasks ``index`` of a :class:`SweepResult` (a slice, indices or mask)."""
    return result._replace(**{f: getattr(result, f)[index] for f in result._fields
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
