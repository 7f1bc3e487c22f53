"""Simulation of planned motions with MuJoCo (MJX or C MuJoCo): the plan, the rollout, the inverse.

A planned motion is simulated on a MuJoCo model of the same arm built independently as MJCF
(:mod:`jaxenergy.mjcf`): :func:`plan` gives the planned ``(q, qd, qdd)`` and joint-side torque;
:func:`mjx_inverse_batch` / :func:`mujoco_inverse_batch` run MuJoCo's inverse dynamics on it;
:func:`mjx_rollout` / :func:`mujoco_rollout` integrate the planned torque by RK4 on MuJoCo's
forward dynamics, as one flat stage sequence (:func:`stage_sequence`). :mod:`jaxenergy.verify`
turns the results into verdicts; the decisions: docs/model.md, "MJX verification", and
docs/internals.md. Like :mod:`jaxenergy.api`, this module jit-compiles its batched kernels.
"""

from __future__ import annotations

import contextlib
import functools
import io

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from jaxenergy import programs
from jaxenergy.drive import joint_torque_from_link
from jaxenergy.errors import JaxEnergyError
from jaxenergy.grid import time_grid
from jaxenergy.path import JUNCTION_TOL, geometry, path_length, speed_law
from jaxenergy.profiles import n_params, orientation
from jaxenergy.pipeline import sample
from jaxenergy.robot import Robot
from jaxenergy.task import Task
from jaxenergy.timelaw import progress_fn
from jaxenergy.trajectory import select_branch, tool_pose

FEEDFORWARD = ("exact", "linear", "zoh")
"""Torque between plan samples: at the RK4 stage times, linear, or held (zero-order hold)."""
BACKENDS = ("mjx", "mujoco")
"""Simulators: MJX (batched JAX) or C MuJoCo (float64, Python loop)."""


# ----------------------------------------------------------------------------- models


def import_mjx():
    """``mujoco.mjx``, imported on first use (to keep ``import jaxenergy`` light) with stdout
    silenced (its optional Warp backend prints "Failed to import warp" to stdout when warp is
    absent, which would corrupt --json)."""
    with contextlib.redirect_stdout(io.StringIO()):
        from mujoco import mjx
    return mjx


def allow_rank_promotion():
    """MJX relies on NumPy rank promotion; allow it while MJX traces (tests raise on it)."""
    return jax.numpy_rank_promotion("allow")


def make_data(mx):
    """``mjx.make_data`` of an ``mjx.Model`` (the data template of the rollout)."""
    with allow_rank_promotion():
        return import_mjx().make_data(mx)


def mjx_model(model, dtype=None):
    """``mjx.Model`` (JAX implementation) of an ``MjModel``, float leaves cast to ``dtype``."""
    with allow_rank_promotion():
        mx = import_mjx().put_model(model, impl="jax")
    if dtype is not None and np.dtype(dtype) != np.float64:
        mx = cast_floats(mx, dtype)
    return mx


def cast_floats(tree, dtype):
    """``tree`` with its floating-point array leaves cast to ``dtype`` (other leaves kept)."""

    def f(x):
        if isinstance(x, (jax.Array, np.ndarray)) and jnp.issubdtype(x.dtype, jnp.floating):
            return x.astype(dtype)
        return x

    return jax.tree_util.tree_map(f, tree)


def check_model(model, robot: Robot) -> None:
    """The MuJoCo model must be a hinge chain of ``robot.n_joints`` joints with one gear-1
    joint motor each and a ``tool`` site (the layout :func:`jaxenergy.mjcf.to_mjcf` writes)."""
    n = robot.n_joints
    if (model.nq, model.nv, model.nu) != (n, n, n):
        raise JaxEnergyError(f"MuJoCo model has nq={model.nq}, nv={model.nv}, nu={model.nu}: "
                             f"expected {n} each (one hinge and one motor per joint)")
    if tool_site(model) < 0:
        raise JaxEnergyError("MuJoCo model has no site named 'tool': expected the MJCF of jaxenergy.mjcf")
    if not (np.allclose(model.actuator_gear[:, 0], 1.0) and np.array_equal(model.actuator_trnid[:, 0], np.arange(n))):
        raise JaxEnergyError("MuJoCo model actuators: expected one gear-1 motor per joint, in joint order")


def tool_site(model) -> int:
    """Index of the site ``tool`` of a MuJoCo model (-1 if absent)."""
    return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "tool")


# ----------------------------------------------------------------------------- plan


def _rpy_fn(task: Task, kinds: tuple, kind_index, params):
    """One orientation function for rows of several profile kinds (selected by index)."""
    fns = [orientation(task, k, params[:n_params(task, k)]) for k in kinds]
    if len(fns) == 1:
        return fns[0]
    return lambda t: jnp.stack([f(t) for f in fns])[kind_index]


