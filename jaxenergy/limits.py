"""Feasibility of a motion: joint limits, drive torque limits, singularities, numerical status.

The four limit checks (``position``, ``speed``, ``torque_peak``, ``torque_rms``) of one candidate's
time series, the near-singularity report and the physical check (:func:`physical_summary`); the
definitions and their sources: docs/model.md, "Limits and feasibility" and "Singular and
non-physical motions". Traced JAX for one candidate (vmap for a batch), except the NumPy helpers
(``xp=numpy``); the report as JSON and text: :mod:`jaxenergy.results`.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxenergy.drive import reflected_inertia
from jaxenergy.errors import JaxEnergyError, NumericalError
from jaxenergy.grid import trapezoid_weights
from jaxenergy.ik import validate_ur_geometry
from jaxenergy.path import tool_motion
from jaxenergy.pipeline import MIN_MANIPULABILITY
from jaxenergy.robot import Robot, ur5
from jaxenergy.robots import RATED_PAYLOAD

# Manipulability m = |det J| [m^3] below which a UR5 sample counts as near-singular; other arms
# take the same fraction (8.3 %) of their largest m (docs/model.md, "Limits and feasibility").
SINGULARITY_THRESHOLD = 0.01

# Singular / non-physical motion; the numbers and their sources: docs/model.md, "Singular and
# non-physical motions". A joint speed or torque beyond PHYSICAL_FACTOR x its rating:
PHYSICAL_FACTOR = 10.0
# m below which a sample is on a singularity (the pipeline's own floor of 1/m):
MANIPULABILITY_FLOOR = MIN_MANIPULABILITY
# relative second difference of m above which a singular pose passed between two samples:
PASSAGE_CURVATURE = 1.0

CHECKS = ("position", "speed", "torque_peak", "torque_rms")

# The criteria of the physical check (PhysicalSummary.cause indexes them) and their units.
PHYSICAL_CAUSES = ("joint speed", "joint speed between samples", "joint torque",
                   "acceleration torque between samples", "manipulability", "singular passage between samples")
PHYSICAL_UNITS = ("rad/s", "rad/s", "Nm", "Nm", "m^3", "1")


class Check(NamedTuple):
    """One limit check of one candidate (scalars unless noted; vmap adds a leading axis)."""

    # value of the worst joint at its worst instant (position: signed q [rad]; speed: |qd|
    # [rad/s]; torque_peak: n eta |tau_m| [Nm, joint side]; torque_rms: RMS tau_m [Nm])
    peak: jax.Array
    limit: jax.Array            # the limit of ``peak`` (position: the nearer of q_min, q_max)
    joint: jax.Array            # int32, 0-based index of the worst joint
    time: jax.Array             # time of the peak [s] (torque_rms: the end of the motion)
    ok: jax.Array               # bool, ``ratio <= 1`` (False for non-finite values)
    ratio: jax.Array            # peak utilisation of the worst joint (> 1: violated)
    per_joint: jax.Array        # (n,) each joint's peak value (the convention of ``peak``)
    per_joint_ratio: jax.Array  # (n,) each joint's peak utilisation


class SingularitySummary(NamedTuple):
    """Manipulability along the path (scalars)."""

    min: jax.Array         # smallest m = |det J| [m^3]
    time: jax.Array        # when it occurs [s]
    threshold: jax.Array   # the threshold used [m^3]
    below: jax.Array       # m < threshold somewhere
    first_time: jax.Array  # first sample time with m < threshold [s] (NaN if never)
    ok: jax.Array          # not ``below``


class PhysicalSummary(NamedTuple):
    """Whether a sampled motion is a motion at all (scalars; see :func:`physical_summary`)."""

    ok: jax.Array     # bool, every criterion finite and within its ceiling (the motion is physical)
    cause: jax.Array  # int32, index into :data:`PHYSICAL_CAUSES` of the worst criterion
    # int32, 0-based joint of the worst value (-1 for the manipulability; a singular passage:
    # the joint whose speed changes most across it)
    joint: jax.Array
    time: jax.Array   # time of the worst value [s] (between samples: the step's midpoint)
    # the worst value (rad/s, Nm at the joint, m^3, or the passage's relative curvature of m);
    # NaN or inf if not finite
    value: jax.Array
    limit: jax.Array  # its ceiling (the floor for the manipulability)
    ratio: jax.Array  # value / ceiling (floor / m for the manipulability); > 1 or NaN: not physical


class ToolPeaks(NamedTuple):
    """Peak speed [m/s] and acceleration [m/s^2] of the TCP along its path, and when [s]."""

    speed: jax.Array
    speed_time: jax.Array
    acceleration: jax.Array
    acceleration_time: jax.Array


def tool_peaks(task, t) -> ToolPeaks:
    """:class:`ToolPeaks` of the task's path and own speed law over the times t (N,) [s]."""
    v, a = jax.vmap(lambda ti: tool_motion(task, ti))(jnp.asarray(t))
    iv, ia = jnp.argmax(v), jnp.argmax(a)
    return ToolPeaks(speed=v[iv], speed_time=t[iv], acceleration=a[ia], acceleration_time=t[ia])


