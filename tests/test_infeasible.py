"""Singular and non-physical motions are infeasible outcomes, never results.

docs/model.md, "Singular and non-physical motions": a motion whose sampled joint speeds or
torques are not finite or beyond 10 x every drive rating (at a sample or between two samples),
or whose manipulability falls below 1e-9 m^3, is reported as infeasible (exit status 4, a first
line naming the criterion, joint, time and value, ``"feasible": false`` and the reason in JSON);
no energy and no saving are computed from it. A physical motion beyond a rated limit exits
with 3 (its figures are printed).

The two singular lines of the issue are built here from the UR5 geometry (Table 1,
``jaxenergy/robot.py``), each through its singular pose at t = T/2 (on a sample) or half a step
later (between two samples), since the two cases reach the report by different criteria:

* wrist: the tool axis along the shoulder axes, so that theta5 passes 0;
* shoulder: the wrist centre on a line tangent to the cylinder r = d4 around the base axis.

Every task of this file has one shape (no free angle, T = 0.75 s, 751 samples: the task is a
traced pytree, ``Task.replace`` keeps the shape), so one compilation of the evaluation serves
every example; the optimiser's tests use test case 1's shape (pitch and yaw free, 751 samples).
"""

from __future__ import annotations

import json
import math
import os
import tempfile

import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from jaxenergy import cli
from jaxenergy import ik as ik_mod
from jaxenergy import limits as L
from jaxenergy import optimizer as O
from jaxenergy import paper as Rp
from jaxenergy import results as R
from jaxenergy.errors import NumericalError
from jaxenergy.api import evaluate_profile_with_limits
from jaxenergy.kinematics import fk
from jaxenergy.robot import ur5
from jaxenergy.rotation import rpy_to_matrix
from jaxenergy.taskfile import loads_task

ROBOT = ur5()
D1, D4, D6 = (float(ROBOT.dh_d[i]) for i in (0, 3, 5))
T, RAMP, DT = 0.75, 0.15, 1e-3       # every task of this file: 751 samples, one compiled shape
QUICK = O.OptimizerOptions(candidates=16, candidates_4=16, n_starts=1, steps=3)


def rpy_from_matrix(R_):
    """[roll, pitch, yaw] of R = Rx(yaw) Ry(pitch) Rz(roll) (jaxenergy/rotation.py)."""
    R_ = np.asarray(R_)
    return np.array([math.atan2(-R_[0, 1], R_[0, 0]), math.atan2(R_[0, 2], math.hypot(R_[0, 0], R_[0, 1])),
                     math.atan2(-R_[1, 2], R_[2, 2])])


def passing_time(offset_steps: float) -> float:
    return 0.5 * T + offset_steps * DT


def line_through(point, direction, length: float, offset_steps: float = 0.0):
    """Start and end of a straight line of ``length`` [m] along ``direction`` that passes
    ``point`` at t = T/2 + offset_steps * DT: in the cruise phase of the trapezoidal law
    (jaxenergy/path.py) the path parameter is s(t) = (t - ramp/2) / (T - ramp)."""
    d = np.asarray(direction, dtype=float) / np.linalg.norm(direction)
    s = (passing_time(offset_steps) - 0.5 * RAMP) / (T - RAMP)
    point = np.asarray(point, dtype=float)
    return point - s * length * d, point + (1.0 - s) * length * d


def toml_text(start, end, rpy, reference, name="line", free=(), bound=0.0) -> str:
    def arr(v):
        return "[" + ", ".join(repr(float(x)) for x in v) + "]"

    orient = f"nominal = {arr(rpy)}\nfree = [{', '.join(repr(f) for f in free)}]\n"
    if free:
        orient += f"bound = {bound!r}\n"
    return (f"name = {name!r}\n[path]\nstart = {arr(start)}\nend = {arr(end)}\nduration = {T!r}\nramp = {RAMP!r}\n"
            f"[orientation]\n{orient}[sampling]\ndt = {DT!r}\n[ik]\nreference = {arr(reference)}\n").replace("'", '"')