def sim_grid(task: Task, substeps: int, dtype=None):
    """(M + 1,) simulation times: the plan grid subdivided ``substeps`` times, with the
    points nearest the speed law's switch instants (ramp, T - ramp) set to them exactly."""
    ts = jnp.linspace(0.0, task.duration, (task.samples - 1) * substeps + 1, dtype=dtype)
    h = task.step / substeps
    for b in (task.ramp, task.duration - task.ramp):
        ts = jnp.where(jnp.abs(ts - b) < 0.25 * h, jnp.asarray(b, dtype=ts.dtype), ts)
    return ts


def breakpoints_on_grid(task: Task, substeps: int) -> bool:
    """Whether the speed law's switch instants (ramp, T - ramp) are simulation grid points."""
    h = task.step / substeps
    return all(abs(b / h - round(b / h)) < 1e-6 for b in (task.ramp, task.duration - task.ramp))


def stage_offset(task: Task, dtype) -> float:
    """Offset [s] of the first and last RK4 stage into the step: one-sided limits at the
    step's ends. Larger than the rounding band the speed law puts around its switch
    instants (16 eps T, :func:`jaxenergy.path.trapezoidal_law`), and than 0 (where the
    clamp of t has a one-sided derivative), and negligible against the step."""
    return 64.0 * float(jnp.finfo(dtype).eps) * task.duration


def junction_arc_lengths(task: Task, dtype=jnp.float64):
    """(J,) arc lengths [m] of the path's junctions where the acceleration jumps: the ends of
    a polyline's blend arcs (a line/arc or arc/arc boundary; J static, 0 for every other
    kind: a line, one arc and a C2 spline have none inside the path)."""
    if task.kind != "polyline":
        return jnp.zeros((0,), dtype)
    geo = geometry(task, dtype)
    arc = geo.is_arc
    ks = [k for k in range(1, len(arc)) if arc[k - 1] or arc[k]]
    return geo.sigma0[np.asarray(ks, dtype=int)]


def time_at_progress(progress, target, duration, iterations: int = 64):
    """Time t in [0, duration] with ``progress(t) = target`` (bisection; ``progress`` is
    non-decreasing): 64 halvings reach the rounding of t in float64."""
    dtype = jnp.result_type(target)

    def body(_, lh):
        lo, hi = lh
        mid = 0.5 * (lo + hi)
        below = progress(mid) < target
        return jnp.where(below, mid, lo), jnp.where(below, hi, mid)

    lo, hi = jax.lax.fori_loop(0, iterations, body, (jnp.zeros((), dtype), jnp.asarray(duration, dtype)))
    return 0.5 * (lo + hi)


def junction_times(task: Task, progress, dtype):
    """(J,) times t_j of the junctions and (J, 2, 2) times on either side of each one: those
    of the arc lengths ``sigma_j - delta``, ``sigma_j - 2 delta`` (before) and ``sigma_j +
    delta``, ``sigma_j + 2 delta`` (after), delta 10 :data:`jaxenergy.path.JUNCTION_TOL`
    (plus 64 rounding units of the length, for float32): outside the junction rule's band,
    so that each takes its own side's piece (:func:`one_sided`)."""
    sig = junction_arc_lengths(task, dtype)
    L = path_length(task, dtype)
    delta = 10.0 * JUNCTION_TOL + 64.0 * float(jnp.finfo(dtype).eps) * L
    inv = jax.vmap(lambda x: time_at_progress(progress, x / L, task.duration))
    sides = jnp.stack([jnp.stack([inv(sig - delta), inv(sig - 2.0 * delta)], axis=1),
                       jnp.stack([inv(sig + delta), inv(sig + 2.0 * delta)], axis=1)], axis=1)
    return inv(sig), sides


def one_sided(tj, sides, x):
    """(J, 2, ...) one-sided limits at the junctions (before, after) of a quantity ``x``
    (J, 2, 2, ...) at :func:`junction_times`' side times: the line through the two values of
    each side, at t_j (second-order accurate in delta; the value at ``sigma_j -/+ delta``
    alone would be first order)."""
    t1, t2 = sides[..., 0], sides[..., 1]
    f = (tj[:, None] - t1) / (t1 - t2)
    f = f.reshape(f.shape + (1,) * (x.ndim - 3))
    return x[:, :, 0] + f * (x[:, :, 0] - x[:, :, 1])


def plan_times(task: Task, substeps: int, dtype, law=None):
    """The times at which one row's plan evaluates the pipeline (:func:`plan_state`).

    Returns:
      dict: t_plan (N,) the plan samples; sim_t (M + 1,) the simulation grid
      (:func:`sim_grid`); stages (M, 3) the RK4 stage times of every step, t0+, (t0 + t1) / 2,
      t1- (one-sided limits, :func:`stage_offset`); junction_t (J,) and junction_sides (J, 2, 2)
      the path's junctions and the times on either side (:func:`junction_times`). ``law``:
      None (the task's speed law) or the raw parameters (K,) of a co-designed time law.
    """
    law_fn = None if law is None else progress_fn(task.duration, law)
    ts = sim_grid(task, substeps, dtype)
    t0, t1 = ts[:-1], ts[1:]
    eps = stage_offset(task, dtype)
    progress = law_fn if law_fn is not None else (lambda t: speed_law(task, t))
    tj, sides = junction_times(task, progress, dtype)
    stages = jnp.stack([t0 + eps, 0.5 * (t0 + t1), t1 - eps], axis=1)
    return dict(t_plan=time_grid(task, dtype), sim_t=ts, stages=stages, junction_t=tj, junction_sides=sides)


