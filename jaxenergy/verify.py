"""Verification of planned motions by MuJoCo simulation: figures and pass/fail of each row.

:func:`verify_rows` simulates each row (:mod:`jaxenergy.simulate`) and checks its figures against
:class:`Tolerances`, and recomputes every figure and outcome the row states (:func:`check_claims`)
with the optimiser's exact kernel. Formulas and tolerances: docs/model.md, "MJX verification",
and docs/internals.md.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from typing import Any, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from jaxenergy import limits as lim
from jaxenergy import programs
from jaxenergy import profiles as prof
from jaxenergy.electrical import EnergyOptions
from jaxenergy.errors import JaxEnergyError, TaskError
from jaxenergy.grid import trapezoid
from jaxenergy.mjcf import mj_model
from jaxenergy.pipeline import power_from_link
from jaxenergy.optimizer import OptimizerOptions, evaluator
from jaxenergy.results import (CLAIMS, REQUIRED_CLAIMS, claims_of, describe, limits_report_dict, load_rows, outcome,
                               parse_row)
from jaxenergy.task import sample_count
from jaxenergy.taskfile import check_profile_params
from jaxenergy.robot import Robot, default_robot
from jaxenergy.simulate import (BACKENDS, FEEDFORWARD, STAGE_CHUNK, breakpoints_on_grid, cast_floats, check_model,
                                make_data, mjx_inverse_batch, mjx_model, mjx_rollout, mujoco_inverse_batch,
                                mujoco_rollout, pad_sequence, pad_to_multiple, plan, prepare_plan, row_bucket,
                                stage_feedforward, stage_sequence, tool_site)
from jaxenergy.task import Task

# Keys of the per-row summary (the CLI table, its --json objects and a reproduced row's
# ``verified`` keep them all).
SUMMARY_KEYS = ("max_torque_error_Nm", "max_tracking_error_rad", "max_path_deviation_mm", "max_orientation_error_deg",
                "energy_planned_J", "energy_rollout_J", "energy_rel_error", "claims_ok", "ok")

# Claims (module docstring): relative tolerance, and an absolute floor per unit of
# jaxenergy.results.CLAIMS (what matters only near zero).
CLAIM_RTOL = 1e-6
CLAIM_ATOL = {"J": 1e-9, "s": 1e-12, "m^3": 1e-12, "%": 1e-4, "rad/s": 1e-9, "Nm": 1e-9}

# Joint speed [rad/s] below which the rollout energy takes a joint as still for the sign of
# Coulomb friction (when the plan is still there too): far above the integration noise of a
# still joint and far below any planned motion (docs/internals.md, "jaxenergy/verify.py").
REST_SPEED = {"float64": 1e-8, "float32": 1e-4}


@dataclasses.dataclass(frozen=True)
class Tolerances:
    """Pass/fail thresholds of one verified row."""

    torque_Nm: float = 1e-8        # inverse check: max |tau_MuJoCo - tau_ours| [Nm]
    tracking_rad: float = 1e-3     # max |q_sim - q_plan| [rad]
    path_mm: float = 0.5           # max distance of the simulated tool point from the plan [mm]
    orientation_deg: float = 0.1   # max angle between simulated and planned tool rotation [deg]
    energy_rel: float = 5e-3       # |E_rollout - E_planned| / E_planned

    @classmethod
    def float32(cls) -> "Tolerances":
        """Thresholds for float32 runs: only the inverse check is looser (float32 round-off
        on O(100 Nm) torques is ~1e-5 Nm; measured max 8e-5 Nm on 20 paper-task rows)."""
        return cls(torque_Nm=1e-3)


# ----------------------------------------------------------------------------- metrics


def _segment_distance(p, a, b):
    """Distance of point p (3,) from the segment [a, b]."""
    ab = b - a
    s = jnp.clip(jnp.dot(p - a, ab) / jnp.dot(ab, ab), 0.0, 1.0)
    return jnp.linalg.norm(p - (a + s * ab))


def _angle(Ra, Rb):
    """Angle of Ra^T Rb [rad], accurate near 0 (atan2 of the sine and cosine parts)."""
    Rr = Ra.T @ Rb
    s = 0.5 * jnp.sqrt((Rr[2, 1] - Rr[1, 2]) ** 2 + (Rr[0, 2] - Rr[2, 0]) ** 2 + (Rr[1, 0] - Rr[0, 1]) ** 2)
    c = 0.5 * (jnp.trace(Rr) - 1.0)
    return jnp.arctan2(s, c)


@functools.partial(jax.jit, static_argnames=("options",))
def rollout_metrics(robot: Robot, armature, damping, planned: dict, sim: dict, rest_speed, task: Task,
                    options: EnergyOptions = EnergyOptions()):
    """Per-row figures (R,) from the planned and simulated arrays (see the module docstring).

    Args:
      robot: the planner's parameters (drive + electrical model of the energy).
      armature, damping: (n,) the simulator's joint armature and damping (MuJoCo model).
      planned: :func:`jaxenergy.simulate.plan` output.
      sim: the rollout at the plan samples (q, v, qacc, tau_applied, tool_p, tool_R, each
        (R, N, ...)) and tau_mj (R, N, n), MuJoCo's inverse-dynamics torque at the planned
        states.
      rest_speed: () joint speed [rad/s] below which a joint counts as still for the sign
        of Coulomb friction (see :data:`REST_SPEED`).
    """
    a, b = jnp.asarray(task.start), jnp.asarray(task.end)

    def one(pl, sm):
        err_tau = jnp.max(jnp.abs(sm["tau_mj"] - pl["tau"]))
        err_q = jnp.max(jnp.abs(sm["q"] - pl["q"]))
        err_v = jnp.max(jnp.abs(sm["v"] - pl["qd"]))
        pos = jnp.linalg.norm(sm["tool_p"] - pl["p"], axis=-1)
        # off the line: distance to the plan's point at the same time (bounds the deviation)
        dev = jax.vmap(lambda p: _segment_distance(p, a.astype(p.dtype), b.astype(p.dtype)))(sm["tool_p"]) \
            if task.kind == "line" else pos
        ang = jax.vmap(_angle)(pl["R"], sm["tool_R"])
        # energy from the simulated motion and the applied torque (module docstring)
        tau_link = sm["tau_applied"] - armature[None] * sm["qacc"] - damping[None] * sm["v"]

        def drawn(tl, qd, qdd):  # the pipeline's electrical tail (Eqs. 1-5)
            return power_from_link(robot, tl, qd, qdd, options)[1]

        # Coulomb friction's sign(qd) is discontinuous at rest: where both the simulated
        # and the planned speed are below rest_speed (round-off level), the planned speed is
        # used, so that integration noise on a still joint does not switch friction on or off
        v_still = (jnp.abs(sm["v"]) < rest_speed) & (jnp.abs(pl["qd"]) < rest_speed)
        v_model = jnp.where(v_still, pl["qd"], sm["v"])
        e_roll = trapezoid(jax.vmap(drawn)(tau_link, v_model, sm["qacc"]), task.step)
        e_raw = trapezoid(jax.vmap(drawn)(tau_link, sm["v"], sm["qacc"]), task.step)
        # planned energy (Eq. 6, as jaxenergy.metrics): the pipeline's link torques of the plan
        e_plan = trapezoid(jax.vmap(drawn)(pl["tau_link"], pl["qd"], pl["qdd"]), task.step)
        tau_pd = sm["tau_applied"] - pl["tau"]
        pd_share = jnp.sqrt(jnp.sum(tau_pd**2) / jnp.sum(sm["tau_applied"] ** 2))
        return dict(
            max_torque_error_Nm=err_tau, max_tracking_error_rad=err_q, max_velocity_error_rad_s=err_v,
            max_path_deviation_mm=1e3 * jnp.max(dev), max_position_error_mm=1e3 * jnp.max(pos),
            max_orientation_error_deg=jnp.degrees(jnp.max(ang)),
            energy_planned_J=e_plan, energy_rollout_J=e_roll,
            energy_rel_error=jnp.abs(e_roll - e_plan) / jnp.abs(e_plan),
            energy_rollout_sim_sign_J=e_raw,
            pd_torque_share=pd_share, planned_valid=pl["valid"],
        )

    keys = ("q", "qd", "qdd", "tau", "tau_link", "p", "R", "valid")
    return jax.vmap(one)({k: planned[k] for k in keys}, sim)


# ----------------------------------------------------------------------------- claims


def _exact_records(task: Task, profiles: Sequence[str], params, robot: Robot, options: EnergyOptions):
    """The records (:class:`jaxenergy.record.Figures`, one per candidate) of candidates on the
    task's grid with their limit summaries, and the outcome of each motion (``"feasible"``,
    ``"limits"`` or ``"infeasible"``), as the optimiser's stage 3 finds them (the same kernel,
    limit summary and report; a motion that is not admissible or whose energy is not finite is
    infeasible). ``profiles``: each candidate's kind (``"none"``: the nominal orientation);
    the candidates of one kernel group go through one call of the kernel (a candidate's
    figures do not depend on the others in the call)."""
    kinds = ["constant" if p == "none" else p for p in profiles]
    padded = [prof.pad_params(task, k, check_profile_params(
        task, k, prof.nominal_params(task, k) if p == "none" else list(x), check_bounds=False))
        for p, k, x in zip(profiles, kinds, params)]
    records: list = [None] * len(kinds)
    for group in dict.fromkeys(prof.group_of(k) for k in kinds):
        sel = [i for i, k in enumerate(kinds) if prof.group_of(k) == group]
        ev = evaluator(robot, task, options, OptimizerOptions(), group=group)
        fig = ev.exact(np.array([prof.family_index(kinds[i]) for i in sel]), np.stack([padded[i] for i in sel]),
                       lim.singularity_threshold(robot))
        for k, i in enumerate(sel):
            records[i] = fig.take(k)
    return records, ["infeasible" if not (bool(r.admissible) and math.isfinite(float(r.energy)))
                     else outcome(limits_report_dict(r.limits))[0] for r in records]


def recompute_claims(task: Task, profile: str | Sequence[str], params, robot: Robot | None = None,
                     options: EnergyOptions = EnergyOptions()) -> list[dict]:
    """Every figure of :data:`jaxenergy.results.CLAIMS` of candidates on one task, recomputed,
    and the outcome of each motion.

    Args:
      task: the task (validated).
      profile: the profile kind (``"none"``: nominal orientation) of every candidate, or a
        sequence of B kinds, one per candidate.
      params: (B, n_params) parameters [rad] (a row of ``[]`` for ``"none"``).
      robot, options: the model (default UR5, exact energy).

    Returns:
      B dicts keyed like :data:`~jaxenergy.results.CLAIMS` (:func:`jaxenergy.results.claims_of`
      of the optimiser's exact figures against the nominal's), plus ``status``
      (``"feasible"``, ``"limits"``, ``"infeasible"``), ``all_ok`` (every rated limit held)
      and ``baseline_status``; the energy of an infeasible motion, and a saving against or of
      one, is None (as ``optimize`` and ``reproduce`` write them). The nominal and the
      candidates are evaluated together (:func:`_exact_records`).
    """
    robot = default_robot(robot)
    params = [list(p) for p in params]
    if not params:
        return []
    profiles = [profile] * len(params) if isinstance(profile, str) else list(profile)
    if len(profiles) != len(params):
        raise JaxEnergyError(f"{len(profiles)} profile kinds for {len(params)} parameter rows: expected one per row")
    (nominal, *records), (nominal_status, *status) = _exact_records(task, ["none", *profiles], [[], *params], robot,
                                                                    options)
    return [{**claims_of(rec, nominal.energy, nominal.manipulability_index, st != "infeasible",
                       nominal_status != "infeasible"), "status": st,
             "all_ok": bool(limits_report_dict(rec.limits)["all_ok"]), "baseline_status": nominal_status}
            for rec, st in zip(records, status)]


# What a row states of its motion besides its figures (module docstring, "Statements"): key ->
# the recomputed value it must equal, from recompute_claims' dict.
STATEMENTS = {
    "status": lambda r: r["status"],
    "feasible": lambda r: r["status"] == "feasible",
    "physical": lambda r: r["status"] != "infeasible",
    "within_limits": lambda r: r["all_ok"],
    "baseline_feasible": lambda r: r["baseline_status"] != "infeasible",
}


def compare_statement(name: str, stated, recomputed) -> dict:
    """A stated outcome (``feasible``, ``status``, ...) against the recomputed one, as
    :func:`compare_claim` reports."""
    reason = "" if stated == recomputed and type(stated) is type(recomputed) else (
        f"{describe(stated)} in the file, recomputed {describe(recomputed)}")
    return {"file": stated, "recomputed": recomputed, "ok": not reason, "reason": reason}


def grid_problem(row) -> str:
    """"" if the row's time grid is its task's (``samples`` the count of ``dt`` over the
    duration; a stated ``samples``/``duration_s`` those of the task), else why not."""
    task, extra = row.task, row.extra
    n = sample_count(task.duration, task.dt)
    if task.samples != n:
        return (f"task samples = {task.samples} with duration {task.duration!r} s and dt {task.dt!r} s: expected "
                f"{n} samples (ceil(duration / dt) + 1)")
    for key, value in (("samples", task.samples), ("duration_s", task.duration)):
        if key in extra and (isinstance(extra[key], bool) or extra[key] != value):
            return f"{key} = {describe(extra[key])} in the file: the task's is {value!r}"
    return ""


def bounds_problem(row) -> str:
    """"" if every parameter lies within the bounds of its angle (the row's own task), else the
    first one that does not."""
    if row.profile == "none":
        return ""
    try:
        check_profile_params(row.task, row.profile, list(row.params), check_bounds=True)
    except TaskError as e:
        return str(e)
    return ""


def stated_claims(extra: dict) -> dict:
    """The claims a row states (key -> value as in the file); a required claim it omits maps
    to :data:`ABSENT` (module docstring: which rows must state which claims)."""
    stated = {k: extra[k] for k in CLAIMS if k in extra}
    if "objective" in extra or any(k in extra for k in REQUIRED_CLAIMS):
        for k in REQUIRED_CLAIMS:
            stated.setdefault(k, ABSENT)
    return stated


class _Absent:
    """Marker of a required claim that a row does not state."""

    def __repr__(self):
        return "ABSENT"


ABSENT = _Absent()


def compare_claim(name: str, claimed, recomputed: float) -> dict:
    """One claim against its recomputed value: ``{"file", "recomputed", "ok", "reason"}``.

    ``file`` is the value as in the file (None where absent); ``reason`` is "" when ok, else
    one phrase (absent, not a number, not finite, or the difference against the tolerance).
    """
    unit = CLAIMS[name]
    known = recomputed is not None
    tol = CLAIM_RTOL * abs(recomputed) + CLAIM_ATOL[unit] if known and math.isfinite(recomputed) else float("nan")
    file_value = None if claimed is ABSENT else claimed
    if claimed is ABSENT:
        reason = "absent (a row of optimize or reproduce states energy_J, saving_percent and manipulability_index)"
    elif claimed is None and not known:
        reason = ""   # an infeasible motion's energy (or a saving against one): not reported, as written
    elif not known:
        reason = (f"{describe(claimed)} in the file, recomputed none (the motion, or for a saving its nominal, is "
                  "infeasible: singular or non-physical, no energy; or the figure is not finite): expected null")
    elif claimed is None:
        reason = "null in the file"
    elif isinstance(claimed, bool) or not isinstance(claimed, (int, float)):
        reason = f"{type(claimed).__name__} in the file: expected a number"
    elif not math.isfinite(claimed):
        reason = f"{claimed} in the file: expected a finite number"
    elif not math.isfinite(recomputed):
        reason = f"recomputed value {recomputed} is not finite"
    elif abs(claimed - recomputed) > tol:
        reason = (f"{claimed:.10g} {unit} in the file, recomputed {recomputed:.10g} {unit} "
                  f"(difference {abs(claimed - recomputed):.3g}, tolerance {tol:.3g})")
    else:
        reason = ""
    return {"file": file_value, "recomputed": recomputed, "ok": not reason, "reason": reason}


def check_claims(rows: Sequence[Any], robot: Robot | None = None,
                 options: EnergyOptions = EnergyOptions(), progress=None) -> list[dict]:
    """Recompute and compare every row's claims (module docstring, "Claims").

    Args:
      rows: results-file rows (dicts or :class:`jaxenergy.results.Row`).
      robot, options: the model the claims are recomputed with (default UR5, exact energy).
      progress: None, or ``progress("claims", done, total)``, called with the rows that state
        claims (``total``) before the first and after each task's rows.

    Returns:
      per row ``{"claims_ok", "claims": {name: compare_claim(...)}, "statements": {name:
      compare_statement(...)}}``: its stated figures, outcomes (:data:`STATEMENTS`), bounds and
      grid, ``claims_ok`` their conjunction (a row that states nothing is not evaluated).
    """
    robot = default_robot(robot)
    rows = [parse_row(r, i) for i, r in enumerate(rows)]
    stated = [stated_claims(r.extra) for r in rows]
    outcomes = [{k: r.extra[k] for k in STATEMENTS if k in r.extra} for r in rows]
    groups: dict = {}  # the rows of each task: recomputed in one call (recompute_claims)
    for i, (r, c, o) in enumerate(zip(rows, stated, outcomes)):
        if c or o:
            groups.setdefault(r.task, []).append(i)
    recomputed: dict[int, dict] = {}
    total = sum(len(idx) for idx in groups.values())
    if progress is not None and total:
        progress("claims", 0, total)
    # claims are float64 numbers: recompute them in float64 whatever the simulation's dtype
    with jax.enable_x64(True):
        rob = robot.astype(np.float64)
        for task, idx in groups.items():
            for i, figs in zip(idx, recompute_claims(task, [rows[i].profile for i in idx],
                                                     [rows[i].params for i in idx], rob, options)):
                recomputed[i] = figs
            if progress is not None:
                progress("claims", len(recomputed), total)
    out = []
    for i, (r, c, o) in enumerate(zip(rows, stated, outcomes)):
        claims = {k: compare_claim(k, v, recomputed[i][k]) for k, v in c.items()}
        statements = {k: compare_statement(k, v, STATEMENTS[k](recomputed[i])) for k, v in o.items()}
        for name, problem in (("bounds", bounds_problem(r)), ("grid", grid_problem(r))):
            statements[name] = {"file": None, "recomputed": None, "ok": not problem, "reason": problem}
        out.append({"claims_ok": all(x["ok"] for x in [*claims.values(), *statements.values()]), "claims": claims,
                    "statements": statements})
    return out


# ----------------------------------------------------------------------------- driver


def verify_rows(rows: Sequence[Any], robot: Robot | None = None, *, model=None, model_robot: Robot | None = None,
                backend: str = "mjx", dtype: str = "float64", feedforward: str = "exact", substeps: int = 1,
                kp: float = 0.0, kd: float = 0.0, tolerances: Tolerances | None = None,
                options: EnergyOptions = EnergyOptions(), series: bool = False,
                timings: dict | None = None, claims: bool = True, progress=None, law_params=None) -> list[dict]:
    """Verify planned motions by MuJoCo simulation and their claimed figures (module
    docstring); one dict per row.

    Args:
      rows: results-file rows (dicts, see :func:`jaxenergy.results.parse_row`) or
        :class:`jaxenergy.results.Row` objects.
      robot: the planner's parameters (default UR5); plans, torques and energies use it.
      model: a ``mujoco.MjModel`` to simulate (default: the MJCF of ``model_robot``).
      model_robot: the robot the MJCF is built from (default ``robot``); a perturbed one
        tests that the check detects model errors.
      backend: ``"mjx"`` (batched, vmapped over the rows of each task) or ``"mujoco"`` (C
        MuJoCo float64, Python loop).
      dtype: ``"float64"`` or ``"float32"`` (MJX only).
      feedforward: ``"exact"`` (torque at the RK4 stage times), ``"linear"`` or ``"zoh"``
        (from the plan samples).
      substeps: simulation steps per plan step (h = task.step / substeps).
      kp, kd: PD gains on the planned path [Nm/rad, Nm s/rad], scalars or (n,); 0 = off.
      tolerances: pass/fail thresholds (default :class:`Tolerances`, float32 variant for
        float32).
      options: energy model of the planned and the rollout energy (exact by default).
      series: also return the time series (numpy) under key ``"series"``.
      timings: a dict that receives the wall time [s] of the phases (plan_s, rollout_s,
        inverse_s, metrics_s, claims_s), compile included.
      claims: also recompute and compare the figures each row states (:func:`check_claims`).
      progress: None, or the optimiser's form of callback ``progress(stage, done, total)``,
        counting rows through the stages ``"plan"``, ``"rollout"``, ``"inverse"``,
        ``"metrics"`` and ``"claims"`` in this order.
      law_params: None (the task's own speed law) or one raw parameter vector (K,) per row of
        a co-designed time law (:func:`jaxenergy.timelaw.progress_fn`); needs ``claims=False``
        (the claims are recomputed on the task's law).

    Returns:
      list of dicts in the order of ``rows``: task, profile, params, the figures of
      :func:`rollout_metrics`, ``claims_ok`` and ``claims`` (:func:`check_claims`), ``ok``,
      ``failed`` (names of the failed checks, ``"claim <name>"`` for a claim) and settings.
    """
    if backend not in BACKENDS:
        raise JaxEnergyError(f"backend {backend!r}: expected one of {', '.join(BACKENDS)}")
    if dtype not in ("float64", "float32"):
        raise JaxEnergyError(f"dtype {dtype!r}: expected 'float64' or 'float32'")
    if backend == "mujoco" and dtype != "float64":
        raise JaxEnergyError("backend 'mujoco' runs in float64 only: expected dtype 'float64'")
    if feedforward not in FEEDFORWARD:
        raise JaxEnergyError(f"feedforward {feedforward!r}: expected one of {', '.join(FEEDFORWARD)}")
    if not (isinstance(substeps, (int, np.integer)) and substeps >= 1):
        raise JaxEnergyError(f"substeps {substeps!r}: expected an integer >= 1")
    if dtype == "float64" and not jax.config.jax_enable_x64:
        raise JaxEnergyError("dtype 'float64' needs jax_enable_x64: call jaxenergy.config.enable_x64() first")
    robot = default_robot(robot)
    model_robot = robot if model_robot is None else model_robot
    if model is None:
        model = mj_model(model_robot)
    check_model(model, robot)
    tol = tolerances or (Tolerances.float32() if dtype == "float32" else Tolerances())
    rows = [parse_row(r, i) for i, r in enumerate(rows)]
    if not rows:
        return []
    if law_params is not None:
        law_params = np.asarray(law_params, dtype=float)
        if law_params.ndim != 2 or law_params.shape[0] != len(rows) or law_params.shape[1] < 2 \
                or not np.all(np.isfinite(law_params)):
            raise JaxEnergyError(f"time-law parameters of shape {law_params.shape}: expected finite ({len(rows)}, K) "
                                 "with K >= 2, one vector per row")
        if claims:
            raise JaxEnergyError("claims=True with time-law parameters: expected claims=False (the claims are "
                                 "recomputed on the trapezoidal speed law)")
    n = robot.n_joints
    kp_a, kd_a = (np.broadcast_to(np.asarray(x, float), (n,)).copy() for x in (kp, kd))
    if not (np.all(np.isfinite(kp_a)) and np.all(np.isfinite(kd_a)) and np.all(kp_a >= 0) and np.all(kd_a >= 0)):
        raise JaxEnergyError(f"PD gains kp={kp!r}, kd={kd!r}: expected finite non-negative numbers")
    # float32 runs with x64 off, so that MJX's own intermediates are float32 too
    with jax.enable_x64(dtype == "float64"):
        results = _verify(rows, robot, model, backend, dtype, feedforward, substeps, kp_a, kd_a, tol, options, series,
                          timings, progress or (lambda stage, done, total: None), law_params)
    t0 = time.perf_counter()
    reports = (check_claims(rows, robot, options, progress) if claims
               else [{"claims_ok": True, "claims": {}, "statements": {}} for _ in rows])
    if timings is not None:
        timings["claims_s"] = timings.get("claims_s", 0.0) + time.perf_counter() - t0
    for res, rep in zip(results, reports):
        bad = [f"claim {k}" for k, c in rep["claims"].items() if not c["ok"]]
        bad += [f"statement {k}" for k, c in rep["statements"].items() if not c["ok"]]
        res.update(claims_ok=rep["claims_ok"], claims=rep["claims"], statements=rep["statements"],
                   failed=res["failed"] + bad)
        res["ok"] = not res["failed"]
    return results


# What the figures' program reads of a plan (jaxenergy.simulate.plan).
_PLANNED_KEYS = ("q", "qd", "qdd", "tau", "tau_link", "p", "R", "valid")


def _metrics_program(robot, armature, damping, planned, sim, rest_speed, task, options):
    """(name, fn, args, static) of :func:`rollout_metrics` for :func:`jaxenergy.programs.run`,
    the rows padded to a multiple of :func:`jaxenergy.simulate.row_bucket` (one program for 9-12
    rows) by repeating the last (their figures dropped)."""
    size = row_bucket(len(planned["valid"]))
    planned = {k: pad_to_multiple(planned[k], size) for k in _PLANNED_KEYS}
    sim = {k: pad_to_multiple(v, size) for k, v in sim.items()}
    return ("verify.rollout_metrics", functools.partial(rollout_metrics, options=options),
            (robot, armature, damping, planned, sim, rest_speed, task), (options,))


def prepare_verification(robot: Robot, task: Task, kinds: tuple, n_params: int, rows: int,
                         options: EnergyOptions = EnergyOptions()) -> None:
    """Start compiling, in the background, the programs :func:`verify_rows` runs in float64
    for ``rows`` rows of ``kinds`` (``n_params`` padded parameters) on ``task`` with the model
    of ``robot`` (:func:`jaxenergy.programs.prepare`): the plan's and the figures'."""
    prepare_plan(robot, task, kinds, n_params, rows)
    N, n = task.samples, robot.n_joints
    z = lambda *shape: np.zeros((rows, N) + shape)  # noqa: E731
    planned = dict(q=z(n), qd=z(n), qdd=z(n), tau=z(n), tau_link=z(n), p=z(3), R=z(3, 3), valid=np.zeros(rows, bool))
    sim = dict(q=z(n), v=z(n), qacc=z(n), tau_applied=z(n), tool_p=z(3), tool_R=z(3, 3), tau_mj=z(n))
    programs.prepare(*_metrics_program(robot, np.zeros(n), np.zeros(n), planned, sim,
                                       np.asarray(REST_SPEED["float64"]), task, options))


def _verify(rows, robot, model, backend, dtype, feedforward, substeps, kp_a, kd_a, tol, options, series, timings,
            progress, law_params=None):
    """The body of :func:`verify_rows` (arguments validated)."""
    n = robot.n_joints
    jdt = jnp.float64 if dtype == "float64" else jnp.float32
    site = tool_site(model)
    rob = robot if dtype == "float64" else robot.astype(np.float32)
    if backend == "mjx":
        mx = mjx_model(model, None if dtype == "float64" else np.float32)
        dx = make_data(mx)
        if dtype == "float32":
            dx = cast_floats(dx, np.float32)
    armature = np.asarray(model.dof_armature, dtype=jdt)
    damping = np.asarray(model.dof_damping, dtype=jdt)

    last = [time.perf_counter()]

    def clock(name):  # the wall time of a phase, into ``timings`` (or nowhere)
        now = time.perf_counter()
        if timings is not None:
            timings[name] = timings.get(name, 0.0) + now - last[0]
        last[0] = now

    groups: dict[Task, list[int]] = {}
    for i, r in enumerate(rows):
        groups.setdefault(r.task, []).append(i)
    # 1. plan every group (one compile per task and set of kinds), build the stage sequences
    plans, seqs, recs = {}, {}, {}
    R = len(rows)
    progress("plan", 0, R)
    for task, idx in groups.items():
        kinds = tuple(sorted({rows[i].profile for i in idx}))
        P = max(1, max(len(rows[i].params) for i in idx))
        params = np.zeros((len(idx), P))
        for j, i in enumerate(idx):
            params[j, :len(rows[i].params)] = rows[i].params
        kind_index = np.array([kinds.index(rows[i].profile) for i in idx])
        laws = None if law_params is None else law_params[idx]
        planned = plan(rob, params, kind_index, task, kinds, substeps, jdt, laws)
        plans[task] = planned
        seqs[task], recs[task] = stage_sequence(planned, stage_feedforward(planned, feedforward, substeps), substeps)
        progress("plan", sum(len(groups[t]) for t in plans), R)
    clock("plan_s")
    # 2. one rollout of all rows (sequences padded to a common length)
    L = max(v["c"].shape[1] for v in seqs.values())
    L = -(-L // STAGE_CHUNK) * STAGE_CHUNK if backend == "mjx" else L
    seq = {k: np.concatenate([pad_sequence(seqs[t], L)[k] for t in groups]) for k in seqs[next(iter(groups))]}
    x0 = (np.concatenate([plans[t]["q"][:, 0] for t in groups]), np.concatenate([plans[t]["qd"][:, 0] for t in groups]))
    h = np.concatenate([np.full(len(idx), task.step / substeps) for task, idx in groups.items()]).astype(jdt)
    progress("rollout", 0, R)
    if backend == "mjx":
        out = mjx_rollout(mx, dx, seq, x0, h, jnp.asarray(kp_a, jdt), jnp.asarray(kd_a, jdt), site)
        progress("rollout", R, R)
    else:
        lengths = np.concatenate([np.full(len(idx), seqs[task]["c"].shape[1]) for task, idx in groups.items()])
        out = mujoco_rollout(model, seq, x0, h, kp_a, kd_a, site, on_row=lambda done: progress("rollout", done, R),
                             lengths=lengths)
    clock("rollout_s")
    # 3. inverse check on every planned sample of every row
    flat = {k: np.concatenate([plans[t][k].reshape(-1, n) for t in groups]) for k in ("q", "qd", "qdd")}
    progress("inverse", 0, R)
    if backend == "mjx":
        tau_mj = mjx_inverse_batch(mx, dx, flat["q"], flat["qd"], flat["qdd"])
    else:
        tau_mj = mujoco_inverse_batch(model, flat["q"], flat["qd"], flat["qdd"])
    progress("inverse", R, R)
    clock("inverse_s")
    # 4. figures per group
    results: list[dict | None] = [None] * len(rows)
    r0, b0 = 0, 0
    progress("metrics", 0, R)
    for task, idx in groups.items():
        planned, rec, Rg, N = plans[task], recs[task], len(idx), task.samples
        sim = {k: np.asarray(v[r0:r0 + Rg][:, rec], dtype=jdt) for k, v in out.items()}
        sim["tau_mj"] = np.asarray(tau_mj[b0:b0 + Rg * N].reshape(Rg, N, n), dtype=jdt)
        r0, b0 = r0 + Rg, b0 + Rg * N
        metrics = jax.device_get(programs.run(*_metrics_program(
            rob, armature, damping, planned, sim, np.asarray(REST_SPEED[dtype], jdt), task, options)))
        metrics = {k: v[:Rg] for k, v in metrics.items()}
        on_grid = breakpoints_on_grid(task, substeps)
        for j, i in enumerate(idx):
            m = {k: (bool(v[j]) if v.dtype == bool else float(v[j])) for k, v in metrics.items()}
            checks = {
                "torque": m["max_torque_error_Nm"] <= tol.torque_Nm,
                "tracking": m["max_tracking_error_rad"] <= tol.tracking_rad,
                "path": m["max_path_deviation_mm"] <= tol.path_mm,
                "orientation": m["max_orientation_error_deg"] <= tol.orientation_deg,
                "energy": m["energy_rel_error"] <= tol.energy_rel,
                "reachable": m.pop("planned_valid"),
            }
            finite = all(math.isfinite(v) for v in m.values())
            failed = [k for k, ok in checks.items() if not ok] + ([] if finite else ["finite"])
            row = rows[i]
            res = {"task": task.name, "profile": row.profile, "params": list(row.params), **m,
                   "ok": not failed, "failed": failed,
                   "backend": backend, "dtype": dtype, "feedforward": feedforward,
                   "timestep_s": task.step / substeps, "breakpoints_on_grid": on_grid}
            for key, name in (("objective", "objective"), ("energy_J", "energy_row_J")):
                if key in row.extra:
                    res[name] = row.extra[key]
            if series:
                res["series"] = {
                    "t": np.linspace(0.0, task.duration, N),
                    **{f"plan_{k}": np.asarray(planned[k][j]) for k in ("q", "qd", "qdd", "tau", "p")},
                    **{f"sim_{k}": np.asarray(sim[k][j]) for k in ("q", "v", "qacc", "tau_applied", "tool_p",
                                                                   "tau_mj")},
                }
            results[i] = res
        progress("metrics", r0, R)
    clock("metrics_s")
    return results


def verify_results_file(path, **kw) -> list[dict]:
    """:func:`verify_rows` of the rows of a results file (``optimize --out`` / ``reproduce``)."""
    return verify_rows(load_rows(path), **kw)


__all__ = ["Tolerances", "REST_SPEED", "SUMMARY_KEYS", "CLAIM_RTOL", "CLAIM_ATOL", "ABSENT", "rollout_metrics",
           "recompute_claims", "stated_claims", "compare_claim", "check_claims", "verify_rows", "prepare_verification",
           "verify_results_file"]