# The wrist singularity: q1 = pi turns the shoulder axes z1 = z2 = z3 = (sin q1, -cos q1, 0)
# onto +Y; q5 = 0 turns the tool axis z6 onto the wrist axis z4, parallel to them
# (cos theta5 = z1 . z6, jaxenergy/ik.py; det J is proportional to sin theta5,
# jaxenergy/kinematics.py). The line runs through that pose along the tool axis (+Y) with the
# orientation fixed: the wrist centre crosses the arm's plane, q1 sweeps through pi, and on the
# fixed IK branch q5 = |q1 - pi| passes 0 at t* (a kink of q5; q4 and q6 flip by pi there).
Q_WRIST = np.array([math.pi, -1.2, 1.4, -0.2, 0.0, 0.3])
# The shoulder singularity: the tool points down (z6 = -Z), so the wrist centre o5 = p - d6 z6
# is the tool point raised by d6; it runs along x = d4, tangent at y = 0 to the cylinder
# r = sqrt(x^2 + y^2) = d4 around the base axis, where the two shoulder solutions
# theta1 = phi + pi/2 +/- acos(d4 / r) meet (jaxenergy/ik.py, _shoulder). On the fixed branch
# q1 stands still on one side and turns on the other: qd1 jumps by ~12 rad/s at t*.
RPY_DOWN = np.array([0.0, math.pi, 0.0])
Q_DOWN = np.array([0.0, -1.5, 1.5, -1.5, -1.5, 0.0])   # IK reference (elbow up, wrist down)


def singular_task(case: str, offset_steps: float = 0.0, free=(), bound=0.0):
    """(TOML text, time t* of the singular pose) of the wrist or shoulder line."""
    if case == "wrist":
        R_, p = (np.asarray(x) for x in fk(ROBOT, jnp.asarray(Q_WRIST)))
        assert np.allclose(R_[:, 2], [0.0, 1.0, 0.0], atol=1e-12)          # tool axis +Y
        start, end = line_through(p, [0.0, 1.0, 0.0], 0.2, offset_steps)
        text = toml_text(start, end, rpy_from_matrix(R_), Q_WRIST, "wrist-singular", free, bound)
    else:
        np.testing.assert_allclose(np.asarray(rpy_to_matrix(jnp.asarray(RPY_DOWN)))[:, 2], [0, 0, -1], atol=1e-12)
        tangent_point = np.array([D4, 0.0, 0.25 - D6])                      # o5 = (d4, 0, 0.25)
        start, end = line_through(tangent_point, [0.0, 1.0, 0.0], 0.4, offset_steps)
        text = toml_text(start, end, RPY_DOWN, Q_DOWN, "shoulder-tangent", free, bound)
    return text, passing_time(offset_steps)


def write(tmp, text, name="task.toml") -> str:
    path = os.path.join(tmp, name)
    with open(path, "w") as f:
        f.write(text)
    return path


def run_cli(capsys, argv):
    rc = cli.main(argv)
    out, err = capsys.readouterr()
    return rc, out, err


# ---------------------------------------------------------------------------------------
# The thresholds (docs/model.md): from the UR5's ratings, not from the singular examples.


def test_thresholds_come_from_the_drive_ratings():
    speed, torque = (np.asarray(x) for x in L.physical_ceilings(ROBOT))
    assert L.PHYSICAL_FACTOR == 10.0 and L.MANIPULABILITY_FLOOR == 1e-9
    np.testing.assert_allclose(speed, 10 * math.pi)                        # 10 x qd_max (datasheet)
    # 10 x max(peak joint torque (Section 3), n eta T_cs (Tables 3-4)): 150 < 215.25, 28 < 105.75 Nm
    np.testing.assert_allclose(torque, [2152.5] * 3 + [1057.5] * 3)
    # the paper's own test case 1 (1.29 x qd_max) is a rated limit exceeded, far from non-physical
    assert 4.06 < 0.2 * speed[0]


# ---------------------------------------------------------------------------------------
# The singular lines through the Python API and the optimiser's exact kernel.

