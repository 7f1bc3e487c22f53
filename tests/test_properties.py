"""Property-based tests (hypothesis) of the whole pipeline on random straight-line tasks, and
the trajectory-level singularity cases.

The straight line of every example is built here from the library's lower-level pieces with
start, end, orientation and IK reference as traced arrays, by a different route than
:func:`jaxenergy.pipeline.sample`: nested ``jax.jvp`` in time of ``ik_branch`` (the pipeline
uses second-order Taylor jets), the array forms of RNEA and the drive, the generic
manipulability (LU determinant; the pipeline uses the UR closed form) -- and
:func:`test_traced_line_equals_library_pipeline` checks it sample by sample against the
optimiser's compiled kernel. One compilation (fixed duration, ramp and dt) serves every
example. Per example it returns the exact time series, metrics and feasibility report
(:mod:`jaxenergy.limits`), the smoothed energy and the limit penalty with their gradients with
respect to the profile parameters, and the IK solution tracked sample by sample
(``ik.track_branches``).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from references import paper_drawn_vectorized, paper_link_torques, paper_trapezoid

from jaxenergy import ik as ik_mod
from jaxenergy.dynamics import rnea
from jaxenergy.electrical import EnergyOptions, current, drawn_power, voltage
from jaxenergy.metrics import metrics_from_series
from jaxenergy.grid import trapezoid
from jaxenergy.pipeline import Sample, motor_state_at
from jaxenergy.kinematics import fk, manipulability
from jaxenergy.limits import (
    LIMIT_VIOLATION, NONFINITE_ENERGY, NONPHYSICAL, describe_reasons, feasible, limit_penalty, limit_summary,
    reason_codes)
from jaxenergy.path import trapezoidal_law
from jaxenergy import profiles as prof
from jaxenergy.profiles import get_profile
from jaxenergy.robot import ur5
from jaxenergy.rotation import rpy_to_matrix
from jaxenergy.taskfile import paper_tc1

ROBOT = ur5()
KIND = "poly5"                                # [pitch0, pitch_f, yaw0, yaw_f]
FREE = ("pitch", "yaw")
BOUND = math.pi / 9                           # +/- 20 deg around the nominal (paper)
SHOULDER = np.array([0.0, 0.0, float(ROBOT.dh_d[0])])
SMOOTH = EnergyOptions().smooth()             # softplus 1 W, tanh sign 1e-3 rad/s
MIN_M_REGULAR = 5e-3                          # property examples: stay off singularities [m^3]
# The time grid of every example is test case 1's (T = 0.75 s, 0.15 s ramps, 751 samples):
# one compiled shape, and the cross-check with the library reuses the optimiser kernel that
# test_limits.py and test_optimize.py compile for test case 1.
GRID_TASK = paper_tc1()
DURATION, RAMP, DT = GRID_TASK.duration, GRID_TASK.ramp, GRID_TASK.dt


def _rpy_fn(roll, params):
    """Orientation t -> [roll, pitch, yaw]: constant roll, the library's poly5 on pitch and yaw."""
    angle = get_profile(KIND).angle
    return lambda t: jnp.stack([roll + 0.0 * t, angle(GRID_TASK, params[0:2], t), angle(GRID_TASK, params[2:4], t)])


def _line_sample(robot, start, end, rpy_fn, branch, q_ref, t, options):
    """:func:`jaxenergy.metrics.sample` on the straight line start -> end (traced points)."""

    def pose(s):
        p = start + trapezoidal_law(s, DURATION, RAMP) * (end - start)
        return rpy_to_matrix(rpy_fn(s)), p

    def q_of_t(s):
        q, _ = ik_mod.ik_branch(robot, *pose(s), branch)
        return ik_mod.unwrap_near(q, q_ref)

    def q_and_qd(s):
        return jax.jvp(q_of_t, (s,), (jnp.ones_like(s),))

    (q, qd), (_, qdd) = jax.jvp(q_and_qd, (t,), (jnp.ones_like(t),))
    _, valid = ik_mod.ik_branch(robot, *pose(t), branch)
    ms = motor_state_at(robot, q, qd, qdd, options)
    i_m = current(robot, ms.tau_m)
    return Sample(rpy_fn(t), q, qd, qdd, rnea(robot, q, qd, qdd), ms.tau_m, i_m, voltage(robot, i_m, qd), ms.power,
                  drawn_power(ms.power, options), manipulability(robot, q), valid)


