"""jaxenergy export / verify FILE.csv: the joint trajectory at a controller's rate, its writers
(CSV, URScript, ROS 2 JointTrajectory), the feasibility gate, the C MuJoCo replay of a CSV,
and bad input (one line, exit 2, nothing written).

The compiled tests share one program: the pipeline at 751 samples (paper-tc1 at 1 kHz, its
own grid, and a twice-slower copy of it at 500 Hz); the round trip of an optimum at 500 Hz,
which compiles the optimiser too, is in the slow suite.
"""

import json
import os

import numpy as np
import pytest

from jaxenergy import cli
from jaxenergy import export as X
from jaxenergy.pipeline import joint_trajectory_energy
from jaxenergy.robots import get_robot
from jaxenergy.taskfile import paper_tc1

TC1 = paper_tc1()
LINEAR = [0.1, -0.1, 4.6, 4.9]   # a linear profile of paper-tc1 (beyond the UR5's speed limit, as tc1's optima)
# paper-tc1 twice slower on the same 751-sample grid (dt 2 ms): within every UR5 limit
SLOW_SPEC = dict(TC1.to_dict(), duration=1.5, ramp=0.3, dt=0.002)


def _row_file(tmp_path, name="row.json", **row):
    path = tmp_path / name
    path.write_text(json.dumps(row))
    return str(path)


def _tc1_row(tmp_path, **extra):
    return _row_file(tmp_path, task="paper-tc1", task_spec=TC1.to_dict(), profile="linear", params=LINEAR, **extra)


def _slow_row(tmp_path):
    return _row_file(tmp_path, "slow.json", task_spec=SLOW_SPEC, profile="linear", params=LINEAR)


def _main(capsys, argv):
    rc = cli.main(argv)
    out, err = capsys.readouterr()
    return rc, out, err


# ------------------------------------------------------------------- no compilation


def _synthetic(note=""):
    t = np.array([0.0, 0.5, 1.0, 1.25])
    q = np.arange(24, dtype=float).reshape(4, 6) / 10.0
    return X.ControlTrajectory(t, q, q + 1.0, q - 1.0, np.array([0.0, 2.0, 2.0, 0.0]), 4.0, X.UR_JOINT_NAMES, note)


def test_csv_header_rows_and_read_back(tmp_path):
    traj = _synthetic()
    text = X.csv_text(traj)
    lines = text.splitlines()
    assert lines[0] == "t,q1,q2,q3,q4,q5,q6,qd1,qd2,qd3,qd4,qd5,qd6,qdd1,qdd2,qdd3,qdd4,qdd5,qdd6"
    assert len(lines) == 5
    path = tmp_path / "m.csv"
    path.write_text(text)
    t, q, qd, qdd = X.read_csv(path, 6)
    np.testing.assert_array_equal(t, traj.t)          # repr of a float reads back exactly
    np.testing.assert_array_equal(q, traj.q)
    np.testing.assert_array_equal(qd, traj.qd)
    np.testing.assert_array_equal(qdd, traj.qdd)
    assert traj.energy_J == pytest.approx(0.5 + 1.0 + 0.25)   # trapezoid over uneven ticks


def test_forced_export_says_so_in_every_format():
    traj = _synthetic(note="LIMITS VIOLATED: joint speed")
    assert X.csv_text(traj).splitlines()[0] == "# FORCED EXPORT: LIMITS VIOLATED: joint speed"
    assert "# FORCED EXPORT: LIMITS VIOLATED" in X.urscript_text(traj).splitlines()[1]
    assert X.ros2_text(traj, "yaml").startswith("# FORCED EXPORT: LIMITS VIOLATED")
    assert json.loads(X.ros2_text(traj, "json"))["comment"] == "FORCED EXPORT: LIMITS VIOLATED: joint speed"
    assert "FORCED" not in X.csv_text(_synthetic()) + X.urscript_text(_synthetic()) + X.ros2_text(_synthetic())


def test_urscript_program():
    traj = _synthetic()
    lines = X.urscript_text(traj, "row.json row 0", lookahead=0.05, gain=500).splitlines()
    assert lines[0] == "def jaxenergy_motion():" and lines[-1] == "end" and lines[-2] == "  stopj(2)"
    move = [s for s in lines if s.strip().startswith("movej(")]
    assert move == [f"  movej([{', '.join(repr(float(x)) for x in traj.q[0])}], a=0.5, v=0.25)"]
    assert lines.index(move[0]) + 1 == lines.index("  sleep(1)")
    servo = [s.strip() for s in lines if s.strip().startswith("servoj(")]
    assert len(servo) == traj.t.size - 1                     # one per tick after the start
    assert servo[0] == f"servoj([{', '.join(repr(float(x)) for x in traj.q[1])}], 0, 0, 0.5, 0.05, 500)"
    assert servo[-1].endswith(", 0, 0, 0.25, 0.05, 500)")    # the shorter last period


