"""Sweeps over many tasks (jaxenergy.sweep): batched equals one by one, sharded equals one device,
and the workspace sweep's quick mode end to end (rows re-evaluated by the public API, resume)."""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import jaxenergy as je
from jaxenergy import sweep
from paths import run_in_full_compile, source_pythonpath

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TC1 = je.paper_tc1()


def _tasks():
    """Three tasks of two sample counts: TC1, TC1 shifted, TC1 in 0.6 s (different N)."""
    return [TC1, TC1.replace(start=(-0.48, 0.5, 0.31), end=(0.52, 0.5, 0.31)),
            TC1.with_samples(601).replace(duration=0.6, ramp=0.12)]


@pytest.mark.slow  # ~14 s; the default-suite budget (the sharded nominal-energy test stays default)
def test_nominal_energies_grouped_and_padded_equal_one_by_one():
    tasks = _tasks()
    want = np.array([float(je.evaluate_profile(t).energy) for t in tasks])   # the API, one task each
    assert len({t.samples for t in tasks}) == 2
    grouped = sweep.nominal_energies(tasks, mode="group", chunk=2)
    padded = sweep.nominal_energies(tasks, mode="pad", chunk=4)
    # same per-sample pipeline, different summation order: float64 rounding only
    np.testing.assert_allclose(grouped, want, rtol=1e-12, atol=0)
    np.testing.assert_allclose(padded, want, rtol=1e-11, atol=0)
    assert abs(want[0] - 82.22) < 0.01  # test case 1, nominal (docs/model.md)
    with pytest.raises(je.JaxEnergyError, match="mode"):
        sweep.nominal_energies(tasks, mode="stack")


_SHARDED = textwrap.dedent("""
    import json, sys
    import numpy as np
    from jaxenergy.config import enable_x64, set_cpu_xla_flags
    set_cpu_xla_flags(); enable_x64()
    import jax
    import jaxenergy as je
    from jaxenergy import sweep
    from jaxenergy.optimizer import OptimizerOptions
    assert jax.device_count() == 4, jax.devices()
    tc1 = je.paper_tc1()
    tasks = [tc1.replace(start=(-0.5 + d, 0.5, 0.3 + d / 2), end=(0.5 + d, 0.5, 0.3 + d / 2))
             for d in (0.0, 0.02, -0.03, 0.01, 0.05)]
    one, four = sweep.device_mesh(jax.devices()[:1]), sweep.device_mesh()
    out = {"nominal": [sweep.nominal_energies(tasks, chunk=4, mesh=m).tolist() for m in (one, four)]}
    if sys.argv[1] == "full":
        opt = OptimizerOptions(candidates_4=16, n_starts=2, steps=3, screen_samples=16)
        for name, m in (("one", one), ("four", four)):
            r = sweep.optimize_tasks(tasks, "poly5", opt=opt, chunk=4, mesh=m)
            out[name] = {"energy": r.energy.tolist(), "params": r.params.tolist(),
                         "nominal": r.nominal_energy.tolist(), "feasible": r.feasible.tolist()}
    print("RESULT", json.dumps(out))
""")


def _run_sharded(mode):
    env = dict(os.environ, PYTHONPATH=source_pythonpath())
    env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=4").strip()
    p = subprocess.run([sys.executable, "-c", _SHARDED, mode], capture_output=True, text=True, env=env,
                       cwd=ROOT, timeout=1500)
    assert p.returncode == 0, p.stderr[-3000:]
    line = [x for x in p.stdout.splitlines() if x.startswith("RESULT ")][-1]
    return json.loads(line[len("RESULT "):])


def test_sharded_nominal_energies_equal_one_device():
    out = _run_sharded("nominal")
    one, four = (np.array(x) for x in out["nominal"])
    assert np.all(np.isfinite(one)) and one.shape == (5,)
    np.testing.assert_allclose(four, one, rtol=1e-12, atol=0)


