"""Never a wrong number reported as a result: verification checks the figures a results file
claims, and the row cache of ``reproduce`` is validated before it is trusted.

* ``jaxenergy verify`` recomputes each row's energy, saving and manipulability index (and the
  other figures it states) from its task and parameters and fails a row whose claim
  disagrees (jaxenergy.verify.check_claims, CLAIM_RTOL = 1e-6).
* A cache entry that is corrupt, edited (1e9 J, with or without a recomputed hash), stale,
  ``{}`` or for another row is recomputed; results.md shows the true value.
* Inputs that raised tracebacks are one-line errors.

Small optimiser budgets and one row (test case 1, constant angles) keep this cheap: the
compiled exact kernel is the optimiser's, shared by every test here.
"""

import json
import logging
import math
import os

import pytest

from jaxenergy import paper as R
from jaxenergy import verify as vf
from jaxenergy.cli import format_claims, main, optimize_dict
from jaxenergy.errors import JaxEnergyError
from jaxenergy.optimizer import OptimizerOptions, baseline, optimize
from jaxenergy.results import CLAIMS, REQUIRED_CLAIMS, load_rows, schema_problems
from jaxenergy.taskfile import paper_tc1

QUICK = OptimizerOptions(candidates=64, candidates_4=64, n_starts=2, steps=10)
TC1 = paper_tc1()
SUBSET = dict(cases=("paper-tc1",), objectives=("energy",), profiles=("constant",), opt=QUICK, figures=False)


@pytest.fixture(scope="module")
def row():
    """A genuine ``jaxenergy optimize --out`` row (constant angles on test case 1, quick budget)."""
    result = optimize(TC1, "constant", "energy", opt=QUICK)
    return json.loads(json.dumps(optimize_dict(TC1, result, baseline(TC1, opt=QUICK))))


# ----------------------------------------------------------------------------- claims


def test_an_untampered_row_passes(row):
    (rep,) = vf.check_claims([row])
    assert rep["claims_ok"]
    # every figure the row states is recomputed, the three required ones included
    assert set(REQUIRED_CLAIMS) <= set(rep["claims"]) and set(rep["claims"]) == set(CLAIMS) & set(row)
    assert {"baseline_energy_J", "peak_motor_torque_Nm"} <= set(rep["claims"])
    for name, c in rep["claims"].items():
        assert c["ok"] and c["reason"] == "", name
        # same model, same compiled kernel: equal to round-off (measured: bit for bit)
        assert c["file"] == pytest.approx(c["recomputed"], rel=1e-12, abs=1e-12), name


def _edit(row, **kw):
    out = dict(row)
    for k, v in kw.items():
        if v is KeyError:
            out.pop(k)
        else:
            out[k] = v
    return out


@pytest.mark.parametrize("claim, value, reason", [
    ("energy_J", 1e9, "1000000000 J in the file, recomputed"),
    ("energy_J", float("nan"), "nan in the file: expected a finite number"),
    ("energy_J", None, "null in the file"),
    ("energy_J", "73.2", "str in the file"),
    ("energy_J", KeyError, "absent"),
    ("saving_percent", "+0.01", "% in the file, recomputed"),
    ("saving_percent", float("inf"), "expected a finite number"),
    ("manipulability_index", "*1.001", "s in the file, recomputed"),
    ("manipulability_index", KeyError, "absent"),
    ("baseline_energy_J", "*1.00001", "J in the file, recomputed"),
    ("peak_motor_torque_Nm", "*2", "Nm in the file, recomputed"),
])
def test_a_tampered_claim_fails_and_is_named(row, claim, value, reason):
    if isinstance(value, str) and value[0] in "+*":
        value = row[claim] + float(value[1:]) if value[0] == "+" else row[claim] * float(value[1:])
    (rep,) = vf.check_claims([row, _edit(row, **{claim: value})])[1:]
    assert not rep["claims_ok"]
    bad = {k: c for k, c in rep["claims"].items() if not c["ok"]}
    assert list(bad) == [claim]  # only the edited claim
    assert reason in bad[claim]["reason"]
    assert math.isfinite(bad[claim]["recomputed"])
    assert bad[claim]["recomputed"] == pytest.approx(row[claim], rel=1e-12)


