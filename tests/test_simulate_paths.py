"""MuJoCo re-simulation of paths with junctions (a blended polyline's line/arc boundaries, where
the planned acceleration jumps): the junctions and their one-sided times against the closed
forms of the polyline and the trapezoid; the split step against the closed-form motion of a
hinge under a torque that jumps inside a step (and the unsplit step's error, so the check can
fail); the snap of a junction on a step boundary; and (slow) the committed weld-seam optima
verified with the default thresholds."""

import json
import os

import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from jaxenergy import path as pth
from jaxenergy import simulate as sim
from jaxenergy.errors import JaxEnergyError
from jaxenergy.taskfile import resolve_task

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
REAL_JOBS = os.path.join(ROOT, "experiments", "results", "real_jobs")


# ----------------------------------------------------------------------------- junctions


def test_weld_seam_junctions_against_closed_forms():
    task = resolve_task("weld-seam")
    P = np.asarray(task.points)
    seg = np.linalg.norm(np.diff(P, axis=0), axis=1)
    b = float(task.blend)
    d = np.diff(P, axis=0) / seg[:, None]
    phi = np.arccos(np.clip(np.sum(d[:-1] * d[1:], axis=1), -1.0, 1.0))
    r = b / np.tan(phi / 2)                          # blend arc radius (docs/model.md, "Tool paths")
    e1 = seg[0] - b                                  # line 1 ends where the sphere of radius b begins
    e2 = e1 + r[0] * phi[0]
    e3 = e2 + seg[1] - 2 * b
    e4 = e3 + r[1] * phi[1]
    sig = np.asarray(sim.junction_arc_lengths(task))
    np.testing.assert_allclose(sig, [e1, e2, e3, e4], rtol=0, atol=1e-14)
    # times: the trapezoid's cruise phase inverted, t = s (T - ramp) + ramp / 2
    L = float(pth.path_length(task))
    T, ramp = float(task.duration), float(task.ramp)
    tj, sides = sim.junction_times(task, lambda t: pth.speed_law(task, t), jnp.float64)
    s = sig / L
    assert np.all((s > 0.5 * ramp / (T - ramp)) & (s < 1 - 0.5 * ramp / (T - ramp)))  # all in the cruise
    np.testing.assert_allclose(np.asarray(tj), s * (T - ramp) + ramp / 2, rtol=0, atol=1e-13)
    sides = np.asarray(sides)  # (J, before/after, nearer/farther)
    assert np.all(sides[:, 0, 1] < sides[:, 0, 0]) and np.all(sides[:, 0, 0] < tj)
    assert np.all(tj < sides[:, 1, 0]) and np.all(sides[:, 1, 0] < sides[:, 1, 1])
    assert np.all(np.abs(sides - np.asarray(tj)[:, None, None]) < 1e-6)
    # each one-sided time on its own piece: line (no curvature) before, arc (1/r) after, and back
    geo = pth.geometry(task)
    curv = np.array([[[np.linalg.norm(pth.pieces_frame(geo, L * pth.speed_law(task, t))[2]) for t in side]
                      for side in row] for row in sides])
    expected = np.array([[0.0, 1 / r[0]], [1 / r[0], 0.0], [0.0, 1 / r[1]], [1 / r[1], 0.0]])
    np.testing.assert_allclose(curv, np.repeat(expected[:, :, None], 2, axis=2), rtol=1e-12, atol=1e-12)


def test_one_sided_limits_are_second_order():
    tj = np.array([1.0])
    d = 1e-3
    sides = np.array([[[tj[0] - d, tj[0] - 2 * d], [tj[0] + d, tj[0] + 2 * d]]])
    f = lambda t: np.where(t < 1.0, 2.0 + 3.0 * (t - 1.0) + (t - 1.0) ** 2, -1.0 + 5.0 * (t - 1.0))  # noqa: E731
    x = f(sides)[..., None]  # (1, 2, 2, 1)
    lim = np.asarray(sim.one_sided(jnp.asarray(tj), jnp.asarray(sides), jnp.asarray(x)))
    np.testing.assert_allclose(lim[0, :, 0], [2.0 - 2 * d * d, -1.0], rtol=0, atol=1e-15)  # exact for a line