# (case, offset in steps) -> the criterion that fires: on a sample the wrist line's q5 kink
# gives qdd5 ~ 1e15 rad/s^2 (a torque of ~1e14 Nm, the 3.9e23 J) and the shoulder line
# sits on the singularity (m ~ 1e-18); half a step off, the sampled rates stay moderate (the
# shoulder line's energy reads a plausible 65 J) and only the grid sees the flip of q4, q6 by
# pi (wrist) or the jump of qd1 by ~12 rad/s within a step (shoulder).
EXPECTED_CAUSE = {("wrist", 0.0): "joint torque", ("wrist", 0.5): "joint speed between samples",
                  ("shoulder", 0.0): "manipulability", ("shoulder", 0.5): "acceleration torque between samples"}


@pytest.mark.parametrize("case,offset", sorted(EXPECTED_CAUSE))
def test_singular_line_is_infeasible(case, offset):
    text, t_star = singular_task(case, offset)
    task = loads_task(text)
    metrics, summary = evaluate_profile_with_limits(task, "none")
    assert bool(metrics.valid)                                  # reachable: the infeasibility is physical
    report = R.limits_report_dict(summary)
    p = report["physical"]
    assert not p["ok"] and not report["all_ok"] and not bool(L.feasible(summary))
    assert p["cause"] == EXPECTED_CAUSE[(case, offset)], p
    assert abs(p["time_s"] - t_star) <= 1.5 * DT, p           # at the singular pose
    assert p["ratio"] > 1 and (p["value"] is None or p["cause"] == "manipulability" or p["value"] > p["limit"])
    status, line = R.outcome(report)
    assert status == "infeasible" and f"t = {p['time_s']:.4f} s" in line
    assert (p["joint"] is None) == (p["cause"] == "manipulability") and (p["joint"] is None or f"joint {p['joint']}" in line)
    code = int(L.reason_codes(metrics, None, summary))
    assert code & L.NONPHYSICAL and "singular or non-physical motion" in L.describe_reasons(code)
    # the optimiser's exact kernel (batch.Figures) classifies it the same way: never feasible
    fig = O.evaluate_candidates(task, "none", None)
    assert not fig.physical[0] and not fig.feasible[0]


def test_cli_evaluate_singular_line(tmp_path, capsys):
    """Exit status 4; the first line names the criterion, joint, time and value; the JSON has
    feasible false, the reason, and no energy."""
    for case in ("wrist", "shoulder"):
        text, t_star = singular_task(case)
        path = write(tmp_path, text, f"{case}.toml")
        rc, out, err = run_cli(capsys, ["evaluate", path, "--json", "--no-cache", "-q"])
        assert rc == cli.EXIT_INFEASIBLE == 4, err
        first = err.splitlines()[0]
        assert first.startswith("INFEASIBLE: singular") and "no energy reported" in first, first
        d = json.loads(out)
        assert d["feasible"] is False and d["status"] == "infeasible" and d["reason"] == first
        assert d["energy_J"] is None and d["limits"]["physical"]["ok"] is False
        p = d["limits"]["physical"]
        assert f"t = {p['time_s']:.4f} s" in first and abs(p["time_s"] - t_star) <= DT
        if p["joint"] is not None:
            assert f"joint {p['joint']}" in first and f"{p['value']:.4g}" in first
        else:
            assert p["value_text"] in first
        # text output: the same first line, and the energy line says infeasible, no number
        rc, out, _ = run_cli(capsys, ["evaluate", path, "--no-cache", "-q"])
        assert rc == 4 and out.splitlines()[0] == first
        assert "  energy                infeasible" in out and " J\n" not in out.split("manipulability index")[0]
        assert "INFEASIBLE singular" in out                     # in the limits report too


# ---------------------------------------------------------------------------------------
# The optimiser and the saving.


