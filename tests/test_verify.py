"""Physics check of planned motions by MuJoCo simulation (jaxenergy.simulate, jaxenergy.verify).

The default tests here use C MuJoCo (float64) for the inverse check and the rollout; the MJX
inverse check and the MJX rollouts of these rows (float64 against C MuJoCo, and float32) are in
the slow tests. The default suite's MJX rollout, of a short task, is tests/test_mjx_rollout.py.
"""

import dataclasses
import json

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from jaxenergy import results as res_mod
from jaxenergy import simulate as sim
from jaxenergy import verify as vf
from jaxenergy.electrical import EnergyOptions
from jaxenergy.errors import JaxEnergyError
from jaxenergy.mjcf import mj_model
from jaxenergy.pipeline import joint_trajectory_energy
from jaxenergy.robot import ur5
from jaxenergy.taskfile import paper_tc1, paper_tc2
from references import paper_energy, paper_grid

TC1, TC2 = paper_tc1(), paper_tc2()
# Rows of both paper tasks: nominal orientation and profiles with parameters inside the
# bounds (nominal +/- pi/9 on pitch and yaw).
ROWS = [
    {"task_spec": TC1.to_dict(), "profile": "none", "params": []},
    {"task": "paper-tc1", "profile": "poly5", "params": [0.2, -0.2, 4.9, 4.5]},
    {"task_spec": TC2.to_dict(), "profile": "none", "params": []},
    {"task": "paper-tc2", "profile": "linear", "params": [1.7, 1.4, 4.5, 5.0]},
]

# The default thresholds (jaxenergy.verify.Tolerances).
TORQUE_TOL = 1e-8       # inverse check, float64 [Nm]
TRACK_TOL = 1e-3        # [rad]
PATH_TOL = 0.5          # [mm]
ENERGY_TOL = 5e-3       # relative
# What the float64 rollout with stage-exact feedforward achieves (measured: tracking 3e-11
# rad, path 3e-8 mm, energy 4e-12 relative on these rows); the bounds leave 100x margin for
# other platforms and BLAS builds, and fail on any real modelling or timing error.
TRACK_F64 = 1e-8
PATH_F64 = 1e-5
ENERGY_F64 = 1e-9


@pytest.fixture(scope="module")
def c_results():
    """The rows verified with C MuJoCo (float64), feedforward only."""
    return vf.verify_rows(ROWS, backend="mujoco", series=True)


def _planned(rows=ROWS):
    """Plan of ROWS, grouped by task as verify_rows does (same compiled kernels)."""
    out = {}
    for task in (TC1, TC2):
        sel = [res_mod.parse_row(r) for r in rows]
        sel = [r for r in sel if r.task == task]
        kinds = tuple(sorted({r.profile for r in sel}))
        P = max(1, max(len(r.params) for r in sel))
        params = np.zeros((len(sel), P))
        for j, r in enumerate(sel):
            params[j, :len(r.params)] = r.params
        kind_index = np.array([kinds.index(r.profile) for r in sel])
        out[task.name] = jax.device_get(sim.plan(ur5(), jnp.asarray(params), jnp.asarray(kind_index), task, kinds, 1,
                                                jnp.float64))
    return out


@pytest.mark.slow  # ~16 s; the default-suite budget (the C MuJoCo rollout check stays default)
def test_inverse_check_mjx_float64():
    """mjx.inverse on every planned sample equals our joint-side torque to < 1e-8 Nm."""
    model = mj_model(ur5())
    mx = sim.mjx_model(model)
    dx = sim.make_data(mx)
    assert mx.body_mass.dtype == jnp.float64 and dx.qpos.dtype == jnp.float64  # MJX runs in float64
    for name, pl in _planned().items():
        tau_mj = sim.mjx_inverse_batch(mx, dx, pl["q"], pl["qd"], pl["qdd"])
        assert tau_mj.dtype == np.float64
        err = np.abs(tau_mj - pl["tau"]).max()
        assert err < TORQUE_TOL, (name, err)
        # the same against C MuJoCo's mj_inverse on a subsample
        tau_c = sim.mujoco_inverse_batch(model, pl["q"][:, ::25], pl["qd"][:, ::25], pl["qdd"][:, ::25])
        assert np.abs(tau_c - tau_mj[:, ::25]).max() < TORQUE_TOL
        assert np.abs(pl["tau"]).max() > 10.0  # a real load, not a trivial comparison