def test_paths_without_junctions():
    for name in ("paper-tc1", "paint-arc"):
        assert sim.junction_arc_lengths(resolve_task(name)).shape == (0,)


def test_time_at_progress_inverts_a_monotone_law():
    f = lambda t: t**3  # noqa: E731
    t = sim.time_at_progress(f, jnp.asarray(0.125), 1.0)
    assert abs(float(t) - 0.5) < 1e-15


# ----------------------------------------------------------------------------- the split step

HINGE = """<mujoco><option gravity="0 0 0" integrator="RK4"/><worldbody><body>
<joint name="j" type="hinge" axis="0 0 1"/><inertial pos="0 0 0" mass="1" diaginertia="1 1 2"/>
<site name="tool" pos="0.5 0 0"/></body></worldbody><actuator><motor joint="j" gear="1"/></actuator></mujoco>"""
INERTIA = 2.0


def _hinge_plan(tj, a=3.0, b=-5.0, N=11, H=0.01, split=True, wrong_side=False):
    """A planned dict of one row, one joint: torque a before tj, b after, the exact motion."""
    def exact(t):
        t = np.asarray(t, float)
        before = t < tj
        q = np.where(before, a * t**2 / 2, a * tj**2 / 2 + a * tj * (t - tj) + b * (t - tj) ** 2 / 2) / INERTIA
        v = np.where(before, a * t, a * tj + b * (t - tj)) / INERTIA
        return q, v

    ts = np.linspace(0.0, (N - 1) * H, N)
    t0, t1 = ts[:-1], ts[1:]
    stage_t = np.stack([t0, 0.5 * (t0 + t1), t1], axis=1)
    tau_st = np.where(stage_t < tj, a, b)
    tau_st[:, 0] = np.where(t0 < tj, a, b)         # t0+: right limit
    tau_st[:, 2] = np.where(t1 <= tj, a, b)        # t1-: left limit
    if wrong_side:                                 # a junction rule's band: t1- takes the after value
        tau_st[:, 2] = np.where(t1 < tj - 1e-6 * H, a, b)
    sq, sqd = exact(stage_t)
    q, qd = exact(ts)
    planned = {"q": q[None, :, None], "qd": qd[None, :, None], "tau": np.where(ts < tj, a, b)[None, :, None],
               "stage_q": sq[None, :, :, None], "stage_qd": sqd[None, :, :, None]}
    stage_tau = tau_st[None, :, :, None]
    if split:
        jq, jv = exact(np.array([tj, tj, tj]))
        planned["stage_q"] = np.concatenate([planned["stage_q"], jq[None, None, :, None]], axis=1)
        planned["stage_qd"] = np.concatenate([planned["stage_qd"], jv[None, None, :, None]], axis=1)
        stage_tau = np.concatenate([stage_tau, np.array([a, b, b])[None, None, :, None]], axis=1)
        planned.update(sim_t=ts[None], junction_t=np.array([[tj]]))
    return planned, stage_tau, H, q


def _roll(planned, stage_tau, H):
    model = mujoco.MjModel.from_xml_string(HINGE)
    seq, rec = sim.stage_sequence(planned, stage_tau, 1)
    z = np.zeros(1)
    out = sim.mujoco_rollout(model, seq, (planned["q"][:, 0], planned["qd"][:, 0]), np.array([H]), z, z,
                             sim.tool_site(model))
    return seq, out["q"][0, rec, 0]