class LimitSummary(NamedTuple):
    """Feasibility report of one candidate motion (see the module docstring)."""

    position: Check
    speed: Check
    torque_peak: Check
    torque_rms: Check
    singularity: SingularitySummary
    duration: jax.Array   # motion duration T [s]
    physical: PhysicalSummary
    tool: ToolPeaks | None = None   # the TCP's peaks (reported, not a limit), when the task is given


@dataclasses.dataclass(frozen=True)
class LimitOptions:
    """How an optimisation treats the limits (static; see :mod:`jaxenergy.optimizer`)."""

    # False (like the paper): report the limits of the optimum only. True: add ``scale *
    # limit_penalty(margin)`` to the objective of stages 1-2 and never return a finalist that
    # violates a limit on the exact grid while one within them exists
    enforce: bool = False
    scale: float = 1e4      # weight of the penalty [objective units, J for energy]
    margin: float = 0.02    # its relative margin in [0, 1) (docs/model.md, "Limits as constraints")
    # manipulability threshold of the report [m^3]; None: the arm's own (singularity_threshold)
    singularity_threshold: float | None = None

    def __post_init__(self):
        if not isinstance(self.enforce, bool):
            raise JaxEnergyError(f"limit option enforce = {self.enforce!r}: expected True or False")
        for name in ("scale", "singularity_threshold"):
            v = getattr(self, name)
            if v is None and name == "singularity_threshold":
                continue  # the arm's own (singularity_threshold(robot))
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise JaxEnergyError(f"limit option {name} = {v!r}: expected a non-negative number")
        m = self.margin
        if isinstance(m, bool) or not isinstance(m, (int, float)) or not 0 <= m < 1:
            raise JaxEnergyError(f"limit option margin = {m!r}: expected a number in [0, 1)")


# ---------------------------------------------------------------------------------------
# Traced per-candidate functions.


def speed_caps(robot: Robot, nominal_peak) -> np.ndarray:
    """Per-joint speed cap (n,) [rad/s]: ``max(qd_max, the nominal motion's peak |qd| on that
    joint)`` (a motion may go as fast as the rated limit or as the task itself does)."""
    return np.maximum(np.asarray(robot.qd_max, dtype=float), np.asarray(nominal_peak, dtype=float))


def with_speed_caps(robot: Robot, caps) -> Robot:
    """The robot with its joint speed limits ``qd_max`` replaced by ``caps`` (n,) [rad/s].

    Only the limits (report, penalty, physical ceilings) read ``qd_max``: the energy of a
    motion is the same for both robots.
    """
    caps = np.asarray(caps, dtype=float).reshape(-1)
    if caps.shape != (robot.n_joints,) or not np.all(np.isfinite(caps)) or not np.all(caps > 0):
        raise JaxEnergyError(f"speed caps {caps.tolist()}: expected {robot.n_joints} positive finite numbers [rad/s]")
    return dataclasses.replace(robot, qd_max=jnp.asarray(caps, dtype=jnp.asarray(robot.qd_max).dtype))