def test_rollout_meets_the_thresholds_on_both_tasks(c_results):
    assert {r["task"] for r in c_results} == {"paper-tc1", "paper-tc2"}
    for r in c_results:
        assert r["ok"], r
        assert r["failed"] == []
        assert r["max_torque_error_Nm"] < TORQUE_TOL
        assert r["max_tracking_error_rad"] < TRACK_TOL and r["max_tracking_error_rad"] < TRACK_F64
        assert r["max_path_deviation_mm"] < PATH_TOL and r["max_path_deviation_mm"] < PATH_F64
        assert r["max_position_error_mm"] < PATH_F64
        assert r["max_orientation_error_deg"] < 1e-6
        assert r["energy_rel_error"] < ENERGY_TOL and r["energy_rel_error"] < ENERGY_F64
        assert r["pd_torque_share"] == 0.0
        assert r["breakpoints_on_grid"] and r["timestep_s"] == pytest.approx(1e-3)


def test_rollout_moves_the_arm_along_the_line(c_results):
    """The simulated tool point really travels the task's segment (MuJoCo's site kinematics)."""
    for r, task in zip(c_results, (TC1, TC1, TC2, TC2)):
        s = r["series"]
        np.testing.assert_allclose(s["sim_tool_p"][0], task.start, atol=1e-9)
        np.testing.assert_allclose(s["sim_tool_p"][-1], task.end, atol=1e-9)
        assert np.abs(s["sim_q"][-1] - s["sim_q"][0]).max() > 0.3  # the joints move


def _rollout_row_by_row(model, seq, x0, h, kp, kd, site):
    """The reference of jaxenergy.simulate.mujoco_rollout: each row's stages in turn, one MjData
    (the stage update of the comment above simulate.RK_C, written out)."""
    data = mujoco.MjData(model)
    R, L = seq["c"].shape
    n = model.nv
    out = {k: np.zeros((R, L) + s) for k, s in (("q", (n,)), ("v", (n,)), ("qacc", (n,)), ("tau_applied", (n,)),
                                                 ("tool_p", (3,)), ("tool_R", (3, 3)))}
    for r in range(R):
        q0, v0 = x0[0][r].copy(), x0[1][r].copy()
        aq = av = kq = kv = np.zeros(n)
        for i in range(L):
            c, w = seq["c"][r, i] * h[r], seq["w"][r, i] * h[r]
            q, v = q0 + c * kq, v0 + c * kv
            u = seq["tau"][r, i] + kp * (seq["q_p"][r, i] - q) + kd * (seq["qd_p"][r, i] - v)
            data.qpos[:], data.qvel[:], data.ctrl[:] = q, v, u
            mujoco.mj_forward(model, data)
            a = data.qacc.copy()
            for k, x in (("q", q), ("v", v), ("qacc", a), ("tau_applied", u), ("tool_p", data.site_xpos[site]),
                         ("tool_R", data.site_xmat[site].reshape(3, 3))):
                out[k][r, i] = x
            aq, av = aq + w * v, av + w * a
            if seq["end"][r, i]:
                q0, v0, aq, av = q0 + aq, v0 + av, np.zeros(n), np.zeros(n)
            kq, kv = v, a
    return out