def test_optimizer_never_returns_a_singular_motion(monkeypatch, capsys):
    """The wrist line with pitch and yaw free. With the nominal yaw the tool axis stays
    horizontal, z6 = (sin pitch, cos pitch, 0), whatever the pitch, so the line still crosses
    the wrist singularity (q6 flips by pi between two samples) and its energy reads lowest
    (8.3 J; the flip costs nothing in the sampled model); with the yaw 0.15 rad off the axis
    tilts out of the horizontal and the motion is physical (17.4 J). The optimiser's exact
    stage never takes the singular one; with few candidates every finalist lies in the
    singular valley and it reports that none is physical (exit status 4), not a result."""
    text, _ = singular_task("wrist", free=("pitch", "yaw"), bound=0.15)
    task = loads_task(text)
    pitch, yaw = task.nominal[1], task.nominal[2]
    fig = O.evaluate_candidates(task, "constant", [[pitch, yaw], [pitch + 0.15, yaw], [pitch + 0.15, yaw + 0.15]],
                                opt=QUICK)
    assert fig.physical.tolist() == [False, False, True] and fig.feasible.tolist() == [False, False, True]
    assert fig.energy[1] < fig.energy[2] < 1e3 < fig.energy[0]       # the singular ones would win on energy
    with pytest.raises(NumericalError, match="every finalist"):
        O.optimize(task, "constant", opt=QUICK)
    real = O.OptimizerOptions
    monkeypatch.setattr(O, "OptimizerOptions", lambda **kw: real(**{**QUICK.to_dict(), **kw}))
    with tempfile.TemporaryDirectory() as tmp:
        rc, out, err = run_cli(capsys, ["optimize", write(tmp, text), "--profile", "constant", "--json",
                                        "--no-cache", "-q"])
    assert rc == cli.EXIT_INFEASIBLE and out == "" and err.startswith("jaxenergy: infeasible: "), err

    # the saving of a physical optimum is never computed against the singular nominal motion
    base = O.baseline(task, opt=QUICK)
    assert not base.physical[0] and not base.feasible[0]
    params = [pitch + 0.15, yaw + 0.15]
    _, summary = evaluate_profile_with_limits(task, "constant", params)
    report = R.limits_report_dict(summary)
    r = O.OptimizeResult(task=task.name, profile="constant", objective="energy", params=np.asarray(params),
                         energy=float(fig.energy[2]), manipulability_index=0.05, inverse_manipulability=20.0,
                         min_manipulability=0.01, peak_joint_speed=4.3, peak_motor_torque=1.0,
                         objective_value=float(fig.energy[2]), winner="descent", converged=np.ones(1, bool),
                         ok=np.ones(1, bool), winner_converged=True, history={}, stages={}, evaluations=1, wall_s=0.0,
                         limits=report, feasible=report["all_ok"], infeasible_reason="")
    d = cli.optimize_dict(task, r, base)
    assert report["physical"]["ok"] and d["energy_J"] == r.energy
    assert d["saving_percent"] is None and d["baseline_energy_J"] is None and d["baseline_feasible"] is False


def _row_figures(energy, physical):
    from jaxenergy.record import figures

    return figures(energy=energy, manipulability_index=0.05, inverse_manipulability=30.0, min_manipulability=1e-3,
                   peak_joint_speed=1.0, peak_motor_torque=1.0, valid=True, finite=True, physical=bool(physical),
                   xp=np)


def test_reproduce_rows_and_markdown_never_show_a_saving_of_an_infeasible_motion(tmp_path, monkeypatch, capsys):
    base = _row_figures(82.0, 1.0)
    rows = [Rp._row_dict("paper-tc1", "energy", "none", [], base, base),
            Rp._row_dict("paper-tc1", "energy", "constant", [0.0, 4.7], _row_figures(3.9e23, 0.0), base),
            Rp._row_dict("paper-tc1", "energy", "linear", [0.0, 0.0, 4.7, 4.7], _row_figures(70.0, 1.0), base)]
    bad = rows[1]
    assert bad["physical"] is False and bad["energy_J"] is None and bad["saving_percent"] is None
    assert "singular or non-physical" in bad["physical_note"]
    assert rows[2]["saving_percent"] == pytest.approx(100 * 12 / 82)
    # a singular baseline: the physical row keeps its energy, but has no saving
    bad_base = _row_figures(3.9e23, 0.0)
    assert Rp._row_dict("paper-tc1", "energy", "linear", [0, 0, 4.7, 4.7], _row_figures(70.0, 1.0),
                        bad_base)["saving_percent"] is None
    result = {"rows": rows, "findings": Rp.assess(rows), "optimizer_options": {}}
    md = Rp.markdown(result)
    line = next(x for x in md.splitlines() if x.startswith("| Constant pitch and yaw"))
    assert "| infeasible (214.5) | infeasible (2.68 %) |" in line, line
    assert "100.00 %" not in md and "3.9e+23" not in md and "## Infeasible rows" in md
    # the command line: the first line says so, exit status 4
    monkeypatch.setattr(Rp, "reproduce", lambda *a, **k: {**result, "timing": {"total_s": 1.0}})
    rc, out, _ = run_cli(capsys, ["reproduce", "--out", str(tmp_path / "r"), "--verify", "none", "--no-figures",
                                  "--no-cache", "-q"])
    assert rc == cli.EXIT_INFEASIBLE and out.splitlines()[0].startswith("INFEASIBLE: 1 rows are singular")