def _limit_ratios(xp, robot: Robot, q, qd, tau_m, w):
    """Utilisation of every limit, for any leading batch shape and array module ``xp``.

    Args:
      xp: ``jax.numpy`` (traced, per candidate) or ``numpy`` (the optimiser's streams).
      q, qd, tau_m: (..., N, n) time series; w: (..., N) quadrature weights (zero on padding).

    Returns:
      q unwrapped (..., N, n); ratios (r_pos, r_speed, r_torque) (..., N, n); the joint-side
      motor torque n eta |tau_m| (..., N, n); RMS motor torque (..., n); its ratio (..., n).
    """
    row = _row(xp, q.ndim)
    q = xp.unwrap(q, axis=-2)
    mid = 0.5 * (robot.q_max + robot.q_min)
    half = 0.5 * (robot.q_max - robot.q_min)
    r_pos = xp.abs(q - row(mid)) / row(half)
    r_speed = xp.abs(qd) / row(robot.qd_max)
    # motor torque at the joint: n eta |tau_m| vs tau_peak (module docstring, Section 3)
    tau_joint = row(robot.gear_ratio * robot.reducer_eta) * xp.abs(tau_m)
    r_torque = tau_joint / row(robot.tau_peak)
    rms = xp.sqrt(_weighted_mean(xp, tau_m**2, w))
    r_rms = rms / xp.reshape(xp.asarray(robot.tau_cont), (1,) * (q.ndim - 2) + (-1,))
    return q, (r_pos, r_speed, r_torque), tau_joint, rms, r_rms


def _row(xp, ndim: int):
    """(n,) -> (1, ..., 1, n) against a (..., N, n) series of ``ndim`` axes: explicit
    broadcasting (rank promotion "raise")."""
    return lambda x: xp.reshape(xp.asarray(x), (1,) * (ndim - 1) + (-1,))


def _weighted_mean(xp, x, w):
    """Time mean of x (..., N, n) with weights w (..., N): sum(w x) / sum(w), (..., n)."""
    return xp.sum(w[..., None] * x, axis=-2) / xp.sum(w, axis=-1)[..., None]


def _argmax_nan_first(x, axis):
    """argmax that returns the index of a NaN if there is one (NaN counts as the worst)."""
    return jnp.argmax(jnp.where(jnp.isnan(x), jnp.inf, x), axis=axis)


def _series_check(t, ratio, values, limits):
    """Worst joint of a (N, n) ratio series; ``values`` (N, n) reported, ``limits`` (N, n)."""
    k_t = _argmax_nan_first(ratio, axis=0)                     # (n,) worst instant per joint
    cols = jnp.arange(ratio.shape[1])
    per_joint_ratio = ratio[k_t, cols]
    per_joint = values[k_t, cols]
    j = _argmax_nan_first(per_joint_ratio, axis=0).astype(jnp.int32)
    r = per_joint_ratio[j]
    return Check(peak=per_joint[j], limit=limits[k_t[j], j], joint=j, time=t[k_t[j]],
                 ok=r <= 1.0, ratio=r, per_joint=per_joint, per_joint_ratio=per_joint_ratio)


def singularity_summary(t, manipulability, threshold=SINGULARITY_THRESHOLD) -> SingularitySummary:
    """Minimum manipulability along the path and the first time below ``threshold``.

    Args:
      t: (N,) sample times [s]; manipulability: (N,) m = |det J| [m^3]; threshold: () [m^3].
    """
    t, m = jnp.asarray(t), jnp.asarray(manipulability)
    threshold = jnp.asarray(threshold, dtype=m.dtype)
    k = _argmax_nan_first(-m, axis=0)
    below_t = (m < threshold) | jnp.isnan(m)
    below = jnp.any(below_t)
    first = jnp.where(below, t[jnp.argmax(below_t)], jnp.nan)
    return SingularitySummary(min=m[k], time=t[k], threshold=threshold, below=below,
                              first_time=first, ok=~below)


