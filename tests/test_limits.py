"""Feasibility report (jaxenergy.limits): limits against numpy on time series, penalty,
reason codes, finite-result errors, the CLI's ``limits`` key."""

from __future__ import annotations

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxenergy import api
from jaxenergy import limits as L
from jaxenergy import results
from jaxenergy.api import evaluate, time_series
from jaxenergy.electrical import EnergyOptions
from jaxenergy.errors import NumericalError
from jaxenergy.record import figures
from jaxenergy.ik import wrap_to_pi
from jaxenergy.pipeline import Sample
from jaxenergy.robot import ur5
from jaxenergy.taskfile import paper_tc1
from references import paper_grid, paper_link_torques, paper_series, path_joint_rates

ROBOT = ur5()
summary_jit = jax.jit(L.limit_summary)
penalty_jit = jax.jit(L.limit_penalty, static_argnames=("margin",))


def synthetic_series(t, q=None, qd=None, tau_m=None, m=None):
    """A Sample time series (N, 6) with the given fields, zeros elsewhere."""
    n = len(t)
    z = np.zeros((n, 6))
    return Sample(rpy=np.zeros((n, 3)), q=z if q is None else q, qd=z if qd is None else qd, qdd=z, tau_link=z,
                  tau_m=z if tau_m is None else tau_m, current=z, voltage=z, power=z, drawn=np.zeros(n),
                  manipulability=np.full(n, 0.05) if m is None else m, valid=np.ones(n, dtype=bool))


def as_jnp(tree):
    return jax.tree_util.tree_map(jnp.asarray, tree)


@pytest.fixture(scope="module")
def tc1():
    """Test-case 1 as the paper specifies it (nominal orientation): t, series (numpy), summary.

    The series comes from the optimiser's compiled kernel (``Evaluator.exact_series``, the
    same per-sample pipeline as ``api.time_series``; its compilation is shared with the
    optimiser tests), the CLI test below checks the ``api.evaluate(..., limits=True)`` path
    against it.
    """
    from jaxenergy import optimizer as O
    from jaxenergy import profiles as prof

    task = paper_tc1()
    opt = O.OptimizerOptions()
    ev = O.evaluator(ROBOT, task, O.EnergyOptions(), opt)
    padded = prof.pad_params(task, "constant", prof.nominal_params(task, "constant"))[None]
    _, st = ev.exact_series(np.full(1, prof.family_index("constant")), padded)
    s = synthetic_series(np.zeros(task.samples))._replace(
        q=st.q[0], qd=st.qd[0], tau_m=st.tau_m[0], manipulability=st.manipulability[0], power=st.power[0],
        drawn=st.drawn[0], valid=st.valid[0])
    t = np.linspace(0.0, task.duration, task.samples)
    summary = summary_jit(ROBOT, t, as_jnp(s))
    return task, t, s, summary


@pytest.fixture(scope="module")
def tc1_reference():
    """Independent peak joint speeds and peak joint torques of test case 1 (tests/references.py).

    Joint speeds and accelerations solve J(q) qd = [v; 0] and J(q) qdd = [a; 0] - J' qd with
    the tool's trapezoidal speed law (v, a) and Pinocchio's tool Jacobian at the library's
    joint angles (public ``api.time_series``; that compile is shared with
    tests/test_paper_tasks.py), not the AD derivatives; motor torques from Pinocchio's rnea
    and Eq. 1 written from the paper; joint torque n eta |tau_m| (docs/model.md, limits).
    """
    task = paper_tc1()
    _, _, s = jax.device_get(time_series(ROBOT, jnp.zeros(0), task, "none"))
    q = np.asarray(s.q)
    qd, qdd = path_joint_rates(ROBOT, task, paper_grid(task), q)
    tau_m = paper_series(ROBOT, qd, qdd, paper_link_torques(ROBOT, q, qd, qdd), EnergyOptions())["tau_m"]
    n_eta = np.asarray(ROBOT.gear_ratio) * np.asarray(ROBOT.reducer_eta)
    return {"speed_peak": np.abs(qd).max(axis=0), "torque_peak": (n_eta * np.abs(tau_m)).max(axis=0)}


# ---------------------------------------------------------------------------------------
# Test-case 1: the joint speed limit (pi rad/s) is exceeded on joints 1, 3 and 5.