def test_tolerance_is_one_millionth():
    """Inside 1e-6 relative passes, outside fails; near zero the absolute floor applies."""
    assert vf.CLAIM_RTOL == 1e-6
    assert vf.compare_claim("energy_J", 100.0 * (1 + 0.9e-6), 100.0)["ok"]
    assert not vf.compare_claim("energy_J", 100.0 * (1 + 1.1e-6), 100.0)["ok"]
    assert vf.compare_claim("saving_percent", 5e-5, 0.0)["ok"]       # a baseline row's 0 %
    assert not vf.compare_claim("saving_percent", 1e-3, 0.0)["ok"]
    assert not vf.compare_claim("energy_J", 100.0, float("nan"))["ok"]  # recomputed not finite
    assert not vf.compare_claim("energy_J", True, 1.0)["ok"]            # a bool is no number


def test_which_rows_must_state_claims(row):
    plan = {k: row[k] for k in ("task_spec", "profile", "params")}
    # a motion to simulate states nothing: nothing is recomputed, nothing fails (its bounds and
    # grid are checked, in Python)
    (rep,) = vf.check_claims([plan])
    assert rep["claims_ok"] and rep["claims"] == {} and sorted(rep["statements"]) == ["bounds", "grid"]
    # a row that names its objective (optimize, reproduce) states the three required claims
    (rep,) = vf.check_claims([dict(plan, objective="energy")])
    assert not rep["claims_ok"] and sorted(rep["claims"]) == sorted(REQUIRED_CLAIMS)
    assert all("absent" in c["reason"] and c["file"] is None for c in rep["claims"].values())
    # so does a row that states one of them
    (rep,) = vf.check_claims([dict(plan, energy_J=row["energy_J"])])
    assert rep["claims"]["energy_J"]["ok"] and not rep["claims_ok"]


def test_reproduce_rows_pass_and_a_tampered_results_json_fails(study):
    """results.json of reproduce: every row's claims (the baseline's 0 % saving included) agree;
    the same file with one energy edited to 1e9 fails on that row and that claim only."""
    out, result = study
    rows = json.loads((out / "results.json").read_text())["rows"]
    reps = vf.check_claims(rows)
    assert all(r["claims_ok"] for r in reps) and len(reps) == 2
    assert "manipulability_change_percent" in reps[1]["claims"]
    rows[1]["energy_J"] = 1e9
    reps = vf.check_claims(rows)
    assert reps[0]["claims_ok"] and not reps[1]["claims_ok"]
    assert [k for k, c in reps[1]["claims"].items() if not c["ok"]] == ["energy_J"]


def test_cli_verify_fails_a_tampered_file(tmp_path, capsys, row):
    """`jaxenergy verify` (C MuJoCo): the untampered row passes, the 1e9 J row fails with exit 1,
    named in the JSON report (claims_ok, failed, file vs recomputed) and in the text."""
    path = tmp_path / "results.json"
    path.write_text(json.dumps({"rows": [row, _edit(row, energy_J=1e9)]}))
    assert main(["verify", str(path), "--backend", "mujoco", "--no-cache", "--json"]) == 1
    report = json.loads(capsys.readouterr().out)
    assert report["ok"] is False and report["claims_ok"] is False
    good, bad = report["rows"]
    assert good["ok"] and good["claims_ok"] and good["failed"] == []
    assert not bad["ok"] and not bad["claims_ok"] and bad["failed"] == ["claim energy_J"]  # the physics pass
    assert bad["claims"]["energy_J"]["file"] == 1e9
    assert bad["claims"]["energy_J"]["recomputed"] == pytest.approx(row["energy_J"], rel=1e-12)
    assert bad["energy_planned_J"] == pytest.approx(row["energy_J"], rel=1e-9)
    n = len(set(CLAIMS) & set(row))
    assert good["statements"]["feasible"]["ok"] and good["statements"]["bounds"]["ok"]
    text = format_claims(report["rows"])
    assert text.splitlines()[0].startswith(f"claims: {2 * n - 1} of {2 * n} figures stated by 2 of 2 rows agree")
    assert "row 1 (paper-tc1 energy constant) energy_J: 1000000000 J in the file, recomputed" in text
    # the untampered file alone passes
    path.write_text(json.dumps(row))
    assert main(["verify", str(path), "--backend", "mujoco", "--no-cache"]) == 0
    out = capsys.readouterr().out
    assert "all rows ok" in out and f"claims: {n} of {n} figures stated by 1 of 1 rows agree" in out


