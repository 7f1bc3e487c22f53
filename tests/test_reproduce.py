"""The paper study: published numbers, results.json / results.md / figures, the row cache
(resume), atomic writes, and the findings.

Runs a subset of the study (test case 1, energy, two families) with the kernel that
tests/test_optimize.py compiles in the same session.
"""

import json
import os

import numpy as np
import pytest

from jaxenergy import paper as R
from jaxenergy.cli import Progress
from jaxenergy.optimizer import OptimizerOptions
from jaxenergy.results import atomic_write, parse_row

SUBSET = dict(cases=("paper-tc1",), objectives=("energy",), profiles=("constant", "trapezoidal"))


def test_paper_numbers_are_self_consistent():
    """Our transcription of Tables 5-8: every printed saving equals 100 (E0 - E) / E0 of the
    printed energies (to the paper's rounding), every Delta the manipulability change, except
    the one inconsistency of the paper itself that reproduce.PAPER_INCONSISTENCIES lists."""
    assert len(R.PAPER) == 4
    inconsistent = set()
    for (case, objective), table in R.PAPER.items():
        assert list(table) == ["none", *R.PROFILE_ROWS]
        e0, _, m0, _ = table["none"]
        for profile, (e, s, m, dm) in table.items():
            if profile == "none":
                continue
            assert s == pytest.approx(100 * (e0 - e) / e0, abs=0.06), (case, objective, profile)
            # Delta: printed from unrounded indices, so 0.00005 / 0.065 = 0.08 % of rounding, x 3
            if dm is not None and abs(dm - 100 * (m - m0) / m0) > 0.25:
                inconsistent.add((case, objective, profile, "manipulability_change_percent"))
                assert R.PAPER_INCONSISTENCIES[(case, objective, profile, "manipulability_change_percent")] == \
                    pytest.approx(100 * (m - m0) / m0, abs=0.01)
    assert inconsistent == set(R.PAPER_INCONSISTENCIES)
    # both tables of a case share their "no optimisation" row
    assert R.PAPER[("paper-tc1", "energy")]["none"] == R.PAPER[("paper-tc1", "manipulability")]["none"]


def test_row_key_depends_on_everything():
    from jaxenergy.taskfile import paper_tc1, paper_tc2

    opt = OptimizerOptions()
    from jaxenergy.electrical import EnergyOptions

    k = R.row_key(paper_tc1(), "linear", "energy", opt, EnergyOptions())
    assert k == R.row_key(paper_tc1(), "linear", "energy", OptimizerOptions(), EnergyOptions())
    others = {R.row_key(paper_tc2(), "linear", "energy", opt, EnergyOptions()),
              R.row_key(paper_tc1(), "poly3", "energy", opt, EnergyOptions()),
              R.row_key(paper_tc1(), "linear", "manipulability", opt, EnergyOptions()),
              R.row_key(paper_tc1(), "linear", "energy", OptimizerOptions(seed=1), EnergyOptions()),
              R.row_key(paper_tc1(), "linear", "energy", opt, EnergyOptions(mode="bus"))}
    assert k not in others and len(others) == 5


def test_atomic_write_leaves_no_partial_file(tmp_path, monkeypatch):
    """An interruption between writing and renaming leaves the old file and no temporary file."""
    path = tmp_path / "x.json"
    atomic_write(str(path), "old\n")

    def interrupted(src, dst):
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "replace", interrupted)
    with pytest.raises(KeyboardInterrupt):
        atomic_write(str(path), "new content\n" * 1000)
    monkeypatch.undo()
    assert path.read_text() == "old\n"
    assert sorted(os.listdir(tmp_path)) == ["x.json"]


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("study")
    result = R.reproduce(str(out), **SUBSET, verify="mujoco")
    return out, result