@pytest.mark.slow
def test_sharded_optimisation_equals_one_device():
    out = _run_sharded("full")
    for key in ("energy", "nominal", "params"):
        a, b = np.array(out["one"][key]), np.array(out["four"][key])
        assert np.all(np.isfinite(a)), key
        np.testing.assert_allclose(b, a, rtol=1e-12, atol=1e-12, err_msg=key)
    assert out["one"]["feasible"] == out["four"]["feasible"]


def _script(name):
    spec = importlib.util.spec_from_file_location(name, os.path.join(ROOT, "experiments", f"{name}.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_sweep_workspace_quick_rows_reevaluate_and_resume(tmp_path, capsys):
    mod = _script("sweep_workspace")
    out = tmp_path / "ws"
    assert mod.main(["--out", str(out), "--quick"]) == 0
    from jaxenergy.study import read_csv
    rows = read_csv(out / "sweep_workspace.csv")
    assert len(rows) == mod.QUICK["tasks"]
    assert (out / "saving_map.png").stat().st_size > 1000
    summary = json.loads((out / "summary.json").read_text())
    assert summary["throughput"]["tasks"] == mod.QUICK["tasks"] and summary["throughput"]["tasks_per_s"] > 0
    # unconstrained and enforced, two chunks: the engine's two kernels and the descent step at most
    assert summary["throughput"]["compiles"]["programs"] <= 4, summary["throughput"]["compiles"]
    ok = [r for r in rows if r["status"] == "ok"]
    assert ok, rows
    for r in rows:
        assert r["status"] in ("ok", "unreachable", "singular")
        assert (r["reason"] == "") or r["status"] != "ok" or r["feasible"] == "False" or "nominal" in r["reason"]
        if r["status"] != "ok":
            assert r["reason"]
    # every optimised row, re-evaluated by the public API on its own task: the same energies
    for r in ok[:2]:
        start = [float(r[f"start_{a}"]) for a in "xyz"]
        direction = [float(r[f"dir_{a}"]) for a in "xyz"]
        task = mod.make_task(start, direction)
        params = [float(x) for x in r["params"].split(";")]
        e_opt = float(je.evaluate_profile(task, "poly5", params).energy)
        e_nom = float(je.evaluate_profile(task).energy)
        # the CSV holds 10 significant digits (start and direction 6 decimals: the task is rebuilt)
        np.testing.assert_allclose(float(r["optimal_J"]), e_opt, rtol=1e-5)
        if r["nominal_J"] in ("", "nan"):  # the nominal orientation is not a physical motion there
            assert "nominal" in r["reason"] and r["saving_percent"] in ("", "nan")
            continue
        np.testing.assert_allclose(float(r["nominal_J"]), e_nom, rtol=1e-5)
        assert float(r["saving_percent"]) == pytest.approx(100 * (1 - e_opt / e_nom), abs=1e-3)
        assert e_opt <= e_nom * (1 + 1e-9)  # the nominal is a finalist: never worse
    # resume: a rerun finds both chunks on disk and recomputes nothing
    before = (out / "chunks" / "chunk_00000.json").stat().st_mtime_ns
    assert mod.main(["--out", str(out), "--quick"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["throughput"]["chunks_skipped_resume"] == 2  # (the throughput kept from the first run)
    assert (out / "chunks" / "chunk_00000.json").stat().st_mtime_ns == before
    assert read_csv(out / "sweep_workspace.csv") == rows


def test_a_sweep_row_equals_an_optimize_row():
    """The same task and family through the sweep (many tasks in lockstep) and through
    ``optimize`` (one task): one code path, the same row. Test case 1 and a shifted copy of it,
    with a test case 2 task of another duration in the same batch."""
    from jaxenergy.optimizer import OptimizerOptions, optimize

    opt = OptimizerOptions(candidates=64, n_starts=2, steps=12)
    tasks = [TC1, TC1.replace(start=(-0.48, 0.5, 0.31), end=(0.52, 0.5, 0.31)), je.paper_tc2()]
    from jaxenergy.programs import CompileCounter

    with CompileCounter() as compiled:
        rows = sweep.optimize_tasks(tasks, "constant", opt=opt, chunk=2)
    # the programs of a sweep: the engine's forward kernel and the descent's projected Adam step,
    # and per grid length (test case 1's 751 samples, test case 2's 1251) the limit-report kernel
    # and the tool's peaks; no eager conversion or optax-initialisation programs (34 before)
    assert compiled.programs <= 2 + 2 * 2, compiled.as_dict()
    for j, task in enumerate(tasks):
        one = optimize(task, "constant", opt=opt)
        np.testing.assert_allclose(rows.params[j], one.params, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(rows.energy[j], one.energy, rtol=1e-12)
        np.testing.assert_allclose(rows.nominal_energy[j], float(one.nominal.energy), rtol=1e-12)
        assert rows.winner[j] == one.winner and rows.feasible[j] == one.feasible and rows.status[j] == "ok"
        assert rows.results[j].figures.energy == rows.energy[j]
    # the test case 1 optimum saves energy against its nominal orientation (82.22 J, docs/model.md)
    assert abs(rows.nominal_energy[0] - 82.22) < 0.01 and rows.saving_percent[0] > 5


def _committed(name):
    from jaxenergy.study import read_csv

    return read_csv(os.path.join(ROOT, "experiments", "results", name, f"{name}.csv"))


def _replay(rows, make, family=None):
    """Re-run committed sweep rows (their tasks, the default optimiser) through the one optimiser:
    the same optimum, energy and nominal energy (the CSV holds 10 significant digits). A row
    without a ``family`` column is of ``family`` (the sweep's summary.json names it)."""
    from jaxenergy.optimizer import optimize

    for r in rows:
        task = make(r)
        one = optimize(task, r.get("family") or family)
        assert r["status"] == one.status == "ok", r
        np.testing.assert_allclose(one.energy, float(r["optimal_J"]), rtol=1e-9)
        nominal = float(r["nominal_J"]) if r["nominal_J"] else float("nan")
        if np.isfinite(nominal):
            np.testing.assert_allclose(float(one.nominal.energy), nominal, rtol=1e-9)
        else:  # the row states no nominal energy: its nominal is no physical motion, here too
            assert not bool(one.nominal.admissible), r
        np.testing.assert_allclose(one.params, [float(x) for x in r["params"].split(";")], rtol=1e-9, atol=1e-9)
        assert one.winner == r["winner"] and str(one.feasible) == r["feasible"]


def _bounds_task(r):
    bounds = _script("sweep_bounds")
    from jaxenergy.taskfile import resolve_task

    return bounds.bounded(resolve_task(r["task"]), float(r["bound_deg"]))


def test_committed_bounds_sweep_row_replays():
    """A row of experiments/results/sweep_bounds (test case 1, +/-20 deg, constant), re-run
    (compiled in full, as the sweep was: tests/paths.py)."""
    run_in_full_compile("test_sweep", "bounds_row_replay")


def bounds_row_replay():
    rows = [r for r in _committed("sweep_bounds") if (r["task"], r["bound_deg"], r["family"])
            == ("paper-tc1", "20", "constant")]
    assert len(rows) == 1
    _replay(rows, _bounds_task)


@pytest.mark.slow  # one optimisation each (~1 min): a sample of every committed sweep
def test_committed_sweep_rows_replay():
    """Rows of the committed bounds and workspace sweeps, re-run (compiled in full)."""
    run_in_full_compile("test_sweep", "sweep_rows_replay")


def sweep_rows_replay():
    bounds = [r for r in _committed("sweep_bounds") if r["status"] == "ok"]
    _replay([bounds[i] for i in (5, 27, 58, 80)], _bounds_task)
    ws = _script("sweep_workspace")
    rows = _committed("sweep_workspace")
    from jaxenergy.robot import ur5

    start, direction, _, _, _ = ws.draw_lines(len(rows), 0, ur5())  # the committed run: seed 0
    ok = [r for r in rows if r["status"] == "ok"]
    with open(os.path.join(ROOT, "experiments", "results", "sweep_workspace", "summary.json")) as f:
        family = json.load(f)["family"]
    _replay(ok[:3], lambda r: ws.make_task(start[int(r["index"])], direction[int(r["index"])]), family)
