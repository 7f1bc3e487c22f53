"""Three-stage global optimiser of a profile's parameters (energy or manipulability).

Stage 1 (screening) evaluates a large quasi-random batch inside the bounds (a scrambled
Halton sequence, plus the nominal point and the corners of the box) on a coarse *screening*
grid of the task's time axis, with the exact power model.

Stage 2 (descent) runs projected gradient descent from the best ``n_starts`` distinct
candidates: an optax chain (Adam scaling, exponentially decayed learning rate), then
``optax.apply_updates`` and ``optax.projections.projection_box`` onto the bounds after every
step, in unit-box coordinates, on the *smoothed* objective (softplus power, tanh Coulomb
sign) on the same screening grid. The gradient is taken by one-sided finite differences of
the compiled forward kernel (``fd_step`` in unit-box coordinates, pointing into the box):
on the 2-core CPU a reverse-mode gradient of the pipeline costs 45-190 s of XLA compilation
while the finite-difference stencil costs no compile and ``P + 1`` forward evaluations
(P <= 4 parameters). The smoothed objective is C-infinity, so the stencil is accurate to
~1e-5 relative. ``OptimizerOptions(gradient="autodiff")`` takes ``jax.value_and_grad`` of
the same objective instead (one more kernel; the choice for an accelerator). All starts
(and, with :func:`optimize_many`, all problems of a task) step in lockstep through the same
batched kernel; a start stops when its best value changed by less than ``rtol`` over
``window`` steps and its last step moved less than ``xtol`` (its ``converged`` flag).

Smoothing (stage 2 only): softplus temperature 0.5 W per motor (bias at most T log 2 =
0.35 W per motor and instant where the power is near zero, ~0.1 J over a task; the gradient
is what matters) and Coulomb sign ``tanh(qd / 0.05 rad/s)``: with |qdd| ~ 10 rad/s^2 the
transition lasts ~5 ms, comparable to the screening grid's 12-20 ms, so the coarse-grid sum
stays smooth in the parameters; a sharper sign (1e-3 rad/s, 0.1 ms) would make it a
near-step each time a zero crossing passes a sample. Stage 3 reports the exact model.

Stage 3 (final) re-evaluates the finalists (each start's best point and the best screening
candidate) with the *exact* model on the task's own time grid and returns the best feasible.

Compile once: every evaluation of a task goes through one compiled forward kernel over a
fixed-size chunk of *work items*, an item being (family index, padded parameters, a block of
``screen_samples`` sample times, their quadrature weights). Stage 1 and 2 give each item the
screening grid; stage 3 splits the task's exact grid into blocks of that size (zero weights
pad the last one) and adds the partial sums, so the exact figures equal
:func:`jaxenergy.evaluate.evaluate`'s up to summation order. The family is a traced integer
(:func:`jaxenergy.profiles.unified_orientation`) and the kernel returns the exact and the
smoothed energy and both manipulability figures, so one compile per task serves every
family, both objectives and all three stages: the paper's 20 optimisations compile twice.
Compiled executables are cached per process; :func:`enable_compilation_cache` adds JAX's
persistent cache on disk so that a later process skips XLA compilation too.

Limits (:mod:`jaxenergy.limits`): the result carries the feasibility report of the returned
motion on the exact grid (joint position, speed, peak and RMS torque, singularity). By default
they are only reported, like the paper. With ``LimitOptions(enforce=True)`` stages 1-2 add the
smooth limit penalty (:func:`jaxenergy.limits.limit_penalty_weighted` on the screening grid,
with a relative margin) to the objective, the best zero-penalty screening candidate joins the
finalists, and stage 3 excludes every finalist that violates a limit on the exact grid; if
none satisfies them, the best finalist is returned with ``feasible=False`` and the reason.

No NaN escapes: a candidate whose IK branch is lost or whose energy, torques or
manipulability are non-finite is infeasible: excluded from every argmin and counted; a
descent start whose stencil meets an infeasible point stops there (flag ``ok`` False); a
stage without any feasible candidate raises :class:`~jaxenergy.errors.NumericalError` (or
:class:`~jaxenergy.errors.UnreachableError`) naming the stage.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
import time
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from jaxenergy import limits as lim
from jaxenergy import profiles as prof
from jaxenergy.electrical import EnergyOptions, drawn_power, electrical_power
from jaxenergy.errors import JaxEnergyError, NumericalError, UnreachableError
from jaxenergy.evaluate import MIN_MANIPULABILITY, sample
from jaxenergy.robot import Robot, ur5
from jaxenergy.task import ANGLES, Task
from jaxenergy.trajectory import select_branch

try:  # the fused per-sample kernels of the core (tuple-of-scalars form)
    from jaxenergy.electrical import drawn_power_tuple, electrical_power_tuple
    from jaxenergy.kinematics import manipulability_ur
    from jaxenergy.trajectory import joint_state_tuple

    _TUPLE_KERNELS = (joint_state_tuple, electrical_power_tuple, drawn_power_tuple, manipulability_ur)
except ImportError:  # pragma: no cover
    _TUPLE_KERNELS = None

# Objective weights (w_energy, w_inverse_manipulability): Eq. 8 and Eq. 10.
OBJECTIVES = {"energy": (1.0, 0.0), "manipulability": (0.0, 1.0)}


@dataclasses.dataclass(frozen=True)
class OptimizerOptions:
    """Settings of the three stages (all deterministic; see the module docstring).

    Attributes:
      candidates: stage-1 batch of 1-parameter-per-angle families (constant).
      candidates_4: stage-1 batch of families with 2 parameters per angle.
      n_starts: K, stage-2 starts (best distinct stage-1 candidates).
      steps: maximum stage-2 steps.
      learning_rate, final_learning_rate: Adam step in unit-box coordinates, decayed
        exponentially from the first to the second at 3/4 of ``steps``.
      temperature: softplus temperature of the smoothed per-motor power [W] (stage 2).
      sign_eps: ``tanh(qd / eps)`` Coulomb sign of the smoothed model [rad/s] (stage 2).
      fd_step: finite-difference step in unit-box coordinates (stage 2).
      gradient: ``"fd"`` (default): one-sided finite differences of the compiled forward
        kernel (no extra compile); ``"autodiff"``: ``jax.value_and_grad`` of the smoothed
        objective (one more compiled kernel: 45-190 s of XLA compilation on the 2-core CPU,
        worth it on an accelerator).
      screen_samples: samples of the screening grid (also the block size of stage 3).
      chunk: work items per forward call (bounds memory; fixes the compiled shape).
      seed: seed of the Halton scrambling.
      rtol, window, xtol: a start has converged (and stops) when its best smoothed objective
        changed by at most ``rtol`` (relative) over the last ``window`` steps and its last
        projected step moved no parameter by more than ``xtol`` (unit box).
    """

    candidates: int = 512
    candidates_4: int = 1024
    n_starts: int = 4
    steps: int = 60
    learning_rate: float = 0.03
    final_learning_rate: float = 0.001
    temperature: float = 0.5
    sign_eps: float = 0.05
    fd_step: float = 1e-6
    gradient: str = "fd"
    screen_samples: int = 64
    chunk: int = 64
    seed: int = 0
    rtol: float = 1e-5
    window: int = 8
    xtol: float = 2e-3

    def __post_init__(self):
        for name in ("candidates", "candidates_4", "n_starts", "steps", "screen_samples", "chunk", "window"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise JaxEnergyError(f"optimizer option {name} = {v!r}: expected a positive integer")
        if self.screen_samples < 3:
            raise JaxEnergyError(f"optimizer option screen_samples = {self.screen_samples}: expected at least 3")
        for name in ("learning_rate", "final_learning_rate", "temperature", "sign_eps", "fd_step", "rtol", "xtol"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise JaxEnergyError(f"optimizer option {name} = {v!r}: expected a positive number")
        if self.gradient not in ("fd", "autodiff"):
            raise JaxEnergyError(f"optimizer option gradient = {self.gradient!r}: expected 'fd' or 'autodiff'")
        if self.fd_step >= 0.01:
            raise JaxEnergyError(f"optimizer option fd_step = {self.fd_step}: expected a step below 0.01 (unit box)")

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


class Stage(NamedTuple):
    """Diagnostics of one stage of one optimisation."""

    evaluations: int       # candidate evaluations (stage 2: stencil points)
    infeasible: int        # candidates (stage 2: starts) excluded as unreachable or non-finite
    best: float            # best objective of the stage (stages 1-2 on the screening grid)
    wall_s: float          # wall time of the stage, compilation included (shared in optimize_many)
    compile_s: float       # compilation inside the stage


class OptimizeResult(NamedTuple):
    """Outcome of :func:`optimize`.

    Attributes:
      task, profile, objective: what was optimised.
      params: (n_params,) optimal parameters [rad], the profile's native layout.
      energy: exact energy [J] of ``params``.
      manipulability_index: time integral of m(q) [s] (Tables 5-8).
      inverse_manipulability: time integral of 1/m(q) [s] (Eq. 10's objective).
      min_manipulability, peak_joint_speed [rad/s], peak_motor_torque [Nm]: exact figures.
      objective_value: exact objective of ``params`` (energy or inverse manipulability).
      winner: the finalist that won: ``"descent"`` or ``"screening"``.
      converged: (n_starts,) stage-2 convergence flag of each start.
      ok: (n_starts,) start stayed feasible (no infeasible stencil point).
      winner_converged: the winning start converged (True for a screening winner).
      history: per-stage arrays: ``screening`` best-so-far objective over the batch,
        ``descent`` (steps, n_starts) smoothed objective (NaN after a start stopped),
        ``finalists`` exact objective of each finalist.
      stages: name -> :class:`Stage` for ``screening``, ``descent``, ``final``.
      evaluations: candidate + stencil evaluations of this problem (all stages).
      wall_s: wall time [s], compilation included.
      limits: feasibility report of ``params`` on the exact grid
        (:func:`jaxenergy.limits.limits_report_dict`: joint position, speed, peak torque,
        RMS torque, singularity, ``all_ok``).
      feasible: the returned motion satisfies every limit (``limits["all_ok"]``).
      infeasible_reason: "" when feasible; else which limits the returned motion violates
        (with ``LimitOptions(enforce=True)``: no finalist satisfied them).
    """

    task: str
    profile: str
    objective: str
    params: np.ndarray
    energy: float
    manipulability_index: float
    inverse_manipulability: float
    min_manipulability: float
    peak_joint_speed: float
    peak_motor_torque: float
    objective_value: float
    winner: str
    converged: np.ndarray
    ok: np.ndarray
    winner_converged: bool
    history: dict
    stages: dict
    evaluations: int
    wall_s: float
    limits: dict | None = None
    feasible: bool | None = None
    infeasible_reason: str = ""


# ---------------------------------------------------------------------------------------
# Time grids.


def exact_blocks(task: Task, block: int):
    """The task's exact grid in blocks: times (nb, block) [s] and trapezoid weights (nb, block).

    Blocks past the end repeat the final time with weight 0; the weights sum to the
    trapezoidal rule of :func:`jaxenergy.electrical.trapezoid` (h, and h / 2 at both ends).
    """
    n = task.samples
    h = task.step
    nb = -(-n // block)
    t = np.full(nb * block, float(task.duration))
    t[:n] = np.linspace(0.0, task.duration, n)
    w = np.zeros(nb * block)
    w[:n] = h
    w[0] = w[n - 1] = 0.5 * h
    return t.reshape(nb, block), w.reshape(nb, block)


def screening_grid(task: Task, samples: int):
    """Coarse uniform grid of ``samples`` times over [0, T] [s] and its trapezoid weights."""
    t = np.linspace(0.0, task.duration, samples)
    h = task.duration / (samples - 1)
    w = np.full(samples, h)
    w[0] = w[-1] = 0.5 * h
    return t, w


# ---------------------------------------------------------------------------------------
# The forward kernel (one work item; vmapped over a chunk and jitted below).


class Partial(NamedTuple):
    """Figures of one work item: sums (and extrema) over its block of samples (NumPy)."""

    energy: np.ndarray
    energy_smooth: np.ndarray
    inverse_manipulability: np.ndarray
    manipulability_index: np.ndarray
    min_manipulability: np.ndarray
    peak_joint_speed: np.ndarray
    peak_motor_torque: np.ndarray
    valid: np.ndarray
    finite: np.ndarray
    penalty: np.ndarray       # limit penalty (LimitOptions.enforce; zeros otherwise)
    within_limits: np.ndarray  # every limit ratio <= 1 on the block (LimitOptions.enforce; True otherwise)


class Streams(NamedTuple):
    """Per-sample output of the kernel for one work item: (b,) or (b, n) arrays."""

    drawn: jax.Array          # power drawn, exact model [W]
    drawn_smooth: jax.Array   # power drawn, smoothed model [W]
    manipulability: jax.Array
    valid: jax.Array          # bool
    rpy: jax.Array            # (b, 3) task angles [rad]
    qd: jax.Array             # (b, n) joint speeds [rad/s]
    tau_m: jax.Array          # (b, n) motor torques [Nm]
    power: jax.Array          # (b, n) per-motor electrical power [W]
    q: jax.Array              # (b, n) joint angles [rad] (for the limit report)


def _sample_scalars(robot: Robot, task: Task, rpy_fn, branch, t, exact: EnergyOptions, smooth: EnergyOptions):
    """The per-sample quantities of :class:`Streams` as a flat tuple of scalars.

    Flat scalar outputs (no stacked (n,) arrays) keep the whole per-sample pipeline one
    elementwise multi-output loop under ``vmap``: 2.5-3x faster on the CPU than the stacked
    :func:`jaxenergy.evaluate.sample` form (measured, 64 x 64 sample chunks). Uses the
    tuple-form kernels of the core when present, else :func:`jaxenergy.evaluate.sample`.
    """
    n = robot.n_joints
    rpy = rpy_fn(t)
    if _TUPLE_KERNELS is not None:
        joint_state_tuple, electrical_power_tuple, drawn_power_tuple, manipulability_ur = _TUPLE_KERNELS
        q, qd, qdd, valid = joint_state_tuple(robot, task, rpy_fn, branch, t)
        power, tau_m, _, _ = electrical_power_tuple(robot, q, qd, qdd, exact)
        power_s, _, _, _ = electrical_power_tuple(robot, q, qd, qdd, smooth)
        drawn, drawn_s, m = drawn_power_tuple(power, exact), drawn_power_tuple(power_s, smooth), manipulability_ur(robot, q)
    else:  # pragma: no cover - older core without the tuple-form kernels
        smp = sample(robot, task, rpy_fn, branch, t, exact)
        power_s, _ = electrical_power(robot, smp.q, smp.qd, smp.qdd, smooth)
        q, qd, tau_m, power = ([x[i] for i in range(n)] for x in (smp.q, smp.qd, smp.tau_m, smp.power))
        drawn, drawn_s, m, valid = smp.drawn, drawn_power(power_s, smooth), smp.manipulability, smp.valid
    return (drawn, drawn_s, m, valid, *[rpy[i] for i in range(3)], *qd, *tau_m, *power, *q)


def _streams_from_flat(flat, n: int) -> Streams:
    """Reassemble the flat kernel outputs (each (items, b)) into :class:`Streams` (NumPy)."""
    flat = [np.asarray(x) for x in flat]
    vec = [np.stack(flat[k:k + m], axis=-1) for k, m in ((4, 3), (7, n), (7 + n, n), (7 + 2 * n, n), (7 + 3 * n, n))]
    return Streams(flat[0], flat[1], flat[2], flat[3], *vec)


def _item(robot: Robot, task: Task, family, params, t, exact: EnergyOptions, smooth: EnergyOptions):
    """The pipeline of one candidate at a block of sample times ``t`` (b,) [s]: flat (b,) outputs.

    Elementwise over the samples (the reductions happen outside, in NumPy, so XLA fuses the
    whole per-sample pipeline into one loop and computes it once).
    """
    rpy_fn = prof.unified_orientation(task, family, params)
    branch = select_branch(robot, task, rpy_fn, jnp.zeros((), dtype=t.dtype))
    return jax.vmap(lambda ti: _sample_scalars(robot, task, rpy_fn, branch, ti, exact, smooth))(t)


def _gradient_fn(task: Task, smooth: EnergyOptions, penalty):
    """Value, gradient and validity of the smoothed objective of items (autodiff, screening grid)."""

    def objective(robot, family, params, t, w, weights):
        st = _item(robot, task, family, params, t, smooth, smooth)
        n = robot.n_joints
        value = (weights[0] * jnp.sum(w * st[1])
                 + weights[1] * jnp.sum(w / jnp.maximum(st[2], MIN_MANIPULABILITY)))
        if penalty is not None:
            q, qd, tau = (jnp.stack(st[k:k + n], axis=-1) for k in (7 + 3 * n, 7, 7 + n))
            value = value + lim.limit_penalty_weighted(robot, q, qd, tau, w, penalty[0], penalty[1], xp=jnp)
        return value, jnp.all(st[3] | (w <= 0))

    def run(robot, family, params, t, w, weights):
        vg = jax.value_and_grad(lambda p, f, wt: objective(robot, f, p, t, w, wt), has_aux=True)
        (value, valid), grad = jax.vmap(vg)(params, family, weights)
        return value, grad, valid

    return run


def _forward_fn(task: Task, exact: EnergyOptions, smooth: EnergyOptions):
    def run(robot, family, params, t):
        return jax.vmap(lambda a, b, c: _item(robot, task, a, b, c, exact, smooth))(family, params, t)

    return run


def _reduce(st: Streams, w: np.ndarray) -> Partial:
    """Partial figures of items from their streams (n, b) and quadrature weights (n, b)."""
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


_COMPILED: dict = {}
_COMPILE_SECONDS: dict = {}


def _executable(key, build, args):
    """Compile ``build()`` for ``args`` once per (key, shapes) in this process; (exe, seconds)."""
    leaves = jax.tree_util.tree_leaves(args)
    full = (key, tuple((np.shape(x), np.asarray(x).dtype.str) for x in leaves))
    if full in _COMPILED:
        return _COMPILED[full], 0.0
    t0 = time.perf_counter()
    exe = jax.jit(build()).lower(*args).compile()
    dt = time.perf_counter() - t0
    _COMPILED[full] = exe
    _COMPILE_SECONDS[full] = dt
    return exe, dt


def compile_stats() -> dict:
    """Kernels compiled in this process: ``count`` and ``total_s`` (lowering included)."""
    return {"count": len(_COMPILE_SECONDS), "total_s": float(sum(_COMPILE_SECONDS.values())),
            "each_s": [round(v, 3) for v in _COMPILE_SECONDS.values()]}


def clear_compiled() -> None:
    """Forget the compiled kernels of this process (the next call compiles again)."""
    _COMPILED.clear()
    _COMPILE_SECONDS.clear()


def enable_compilation_cache(path: str | None = None) -> str:
    """Switch on JAX's persistent compilation cache: a later process skips XLA compilation.

    Directory: ``path``, else ``$JAXENERGY_CACHE_DIR``, else ``~/.cache/jaxenergy/xla``.
    Tracing still runs (a few seconds per kernel). Returns the directory.
    """
    path = path or os.environ.get("JAXENERGY_CACHE_DIR") or os.path.join(
        os.path.expanduser("~"), ".cache", "jaxenergy", "xla")
    os.makedirs(path, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", path)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
    return path


class Evaluator:
    """Batched, chunked, compiled evaluation of work items of one task.

    Args:
      robot, task: what is evaluated.
      options: the exact energy model; ``smooth`` its smoothed variant (stage 2).
      chunk: items per compiled call; block: samples per item.
    """

    def __init__(self, robot: Robot, task: Task, options: EnergyOptions, smooth: EnergyOptions,
                 chunk: int, block: int):
        self.robot, self.task, self.options, self.smooth = robot, task, options, smooth
        self.chunk, self.block = chunk, block
        self.compile_s = 0.0
        self.items = 0
        self.penalty = None   # (scale, margin) of the limit penalty in run(); set by LimitOptions.enforce

    def _chunked(self, key, build, n: int, args_of):
        """Run the compiled kernel ``build()`` over ``n`` items in chunks of ``self.chunk``.

        ``args_of(take)`` gives the kernel's arguments, applying ``take`` to each per-item
        array (leading axis n): ``take`` slices one chunk, padding the last one by repeating
        its first item, so that every call has one shape (one compile). Returns the outputs,
        each concatenated over the items (NumPy).
        """
        out = []
        for a in range(0, n, self.chunk):
            b = min(a + self.chunk, n)
            pad = self.chunk - (b - a)

            def take(x):
                x = np.asarray(x[a:b])
                return np.concatenate([x, np.repeat(x[:1], pad, axis=0)]) if pad else x

            args = args_of(take)
            exe, dt = _executable(key, build, args)
            self.compile_s += dt
            out.append([np.asarray(x)[:b - a] for x in jax.device_get(exe(*args))])
        self.items += n
        return [np.concatenate([o[i] for o in out]) for i in range(len(out[0]))]

    def streams(self, family, params, t) -> Streams:
        """Items: family (n,), padded params (n, P), times (n, block) -> per-sample streams (NumPy)."""
        flat = self._chunked(("forward", self.task, self.options, self.smooth),
                             lambda: _forward_fn(self.task, self.options, self.smooth), params.shape[0],
                             lambda take: (self.robot, take(family).astype(np.int32), take(params), take(t)))
        return _streams_from_flat(flat, self.robot.n_joints)

    def run(self, family, params, t, w) -> Partial:
        """Partial figures of items (times and weights (n, block))."""
        st = self.streams(family, params, t)
        part = _reduce(st, np.asarray(w))
        if self.penalty is not None:  # smooth limit penalty of each item's block (one block: screening grid)
            scale, margin = self.penalty
            with np.errstate(invalid="ignore", over="ignore"):
                pen = lim.limit_penalty_weighted(self.robot, st.q, st.qd, st.tau_m, np.asarray(w), scale, margin)
                inside = lim.limit_penalty_weighted(self.robot, st.q, st.qd, st.tau_m, np.asarray(w), 1.0, 0.0) == 0
            part = part._replace(penalty=pen, within_limits=inside)
        return part

    def value_and_grad(self, family, padded, weights):
        """Smoothed objective, its gradient w.r.t. the padded parameters and validity (autodiff).

        Items (n,) of family, padded parameters (n, P) and objective weights (n, 2) on the
        screening grid; chunked like :meth:`streams` (one more compiled kernel).
        """
        ts, ws = screening_grid(self.task, self.block)
        return tuple(self._chunked(
            ("gradient", self.task, self.smooth, self.penalty),
            lambda: _gradient_fn(self.task, self.smooth, self.penalty), padded.shape[0],
            lambda take: (self.robot, take(family).astype(np.int32), take(padded), ts, ws, take(weights))))

    def screen(self, family, padded) -> Partial:
        """Every padded candidate (n, P) of ``family`` (n,) on the screening grid."""
        ts, ws = screening_grid(self.task, self.block)
        n = padded.shape[0]
        return self.run(family, padded, np.broadcast_to(ts, (n, self.block)), np.broadcast_to(ws, (n, self.block)))

    def exact(self, family, padded) -> "Figures":
        """Exact figures of padded candidates (n, P) on the task's grid (every block of every one)."""
        return self.exact_series(family, padded)[0]

    def exact_series(self, family, padded):
        """:meth:`exact` and the candidates' streams on the task's grid, (n, N, ...) each."""
        tb, wb = exact_blocks(self.task, self.block)
        nb = tb.shape[0]
        n = padded.shape[0]
        st = self.streams(np.repeat(family, nb), np.repeat(padded, nb, axis=0), np.tile(tb, (n, 1)))
        part = _reduce(st, np.tile(wb, (n, 1)))
        N = self.task.samples
        series = Streams(*(np.asarray(x).reshape((n, nb * self.block) + np.shape(x)[2:])[:, :N] for x in st))
        return self._figures(part, n, nb), series

    @staticmethod
    def _figures(part: Partial, n: int, nb: int) -> "Figures":
        """Figures of n candidates from the partials of their nb blocks each."""

        def red(x, f):
            return f(x.reshape(n, nb), axis=1)

        return Figures(
            energy=red(part.energy, np.sum), inverse_manipulability=red(part.inverse_manipulability, np.sum),
            manipulability_index=red(part.manipulability_index, np.sum),
            min_manipulability=red(part.min_manipulability, np.min),
            peak_joint_speed=red(part.peak_joint_speed, np.max),
            peak_motor_torque=red(part.peak_motor_torque, np.max),
            valid=red(part.valid, np.all), finite=red(part.finite, np.all))


    def series(self, kind: str, params) -> dict:
        """Time series of one candidate on the task's exact grid (for plots), NumPy arrays.

        Keys: ``t`` (N,) [s], ``rpy`` (N, 3) [rad], ``qd`` (N, n) [rad/s], ``motor_speed``
        (N, n) [rad/s] (``gear_ratio * qd``), ``tau_m`` (N, n) [Nm], ``power`` (N, n) [W],
        ``drawn`` (N,) [W], ``manipulability`` (N,).
        """
        padded = prof.pad_params(self.task, kind, params)[None]
        tb, _ = exact_blocks(self.task, self.block)
        nb = tb.shape[0]
        st = self.streams(np.full(nb, prof.family_index(kind)), np.repeat(padded, nb, axis=0), tb)
        n = self.task.samples

        def flat(x):
            return np.asarray(x).reshape((nb * self.block,) + np.shape(x)[2:])[:n]

        qd = flat(st.qd)
        return {"t": flat(tb), "rpy": flat(st.rpy), "qd": qd,
                "motor_speed": qd * np.asarray(self.robot.gear_ratio)[None, :], "tau_m": flat(st.tau_m),
                "power": flat(st.power), "drawn": flat(st.drawn), "manipulability": flat(st.manipulability)}


class Figures(NamedTuple):
    """Exact figures of a batch of candidates, NumPy arrays (B,)."""

    energy: np.ndarray
    inverse_manipulability: np.ndarray
    manipulability_index: np.ndarray
    min_manipulability: np.ndarray
    peak_joint_speed: np.ndarray
    peak_motor_torque: np.ndarray
    valid: np.ndarray
    finite: np.ndarray

    @property
    def feasible(self) -> np.ndarray:
        """Reachable on the chosen branch and every figure finite."""
        return self.valid & self.finite & np.isfinite(self.energy) & np.isfinite(self.inverse_manipulability)


def _evaluator(robot, task, options, opt: OptimizerOptions) -> Evaluator:
    return Evaluator(robot, task, options, options.smooth(opt.temperature, opt.sign_eps), opt.chunk,
                     opt.screen_samples)


def evaluate_candidates(task: Task, kind: str, params, robot: Robot | None = None,
                        options: EnergyOptions = EnergyOptions(),
                        opt: OptimizerOptions = OptimizerOptions()) -> Figures:
    """Exact figures of a batch of candidates (B, n_params) on the task's own grid.

    Compiled once per task (shared with :func:`optimize`), chunked; equal to
    :func:`jaxenergy.api.evaluate_batch` up to summation order. ``kind="none"``: nominal.
    """
    robot = ur5() if robot is None else robot
    if kind == "none":
        kind, params = "constant", [prof.nominal_params(task, "constant")]
    params = np.asarray(params, dtype=float)
    params = params.reshape(1, -1) if params.ndim == 1 else params
    expected = prof.n_params(task, kind)
    if params.ndim != 2 or params.shape[1] != expected:
        raise JaxEnergyError(f"profile {kind!r} on task {task.name!r} takes {expected} parameters, "
                             f"got an array of shape {params.shape}")
    padded = np.stack([prof.pad_params(task, kind, p) for p in params])
    ev = _evaluator(robot, task, options, opt)
    return ev.exact(np.full(len(padded), prof.family_index(kind)), padded)


def baseline(task: Task, robot: Robot | None = None, options: EnergyOptions = EnergyOptions(),
             opt: OptimizerOptions = OptimizerOptions()) -> Figures:
    """Exact figures (1,) of the nominal orientation: the paper's "no optimisation" row."""
    return evaluate_candidates(task, "none", None, robot, options, opt)


# ---------------------------------------------------------------------------------------
# Quasi-random candidates.

_PRIMES = (2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37, 41, 43, 47, 53)


def halton(n: int, dim: int, seed: int = 0) -> np.ndarray:
    """(n, dim) scrambled Halton points in [0, 1) (fixed seed, deterministic).

    Dimension d uses the d-th prime base; every digit position of every dimension has its
    own random permutation of the nonzero digits (0 stays fixed), drawn from
    ``numpy.random.default_rng(seed)``: random-permutation scrambling, which keeps the low
    discrepancy and removes the correlation of the plain sequence. Point i is index i + 1.
    """
    if dim > len(_PRIMES):
        raise JaxEnergyError(f"halton dim = {dim}: expected at most {len(_PRIMES)}")
    rng = np.random.default_rng(seed)
    idx = np.arange(1, n + 1)
    out = np.zeros((n, dim))
    for d in range(dim):
        base = _PRIMES[d]
        digits = max(1, int(math.ceil(math.log(n + 1, base))) + 1)
        perms = [np.concatenate([[0], 1 + rng.permutation(base - 1)]) for _ in range(digits)]
        k = idx.copy()
        f = 1.0 / base
        x = np.zeros(n)
        for j in range(digits):
            x += f * perms[j][k % base]
            k //= base
            f /= base
        out[:, d] = x
    return out


def candidates(task: Task, kind: str, n: int, seed: int = 0) -> np.ndarray:
    """Stage-1 candidates (max(n, 1 + 2^P), P) in native parameters [rad].

    The nominal point, the 2^P corners of the box, then scrambled Halton points mapped into
    the box.
    """
    lower, upper = (np.asarray(b, dtype=float) for b in prof.param_bounds(task, kind))
    dim = lower.size
    nominal = np.clip(np.asarray(prof.nominal_params(task, kind), dtype=float), lower, upper)
    corners = np.array([[(upper if (c >> i) & 1 else lower)[i] for i in range(dim)] for c in range(2 ** dim)])
    special = np.vstack([nominal[None], corners])
    u = halton(max(n - len(special), 1), dim, seed)
    return np.vstack([special, lower + (upper - lower) * u])[:max(n, len(special))]


# ---------------------------------------------------------------------------------------
# The optimiser.


def _validate(task: Task, kind: str, objective: str) -> None:
    if objective not in OBJECTIVES:
        raise JaxEnergyError(f"objective {objective!r}: expected one of {', '.join(OBJECTIVES)}")
    if kind == "none":
        raise JaxEnergyError("profile 'none' has no parameters to optimise: expected one of "
                             + ", ".join(prof.family_names()))
    prof.get_profile(kind)
    if not task.free:
        raise JaxEnergyError(f"task {task.name!r} has no free angle: nothing to optimise")
    for i, a in enumerate(ANGLES):
        lo, hi = task.lower[i], task.upper[i]
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise JaxEnergyError(f"task {task.name!r}: bounds of {a} [{lo}, {hi}]: expected finite numbers")
        if a in task.free and not lo < hi:
            raise JaxEnergyError(f"task {task.name!r}: bounds of free angle {a} [{lo}, {hi}]: "
                                 "expected lower < upper")


class _Problem:
    """Book-keeping of one (task, kind, objective) inside :func:`optimize_many`."""

    def __init__(self, task, kind, objective):
        self.task, self.kind, self.objective = task, kind, objective
        self.weights = np.array(OBJECTIVES[objective])
        self.family = prof.family_index(kind)
        lo, hi = (np.asarray(b, dtype=float) for b in prof.param_bounds(task, kind))
        self.lower_n, self.upper_n = lo, hi
        self.mask = prof.param_mask(task, kind)
        self.lower = prof.pad_params(task, kind, lo)
        self.span = np.where(self.mask > 0, prof.pad_params(task, kind, hi) - self.lower, 1.0)
        self.stages = {}

    def to_x(self, u):
        return self.lower + self.span * u

    def obj(self, part, smooth=False, penalty=True):
        e = part.energy_smooth if smooth else part.energy
        value = self.weights[0] * e + self.weights[1] * part.inverse_manipulability
        # the limit penalty (zeros unless LimitOptions.enforce)
        return value + part.penalty if penalty else value


def _schedule(steps: int, learning_rate: float, final_learning_rate: float):
    """Exponential decay from ``learning_rate`` to ``final_learning_rate`` at 3/4 of ``steps``."""
    rate = (final_learning_rate / learning_rate) ** (1.0 / max(1.0, 0.75 * steps))
    return optax.exponential_decay(learning_rate, 1, rate, end_value=final_learning_rate * rate ** (0.25 * steps))


@functools.lru_cache(maxsize=None)
def _descent_step(steps: int, learning_rate: float, final_learning_rate: float):
    """(optax chain, jitted projected step) for the stacked starts (M, P) in the unit box."""
    schedule = _schedule(steps, learning_rate, final_learning_rate)
    tx = optax.chain(optax.scale_by_adam(), optax.scale_by_learning_rate(schedule))

    @jax.jit
    def update(state, u, g, active):
        updates, new_state = tx.update(g, state, u)
        u_new = optax.projections.projection_box(optax.apply_updates(u, updates), 0.0, 1.0)
        return new_state, jnp.where(active[:, None], u_new, u)

    return tx, update


def optimize(task: Task, kind: str, objective: str = "energy", robot: Robot | None = None,
             options: EnergyOptions = EnergyOptions(), opt: OptimizerOptions = OptimizerOptions(),
             progress: Callable | None = None, limits: lim.LimitOptions = lim.LimitOptions()) -> OptimizeResult:
    """Optimise one profile family's parameters on a task (three stages; deterministic).

    Args:
      task: the task (free angles and their bounds, path).
      kind: profile family (a registered name; not ``none``).
      objective: ``"energy"`` (Eq. 8) or ``"manipulability"`` (Eq. 10, minimise the
        integral of 1/m).
      robot: parameters (default UR5).
      options: the exact energy model used to screen and to report; stage 2 uses
        ``options.smooth(opt.temperature, opt.sign_eps)``.
      opt: optimiser settings.
      progress: optional ``progress(stage, done, total)`` callback.
      limits: :class:`jaxenergy.limits.LimitOptions`. Default: report the joint position,
        speed and torque limits of the optimum (``result.limits``), like the paper, without
        constraining it. ``enforce=True``: stages 1-2 minimise objective + smooth limit
        penalty (screening grid), stage 3 returns the best finalist that satisfies every
        limit on the exact grid; if none does, the best one with ``feasible=False`` and
        ``infeasible_reason``.

    Returns:
      :class:`OptimizeResult` with the exact figures of the best feasible finalist.
    """
    return optimize_many([(task, kind, objective)], robot, options, opt, progress, limits)[0]


def optimize_many(problems, robot: Robot | None = None, options: EnergyOptions = EnergyOptions(),
                  opt: OptimizerOptions = OptimizerOptions(), progress: Callable | None = None,
                  limits: lim.LimitOptions = lim.LimitOptions()) -> list:
    """Optimise several (task, kind, objective) problems in lockstep (same results as one by one).

    Problems of one task share the compiled kernel and every batch of work items; problems
    with the same (task, kind) share the stage-1 evaluations.

    Returns:
      list of :class:`OptimizeResult`, in the order of ``problems``.
    """
    t_all = time.perf_counter()
    robot = ur5() if robot is None else robot
    problems = [tuple(p) for p in problems]
    for task, kind, objective in problems:
        _validate(task, kind, objective)
    results = [None] * len(problems)
    tasks = list(dict.fromkeys(p[0] for p in problems))
    for task in tasks:
        idx = [i for i, p in enumerate(problems) if p[0] == task]
        ev = _evaluator(robot, task, options, opt)
        for i, r in zip(idx, _optimize_task(ev, [problems[i] for i in idx], opt, progress, limits)):
            results[i] = r
    wall = time.perf_counter() - t_all
    if len(problems) == 1:
        results[0] = results[0]._replace(wall_s=wall)
    return results


def _optimize_task(ev: Evaluator, problems, opt: OptimizerOptions, progress,
                   limits: lim.LimitOptions = lim.LimitOptions()) -> list:
    task = ev.task
    ev.penalty = (float(limits.scale), float(limits.margin)) if limits.enforce else None
    probs = [_Problem(*p) for p in problems]
    t_start = time.perf_counter()

    # Stage 1: screening on the coarse grid (exact power model), shared per kind.
    t0 = time.perf_counter()
    c0 = ev.compile_s
    kinds = list(dict.fromkeys(p.kind for p in probs))
    native = {k: candidates(task, k, opt.candidates if prof.get_profile(k).n_params == 1 else opt.candidates_4,
                            opt.seed) for k in kinds}
    padded = {k: np.stack([prof.pad_params(task, k, x) for x in native[k]]) for k in kinds}
    fam = np.concatenate([np.full(len(padded[k]), prof.family_index(k)) for k in kinds])
    allp = np.concatenate([padded[k] for k in kinds])
    if progress:
        progress("screening", 0, len(allp))
    parts, offset = {}, 0
    for a in range(0, len(allp), 16 * opt.chunk):  # a few chunks at a time, for the progress display
        parts[a] = ev.screen(fam[a:a + 16 * opt.chunk], allp[a:a + 16 * opt.chunk])
        if progress:
            progress("screening", min(a + 16 * opt.chunk, len(allp)), len(allp))
    part = Partial(*(np.concatenate([getattr(parts[a], f) for a in sorted(parts)]) for f in Partial._fields))
    by_kind = {}
    for k in kinds:
        n = len(padded[k])
        by_kind[k] = Partial(*(x[offset:offset + n] for x in part))
        offset += n
    t1 = time.perf_counter()
    screen_wall, screen_compile = t1 - t0, ev.compile_s - c0

    for p in probs:
        pk = by_kind[p.kind]
        val = p.obj(pk)
        feas = pk.valid & pk.finite & np.isfinite(val)
        if not feas.any():
            if not pk.valid.any():
                raise UnreachableError(f"task {task.name!r}, profile {p.kind!r}: no screening candidate keeps "
                                       "the path inside the arm's workspace on the IK branch (stage 1: screening)")
            raise NumericalError(f"task {task.name!r}, profile {p.kind!r}: every screening candidate is "
                                 "non-finite (stage 1: screening)")
        val = np.where(feas, val, np.inf)
        order = np.argsort(val, kind="stable")
        starts = []
        for i in order:
            if not feas[i] or len(starts) == opt.n_starts:
                break
            if all(np.max(np.abs(padded[p.kind][i] - padded[p.kind][j]) * p.mask) > 1e-12 for j in starts):
                starts.append(i)
        while len(starts) < opt.n_starts:  # fewer distinct feasible candidates than starts
            starts.append(starts[len(starts) % len(starts)])
        p.screen_best = padded[p.kind][order[0]]
        p.screen_feasible = None  # enforce: also finalist, the best candidate within the limits
        if limits.enforce:
            zero = feas & pk.within_limits
            j = int(np.argmin(np.where(zero, p.obj(pk, penalty=False), np.inf)))
            if zero.any() and j != order[0]:
                p.screen_feasible = padded[p.kind][j]
        p.u0 = np.clip((padded[p.kind][starts] - p.lower) / p.span, 0.0, 1.0) * p.mask
        p.history = {"screening": np.minimum.accumulate(val),
                     "screening_reasons": lim.reason_counts(lim.reason_codes(pk))}  # why candidates were excluded
        p.stages["screening"] = Stage(len(val), int((~feas).sum()), float(val[order[0]]), screen_wall, screen_compile)

    # Stage 2: projected gradient descent (optax) on the smoothed objective, all starts in lockstep.
    t0 = time.perf_counter()
    c0 = ev.compile_s
    K = opt.n_starts
    U = np.concatenate([p.u0 for p in probs])                       # (M, P)
    M, P = U.shape
    owner = np.repeat(np.arange(len(probs)), K)
    masks = np.stack([probs[o].mask for o in owner])
    active = np.ones(M, dtype=bool)
    ok = np.ones(M, dtype=bool)
    converged = np.zeros(M, dtype=bool)
    best_u = U.copy()
    best_J = np.full(M, np.inf)
    hist = np.full((opt.steps, M), np.nan)
    stencil_evals = np.zeros(M, dtype=int)
    last_move = np.full(M, np.inf)
    tx, update = _descent_step(opt.steps, float(opt.learning_rate), float(opt.final_learning_rate))
    state = tx.init(jnp.asarray(U))
    dims = [np.flatnonzero(m > 0) for m in masks]

    def record(step, r, J):
        """Value J of start r at this step: history, best point, convergence."""
        hist[step, r] = J
        if J < best_J[r]:
            best_J[r], best_u[r] = J, U[r].copy()
        if step >= opt.window and last_move[r] <= opt.xtol:
            past = np.nanmin(hist[:step - opt.window + 1, r])
            if abs(past - best_J[r]) <= opt.rtol * max(abs(best_J[r]), 1e-12):
                converged[r] = True
                active[r] = False

    def fail(r):
        ok[r] = False
        active[r] = False

    for step in range(opt.steps):
        rows = np.flatnonzero(active)
        if rows.size == 0:
            break
        if progress:
            progress("descent", step, opt.steps)
        G = np.zeros((M, P))
        if opt.gradient == "autodiff":
            X = np.stack([probs[owner[r]].to_x(U[r]) for r in rows])
            vals, gx, valid = ev.value_and_grad(np.array([probs[owner[r]].family for r in rows]), X,
                                                np.stack([probs[owner[r]].weights for r in rows]))
            for i, r in enumerate(rows):
                g = gx[i] * probs[owner[r]].span  # chain rule to unit-box coordinates
                stencil_evals[r] += 1
                if not (valid[i] and np.isfinite(vals[i]) and np.all(np.isfinite(g))):
                    fail(r)
                    continue
                G[r] = g
                record(step, r, vals[i])
        else:
            # stencil: the point, then one step along each active parameter, into the box
            pts, fams, where_ = [], [], []
            for r in rows:
                pts.append(U[r])
                fams.append(probs[owner[r]].family)
                for d in dims[r]:
                    e = U[r].copy()
                    h = opt.fd_step if U[r, d] + opt.fd_step <= 1.0 else -opt.fd_step
                    e[d] += h
                    pts.append(e)
                    fams.append(probs[owner[r]].family)
                where_.append(len(pts))
            pts = np.array(pts)
            X = np.stack([probs[owner[r]].to_x(u)
                          for r, u in zip(np.repeat(rows, [1 + len(dims[r]) for r in rows]), pts)])
            part = ev.screen(np.array(fams), X)
            start = 0
            for r, stop in zip(rows, where_):
                p = probs[owner[r]]
                vals = p.obj(Partial(*(x[start:stop] for x in part)), smooth=True)
                feas = part.valid[start:stop] & part.finite[start:stop] & np.isfinite(vals)
                stencil_evals[r] += stop - start
                if not feas.all():
                    fail(r)
                    start = stop
                    continue
                J = vals[0]
                for j, d in enumerate(dims[r]):
                    h = pts[start + 1 + j][d] - pts[start][d]
                    G[r, d] = (vals[1 + j] - J) / h
                start = stop
                record(step, r, J)
        state, Un = update(state, jnp.asarray(U), jnp.asarray(G * masks), jnp.asarray(active))
        Un = np.asarray(Un)
        last_move = np.where(active, np.max(np.abs(Un - U), axis=1), last_move)
        U = Un
    t1 = time.perf_counter()
    descent_wall, descent_compile = t1 - t0, ev.compile_s - c0
    if progress:
        progress("descent", opt.steps, opt.steps)
    for n_, p in enumerate(probs):
        rows = np.flatnonzero(owner == n_)
        if not np.isfinite(best_J[rows]).any():
            raise NumericalError(f"task {task.name!r}, profile {p.kind!r}, objective {p.objective!r}: every "
                                 "descent start met a non-finite or unreachable point (stage 2: descent)")
        p.rows = rows
        p.history["descent"] = hist[:, rows]
        p.stages["descent"] = Stage(int(stencil_evals[rows].sum()), int((~ok[rows]).sum()),
                                    float(np.min(best_J[rows])), descent_wall, descent_compile)

    # Stage 3: exact re-evaluation of the finalists on the task's grid.
    t0 = time.perf_counter()
    c0 = ev.compile_s
    if progress:
        progress("final", 0, 1)
    fin, fam_f = [], []
    for p in probs:
        rows = [r for r in p.rows if np.isfinite(best_J[r])]
        extra = [] if p.screen_feasible is None else [p.screen_feasible[None]]
        p.finalists = np.vstack([p.to_x(best_u[r]) for r in rows] + [p.screen_best[None]] + extra)
        p.sources = ["descent"] * len(rows) + ["screening"] * (1 + len(extra))
        p.start_of = rows + [-1] * (1 + len(extra))
        fin.append(p.finalists)
        fam_f += [p.family] * len(p.finalists)
    fig_all, series_all = ev.exact_series(np.array(fam_f), np.vstack(fin))
    # the limit report of every finalist on the exact grid (jaxenergy.limits; eager, no compile)
    t_grid = np.linspace(0.0, task.duration, task.samples)
    with np.errstate(invalid="ignore"):
        summ_all = lim.limit_summary_batch(ev.robot, t_grid, series_all, limits.singularity_threshold)
    lim_ok_all = np.asarray(lim.feasible(summ_all))
    t1 = time.perf_counter()
    if progress:
        progress("final", 1, 1)
    out, offset = [], 0
    for n_, p in enumerate(probs):
        n = len(p.finalists)
        fig = Figures(*(x[offset:offset + n] for x in fig_all))
        lim_ok = lim_ok_all[offset:offset + n]
        summ = lim.take(summ_all, slice(offset, offset + n))
        offset += n
        val = p.weights[0] * fig.energy + p.weights[1] * fig.inverse_manipulability
        feas = fig.feasible & np.isfinite(val)
        if not feas.any():
            raise NumericalError(f"task {task.name!r}, profile {p.kind!r}, objective {p.objective!r}: every "
                                 "finalist is non-finite or unreachable (stage 3: final)")
        if limits.enforce and (feas & lim_ok).any():
            feas = feas & lim_ok  # never return a limit-violating finalist while a feasible one exists
        k = int(np.argmin(np.where(feas, val, np.inf)))
        report = lim.limits_report_dict(lim.take(summ, k))
        reason = ""
        if not report["all_ok"]:
            reason = ("no finalist satisfies the limits; the best violates: " if limits.enforce
                      else "limits not enforced; the optimum violates: ") + lim.violations_text(report)
        p.history["finalists_within_limits"] = lim_ok
        p.history["finalist_reasons"] = np.asarray(lim.reason_codes(fig, None, summ))  # jaxenergy.limits bitmask
        p.stages["final"] = Stage(n, int((~feas).sum()), float(val[k]), t1 - t0, ev.compile_s - c0)
        p.history["finalists"] = val
        params = np.clip(prof.unpad_params(task, p.kind, p.finalists[k]), p.lower_n, p.upper_n)
        rows = p.rows
        conv = converged[rows]
        winner_conv = bool(converged[p.start_of[k]]) if p.start_of[k] >= 0 else True
        out.append(OptimizeResult(
            task=task.name, profile=p.kind, objective=p.objective, params=params,
            energy=float(fig.energy[k]), manipulability_index=float(fig.manipulability_index[k]),
            inverse_manipulability=float(fig.inverse_manipulability[k]),
            min_manipulability=float(fig.min_manipulability[k]), peak_joint_speed=float(fig.peak_joint_speed[k]),
            peak_motor_torque=float(fig.peak_motor_torque[k]), objective_value=float(val[k]),
            winner=p.sources[k], converged=conv, ok=ok[rows], winner_converged=winner_conv,
            history=p.history, stages=p.stages,
            evaluations=int(sum(s.evaluations for s in p.stages.values())),
            wall_s=time.perf_counter() - t_start,
            limits=report, feasible=bool(report["all_ok"]), infeasible_reason=reason))
    return out


__all__ = ["OBJECTIVES", "OptimizerOptions", "OptimizeResult", "Stage", "Figures", "Evaluator", "optimize",
           "optimize_many", "evaluate_candidates", "baseline", "candidates", "halton", "exact_blocks",
           "screening_grid", "compile_stats", "clear_compiled", "enable_compilation_cache"]