def plan_state(robot: Robot, task: Task, params, kind_index, t0, t, kinds: tuple, law=None):
    """The pipeline's joint motion and torques, and the planned tool pose, of one row at the
    times ``t`` (T,) [s], on the IK branch of time ``t0``: a dict of q, qd, qdd, tau (MuJoCo's
    joint-side torque), tau_link (the pipeline's link torque) (T, n), valid (T,), R (T, 3, 3)
    and p (T, 3). Nothing in it depends on the task's sample count (one program serves every
    task of the same kind, :func:`plan`)."""
    rpy = _rpy_fn(task, kinds, kind_index, params)
    law_fn = None if law is None else progress_fn(task.duration, law)
    branch = select_branch(robot, task, rpy, t0, law_fn)

    def state(ti):
        s = sample(robot, task, rpy, branch, ti, law_fn=law_fn).stacked()
        R, p = tool_pose(task, rpy, ti, law_fn)
        return dict(q=s.q, qd=s.qd, qdd=s.qdd, tau=joint_torque_from_link(robot, s.tau_link, s.qd, s.qdd),
                    tau_link=s.tau_link, valid=s.valid, R=R, p=p)

    return jax.vmap(state)(t)


def _times_rows(task, laws, *, substeps, dtype):
    """:func:`plan_times` of a batch of rows: one set (no leading axis) without time laws."""
    if laws is None:
        return plan_times(task, substeps, dtype)
    return jax.vmap(lambda w: plan_times(task, substeps, dtype, w))(laws)


def _states_rows(robot, task, params, kind_index, t0, t, laws, *, kinds):
    """:func:`plan_state` of a chunk of rows (R, ...) from the IK branch of time t0 () at times
    t (T,) shared by the rows, or (R, T) each row's, with the rows' time laws (R, K) or None.
    Each output comes in two slices: the fusion, and so the round-off, of the planned arrays
    is then the one-program plan's (docs/performance.md, "Program cache")."""
    t_axis = None if t.ndim == 1 else 0
    if laws is None:
        out = jax.vmap(lambda p, k, b: plan_state(robot, task, p, k, t0, b, kinds), in_axes=(0, 0, t_axis))(
            params, kind_index, t)
    else:
        out = jax.vmap(lambda p, k, b, w: plan_state(robot, task, p, k, t0, b, kinds, w), in_axes=(0, 0, t_axis, 0))(
            params, kind_index, t, laws)
    h = out["q"].shape[1] // 2
    return {k: (v[:, :h], v[:, h:]) for k, v in out.items()}


# Fixed chunk of the plan's pipeline (rows, times): one program serves every task, row count
# and sample count (the task is data; its sample count fixes no shape of the program).
PLAN_ROWS = 4
PLAN_TIMES = 1024


def pad_to_multiple(x, size: int, axis: int = 0):
    """``x`` padded along ``axis`` to a multiple of ``size`` by repeating its last entry."""
    x = np.asarray(x)
    n = x.shape[axis]
    return x if not -n % size else np.concatenate([x, np.repeat(np.take(x, [n - 1], axis=axis), -n % size, axis=axis)],
                                                  axis=axis)


def row_bucket(R: int) -> int:
    """Rows per call of the verification's row programs (the plan's, the figures'): a bucket
    of :data:`PLAN_ROWS`, or 1 for a single row (XLA fuses a batch of one otherwise, which
    would move the round-off)."""
    return 1 if R == 1 else PLAN_ROWS


def _state_program(robot, kernel_task, kinds, params, kind_index, t0, t, laws):
    """(name, fn, args, static) of one call of the plan's program (:func:`jaxenergy.programs.run`);
    ``kernel_task``: the task on 2 samples (its sample count shapes nothing of the program)."""
    return ("simulate.plan_state", functools.partial(_states_rows, kinds=kinds),
            (robot, kernel_task, params, kind_index, t0, np.ascontiguousarray(t), laws), (kinds,))


def _index_dtype():
    """The integer type JAX gives an index array now (int64 with x64 on, else int32)."""
    return jax.dtypes.canonicalize_dtype(np.int64)


def prepare_plan(robot: Robot, task: Task, kinds: tuple, n_params: int, rows: int, dtype=jnp.float64) -> None:
    """Start compiling the program :func:`plan` runs for ``rows`` (> 0) rows of ``kinds`` with
    ``n_params`` padded parameters on tasks shaped like ``task`` (no time laws) in the
    background (:func:`jaxenergy.programs.prepare`): the work before the plan hides it."""
    dtype = np.dtype(dtype)
    per = row_bucket(rows)
    programs.prepare(*_state_program(robot, task.with_samples(2), kinds, np.zeros((per, max(1, n_params)), dtype),
                                     np.zeros(per, _index_dtype()), np.zeros((), dtype), np.zeros(PLAN_TIMES, dtype),
                                     None))