def test_cli_verify_shows_progress_and_prints_the_report_if_out_fails(tmp_path, capsys, row, monkeypatch):
    """`jaxenergy verify` is not silent: one line per stage on a plain stream (its rows, time
    and rate), the claims' stage included; -q silences it. A report that cannot be written
    after the work is printed all the same, then one line names the file (exit 2)."""
    import jaxenergy.results

    path = tmp_path / "results.json"
    path.write_text(json.dumps({"rows": [row, row]}))
    argv = ["verify", str(path), "--backend", "mujoco", "--no-cache"]
    calls = []
    assert all(r["claims_ok"] for r in vf.check_claims([row, row], progress=lambda *a: calls.append(a)))
    assert calls == [("claims", 0, 2), ("claims", 2, 2)]
    assert main(argv) == 0
    out, err = capsys.readouterr()
    assert "all rows ok" in out
    lines = err.splitlines()
    assert [line.split("] ", 1)[1].split(":")[0] for line in lines] == [
        f"verify (mujoco) {stage}" for stage in ("plan", "rollout", "inverse", "metrics", "claims")], lines
    assert all(": 2/2 in " in line and " rows/s" in line for line in lines), lines
    assert main([*argv, "-q"]) == 0
    assert capsys.readouterr().err == ""

    def unwritable(target, obj):
        raise PermissionError(13, "Permission denied", str(target))

    monkeypatch.setattr(jaxenergy.results, "write_json", unwritable)
    report = tmp_path / "report.json"
    assert main([*argv, "-q", "--json", "--out", str(report)]) == 2
    out, err = capsys.readouterr()
    assert json.loads(out)["ok"] is True and not report.exists()
    assert err.splitlines() == [f"jaxenergy: error: could not write {report}: Permission denied "
                                "(the result is printed above)"]


# ----------------------------------------------------------------------------- statements


def _as_written(row):
    """The row as ``jaxenergy optimize --out`` writes it: with its outcome (status, feasible)."""
    from jaxenergy.results import outcome

    status = outcome(row["limits"])[0]
    return dict(row, status=status, feasible=status == "feasible")


def test_an_untampered_row_states_its_outcome_bounds_and_grid(row):
    written = _as_written(row)
    assert written["status"] == "limits" and written["feasible"] is False  # TC1's optimum is too fast (ratings)
    (rep,) = vf.check_claims([written])
    assert rep["claims_ok"]
    assert sorted(rep["statements"]) == ["baseline_feasible", "bounds", "feasible", "grid", "status"]
    assert rep["statements"]["status"] == {"file": "limits", "recomputed": "limits", "ok": True, "reason": ""}


@pytest.mark.parametrize("edit, failed, reason", [
    (dict(feasible=True), "feasible", "true in the file, recomputed false"),
    (dict(status="feasible"), "status", '"feasible" in the file, recomputed "limits"'),
    (dict(status="infeasible", feasible=False), "status", '"infeasible" in the file, recomputed "limits"'),
    (dict(baseline_feasible=False), "baseline_feasible", "false in the file, recomputed true"),
    (dict(feasible=1), "feasible", "1 in the file, recomputed false"),
])
def test_a_flipped_outcome_fails(row, edit, failed, reason):
    (rep,) = vf.check_claims([_edit(_as_written(row), **edit)])
    assert not rep["claims_ok"]
    bad = {k: c for k, c in rep["statements"].items() if not c["ok"]}
    assert list(bad) == [failed] and bad[failed]["reason"] == reason
    assert all(c["ok"] for c in rep["claims"].values())  # the figures are the file's


def test_params_outside_their_own_bounds_fail(row):
    params = list(row["params"])
    params[0] = TC1.upper[1] + 0.05            # pitch beyond its bound
    (rep,) = vf.check_claims([_edit(row, params=params)])
    assert not rep["statements"]["bounds"]["ok"]
    assert "params[0] (pitch)" in rep["statements"]["bounds"]["reason"]
    assert "expected within the bounds of pitch" in rep["statements"]["bounds"]["reason"]