def limit_summary(robot: Robot, t, series, threshold=SINGULARITY_THRESHOLD, task=None) -> LimitSummary:
    """Feasibility report of one candidate from its time series.

    Args:
      robot: parameters (limits q_min, q_max, qd_max, tau_peak, tau_cont; n and eta).
      t: (N,) uniform sample times [s].
      series: :class:`jaxenergy.pipeline.Sample` with leading axis N (needs q, qd, tau_m,
        manipulability).
      threshold: manipulability threshold of the singularity report [m^3] (None: the arm's
        own, :func:`singularity_threshold`).
      task: the task, for the TCP's peak speed and acceleration (:class:`ToolPeaks`; None: not
        reported).
    """
    t = jnp.asarray(t)
    threshold = singularity_threshold(robot) if threshold is None else threshold
    w = trapezoid_weights(series.qd.shape[0], series.qd.dtype)
    ratios = _limit_ratios(jnp, robot, series.q, series.qd, series.tau_m, w)
    q, (r_pos, r_speed, r_torque), tau_joint, rms, r_rms = ratios
    shape = r_pos.shape
    mid = jnp.asarray(0.5 * (robot.q_max + robot.q_min))[None, :]
    pos_limit = jnp.where(q >= mid, jnp.asarray(robot.q_max)[None, :], jnp.asarray(robot.q_min)[None, :])
    position = _series_check(t, r_pos, q, pos_limit)
    speed = _series_check(t, r_speed, jnp.abs(series.qd), jnp.broadcast_to(robot.qd_max, shape))
    torque = _series_check(t, r_torque, tau_joint, jnp.broadcast_to(robot.tau_peak, shape))
    j = _argmax_nan_first(r_rms, axis=0).astype(jnp.int32)
    rms_check = Check(peak=rms[j], limit=jnp.asarray(robot.tau_cont)[j], joint=j, time=t[-1], ok=r_rms[j] <= 1.0,
                      ratio=r_rms[j], per_joint=rms, per_joint_ratio=r_rms)
    return LimitSummary(position=position, speed=speed, torque_peak=torque, torque_rms=rms_check,
                        singularity=singularity_summary(t, series.manipulability, threshold),
                        duration=t[-1] - t[0], physical=physical_summary(robot, t, series),
                        tool=None if task is None else tool_peaks(task, t))


def limit_summary_batch(robot: Robot, t, series, threshold=None) -> LimitSummary:
    """:func:`limit_summary` of a batch of candidates (leading axis K), NumPy arrays out.

    Eager ``vmap`` (no compilation): for the few finalists of an optimisation.

    Args:
      t: (N,) sample times [s]; series: any object with fields ``q, qd, tau_m``
        (K, N, n) and ``manipulability`` (K, N) (a Sample series or the optimiser's streams).
    """
    threshold = singularity_threshold(robot) if threshold is None else threshold
    batched = LimitSeries(*(jnp.asarray(getattr(series, name)) for name in LimitSeries._fields))
    out = jax.vmap(limit_summary, in_axes=(None, None, 0, None))(robot, jnp.asarray(t), batched, threshold)
    return jax.tree_util.tree_map(np.asarray, out)


def max_manipulability_ur(robot: Robot, samples: int = 200_001) -> float:
    """Largest manipulability ``|det J|`` [m^3] of a UR-geometry arm over all configurations.

    From the closed form of :func:`jaxenergy.kinematics.det_jacobian_ur`: theta4 makes the
    last term +/- d5 and theta2 turns ``a2 c2 + a3 c23`` to its modulus, so
    ``max m = |a2 a3| max_theta3 |sin theta3| (sqrt(a2^2 + a3^2 + 2 a2 a3 cos theta3) + |d5|)``,
    a maximum over one angle taken on a grid of ``samples`` points in [0, pi] (a smooth
    maximum: relative error ~ (pi / samples)^2 / 2, 1e-10). NumPy, concrete robot.
    """
    return _max_manipulability(float(robot.dh_a[1]), float(robot.dh_a[2]), abs(float(robot.dh_d[4])), samples)


@functools.lru_cache(maxsize=16)
def _max_manipulability(a2: float, a3: float, d5: float, samples: int) -> float:
    """:func:`max_manipulability_ur` of the geometry (a2, a3, |d5|), once per process."""
    th3 = np.linspace(0.0, math.pi, samples)
    f = np.abs(np.sin(th3)) * (np.sqrt(np.maximum(a2 * a2 + a3 * a3 + 2 * a2 * a3 * np.cos(th3), 0.0)) + d5)
    return abs(a2 * a3) * float(np.max(f))


def singularity_threshold(robot: Robot) -> float:
    """The near-singularity warning threshold of an arm [m^3]: the UR5's
    :data:`SINGULARITY_THRESHOLD` as the same fraction of the arm's largest manipulability
    (:func:`max_manipulability_ur`), so that an ordinary motion of a small arm (UR3e) is not
    flagged. Exactly :data:`SINGULARITY_THRESHOLD` for the UR5; that value for an arm without
    the UR geometry or with traced DH parameters (no closed form to scale by).
    """
    leaves = (robot.dh_a, robot.dh_d, robot.dh_alpha)
    if any(isinstance(x, jax.core.Tracer) for x in leaves) or robot.n_joints != 6:
        return SINGULARITY_THRESHOLD
    try:
        validate_ur_geometry(robot)
    except JaxEnergyError:
        return SINGULARITY_THRESHOLD
    return SINGULARITY_THRESHOLD * (max_manipulability_ur(robot) / _ur5_max_manipulability())