def plan(robot: Robot, params, kind_index, task: Task, kinds: tuple, substeps: int, dtype=jnp.float64,
         law_params=None):
    """Planned trajectory of a batch of rows (R rows, N plan samples, M simulation steps).

    The pipeline runs once at every time the rows need (:func:`plan_times`: the plan samples,
    the RK4 stage times and, on a path with junctions, the times either side of each), in fixed
    chunks (:data:`PLAN_ROWS` x :data:`PLAN_TIMES`) of one program (:func:`plan_state`) through
    :func:`jaxenergy.programs.run`; the stage arrays and one-sided limits are cut from it here.

    Args:
      params: (R, P) profile parameters, each row zero-padded to P; kind_index: (R,) index
        into ``kinds`` of each row's profile kind.
      task: the task; substeps: simulation steps per plan step; dtype: the float type.
      law_params: None (the task's speed law) or (R, K) raw parameters of each row's
        co-designed time law (:func:`jaxenergy.timelaw.progress_fn`).

    Returns:
      dict of NumPy arrays with a leading R axis: q, qd, qdd, tau (joint side), tau_link (the
      pipeline's link RNEA torque) (N, n); R (N, 3, 3), p (N, 3) the planned tool pose; valid
      (); stage_q, stage_qd, stage_tau (M + J, 3, n) at the RK4 stages (t0+, t_mid, t1-) of
      every step, then at (t_j-, t_j+, t_j+) of the path's J junctions (:func:`junction_times`);
      sim_t (M + 1,) the simulation grid and junction_t (J,) the junction times.
    """
    dtype = np.dtype(dtype)
    params, kind_index = np.asarray(params, dtype), np.asarray(kind_index, _index_dtype())
    R = params.shape[0]
    laws = None if law_params is None else np.asarray(law_params, dtype)
    times = jax.device_get(programs.run(
        "simulate.plan_times", functools.partial(_times_rows, substeps=substeps, dtype=dtype), (task, laws),
        static=(substeps, dtype.str)))
    lead = times["sim_t"].shape[:-1]  # () shared by the rows, or (R,) with time laws
    N, M, J = task.samples, times["stages"].shape[-2], times["junction_t"].shape[-1]
    flat = np.concatenate([times["t_plan"], times["stages"].reshape(lead + (-1,)),
                           times["junction_sides"].reshape(lead + (-1,))], axis=-1)
    if lead and not J:  # only the junctions' times follow a row's time law: else the rows share them
        flat = flat[0]
    T = flat.shape[-1]
    per = row_bucket(R)
    params, kind_index = pad_to_multiple(params, per), pad_to_multiple(kind_index, per)
    flat = pad_to_multiple(flat, PLAN_TIMES, flat.ndim - 1)
    if flat.ndim == 2:
        flat = pad_to_multiple(flat, per)
    laws = None if laws is None else pad_to_multiple(laws, per)
    t0 = np.asarray(times["t_plan"][(0,) * len(lead) + (0,)])  # the plan's first sample, 0 (no time law moves it)
    kernel_task, parts = task.with_samples(2), []
    for r0 in range(0, R, per):
        rows = slice(r0, r0 + per)
        parts.append([programs.run(*_state_program(
            robot, kernel_task, kinds, params[rows], kind_index[rows], t0,
            flat[c0:c0 + PLAN_TIMES] if flat.ndim == 1 else flat[rows, c0:c0 + PLAN_TIMES],
            None if laws is None else laws[rows])) for c0 in range(0, T, PLAN_TIMES)])
    parts = jax.device_get(parts)
    out = {k: np.concatenate([np.concatenate([x for c in row for x in c[k]], axis=1) for row in parts])[:R, :T]
           for k in parts[0][0]}
    planned = {k: out[k][:, :N] for k in ("q", "qd", "qdd", "tau", "tau_link", "R", "p")}
    planned["valid"] = np.all(out["valid"][:, :N], axis=1)
    stage = {k: out[k][:, N:N + 3 * M].reshape(R, M, 3, -1) for k in ("q", "qd", "tau")}
    tj, sides = (np.broadcast_to(times[k], (R,) + times[k].shape[len(lead):]) for k in ("junction_t", "junction_sides"))
    if J:  # the one-sided limits at the junctions (t_j-, t_j+, t_j+), rows M.. of the stage arrays
        for k in stage:
            x = out[k][:, N + 3 * M:].reshape(R, J, 2, 2, -1)
            lim = np.stack([one_sided(tj[r], sides[r], x[r]) for r in range(R)])
            stage[k] = np.concatenate([stage[k], lim[:, :, [0, 1, 1]]], axis=1)
    planned.update(stage_q=stage["q"], stage_qd=stage["qd"], stage_tau=stage["tau"],
                   sim_t=np.array(np.broadcast_to(times["sim_t"], (R, M + 1))), junction_t=np.array(tj))
    return planned