def _line_samples(robot, start, end, rpy_fn, q_ref, options=EnergyOptions()):
    """Time grid, branch (nearest q_ref at t = 0, as ``select_branch``) and Sample series."""
    t = jnp.linspace(0.0, DURATION, GRID_TASK.samples)
    p0 = start + trapezoidal_law(t[0], DURATION, RAMP) * (end - start)
    sol = ik_mod.ik(robot, rpy_to_matrix(rpy_fn(t[0])), p0)
    branch = jnp.asarray(ik_mod.BRANCHES, dtype=t.dtype)[ik_mod.nearest_branch(sol.q, sol.valid, q_ref)]
    s = jax.vmap(lambda ti: _line_sample(robot, start, end, rpy_fn, branch, q_ref, ti, options))(t)
    return t, branch, s


@jax.jit
def start_configuration(robot, start, end, nominal, params, k):
    """q of IK branch k at the start pose (the IK reference that makes the path start on k)."""
    rpy_fn = _rpy_fn(nominal[0], params)
    return ik_mod.ik(robot, rpy_to_matrix(rpy_fn(jnp.zeros(()))), start).q[k]


@jax.jit
def pipeline(robot, start, end, nominal, params, q_ref):
    """Everything the forward properties check, for one line task and one parameter vector."""
    rpy_fn = _rpy_fn(nominal[0], params)
    t, branch, s = _line_samples(robot, start, end, rpy_fn, q_ref)
    metrics = metrics_from_series(GRID_TASK, branch, s)
    summary = limit_summary(robot, t, s)
    R, p = jax.vmap(lambda ti: (rpy_to_matrix(rpy_fn(ti)), start + trapezoidal_law(ti, DURATION, RAMP) * (end - start)))(t)
    sol = jax.vmap(lambda a, b: ik_mod.ik(robot, a, b))(R, p)
    q_track, valid_track, index_track = ik_mod.track_branches(sol.q, sol.valid, s.q[0])
    branch_index = jnp.argmax(jnp.all(jnp.asarray(ik_mod.BRANCHES, dtype=branch.dtype) == branch[None, :], axis=1))
    return dict(t=t, s=s, metrics=metrics, summary=summary, q_track=q_track, valid_track=valid_track,
                index_track=index_track, branch_index=branch_index, penalty=limit_penalty(robot, s, 1.0),
                code=reason_codes(metrics, None, summary))


@jax.jit
def gradients(robot, start, end, nominal, params, q_ref):
    """Smoothed energy and limit penalty (2,) and their Jacobian (2, 4) wrt the profile parameters.

    Reverse mode through the nested-jvp IK, RNEA, drive and softplus power: the expensive
    compilation of this module (45-190 s on the 2-core CPU), hence only in slow tests.
    """
    def objectives(p):   # smoothed energy (the optimiser's objective) and the limit penalty
        _, _, ss = _line_samples(robot, start, end, _rpy_fn(nominal[0], p), q_ref, SMOOTH)
        return jnp.stack([trapezoid(ss.drawn, GRID_TASK.step), limit_penalty(robot, ss, 1.0)])

    return objectives(params), jax.jacrev(objectives)(params)


def run(start, end, nominal, params, k=0, grad=False):
    args = [jnp.asarray(x, dtype=float) for x in (start, end, nominal, params)]
    q_ref = start_configuration(ROBOT, *args, jnp.asarray(k))
    out = pipeline(ROBOT, *args, q_ref)
    out["q_ref"] = q_ref
    if grad:
        out["values"], out["jac"] = gradients(ROBOT, *args, q_ref)
        out["code"] = reason_codes(out["metrics"], out["jac"], out["summary"])
    return jax.tree_util.tree_map(np.asarray, out)


fk_batch = jax.jit(jax.vmap(fk, in_axes=(None, 0)))