def test_tc1_exceeds_speed_limit_on_joints_1_3_5(tc1, tc1_reference):
    task, t, s, summary = tc1
    speed = np.abs(s.qd)                                   # direct numpy on the series
    per_joint = speed.max(axis=0)
    assert np.flatnonzero(per_joint > math.pi).tolist() == [0, 2, 4]
    # every joint's peak equals the independent one (tc1_reference: the tool's speed law
    # through Pinocchio's Jacobian; measured agreement 3e-15 rad/s): joints 1 and 5 peak at
    # 4.06 rad/s (equal: theta5 = pi - |theta1| with the tool axis horizontal), joint 3 at
    # 3.82 rad/s; joints 2, 4 within the limit, joint 6 still
    ref = tc1_reference["speed_peak"]
    np.testing.assert_allclose(per_joint, ref, rtol=1e-10, atol=1e-12)
    assert per_joint[4] == pytest.approx(per_joint[0], rel=1e-9)
    # independent of the AD joint speeds: differences of q on the 1 ms grid, which differ
    # from the sampled qd by at most max|qdd| dt / 2 ~ max|delta qd| / 2 (at the ramp ends)
    fd = np.abs(np.diff(s.q, axis=0) / task.step).max(axis=0)
    tol = np.abs(np.diff(s.qd, axis=0)).max(axis=0) + 1e-9
    assert (np.abs(fd - per_joint) <= tol).all(), (fd - per_joint, tol)
    assert np.flatnonzero(fd > math.pi).tolist() == [0, 2, 4]

    c = summary.speed
    assert not bool(c.ok) and not bool(L.feasible(summary))
    np.testing.assert_allclose(c.per_joint, per_joint, rtol=1e-12)
    np.testing.assert_allclose(c.per_joint_ratio, per_joint / math.pi, rtol=1e-12)
    j = int(c.joint)
    assert j in (0, 4)
    assert float(c.peak) == pytest.approx(per_joint[j], rel=1e-12)
    assert float(c.limit) == pytest.approx(math.pi)
    assert float(c.time) == pytest.approx(t[speed[:, j].argmax()], abs=1e-12)
    assert 0.15 < float(c.time) < 0.6                       # in the cruise phase of the line

    report = results.limits_report_dict(summary)
    d = report["joint_speed"]
    assert d["ok"] is False and d["violating_joints"] == [1, 3, 5] and d["worst_joint"] in (1, 5)
    assert d["peak"] == pytest.approx(ref.max(), rel=1e-10) and d["limit"] == pytest.approx(math.pi)
    assert report["all_ok"] is False
    json.dumps(report, allow_nan=False)                    # strict JSON
    text = results.format_limits(report)
    assert "OVER joint speed" in text and f"joints 1: {ref[0]:.3f}, 3: {ref[2]:.3f}, 5: {ref[4]:.3f}" in text


def test_tc1_position_torque_rms_against_numpy(tc1, tc1_reference):
    task, t, s, summary = tc1
    # position: within +/-2 pi, the worst is joint 6 held at -pi (ratio 1/2)
    q = np.unwrap(s.q, axis=0)
    np.testing.assert_allclose(summary.position.per_joint_ratio, np.abs(q).max(axis=0) / (2 * math.pi), rtol=1e-12)
    assert bool(summary.position.ok)
    # peak joint torque: n eta |tau_m| (motor torque at the joint) vs 150 / 28 Nm
    tau_joint = 100.0 * 0.75 * np.abs(s.tau_m)
    np.testing.assert_allclose(summary.torque_peak.per_joint, tau_joint.max(axis=0), rtol=1e-12)
    limits = np.array([150.0, 150.0, 150.0, 28.0, 28.0, 28.0])
    ratio = tau_joint.max(axis=0) / limits
    j = int(ratio.argmax())
    assert int(summary.torque_peak.joint) == j == 1               # joint 2 (shoulder), ~106.6 Nm
    # every joint's peak equals the independent one (Pinocchio rnea + Eq. 1 on the speed-law
    # joint rates; measured agreement 1e-13 Nm); atol for the still joint 6 (1e-15 Nm)
    np.testing.assert_allclose(summary.torque_peak.per_joint, tc1_reference["torque_peak"], rtol=1e-10, atol=1e-10)
    assert float(summary.torque_peak.peak) == pytest.approx(tc1_reference["torque_peak"][1], rel=1e-10)
    assert float(summary.torque_peak.time) == pytest.approx(t[tau_joint[:, j].argmax()])
    assert bool(summary.torque_peak.ok)
    # RMS motor torque over the motion vs T_cs (Table 3)
    rms = np.sqrt(np.trapezoid(s.tau_m**2, t, axis=0) / task.duration)
    np.testing.assert_allclose(summary.torque_rms.per_joint, rms, rtol=1e-12)
    np.testing.assert_allclose(summary.torque_rms.per_joint_ratio, rms / np.array([2.87] * 3 + [1.41] * 3), rtol=1e-12)
    assert int(summary.torque_rms.joint) == int((rms / np.array([2.87] * 3 + [1.41] * 3)).argmax())
    assert bool(summary.torque_rms.ok)
    # singularity: the minimum manipulability and its time
    assert float(summary.singularity.min) == pytest.approx(s.manipulability.min(), rel=1e-12)
    assert float(summary.singularity.time) == pytest.approx(t[s.manipulability.argmin()])
    assert not bool(summary.singularity.below)