def test_ros2_message():
    traj = _synthetic()
    msg = json.loads(X.ros2_text(traj, "json"))
    assert msg["joint_names"] == list(X.UR_JOINT_NAMES)
    assert [p["time_from_start"] for p in msg["points"]] == [
        {"sec": 0, "nanosec": 0}, {"sec": 0, "nanosec": 500_000_000}, {"sec": 1, "nanosec": 0},
        {"sec": 1, "nanosec": 250_000_000}]
    assert msg["points"][2]["positions"] == traj.q[2].tolist()
    assert msg["points"][2]["velocities"] == traj.qd[2].tolist()
    assert msg["points"][2]["accelerations"] == traj.qdd[2].tolist()
    yaml = X.ros2_text(traj, "yaml").splitlines()
    assert yaml[yaml.index("joint_names:") + 1] == "- shoulder_pan_joint"
    assert f"- positions: [{', '.join(repr(float(x)) for x in traj.q[0])}]" in yaml
    assert yaml[-2:] == ["    sec: 1", "    nanosec: 250000000"]


def test_ticks_and_controller_rates():
    t = X.tick_times(0.75, 500.0)
    assert t.size == 376 and t[-1] == 0.75
    np.testing.assert_allclose(np.diff(t), 0.002, rtol=1e-12)
    t = X.tick_times(0.75, 125.0)                            # 93.75 periods: a shorter last one
    assert t.size == 95 and t[-1] == 0.75 and t[-2] == pytest.approx(0.744)
    assert X.control_rate(get_robot("ur5")) == 125.0         # CB3
    assert X.control_rate(get_robot("ur10e")) == 500.0       # e-Series
    assert X.control_rate(get_robot("ur5"), 250) == 250.0
    import dataclasses

    with pytest.raises(X.JaxEnergyError, match="robot 'arm6' has no known controller rate: expected --rate HZ"):
        X.control_rate(dataclasses.replace(get_robot("ur5"), name="arm6"))
    for bad in (0.0, -1.0, float("nan"), float("inf"), 1e6):
        with pytest.raises(X.JaxEnergyError, match="--rate"):
            X.control_rate(get_robot("ur5"), bad)


def test_hermite5_reproduces_a_quintic(rng):
    c = rng.normal(size=(6, 2))                              # q_j(t) = sum_k c[k, j] t^k, two joints

    def poly(t, d):
        return np.stack([np.polyval(np.polyder(c[::-1, j], d), t) for j in range(2)], axis=-1)

    t = np.array([0.0, 0.3, 0.5, 1.1])
    tq = np.linspace(0.0, 1.1, 37)
    q, qd, qdd = X.hermite5(t, poly(t, 0), poly(t, 1), poly(t, 2), tq)
    np.testing.assert_allclose(q, poly(tq, 0), atol=1e-12)
    np.testing.assert_allclose(qd, poly(tq, 1), atol=1e-11)
    np.testing.assert_allclose(qdd, poly(tq, 2), atol=1e-10)


@pytest.mark.parametrize("text, match", [
    ("t,q1\n0,1\n", "expected the header t,q1,q2"),
    ("x\n", "expected the header"),
    ("", "expected the header"),
    ("HEAD\n0" + ",0" * 18 + "\n", "at least 2"),
    ("HEAD\n0" + ",0" * 18 + "\n0.1" + ",a" * 18 + "\n", "line 3"),
    ("HEAD\n0" + ",0" * 18 + "\n0.1" + ",0" * 17 + "\n", "expected 19 finite numbers"),
    ("HEAD\n0" + ",0" * 18 + "\n0.1" + ",nan" * 18 + "\n", "finite"),
    ("HEAD\n0" + ",0" * 18 + "\n0" + ",0" * 18 + "\n", "increase strictly"),
    ("HEAD\n0.1" + ",0" * 18 + "\n0.2" + ",0" * 18 + "\n", "start at 0"),
])
def test_bad_csv(tmp_path, text, match):
    head = "t," + ",".join(f"{k}{i}" for k in ("q", "qd", "qdd") for i in range(1, 7))
    path = tmp_path / "bad.csv"
    path.write_text(text.replace("HEAD", head))
    with pytest.raises(X.JaxEnergyError, match=match):
        X.read_csv(path, 6)