def trapezoidal_s(t):
    """Normalised arc length of the trapezoidal speed law (numpy, for the FK check)."""
    v = 1.0 / (DURATION - RAMP)
    return np.where(t < RAMP, 0.5 * v / RAMP * t**2,
                    np.where(t <= DURATION - RAMP, v * (t - 0.5 * RAMP), 1.0 - 0.5 * v / RAMP * (DURATION - t) ** 2))


@pytest.mark.slow  # ~30 s: the harness's own check against the optimiser's kernel (the properties themselves stay default)
def test_traced_line_equals_library_pipeline():
    """The traced line of these tests is the library's pipeline: same series on test case 1
    (nominal orientation) as the optimiser's compiled kernel (``Evaluator.exact_series``)."""
    from jaxenergy import optimizer as O

    task = GRID_TASK
    opt = O.OptimizerOptions()
    ev = O.evaluator(ROBOT, task, EnergyOptions(), opt)
    padded = prof.pad_params(task, "constant", prof.nominal_params(task, "constant"))[None]
    fig, lib = ev.exact_series(np.full(1, prof.family_index("constant")), padded)
    pitch, yaw = task.nominal[1], task.nominal[2]
    out = pipeline(ROBOT, jnp.asarray(task.start), jnp.asarray(task.end), jnp.asarray(task.nominal),
                   jnp.asarray([pitch, pitch, yaw, yaw]), jnp.asarray(task.ik_reference))
    assert bool(out["metrics"].valid) and np.asarray(lib.valid).all()
    np.testing.assert_array_equal(np.asarray(out["metrics"].ik_start), [1, 1, 1])
    for name, atol in (("q", 1e-12), ("qd", 1e-10), ("tau_m", 1e-10), ("power", 1e-9), ("drawn", 1e-9),
                       ("manipulability", 1e-14)):
        np.testing.assert_allclose(np.asarray(getattr(out["s"], name)), np.asarray(getattr(lib, name))[0],
                                   atol=atol, rtol=1e-12, err_msg=name)
    # the figures: the library's (its own reduction), and the measured baseline of test case 1
    assert float(out["metrics"].energy) == pytest.approx(float(fig.energy[0]), rel=1e-12)
    assert float(out["metrics"].manipulability_index) == pytest.approx(float(fig.manipulability_index[0]), rel=1e-12)
    assert 82.1 < float(out["metrics"].energy) < 82.3 and abs(float(out["metrics"].manipulability_index) - 0.04766) < 1e-4


def rpy_from_matrix(R):
    """[roll, pitch, yaw] of R = Rx(yaw) Ry(pitch) Rz(roll) (jaxenergy.rotation convention)."""
    R = np.asarray(R)
    return np.array([math.atan2(-R[0, 1], R[0, 0]), math.asin(np.clip(R[0, 2], -1, 1)),
                     math.atan2(-R[1, 2], R[2, 2])])


# ---------------------------------------------------------------------------------------
# Independent (numpy) recomputation of the feasibility report from the time series.


def numpy_report(robot, t, s):
    """Per check: per-joint peak ratio, index of the worst joint, time of its peak, ok."""
    q = np.unwrap(s.q, axis=0)
    mid = 0.5 * (np.asarray(robot.q_max) + np.asarray(robot.q_min))
    half = 0.5 * (np.asarray(robot.q_max) - np.asarray(robot.q_min))
    n_eta = np.asarray(robot.gear_ratio) * np.asarray(robot.reducer_eta)
    series = {
        "position": np.abs(q - mid) / half,
        "speed": np.abs(s.qd) / np.asarray(robot.qd_max),
        "torque_peak": n_eta * np.abs(s.tau_m) / np.asarray(robot.tau_peak),
    }
    out = {}
    for name, r in series.items():
        per = r.max(axis=0)
        j = int(per.argmax())
        out[name] = (per, j, float(t[r[:, j].argmax()]), bool(per.max() <= 1))
    rms = np.sqrt(np.trapezoid(s.tau_m**2, t, axis=0) / (t[-1] - t[0])) / np.asarray(robot.tau_cont)
    out["torque_rms"] = (rms, int(rms.argmax()), float(t[-1]), bool(rms.max() <= 1))
    return out