def test_results_json(study):
    out, result = study
    with open(out / "results.json") as f:
        d = json.load(f)
    assert d["rows"] == json.loads(json.dumps(result["rows"]))
    rows = d["rows"]
    assert [r["profile"] for r in rows] == ["none", "constant", "trapezoidal"]
    for r in rows:
        for key in ("test_case", "objective", "profile", "params", "energy_J", "saving_percent",
                    "manipulability_index", "paper", "task", "task_spec"):
            assert key in r, key
        assert r["test_case"] == "paper-tc1" and r["table"] == 5
    base, const, trap = rows
    from jaxenergy.optimizer import baseline
    from jaxenergy.taskfile import paper_tc1

    assert base["energy_J"] == pytest.approx(float(baseline(paper_tc1()).energy[0]), rel=1e-13)
    assert base["saving_percent"] == 0.0 and base["params"] == []
    for r in (const, trap):
        assert r["saving_percent"] == pytest.approx(100 * (base["energy_J"] - r["energy_J"]) / base["energy_J"])
        assert r["energy_J"] < base["energy_J"]
    assert len(const["params"]) == 2 and len(trap["params"]) == 4
    assert const["paper"] == {"energy_J": 214.5, "saving_percent": 2.68, "manipulability_index": 0.0507,
                              "manipulability_change_percent": None}
    # the trapezoidal pitch/yaw profile saves more than constant angles (paper: 18.60 % vs 2.68 %)
    assert trap["saving_percent"] > const["saving_percent"]
    # a results row is what `jaxenergy verify` reads
    row = parse_row(trap)
    assert row.task.name == "paper-tc1" and row.profile == "trapezoidal" and len(row.params) == 4
    # every row re-simulated by C MuJoCo: planned and simulated energy agree, all checks pass
    for r in rows:
        v = r["verified"]
        assert v["backend"] == "mujoco" and v["ok"] is True and v["failed"] == []
        assert v["energy_planned_J"] == pytest.approx(r["energy_J"], rel=1e-9)
        assert abs(v["energy_rel_error"]) < 1e-6 and v["max_torque_error_Nm"] < 1e-8
    assert d["timing"]["verify_s"] > 0
    # every optimised row's limits report carries the tool's peaks: the line's trapezoid, closed form
    # (1 m in 0.75 s, 0.15 s ramps: v = L / (T - ramp), a = v / ramp)
    for r in (const, trap):
        tool = r["limits"]["tool"]
        assert tool["peak_speed_m_s"] == pytest.approx(1.0 / 0.6, rel=1e-9)
        assert tool["peak_acceleration_m_s2"] == pytest.approx(1.0 / 0.6 / 0.15, rel=1e-9)
        assert 0.15 - 1e-9 <= tool["peak_speed_time_s"] <= 0.6 + 1e-9
    assert "tool" not in d and all("tool" not in r for r in rows)   # the bare flange: no tool recorded


def test_markdown_and_figures(study):
    out, result = study
    md = (out / "results.md").read_text()
    assert "## Table 5. Energy minimization: test-case I" in md
    table = [line for line in md.splitlines() if line.startswith("| ") and "(" in line and "Claim" not in line
             and not line.startswith("| Optimization Variables")]
    # the parameter column names the order of each family's parameters
    assert ("| Optimization Variables | Energy [J] | Energy Saving | Manipulability Index | Parameters [rad] "
            "(constant: pitch, yaw; trapezoidal: pitch0, pitch_f, yaw0, yaw_f) | Verified |") in md.splitlines()
    e0 = result["rows"][0]["energy_J"]
    assert any(line.startswith(f"| No optimization | {e0:.2f} (220.4) | - |") for line in table), table
    assert any(line.startswith("| Constant pitch and yaw |") and "(2.68 %)" in line for line in table)
    assert all(line.endswith("| yes |") for line in table if line.startswith(("| No optimization", "| Constant")))
    assert "## Verification by simulation" in md and "3 of 3 pass" in md and "energy_planned" not in md
    for name in ("fig2_motor_speed", "fig3_motor_torque", "fig4_motor_power", "fig5_optimal_tool_angles",
                 "fig6_power_nominal_vs_optimal"):
        path = out / f"{name}.png"
        assert path.stat().st_size > 5000
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [f["claim"] for f in result["findings"]][0] == "paper-tc1: every energy optimisation saves energy"
    assert result["findings"][0]["reproduced"] is True


def test_params_header_follows_the_task_and_the_families():
    """The parameter column's header comes from jaxenergy.taskfile.param_names: the task's free
    angles in their order, families with the same parameters together, none for "none"."""
    from types import SimpleNamespace

    from jaxenergy.taskfile import load_builtin

    every = ["none", *R.PROFILE_ROWS]
    assert R.params_header(load_builtin("paper-tc2"), every) == (
        "Parameters [rad] (constant: pitch, yaw; linear, trapezoidal, poly3, poly5: pitch0, pitch_f, yaw0, yaw_f)")
    assert R.params_header(SimpleNamespace(free=("yaw", "roll")), ["poly3", "constant", "poly3"]) == (
        "Parameters [rad] (poly3: yaw0, yaw_f, roll0, roll_f; constant: yaw, roll)")
    assert R.params_header(load_builtin("paper-tc1"), ["none"]) == "Parameters [rad]"