def test_c_rollout_of_rows_together_equals_row_by_row(rng):
    """mujoco_rollout advances every row together: its numbers equal, bit for bit, those of
    each row simulated in turn (rows of two lengths padded with inert stages, a step split in
    two Heun steps in one row only, its own step size per row, PD gains on), with or without
    the padding simulated, and its progress counts the rows' worth of stages."""
    model = mj_model(ur5())
    n, site = model.nv, sim.tool_site(model)
    seqs = []
    for R, N in ((2, 9), (2, 6)):  # two "tasks": 2 rows of 9 plan samples, 2 of 6
        planned = {k: rng.normal(size=(R, N, n)) for k in ("q", "qd", "tau")}
        planned.update(stage_q=rng.normal(size=(R, N - 1, 3, n)), stage_qd=rng.normal(size=(R, N - 1, 3, n)))
        seq, _ = sim.stage_sequence(planned, 20.0 * rng.normal(size=(R, N - 1, 3, n)), 1)
        seqs.append(seq)
    sim.split_step(seqs[0], 1, 6, 0.3, 0.7, *({k: rng.normal(size=n) for k in ("tau", "q_p", "qd_p")}
                                            for _ in range(2)))
    L = seqs[0]["c"].shape[1]
    seq = {k: np.concatenate([sim.pad_sequence(s, L)[k] for s in seqs]) for k in seqs[0]}
    x0 = (0.3 * rng.normal(size=(4, n)), rng.normal(size=(4, n)))
    h, kp, kd = np.array([1e-3, 2e-3, 1e-3, 5e-4]), np.full(n, 50.0), np.full(n, 2.0)
    done = []
    out = sim.mujoco_rollout(model, seq, x0, h, kp, kd, site, on_row=done.append)
    ref = _rollout_row_by_row(model, seq, x0, h, kp, kd, site)
    assert set(out) == set(ref)
    for k in ref:
        assert out[k].shape == ref[k].shape and np.array_equal(out[k], ref[k]), k
    assert done == [1, 2, 3, 4]
    # the padding of the shorter rows left out: the same numbers before it, NaN in it
    lengths = [s["c"].shape[1] for s in seqs for _ in range(2)]
    assert lengths[2] < L
    done = []
    short = sim.mujoco_rollout(model, seq, x0, h, kp, kd, site, on_row=done.append, lengths=lengths)
    for k in ref:
        for r, m in enumerate(lengths):
            assert np.array_equal(short[k][r, :m], ref[k][r, :m]) and np.isnan(short[k][r, m:]).all(), (k, r)
    assert done == [1, 2, 3, 4]
    # the motion is real (the arm moves) and one row has the split step
    assert np.abs(out["q"][:, -1] - out["q"][:, 0]).max() > 1e-3
    assert seq["end"][1].sum() == seq["end"][0].sum() + 1


def test_planned_energy_is_the_pipeline_energy(c_results):
    """energy_planned_J equals the pipeline's energy of the planned samples (Eq. 6) and the row's energy."""
    for r, task in zip(c_results, (TC1, TC1, TC2, TC2)):
        s = r["series"]
        e = float(joint_trajectory_energy(ur5(), jnp.asarray(s["plan_q"]), jnp.asarray(s["plan_qd"]),
                                          jnp.asarray(s["plan_qdd"]), task.step))
        assert r["energy_planned_J"] == pytest.approx(e, rel=1e-12)
        # and the independent reference of the planned samples (tests/references.py: Pinocchio
        # link torques, Eqs. 1-6 in NumPy; measured 1e-15 relative)
        ref = paper_energy(ur5(), paper_grid(task), s["plan_q"], s["plan_qd"], s["plan_qdd"], EnergyOptions())
        assert r["energy_planned_J"] == pytest.approx(ref, rel=1e-10)
    # these rows state no figures: nothing to recompute, nothing failed (tests/test_trust.py)
    assert all(r["claims_ok"] and r["claims"] == {} for r in c_results)