@pytest.mark.parametrize("edit, reason", [
    (dict(dt=0.002), "task samples = 751 with duration 0.75 s and dt 0.002 s: expected 376 samples"),
    (dict(dt=0.0005), "expected 1501 samples"),
])
def test_a_time_step_that_disagrees_with_the_samples_fails(row, edit, reason):
    (rep,) = vf.check_claims([_edit(row, task_spec=dict(row["task_spec"], **edit))])
    assert not rep["claims_ok"] and reason in rep["statements"]["grid"]["reason"]
    assert all(c["ok"] for c in rep["claims"].values())  # the figures are of the 751-sample grid


def test_a_stated_grid_must_be_the_tasks(row):
    (rep,) = vf.check_claims([_edit(row, samples=752)])
    assert rep["statements"]["grid"]["reason"] == "samples = 752 in the file: the task's is 751"
    (rep,) = vf.check_claims([_edit(row, samples=751, duration_s=0.75)])
    assert rep["statements"]["grid"]["ok"]


@pytest.fixture(scope="module")
def singular_nominal():
    """A physical optimum on a task whose nominal motion is singular (the wrist line of
    tests/test_infeasible.py, the yaw 0.15 rad off the singular axis), and the row
    ``jaxenergy optimize`` writes for it: ``saving_percent`` and ``baseline_energy_J`` null."""
    import numpy as np

    from test_infeasible import singular_task

    from jaxenergy.api import evaluate_profile_with_limits
    from jaxenergy.cli import nominal_status
    from jaxenergy.optimizer import OptimizeResult, evaluate_candidates
    from jaxenergy.results import limits_report_dict
    from jaxenergy.robot import ur5
    from jaxenergy.taskfile import loads_task

    task = loads_task(singular_task("wrist", free=("pitch", "yaw"), bound=0.15)[0])
    params = [task.nominal[1] + 0.15, task.nominal[2] + 0.15]
    fig = evaluate_candidates(task, "constant", [params], opt=QUICK)
    report = limits_report_dict(evaluate_profile_with_limits(task, "constant", params)[1])
    r = OptimizeResult(task=task.name, profile="constant", objective="energy", params=np.asarray(params),
                       energy=float(fig.energy[0]), manipulability_index=float(fig.manipulability_index[0]),
                       inverse_manipulability=float(fig.inverse_manipulability[0]),
                       min_manipulability=float(fig.min_manipulability[0]),
                       peak_joint_speed=float(fig.peak_joint_speed[0]), peak_motor_torque=float(fig.peak_motor_torque[0]),
                       objective_value=float(fig.energy[0]), winner="descent", converged=np.ones(1, bool),
                       ok=np.ones(1, bool), winner_converged=True, history={}, stages={}, evaluations=1, wall_s=0.0,
                       limits=report, feasible=report["all_ok"], infeasible_reason="")
    base = baseline(task, opt=QUICK)
    return task, r, base, nominal_status(task, ur5())


def test_an_untouched_row_with_a_singular_nominal_passes(singular_nominal):
    task, r, base, status = singular_nominal
    assert status == "infeasible" and not base.feasible[0]
    row = _as_written(json.loads(json.dumps(optimize_dict(task, r, base, status))))
    assert row["saving_percent"] is None and row["baseline_energy_J"] is None and row["baseline_feasible"] is False
    assert row["energy_J"] is not None
    (rep,) = vf.check_claims([row])
    assert rep["claims_ok"], {k: c["reason"] for k, c in {**rep["claims"], **rep["statements"]}.items() if not c["ok"]}
    assert rep["claims"]["saving_percent"] == {"file": None, "recomputed": None, "ok": True, "reason": ""}
    # a saving or a baseline energy stated against the singular nominal fails
    for key in ("saving_percent", "baseline_energy_J"):
        (rep,) = vf.check_claims([_edit(row, **{key: 5.0})])
        assert not rep["claims"][key]["ok"] and "expected null" in rep["claims"][key]["reason"]
    (rep,) = vf.check_claims([_edit(row, baseline_feasible=True)])
    assert not rep["statements"]["baseline_feasible"]["ok"]