def numpy_physical(robot, t, s):
    """The physical check of docs/model.md ("Singular and non-physical motions") in NumPy: every
    sampled and between-sample speed and torque within 10 x the drive's ratings, m >= 1e-9, and no
    V-shaped minimum of m (relative second difference above 1)."""
    h = t[1] - t[0]
    n_eta = np.asarray(robot.gear_ratio) * np.asarray(robot.reducer_eta)
    speed_max = 10 * np.asarray(robot.qd_max)
    torque_max = 10 * np.maximum(np.asarray(robot.tau_peak), n_eta * np.asarray(robot.tau_cont))
    inertia = np.asarray(robot.reducer_eta) * (np.asarray(robot.motor_Jm) + np.asarray(robot.reducer_Jr)) \
        * np.asarray(robot.gear_ratio) ** 2
    m = s.manipulability
    with np.errstate(divide="ignore", invalid="ignore"):
        vee = np.where((m[1:-1] <= m[:-2]) & (m[1:-1] <= m[2:]), (m[:-2] + m[2:] - 2 * m[1:-1]) / m[1:-1], 0.0)
    return bool((np.abs(s.qd) <= speed_max).all() and (np.abs(np.diff(np.unwrap(s.q, axis=0), axis=0)) / h <= speed_max).all()
                and (n_eta * np.abs(s.tau_m) <= torque_max).all()
                and (inertia * np.abs(np.diff(s.qd, axis=0)) / h <= torque_max).all()
                and (m >= 1e-9).all() and (vee <= 1.0).all())


def assert_report_consistent(robot, t, s, summary):
    ref = numpy_report(robot, t, s)
    for name, (per, j, time, ok) in ref.items():
        c = getattr(summary, name)
        np.testing.assert_allclose(c.per_joint_ratio, per, rtol=1e-12, atol=1e-14, err_msg=name)
        # ties (joints 1 and 5 of test-case 1 move at equal speeds) may pick either joint
        assert per[int(c.joint)] == pytest.approx(per[j], rel=1e-12), name
        if int(c.joint) == j:
            assert float(c.time) == pytest.approx(time, abs=1e-12), name
        assert bool(c.ok) == ok, name
    assert bool(summary.physical.ok) == numpy_physical(robot, t, s)
    assert bool(feasible(summary)) == (all(v[3] for v in ref.values()) and bool(summary.physical.ok))
    m = s.manipulability
    assert float(summary.singularity.min) == pytest.approx(m.min(), rel=1e-12)
    assert float(summary.singularity.time) == pytest.approx(t[m.argmin()], abs=1e-12)


# ---------------------------------------------------------------------------------------
# Random reachable straight-line tasks.


def _unit(azimuth, elevation):
    return np.array([math.cos(elevation) * math.cos(azimuth), math.cos(elevation) * math.sin(azimuth),
                     math.sin(elevation)])


@st.composite
def line_tasks(draw):
    """Start and end within a shell 0.3-0.7 m from the shoulder, any nominal orientation,
    poly5 parameters within +/-20 deg of the nominal pitch and yaw, any start branch."""
    angle = st.floats(-math.pi, math.pi)
    r0, r1 = draw(st.floats(0.3, 0.7)), draw(st.floats(0.3, 0.7))
    az0 = draw(angle)
    az1 = az0 + draw(st.floats(-1.2, 1.2))
    el0, el1 = draw(st.floats(-0.7, 1.0)), draw(st.floats(-0.7, 1.0))
    start = SHOULDER + r0 * _unit(az0, el0)
    end = SHOULDER + r1 * _unit(az1, el1)
    assume(0.05 <= np.linalg.norm(end - start) <= 0.6)
    nominal = np.array([draw(angle), draw(st.floats(-math.pi / 2, math.pi / 2)), draw(angle)])
    offsets = [draw(st.floats(-BOUND, BOUND)) for _ in range(4)]
    params = np.array([nominal[1] + offsets[0], nominal[1] + offsets[1], nominal[2] + offsets[2], nominal[2] + offsets[3]])
    k = draw(st.integers(0, 7))
    return start, end, nominal, params, k