@functools.lru_cache(maxsize=1)
def _ur5_max_manipulability() -> float:
    return max_manipulability_ur(ur5())


def add_payload_check(report: dict, robot: Robot, payload) -> dict:
    """A :func:`jaxenergy.results.limits_report_dict` report with the payload [kg] against the
    arm's rated payload (:data:`jaxenergy.robots.RATED_PAYLOAD`, by name) under ``"payload"``
    (``{"ok", "payload_kg", "rated_kg"}``; not for a zero payload or an arm without a rating)
    and ``all_ok`` False above it (a rated limit)."""
    rated, m = RATED_PAYLOAD.get(robot.name), float(np.asarray(payload))
    if report is not None and rated is not None and m > 0:
        report["payload"] = {"ok": m <= rated, "payload_kg": m, "rated_kg": float(rated)}
        report["all_ok"] = bool(report["all_ok"] and m <= rated)
    return report


class LimitSeries(NamedTuple):
    """The time series a limits report reads ((N, n) each, manipulability (N,))."""

    q: jax.Array
    qd: jax.Array
    tau_m: jax.Array
    manipulability: jax.Array


def take(summary: LimitSummary, index) -> LimitSummary:
    """Candidate ``index`` of a batched summary (NumPy/JAX arrays with leading axis K)."""
    return jax.tree_util.tree_map(lambda x: x[index], summary)


def feasible(summary: LimitSummary):
    """() bool: the motion is physical and all four limit checks pass (a near-singular pose,
    m below the report's threshold, is reported, not required)."""
    return (summary.position.ok & summary.speed.ok & summary.torque_peak.ok & summary.torque_rms.ok
            & summary.physical.ok)


# ---------------------------------------------------------------------------------------
# Singular and non-physical motions (docs/model.md, "Singular and non-physical motions").


def physical_ceilings(robot: Robot, factor: float = PHYSICAL_FACTOR, xp=jnp):
    """Ceilings of a physical motion: joint speed (n,) [rad/s] and torque at the joint (n,) [Nm].

    ``factor * qd_max`` and ``factor * max(tau_peak, n eta tau_cont)``: beyond every drive of
    the arm (the larger of the two torque ratings, so that a motor allowed more than the
    controller's peak is not called non-physical below its own rating).
    """
    n_eta = xp.asarray(robot.gear_ratio) * xp.asarray(robot.reducer_eta)
    return factor * xp.asarray(robot.qd_max), factor * xp.maximum(xp.asarray(robot.tau_peak), n_eta * robot.tau_cont)


def _physical_ratios(xp, robot: Robot, q, qd, tau_m, m, h, factor: float, floor: float):
    """Values and ratios (value / ceiling) of the six criteria, any leading batch shape.

    Args:
      xp: ``jax.numpy`` (traced) or ``numpy``.
      q, qd, tau_m: (..., N, n) time series on a uniform grid of step ``h`` [s]; m: (..., N).

    Returns:
      (values, ratios), each a 6-tuple in the order of :data:`PHYSICAL_CAUSES`: at the samples
      (..., N, n), between samples (..., N - 1, n), the manipulability (..., N) and the
      passage (..., N - 2).
    """
    row = _row(xp, q.ndim)
    speed_max, torque_max = physical_ceilings(robot, factor, xp)
    speed = xp.abs(qd)
    # mean speed over a step: a jump of q (a fixed IK branch crossing a singularity between samples)
    step_speed = xp.abs(xp.diff(xp.unwrap(q, axis=-2), axis=-2)) / h
    torque = row(robot.gear_ratio * robot.reducer_eta) * xp.abs(tau_m)   # n eta |tau_m|, as torque_peak
    # the torque at the joint that the rotor and reducer inertia alone need for the mean
    # acceleration over a step: eta (J_m + J_r) n^2 |delta qd| / h (Eq. 1's first term)
    step_torque = row(robot.reducer_eta * reflected_inertia(robot)) * xp.abs(xp.diff(qd, axis=-2)) / h
    # a singular pose passed between samples: m has a V-shaped minimum (on the fixed IK branch a
    # factor of det J is |x|, e.g. |sin theta5|), whose relative second difference
    # (m[k-1] + m[k+1] - 2 m[k]) / m[k] is >= 2; a passage the grid resolves, lasting tau >> h,
    # gives about (h / tau)^2
    m0, m1, m2 = m[..., :-2], m[..., 1:-1], m[..., 2:]
    passage = xp.where((m1 <= m0) & (m1 <= m2), (m0 + m2 - 2.0 * m1) / m1, 0.0)
    values = (speed, step_speed, torque, step_torque, m, passage)
    ratios = (speed / row(speed_max), step_speed / row(speed_max), torque / row(torque_max),
              step_torque / row(torque_max), floor / m, passage / PASSAGE_CURVATURE)
    return values, ratios