@pytest.mark.parametrize("link", [None, 2, 5])
def test_a_ten_percent_mass_error_is_detected(link):
    """An MJCF built from a robot with 10 % more mass (all links, or one) fails the check."""
    robot = ur5()
    mass = np.array(robot.mass)
    if link is None:
        mass *= 1.1
    else:
        mass[link] *= 1.1
    wrong = dataclasses.replace(robot, mass=mass)
    res = vf.verify_rows(ROWS, backend="mujoco", model_robot=wrong)
    for r in res:
        assert not r["ok"], r
        assert "torque" in r["failed"]
        assert r["max_torque_error_Nm"] > 1e-3
    if link != 5:  # the tiny wrist mass (0.19 kg) moves the arm by less than the tolerances
        assert all("tracking" in r["failed"] for r in res)


def test_zoh_feedforward_is_sampled_data_drift():
    """Holding the 1 ms torque samples (what MuJoCo's RK4 does with a constant ctrl) drifts by
    more than 1e-3 rad open loop: the rollout is sensitive to the torque between samples."""
    res = vf.verify_rows(ROWS[:2], backend="mujoco", feedforward="zoh")
    assert all(r["max_tracking_error_rad"] > TRACK_TOL for r in res)
    assert all(r["max_torque_error_Nm"] < TORQUE_TOL for r in res)  # the model itself is right


def test_pd_on_the_planned_path(c_results):
    """A light PD does nothing on an exact feedforward and pulls a drifting one back."""
    kp, kd = 400.0, 40.0
    exact = vf.verify_rows(ROWS[:2], backend="mujoco", kp=kp, kd=kd)
    for r, r0 in zip(exact, c_results[:2]):
        assert r["pd_torque_share"] < 1e-7  # measured 9e-9: the PD only sees the 1e-11 rad residual
        # the PD makes the error dynamics stiffer (kd / armature ~ 100 1/s): RK4's residual
        # grows from 3e-11 to 5e-10 rad, still far below the tolerance
        assert r["max_tracking_error_rad"] < TRACK_F64 and r0["max_tracking_error_rad"] < TRACK_F64
    zoh = vf.verify_rows(ROWS[:2], backend="mujoco", feedforward="zoh")
    zoh_pd = vf.verify_rows(ROWS[:2], backend="mujoco", feedforward="zoh", kp=kp, kd=kd)
    for a, b in zip(zoh, zoh_pd):
        # measured 0.202 (1.56e-3 vs 7.70e-3 rad on tc1) after the speed-law fix of the end samples
        assert b["max_tracking_error_rad"] < 0.25 * a["max_tracking_error_rad"]
        assert 0.0 < b["pd_torque_share"] < 0.1


def test_stage_scan_is_fourth_order():
    """The stage-sequence RK4 integrates q'' = -q with global error O(h^4)."""
    def run(N):
        h = 1.0 / N
        per, L = 5, N * 5 + 1
        c, w, end = np.zeros(L), np.zeros(L), np.zeros(L, bool)
        for j in range(N):
            c[j * per + 1:j * per + 5] = sim.RK_C
            w[j * per + 1:j * per + 5] = sim.RK_W
            end[j * per + 4] = True
        xs = {"c": c, "w": w, "end": end, "tau": np.zeros((L, 1)), "q_p": np.zeros((L, 1)), "qd_p": np.zeros((L, 1))}
        fwd = lambda q, v, u: (-q + u, jnp.zeros(3), jnp.eye(3))  # noqa: E731
        z = jnp.zeros(1)
        _, out = jax.jit(lambda x: sim.stage_scan(fwd, (jnp.ones(1), z, z, z, z, z), x, h, 0.0, 0.0))(
            {k: jnp.asarray(v) for k, v in xs.items()})
        return float(out["q"][-1, 0]) - np.cos(1.0)

    e1, e2 = abs(run(20)), abs(run(40))
    assert e1 < 1e-6 and 12.0 < e1 / e2 < 20.0  # halving h divides the error by ~16