def _junction_count(planned) -> int:
    """J, the junctions of the plan's path (0 for a plan without ``junction_t``)."""
    return int(np.shape(planned["junction_t"])[-1]) if "junction_t" in planned else 0


def stage_feedforward(planned, feedforward: str, substeps: int) -> np.ndarray:
    """(R, M + J, 3, n) feedforward torque at the RK4 stages (t0+, t_mid, t1-) of every step,
    then at (t_j-, t_j+, t_j+) of each of the J junctions (:func:`plan`)."""
    if feedforward == "exact":
        return np.asarray(planned["stage_tau"])
    tau = np.asarray(planned["tau"])  # (R, N, n) plan samples
    J = _junction_count(planned)
    M = planned["stage_tau"].shape[1] - J
    k = np.arange(M)
    j = k // substeps
    if feedforward == "zoh":
        out = np.repeat(tau[:, j, None, :], 3, axis=2)
    else:
        w = ((k % substeps)[:, None] + np.array([0.0, 0.5, 1.0])[None, :]) / substeps
        w = w[None, :, :, None]
        out = (1.0 - w) * tau[:, j, None, :] + w * tau[:, j + 1, None, :]
    if not J:
        return out
    # at a junction: the plan samples' torque, held or interpolated, at t_j
    tj = np.asarray(planned["junction_t"])  # (R, J)
    N = tau.shape[1]
    step = np.asarray(planned["sim_t"])[:, -1:] / (N - 1)
    x = np.clip(tj / step, 0.0, N - 1.0)
    i0 = np.minimum(np.floor(x).astype(int), N - 2)
    f = (x - i0)[..., None] if feedforward == "linear" else np.zeros(x.shape + (1,))
    rows = np.arange(tau.shape[0])[:, None]
    at = (1.0 - f) * tau[rows, i0] + f * tau[rows, i0 + 1]
    return np.concatenate([out, np.repeat(at[:, :, None, :], 3, axis=2)], axis=1)


# ----------------------------------------------------------------------------- stage sequence
#
# The rollout is one flat sequence of "stages", each one call of forward dynamics, so that
# MuJoCo's forward appears once in the compiled program (docs/internals.md). Per plan interval
# j: a record stage at the plan sample (its output: the simulated state, qacc and tool pose at
# t_j, under the plan-sample torque), then 4 RK4 stages per simulation step. A stage evaluates
#     x_in = x0 + c h k_prev,  k = f(x_in, tau + kp (q_p - q_in) + kd (qd_p - v_in)),
#     acc += w h k,  and at the last stage of a step  x0 += acc, acc = 0.
# Record (and padding) stages have c = w = 0 and move nothing.

RK_C = (0.0, 0.5, 0.5, 1.0)
RK_W = (1.0 / 6.0, 1.0 / 3.0, 1.0 / 3.0, 1.0 / 6.0)
RK_SLOT = (0, 1, 1, 2)  # stage time: t0+, mid, mid, t1-