def check_properties(start, end, nominal, params, k, grad=False):
    out = run(start, end, nominal, params, k, grad)
    s, m, summary, t = out["s"], out["metrics"], out["summary"], out["t"]
    assume(bool(m.valid))                              # reachable on the chosen branch
    assume(float(m.min_manipulability) > MIN_M_REGULAR)

    # the energy is the test-side reference's (Pinocchio's RNEA and Eqs. 1-6 in NumPy on this
    # joint trajectory, tests/references.py); gradients finite
    drawn = paper_drawn_vectorized(ROBOT, s.qd, s.qdd, paper_link_torques(ROBOT, s.q, s.qd, s.qdd), EnergyOptions())
    assert float(m.energy) == pytest.approx(paper_trapezoid(t, drawn), rel=1e-10) and m.energy > 0
    assert bool(m.finite)
    if grad:
        assert np.isfinite(out["values"]).all() and out["values"][0] > 0 and out["values"][1] >= 0
        assert np.isfinite(out["jac"]).all(), out["jac"]
    # only limit bits may be set (and the physical check's: a regular line may still run a
    # joint beyond 10 x its rated speed)
    assert int(out["code"]) & ~(LIMIT_VIOLATION | NONPHYSICAL) == 0, describe_reasons(out["code"])
    for name in ("q", "qd", "qdd", "tau_m", "power"):
        assert np.isfinite(getattr(s, name)).all(), name

    # The pipeline keeps each sample within pi of the IK reference (trajectory.joint_state), so
    # a joint that travels more than pi from it shows a 2 pi step in q (qd, qdd, energy are
    # unaffected); the physical angle is q unwrapped along time, as jaxenergy.limits uses it.
    assert (np.abs(s.q - out["q_ref"][None, :]) <= math.pi + 1e-9).all()
    q = np.unwrap(s.q, axis=0)
    np.testing.assert_allclose((q - s.q) / (2 * math.pi), np.round((q - s.q) / (2 * math.pi)), atol=1e-9)
    # IK continuous along the path: |dq| bounded by qd, qdd (no branch flip)
    dq = np.abs(np.diff(q, axis=0))
    qd = np.maximum(np.abs(s.qd[1:]), np.abs(s.qd[:-1]))
    qdd = np.maximum(np.abs(s.qdd[1:]), np.abs(s.qdd[:-1]))
    bound = 1.5 * qd * DT + qdd * DT**2 + 1e-9
    assert (dq <= bound).all(), (dq - bound).max()
    # ... and equal to the solution tracked sample by sample from q(0)
    assert out["valid_track"].all()
    assert (out["index_track"] == out["branch_index"]).all(), np.unique(out["index_track"])
    np.testing.assert_allclose(out["q_track"], q, atol=1e-9, rtol=0)

    # the pipeline's tool pose is the task's: FK(q) on the path
    _, p_fk = fk_batch(ROBOT, jnp.asarray(q[::10]))
    p_line = start + (end - start) * trapezoidal_s(t[::10])[:, None]
    np.testing.assert_allclose(np.asarray(p_fk), p_line, atol=1e-9)

    # feasibility report consistent with the series, and with the penalty (zero iff feasible)
    assert_report_consistent(ROBOT, t, s, summary)
    within = all(bool(getattr(summary, c).ok) for c in ("position", "speed", "torque_peak", "torque_rms"))
    assert (float(out["penalty"]) == 0.0) == within, (float(out["penalty"]), summary)
    assert ((int(out["code"]) & LIMIT_VIOLATION) == 0) == within
    assert ((int(out["code"]) & NONPHYSICAL) == 0) == bool(summary.physical.ok)
    assert bool(feasible(summary)) == (within and bool(summary.physical.ok))
    return out


SETTINGS = dict(deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow])


@settings(max_examples=25, **SETTINGS)
@given(line_tasks())
def test_random_line_tasks(case):
    check_properties(*case)


@pytest.mark.slow
@settings(max_examples=25, **SETTINGS)
@given(line_tasks())
def test_random_line_tasks_gradients(case):
    """Smoothed energy and limit penalty have finite gradients wrt the profile parameters."""
    check_properties(*case, grad=True)