def test_sim_grid_contains_the_switch_instants():
    for task in (TC1, TC2):
        for S in (1, 3):
            ts = np.asarray(sim.sim_grid(task, S))
            assert ts.shape == ((task.samples - 1) * S + 1,)
            assert task.ramp in ts and (task.duration - task.ramp) in ts
            assert sim.breakpoints_on_grid(task, S)
    odd = dataclasses.replace(TC1, ramp=0.1505)
    assert not sim.breakpoints_on_grid(odd, 1)


def test_plan_is_one_program_for_every_task_and_row_count(tmp_path, monkeypatch):
    """The plan's pipeline (simulate.plan_state) is one program for both paper tasks (751 and
    1251 samples) and any row count above one, made in the background by prepare_plan (traced
    once, in its thread); its arrays are the pipeline's (pipeline.series) at the plan samples,
    its stage arrays the plan's at the step ends, and a row's values do not depend on its place
    in the chunk (bit for bit). Bit-identity with the one-program plan it replaced was checked
    on both paper tasks and the weld seam by comparing arrays (docs/performance.md)."""
    import threading

    from jaxenergy import programs
    from jaxenergy.pipeline import series
    from jaxenergy.profiles import n_params, orientation

    traced = []
    plan_state = sim.plan_state

    def counting(*a, **k):
        traced.append(threading.current_thread().name)
        return plan_state(*a, **k)

    monkeypatch.setattr(sim, "plan_state", counting)
    monkeypatch.setattr(programs, "_RUN", {})
    monkeypatch.setattr(programs, "_DIR", str(tmp_path))
    kinds = ("constant", "linear", "none", "poly5")
    p = np.array([[0.1, 4.6, 0, 0, 0, 0], [0.2, -0.2, 4.9, 4.5, 0, 0], [0.0] * 6, [0.2, -0.2, 0.1, 4.9, 4.5, 0.1],
                  [1.7, 1.4, 4.5, 5.0, 0, 0]])
    k = np.array([0, 1, 2, 3, 1])
    sim.prepare_plan(ur5(), TC1, kinds, 6, rows=5)
    a = sim.plan(ur5(), p, k, TC1, kinds, 1)
    b = sim.plan(ur5(), p[::-1], k[::-1], TC1, kinds, 1)
    c = sim.plan(ur5(), p[2:], k[2:], TC2, kinds, 1)
    assert len(traced) == 1 and traced[0].startswith("jaxenergy-programs")
    for key, x in a.items():
        np.testing.assert_array_equal(x, b[key][::-1], err_msg=key)
    for task, pl, j, r in ((TC1, a, 3, 3), (TC2, c, 0, 2)):  # a poly5 row of tc1, the nominal of tc2
        N = task.samples
        assert pl["q"].shape == (len(pl["valid"]), N, 6) and pl["stage_q"].shape == (len(pl["valid"]), N - 1, 3, 6)
        assert pl["sim_t"].shape == (len(pl["valid"]), N) and pl["valid"].all()
        if task is TC1:
            kind = kinds[k[r]]
            _, _, s = series(ur5(), task, orientation(task, kind, p[r][:n_params(task, kind)]))
            dq = np.asarray(s.q) - pl["q"][j]  # series unwraps q along time: 2 pi k apart
            np.testing.assert_allclose(dq - 2 * np.pi * np.round(dq / (2 * np.pi)), 0.0, rtol=0, atol=1e-9)
            for name in ("qd", "qdd", "tau_link"):
                np.testing.assert_allclose(pl[name][j], np.asarray(getattr(s, name)), rtol=1e-12, atol=1e-9,
                                           err_msg=name)
        for name in ("q", "qd"):  # continuous: the one-sided stage values at the step ends are the samples'
            np.testing.assert_allclose(pl[f"stage_{name}"][j, :, 0], pl[name][j, :-1], rtol=0, atol=1e-9)
            np.testing.assert_allclose(pl[f"stage_{name}"][j, :, 2], pl[name][j, 1:], rtol=0, atol=1e-9)