def test_tc1_penalty_positive_with_finite_gradient_and_matches_numpy(tc1):
    _, t, s, summary = tc1
    series = as_jnp(s)
    value = float(penalty_jit(ROBOT, series, 1.0))
    r = np.abs(s.qd) / math.pi                              # only the speed limit is violated
    h = np.maximum(r - 1.0, 0.0) ** 2
    expected = np.sum((h.sum(axis=0) - 0.5 * (h[0] + h[-1])) / (len(t) - 1))
    assert value == pytest.approx(expected, rel=1e-12) and value > 0
    g = np.asarray(jax.jit(jax.grad(lambda qd: L.limit_penalty(ROBOT, series._replace(qd=qd), 1.0)))(series.qd))
    assert np.isfinite(g).all() and np.abs(g).max() > 0
    # only the violating joints (1, 3, 5) carry gradient
    assert np.flatnonzero(np.abs(g).max(axis=0) > 0).tolist() == [0, 2, 4]


# ---------------------------------------------------------------------------------------
# Synthetic trajectories with known answers.


def test_position_limits_on_unwrapped_synthetic_trajectory():
    t = np.linspace(0.0, 2.0, 201)
    q_true = np.zeros((201, 6))
    q_true[:, 0] = 3.5 * t          # 0 -> 7 rad: beyond +2 pi (6.283) after t = 1.795 s
    q_true[:, 1] = -3.25 * t        # 0 -> -6.5 rad: beyond -2 pi
    q_true[:, 2] = 1.0 + 2.0 * np.sin(3.0 * t)
    q_stored = np.asarray(wrap_to_pi(jnp.asarray(q_true)))   # as a pipeline that wraps would store it
    assert np.abs(q_stored).max() <= math.pi + 1e-12
    summary = summary_jit(ROBOT, jnp.asarray(t), as_jnp(synthetic_series(t, q=q_stored)))
    c = summary.position
    assert not bool(c.ok)
    assert int(c.joint) == 0
    assert float(c.peak) == pytest.approx(7.0, abs=1e-12)
    assert float(c.limit) == pytest.approx(2 * math.pi)
    assert float(c.time) == pytest.approx(2.0)
    np.testing.assert_allclose(c.per_joint[:3], [7.0, -6.5, q_true[:, 2].max()], atol=1e-12)
    np.testing.assert_allclose(c.per_joint_ratio[:2], [7.0 / (2 * math.pi), 6.5 / (2 * math.pi)], rtol=1e-12)
    d = results.limits_report_dict(summary)["joint_position"]
    assert d["violating_joints"] == [1, 2] and d["worst_joint"] == 1
    # within the limits: the same motion scaled down is ok, and its penalty is exactly 0
    ok = summary_jit(ROBOT, jnp.asarray(t), as_jnp(synthetic_series(t, q=0.85 * q_true)))
    assert bool(ok.position.ok) and bool(L.feasible(ok))
    assert float(penalty_jit(ROBOT, as_jnp(synthetic_series(t, q=0.85 * q_true)), 10.0)) == 0.0