@pytest.mark.slow
@settings(max_examples=400, **SETTINGS)
@given(line_tasks())
def test_random_line_tasks_many(case):
    check_properties(*case, grad=True)


def test_random_tasks_are_mostly_reachable():
    """The generator is not vacuous: most of a fixed sample of its tasks pass the assumptions."""
    rng = np.random.default_rng(1)
    passed = 0
    for _ in range(12):
        r0, r1 = rng.uniform(0.3, 0.7, 2)
        az0 = rng.uniform(-math.pi, math.pi)
        start = SHOULDER + r0 * _unit(az0, rng.uniform(-0.7, 1.0))
        end = SHOULDER + r1 * _unit(az0 + rng.uniform(-1.2, 1.2), rng.uniform(-0.7, 1.0))
        nominal = np.array([rng.uniform(-math.pi, math.pi), rng.uniform(-1.5, 1.5), rng.uniform(-math.pi, math.pi)])
        out = run(start, end, nominal, [nominal[1], nominal[1], nominal[2], nominal[2]], int(rng.integers(8)))
        passed += bool(out["metrics"].valid) and float(out["metrics"].min_manipulability) > MIN_M_REGULAR
    assert passed >= 4, passed


# ---------------------------------------------------------------------------------------
# Trajectory-level singularities: paths through and near the wrist, elbow and shoulder
# singularities keep values and gradients finite, and the report gives the time. A path
# through the wrist or shoulder singularity, or so near one that a joint runs beyond 10 x its
# rated speed, is singular / non-physical (jaxenergy.limits.physical_summary, docs/model.md):
# infeasible, whatever its finite energy.


def _rot_about(axis, angle):
    axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def singular_line(case: str, offset: float):
    """(start, end, nominal rpy, branch k) of a line through/near a singular configuration.

    wrist: theta5 = 0 at mid-path; the path moves the wrist centre tangentially (theta1 and
      hence theta5 sweep through 0); ``offset`` tilts the tool axis out of the horizontal,
      so |sin theta5| >= sin(offset) everywhere.
    elbow: the path ends with the arm nearly stretched, theta3 = ``offset`` (> 0).
    shoulder: the wrist centre passes at ``offset`` [m] (horizontally, in the frame-1 plane)
      from the cylinder r = |d4| around the base axis, tangentially, at mid-path.
    """
    if case == "wrist":
        q = np.array([0.3, -1.2, 1.4, -0.3, 0.0, 0.5])
    elif case == "elbow":
        q = np.array([0.3, -0.6, offset, -0.4, 1.2, 0.5])
    else:
        a2, a3, d5 = (float(v) for v in (ROBOT.dh_a[1], ROBOT.dh_a[2], ROBOT.dh_d[4]))
        q2, q3 = -1.2, -0.77       # a2 c2 + a3 c23 ~ 0: wrist centre above the shoulder, elbow bent
        q234 = math.asin((offset - a2 * math.cos(q2) - a3 * math.cos(q2 + q3)) / d5)
        q = np.array([0.4, q2, q3, q234 - q2 - q3, 1.1, 0.3])
    R, p = (np.asarray(x) for x in fk(ROBOT, jnp.asarray(q)))
    p5 = p - float(ROBOT.dh_d[5]) * R[:, 2]
    tangent = np.array([-p5[1], p5[0], 0.0]) / math.hypot(p5[0], p5[1])
    if case == "wrist":
        R = _rot_about(np.cross(R[:, 2], [0, 0, 1.0]), offset) @ R
        start, end = p - 0.1 * tangent, p + 0.1 * tangent
    elif case == "elbow":
        o2 = np.array([0.0, 0.0, float(ROBOT.dh_d[0])])
        inward = (o2 - p5) / np.linalg.norm(o2 - p5)
        start, end = p + 0.15 * inward, p
    else:
        start, end = p - 0.08 * tangent, p + 0.08 * tangent
    sol = ik_mod.ik(ROBOT, jnp.asarray(R), jnp.asarray(p))
    k = int(np.argmin(np.abs(np.asarray(ik_mod.wrap_to_pi(sol.q - q[None]))).max(axis=1)))
    return start, end, rpy_from_matrix(R), k