def physical_summary(robot: Robot, t, series, factor: float = PHYSICAL_FACTOR,
                     floor: float = MANIPULABILITY_FLOOR) -> PhysicalSummary:
    """Whether one candidate's sampled motion is physical, and its worst violation.

    The six criteria of :data:`PHYSICAL_CAUSES` on the grid ``t``: |qd| and |q_{k+1} - q_k| / h
    against ``factor * qd_max``; n eta |tau_m| and eta (J_m + J_r) n^2 |qd_{k+1} - qd_k| / h
    against ``factor * max(tau_peak, n eta tau_cont)`` (:func:`physical_ceilings`); m against
    ``floor``; the relative second difference of m at its local minima against
    :data:`PASSAGE_CURVATURE` (a singular pose passed between two samples; its joint is the one
    whose speed changes most across the passage). The worst is the largest ratio (a NaN
    first); a violated criterion at the samples is reported before one between samples.

    Args:
      t: (N,) uniform sample times [s], N >= 3.
      series: :class:`jaxenergy.pipeline.Sample` with leading axis N (needs q, qd, tau_m,
        manipulability).
    """
    t = jnp.asarray(t)
    h = t[1] - t[0]
    values, ratios = _physical_ratios(jnp, robot, series.q, series.qd, series.tau_m, series.manipulability,
                                      h, factor, floor)
    speed_max, torque_max = physical_ceilings(robot, factor)
    mid = 0.5 * (t[:-1] + t[1:])
    times = (t, mid, t, mid, t, t[1:-1])
    limits = (speed_max, speed_max, torque_max, torque_max, jnp.asarray(floor, t.dtype),
              jnp.asarray(PASSAGE_CURVATURE, t.dtype))
    # the joint of a passage: the largest change of speed across it
    swing = jnp.abs(series.qd[2:] - series.qd[:-2])
    worst = []
    for c, (v, r) in enumerate(zip(values, ratios)):
        if r.size == 0:   # a grid of 2 samples has no passage to look at
            zero = jnp.zeros((), t.dtype)
            worst.append((zero, zero, limits[5], jnp.int32(0), t[0]))
            continue
        r2 = r.reshape(r.shape[0], -1)
        k = _argmax_nan_first(r2.reshape(-1), axis=0)
        i, j = k // r2.shape[1], (k % r2.shape[1]).astype(jnp.int32)
        if c < 4:
            limit, joint = limits[c][j], j
        else:  # the manipulability (c = 4) has no joint; the passage (5) the swing's
            limit = limits[c]
            joint = jnp.int32(-1) if c == 4 else _argmax_nan_first(swing[i], axis=0)
            joint = joint.astype(jnp.int32)
        worst.append((r2.reshape(-1)[k], v.reshape(-1)[k], limit, joint, times[c][i]))
    r_all = jnp.stack([w[0] for w in worst])
    # report a violation at a sample before one between samples (a fast motion exceeds both;
    # only a jump exceeds the second alone)
    at_sample = jnp.asarray([True, False, True, False, True, False])
    prefer = jnp.any(~(r_all <= 1.0) & at_sample)
    c = _argmax_nan_first(jnp.where(prefer & ~at_sample, -jnp.inf, r_all), axis=0)
    pick = lambda idx: jnp.stack([jnp.asarray(w[idx]) for w in worst])[c]  # noqa: E731
    return PhysicalSummary(ok=jnp.all(r_all <= 1.0), cause=c.astype(jnp.int32), joint=pick(3).astype(jnp.int32),
                           time=pick(4), value=pick(1), limit=pick(2), ratio=r_all[c])