BAD_EXPORTS = {
    "missing row": (["--row", "3"], "--row 3: expected an integer, 0 <= N < 1"),
    "negative row": (["--row", "-1"], "--row -1"),
    "bad rate": (["--rate", "0"], "--rate 0.0: expected a control rate"),
    "nan rate": (["--rate", "nan"], "--rate nan"),
    "rate too high": (["--rate", "1e7"], "--rate 10000000.0"),
    "ros2 extension": (["--format", "ros2", "--out", "OUT.txt"], "written as .yaml, .yml or .json"),
    "servoj gain": (["--format", "urscript", "--gain", "5"], "--gain 5.0: expected servoj's gain in [100, 2000]"),
    "servoj lookahead": (["--format", "urscript", "--lookahead", "1"], "lookahead_time in [0.03, 0.2]"),
    "out is a folder": (["--out", "FOLDER"], "is a folder"),
    "out under a file": (["--out", "FILE/x.csv"], "is not a folder"),
}


@pytest.mark.parametrize("case", sorted(BAD_EXPORTS))
def test_export_bad_input(tmp_path, capsys, case):
    extra, part = BAD_EXPORTS[case]
    results = _tc1_row(tmp_path)
    (tmp_path / "FOLDER").mkdir()
    (tmp_path / "FILE").write_text("x")
    argv = ["export", results, "--format", "csv", "--out", str(tmp_path / "OUT.csv")]
    for i in range(0, len(extra), 2):
        value = extra[i + 1].replace("OUT", str(tmp_path / "OUT")).replace("FOLDER", str(tmp_path / "FOLDER"))
        value = value.replace("FILE/", str(tmp_path / "FILE") + "/")
        if extra[i] in argv:
            argv[argv.index(extra[i]) + 1] = value
        else:
            argv += [extra[i], value]
    before = sorted(os.listdir(tmp_path))
    rc, out, err = _main(capsys, argv)
    assert rc == 2, (out, err)
    assert len(err.splitlines()) == 1 and err.startswith("jaxenergy: error: ") and part in err, err
    assert sorted(os.listdir(tmp_path)) == before                         # nothing written


@pytest.mark.parametrize("content, part", [
    ("{", "not valid JSON"),
    ("[]", "expected {'rows': [...]}"),
    (json.dumps({"rows": [{"task": "paper-tc1"}, {"task": "paper-tc1"}]}), "has 2 rows: expected --row N"),
    (json.dumps({"task": "no-such-task", "profile": "linear", "params": LINEAR}), "no-such-task"),
    (json.dumps({"task": "paper-tc1", "profile": "linear", "params": [1, 2]}), "params"),
    (json.dumps({"task": "paper-tc1", "profile": "wobble"}), "wobble"),
    (json.dumps({"task": "paper-tc1", "robot": "ur99"}), "ur99"),
    (json.dumps({"task": "paper-tc1", "time_law_params": [1.0]}), "time_law_params"),
])
def test_export_bad_results_file(tmp_path, capsys, content, part):
    (tmp_path / "r.json").write_text(content)
    rc, out, err = _main(capsys, ["export", str(tmp_path / "r.json"), "--format", "csv", "--out",
                                  str(tmp_path / "o.csv")])
    assert rc == 2 and len(err.splitlines()) == 1 and part in err, err
    assert not (tmp_path / "o.csv").exists()


def test_export_arguments(tmp_path, capsys):
    results = _tc1_row(tmp_path)
    rc, _, err = _main(capsys, ["export", results, "--format", "svg", "--out", str(tmp_path / "o")])
    assert rc == 2 and "invalid choice: 'svg'" in err
    rc, _, err = _main(capsys, ["export", results, "--format", "csv"])
    assert rc == 2 and "--out" in err
    rc, _, err = _main(capsys, ["verify", str(tmp_path / "x.csv")])
    assert rc == 2 and "needs --robot NAME" in err
    rc, _, err = _main(capsys, ["verify", results, "--robot", "ur5"])
    assert rc == 2 and "apply to a CSV trajectory" in err


# ------------------------------------------------------------------- the pipeline at 751 samples