def test_optimize_never_calls_a_nominal_feasible_that_evaluate_calls_infeasible(singular_nominal, tmp_path, capsys,
                                                                                 monkeypatch):
    """Even where the optimiser's figures of the nominal said feasible, ``optimize`` reports the
    nominal as ``evaluate`` does (infeasible: exit 4 there), and no saving."""
    from types import SimpleNamespace

    import numpy as np

    import jaxenergy.optimizer as O
    from jaxenergy.taskfile import task_to_toml

    task, r, base, _ = singular_nominal
    path = tmp_path / "wrist.toml"
    path.write_text(task_to_toml(task))
    assert main(["evaluate", str(path), "--json", "--no-cache", "-q"]) == 4
    assert json.loads(capsys.readouterr().out)["status"] == "infeasible"
    believed = SimpleNamespace(energy=np.array([8.3]), feasible=np.array([True]),
                               manipulability_index=base.manipulability_index)
    real = O.baseline
    monkeypatch.setattr(O, "optimize", lambda *a, **k: r)
    # the figures without the limits report believe feasible; the nominal's status comes from
    # its record with the report (what evaluate reads)
    monkeypatch.setattr(O, "baseline", lambda *a, limits=False, **k: real(*a, limits=True, **k) if limits else believed)
    main(["optimize", str(path), "--profile", "constant", "--json", "--no-cache", "-q"])
    d = json.loads(capsys.readouterr().out)
    assert d["baseline_feasible"] is False and d["baseline_energy_J"] is None and d["saving_percent"] is None


@pytest.mark.parametrize("case", ["singular", "paper-tc1", "paper-tc2"])
def test_the_nominal_status_from_the_optimisers_record_is_evaluates(singular_nominal, case):
    """``optimize`` takes the nominal's outcome from the optimiser's record with its limits report
    (no evaluation program of its own): the same outcome ``jaxenergy evaluate`` reports."""
    from jaxenergy.cli import nominal_status
    from jaxenergy.robot import ur5
    from jaxenergy.taskfile import load_builtin

    task = singular_nominal[0] if case == "singular" else load_builtin(case)
    record = baseline(task, opt=QUICK, limits=True)
    assert record.limits is not None and record.energy.shape == (1,)
    assert nominal_status(task, ur5(), record) == nominal_status(task, ur5())
    assert nominal_status(task, ur5(), record) == {"singular": "infeasible", "paper-tc1": "limits",
                                                   "paper-tc2": "feasible"}[case]