def physical_ok(robot: Robot, h, q, qd, tau_m, manipulability, factor: float = PHYSICAL_FACTOR,
                floor: float = MANIPULABILITY_FLOOR, xp=np):
    """(...,) bool: each motion of a batch is physical (:func:`physical_summary`'s ``ok``).

    The form the optimiser's exact stage uses on its sample streams (NumPy by default).

    Args:
      h: grid step [s]; q, qd, tau_m: (..., N, n); manipulability: (..., N).
    """
    q, qd, tau_m, m = (xp.asarray(x) for x in (q, qd, tau_m, manipulability))
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        _, ratios = _physical_ratios(xp, robot, q, qd, tau_m, m, h, factor, floor)
        ok = xp.all(ratios[4] <= 1.0, axis=-1) & xp.all(ratios[5] <= 1.0, axis=-1)
        for r in ratios[:4]:
            ok = ok & xp.all(r <= 1.0, axis=(-2, -1))
    return ok


def limit_penalty(robot: Robot, series, scale=1.0, margin: float = 0.0):
    """Smooth penalty of limit violations, zero on a feasible motion (for gradient descent).

    ``scale * [sum_j mean_t hinge(r_pos)^2 + hinge(r_speed)^2 + hinge(r_torque)^2
    + sum_j hinge(r_rms)^2]`` with ``hinge(r) = max(r - (1 - margin), 0)``: each utilisation
    ratio of :func:`limit_summary`, time-averaged by the trapezoidal rule. Squared hinges are
    C1, so the gradient is continuous and exactly zero while every ratio is below
    ``1 - margin``; a positive ``margin`` pushes the optimum strictly inside the limits.

    Args:
      series: Sample time series (leading axis N, uniform grid).
      scale: penalty weight (units of the objective, e.g. J).
      margin: relative safety margin in [0, 1).
    """
    w = trapezoid_weights(series.qd.shape[0], series.qd.dtype)
    return limit_penalty_weighted(robot, series.q, series.qd, series.tau_m, w, scale, margin, xp=jnp)


def limit_penalty_weighted(robot: Robot, q, qd, tau_m, w, scale=1.0, margin: float = 0.0, xp=np):
    """:func:`limit_penalty` of a batch of time series with quadrature weights.

    The form the optimiser uses on its sample streams (NumPy by default; ``xp=jax.numpy``
    traces). Zero-weight samples (padding) do not count in the means, but do count in the
    unwrapping of q (pad by repeating the last sample).

    Args:
      q, qd, tau_m: (..., N, n) joint angles [rad], speeds [rad/s], motor torques [Nm].
      w: (..., N) quadrature weights [s] (e.g. trapezoid weights of the grid).

    Returns:
      (...,) penalty per candidate.
    """
    _, (r_pos, r_speed, r_torque), _, _, r_rms = _limit_ratios(xp, robot, q, qd, tau_m, w)
    level = 1.0 - margin

    def hinge2(r):
        return xp.square(xp.maximum(r - level, 0.0))

    per_time = sum(xp.sum(_weighted_mean(xp, hinge2(r), w), axis=-1) for r in (r_pos, r_speed, r_torque))
    return scale * (per_time + xp.sum(hinge2(r_rms), axis=-1))


# ---------------------------------------------------------------------------------------
# Reason codes of infeasible candidates (a bitmask per candidate).

UNREACHABLE = 1 << 0          # some sample has no IK solution on the chosen branch
NONFINITE_ENERGY = 1 << 1     # energy is NaN or inf
NONFINITE_GRADIENT = 1 << 2   # a gradient component is NaN or inf
NONFINITE_SERIES = 1 << 3     # a motor torque or manipulability sample is NaN or inf
POSITION_LIMIT = 1 << 4
SPEED_LIMIT = 1 << 5
TORQUE_PEAK_LIMIT = 1 << 6
TORQUE_RMS_LIMIT = 1 << 7
NONPHYSICAL = 1 << 8          # singular or non-physical motion (physical_summary)
LIMIT_VIOLATION = POSITION_LIMIT | SPEED_LIMIT | TORQUE_PEAK_LIMIT | TORQUE_RMS_LIMIT
NONFINITE = NONFINITE_ENERGY | NONFINITE_GRADIENT | NONFINITE_SERIES