# ---------------------------------------------------------------------------------------
# Limits: exit status 3, said in the first line.


def test_limits_violated_exits_nonzero(capsys):
    """Test case 1 as specified exceeds the joint speed limit (4.06 rad/s on joints 1 and 5):
    a physical motion beyond a rated limit, its figures printed, exit status 3."""
    rc, out, _ = run_cli(capsys, ["evaluate", "paper-tc1", "--no-cache", "-q"])
    assert rc == cli.EXIT_LIMITS == 3
    first, second = out.splitlines()[:2]
    assert first.startswith("LIMITS VIOLATED: joint speed over its limit (joint 1: 4.061") and "t = 0.343 s" in first
    assert second.startswith("task paper-tc1  profile none")     # then the usual report
    assert "limits (VIOLATED)" in out and "  energy                82." in out
    rc, out, err = run_cli(capsys, ["evaluate", "paper-tc1", "--json", "--no-cache", "-q"])
    d = json.loads(out)
    assert rc == 3 and err.splitlines()[0] == first and d["feasible"] is False and d["reason"] == first
    assert d["status"] == "limits" and d["energy_J"] == pytest.approx(82.2, abs=0.1)


def test_enforce_limits_without_a_feasible_finalist_exits_nonzero(monkeypatch, capsys):
    """No constant orientation brings test case 1 under pi rad/s (best 3.97 rad/s, docs/model.md):
    --enforce-limits has no feasible finalist, says so first and exits with 3."""
    real = O.OptimizerOptions
    monkeypatch.setattr(O, "OptimizerOptions", lambda **kw: real(**{**QUICK.to_dict(), **kw}))
    rc, out, err = run_cli(capsys, ["optimize", "paper-tc1", "--profile", "constant", "--enforce-limits", "--json",
                                    "--no-cache", "-q"])
    assert rc == cli.EXIT_LIMITS, err
    first = err.splitlines()[0]
    assert first.startswith("LIMITS VIOLATED: no finalist satisfies the limits; the best violates: joint speed")
    d = json.loads(out)
    assert d["feasible"] is False and d["status"] == "limits" and d["reason"] == first
    assert d["saving_percent"] is not None      # a physical motion: its saving is a figure of the model
    rc, out, _ = run_cli(capsys, ["optimize", "paper-tc1", "--profile", "constant", "--enforce-limits",
                                  "--no-cache", "-q"])
    assert rc == 3 and out.splitlines()[0] == first


# ---------------------------------------------------------------------------------------
# Random straight lines, near-singular ones included: never a wrong number with exit 0.

SHOULDER = np.array([0.0, 0.0, D1])


def _unit(azimuth, elevation):
    return np.array([math.cos(elevation) * math.cos(azimuth), math.cos(elevation) * math.sin(azimuth),
                     math.sin(elevation)])


