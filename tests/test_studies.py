"""The study scripts' --quick modes end to end (experiments/sensitivity.py, sweep_duration.py,
sweep_bounds.py, calibrate_paper.py), with the values they report checked against references.

The end-to-end runs take 1-3 minutes each on the 2-core CPU (290 s together, 2026-12-18): they are
in the slow suite, which CI runs too (``.ci/run``). The default suite keeps a unit test of the
sweeps' shared loop (:func:`jaxenergy.study.sweep_variants`: parts, rows, resume)."""

from __future__ import annotations

import importlib.util
import json
import os

import numpy as np
import pytest

from jaxenergy.study import read_csv

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_sweep_variants_rows_and_resume(tmp_path, monkeypatch):
    """The loop of the bounds and duration sweeps: one chunk per (case, family), rows in order,
    each task's own describe() and result columns, and a rerun that computes nothing."""
    from types import SimpleNamespace

    import jaxenergy.study
    import jaxenergy.sweep
    from jaxenergy.study import RESULT_COLUMNS, sweep_variants

    calls = []

    def fake(tasks, family, robot=None, opt=None, chunk=None):
        calls.append((family, [float(t.duration) for t in tasks], chunk))
        n = len(tasks)
        f = np.arange(n, dtype=float)
        return SimpleNamespace(kind=family, status=np.array(["ok"] * n), reason=np.array([""] * n),
                               nominal_energy=10 + f, energy=9 + f, saving_percent=f, feasible=np.ones(n, bool),
                               nominal_feasible=np.ones(n, bool), peak_joint_speed=f, min_manipulability=f,
                               winner=np.array(["x"] * n), params=np.zeros((n, 4)), results=None)

    def enforced(tasks, family, opt, batch, robot=None):  # the headline's optima: limits enforced
        assert batch == 7
        return [SimpleNamespace(status="ok", feasible=k % 2 == 0, energy=9.5, params=np.full(4, 0.1))
                for k in range(len(tasks))]

    monkeypatch.setattr(jaxenergy.sweep, "optimize_tasks", fake)
    monkeypatch.setattr(jaxenergy.study, "enforced_optima", enforced)
    cols = ["task", "T"] + RESULT_COLUMNS
    args = (tmp_path, cols, ("paper-tc1", "paper-tc2"), ("linear", "poly5"), (0.5, 1.0),
            lambda t, T: t.replace(duration=T), lambda T, t: {"T": f"{float(t.duration):g}"}, None, 7, "test", "key-1")
    rows, computed, _ = sweep_variants(*args)
    assert computed == 8 and len(calls) == 4
    assert [c[0] for c in calls] == ["linear", "poly5", "linear", "poly5"] and all(c[2] == 7 for c in calls)
    assert [(r["task"], r["family"], r["T"], r["nominal_J"]) for r in rows[:3]] == [
        ("paper-tc1", "linear", "0.5", "10"), ("paper-tc1", "linear", "1", "11"), ("paper-tc1", "poly5", "0.5", "10")]
    assert rows[-1]["task"] == "paper-tc2" and len(rows) == 8
    # the headline beside the unconstrained optimum: enforced energy, its saving against the same
    # nominal, feasible or not per point; neither optimum on a corner of the box (params 0, 0.1)
    assert [(r["enforced_J"], r["enforced_status"], r["enforced_feasible"]) for r in rows[:2]] == [
        ("9.5", "feasible", "True"), ("9.5", "limits", "False")]
    assert float(rows[0]["enforced_saving_percent"]) == pytest.approx(100 * (1 - 9.5 / 10))
    assert float(rows[1]["enforced_saving_percent"]) == pytest.approx(100 * (1 - 9.5 / 11))
    assert {r["corner"] for r in rows} == {"False"} and {r["enforced_corner"] for r in rows} == {"False"}
    rows2, computed2, _ = sweep_variants(*args)  # resumed: every chunk is on disk
    assert computed2 == 0 and len(calls) == 4 and rows2 == rows
    rows3, computed3, _ = sweep_variants(*args[:-1], "key-2")  # another configuration: every chunk recomputed
    assert computed3 == 8 and len(calls) == 8 and rows3 == rows