def test_torque_peak_and_rms_on_sinusoids():
    t = np.linspace(0.0, 1.0, 1001)
    f = 2.0                                                 # two whole periods in [0, 1] s
    amp = np.array([1.0, 1.5, 0.5, 2.26, 0.2, 0.1])        # motor torque amplitudes [Nm]
    tau = amp[None, :] * np.sin(2 * math.pi * f * t)[:, None]
    summary = summary_jit(ROBOT, jnp.asarray(t), as_jnp(synthetic_series(t, tau_m=tau)))
    # RMS of a sinusoid over whole periods: A / sqrt(2) (the trapezoid rule is exact here)
    np.testing.assert_allclose(summary.torque_rms.per_joint, amp / math.sqrt(2), rtol=1e-10)
    c = summary.torque_rms
    assert int(c.joint) == 3 and not bool(c.ok)            # 2.26 / sqrt 2 = 1.598 > 1.41 Nm
    assert float(c.limit) == pytest.approx(1.41)
    # peak joint torque n eta A = 75 A; joint 4: 169.5 Nm > 28 Nm at t = 1 / (4 f)
    p = summary.torque_peak
    np.testing.assert_allclose(p.per_joint, 75.0 * amp, rtol=1e-9)
    assert int(p.joint) == 3 and not bool(p.ok)
    assert float(p.time) in (pytest.approx(0.125), pytest.approx(0.375), pytest.approx(0.625), pytest.approx(0.875))
    violating = results.limits_report_dict(summary)["joint_torque_peak"]["violating_joints"]
    assert violating == [4]                                 # joint 5: 15 Nm, joint 2: 112.5 of 150 Nm
    # penalty > 0 with a finite, nonzero gradient with respect to the torques
    series = as_jnp(synthetic_series(t, tau_m=tau))
    @jax.jit
    def penalty(tau_m):
        return L.limit_penalty(ROBOT, series._replace(tau_m=tau_m), 1.0)

    g = np.asarray(jax.jit(jax.grad(penalty))(series.tau_m))
    assert float(penalty(series.tau_m)) > 0
    assert np.isfinite(g).all() and np.abs(g[:, 3]).max() > 0
    # directional derivative against central differences
    v = np.cos(t)[:, None] * amp[None, :]
    h = 1e-6
    fd = (float(penalty(series.tau_m + h * v)) - float(penalty(series.tau_m - h * v))) / (2 * h)
    assert float(np.sum(g * v)) == pytest.approx(fd, rel=1e-6)


def test_numpy_penalty_on_weighted_batches_equals_traced(tc1):
    """The optimiser's NumPy form on padded, weighted batches = the traced per-candidate form."""
    _, t, s, _ = tc1
    series = as_jnp(s)
    ref = float(penalty_jit(ROBOT, series, 3.0, margin=0.1))
    n = len(t)
    w = np.full(n, t[1] - t[0])
    w[0] = w[-1] = 0.5 * (t[1] - t[0])
    pad = 9                                                 # padding: the last sample repeated, weight 0
    stack = lambda x: np.stack([np.concatenate([x, np.repeat(x[-1:], pad, axis=0)])] * 2)  # noqa: E731
    wp = np.stack([np.concatenate([w, np.zeros(pad)])] * 2)
    got = L.limit_penalty_weighted(ROBOT, stack(s.q), stack(s.qd), stack(s.tau_m), wp, 3.0, margin=0.1)
    assert got.shape == (2,)
    np.testing.assert_allclose(got, ref, rtol=1e-12)
    assert ref > 0


def test_penalty_zero_when_feasible_positive_with_margin():
    t = np.linspace(0.0, 1.0, 101)
    qd = np.full((101, 6), 0.97 * math.pi)                  # 97 % of the speed limit
    series = as_jnp(synthetic_series(t, qd=qd))
    assert float(penalty_jit(ROBOT, series, 100.0)) == 0.0
    g = jax.jit(jax.grad(lambda qd: L.limit_penalty(ROBOT, series._replace(qd=qd), 100.0)))(series.qd)
    assert float(jnp.abs(g).max()) == 0.0
    # a 5 % margin penalises it: 100 * 6 joints * (0.97 - 0.95)^2
    assert float(penalty_jit(ROBOT, series, 100.0, margin=0.05)) == pytest.approx(100 * 6 * 0.02**2, rel=1e-9)