def test_split_step_reproduces_a_torque_jump_inside_a_step():
    tj = 0.0437  # inside the step [0.04, 0.05]
    planned, stage_tau, H, q_exact = _hinge_plan(tj)
    seq, q = _roll(planned, stage_tau, H)
    # the step's 4 stages: two Heun steps of 0.37 h and 0.63 h meeting at tj
    i = 4 * 5 + 1
    np.testing.assert_allclose(seq["c"][0, i:i + 4], [0.0, 0.37, 0.0, 0.63], atol=1e-12)
    np.testing.assert_allclose(seq["w"][0, i:i + 4], [0.185, 0.185, 0.315, 0.315], atol=1e-12)
    assert seq["end"][0, i:i + 4].tolist() == [False, True, False, True]
    assert seq["tau"][0, i:i + 4, 0].tolist() == [3.0, 3.0, -5.0, -5.0]
    # piecewise-quadratic motion: Heun (and RK4 elsewhere) exact, to round-off
    np.testing.assert_allclose(q, q_exact, rtol=0, atol=1e-15)
    # the same step left whole (no junction known): RK4 across the jump drifts
    planned, stage_tau, H, q_exact = _hinge_plan(tj, split=False)
    _, q_whole = _roll(planned, stage_tau, H)
    assert np.max(np.abs(q_whole - q_exact)) > 1e-6


def test_junction_on_a_step_boundary_takes_its_one_sided_values():
    tj = 0.05 + 1e-9 * 0.01  # within JUNCTION_SNAP of the boundary t = 0.05
    planned, stage_tau, H, q_exact = _hinge_plan(tj, wrong_side=True)
    assert stage_tau[0, 4, 2, 0] == -5.0  # the step before ends on the wrong side
    seq, q = _roll(planned, stage_tau, H)
    assert seq["tau"][0, 4 * 5 + 4, 0] == 3.0 and seq["tau"][0, 5 * 5 + 1, 0] == -5.0
    assert seq["end"][0].sum() == 10  # no step split
    np.testing.assert_allclose(q, q_exact, rtol=0, atol=1e-10)  # the junction moved by 1e-11 s


def test_two_junctions_in_one_step_are_an_error():
    ts = np.linspace(0.0, 0.1, 11)
    with pytest.raises(JaxEnergyError, match="in one simulation step of 0.01 s: expected at most one per step"):
        sim.merged_junctions(np.array([0.042, 0.047]), ts)
    # coincident junctions (an arc, a line of length 0, an arc) are one
    assert sim.merged_junctions(np.array([0.042, 0.042, 0.07]), ts) == [(0.042, [0, 1]), (0.07, [2])]


# ----------------------------------------------------------------------------- slow: the optima


@pytest.mark.slow
@pytest.mark.parametrize("name", ["weld-seam-ur5", "weld-seam-ur10e"])
def test_weld_seam_optimum_verifies_in_mujoco(name):
    """The committed poly5 optimum re-simulated open loop (C MuJoCo, default thresholds):
    measured 3.2e-7 rad (UR5) before the step split 3.0e-2 rad."""
    from jaxenergy.config import enable_x64
    from jaxenergy.robots import get_robot
    from jaxenergy.verify import verify_results_file

    enable_x64()
    path = os.path.join(REAL_JOBS, name + ".json")
    with open(path, encoding="utf-8") as f:
        robot = get_robot(json.load(f)["robot"])
    (res,) = verify_results_file(path, robot=robot, backend="mujoco", claims=False)
    assert res["ok"], res["failed"]
    assert res["max_tracking_error_rad"] < 1e-5 and res["max_path_deviation_mm"] < 1e-3
    assert res["energy_rel_error"] < 1e-6


def test_feedforward_from_plan_samples_at_a_junction():
    """--feedforward linear / zoh: at a junction, the plan samples' torque interpolated / held."""
    planned, stage_tau, H, _ = _hinge_plan(0.0437)
    planned["stage_tau"] = stage_tau
    planned["tau"] = (np.arange(11.0) ** 2)[None, :, None]
    lin = sim.stage_feedforward(planned, "linear", 1)
    zoh = sim.stage_feedforward(planned, "zoh", 1)
    assert lin.shape == zoh.shape == (1, 11, 3, 1)
    np.testing.assert_allclose(lin[0, 10, :, 0], 16.0 + 0.37 * 9.0, rtol=1e-12)  # between samples 4 and 5
    np.testing.assert_allclose(zoh[0, 10, :, 0], 16.0)
    np.testing.assert_allclose(lin[0, 4, :, 0], [16.0, 20.5, 25.0])              # the step itself, as before