SINGULAR_CASES = [("wrist", 0.0), ("wrist", 0.02), ("elbow", 0.03), ("shoulder", 0.0), ("shoulder", 0.004)]
# measured: through the wrist (joint 5's torque 7e14 Nm on the sample at the singularity) and
# the shoulder (m = 1e-18 there) the motion is singular; 4 mm from the shoulder cylinder and
# 0.05 rad from the wrist singularity joint 4 runs at 58 rad/s (18.5 x its rating); 0.02 rad
# of tilt from the wrist singularity leaves 29.8 rad/s (9.5 x), and the elbow case 0.19 of a
# ceiling: physical (beyond the rated limits, reported as such)
SINGULAR_PHYSICAL = {("wrist", 0.0): False, ("wrist", 0.02): True, ("elbow", 0.03): True, ("shoulder", 0.0): False,
                     ("shoulder", 0.004): False}


def check_singular_case(case, offset, grad=False):
    start, end, nominal, k = singular_line(case, offset)
    params = [nominal[1], nominal[1], nominal[2], nominal[2]]   # the constant orientation of the line
    out = run(start, end, nominal, params, k, grad)
    s, m, summary, t = out["s"], out["metrics"], out["summary"], out["t"]
    assert bool(m.valid), case
    assert int(out["branch_index"]) == k
    assert np.isfinite(m.energy) and m.energy > 0
    for name in ("q", "qd", "qdd", "tau_m", "power", "manipulability"):
        assert np.isfinite(getattr(s, name)).all(), name
    if grad:
        assert np.isfinite(out["values"]).all() and np.isfinite(out["jac"]).all(), out["jac"]
    assert int(out["code"]) & ~(LIMIT_VIOLATION | NONPHYSICAL) == 0, describe_reasons(out["code"])
    assert bool(summary.physical.ok) == SINGULAR_PHYSICAL[(case, offset)], summary.physical
    assert bool(int(out["code"]) & NONPHYSICAL) == (not SINGULAR_PHYSICAL[(case, offset)])

    # the report finds the singularity and its time (independently: numpy on the series)
    mm = s.manipulability
    sing = summary.singularity
    assert bool(sing.below) and not bool(sing.ok)
    assert float(sing.min) == pytest.approx(mm.min(), rel=1e-12) and float(sing.min) < 0.005
    assert float(sing.time) == pytest.approx(t[mm.argmin()], abs=1e-12)
    assert float(sing.first_time) == pytest.approx(t[np.flatnonzero(mm < float(sing.threshold))[0]], abs=1e-12)
    expected_time = {"wrist": 0.5 * DURATION, "shoulder": 0.5 * DURATION, "elbow": DURATION}[case]
    assert abs(float(sing.time) - expected_time) <= 0.05 * DURATION, (case, float(sing.time))
    if offset == 0.0 and case != "elbow":   # through the singularity: the physical report names its time
        assert abs(float(summary.physical.time) - expected_time) <= 2 * DT, summary.physical
    assert_report_consistent(ROBOT, t, s, summary)


@pytest.mark.parametrize("case,offset", SINGULAR_CASES)
def test_paths_near_singularities_are_finite_and_reported(case, offset):
    check_singular_case(case, offset)


@pytest.mark.slow
@pytest.mark.parametrize("case,offset", SINGULAR_CASES)
def test_paths_near_singularities_have_finite_gradients(case, offset):
    """Reverse-mode gradients of the smoothed energy and penalty through the singular paths."""
    check_singular_case(case, offset, grad=True)


def test_nan_parameter_marks_candidate_with_reasons():
    """A NaN in the parameters propagates to a non-finite energy that reason_codes flags."""
    start, end, nominal, k = singular_line("wrist", 0.3)
    out = run(start, end, nominal, [math.nan, nominal[1], nominal[2], nominal[2]], k)
    code = int(out["code"])
    assert code & NONFINITE_ENERGY, describe_reasons(code)
    assert "non-finite energy" in describe_reasons(code)
    assert not bool(feasible(out["summary"]))          # NaN series never pass a limit check
    assert not bool(out["metrics"].finite)
