"""The one optimiser of a profile's parameters (energy or manipulability), three stages.

Screening of quasi-random candidates, projected Adam (optax) on the smoothed model, exact
re-evaluation of the finalists: :func:`optimize_many` runs problems of many tasks in lockstep on
one :class:`jaxenergy.batch.Evaluator`, :func:`optimize` is its one-problem case. The rules and
their reasons: docs/model.md, "Optimiser", and docs/internals.md.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib.metadata
import math
import time
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxenergy import limits as lim
from jaxenergy import programs
from jaxenergy import profiles as prof
from jaxenergy import timelaw
from jaxenergy.batch import Evaluator, Partial, compile_stats, clear_compiled, enable_compilation_cache
from jaxenergy.electrical import EnergyOptions
from jaxenergy.errors import JaxEnergyError, NumericalError, UnreachableError
from jaxenergy.record import Figures, concatenate
from jaxenergy.results import active_constraints, limits_report_dict, violations_text
from jaxenergy.robot import Robot, default_robot
from jaxenergy.task import ANGLES, Task
from jaxenergy.taskfile import check_profile_params

# Status of a problem (OptimizeResult.status).
OK, UNREACHABLE, SINGULAR = "ok", "unreachable", "singular"

# Objective weights (w_energy, w_inverse_manipulability): Eq. 8 and Eq. 10.
OBJECTIVES = {"energy": (1.0, 0.0), "manipulability": (0.0, 1.0)}


@dataclasses.dataclass(frozen=True)
class OptimizerOptions:
    """Settings of the three stages (all deterministic; the counts and their reasons:
    docs/model.md, "Optimiser"). Unit-box coordinates map each parameter's bounds to [0, 1]."""

    candidates: int = 3072          # stage-1 batch of the 1-parameter-per-angle families
    candidates_4: int = 1024        # stage-1 batch of the families with 2+ parameters per angle
    n_starts: int = 4               # stage-2 starts (the best distinct stage-1 candidates)
    steps: int = 60                 # maximum stage-2 steps
    learning_rate: float = 0.03     # Adam step (unit box), decayed exponentially to
    final_learning_rate: float = 0.001  # this one at 3/4 of ``steps``
    temperature: float = 0.5        # softplus temperature of the smoothed per-motor power [W]
    sign_eps: float = 0.05          # ``tanh(qd / eps)`` Coulomb sign of the smoothed model [rad/s]
    fd_step: float = 1e-6           # finite-difference step (unit box)
    # stage 2's gradient: "auto" (:func:`_gradient`'s rule), "fd" (one-sided finite differences
    # of the compiled forward kernel, P + 1 evaluations) or "autodiff" (``jax.value_and_grad``,
    # one more kernel, compiled while stage 1 screens); docs/internals.md
    gradient: str = "auto"
    screen_samples: int = 64        # samples of the screening grid (also stage 3's block size)
    chunk: int = 64                 # work items per forward call (bounds memory; fixes the shape)
    seed: int = 0                   # seed of the Halton scrambling
    # a start has converged (and stops) when its best smoothed objective changed by at most
    # ``rtol`` (relative) over the last ``window`` steps and its last step moved no parameter
    # by more than ``xtol`` (unit box)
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
        if self.gradient not in ("auto", "fd", "autodiff"):
            raise JaxEnergyError(f"optimizer option gradient = {self.gradient!r}: expected 'auto', 'fd' or "
                                 "'autodiff'")
        if self.fd_step >= 0.01:
            raise JaxEnergyError(f"optimizer option fd_step = {self.fd_step}: expected a step below 0.01 (unit box)")

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True)
class TimeLawOptions:
    """The co-designed speed law as an option of the optimiser (docs/model.md, "Time-law co-design").

    Its K = ``control_points - 3`` raw parameters (:mod:`jaxenergy.timelaw`, box
    ``|raw| <= RAW_BOUND``) are appended to every work item's profile parameters and optimised
    by the same three stages, jointly with the orientation or alone.
    """

    control_points: int = timelaw.DEFAULT_CTRL  # of the progress spline (5 to 32)
    # stage-2 Adam step of the law's parameters (unit box; the orientation keeps
    # ``OptimizerOptions.learning_rate``, both decay by the same schedule)
    learning_rate: float = 0.02
    # True: orientation and law jointly; False: the law alone, the orientation held at the
    # problem's first warm start ``x0`` (else the nominal)
    free_orientation: bool = True
    # the law's warm start, raw parameters (K,); None: the task's trapezoid
    # (jaxenergy.timelaw.trapezoid_params), also the nominal finalist's law
    x0: tuple | None = None
    spread: float = 1.0  # half width of the screening candidates' raw parameters about the start

    def __post_init__(self):
        timelaw.check_n_ctrl(self.control_points)
        for name in ("learning_rate", "spread"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise JaxEnergyError(f"time-law option {name} = {v!r}: expected a positive number")
        if not isinstance(self.free_orientation, bool):
            raise JaxEnergyError(f"time-law option free_orientation = {self.free_orientation!r}: expected True or "
                                 "False")
        if self.x0 is not None:
            x = np.asarray(self.x0, dtype=float) if np.ndim(self.x0) == 1 else None
            k = self.n_params
            if x is None or x.shape != (k,) or not np.all(np.isfinite(x)) \
                    or np.any(np.abs(x) > timelaw.RAW_BOUND):
                raise JaxEnergyError(f"time-law option x0 of shape {np.shape(self.x0)}: expected {k} finite raw "
                                     f"parameters within +/-{timelaw.RAW_BOUND}")
            object.__setattr__(self, "x0", tuple(float(v) for v in x))

    @property
    def n_params(self) -> int:
        """K, the law's raw parameters."""
        return timelaw.n_law_params(self.control_points)

    def start(self, task: Task) -> np.ndarray:
        """The law's warm start (K,) on ``task``."""
        return np.asarray(self.x0, dtype=float) if self.x0 is not None else \
            timelaw.trapezoid_params(task, self.control_points)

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
    """Outcome of :func:`optimize`: the exact figures of the returned motion and diagnostics."""

    task: str                       # what was optimised: the task's name, the family, the objective
    profile: str
    objective: str
    params: np.ndarray              # (n_params,) optimal parameters [rad], the family's layout
    energy: float                   # exact energy of ``params`` [J]
    manipulability_index: float     # time integral of m(q) [s] (Tables 5-8)
    inverse_manipulability: float   # time integral of 1/m(q) [s] (Eq. 10's objective)
    min_manipulability: float       # [m^3]
    peak_joint_speed: float         # [rad/s]
    peak_motor_torque: float        # [Nm]
    objective_value: float          # exact objective of ``params`` (energy or 1/m integral)
    winner: str                     # the finalist that won: "descent", "screening" or "nominal"
    converged: np.ndarray           # (n_starts,) stage-2 convergence flag of each start
    ok: np.ndarray                  # (n_starts,) the start met no infeasible stencil point
    winner_converged: bool          # the winning start converged (True for another winner)
    # per-stage arrays: "screening" best-so-far objective over the batch, "descent" (steps,
    # n_starts) smoothed objective (NaN after a start stopped), "finalists" exact objectives
    history: dict
    stages: dict                    # name -> :class:`Stage` of "screening", "descent", "final"
    evaluations: int                # candidate + stencil evaluations of this problem
    wall_s: float                   # wall time [s], compilation included
    limits: dict | None = None      # limits report of ``params`` (results.limits_report_dict)
    feasible: bool | None = None    # the returned motion satisfies every limit (``all_ok``)
    # "" when feasible; else which limits the returned motion violates (with
    # ``LimitOptions(enforce=True)``: no finalist satisfied them)
    infeasible_reason: str = ""
    # the limits the motion runs at, e.g. "joint_speed[4]" (results.active_constraints)
    active_constraints: tuple = ()
    # the record of the returned motion (NumPy scalars, with its limit summary): the one
    # source of the figures above (results.figures_to_json maps it to a row's keys)
    figures: Figures | None = None
    nominal: Figures | None = None  # the record of the nominal orientation (always a finalist)
    # "ok"; with ``optimize_many(..., on_failure="status")`` also "unreachable" or "singular"
    # (NaN figures, the reason in ``infeasible_reason``)
    status: str = "ok"
    # with a :class:`TimeLawOptions`, the motion's raw time-law parameters (K,); None: the
    # task's own law
    time_law_params: np.ndarray | None = None


def evaluator(robot: Robot, task, options: EnergyOptions, opt: OptimizerOptions,
              limits: lim.LimitOptions = lim.LimitOptions(), group: str = prof.UNIFIED, mesh=None,
              time_law: TimeLawOptions | None = None) -> Evaluator:
    """The :class:`jaxenergy.batch.Evaluator` the optimiser uses for ``task`` (a task or a list of
    tasks with the same free angles: its kernels and grids) and the families of profile ``group``
    (:mod:`jaxenergy.profiles`), on the devices of ``mesh`` (None: one); with ``time_law``, items
    carry the law's raw parameters after the profile's."""
    penalty = (float(limits.scale), float(limits.margin)) if limits.enforce else None
    return Evaluator(robot, task, options, options.smooth(opt.temperature, opt.sign_eps), opt.chunk,
                     opt.screen_samples, penalty, group, mesh, law=0 if time_law is None else time_law.n_params)


FD_MAX_PARAMS = 64
"""Padded parameter count up to which stage 2 takes finite differences (``gradient="auto"``):
every registered family (bspline32: 64)."""


def _gradient(opt: OptimizerOptions, ev: Evaluator) -> str:
    """Stage 2's gradient of a profile group: the one rule (``OptimizerOptions.gradient``).

    ``"auto"``: one-sided finite differences of the forward kernel where they cost less than
    reverse mode (BENCHMARKS.md, "Optimiser"), i.e. up to :data:`FD_MAX_PARAMS` padded
    parameters, ``jax.value_and_grad`` beyond.
    """
    if opt.gradient != "auto":
        return opt.gradient
    return "fd" if _n_item_params(ev) <= FD_MAX_PARAMS else "autodiff"


def _n_item_params(ev: Evaluator) -> int:
    """Parameters of the evaluator's work items: the padded profile's and the time law's."""
    return prof.padded_size(ev.task, ev.group) + ev.law


def evaluate_candidates(task: Task, kind: str, params, robot: Robot | None = None,
                        options: EnergyOptions = EnergyOptions(),
                        opt: OptimizerOptions = OptimizerOptions(), limits: bool = False) -> Figures:
    """Exact figures of a batch of candidates (B, n_params) on the task's own grid.

    Compiled once per task shape (shared with :func:`optimize`), chunked; equal to
    :func:`jaxenergy.api.evaluate_batch` up to summation order. ``kind="none"``: nominal.
    ``limits``: with the limits report (``.limits``, the arm's singularity threshold), by the
    kernels of the optimiser's final stage.
    """
    robot = default_robot(robot)
    if kind == "none":
        kind, params = "constant", [prof.nominal_params(task, "constant")]
    rows = np.asarray(params, dtype=float)
    rows = rows.reshape(1, -1) if rows.ndim == 1 else rows
    if rows.ndim != 2:
        raise JaxEnergyError(f"profile {kind!r} on task {task.name!r}: params of shape {rows.shape}: "
                             "expected (B, n_params)")
    padded = np.stack([prof.pad_params(task, kind, check_profile_params(task, kind, p.tolist(), check_bounds=False))
                       for p in rows])
    return evaluator(robot, task, options, opt, group=prof.group_of(kind)).exact(
        np.full(len(padded), prof.family_index(kind)), padded, lim.singularity_threshold(robot) if limits else None)


def baseline(task: Task, robot: Robot | None = None, options: EnergyOptions = EnergyOptions(),
             opt: OptimizerOptions = OptimizerOptions(), limits: bool = False) -> Figures:
    """Exact figures (1,) of the nominal orientation: the paper's "no optimisation" row
    (``limits``: with its limits report, :func:`evaluate_candidates`)."""
    return evaluate_candidates(task, "none", None, robot, options, opt, limits)


# ---------------------------------------------------------------------------------------
# Quasi-random candidates.


MAX_HALTON_DIM = 16
"""Boxes of up to this many parameters screen Halton points; beyond, uniform random points."""


def halton(n: int, dim: int, seed: int = 0) -> np.ndarray:
    """(n, dim) scrambled Halton points in [0, 1) (fixed seed, deterministic):
    ``scipy.stats.qmc.Halton(d=dim, scramble=True, seed=seed)``, its first ``n`` points."""
    if isinstance(dim, bool) or not isinstance(dim, (int, np.integer)) or not 1 <= dim <= MAX_HALTON_DIM:
        raise JaxEnergyError(f"halton dim = {dim!r}: expected an integer from 1 to {MAX_HALTON_DIM}")
    return _halton(int(n), int(dim), int(seed)).copy()


@functools.lru_cache(maxsize=64)
def _halton(n: int, dim: int, seed: int) -> np.ndarray:
    """SciPy's points, kept in the program cache's folder (keyed by SciPy's version): a warm
    process does not import ``scipy.stats`` (about half the import floor)."""
    def draw():
        from scipy.stats import qmc

        return qmc.Halton(d=dim, scramble=True, seed=seed).random(n)  # the same for every task

    key = (n, dim, seed, importlib.metadata.version("scipy"))
    return programs.cached_array("halton", key, (n, dim), draw)


MAX_CORNER_DIM = 4
"""Boxes of up to this many parameters screen their 2^P corners (the paper's families: P <= 4)."""


def candidates(task: Task, kind: str, n: int, seed: int = 0, x0=None) -> np.ndarray:
    """Stage-1 candidates (max(n, len(special)), P) in native parameters [rad].

    The special points (the nominal point, the warm starts ``x0`` (K, P) clipped into the box,
    and for P <= :data:`MAX_CORNER_DIM` the 2^P corners of the box), then scrambled Halton
    points mapped into the box (P <= 16; beyond, uniform points of
    ``numpy.random.default_rng(seed)``: quasi-random screening is weak there anyway, which is
    why free-form families are warm-started).
    """
    lower, upper = (np.asarray(b, dtype=float) for b in prof.param_bounds(task, kind))
    dim = lower.size
    nominal = np.clip(np.asarray(prof.nominal_params(task, kind), dtype=float), lower, upper)
    special = [nominal[None]]
    if x0 is not None:
        special.append(np.clip(np.asarray(x0, dtype=float).reshape(-1, dim), lower, upper))
    if dim <= MAX_CORNER_DIM:
        special.append(np.array([[(upper if (c >> i) & 1 else lower)[i] for i in range(dim)]
                                 for c in range(2 ** dim)]))
    special = np.vstack(special)
    m = max(n - len(special), 1)
    return np.vstack([special, lower + (upper - lower) * _unit_points(m, dim, seed)])[:max(n, len(special))]


def _unit_points(m: int, dim: int, seed: int) -> np.ndarray:
    """(m, dim) screening points in the unit box: scrambled Halton points up to
    :data:`MAX_HALTON_DIM` parameters, uniform points of ``default_rng(seed)`` beyond."""
    return halton(m, dim, seed) if dim <= MAX_HALTON_DIM else np.random.default_rng(seed).uniform(size=(m, dim))


def law_candidates(task: Task, kind: str, n: int, law: TimeLawOptions, seed: int = 0, x0=None) -> np.ndarray:
    """Stage-1 candidates (max(n, len(special)), n_params + K) of a co-designed time law: the
    orientation [rad] then the law's raw parameters.

    The special points: the nominal orientation (with ``law.free_orientation=False`` the held
    one, the first warm start) on the trapezoid's law, and the warm starts ``x0`` (K, n_params)
    on the law's warm start (:meth:`TimeLawOptions.start`). Then quasi-random orientations as in
    :func:`candidates` (held, when the law is optimised alone), each with the law's warm start
    perturbed uniformly by up to ``law.spread`` per raw parameter (``default_rng(seed)``).
    """
    lower, upper = (np.asarray(b, dtype=float) for b in prof.param_bounds(task, kind))
    dim, k, bound = lower.size, law.n_params, timelaw.RAW_BOUND
    w0, trap = law.start(task), timelaw.trapezoid_params(task, law.control_points)
    nominal = np.clip(np.asarray(prof.nominal_params(task, kind), dtype=float), lower, upper)
    warm = None if x0 is None else np.clip(np.asarray(x0, dtype=float).reshape(-1, dim), lower, upper)
    held = nominal if warm is None else warm[0]
    if not law.free_orientation:
        nominal = held
        warm = None if warm is None else np.broadcast_to(held, warm.shape)
    starts = nominal[None] if warm is None else warm
    special = np.vstack([np.concatenate([nominal, trap])[None],
                         np.hstack([starts, np.broadcast_to(w0, (len(starts), k))])])
    m = max(n - len(special), 1)
    if law.free_orientation:
        orient = lower + (upper - lower) * _unit_points(m, dim, seed)
    else:
        orient = np.broadcast_to(held, (m, dim))
    rng = np.random.default_rng(seed + 1)
    raw = np.clip(w0 + law.spread * (2.0 * rng.uniform(size=(m, k)) - 1.0), -bound, bound)
    return np.vstack([special, np.hstack([orient, raw])])[:max(n, len(special))]


# ---------------------------------------------------------------------------------------
# The optimiser: problems, the three stages over declared state.


def _validate(task: Task, kind: str, objective: str) -> None:
    if objective not in OBJECTIVES:
        raise JaxEnergyError(f"objective {objective!r}: expected one of {', '.join(OBJECTIVES)}")
    if kind == "none":
        raise JaxEnergyError("profile 'none' has no parameters to optimise: expected one of "
                             + ", ".join(prof.profile_names()[1:]))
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


@dataclasses.dataclass(frozen=True, eq=False)
class Problem:
    """One (task, kind, objective) of :func:`optimize_many` in the padded, unit-box coordinates."""

    task: Task
    kind: str
    objective: str
    weights: np.ndarray         # (2,) objective weights (Eq. 8 / Eq. 10)
    family: int                 # the kind's family index
    lower_n: np.ndarray         # (n_params,) native bounds [rad]
    upper_n: np.ndarray
    mask: np.ndarray            # (P,) 1 on the kind's slots of the padded vector
    lower: np.ndarray           # (P,) padded box: x = lower + span u (span 1 on unused slots)
    span: np.ndarray

    ti: int = 0                 # the task's index in the evaluator (jaxenergy.batch.Evaluator.tasks)
    nominal: np.ndarray | None = None   # (P,) padded parameters of the nominal orientation
    law: TimeLawOptions | None = None   # the co-designed time law: its K slots end the padded vector
    free: np.ndarray | None = None      # (P,) 1 on the slots stage 2 moves (None: ``mask``)
    warm: np.ndarray | None = None      # (W, P) warm starts that are finalists (time law only)

    @classmethod
    def of(cls, task: Task, kind: str, objective: str, ti: int = 0, law: TimeLawOptions | None = None,
           held=None) -> "Problem":
        """``law``: the time law's slots appended; ``held`` (W, n_params): the warm starts, finalists
        of a co-designed law (the first: the orientation of a law optimised alone)."""
        lo, hi = (np.asarray(b, dtype=float) for b in prof.param_bounds(task, kind))
        mask = prof.param_mask(task, kind)
        lower = prof.pad_params(task, kind, lo)
        nominal = prof.pad_params(task, kind, np.clip(np.asarray(prof.nominal_params(task, kind), dtype=float), lo, hi))
        span = np.where(mask > 0, prof.pad_params(task, kind, hi) - lower, 1.0)
        free = warm = None
        if law is not None:  # the law's slots: its raw box; the nominal finalist on the trapezoid
            k, b = law.n_params, timelaw.RAW_BOUND
            if held is not None:
                held = np.clip(np.asarray(held, dtype=float).reshape(-1, lo.size), lo, hi)
                if not law.free_orientation:
                    held = np.broadcast_to(held[0], held.shape)
                    nominal = prof.pad_params(task, kind, held[0])
                warm = np.stack([np.concatenate([prof.pad_params(task, kind, h), law.start(task)]) for h in held])
            free = np.concatenate([mask * float(law.free_orientation), np.ones(k)])
            mask = np.concatenate([mask, np.ones(k)])
            lower, span = np.concatenate([lower, np.full(k, -b)]), np.concatenate([span, np.full(k, 2 * b)])
            nominal = np.concatenate([nominal, timelaw.trapezoid_params(task, law.control_points)])
        return cls(task, kind, objective, np.array(OBJECTIVES[objective]), prof.family_index(kind), lo, hi, mask,
                   lower, span, ti, nominal, law, free, warm)

    @property
    def n_profile(self) -> int:
        """Padded profile slots (the time law's follow them)."""
        return self.lower.size - (0 if self.law is None else self.law.n_params)

    def split(self, x):
        """(native profile parameters, raw time-law parameters or None) of padded parameters ``x``."""
        p = np.clip(prof.unpad_params(self.task, self.kind, x[:self.n_profile]), self.lower_n, self.upper_n)
        if self.law is None:
            return p, None
        return p, np.clip(np.asarray(x[self.n_profile:], dtype=float), -timelaw.RAW_BOUND, timelaw.RAW_BOUND)

    def to_x(self, u):
        """Padded parameters of unit-box coordinates ``u``."""
        return self.lower + self.span * u

    def obj(self, part: Partial, smooth: bool = False, penalty: bool = True):
        """Objective of partial figures (exact or smoothed energy; with the limit penalty)."""
        e = part.energy_smooth if smooth else part.energy
        value = self.weights[0] * e + self.weights[1] * part.inverse_manipulability
        return value + part.penalty if penalty else value


class Screening(NamedTuple):
    """Stage-1 outcome of one problem."""

    u0: np.ndarray                  # (K, P) unit-box starts of stage 2
    best: np.ndarray                # (P,) best screening candidate (padded)
    best_within_limits: np.ndarray | None  # (P,) best candidate within the limits (enforce only)
    history: dict                   # "screening" best-so-far, "screening_reasons" counts
    stage: Stage


class Descent(NamedTuple):
    """Stage-2 state of all M = problems x K starts, stepped in lockstep."""

    u: np.ndarray            # (M, P) current unit-box points
    best_u: np.ndarray       # (M, P) best point so far
    best_J: np.ndarray       # (M,) best smoothed objective so far
    history: np.ndarray      # (steps, M) smoothed objective per step (NaN after a stop)
    active: np.ndarray       # (M,) bool, still stepping
    ok: np.ndarray           # (M,) bool, never met an infeasible point
    converged: np.ndarray    # (M,) bool
    evaluations: np.ndarray  # (M,) int, stencil / gradient evaluations
    last_move: np.ndarray    # (M,) largest parameter change of the last step (unit box)


def _screen(ev: Evaluator, probs, opt: OptimizerOptions, progress, limits: lim.LimitOptions, x0=None) -> list:
    """Stage 1: every candidate of every (task, kind) on its task's coarse grid (exact power model),
    shared by the problems of that (task, kind).

    ``x0``: optional dict (task, kind) -> (K, n_params) warm starts screened with that kind's
    candidates. Returns a :class:`Screening` per problem, or a :class:`Failure` for a problem
    none of whose candidates is reachable and finite.
    """
    t0, c0 = time.perf_counter(), ev.compile_s
    keys = list(dict.fromkeys((p.ti, p.kind) for p in probs))
    padded = {}
    for ti, k in keys:
        task = ev.tasks[ti]
        n = opt.candidates if prof.get_profile(k).n_params == 1 else opt.candidates_4
        warm = None if x0 is None else x0.get((task, k))
        if ev.law:  # the law's raw parameters after the padded profile's
            law = probs[0].law
            c = law_candidates(task, k, n, law, opt.seed, warm)
            q = c.shape[1] - law.n_params
            padded[ti, k] = np.stack([np.concatenate([prof.pad_params(task, k, x[:q]), x[q:]]) for x in c])
        else:
            padded[ti, k] = np.stack([prof.pad_params(task, k, x) for x in candidates(task, k, n, opt.seed, warm)])
    fam = np.concatenate([np.full(len(padded[key]), prof.family_index(key[1])) for key in keys])
    tix = np.concatenate([np.full(len(padded[key]), key[0]) for key in keys])
    allp = np.concatenate([padded[key] for key in keys])
    progress("screening", 0, len(allp))
    parts, step = [], 16 * ev.chunk  # a few chunks at a time: bounded memory, and the progress display
    for a in range(0, len(allp), step):
        parts.append(ev.screen(fam[a:a + step], allp[a:a + step], tix[a:a + step]))
        progress("screening", min(a + step, len(allp)), len(allp))
    part = Partial(*(np.concatenate(xs) for xs in zip(*parts)))
    by_key, offset = {}, 0
    for key in keys:
        by_key[key] = Partial(*(x[offset:offset + len(padded[key])] for x in part))
        offset += len(padded[key])
    wall, compile_s = time.perf_counter() - t0, ev.compile_s - c0

    out = []
    for p in probs:
        pk, cand = by_key[p.ti, p.kind], padded[p.ti, p.kind]
        val = p.obj(pk)
        feas = pk.valid & pk.finite & np.isfinite(val)
        if not feas.any():
            if not pk.valid.any():
                out.append(Failure(UNREACHABLE, UnreachableError(
                    f"task {p.task.name!r}, profile {p.kind!r}: no screening candidate keeps the path inside the "
                    "arm's workspace on the IK branch (stage 1: screening)")))
            else:
                out.append(Failure(SINGULAR, NumericalError(
                    f"task {p.task.name!r}, profile {p.kind!r}: every screening candidate is non-finite "
                    "(stage 1: screening)")))
            continue
        val = np.where(feas, val, np.inf)
        order = np.argsort(val, kind="stable")
        starts = []
        for i in order:
            if not feas[i] or len(starts) == opt.n_starts:
                break
            if all(np.max(np.abs(cand[i] - cand[j]) * p.mask) > 1e-12 for j in starts):
                starts.append(i)
        while len(starts) < opt.n_starts:  # fewer distinct feasible candidates than starts
            starts.append(starts[len(starts) % len(starts)])
        within = None
        if limits.enforce:  # also a finalist: the best candidate within the limits
            zero = feas & pk.within_limits
            j = int(np.argmin(np.where(zero, p.obj(pk, penalty=False), np.inf)))
            if zero.any() and j != order[0]:
                within = cand[j]
        out.append(Screening(
            u0=np.clip((cand[starts] - p.lower) / p.span, 0.0, 1.0) * p.mask, best=cand[order[0]],
            best_within_limits=within,
            history={"screening": np.minimum.accumulate(val),
                     "screening_reasons": lim.reason_counts(lim.reason_codes(pk, xp=np))},  # why candidates were excluded
            stage=Stage(len(val), int((~feas).sum()), float(val[order[0]]), wall, compile_s)))
    return out


@functools.lru_cache(maxsize=None)
def _descent_step(steps: int, learning_rate: float, final_learning_rate: float):
    """(optax chain, jitted projected step) for the stacked starts (M, P) in the unit box: Adam
    scaling, the learning rate decayed exponentially from ``learning_rate`` to
    ``final_learning_rate`` at 3/4 of ``steps``."""
    import optax  # here, not at the top: ``evaluate`` imports this module and never descends

    decay = (final_learning_rate / learning_rate) ** (1.0 / max(1.0, 0.75 * steps))
    schedule = optax.exponential_decay(learning_rate, 1, decay,
                                       end_value=final_learning_rate * decay ** (0.25 * steps))
    tx = optax.chain(optax.scale_by_adam(), optax.scale_by_learning_rate(schedule))

    @jax.jit
    def update(state, u, g, active, rate=None):
        updates, new_state = tx.update(g, state, u)
        if rate is not None:  # a step factor per slot (the time law's own learning rate)
            updates = updates * rate
        u_new = optax.projections.projection_box(optax.apply_updates(u, updates), 0.0, 1.0)
        return new_state, jnp.where(active[:, None], u_new, u)

    return tx, update


def _values_and_gradients(ev: Evaluator, probs, owner, rows, d: Descent, dims, opt: OptimizerOptions):
    """Smoothed objective J (len(rows),), its unit-box gradient (len(rows), P), feasibility and
    evaluations of the active starts ``rows``: autodiff, or one-sided finite differences of the
    forward kernel (``fd_step`` along each active parameter, pointing into the box)."""
    M, P = d.u.shape
    J, G = np.full(len(rows), np.nan), np.zeros((len(rows), P))
    feasible, evals = np.zeros(len(rows), dtype=bool), np.zeros(len(rows), dtype=int)
    if _gradient(opt, ev) == "autodiff":
        X = np.stack([probs[owner[r]].to_x(d.u[r]) for r in rows])
        vals, gx, valid = ev.value_and_grad(np.array([probs[owner[r]].family for r in rows]), X,
                                            np.stack([probs[owner[r]].weights for r in rows]),
                                            np.array([probs[owner[r]].ti for r in rows]))
        for i, r in enumerate(rows):
            g = gx[i] * probs[owner[r]].span  # chain rule to unit-box coordinates
            evals[i] = 1
            feasible[i] = bool(valid[i] and np.isfinite(vals[i]) and np.all(np.isfinite(g)))
            J[i], G[i] = vals[i], np.where(feasible[i], g, 0.0)
        return J, G, feasible, evals
    pts, fams, stops = [], [], []
    for r in rows:
        pts.append(d.u[r])
        for k in dims[r]:
            e = d.u[r].copy()
            e[k] += opt.fd_step if d.u[r, k] + opt.fd_step <= 1.0 else -opt.fd_step
            pts.append(e)
        fams += [probs[owner[r]].family] * (1 + len(dims[r]))
        stops.append(len(pts))
    owners = np.repeat(rows, [1 + len(dims[r]) for r in rows])
    part = ev.screen(np.array(fams), np.stack([probs[owner[r]].to_x(u) for r, u in zip(owners, pts)]),
                     np.array([probs[owner[r]].ti for r in owners]))
    start = 0
    for i, (r, stop) in enumerate(zip(rows, stops)):
        vals = probs[owner[r]].obj(Partial(*(x[start:stop] for x in part)), smooth=True)
        evals[i] = stop - start
        feasible[i] = bool((part.valid[start:stop] & part.finite[start:stop] & np.isfinite(vals)).all())
        if feasible[i]:
            J[i] = vals[0]
            for j, k in enumerate(dims[r]):
                G[i, k] = (vals[1 + j] - vals[0]) / (pts[start + 1 + j][k] - pts[start][k])
        start = stop
    return J, G, feasible, evals


def _descend(ev: Evaluator, probs, screens, opt: OptimizerOptions, progress):
    """Stage 2: projected gradient descent (optax) on the smoothed objective, all starts in lockstep.

    Returns the final :class:`Descent` state, the owner (problem index) of each start, and the
    stage's wall and compile seconds.
    """
    t0, c0 = time.perf_counter(), ev.compile_s
    if not screens:
        U = np.zeros((0, _n_item_params(ev)))
    else:
        U = np.concatenate([s.u0 for s in screens])                   # (M, P)
    M, P = U.shape
    owner = np.repeat(np.arange(len(probs)), opt.n_starts)
    masks = np.stack([probs[o].mask if probs[o].free is None else probs[o].free for o in owner])
    dims = [np.flatnonzero(m > 0) for m in masks]
    rate = None
    if ev.law:  # the law's slots step by its own learning rate, on the same schedule
        rate = np.ones((M, P))
        rate[:, P - ev.law:] = probs[0].law.learning_rate / float(opt.learning_rate)
    d = Descent(u=U, best_u=U.copy(), best_J=np.full(M, np.inf), history=np.full((opt.steps, M), np.nan),
                active=np.ones(M, dtype=bool), ok=np.ones(M, dtype=bool), converged=np.zeros(M, dtype=bool),
                evaluations=np.zeros(M, dtype=int), last_move=np.full(M, np.inf))
    tx, update = _descent_step(opt.steps, float(opt.learning_rate), float(opt.final_learning_rate))
    # Adam's and the schedule's initial state is all zeros: built on the host (no eager programs)
    state = jax.tree_util.tree_map(lambda x: np.zeros(x.shape, x.dtype), jax.eval_shape(tx.init, U))
    for step in range(opt.steps):
        rows = np.flatnonzero(d.active)
        if rows.size == 0:
            break
        progress("descent", step, opt.steps)
        J, g, feasible, evals = _values_and_gradients(ev, probs, owner, rows, d, dims, opt)
        G = np.zeros((M, P))
        d.evaluations[rows] += evals
        for i, r in enumerate(rows):
            if not feasible[i]:  # a start that meets an infeasible point stops there
                d.ok[r] = d.active[r] = False
                continue
            G[r] = g[i]
            d.history[step, r] = J[i]
            if J[i] < d.best_J[r]:
                d.best_J[r], d.best_u[r] = J[i], d.u[r].copy()
            if step >= opt.window and d.last_move[r] <= opt.xtol:
                past = np.nanmin(d.history[:step - opt.window + 1, r])
                if abs(past - d.best_J[r]) <= opt.rtol * max(abs(d.best_J[r]), 1e-12):
                    d.converged[r], d.active[r] = True, False
        state, Un = update(state, d.u, G * masks, d.active, rate)  # NumPy in: no eager conversion programs
        Un = np.asarray(Un)
        d = d._replace(u=Un, last_move=np.where(d.active, np.max(np.abs(Un - d.u), axis=1), d.last_move))
    progress("descent", opt.steps, opt.steps)
    return d, owner, time.perf_counter() - t0, ev.compile_s - c0


class Finalists(NamedTuple):
    """Stage-3 candidates of one problem: padded parameters and where each came from."""

    x: np.ndarray       # (F, P) padded parameters
    source: list        # "descent", "screening" or "nominal" per finalist
    start: list         # index of the descent start (-1 for the others)


def _finalists(p: Problem, s: Screening, d: Descent, rows) -> Finalists:
    """Each live start's best point, the best screening candidate (and the best within the limits,
    when enforced; with a co-designed time law, its warm starts), and the nominal orientation:
    the optimum is never worse than the nominal (nor than a time law's warm start)."""
    live = [r for r in rows if np.isfinite(d.best_J[r])]
    extra = [] if s.best_within_limits is None else [s.best_within_limits[None]]
    if p.warm is not None:
        extra.append(p.warm)
    extra = [np.vstack(extra)] if extra else []
    x = np.vstack([p.to_x(d.best_u[r]) for r in live] + [s.best[None]] + extra + [p.nominal[None]])
    n_extra = sum(len(e) for e in extra)
    return Finalists(x, ["descent"] * len(live) + ["screening"] * (1 + n_extra) + ["nominal"],
                     live + [-1] * (2 + n_extra))


class Failure(NamedTuple):
    """A problem the optimiser could not solve: its status and the error naming the stage."""

    status: str
    error: Exception


def _failed(p: Problem, f: Failure, nominal: Figures | None = None) -> OptimizeResult:
    nan = math.nan
    return OptimizeResult(
        task=p.task.name, profile=p.kind, objective=p.objective, params=np.full(len(p.lower_n), nan), energy=nan,
        manipulability_index=nan, inverse_manipulability=nan, min_manipulability=nan, peak_joint_speed=nan,
        peak_motor_torque=nan, objective_value=nan, winner="", converged=np.zeros(0, dtype=bool),
        ok=np.zeros(0, dtype=bool), winner_converged=False, history={}, stages={}, evaluations=0, wall_s=0.0,
        feasible=False, infeasible_reason=str(f.error), status=f.status, nominal=nominal)


def _optimize_group(ev: Evaluator, problems, opt: OptimizerOptions, progress,
                    limits: lim.LimitOptions = lim.LimitOptions(), x0=None, on_failure: str = "raise",
                    time_law: TimeLawOptions | None = None) -> list:
    """The three stages for problems of the evaluator's tasks and profile group, in lockstep."""
    t_start = time.perf_counter()
    progress = progress or (lambda stage, done, total: None)
    if time_law is None:
        probs = [Problem.of(*p, ti=ev.index[p[0]]) for p in problems]
    else:
        held = [None if x0 is None else x0.get((p[0], p[1])) for p in problems]
        probs = [Problem.of(*p, ti=ev.index[p[0]], law=time_law, held=h) for p, h in zip(problems, held)]
    threshold = (lim.singularity_threshold(ev.robot) if limits.singularity_threshold is None
                 else limits.singularity_threshold)  # None: the arm's own
    # XLA compiles stage 1's kernel and stage 3's limit report while stage 1 draws its candidates,
    # and stage 2's gradient kernel (autodiff) while stage 1 screens
    ev.prepare_streams(_n_item_params(ev))
    ev.prepare_limits(threshold)
    if _gradient(opt, ev) == "autodiff":
        ev.prepare_gradient(_n_item_params(ev))
    screens = _screen(ev, probs, opt, progress, limits, x0)
    failures = {i: s for i, s in enumerate(screens) if isinstance(s, Failure)}
    alive = [i for i in range(len(probs)) if i not in failures]
    if failures and on_failure == "raise":
        raise next(iter(failures.values())).error
    d, owner, descent_wall, descent_compile = _descend(ev, [probs[i] for i in alive],
                                                       [screens[i] for i in alive], opt, progress)
    rows_of = {i: np.flatnonzero(owner == j) for j, i in enumerate(alive)}
    for i in alive:
        if not np.isfinite(d.best_J[rows_of[i]]).any():
            p = probs[i]
            failures[i] = Failure(SINGULAR, NumericalError(
                f"task {p.task.name!r}, profile {p.kind!r}, objective {p.objective!r}: every descent start met a "
                "non-finite or unreachable point (stage 2: descent)"))
            if on_failure == "raise":
                raise failures[i].error
    alive = [i for i in alive if i not in failures]

    # Stage 3: exact re-evaluation of the finalists on each task's grid, with their limit reports.
    t0, c0 = time.perf_counter(), ev.compile_s
    progress("final", 0, 1)
    fins = {i: _finalists(probs[i], screens[i], d, rows_of[i]) for i in alive}
    # a failed problem still gets its nominal's figures (a sweep's nominal column)
    xs = [fins[i].x if i in fins else probs[i].nominal[None] for i in range(len(probs))]
    # in slices of problems: a bounded number of work items (memory) per call of the engine
    blocks = max(-(-t.samples // ev.block) for t in ev.tasks)
    per = max(1, (16 * ev.chunk) // (blocks * max(len(x) for x in xs)))
    fam = np.concatenate([np.full(len(x), p.family) for p, x in zip(probs, xs)])
    tix = np.concatenate([np.full(len(x), p.ti) for p, x in zip(probs, xs)])
    X = np.vstack(xs)
    cut = np.concatenate([[0], np.cumsum([len(x) for x in xs])])[::per].tolist() + [len(X)]
    fig_all = concatenate([ev.exact(fam[a:b], X[a:b], threshold, tix[a:b])
                           for a, b in zip(cut[:-1], cut[1:]) if b > a])
    lim_ok_all = np.asarray(lim.feasible(fig_all.limits))
    final_wall = time.perf_counter() - t0
    progress("final", 1, 1)

    out, offset = [], 0
    for i, p in enumerate(probs):
        n = len(xs[i])
        fig = fig_all.take(slice(offset, offset + n))
        lim_ok = lim_ok_all[offset:offset + n]
        offset += n
        nominal = fig.take(n - 1)
        if i in failures:
            out.append(_failed(p, failures[i], nominal))
            continue
        s, f, rows = screens[i], fins[i], rows_of[i]
        val = p.weights[0] * fig.energy + p.weights[1] * fig.inverse_manipulability
        feas = fig.admissible & np.isfinite(val)
        if not feas.any():
            failure = Failure(SINGULAR, NumericalError(
                f"task {p.task.name!r}, profile {p.kind!r}, objective {p.objective!r}: every finalist is "
                "non-finite, unreachable or singular/non-physical (stage 3: final; docs/model.md, \"Singular and "
                "non-physical motions\")"))
            if on_failure == "raise":
                raise failure.error
            out.append(_failed(p, failure, nominal))
            continue
        if limits.enforce and (feas & lim_ok).any():
            feas = feas & lim_ok  # never return a limit-violating finalist while a feasible one exists
        k = int(np.argmin(np.where(feas, val, np.inf)))
        report = limits_report_dict(lim.take(fig.limits, k))
        reason = ""
        if not report["all_ok"]:
            reason = ("no finalist satisfies the limits; the best violates: " if limits.enforce
                      else "limits not enforced; the optimum violates: ") + violations_text(report)
        history = dict(s.history, descent=d.history[:, rows], finalists=val, finalists_within_limits=lim_ok,
                       finalist_reasons=fig.reason)  # jaxenergy.limits bitmask
        stages = {"screening": s.stage,
                  "descent": Stage(int(d.evaluations[rows].sum()), int((~d.ok[rows]).sum()),
                                   float(np.min(d.best_J[rows])), descent_wall, descent_compile),
                  "final": Stage(n, int((~feas).sum()), float(val[k]), final_wall, ev.compile_s - c0)}
        best = fig.take(k)
        params, law_params = p.split(f.x[k])
        out.append(OptimizeResult(
            task=p.task.name, profile=p.kind, objective=p.objective, params=params,
            energy=float(best.energy), manipulability_index=float(best.manipulability_index),
            inverse_manipulability=float(best.inverse_manipulability),
            min_manipulability=float(best.min_manipulability), peak_joint_speed=float(best.peak_joint_speed),
            peak_motor_torque=float(best.peak_motor_torque), objective_value=float(val[k]),
            winner=f.source[k], converged=d.converged[rows], ok=d.ok[rows],
            winner_converged=bool(d.converged[f.start[k]]) if f.start[k] >= 0 else True,
            history=history, stages=stages, evaluations=int(sum(st.evaluations for st in stages.values())),
            wall_s=time.perf_counter() - t_start, limits=report, feasible=bool(report["all_ok"]),
            infeasible_reason=reason, active_constraints=tuple(active_constraints(report)), figures=best,
            nominal=nominal, time_law_params=law_params))
    return out


_optimize_task = _optimize_group   # the name tests/test_limits.py calls


def optimize(task: Task, kind: str, objective: str = "energy", robot: Robot | None = None,
             options: EnergyOptions = EnergyOptions(), opt: OptimizerOptions = OptimizerOptions(),
             progress: Callable | None = None, limits: lim.LimitOptions = lim.LimitOptions(),
             x0=None, time_law: TimeLawOptions | None = None) -> OptimizeResult:
    """Optimise one profile family's parameters on a task (three stages; deterministic): the
    case of one problem of :func:`optimize_many` (the same code path as the sweeps).

    Args:
      task: the task (free angles and their bounds, path).
      kind: profile family (a registered name; not ``none``).
      objective: ``"energy"`` (Eq. 8) or ``"manipulability"`` (Eq. 10, minimise the
        integral of 1/m).
      robot: parameters (default UR5).
      options: the exact energy model used to screen and to report; stage 2 uses
        ``options.smooth(opt.temperature, opt.sign_eps)``.
      opt: optimiser settings; progress: optional ``progress(stage, done, total)`` callback.
      limits: :class:`jaxenergy.limits.LimitOptions`. Default: the limits of the optimum are
        reported (``result.limits``), like the paper. ``enforce=True``: a smooth limit penalty
        in stages 1-2, and stage 3 returns the best finalist within every limit (if none is,
        the best one with ``feasible=False`` and ``infeasible_reason``).
      x0: optional warm starts (K, n_params) [rad], screened with the stage-1 candidates
        (e.g. :func:`jaxenergy.profiles.fit_params` of another family's optimum).
      time_law: optional :class:`TimeLawOptions`: the speed law along the path optimised
        with the orientation (or alone, the orientation held at ``x0[0]``), in the result's
        ``time_law_params``. None: the task's own speed law.

    Returns:
      :class:`OptimizeResult` with the exact figures of the best feasible finalist.
    """
    return optimize_many([(task, kind, objective)], robot, options, opt, progress, limits,
                         None if x0 is None else {(task, kind): x0}, time_law=time_law)[0]


def optimize_many(problems, robot: Robot | None = None, options: EnergyOptions = EnergyOptions(),
                  opt: OptimizerOptions = OptimizerOptions(), progress: Callable | None = None,
                  limits: lim.LimitOptions = lim.LimitOptions(), x0: dict | None = None, mesh=None,
                  on_failure: str = "raise", time_law: TimeLawOptions | None = None) -> list:
    """Optimise (task, kind, objective) problems of many tasks in lockstep (same results as one by one).

    Problems of one profile group and one set of free angles are work items of one
    :class:`jaxenergy.batch.Evaluator` (each item carrying its task): their candidates, starts
    and finalists share every batch; problems with the same (task, kind) share the stage-1
    evaluations; one compiled kernel serves them all.

    Args:
      problems: (task, kind, objective) triples.
      x0: optional dict (task, kind) -> (K, n_params) warm starts (:func:`optimize`).
      mesh: optional 1-D :class:`jax.sharding.Mesh`: every chunk of work items is split over
        its devices (:func:`jaxenergy.sweep.device_mesh`).
      on_failure: ``"raise"``: a problem without a reachable, finite candidate (or finalist)
        raises :class:`~jaxenergy.errors.UnreachableError` / :class:`NumericalError` naming the
        stage; ``"status"``: its result carries ``status`` (``"unreachable"``, ``"singular"``),
        NaN figures and the message in ``infeasible_reason`` (a sweep's skipped task).
      time_law: optional :class:`TimeLawOptions` of every problem (:func:`optimize`).

    Returns:
      list of :class:`OptimizeResult`, in the order of ``problems``.
    """
    t_all = time.perf_counter()
    if on_failure not in ("raise", "status"):
        raise JaxEnergyError(f"on_failure = {on_failure!r}: expected 'raise' or 'status'")
    if time_law is not None and not isinstance(time_law, TimeLawOptions):
        raise JaxEnergyError(f"time_law = {time_law!r}: expected a TimeLawOptions or None")
    robot = default_robot(robot)
    problems = [tuple(p) for p in problems]
    for task, kind, objective in problems:
        _validate(task, kind, objective)
    results = [None] * len(problems)
    for group, free in dict.fromkeys((prof.group_of(p[1]), p[0].free) for p in problems):
        idx = [i for i, p in enumerate(problems) if prof.group_of(p[1]) == group and p[0].free == free]
        tasks = list(dict.fromkeys(problems[i][0] for i in idx))
        ev = evaluator(robot, tasks, options, opt, limits, group, mesh, time_law)
        for i, r in zip(idx, _optimize_group(ev, [problems[i] for i in idx], opt, progress, limits, x0, on_failure,
                                             time_law)):
            results[i] = r
    if len(problems) == 1:
        results[0] = results[0]._replace(wall_s=time.perf_counter() - t_all)
    return results


__all__ = ["OBJECTIVES", "OptimizerOptions", "TimeLawOptions", "law_candidates", "OptimizeResult", "Stage", "Figures", "Evaluator", "evaluator",
           "optimize", "optimize_many", "evaluate_candidates", "baseline", "candidates", "halton",
           "compile_stats", "clear_compiled", "enable_compilation_cache"]
