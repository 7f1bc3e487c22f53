"""The studies' shared runner (jaxenergy.study.run) as each experiment script uses it: a bad
argument is one line and exit 2 before any work, ``--help`` runs nothing, Ctrl-C is exit 130
without a traceback, and a rerun into the same folder reuses only chunks of its own
configuration (a chunk of another configuration, or an edited or truncated one, is recomputed).

The bookkeeping tests replace the optimisation by a fake whose figures name the family and the
task, so that the rows a run returns can be traced to the configuration that computed them."""

from __future__ import annotations

import importlib.util
import json
import os
from types import SimpleNamespace

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _script(name):
    spec = importlib.util.spec_from_file_location(f"study_script_{name}", os.path.join(ROOT, "experiments", f"{name}.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def scripts():
    return {n: _script(n) for n in ("sweep_workspace", "sweep_bounds", "sweep_duration", "sensitivity",
                                    "calibrate_paper", "ur_family", "reproduce_paper", "beyond")}


def _no_work(*a, **k):
    raise AssertionError("the study ran although its arguments are bad")


@pytest.fixture
def a_file(tmp_path):
    p = tmp_path / "a_file"
    p.write_text("x")
    return str(p)


BAD = [
    ("sweep_workspace", ["--out", "{file}"], "exists and is not a folder"),
    ("sweep_workspace", ["--out", "{file}/sub"], "is not a folder"),
    ("sweep_workspace", ["--out", "{tmp}/o", "--family", "poly9"], "unknown profile 'poly9'"),
    ("sweep_workspace", ["--out", "{tmp}/o", "--tasks", "0"], "argument --tasks: '0': expected a positive integer"),
    ("sweep_workspace", ["--out", "{tmp}/o", "--chunk", "0"], "argument --chunk: '0': expected a positive integer"),
    ("sweep_workspace", ["--out", "{tmp}/o", "--batch", "0"], "argument --batch: '0': expected a positive integer"),
    ("sweep_workspace", ["--out", "{tmp}/o", "--tasks", "-3"], "argument --tasks: '-3': expected a positive integer"),
    ("sweep_workspace", ["--out", "{tmp}/o", "--tasks", "many"], "argument --tasks: 'many': expected a positive"),
    ("sweep_workspace", ["--out", "{tmp}/o", "--seed", "x"], "argument --seed: invalid int value: 'x'"),
    ("sweep_workspace", [], "the following arguments are required: --out"),
    ("sweep_bounds", ["--out", "{file}"], "exists and is not a folder"),
    ("sweep_duration", ["--out", "{file}"], "exists and is not a folder"),
    ("calibrate_paper", ["--out", "{file}"], "exists and is not a folder"),
    ("sensitivity", ["--out", "{tmp}/o", "--task", "paper-tc9"], "paper-tc9"),
    ("sensitivity", ["--out", "{tmp}/o", "--task", "paper-tc1", "--profile", "poly9"], "unknown profile 'poly9'"),
    ("sensitivity", ["--out", "{file}", "--task", "paper-tc1"], "exists and is not a folder"),
    ("ur_family", ["--robots", "ur5,ur99", "--out", "{tmp}/u"], "robot 'ur99' in --robots 'ur5,ur99'"),
    ("ur_family", ["--families", "poly9", "--out", "{tmp}/u"], "unknown profile 'poly9'"),
    ("ur_family", ["--out", "{file}/u"], "is not a folder"),
    ("reproduce_paper", ["--out", "{tmp}/r", "--cases", "paper-tc3"], "--cases 'paper-tc3': expected"),
    ("reproduce_paper", ["--out", "{file}"], "exists and is not a folder"),
    ("beyond", ["--out", "{tmp}/b", "--time-law", "--warm", "{tmp}/none.json"], "--warm"),
    # --tool FILE, validated before any work as evaluate --tool
    ("sweep_workspace", ["--out", "{tmp}/o", "--tool", "{tmp}/none.toml"], "none.toml: cannot be read"),
    ("sweep_workspace", ["--out", "{tmp}/o", "--tool", "{file}"], "a_file: invalid TOML"),
    ("sweep_bounds", ["--out", "{tmp}/o", "--tool", "{tool_bad}"], "[tool] payload = -1.0"),
    ("sweep_duration", ["--out", "{tmp}/o", "--tool", "{tmp}/none.toml"], "none.toml: cannot be read"),
    ("sensitivity", ["--out", "{tmp}/o", "--task", "paper-tc1", "--tool", "{tool_bad}"], "[tool] payload = -1.0"),
    ("calibrate_paper", ["--out", "{tmp}/o", "--tool", "{file}"], "a_file: invalid TOML"),
    ("ur_family", ["--out", "{tmp}/u", "--tool", "{tool_none}"], "no [tool] table"),
]


@pytest.mark.parametrize("name,argv,message", BAD, ids=[f"{b[0]}:{' '.join(b[1])}" for b in BAD])
def test_bad_argument_is_one_line_exit_2_before_any_work(scripts, tmp_path, a_file, capsys, monkeypatch, name, argv,
                                                         message):
    mod = scripts[name]
    monkeypatch.setattr(mod, "work", _no_work)
    (tmp_path / "bad_tool.toml").write_text("[tool]\npayload = -1.0\n")
    (tmp_path / "no_tool.toml").write_text("[path]\nkind = 'line'\n")
    argv = [a.format(file=a_file, tmp=tmp_path, tool_bad=tmp_path / "bad_tool.toml",
                     tool_none=tmp_path / "no_tool.toml") for a in argv]
    assert mod.main(argv) == 2
    out, err = capsys.readouterr()
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"{name}.py: error: ") and message in lines[0], lines[0]
    assert "Traceback" not in err
    assert not (tmp_path / "o").exists() and not (tmp_path / "r").exists()


def test_unknown_family_lists_every_registered_family(scripts, tmp_path, capsys, monkeypatch):
    from jaxenergy.profiles import profile_names

    mod = scripts["sweep_workspace"]
    monkeypatch.setattr(mod, "work", _no_work)
    assert mod.main(["--out", str(tmp_path / "o"), "--family", "poly9"]) == 2
    err = capsys.readouterr().err
    for name in profile_names():
        assert name in err, name


@pytest.mark.parametrize("name", ["reproduce_paper", "sweep_workspace", "ur_family"])
def test_help_answers_without_running(scripts, capsys, monkeypatch, name):
    mod = scripts[name]
    monkeypatch.setattr(mod, "work", _no_work)
    assert mod.main(["--help"]) == 0
    assert "usage:" in capsys.readouterr().out


def test_ctrl_c_is_exit_130_without_traceback(scripts, tmp_path, capsys, monkeypatch):
    mod = scripts["sweep_workspace"]

    def interrupted(args, argv):
        raise KeyboardInterrupt

    monkeypatch.setattr(mod, "work", interrupted)
    assert mod.main(["--out", str(tmp_path / "o"), "--quick"]) == 130
    err = capsys.readouterr().err
    assert err.strip().splitlines() == [f"sweep_workspace.py: interrupted; the finished chunks stay in {tmp_path / 'o'} "
                                        "(rerun the same command to resume)"]


# ---------------------------------------------------------------- resume keyed by the configuration


@pytest.fixture
def fake_sweep(monkeypatch):
    """optimize_tasks replaced: each task's nominal energy encodes the family and the task's start."""
    import jaxenergy.study
    import jaxenergy.sweep

    calls = []
    code = {"poly5": 1000.0, "constant": 2000.0}
    size = {"poly5": 4, "constant": 2}

    def fake(tasks, family, robot=None, opt=None, chunk=None):
        calls.append((family, len(tasks), robot))
        n = len(tasks)
        nominal = np.array([code[family] + abs(t.start[0]) % 1 for t in tasks], dtype=float)
        return SimpleNamespace(kind=family, status=np.array(["ok"] * n), reason=np.array([""] * n),
                               nominal_energy=nominal, energy=nominal - 1, saving_percent=np.ones(n),
                               feasible=np.ones(n, bool), nominal_feasible=np.ones(n, bool),
                               peak_joint_speed=np.ones(n), min_manipulability=np.ones(n),
                               winner=np.array(["x"] * n), params=np.zeros((n, size[family])), results=None)

    def fake_enforced(tasks, family, opt, batch, robot=None):
        calls.append((family + " enforced", len(tasks), robot))
        return [SimpleNamespace(status="ok", feasible=True, energy=code[family] + 0.5, params=np.zeros(size[family]))
                for _ in tasks]

    monkeypatch.setattr(jaxenergy.sweep, "optimize_tasks", fake)
    monkeypatch.setattr(jaxenergy.study, "enforced_optima", fake_enforced)
    monkeypatch.setattr(jaxenergy.sweep, "throughput", lambda n, s: {"tasks": n, "seconds": s})
    return calls


def _workspace(mod, out, *extra):
    assert mod.main(["--out", str(out), "--quick", "--tasks", "4", "--chunk", "2", *extra]) == 0
    from jaxenergy.study import read_csv

    rows = read_csv(out / "sweep_workspace.csv")
    return rows, json.loads((out / "summary.json").read_text())


def _families_of(rows):
    return {int(float(r["nominal_J"])) // 1000 for r in rows if r["status"] == "ok"}


def test_rerun_resumes_only_its_own_configuration(scripts, tmp_path, fake_sweep, monkeypatch):
    mod = scripts["sweep_workspace"]
    monkeypatch.setattr(mod, "saving_map", lambda *a: None)
    out = tmp_path / "ws"
    rows, summary = _workspace(mod, out, "--family", "poly5")
    first = len(fake_sweep)
    assert first >= 1 and _families_of(rows) == {1} and summary["family"] == "poly5" and summary["tasks"] == 4
    # the same configuration: every chunk reused, nothing computed, the same rows
    rows2, summary2 = _workspace(mod, out, "--family", "poly5")
    assert len(fake_sweep) == first and rows2 == rows and summary2["config_key"] == summary["config_key"]
    # another family into the same folder: recomputed, never the old rows under the new name
    rows3, summary3 = _workspace(mod, out, "--family", "constant")
    assert len(fake_sweep) > first and all(c[0].startswith("constant") for c in fake_sweep[first:])
    assert _families_of(rows3) == {2} and summary3["family"] == "constant"
    assert summary3["config_key"] != summary["config_key"]
    # another seed: other lines, recomputed
    n = len(fake_sweep)
    rows4, _ = _workspace(mod, out, "--family", "constant", "--seed", "1")
    assert len(fake_sweep) > n
    assert [r["start_x"] for r in rows4] != [r["start_x"] for r in rows3]
    # another optimiser (the full one instead of --quick's): the key differs
    from jaxenergy.optimizer import OptimizerOptions
    from jaxenergy.study import config_key, quick_optimizer

    assert config_key("s", {"optimizer": quick_optimizer().to_dict()}) != config_key("s", {"optimizer":
                                                                                          OptimizerOptions().to_dict()})


def test_tool_is_carried_recorded_and_keyed(scripts, tmp_path, fake_sweep, monkeypatch):
    """``--tool FILE``: the arm of every optimisation carries it (the payload lumped into the last
    link), summary.json records it, and it is part of the configuration key (a rerun without it
    into the same folder recomputes)."""
    from jaxenergy.robot import ur5

    mod = scripts["sweep_workspace"]
    monkeypatch.setattr(mod, "saving_map", lambda *a: None)
    tool = tmp_path / "gun.toml"
    tool.write_text("[tool]\ntcp = [0, 0, 0.1, 0, 0, 0]\npayload = 2.0\n")
    out = tmp_path / "ws"
    _, bare = _workspace(mod, out)
    assert bare["tool"] is None and all(c[2] is None for c in fake_sweep)   # the UR5 as it is
    n = len(fake_sweep)
    _, carried = _workspace(mod, out, "--tool", str(tool))
    assert len(fake_sweep) > n and carried["config_key"] != bare["config_key"]
    assert carried["tool"]["payload"] == 2.0 and carried["tool"]["tcp"] == [0, 0, 0.1, 0, 0, 0]
    robot = fake_sweep[-1][2]
    np.testing.assert_allclose(np.sum(robot.mass), np.sum(ur5().mass) + 2.0, rtol=1e-14)
    np.testing.assert_allclose(np.asarray(robot.tool_offset) - np.asarray(ur5().tool_offset), [0, 0, 0.1], atol=1e-15)
    n = len(fake_sweep)
    _, again = _workspace(mod, out)   # back to the bare flange: recomputed, not the tool's rows
    assert len(fake_sweep) > n and again["config_key"] == bare["config_key"] and again["tool"] is None


@pytest.mark.parametrize("damage", ["truncated", "edited", "another_index", "not_json", "empty_object"])
def test_damaged_chunk_is_recomputed(scripts, tmp_path, fake_sweep, monkeypatch, caplog, damage):
    mod = scripts["sweep_workspace"]
    monkeypatch.setattr(mod, "saving_map", lambda *a: None)
    out = tmp_path / "ws"
    rows, _ = _workspace(mod, out)
    chunk0, chunk1 = out / "chunks" / "chunk_00000.json", out / "chunks" / "chunk_00001.json"
    text = chunk0.read_text()
    entry = json.loads(text)
    if damage == "truncated":
        chunk0.write_text(text[: len(text) // 2])
    elif damage == "edited":
        entry["rows"][0][COL_NOMINAL] = "1.5"
        chunk0.write_text(json.dumps(entry))
    elif damage == "another_index":
        chunk0.write_text(chunk1.read_text())
    elif damage == "not_json":
        chunk0.write_bytes(b"\xff\xfe")
    else:
        chunk0.write_text("{}")
    n = len(fake_sweep)
    with caplog.at_level("WARNING", logger="jaxenergy.study"):
        rows2, _ = _workspace(mod, out)
    assert rows2 == rows
    assert any("chunk_00000.json" in r.getMessage() and "recomputing" in r.getMessage() for r in caplog.records)
    # only chunk 0 recomputed (chunk 1 was valid): one unconstrained and one enforced call at most
    assert len(fake_sweep) - n <= 2


COL_NOMINAL = 7   # index of nominal_J in experiments/sweep_workspace.py COLUMNS


def test_chunk_store_key_columns_and_sizes(tmp_path):
    from jaxenergy.errors import JaxEnergyError
    from jaxenergy.study import ChunkStore

    a = ChunkStore(tmp_path, ["x", "y"], "key-a")
    a.save(0, [{"x": 1, "y": "u"}, {"x": 2.5, "y": "v"}])
    assert a.problem(0, 2) == "" and a.rows([2]) == [{"x": "1", "y": "u"}, {"x": "2.5", "y": "v"}]
    assert a.problem(0, 3) == "2 rows: expected 3"
    assert "another configuration" in ChunkStore(tmp_path, ["x", "y"], "key-b").problem(0, 2)
    assert ChunkStore(tmp_path, ["x", "z"], "key-a").problem(0, 2) == "columns differ from this study's"
    assert a.problem(1, 2) == "absent"
    with pytest.raises(JaxEnergyError, match="chunk 1 of 2 .*absent"):
        a.rows([2, 2])


# ---------------------------------------------------------------- the headline: limits enforced


def test_on_corner_of_the_angle_box():
    from jaxenergy.study import on_corner
    from jaxenergy.taskfile import paper_tc1

    tc1 = paper_tc1()
    (p_lo, y_lo), (p_up, y_up) = ([b[i] for i in tc1.free_index] for b in (tc1.lower, tc1.upper))
    assert on_corner(tc1, "constant", [p_up, y_lo]) and on_corner(tc1, "poly5", [p_lo, p_up, y_up, y_up])
    assert not on_corner(tc1, "constant", [p_up, 0.5 * (y_lo + y_up)])     # on an edge, not a corner
    assert not on_corner(tc1, "constant", [p_up - 1e-3, y_lo])
    assert on_corner(tc1, "constant", [p_up - 1e-9, y_lo])                 # within CORNER_RTOL of the range
    assert not on_corner(tc1, "constant", [float("nan"), y_lo])


def test_headline_counts_and_markdown():
    from jaxenergy.study import headline, headline_markdown

    rows = [dict(family="poly5", status="ok", feasible="False", saving_percent="30", enforced_status="feasible",
                 enforced_saving_percent="10", corner="True", enforced_corner="False"),
            dict(family="poly5", status="ok", feasible="False", saving_percent="20", enforced_status="limits",
                 enforced_saving_percent="15", corner="True", enforced_corner="False"),
            dict(family="poly5", status="unreachable", feasible="", saving_percent="", enforced_status="unreachable",
                 enforced_saving_percent="", corner="", enforced_corner="")]
    h = headline(rows)["poly5"]
    assert h["points"] == 2 and h["enforced_feasible"] == 1 and h["enforced_infeasible"] == 1
    assert h["unconstrained_feasible"] == 0 and h["corner_unconstrained"] == 2
    assert h["saving_percent_enforced_feasible"]["mean"] == 10.0           # over the feasible points only
    assert h["saving_percent_unconstrained"]["mean"] == 25.0
    md = headline_markdown("Sweep", {"poly5": h})
    assert "| poly5 | 2 | 1 of 2 | 10.00 (10.00, 10.00) | 0 of 2 | 25.00 (20.00, 30.00) | 2 of 2 |" in md
    assert "poly5: 2 of 2 unconstrained optima lie on a corner of the angle box" in md


def test_optimum_point_and_points_markdown():
    """The headline of the studies of a few points (sensitivity, calibration, UR family): the
    optimum with the limits enforced, named feasible or not, beside the unconstrained one, its
    saving against the same nominal, and the corner of the angle box."""
    from jaxenergy.study import optimum_point, points_markdown
    from jaxenergy.taskfile import paper_tc1

    tc1 = paper_tc1()
    (p_lo, y_lo), (p_up, y_up) = ([b[i] for i in tc1.free_index] for b in (tc1.lower, tc1.upper))
    free = SimpleNamespace(status="ok", energy=60.0, feasible=False, infeasible_reason="speed", params=[p_up, y_lo])
    held = SimpleNamespace(status="ok", energy=75.0, feasible=True, infeasible_reason="", params=[0.1, 4.9])
    pt = optimum_point(tc1, "constant", 80.0, free, held)
    assert pt["enforced"]["status"] == "feasible" and pt["enforced"]["saving_percent"] == pytest.approx(6.25)
    assert pt["unconstrained"]["status"] == "limits" and pt["unconstrained"]["saving_percent"] == pytest.approx(25.0)
    assert pt["unconstrained"]["corner"] and not pt["enforced"]["corner"]
    failed = SimpleNamespace(status="singular", energy=float("nan"), feasible=False, infeasible_reason="why",
                             params=[float("nan")] * 2)
    assert optimum_point(tc1, "constant", 80.0, free, failed)["enforced"]["status"] == "singular"
    md = points_markdown("Study", [("tc1", pt), ("far", {"family": "constant", "unreachable": "out"})])
    assert "| tc1 | constant | 80.00 | 75.00 | 6.25 | feasible | 60.00 * | 25.00 | no |" in md
    assert "| far | constant | out of reach |" in md
    assert "constant: 1 of 1 unconstrained optima lie on a corner of the angle box" in md