def test_singularity_summary_time_and_first_crossing():
    t = np.linspace(0.0, 1.0, 101)
    m = 0.05 - 0.048 * np.exp(-((t - 0.62) / 0.05) ** 2)   # dips to 0.002 at t = 0.62
    s = jax.jit(L.singularity_summary)(jnp.asarray(t), jnp.asarray(m), 0.01)
    assert float(s.min) == pytest.approx(m.min()) and float(s.time) == pytest.approx(0.62)
    assert bool(s.below) and not bool(s.ok)
    assert float(s.first_time) == pytest.approx(t[np.flatnonzero(m < 0.01)[0]])
    never = jax.jit(L.singularity_summary)(jnp.asarray(t), jnp.asarray(m), 1e-3)
    assert not bool(never.below) and np.isnan(float(never.first_time))


def test_nan_series_fails_every_check_and_is_reported():
    t = np.linspace(0.0, 1.0, 11)
    qd = np.zeros((11, 6))
    qd[4, 2] = np.nan
    summary = summary_jit(ROBOT, jnp.asarray(t), as_jnp(synthetic_series(t, qd=qd)))
    assert not bool(summary.speed.ok) and int(summary.speed.joint) == 2
    assert float(summary.speed.time) == pytest.approx(0.4)
    d = results.limits_report_dict(summary)
    assert d["joint_speed"]["peak"] is None and d["joint_speed"]["violating_joints"] == [3]
    json.dumps(d, allow_nan=False)


# ---------------------------------------------------------------------------------------
# Reason codes and whole-result errors.


def _metrics(energy, valid, finite):
    k = len(energy)
    with np.errstate(invalid="ignore"):
        return figures(energy=np.asarray(energy), manipulability_index=np.zeros(k), inverse_manipulability=np.zeros(k),
                       min_manipulability=np.zeros(k), peak_joint_speed=np.zeros(k), peak_motor_torque=np.zeros(k),
                       valid=np.asarray(valid), finite=np.asarray(finite), physical=np.ones(k, bool),
                       q0=np.zeros((k, 6)), ik_start=np.ones((k, 3)), xp=np)


def test_reason_codes_batch():
    metrics = _metrics([10.0, np.nan, 12.0, 11.0, 9.0], [True, True, False, True, True], [True, False, True, True, False])
    grad = np.zeros((5, 4))
    grad[3, 1] = np.inf
    t = np.linspace(0.0, 1.0, 11)
    fast = np.full((11, 6), 0.5)
    fast[5, 4] = 4.0                                          # joint 5 over pi rad/s
    series = [synthetic_series(t), synthetic_series(t), synthetic_series(t), synthetic_series(t),
              synthetic_series(t, qd=fast)]
    batch = jax.tree_util.tree_map(lambda *x: jnp.stack([jnp.asarray(v) for v in x]), *series)
    summary = jax.jit(jax.vmap(L.limit_summary, in_axes=(None, None, 0)))(ROBOT, jnp.asarray(t), batch)
    codes = np.asarray(L.reason_codes(metrics, grad, summary))
    assert codes.tolist() == [0, L.NONFINITE_ENERGY, L.UNREACHABLE, L.NONFINITE_GRADIENT,
                              L.NONFINITE_SERIES | L.SPEED_LIMIT]
    assert L.describe_reasons(codes[4]) == ["non-finite motor torque or manipulability", "joint speed limit exceeded"]
    assert L.describe_reasons(0) == []
    assert L.describe_reasons(1 << 12) == ["unknown reason bits 0x1000"]
    # single candidate, traced under jit
    one = jax.tree_util.tree_map(lambda x: x[1], metrics)
    assert int(jax.jit(L.reason_codes)(one)) == L.NONFINITE_ENERGY


def test_check_finite_result_names_the_stage():
    L.check_finite_result("stage 2 (refinement)", energy=1.0, theta=np.zeros(4))
    with pytest.raises(NumericalError, match=r"^stage 2 \(refinement\): energy is not finite \(\[nan\]\)"):
        L.check_finite_result("stage 2 (refinement)", energy=np.array([np.nan]))
    with pytest.raises(NumericalError, match="theta is not finite"):
        L.check_finite_result("final evaluation", energy=1.0, theta=[0.0, np.inf])
    # batch: some non-finite candidates are fine (flagged by reason codes), all is an error
    L.check_finite_result("stage 1 (grid)", batch=True, energy=np.array([np.nan, 1.0, np.inf]))
    with pytest.raises(NumericalError, match=r"stage 1 \(grid\): energy is non-finite for every one of 3 candidates"):
        L.check_finite_result("stage 1 (grid)", batch=True, energy=np.array([np.nan, np.nan, np.inf]))