def test_stage_sequence_layout():
    pl = {k: np.zeros((2, 4, 6)) for k in ("q", "qd", "tau")}
    pl["tau"] = np.arange(4.0)[None, :, None] * np.ones((2, 4, 6))
    for k in ("stage_q", "stage_qd", "stage_tau"):
        pl[k] = np.zeros((2, 6, 3, 6))
    seq, rec = sim.stage_sequence(pl, 10.0 + np.arange(6.0)[None, :, None, None] * np.ones((2, 6, 3, 6)), 2)
    assert seq["c"].shape == (2, 3 * 9 + 1) and list(rec) == [0, 9, 18, 27]
    assert seq["tau"][0, rec, 0].tolist() == [0.0, 1.0, 2.0, 3.0]  # records: plan-sample torque
    assert seq["tau"][0, 1:9, 0].tolist() == [10.0] * 4 + [11.0] * 4  # two sim steps per plan step
    assert seq["end"][0].sum() == 6 and seq["w"][0].sum() == pytest.approx(6.0)
    assert not seq["end"][0, rec].any() and not seq["w"][0, rec].any()


def test_results_file_formats(tmp_path):
    rows = [{"task": "paper-tc1", "profile": "constant", "params": [0.1, 4.6], "objective": "energy"}]
    for obj in ({"rows": rows}, rows, rows[0]):
        path = tmp_path / "r.json"
        path.write_text(json.dumps(obj))
        (row,) = res_mod.load_rows(path)
        assert row.task == TC1 and row.profile == "constant" and row.params == (0.1, 4.6)
        assert row.extra == {"objective": "energy"}
    assert res_mod.parse_row({"task_spec": TC2.to_dict(), "profile": "none", "params": []}).task == TC2


@pytest.mark.parametrize("obj, match", [
    ({"rows": []}, "expected"),
    ({"rows": [{"profile": "none"}]}, "task_spec"),
    ({"rows": [{"task": "paper-tc1", "profile": "poly5", "params": [0.1]}]}, "expected 4 values"),
    ({"rows": [{"task": "paper-tc1", "profile": "wobble", "params": []}]}, "wobble"),
    ({"rows": [{"task_spec": {"bogus": 1}, "profile": "none"}]}, "task_spec"),
    ({"rows": [{"task": "paper-tc1", "params": [float("nan"), 4.7], "profile": "constant"}]}, "finite"),
])
def test_bad_results_rows_are_one_line_errors(tmp_path, obj, match):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(obj))
    with pytest.raises(JaxEnergyError, match=match) as e:
        res_mod.load_rows(path)
    assert "\n" not in str(e.value)


def test_bad_options_are_one_line_errors():
    for kw in ({"backend": "bullet"}, {"dtype": "float16"}, {"feedforward": "cubic"}, {"substeps": 0},
               {"kp": -1.0}, {"backend": "mujoco", "dtype": "float32"}):
        with pytest.raises(JaxEnergyError):
            vf.verify_rows(ROWS[:1], **kw)
    with pytest.raises(JaxEnergyError, match="tool"):
        vf.verify_rows(ROWS[:1], model=mujoco.MjModel.from_xml_string(_xml_without_tool()))
    with pytest.raises(JaxEnergyError, match="nq"):
        sim.check_model(mujoco.MjModel.from_xml_string("<mujoco/>"), ur5())


def _xml_without_tool():
    from jaxenergy.mjcf import to_mjcf

    return to_mjcf(ur5()).replace('name="tool"', 'name="flange"')


def test_progress_of_each_stage(c_results):
    """verify_rows reports its stages in order, each counting the rows from 0 to all of them
    (the C MuJoCo rollout in rows' worth of stages); these rows state no claims, so there is no
    claims stage."""
    calls = []
    again = vf.verify_rows(ROWS, backend="mujoco", progress=lambda *a: calls.append(a))
    assert [r["energy_rollout_J"] for r in again] == [r["energy_rollout_J"] for r in c_results]
    stages = list(dict.fromkeys(stage for stage, _, _ in calls))
    assert stages == ["plan", "rollout", "inverse", "metrics"]
    n = len(ROWS)
    for stage in stages:
        done = [d for s, d, t in calls if s == stage]
        assert all(t == n for s, _, t in calls if s == stage) and done[0] == 0 and done[-1] == n, (stage, done)
        assert done == sorted(done), (stage, done)
    assert [d for s, d, _ in calls if s == "rollout"] == list(range(n + 1))
    assert [d for s, d, _ in calls if s == "plan"] == [0, 2, 4]  # one plan per task