def test_figures_in_a_vector_format(tmp_path):
    """reproduce(figure_format="svg") writes the figures as SVG (no PNG) and lists them; an
    unknown format is refused before any work."""
    from jaxenergy.errors import JaxEnergyError
    from jaxenergy.figures import FIGURES

    quick = OptimizerOptions(candidates=64, candidates_4=64, n_starts=2, steps=10)
    result = R.reproduce(str(tmp_path / "svg"), cases=("paper-tc1",), objectives=("energy",),
                         profiles=("trapezoidal",), opt=quick, verify=None, figure_format="svg")
    written = sorted(p.name for p in (tmp_path / "svg").glob("fig*"))
    assert written == sorted(f"{name}.svg" for name in FIGURES)
    assert [os.path.basename(p) for p in result["figures"]] == [f"{name}.svg" for name in FIGURES]
    for name in written:
        assert (tmp_path / "svg" / name).read_bytes().startswith(b"<?xml")
    assert "- `fig2_motor_speed.svg`" in (tmp_path / "svg" / "results.md").read_text()
    with pytest.raises(JaxEnergyError, match="figure format 'eps': expected one of png, svg, pdf"):
        R.reproduce(str(tmp_path / "eps"), figure_format="eps")
    assert not (tmp_path / "eps").exists()


def _figure_series(scale=1.0, n=61):
    """A case's series for the figures (the keys jaxenergy.figures reads), motor 1 = motor 5."""
    t = np.linspace(0.0, 0.75, n)
    s = np.sin(2 * np.pi * t / 0.75)
    speed = scale * np.stack([-400 * s, 260 * s, 380 * np.cos(t), 110 * s, -400 * s, 0 * t], axis=1)
    rpy = np.stack([0 * t, 0 * t, 4.712 + 0 * t], axis=1)
    opt = np.stack([0 * t, -0.349 + 0.698 * t / 0.75, 5.06 + 0 * t], axis=1)
    return {"nominal_t": t, "nominal_motor_speed": speed, "nominal_tau_m": speed / 400, "nominal_power": speed / 4,
            "nominal_rpy": rpy, "optimal_rpy": opt, "nominal_drawn": 100 + 50 * s, "optimal_drawn": 90 + 40 * s}


def test_background_figures_write_what_paper_figures_writes(tmp_path):
    """BackgroundFigures (reproduce's figures, a case at a time in a thread) writes the files
    of paper_figures of all the cases, byte for byte and in the same order, and raises at
    result() what the drawing raised."""
    from jaxenergy.figures import BackgroundFigures, paper_figures

    series = {"paper-tc1": _figure_series(), "paper-tc2": _figure_series(0.5)}
    direct = paper_figures(series, str(tmp_path / "direct"))
    drawing = BackgroundFigures(str(tmp_path / "thread"))
    for case, data in series.items():
        drawing.add({case: data})
    paths, seconds = drawing.result()
    assert drawing.done() and seconds > 0.0
    assert [os.path.basename(p) for p in paths] == [os.path.basename(p) for p in direct]
    assert len(paths) == 10 and os.path.basename(paths[5]) == "fig2_motor_speed_tc2.png"
    for a, b in zip(paths, direct):
        assert open(a, "rb").read() == open(b, "rb").read(), a
    broken = BackgroundFigures(str(tmp_path / "broken"))
    broken.add({"paper-tc1": {k: v for k, v in _figure_series().items() if k != "nominal_t"}})
    with pytest.raises(KeyError, match="nominal_t"):
        broken.result()
    with pytest.raises(ValueError, match="figure format 'eps': expected one of png, svg, pdf"):
        BackgroundFigures(str(tmp_path), "eps")