def _script(name):
    spec = importlib.util.spec_from_file_location(name, os.path.join(ROOT, "experiments", f"{name}.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.slow
def test_sensitivity_quick_autodiff_equals_central_differences(tmp_path):
    mod = _script("sensitivity")
    assert mod.main(["--task", "paper-tc1", "--quick", "--out", str(tmp_path)]) == 0
    d = json.loads((tmp_path / "sensitivity.json").read_text())
    assert d["task"] == "paper-tc1" and d["energy_J"] == pytest.approx(82.22, abs=0.01)
    names = set(d["elasticities"])
    # every parameter group by autodiff (one reverse pass), exact and smoothed models
    assert {n.split("[")[0] for n in names} == set(mod.PARAMETERS)
    assert names == set(d["elasticities_smoothed"]) == set(d["optimum"]["envelope"]) \
        == set(d["optimum"]["envelope_smoothed"])
    # central differences on a sample: one entry of every field
    sample = set(d["fd_sample"])
    assert sample <= names and {n.split("[")[0] for n in sample} == set(mod.PARAMETERS)
    assert sample == set(d["elasticities_fd"]) == set(d["optimum"]["envelope_fd"]) == set(d["elasticities_smoothed_fd"])
    # float64 autodiff against central differences (relative step 1e-4 of p). The exact energy is
    # piecewise smooth (a sample's power changing sign within the step): measured 8.3e-6 relative
    # at worst (gear_ratio[1]); the smoothed one 1.3e-7.
    large = 0
    for model, rel in (("", 5e-5), ("_smoothed", 1e-5)):
        for ad, fd in ((d["elasticities" + model], d["elasticities" + model + "_fd"]),
                       (d["optimum"]["envelope" + model], d["optimum"]["envelope" + model + "_fd"])):
            for n in fd:
                if abs(ad[n]) > 1e-12:
                    assert abs(ad[n] - fd[n]) <= rel * abs(ad[n]), (model, n, ad[n], fd[n])
                    large += abs(ad[n]) > 1e-2
                else:  # a parameter the energy does not see
                    assert abs(fd[n]) <= 1e-12, (n, fd[n])
    assert large >= 40
    # the smoothed model is a different energy (softplus adds to it), the exact one the reported
    assert d["energy_smoothed_J"] > d["energy_J"]
    # the resistance enters the copper loss only: its elasticity is the copper-loss share, in (0, 1)
    assert 0 < d["elasticities"]["motor_R[2]"] < 1
    opt = d["optimum"]
    assert opt["saving_percent"] == pytest.approx(100 * (1 - opt["energy_J"] / d["energy_J"]))
    assert len(opt["reoptimised"]) == 2
    for n, v in opt["reoptimised"].items():  # re-optimised and envelope agree to the step's order
        assert abs(v - opt["envelope"][n]) <= 0.05 * abs(opt["envelope"][n]) + 1e-3, (n, v, opt["envelope"][n])
    # the headline: the optimum with the limits enforced beside the unconstrained one (whose
    # elasticities these are), each saving against the nominal, named feasible or not
    h = d["headline"]
    assert h["unconstrained"]["energy_J"] == opt["energy_J"] and h["nominal_J"] == d["energy_J"]
    import jaxenergy as je

    tc1 = je.paper_tc1()
    metrics, summary = je.evaluate_profile_with_limits(tc1, "poly5", h["enforced"]["params"])
    np.testing.assert_allclose(h["enforced"]["energy_J"], float(metrics.energy), rtol=1e-9)
    assert h["enforced"]["saving_percent"] == pytest.approx(100 * (1 - float(metrics.energy) / d["energy_J"]))
    from jaxenergy import limits as lim

    assert h["enforced"]["status"] == ("feasible" if lim.feasible(summary) else "limits")
    md = (tmp_path / "results.md").read_text()
    assert f"| paper-tc1 | poly5 | {d['energy_J']:.2f} | {h['enforced']['energy_J']:.2f}" in md
    rows = read_csv(tmp_path / "sensitivity.csv")
    assert len(rows) == len(names)
    assert (tmp_path / "sensitivity.png").stat().st_size > 1000


def _check_rows(rows, task_of):
    """Every optimised row re-evaluated by the public API (its own task rebuilt): the same energies."""
    import jaxenergy as je
    from jaxenergy import limits as lim

    ok = [r for r in rows if r["status"] == "ok"]
    assert ok
    for r in ok:
        task = task_of(r)
        params = [float(x) for x in r["params"].split(";")]
        e_opt = float(je.evaluate_profile(task, r["family"], params).energy)
        e_nom = float(je.evaluate_profile(task).energy)
        np.testing.assert_allclose(float(r["optimal_J"]), e_opt, rtol=1e-9)  # 10 digits in the CSV
        np.testing.assert_allclose(float(r["nominal_J"]), e_nom, rtol=1e-9)
        assert float(r["saving_percent"]) == pytest.approx(100 * (1 - e_opt / e_nom), abs=1e-6)
        assert e_opt <= e_nom * (1 + 1e-12)
        assert r["feasible"] in ("True", "False") and r["nominal_feasible"] in ("True", "False")
        # the headline: the optimum with the limits enforced, its energy, saving and feasibility
        assert r["enforced_status"] in ("feasible", "limits")
        enforced = [float(x) for x in r["enforced_params"].split(";")]
        metrics, summary = je.evaluate_profile_with_limits(task, r["family"], enforced)
        np.testing.assert_allclose(float(r["enforced_J"]), float(metrics.energy), rtol=1e-9)
        assert float(r["enforced_saving_percent"]) == pytest.approx(100 * (1 - float(metrics.energy) / e_nom), abs=1e-6)
        assert r["enforced_feasible"] == str(bool(lim.feasible(summary))) == str(r["enforced_status"] == "feasible")
        assert r["corner"] in ("True", "False") and r["enforced_corner"] in ("True", "False")
    return ok


@pytest.mark.slow
def test_sweep_duration_and_bounds_quick(tmp_path):
    import jaxenergy as je

    dur, bnd = _script("sweep_duration"), _script("sweep_bounds")
    assert dur.main(["--out", str(tmp_path / "d"), "--quick"]) == 0
    assert bnd.main(["--out", str(tmp_path / "b"), "--quick"]) == 0
    d_rows = read_csv(tmp_path / "d" / "sweep_duration.csv")
    b_rows = read_csv(tmp_path / "b" / "sweep_bounds.csv")
    assert [float(r["duration_s"]) for r in d_rows] == list(dur.QUICK["durations"])
    assert [float(r["bound_deg"]) for r in b_rows] == list(bnd.QUICK["bounds"])
    assert [int(r["samples"]) for r in d_rows] == [601, 751]
    tc1 = je.paper_tc1()
    _check_rows(d_rows, lambda r: dur.scaled(tc1, float(r["duration_s"])))
    _check_rows(b_rows, lambda r: bnd.bounded(tc1, float(r["bound_deg"])))
    # T = 0.75 s and +/-20 deg are both test case 1 as the paper specifies it: the same rows
    a = next(r for r in d_rows if float(r["duration_s"]) == 0.75)
    b = next(r for r in b_rows if float(r["bound_deg"]) == 20)
    for key in ("nominal_J", "optimal_J", "params", "feasible"):
        assert a[key] == b[key], key
    assert float(a["nominal_J"]) == pytest.approx(82.22, abs=0.01)
    # the 0.6 s motion is faster than the paper's: beyond the pi rad/s speed limit like it
    assert next(r for r in d_rows if float(r["duration_s"]) == 0.6)["nominal_feasible"] == "False"
    # a wider box can only help (the narrower box's candidates lie inside it), up to the
    # quick optimiser's reach: the +/-20 deg optimum is at most the +/-10 deg one
    e10, e20 = (float(r["optimal_J"]) for r in b_rows)
    assert e20 <= e10 + 1e-9
    for sub, name in (("d", "sweep_duration.png"), ("b", "sweep_bounds.png")):
        assert (tmp_path / sub / name).stat().st_size > 1000
        summary = json.loads((tmp_path / sub / "summary.json").read_text())
        assert summary["rows"] == 2 and summary["headline"]["poly5"]["points"] == 2
        assert "| poly5 | 2 |" in (tmp_path / sub / "results.md").read_text()


@pytest.mark.slow
def test_calibrate_paper_quick(tmp_path):
    mod = _script("calibrate_paper")
    assert mod.main(["--out", str(tmp_path), "--quick"]) == 0
    d = json.loads((tmp_path / "calibration.json").read_text())
    rows = d["rows"]
    assert [r["profile"] for r in rows] == ["none", "constant", "poly5"]
    assert [r["published_J"] for r in rows] == [220.4, 214.5, 179.9]   # Table 5
    assert rows[0]["ours_default_J"] == pytest.approx(82.22, abs=0.01)
    pub = np.array([r["published_J"] for r in rows])
    ours = np.array([r["ours_default_J"] for r in rows])
    scale = d["readings"]["scale_all"]
    # one common factor: the closed-form least squares of the relative residuals
    s = np.sum(ours / pub) / np.sum((ours / pub) ** 2)
    assert scale["factors"]["scale"] == pytest.approx(s, rel=1e-12)
    bus = d["readings"]["bus"]
    # a constant load P adds P T to every energy (T = 0.75 s): residuals equal to the fit's own
    P = bus["factors"]["bus_W"]
    np.testing.assert_allclose(bus["energies_J"], ours + 0.75 * P, rtol=1e-9)
    res = np.array(bus["energies_J"]) / pub - 1
    assert P > 0 and abs(np.sum(res / pub)) <= 1e-5 * np.sum(np.abs(res) / pub)  # the normal equation of P
    for name, r in d["readings"].items():
        assert r["rms_relative_residual"] >= 0 and len(r["relative_residuals"]) == 3
    assert d["best_physical_reading"] in d["readings"]
    assert (tmp_path / "calibration.csv").stat().st_size > 100
    # the headline of the default model's energy rows: limits enforced beside unconstrained
    head = d["headline"]
    assert [p["point"] for p in head] == ["paper-tc1 constant", "paper-tc1 poly5"]
    for p, i in zip(head, (1, 2)):
        assert p["nominal_J"] == pytest.approx(rows[0]["ours_default_J"], rel=1e-12)
        assert p["unconstrained"]["energy_J"] == pytest.approx(rows[i]["ours_default_J"], rel=1e-12)
        assert p["enforced"]["status"] in ("feasible", "limits")
        assert p["enforced"]["saving_percent"] == pytest.approx(100 * (1 - p["enforced"]["energy_J"] / p["nominal_J"]))
    assert "| paper-tc1 poly5 | poly5 |" in (tmp_path / "results.md").read_text()


@pytest.mark.slow
def test_ur_family_quick(tmp_path):
    """--quick: one arm (UR3), constant angles, the reduced optimiser. Test case 1 as printed is
    out of the UR3's reach; scaled to its reach, both optima (limits enforced, the headline, and
    unconstrained) re-evaluate to their energies, and each saving is against the nominal."""
    import jaxenergy as je
    from jaxenergy.robots import get_robot

    from jaxenergy.study import on_corner

    mod = _script("ur_family")
    assert mod.main(["--quick", "--out", str(tmp_path / "ur")]) == 0
    d = json.loads((tmp_path / "ur.json").read_text())
    assert d["quick"] is True and [(r["robot"], r["task"]) for r in d["rows"]] == [("ur3", "tc1"), ("ur3", "tc1-scaled")]
    assert "unreachable" in d["rows"][0]
    row = d["rows"][1]
    robot = get_robot("ur3")
    task, _ = mod.scaled_tc1(robot)
    e0 = float(je.evaluate_profile(task, robot=robot).energy)
    np.testing.assert_allclose(row["baseline_energy_J"], e0, rtol=1e-9)
    for fig in (row["constant"]["unconstrained"], row["constant"]["enforced"]):
        e = float(je.evaluate_profile(task, "constant", fig["params"], robot=robot).energy)
        np.testing.assert_allclose(fig["energy_J"], e, rtol=1e-9)
        assert fig["saving_percent"] == pytest.approx(100 * (1 - e / e0), abs=1e-9)
        assert fig["status"] in ("feasible", "limits") and fig["feasible"] == (fig["status"] == "feasible")
        assert fig["corner"] == on_corner(task, "constant", fig["params"])
    md = (tmp_path / "ur.md").read_text()
    assert "| ur3 tc1 (scale 1.000) | constant | out of reach |" in md
    assert f"| ur3 tc1-scaled (scale {row['scale']:.3f}) | constant | {e0:.2f} |" in md