def test_export_refuses_an_infeasible_row_unless_forced(tmp_path, capsys):
    results = _tc1_row(tmp_path)
    out = tmp_path / "m.csv"
    rc, stdout, err = _main(capsys, ["export", results, "--format", "csv", "--rate", "1000", "--out", str(out)])
    assert rc == 3 and stdout.startswith("LIMITS VIOLATED: joint speed over its limit")
    assert "not exported" in stdout and not out.exists()
    script = tmp_path / "m.script"
    rc, stdout, _ = _main(capsys, ["export", results, "--format", "urscript", "--rate", "1000", "--out", str(script)])
    assert rc == 3 and "not exported" in stdout and not script.exists()
    rc, stdout, _ = _main(capsys, ["export", results, "--format", "csv", "--rate", "1000", "--out", str(out),
                                   "--force"])
    assert rc == 3 and "exported with --force" in stdout
    lines = out.read_text().splitlines()
    assert lines[0].startswith("# FORCED EXPORT: LIMITS VIOLATED: joint speed")
    assert len(lines) == 2 + 751


def test_trajectory_is_the_plan_and_replays_in_mujoco(tmp_path):
    """At 1 kHz (the row's own grid) the ticks are the plan's samples: the energy at the ticks
    is the energy of the joint trajectory as data (the array RNEA, pipeline.joint_trajectory_energy),
    qd and qdd are the derivatives of q (central differences), and the C MuJoCo replay of the
    CSV draws the same energy."""
    motion = X.read_motion(_tc1_row(tmp_path))
    traj = X.control_trajectory(motion, 1000.0)
    assert traj.t.size == TC1.samples
    e_data = float(joint_trajectory_energy(motion.robot, traj.q, traj.qd, traj.qdd, TC1.step))
    assert traj.energy_J == pytest.approx(e_data, rel=1e-12)
    h = 1e-3
    fd_v = (traj.q[2:] - traj.q[:-2]) / (2 * h)
    fd_a = (traj.qd[2:] - traj.qd[:-2]) / (2 * h)
    smooth = np.ones(traj.t.size - 2, bool)                  # away from the speed law's switches
    for b in (TC1.ramp, TC1.duration - TC1.ramp):
        smooth &= np.abs(traj.t[1:-1] - b) > 1.5 * h
    # central differences: O(h^2 q''') ~ 1e-5 rad/s, 1e-3 rad/s^2 on this motion
    np.testing.assert_allclose(fd_v[smooth], traj.qd[1:-1][smooth], atol=2e-4)
    np.testing.assert_allclose(fd_a[smooth], traj.qdd[1:-1][smooth], atol=2e-2)
    path = tmp_path / "m.csv"
    path.write_text(X.csv_text(traj))
    res = X.verify_csv(path, motion.robot, TC1)
    assert res["samples"] == 751 and res["rate_hz"] == pytest.approx(1000.0)
    # the file's motion: MuJoCo's inverse dynamics at the ticks, our electrical model
    assert res["energy_file_J"] == pytest.approx(traj.energy_J, rel=1e-9)
    # the open-loop replay between ticks (quintic Hermite, RK4) tracks the file to 1e-5 rad
    assert res["max_tracking_error_rad"] < 1e-4
    assert res["energy_J"] == pytest.approx(traj.energy_J, rel=1e-5)
    assert res["max_path_error_mm"] < 0.05


def test_feasible_row_exports_in_every_format(tmp_path, capsys):
    results = _slow_row(tmp_path)
    motion = X.read_motion(results)
    status, line, _ = X.feasibility(motion)
    assert (status, line) == ("feasible", "")
    files = {"csv": "m.csv", "urscript": "m.script", "ros2": "m.yaml", "ros2 ": "m.json"}
    for fmt, name in files.items():
        rc, stdout, err = _main(capsys, ["export", results, "--format", fmt.strip(), "--rate", "500", "--out",
                                         str(tmp_path / name)])
        assert rc == 0, err
        assert stdout.startswith(f"wrote {tmp_path / name}: {fmt.strip()}, 751 ticks at 500 Hz over 1.5 s")
    t, q, qd, qdd = X.read_csv(tmp_path / "m.csv", 6)
    msg = json.loads((tmp_path / "m.json").read_text())
    assert len(msg["points"]) == 751
    np.testing.assert_array_equal(np.array([p["positions"] for p in msg["points"]]), q)
    np.testing.assert_array_equal(np.array([p["accelerations"] for p in msg["points"]]), qdd)
    assert msg["points"][-1]["time_from_start"] == {"sec": 1, "nanosec": 500_000_000}
    script = (tmp_path / "m.script").read_text()
    assert script.count("servoj(") == 750 and ", 0, 0, 0.002, 0.1, 300)" in script
    assert "FORCED" not in script
    # the ticks are within the limits, as the row's grid is
    assert np.all(np.abs(qd) <= np.asarray(motion.robot.qd_max))
    assert X.tick_limits(X.ControlTrajectory(t, q, qd, qdd, np.zeros(t.size), 500.0, X.UR_JOINT_NAMES),
                         motion.robot) == ""
    too_fast = X.ControlTrajectory(t, q, 3 * qd, qdd, np.zeros(t.size), 500.0, X.UR_JOINT_NAMES)
    assert X.tick_limits(too_fast, motion.robot).startswith("joint speed over its limit at the control ticks")