@st.composite
def line_tasks(draw):
    """TOML of a straight line (T, ramp, dt of this file; no free angle): a random line in the
    workspace, or one through (or near) a wrist-singular pose (|q5| <= 0.05 rad, 0 included),
    or one that passes the shoulder cylinder r = d4 tangentially at 0-20 mm."""
    kind = draw(st.sampled_from(["random", "wrist", "shoulder"]))
    angle = st.floats(-math.pi, math.pi)
    length = draw(st.floats(0.03, 0.3))
    offset = draw(st.sampled_from([0.0, 0.5, draw(st.floats(0.0, 1.0))]))
    direction = _unit(draw(angle), draw(st.floats(-1.2, 1.2)))
    if kind == "random":
        r = draw(st.floats(0.3, 0.7))
        point = SHOULDER + r * _unit(draw(angle), draw(st.floats(-0.7, 1.0)))
        rpy = np.array([draw(angle), draw(st.floats(-math.pi / 2, math.pi / 2)), draw(angle)])
        k = draw(st.integers(0, 7))
        sol = ik_mod.ik(ROBOT, rpy_to_matrix(jnp.asarray(rpy)), jnp.asarray(point))
        reference = np.asarray(sol.q)[k]
        reference = np.where(np.isfinite(reference), reference, 0.0)
    elif kind == "wrist":
        q = np.array([draw(angle), draw(st.floats(-2.5, -0.5)), draw(st.floats(0.5, 2.5)), draw(angle),
                      draw(st.sampled_from([0.0, draw(st.floats(-0.05, 0.05))])), draw(angle)])
        R_, point = (np.asarray(x) for x in fk(ROBOT, jnp.asarray(q)))
        rpy, reference = rpy_from_matrix(R_), q
    else:
        phi, z = draw(angle), draw(st.floats(0.0, 0.5))
        radial = np.array([math.cos(phi), math.sin(phi), 0.0])
        tangent = np.array([-math.sin(phi), math.cos(phi), 0.0])
        wrist_centre = (D4 + draw(st.floats(0.0, 0.02))) * radial + np.array([0.0, 0.0, z])
        rpy = RPY_DOWN                                           # o5 = p + d6 Z
        point = wrist_centre - np.array([0.0, 0.0, D6])
        direction = tangent + draw(st.floats(-0.3, 0.3)) * np.array([0.0, 0.0, 1.0])
        reference = Q_DOWN.copy()
        reference[0] = phi + math.pi / 2                         # theta1 on the cylinder (jaxenergy/ik.py)
    start, end = line_through(point, direction, length, offset)
    return kind, toml_text(start, end, rpy, reference, f"hyp-{kind}")


def check_line_outcome(capsys, kind, text):
    from jaxenergy.verify import verify_rows

    with tempfile.TemporaryDirectory() as tmp:
        rc, out, err = run_cli(capsys, ["evaluate", write(tmp, text), "--json", "--no-cache", "-q"])
    if rc == cli.EXIT_USAGE:       # unreachable: one error line, nothing printed as a result
        assert out == "" and err.startswith("jaxenergy: error: ") and len(err.splitlines()) == 1, err
        assert "reach" in err or "workspace" in err, err
        return "unreachable"
    d = json.loads(out)
    energy = d["energy_J"]
    if rc == 0:
        # a result: finite, feasible-flagged, not absurd, and the C MuJoCo rollout confirms it
        assert d["feasible"] is True and d["status"] == "feasible" and d["reason"] == "" and err == ""
        assert d["limits"]["all_ok"] and d["limits"]["physical"]["ok"]
        assert math.isfinite(energy) and 0.0 < energy < 1e4, energy
        task = loads_task(text)
        (v,) = verify_rows([{"task_spec": task.to_dict(), "profile": "none", "params": []}], ROBOT,
                           backend="mujoco", claims=False)
        assert v["ok"], (kind, v.get("failed"), text)
        return "feasible"
    # an infeasible report: non-zero, the reason first, feasible false; no energy if non-physical
    assert rc in (cli.EXIT_LIMITS, cli.EXIT_INFEASIBLE), (rc, err)
    assert d["feasible"] is False and d["reason"] and err.splitlines()[0] == d["reason"]
    if rc == cli.EXIT_INFEASIBLE:
        assert energy is None and d["status"] == "infeasible" and not d["limits"]["physical"]["ok"]
    else:
        assert math.isfinite(energy) and d["status"] == "limits" and d["limits"]["physical"]["ok"]
    return d["status"]


HYP = dict(deadline=None, derandomize=True, database=None,
           suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


@settings(max_examples=6, **HYP)
@given(line_tasks())
def test_random_lines_never_report_a_wrong_number(capsys, case):
    check_line_outcome(capsys, *case)


@pytest.mark.slow
@settings(max_examples=80, **HYP)
@given(line_tasks())
def test_random_lines_never_report_a_wrong_number_many(capsys, case):
    check_line_outcome(capsys, *case)