def stage_sequence(planned: dict, stage_tau: np.ndarray, substeps: int):
    """Flat stage sequence of a batch of rows (numpy).

    ``stage_tau`` (R, M + J, 3, n): :func:`stage_feedforward`. A step that holds a junction of
    the path (``planned["junction_t"]``, :func:`plan`) is split there into two Heun steps
    (:func:`split_step`); a junction within :data:`JUNCTION_SNAP` of a step boundary takes
    that boundary, the one-sided stages on either side its one-sided values.

    Returns:
      seq: dict of (R, L, ...) arrays tau, q_p, qd_p (n) and c, w, end (scalars per stage),
        L = (N - 1)(1 + 4 substeps) + 1; rec: (N,) indices of the record stages.
    """
    q_p, qd_p, tau_p = (np.asarray(planned[k]) for k in ("q", "qd", "tau"))
    sq, sqd = np.asarray(planned["stage_q"]), np.asarray(planned["stage_qd"])
    R, N, n = q_p.shape
    S = substeps
    per = 1 + 4 * S
    L = (N - 1) * per + 1
    rec = np.arange(N) * per
    j, s, i = np.meshgrid(np.arange(N - 1), np.arange(S), np.arange(4), indexing="ij")
    pos = (j * per + 1 + 4 * s + i).ravel()
    k = (j * S + s).ravel()
    slot = np.asarray(RK_SLOT)[i.ravel()]
    seq = {name: np.zeros((R, L, n), dtype=q_p.dtype) for name in ("tau", "q_p", "qd_p")}
    for name, src, rec_src in (("tau", stage_tau, tau_p), ("q_p", sq, q_p), ("qd_p", sqd, qd_p)):
        seq[name][:, pos] = src[:, k, slot]
        seq[name][:, rec] = rec_src
    c, w, end = np.zeros(L), np.zeros(L), np.zeros(L, dtype=bool)
    c[pos] = np.asarray(RK_C)[i.ravel()]
    w[pos] = np.asarray(RK_W)[i.ravel()]
    end[pos] = i.ravel() == 3
    for name, v in (("c", c), ("w", w), ("end", end)):
        seq[name] = np.broadcast_to(v.astype(q_p.dtype if v.dtype != bool else bool), (R, L)).copy()
    J = _junction_count(planned)
    if J:
        M = (N - 1) * S
        first = lambda m: (m // S) * per + 1 + 4 * (m % S)  # noqa: E731  first stage of step m
        src = {"tau": stage_tau, "q_p": sq, "qd_p": sqd}
        for r in range(R):
            ts = np.asarray(planned["sim_t"][r], np.float64)
            for tj, ks in merged_junctions(np.asarray(planned["junction_t"][r], np.float64), ts):
                before = {name: x[r, M + ks[0], 0] for name, x in src.items()}  # t_j- of the first
                after = {name: x[r, M + ks[-1], 1] for name, x in src.items()}  # t_j+ of the last
                m = int(np.clip(np.searchsorted(ts, tj, side="right") - 1, 0, M - 1))
                h = ts[-1] / M
                snap = JUNCTION_SNAP * h
                if tj - ts[m] <= snap or ts[m + 1] - tj <= snap:  # on a step boundary g
                    g = m if tj - ts[m] <= snap else m + 1
                    for name in src:
                        if g > 0:
                            seq[name][r, first(g - 1) + 3] = before[name]
                        if g < M:
                            seq[name][r, first(g)] = after[name]
                    continue
                split_step(seq, r, first(m), (tj - ts[m]) / h, (ts[m + 1] - tj) / h, before, after)
    return seq, rec


JUNCTION_SNAP = 1e-6
"""A junction closer than this fraction of a step to a step boundary is on it."""


def merged_junctions(tj: np.ndarray, ts: np.ndarray):
    """The junction times ``tj`` (J,) inside the grid ``ts``, those closer than
    :data:`JUNCTION_SNAP` steps merged: a list of (time, [indices into tj]); at most one per
    step (else a one-line error)."""
    h = (ts[-1] - ts[0]) / (ts.size - 1)
    out = []
    for k in np.argsort(tj, kind="stable"):
        if out and tj[k] - out[-1][0] <= JUNCTION_SNAP * h:
            out[-1][1].append(int(k))
        else:
            out.append((float(tj[k]), [int(k)]))
    out = [(t, ks) for t, ks in out if ts[0] < t < ts[-1]]
    steps = [int(np.searchsorted(ts, t, side="right")) - 1 for t, _ in out]
    for a, b, (ta, _), (tb, _) in zip(steps[:-1], steps[1:], out[:-1], out[1:]):
        near = min(ta - ts[a], ts[a + 1] - ta, tb - ts[b], ts[b + 1] - tb) <= JUNCTION_SNAP * h
        if a == b and not near:
            raise JaxEnergyError(f"path junctions at t = {ta:.9g} s and {tb:.9g} s in one simulation step of "
                                 f"{h:g} s: expected at most one per step (raise --substeps)")
    return out


def split_step(seq: dict, r: int, first: int, f1: float, f2: float, before: dict, after: dict) -> None:
    """Replace the 4 RK4 stages of one step (from index ``first`` of row ``r``) by two Heun
    (explicit trapezoid) steps of f1 h and f2 h that meet at a junction: stages at t0+, t_j-
    (the first piece) and t_j+, t1- (the second), each piece evaluated on its own side of the
    acceleration jump. ``before``/``after``: tau, q_p, qd_p at t_j- and t_j+."""
    i = first
    for name in ("tau", "q_p", "qd_p"):
        seq[name][r, i + 1] = before[name]
        seq[name][r, i + 2] = after[name]
    seq["c"][r, i:i + 4] = (0.0, f1, 0.0, f2)
    seq["w"][r, i:i + 4] = (0.5 * f1, 0.5 * f1, 0.5 * f2, 0.5 * f2)
    seq["end"][r, i:i + 4] = (False, True, False, True)


def pad_sequence(seq: dict, length: int) -> dict:
    """Pad the stage axis to ``length`` with inert stages (c = w = 0, zero torque)."""
    L = next(iter(seq.values())).shape[1]
    return {k: np.concatenate([v, np.zeros((v.shape[0], length - L) + v.shape[2:], v.dtype)], axis=1)
            for k, v in seq.items()}


# ----------------------------------------------------------------------------- MJX rollout


def stage_scan(fwd, carry, xs, h, kp, kd):
    """Scan of stages (see the comment above ``RK_C``) for one row; ``fwd(q, v, u)`` returns
    (qacc, tool_p, tool_R)."""

    def body(carry, x):
        q0, v0, aq, av, kq, kv = carry
        q = q0 + x["c"] * h * kq
        v = v0 + x["c"] * h * kv
        u = x["tau"] + kp * (x["q_p"] - q) + kd * (x["qd_p"] - v)
        a, tp, tR = fwd(q, v, u)
        aq, av = aq + x["w"] * h * v, av + x["w"] * h * a
        q0, v0 = jnp.where(x["end"], q0 + aq, q0), jnp.where(x["end"], v0 + av, v0)
        aq, av = jnp.where(x["end"], 0.0 * aq, aq), jnp.where(x["end"], 0.0 * av, av)
        return (q0, v0, aq, av, v, a), dict(q=q, v=v, qacc=a, tau_applied=u, tool_p=tp, tool_R=tR)

    return jax.lax.scan(body, carry, xs)


@functools.partial(jax.jit, static_argnames=("site",))
def mjx_stages(mx, dx, carry, xs, h, kp, kd, site: int):
    """A chunk of the stage sequence of a batch of rows with MJX (leading axis R on
    ``carry``, ``xs`` and ``h``; ``mx``/``dx`` shared model and data template).

    Returns (carry, outputs (R, K, ...)): q, v, qacc, tau_applied, tool_p, tool_R.
    """
    mjx = import_mjx()

    def fwd(q, v, u):
        d = mjx.forward(mx, dx.replace(qpos=q, qvel=v, ctrl=u))
        return d.qacc, d.site_xpos[site], d.site_xmat[site].reshape(3, 3)

    return jax.vmap(lambda c, x, hh: stage_scan(fwd, c, x, hh, kp, kd))(carry, xs, h)


@jax.jit
def mjx_inverse(mx, dx, q, qd, qdd):
    """``mjx.inverse`` joint torques of a (B, n) batch of states."""
    mjx = import_mjx()
    return jax.vmap(lambda a, b, c: mjx.inverse(mx, dx.replace(qpos=a, qvel=b, qacc=c)).qfrc_inverse)(q, qd, qdd)


# Fixed chunk sizes so that one compile serves every task and row count of the same bucket.
STAGE_CHUNK = 1024
INVERSE_CHUNK = 4096


def mjx_rollout(mx, dx, seq: dict, x0, h, kp, kd, site: int):
    """Run a padded stage sequence (R, L) with MJX in chunks; numpy outputs (R, L, ...)."""
    R, L = seq["c"].shape
    Rb = 4 * -(-R // 4)  # a bucket of row counts: one compile
    pad_r = lambda a: np.concatenate([a, np.repeat(a[-1:], Rb - R, axis=0)]) if Rb > R else a  # noqa: E731
    seq = {k: pad_r(v) for k, v in seq.items()}
    q0, v0 = (jnp.asarray(pad_r(np.asarray(x))) for x in x0)
    z = jnp.zeros_like(q0)
    carry = (q0, v0, z, z, z, z)
    hb = jnp.asarray(pad_r(np.asarray(h)))
    outs = []
    for k0 in range(0, L, STAGE_CHUNK):
        xs = {k: jnp.asarray(v[:, k0:k0 + STAGE_CHUNK]) for k, v in seq.items()}
        with allow_rank_promotion():
            carry, out = mjx_stages(mx, dx, carry, xs, hb, kp, kd, site)
        outs.append(out)
    outs = jax.device_get(outs)
    return {k: np.concatenate([o[k] for o in outs], axis=1)[:R] for k in outs[0]}


def mjx_inverse_batch(mx, dx, q, qd, qdd):
    """:func:`mjx_inverse` over any (..., n) batch, in fixed chunks (numpy out)."""
    shape = q.shape
    flat = [np.asarray(x).reshape(-1, shape[-1]) for x in (q, qd, qdd)]
    B = flat[0].shape[0]
    out = []
    for b0 in range(0, B, INVERSE_CHUNK):
        part = [x[b0:b0 + INVERSE_CHUNK] for x in flat]
        m = part[0].shape[0]
        if m < INVERSE_CHUNK:
            part = [np.concatenate([x, np.repeat(x[-1:], INVERSE_CHUNK - m, axis=0)]) for x in part]
        with allow_rank_promotion():
            out.append(np.asarray(mjx_inverse(mx, dx, *map(jnp.asarray, part)))[:m])
    return np.concatenate(out).reshape(shape)


# ----------------------------------------------------------------------------- C MuJoCo rollout


def mujoco_rollout(model, seq: dict, x0, h, kp, kd, site: int, on_row=None, lengths=None):
    """The stage sequence with C MuJoCo ``mj_forward`` in float64 (numpy).

    The rows advance together, one stage at a time: the stage arithmetic is one NumPy operation
    on all rows, and each row has its own ``MjData`` (a row's numbers do not depend on the rows
    before it, a model with constraints included), its input set by one ``mj_setState`` and
    its output read through views taken once.
    Each element sees the operations of a row-by-row loop, in its order (the same numbers).
    ``lengths``: None, or (R,) stages of each row before its padding (:func:`pad_sequence`),
    which is not simulated (its outputs NaN). ``on_row(done)``, if given, is called as the
    stages advance with the rows' worth of stages done (each count from 1 to R once when every
    row has R stages or more).
    """
    R, L = seq["c"].shape
    n = model.nv
    lengths = np.full(R, L) if lengths is None else np.minimum(np.asarray(lengths, int), L)
    # the rows, longest first: those still running at a stage are the first `live`
    order = np.argsort(-lengths, kind="stable")
    lengths = lengths[order]
    data = [mujoco.MjData(model) for _ in range(R)]
    views = [(d, d.qacc, d.site_xpos[site], d.site_xmat[site]) for d in data]
    # each stage's input state [q | v | u] of every row, set in one call (mj_setState)
    state = np.full((L, R, 3 * n), np.nan)
    spec = int(mujoco.mjtState.mjSTATE_QPOS | mujoco.mjtState.mjSTATE_QVEL | mujoco.mjtState.mjSTATE_CTRL)
    out = {"q": state[..., :n], "v": state[..., n:2 * n], "tau_applied": state[..., 2 * n:],
           "qacc": np.full((L, R, n), np.nan), "tool_p": np.full((L, R, 3), np.nan), "tool_R": np.full((L, R, 9), np.nan)}
    kp, kd = np.asarray(kp, np.float64), np.asarray(kd, np.float64)
    h = np.asarray(h, np.float64)[order].reshape(R, 1)
    # x_in = x0 + (c h) k and acc += (w h) k of every stage, (L, R, 1) each
    ch, wh = (np.asarray(seq[k], np.float64)[order].T[:, :, None] * h for k in ("c", "w"))
    end = np.asarray(seq["end"], bool)[order].T
    tau, qp, qdp = (np.asarray(seq[k], np.float64)[order].transpose(1, 0, 2) for k in ("tau", "q_p", "qd_p"))
    q0, v0 = (np.array(x, np.float64).reshape(R, n)[order] for x in x0)
    aq, av, kq, kv = (np.zeros((R, n)) for _ in range(4))
    steps = int(lengths[0]) if R else 0
    running = np.count_nonzero(lengths[None, :] > np.arange(steps)[:, None], axis=1)  # rows live at each stage
    done = R * np.cumsum(running) // max(int(lengths.sum()), 1)  # rows' worth of stages done after each
    for i in range(steps):
        live = int(running[i])
        q, v, a, u, p, rot = (out[k][i, :live] for k in ("q", "v", "qacc", "tau_applied", "tool_p", "tool_R"))
        q0, v0, aq, av, kq, kv = q0[:live], v0[:live], aq[:live], av[:live], kq[:live], kv[:live]
        c, w = ch[i, :live], wh[i, :live]
        np.add(q0, c * kq, out=q)
        np.add(v0, c * kv, out=v)
        np.add(tau[i, :live] + kp * (qp[i, :live] - q), kd * (qdp[i, :live] - v), out=u)
        for (d, d_a, d_p, d_rot), x_r, a_r, p_r, rot_r in zip(views, state[i], a, p, rot):
            mujoco.mj_setState(model, d, x_r, spec)
            mujoco.mj_forward(model, d)
            a_r[:], p_r[:], rot_r[:] = d_a, d_p, d_rot
        aq, av = aq + w * v, av + w * a
        e = end[i, :live, None]
        if e.any():
            q0, v0 = np.where(e, q0 + aq, q0), np.where(e, v0 + av, v0)
            aq, av = np.where(e, 0.0, aq), np.where(e, 0.0, av)
        kq, kv = v, a
        if on_row is not None and done[i] > (done[i - 1] if i else 0):
            on_row(int(done[i]))
    back = np.argsort(order, kind="stable")
    out = {k: x.swapaxes(0, 1)[back] for k, x in out.items()}
    out["tool_R"] = out["tool_R"].reshape(R, L, 3, 3)
    return out


def mujoco_inverse_batch(model, q, qd, qdd):
    """C MuJoCo ``mj_inverse`` over any (..., n) batch of states (numpy, float64)."""
    data = mujoco.MjData(model)
    d_q, d_v, d_a, d_tau = data.qpos, data.qvel, data.qacc, data.qfrc_inverse  # views, taken once
    shape = q.shape
    flat = [np.asarray(x, np.float64).reshape(-1, shape[-1]) for x in (q, qd, qdd)]
    out = np.empty_like(flat[0])
    for q_b, v_b, a_b, tau_b in zip(*flat, out):
        d_q[:], d_v[:], d_a[:] = q_b, v_b, a_b
        mujoco.mj_inverse(model, data)
        tau_b[:] = d_tau
    return out.reshape(shape)


__all__ = ["FEEDFORWARD", "BACKENDS", "import_mjx", "allow_rank_promotion", "make_data", "mjx_model", "cast_floats",
           "check_model", "tool_site", "junction_arc_lengths", "time_at_progress", "junction_times", "one_sided", "sim_grid", "breakpoints_on_grid", "stage_offset", "plan_times", "plan_state", "PLAN_ROWS", "PLAN_TIMES", "pad_to_multiple", "row_bucket", "prepare_plan", "plan", "stage_feedforward",
           "RK_C", "RK_W", "RK_SLOT", "stage_sequence", "JUNCTION_SNAP", "merged_junctions", "split_step", "pad_sequence", "stage_scan", "mjx_stages", "mjx_inverse",
           "STAGE_CHUNK", "INVERSE_CHUNK", "mjx_rollout", "mjx_inverse_batch", "mujoco_rollout",
           "mujoco_inverse_batch"]