# ------------------------------------------------------------------- slow: an optimum at 500 Hz


@pytest.mark.slow
def test_round_trip_of_an_optimum_at_500_hz(tmp_path, capsys):
    """A quick optimum of paper-tc1 (optimize --out's row), exported at 500 Hz as CSV and
    replayed in MuJoCo by `jaxenergy verify FILE.csv`: its energy agrees with the row's to
    1e-3 (the 2 ms sampling of the trapezoidal rule against the row's 1 ms)."""
    from jaxenergy import optimizer as O

    opt = O.OptimizerOptions(candidates=16, candidates_4=16, n_starts=1, steps=3)
    result = O.optimize(TC1, "linear", "energy", opt=opt)
    base = O.baseline(TC1, opt=opt)
    row = {"robot": "ur5", **cli.optimize_dict(TC1, result, base)}
    row["energy_J"] = result.energy            # the motion is beyond the speed limit: its energy all the same
    results = tmp_path / "best.json"
    results.write_text(json.dumps(row, default=float))
    out = tmp_path / "best.csv"
    rc, stdout, _ = _main(capsys, ["export", str(results), "--format", "csv", "--rate", "500", "--out", str(out),
                                   "--force"])
    assert rc == 3 and out.exists()
    rc, stdout, err = _main(capsys, ["verify", str(out), "--robot", "ur5", "--task", "paper-tc1", "--json"])
    assert rc == 0, err
    rep = json.loads(stdout)
    assert rep["samples"] == 376
    assert rep["energy_J"] == pytest.approx(result.energy, rel=1e-3)
    assert rep["max_tracking_error_rad"] < 1e-3


def test_help_and_argument_errors_import_no_jax():
    import subprocess
    import sys

    code = ("import json, sys; from jaxenergy import cli; rc = [cli.main(a) for a in json.loads(sys.argv[1])]; "
            "print(json.dumps([rc, 'jax' in sys.modules]))")
    argvs = [["export", "--help"], ["animate", "--help"], ["export", "r.json", "--format", "xml", "--out", "m"],
             ["animate", "r.json"]]
    proc = subprocess.run([sys.executable, "-c", code, json.dumps(argvs)], capture_output=True, text=True, timeout=120)
    rc, jax_imported = json.loads(proc.stdout.splitlines()[-1])
    assert rc == [0, 0, 2, 2] and not jax_imported, proc.stderr


def test_study_and_time_law_rows_are_read(tmp_path):
    """A study's row names its built-in task as test_case; a co-designed time law travels."""
    root = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "experiments", "results")
    rows = json.load(open(os.path.join(root, "beyond.json")))["rows"]
    motion = X.read_motion(os.path.join(root, "beyond.json"), 0)
    assert motion.task == TC1 and motion.profile == rows[0]["profile"] and list(motion.params) == rows[0]["params"]
    assert motion.law is None and motion.robot.name == "ur5" and motion.energy_J == rows[0]["energy_J"]
    laws = json.load(open(os.path.join(root, "beyond_timelaw.json")))["rows"]
    k = next(i for i, r in enumerate(laws) if r.get("time_law_params"))
    motion = X.read_motion(os.path.join(root, "beyond_timelaw.json"), k)
    assert motion.law == tuple(laws[k]["time_law_params"])


@pytest.mark.slow
def test_a_time_law_row_exports_its_own_speed_law():
    """A co-designed time law (beyond_timelaw.json) travels with the row: at 1 kHz, the row's
    own grid, the ticks' energy is the row's."""
    path = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "experiments", "results",
                        "beyond_timelaw.json")
    rows = json.load(open(path))["rows"]
    k = next(i for i, r in enumerate(rows) if r.get("time_law_params"))
    traj = X.control_trajectory(X.read_motion(path, k), 1000.0)
    assert traj.energy_J == pytest.approx(rows[k]["energy_J"], rel=1e-9)