REASONS = {
    UNREACHABLE: "unreachable: the path leaves the workspace on the chosen IK branch",
    NONFINITE_ENERGY: "non-finite energy",
    NONFINITE_GRADIENT: "non-finite gradient",
    NONFINITE_SERIES: "non-finite motor torque or manipulability",
    POSITION_LIMIT: "joint position limit exceeded",
    SPEED_LIMIT: "joint speed limit exceeded",
    TORQUE_PEAK_LIMIT: "peak joint torque exceeded",
    TORQUE_RMS_LIMIT: "RMS motor torque above the continuous torque",
    NONPHYSICAL: "singular or non-physical motion",
}


def reason_codes(metrics, grad=None, summary: LimitSummary | None = None, xp=jnp):
    """Bitmask (int32) of the reasons a candidate is infeasible; 0 = feasible.

    Works on one candidate or a batch (leading axis K on every field), traced or not
    (``xp=numpy``: NumPy in and out, no compilation).

    Args:
      metrics: the record of the motion, :class:`jaxenergy.record.Figures` (``valid``,
        ``energy``, ``finite``).
      grad: optional gradient of the candidate's objective, (..., P); any non-finite entry
        sets NONFINITE_GRADIENT.
      summary: optional :class:`LimitSummary`; each failed check sets its bit (the physical
        check: NONPHYSICAL).
    """
    valid = xp.asarray(metrics.valid)
    energy = xp.asarray(metrics.energy)
    code = xp.where(valid, 0, UNREACHABLE)
    code = code | xp.where(xp.isfinite(energy), 0, NONFINITE_ENERGY)
    code = code | xp.where(xp.asarray(metrics.finite) | ~xp.isfinite(energy), 0, NONFINITE_SERIES)
    if grad is not None:
        grad = xp.asarray(grad)
        ok = xp.all(xp.isfinite(grad).reshape(*energy.shape, -1), axis=-1)
        code = code | xp.where(ok, 0, NONFINITE_GRADIENT)
    if summary is not None:
        for check, bit in ((summary.position, POSITION_LIMIT), (summary.speed, SPEED_LIMIT),
                           (summary.torque_peak, TORQUE_PEAK_LIMIT), (summary.torque_rms, TORQUE_RMS_LIMIT)):
            code = code | xp.where(check.ok, 0, bit)
        code = code | xp.where(summary.physical.ok, 0, NONPHYSICAL)
    return code.astype(xp.int32)


def describe_reasons(code) -> list[str]:
    """Reason code (an int) -> list of human-readable reasons (empty for 0)."""
    code = int(code)
    unknown = code & ~sum(REASONS)
    out = [text for bit, text in REASONS.items() if code & bit]
    if unknown:
        out.append(f"unknown reason bits {unknown:#x}")
    return out


def reason_counts(codes) -> dict:
    """Reason codes (K,) -> {reason text: number of candidates} (reasons that occur only)."""
    codes = np.asarray(codes, dtype=np.int64).reshape(-1)
    return {text: int(np.count_nonzero(codes & bit)) for bit, text in REASONS.items() if np.any(codes & bit)}


def check_finite_result(stage: str, *, batch: bool = False, **arrays) -> None:
    """Raise :class:`NumericalError` naming ``stage`` if a whole result is non-finite.

    Args:
      stage: name of the stage that produced the arrays (e.g. "stage 1 (batch evaluation)").
      batch: the arrays hold one value per candidate; raise only if *no* candidate is finite
        (single non-finite candidates are flagged by :func:`reason_codes` instead).
      **arrays: named results.
    """
    for name, value in arrays.items():
        value = np.asarray(value, dtype=float)
        finite = np.isfinite(value)
        if value.size == 0:
            continue
        if batch:
            per_candidate = finite.reshape(finite.shape[0], -1).all(axis=1) if finite.ndim else finite
            if not np.any(per_candidate):
                raise NumericalError(
                    f"{stage}: {name} is non-finite for every one of {np.size(per_candidate)} candidates")
        elif not np.all(finite):
            bad = int(np.size(value) - np.count_nonzero(finite))
            shown = value.tolist() if value.size <= 8 else f"{bad} of {value.size} entries"
            raise NumericalError(f"{stage}: {name} is not finite ({shown})")