def test_a_robot_file_is_stored_relative_to_the_results_file_with_its_hash(tmp_path, monkeypatch, capsys):
    import shutil

    import jaxenergy.verify
    from jaxenergy import cli

    models = os.path.join(os.path.dirname(os.path.abspath(__file__)), "models")
    arm = tmp_path / "arms" / "arm6.xml"
    os.makedirs(arm.parent)
    for name in ("arm6.xml", "arm6.toml"):
        shutil.copy(os.path.join(models, name), arm.parent / name)
    results = tmp_path / "runs" / "today" / "r.json"
    rec = cli.robot_record(str(arm), str(results))
    assert rec["robot"] == os.path.join("..", "..", "arms", "arm6.xml") and len(rec["robot_sha256"]) == 64
    assert cli.robot_record("ur10e", str(results)) == {"robot": "ur10e"}
    assert cli.robot_record(str(arm))["robot"] == str(arm)  # no results file: absolute
    os.makedirs(results.parent)
    results.write_text(json.dumps({"rows": [{"task": "paper-tc1", "profile": "none", "params": [], **rec}]}))
    seen = []

    class Loaded(Exception):
        pass

    def stub(rows, robot, **kw):
        seen.append(robot)
        raise Loaded

    monkeypatch.setattr(jaxenergy.verify, "verify_rows", stub)
    monkeypatch.chdir(tmp_path / "arms")   # another folder than the one it was written from
    with pytest.raises(Loaded):           # the robot was found and loaded: the simulation is not the point
        main(["verify", str(results), "--no-cache", "-q"])
    assert seen and seen[0].n_joints == 6
    # the model or its drive changed since: one line, exit 2
    with open(arm.parent / "arm6.toml", "a") as f:
        f.write("\n# edited\n")
    assert main(["verify", str(results), "--no-cache", "-q"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "content hash" in err[0] and "changed since the rows were computed" in err[0]
    os.remove(arm)
    assert main(["verify", str(results), "--no-cache", "-q"]) == 2
    assert "not found" in capsys.readouterr().err


# ----------------------------------------------------------------------------- one-line errors


def _spec(**kw):
    return dict(TC1.to_dict(), **kw)


@pytest.mark.parametrize("content, match", [
    (bytes(range(256)), "not UTF-8 text"),
    (b"\x89PNG\r\n\x1a\n\x00\x00", "not UTF-8 text"),
    (b"[" * 100000, "not a JSON results file|not valid JSON"),
    (b'{"rows": [{"task_spec": %s, "profile": "none", "params": []}]}' % json.dumps(_spec(duration=-1)).encode(),
     "duration = -1: expected a positive number"),
    (b'{"rows": [{"task_spec": %s, "profile": "none", "params": []}]}' % json.dumps(_spec(samples=10**9)).encode(),
     "samples = 1000000000: expected at most"),
    (b'{"rows": [{"task": "paper-tc1", "profile": "constant", "params": {"pitch": 1.5, "yaw": 4.7}}]}',
     r'params = \{"pitch": 1.5, "yaw": 4.7\}: expected a list of 2 numbers \[pitch, yaw\]'),
    (b'{"rows": [{"task": "paper-tc1", "profile": "constant", "params": "1.5,4.7"}]}', "expected a list of 2"),
    (b'{"rows": [{"task": 5, "profile": "none"}]}', "task = 5: expected a built-in task name"),
    (b'{"rows": [{"task": "paper-tc1", "profile": 3}]}', "profile 3: unknown"),
    (b'{"rows": [{"task_spec": [1, 2], "profile": "none"}]}', r"task_spec = \[1, 2\]: expected an object"),
    (b'{"rows": [7]}', "results row 0: 7: expected an object"),
])
def test_bad_results_files_are_one_line_errors(tmp_path, capsys, content, match):
    path = tmp_path / "results.json"
    path.write_bytes(content)
    with pytest.raises(JaxEnergyError, match=match) as e:
        load_rows(path)
    assert "\n" not in str(e.value)
    assert main(["verify", str(path), "--no-cache"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("jaxenergy: error: ") and err.count("\n") == 1 and "Traceback" not in err


# ----------------------------------------------------------------------------- the row cache


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("trust-study")
    return out, R.reproduce(str(out), **SUBSET)


def _entry_path(out):
    (name,) = [f for f in os.listdir(out / "rows") if "-energy-constant-" in f]
    return out / "rows" / name


def _rehash(entry):
    entry["sha256"] = R.content_hash(entry["row"])
    return entry


def _tamper(good: str, how: str):
    """The text of a tampered cache file, and a phrase of the reason it must be rejected for."""
    entry = json.loads(good)
    if how == "1e9 J":
        entry["row"]["energy_J"] = 1e9
        return json.dumps(entry), "content hash mismatch"
    if how == "1e9 J, hash recomputed":
        entry["row"]["energy_J"] = 1e9
        return json.dumps(_rehash(entry)), "energy_J: 1000000000 J in the file, recomputed"
    if how == "saving edited, hash recomputed":
        entry["row"]["saving_percent"] += 5.0
        return json.dumps(_rehash(entry)), "figures disagree"
    if how == "{}":
        return "{}", "not a row-cache entry: cache_schema: missing"
    if how == "wrong fingerprint":
        entry["code_fingerprint"] = "0" * 16
        return json.dumps(entry), "stale: written by code '0000000000000000'"
    if how == "wrong key":
        entry["key"] = "f" * 20
        return json.dumps(entry), "an entry of another row"
    if how == "truncated JSON":
        return good[:len(good) // 2], "not valid JSON"
    if how == "binary":
        return b"\x80\x00\xff" * 10, "not UTF-8 text"
    if how == "the old layout (a bare row)":
        return json.dumps(entry["row"]), "not a row-cache entry"
    if how == "energy_J removed, hash recomputed":
        del entry["row"]["energy_J"]
        return json.dumps(_rehash(entry)), "energy_J: missing, expected a finite number"
    if how == "energy_J a string, hash recomputed":
        entry["row"]["energy_J"] = "73"
        return json.dumps(_rehash(entry)), 'energy_J = "73": expected a finite number'
    if how == "another profile's row, hash recomputed":
        entry["row"]["profile"] = "linear"
        return json.dumps(_rehash(entry)), 'profile = "linear": expected "constant"'
    if how == "params of the wrong count, hash recomputed":
        entry["row"]["params"] = [1.5]
        return json.dumps(_rehash(entry)), "expected 2 values"
    if how == "params outside the bounds, hash recomputed":
        entry["row"]["params"] = [0.0, 0.0]
        return json.dumps(_rehash(entry)), "expected within the bounds"
    if how == "not an object":
        return "[1, 2, 3]", "expected an object"
    raise AssertionError(how)


TAMPERED = ["1e9 J", "1e9 J, hash recomputed", "saving edited, hash recomputed", "{}", "wrong fingerprint",
            "wrong key", "truncated JSON", "binary", "the old layout (a bare row)", "energy_J removed, hash recomputed",
            "energy_J a string, hash recomputed", "another profile's row, hash recomputed",
            "params of the wrong count, hash recomputed", "params outside the bounds, hash recomputed", "not an object"]


@pytest.mark.parametrize("how", TAMPERED)
def test_a_tampered_cache_entry_is_recomputed(study, caplog, how):
    out, result = study
    path = _entry_path(out)
    good = path.read_text()
    true = result["rows"][1]
    text, reason = _tamper(good, how)
    (path.write_bytes if isinstance(text, bytes) else path.write_text)(text)
    with caplog.at_level(logging.WARNING, logger="jaxenergy.paper"):
        again = R.reproduce(str(out), **SUBSET)
    # recomputed, said so (log and results.json), never trusted
    (rec,) = again["row_cache"]["recomputed"]
    assert rec["file"] == path.name and reason in rec["reason"], rec
    assert again["row_cache"]["reused"] == 0
    assert any(path.name in m and "recomputing" in m for m in caplog.messages)
    # the true figures in results.json and results.md, no 1e9 J
    assert again["rows"][1]["energy_J"] == pytest.approx(true["energy_J"], abs=1e-9)
    assert again["rows"][1]["saving_percent"] == pytest.approx(true["saving_percent"], abs=1e-9)
    md = (out / "results.md").read_text()
    assert f"| Constant pitch and yaw | {true['energy_J']:.2f} (214.5) |" in md and "1000000000" not in md
    # the entry is written again, valid
    row, why = R.load_cached_row(str(path), json.loads(path.read_text())["key"], "paper-tc1", "energy", "constant")
    assert why == ""
    strip = lambda r: {k: v for k, v in r.items() if k != "optimizer"}  # noqa: E731  (its wall times differ)
    assert strip(row) == strip(json.loads(good)["row"])


def test_a_valid_entry_is_reused(study, monkeypatch):
    out, result = study
    monkeypatch.setattr(R, "optimize_many", lambda *a, **k: pytest.fail("a valid cached row was optimised again"))
    cached = json.loads(_entry_path(out).read_text())["row"]
    again = R.reproduce(str(out), **SUBSET)
    assert again["row_cache"] == {"reused": 1, "recomputed": []}
    assert again["rows"][1] == cached  # the cached row itself
    assert again["rows"][1]["energy_J"] == result["rows"][1]["energy_J"]


def test_the_entry_carries_key_fingerprint_and_hash(study):
    out, _ = study
    entry = json.loads(_entry_path(out).read_text())
    assert sorted(entry) == ["cache_schema", "code_fingerprint", "key", "row", "sha256"]
    assert entry["cache_schema"] == R.CACHE_SCHEMA and entry["code_fingerprint"] == R.code_fingerprint()
    assert entry["key"] in _entry_path(out).name
    assert entry["sha256"] == R.content_hash(entry["row"])
    assert schema_problems(entry["row"], R.ROW_SCHEMA) == []