def test_rerun_resumes_from_the_row_cache(study, monkeypatch):
    out, result = study
    rows_dir = out / "rows"
    cached = sorted(os.listdir(rows_dir))
    assert len([c for c in cached if c.endswith(".json")]) == 2  # 2 rows (the baseline is evaluated every run)
    monkeypatch.setattr(R, "optimize_many", lambda *a, **k: pytest.fail("a cached row was optimised again"))
    again = R.reproduce(str(out), **SUBSET)
    # the same rows, less the verification (not cached: this rerun did not verify)
    unverified = [{k: v for k, v in r.items() if k != "verified"} for r in result["rows"]]
    assert "verified" not in again["rows"][0] and json.dumps(again["rows"]) == json.dumps(unverified)
    # an interrupted run: delete one row's cache file -> only that row is optimised again
    victim = next(c for c in cached if "-energy-constant-" in c)
    os.remove(rows_dir / victim)
    calls = []
    from jaxenergy import optimizer as O

    def counting(problems, *a, **k):
        calls.append([(p[1], p[2]) for p in problems])
        return O.optimize_many(problems, *a, **k)

    monkeypatch.setattr(R, "optimize_many", counting)
    third = R.reproduce(str(out), **SUBSET, figures=False)
    assert calls == [[("constant", "energy")]]
    np.testing.assert_allclose(third["rows"][1]["params"], result["rows"][1]["params"], rtol=0, atol=1e-12)
    # no temporary files are left behind
    assert not [f for f in os.listdir(out) if f.endswith(".tmp")]
    assert not [f for f in os.listdir(rows_dir) if f.endswith(".tmp")]


def test_corrupt_cache_file_is_recomputed(tmp_path, study, monkeypatch):
    out, result = study
    rows_dir = out / "rows"
    victim = next(c for c in sorted(os.listdir(rows_dir)) if "-energy-trapezoidal-" in c)
    (rows_dir / victim).write_text('{"truncated": ')
    again = R.reproduce(str(out), **SUBSET, figures=False)
    assert again["rows"][2]["energy_J"] == pytest.approx(result["rows"][2]["energy_J"], abs=1e-9)
    json.loads((rows_dir / victim).read_text())


def test_progress_lines_on_a_plain_stream():
    import io

    s = io.StringIO()
    p = Progress(3, stream=s)
    p.stage("paper-tc1 baseline")
    p("screening", 10, 100)
    p("screening", 20, 100)
    p("descent", 1, 60)
    p.row_done(1, "paper-tc1 baseline: 82.277 J")
    p.finish("done: results.json")
    lines = s.getvalue().splitlines()
    assert lines[0].startswith("[ 0/3 rows,") and lines[0].endswith("paper-tc1 baseline")
    assert lines[-2].startswith("[ 1/3 rows,") and "82.277 J" in lines[-2]
    assert lines[-1].startswith("[ 1/3 rows,") and lines[-1].endswith("done: results.json")
    assert "\r" not in s.getvalue()
    assert len(lines) < 7  # not one line per update on a plain stream


def test_findings_logic():
    def row(case, objective, profile, e, s, m, dm, pe, ps, pm, pdm):
        return {"test_case": case, "objective": objective, "profile": profile, "energy_J": e, "saving_percent": s,
                "manipulability_index": m, "manipulability_change_percent": dm,
                "paper": {"energy_J": pe, "saving_percent": ps, "manipulability_index": pm,
                          "manipulability_change_percent": pdm}}

    rows = [row("paper-tc1", "energy", "none", 10, 0, 1.0, 0, 20, None, 1.0, None),
            row("paper-tc1", "energy", "constant", 9, 10, 1.1, 10, 19, 5, 1.1, None),
            row("paper-tc1", "energy", "trapezoidal", 8, 20, 1.2, 20, 18, 10, 0.9, None)]
    f = {x["claim"]: x for x in R.assess(rows)}
    assert f["paper-tc1: every energy optimisation saves energy"]["reproduced"]
    assert f["paper-tc1: the trapezoidal profile saves the most energy"]["ours"]
    low = f["paper-tc1: the nominal motion has the lowest manipulability index of the energy table"]
    assert low["ours"] and not low["paper"] and not low["reproduced"]


def test_code_fingerprint_changes_with_every_module_that_shapes_a_row(tmp_path, monkeypatch):
    """A change of any module that shapes a row changes every row key (no stale rows after a
    fix); the command line, the figures and ``__main__`` do not."""
    import shutil

    import jaxenergy

    src = os.path.dirname(jaxenergy.__file__)
    fake = tmp_path / "pkg"
    shutil.copytree(src, fake, ignore=shutil.ignore_patterns("__pycache__", "tasks"))
    monkeypatch.setattr(R, "__file__", str(fake / "paper.py"))
    a = R.code_fingerprint()
    for name in ("figures.py", "cli.py", "__main__.py"):  # presentation only
        (fake / name).write_text("# presentation only\n")
        assert R.code_fingerprint() == a, name
    # the model, the study itself, the verification of its rows and the files written
    for name in ("drive.py", "paper.py", "simulate.py", "verify.py", "mjcf.py", "results.py"):
        with open(fake / name, "a") as f:
            f.write("\n# a change that shapes a row\n")
        b = R.code_fingerprint()
        assert b != a, name
        a = b