def test_cli_verify(tmp_path, capsys, c_results):
    from jaxenergy.cli import main

    path = tmp_path / "results.json"
    path.write_text(json.dumps({"rows": ROWS}))
    out, xml = tmp_path / "report.json", tmp_path / "ur5.xml"
    argv = ["verify", str(path), "--backend", "mujoco", "--no-cache"]
    assert main([*argv, "--json", "--out", str(out), "--mjcf", str(xml)]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["ok"] and len(report["rows"]) == len(ROWS)
    for key in vf.SUMMARY_KEYS:
        assert key in report["rows"][0]
    assert report["rows"][2]["energy_rollout_J"] == pytest.approx(c_results[2]["energy_rollout_J"], rel=1e-12)
    assert json.loads(out.read_text())["rows"][1]["profile"] == "poly5"
    assert mujoco.MjModel.from_xml_path(str(xml)).nu == 6
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "all rows ok" in text and "paper-tc2" in text
    assert main(["verify", str(tmp_path / "missing.json"), "--no-cache"]) == 2
    assert "missing.json" in capsys.readouterr().err


# ----------------------------------------------------------------------------- slow: MJX rollout


@pytest.mark.slow
def test_mjx_rollout_equals_c_mujoco(c_results):
    """The batched MJX rollout (float64) reproduces the C MuJoCo rollout and passes."""
    res = vf.verify_rows(ROWS, backend="mjx", series=True)
    for a, b in zip(res, c_results):
        assert a["ok"], a
        assert a["dtype"] == "float64" and a["backend"] == "mjx"
        np.testing.assert_allclose(a["series"]["sim_q"], b["series"]["sim_q"], rtol=0, atol=1e-11)
        assert a["energy_rollout_J"] == pytest.approx(b["energy_rollout_J"], rel=1e-10)
        assert a["max_tracking_error_rad"] < TRACK_F64


@pytest.mark.slow
def test_mjx_rollout_float32():
    """float32 (x64 off inside): passes with the float32 torque tolerance (measured 2e-6 rad,
    1e-3 mm, 4e-5 Nm on these rows)."""
    res = vf.verify_rows(ROWS, backend="mjx", dtype="float32")
    for r in res:
        assert r["ok"], r
        assert r["max_torque_error_Nm"] < 1e-3
        assert r["max_tracking_error_rad"] < 1e-4
        assert r["max_path_deviation_mm"] < 0.05
        assert r["energy_rel_error"] < 1e-3


def test_claims_of_a_task_in_one_call_equal_those_of_each_profile():
    """recompute_claims of rows of several profiles (one call of the exact kernel with the
    nominal, as check_claims runs a task's rows) equals, value for value, its calls per
    profile; a profile list of the wrong length is refused."""
    params = [[0.2, -0.2, 4.9, 4.5], [0.1, 4.8], [0.3, 4.6]]
    profiles = ["poly5", "constant", "constant"]
    together = vf.recompute_claims(TC1, profiles, params)
    apart = [*vf.recompute_claims(TC1, "poly5", params[:1]), *vf.recompute_claims(TC1, "constant", params[1:])]
    assert together == apart
    assert together[0]["energy_J"] > 0 and together[0]["energy_J"] != together[1]["energy_J"]
    with pytest.raises(JaxEnergyError, match="2 profile kinds for 3 parameter rows: expected one per row"):
        vf.recompute_claims(TC1, profiles[:2], params)