# ---------------------------------------------------------------------------------------
# Entry points: the CLI's limits key (same numbers as the time-series path) and the batch.


def test_cli_evaluate_reports_limits(tc1, capsys):
    from jaxenergy.cli import main

    _, _, _, summary = tc1
    assert main(["evaluate", "paper-tc1", "--json"]) == 3          # a rated limit exceeded (cli.EXIT_LIMITS)
    out = json.loads(capsys.readouterr().out)
    lim = out["limits"]
    assert set(lim) == {"joint_position", "joint_speed", "joint_torque_peak", "motor_torque_rms", "singularity",
                        "physical", "tool", "all_ok"}
    # the TCP's peaks: L / (T - ramp) = 1 / 0.6 m/s and that over the ramp, 1 / (0.6 * 0.15) m/s^2
    assert lim["tool"]["peak_speed_m_s"] == pytest.approx(1 / 0.6, rel=1e-12)
    assert lim["tool"]["peak_acceleration_m_s2"] == pytest.approx(1 / (0.6 * 0.15), rel=1e-12)
    assert lim["physical"]["ok"] is True and out["feasible"] is False and out["status"] == "limits"
    assert lim["all_ok"] is False and lim["joint_speed"]["violating_joints"] == [1, 3, 5]
    assert lim["joint_speed"]["peak"] == pytest.approx(float(summary.speed.peak), rel=1e-12)
    assert lim["joint_torque_peak"]["peak"] == pytest.approx(float(summary.torque_peak.peak), rel=1e-12)
    assert lim["singularity"]["threshold"] == L.SINGULARITY_THRESHOLD
    assert main(["evaluate", "paper-tc1"]) == 3
    text = capsys.readouterr().out
    assert "limits (VIOLATED)" in text and "OVER joint speed" in text


@pytest.mark.slow
def test_batch_nan_candidate_is_flagged_not_fatal():
    task = paper_tc1()
    nominal = [task.nominal[1], task.nominal[2]]
    params = jnp.asarray([nominal, [nominal[0] + 0.1, nominal[1]], [math.nan, nominal[1]]])
    metrics = api._with_limits(ROBOT, params, task, "constant")   # unvalidated: a NaN parameter passes
    summary = metrics.limits
    codes = np.asarray(L.reason_codes(metrics, None, summary))
    np.testing.assert_array_equal(np.asarray(metrics.reason), codes)   # the record's own reason
    assert codes[2] & L.NONFINITE_ENERGY and not codes[0] & L.NONFINITE and not codes[1] & L.NONFINITE
    assert codes[0] & L.SPEED_LIMIT                            # test-case 1 nominal: over pi rad/s
    L.check_finite_result("batch", batch=True, energy=metrics.energy)
    with pytest.raises(NumericalError, match="batch"):
        L.check_finite_result("batch", batch=True, energy=np.asarray(metrics.energy)[2:])


# ---------------------------------------------------------------------------------------
# The optimiser: report by default, enforce on request.


@pytest.fixture(scope="module")
def tc1_constant_default():
    from jaxenergy import optimizer as O

    return O.optimize(paper_tc1(), "constant", "energy")


def test_optimizer_reports_limits_of_the_optimum(tc1_constant_default):
    r = tc1_constant_default
    lim = r.limits
    assert r.feasible is False and lim["all_ok"] is False
    # the energy optimum of test case 1 is still over pi rad/s on joints 1, 3 and 5
    assert lim["joint_speed"]["violating_joints"] == [1, 3, 5]
    assert r.infeasible_reason.startswith("limits not enforced; the optimum violates: joint speed")
    # the report's peak speed is the optimiser's own figure (a separate NumPy reduction)
    assert lim["joint_speed"]["peak"] == pytest.approx(r.peak_joint_speed, rel=1e-12)
    assert lim["joint_speed"]["worst_joint"] == 1
    assert lim["joint_torque_peak"]["ok"] and lim["motor_torque_rms"]["ok"] and lim["joint_position"]["ok"]
    json.dumps(lim, allow_nan=False)
    # reason codes: every finalist is over the speed limit, no screening candidate was excluded
    codes = r.history["finalist_reasons"]
    assert len(codes) == len(r.history["finalists"]) and all(int(c) == L.SPEED_LIMIT for c in codes)
    assert r.history["screening_reasons"] == {}


def test_optimizer_counts_nonfinite_candidates_by_reason():
    """Candidates whose power is NaN (pitch > 0.1 rad, poisoned) are excluded and counted."""
    from jaxenergy import optimizer as O

    class Poisoned(O.Evaluator):
        def streams(self, family, params, t, task_index=None):
            st = super().streams(family, params, t, task_index)
            bad = np.asarray(params)[:, 0] > 0.1
            return st._replace(drawn=np.where(bad[:, None], np.nan, st.drawn))

    task, opt = paper_tc1(), O.OptimizerOptions(candidates=64, steps=5)
    ev = Poisoned(ROBOT, task, O.EnergyOptions(), O.EnergyOptions().smooth(opt.temperature, opt.sign_eps),
                  opt.chunk, opt.screen_samples)
    (r,) = O._optimize_task(ev, [(task, "constant", "energy")], opt, None)
    n_bad = r.stages["screening"].infeasible
    assert n_bad > 0 and r.history["screening_reasons"] == {"non-finite energy": n_bad}
    assert np.isfinite(r.energy) and r.params[0] <= 0.1 + 1e-12


def test_optimizer_enforce_without_feasible_candidate_says_so(tc1_constant_default):
    from jaxenergy import optimizer as O

    r = O.optimize(paper_tc1(), "constant", "energy", limits=L.LimitOptions(enforce=True))
    assert r.feasible is False
    assert r.infeasible_reason.startswith("no finalist satisfies the limits; the best violates: joint speed")
    assert not r.history["finalists_within_limits"].any()
    assert np.isfinite(r.energy)
    # the default run is unchanged by the limit machinery: its finalists are the n_starts starts'
    # bests, the best screening candidate and the nominal orientation (docs/model.md, "Optimiser")
    assert tc1_constant_default.stages["final"].evaluations == O.OptimizerOptions().n_starts + 2


@pytest.mark.parametrize("bad", [dict(enforce=1), dict(scale=-1.0), dict(margin=1.0), dict(singularity_threshold=math.nan)])
def test_limit_options_are_validated(bad):
    from jaxenergy.errors import JaxEnergyError

    with pytest.raises(JaxEnergyError, match="limit option"):
        L.LimitOptions(**bad)


@pytest.mark.slow
def test_optimizer_enforce_returns_a_feasible_optimum():
    """Test case 1 slowed to T = 0.95 s: the energy optimum is just over pi rad/s (joint 1),
    a few orientations are within every limit; enforcing returns one of those."""
    import dataclasses

    from jaxenergy import optimizer as O
    from jaxenergy import profiles as prof

    T = 0.95
    task = dataclasses.replace(paper_tc1(), duration=T, ramp=0.2 * T, dt=T / 750, name="tc1-slow")
    free = O.optimize(task, "constant", "energy")
    assert free.feasible is False and free.limits["joint_speed"]["violating_joints"] == [1]
    r = O.optimize(task, "constant", "energy", limits=L.LimitOptions(enforce=True))
    assert r.feasible is True and r.limits["all_ok"] and r.infeasible_reason == ""
    assert r.energy >= free.energy                              # the constraint costs energy
    # independently: the returned parameters evaluated by the public API are within the limits
    metrics = evaluate(task, "constant", r.params[None], robot=ROBOT, limits=True)
    assert bool(np.asarray(L.feasible(metrics.limits))[0]) and bool(np.asarray(metrics.feasible)[0])
    assert float(np.asarray(metrics.energy)[0]) == pytest.approx(r.energy, rel=1e-11)
    lo, hi = prof.param_bounds(task, "constant")
    assert np.all(r.params >= np.asarray(lo) - 1e-12) and np.all(r.params <= np.asarray(hi) + 1e-12)


def test_cli_optimize_json_has_limits(tc1_constant_default, capsys):
    from jaxenergy.cli import main

    assert main(["optimize", "paper-tc1", "--profile", "constant", "--json", "--quiet", "--no-cache"]) == 3
    out = json.loads(capsys.readouterr().out)
    assert out["feasible"] is False and out["limits"]["joint_speed"]["violating_joints"] == [1, 3, 5]
    assert out["limits"] == json.loads(json.dumps(tc1_constant_default.limits))
