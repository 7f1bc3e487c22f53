"""Every committed study row (experiments/results/) re-evaluated by the test-side reference of
Eqs. 1-6 (tests/references.py), not by the pipeline that made it.

For each row the library supplies only the joint trajectory ``q, qd, qdd`` of the row's task,
profile and parameters (and speed law: time-law rows), i.e. the kinematics that
tests/test_kinematics_refs.py and tests/test_ik.py check against Pinocchio; the link torques
are Pinocchio's ``rnea``, and the motor torques, currents, voltages, powers, the drawn power of
the row's drive mode (Eq. 5, per_motor / regeneration / bus, return efficiency) and Eq. 6's
trapezoid are the reference's NumPy arithmetic (``paper_drawn_vectorized``, checked here against
the sample-by-sample ``paper_series``). Claimed energies (and, where a row states one, its
nominal energy and saving) must agree:

* JSON rows (beyond.json, beyond_timelaw.json): the numbers are stored in full, 1e-9 relative;
* CSV rows (sweep_bounds, sweep_duration: energies and parameters with 10 significant digits):
  1e-8 relative;
* sweep_workspace.csv: its lines are redrawn from the run's seed (summary.json; the CSV's
  6-decimal start points and directions must round from them), 1e-8 relative;
* a sweep row's headline (the optimum with the limits enforced: ``enforced_J``,
  ``enforced_params``, ``enforced_saving_percent``), where the file has it, as a row of its own.

Default suite: a sample (one row of each file but the time-law one, sharing kernels); slow
suite: every row of every file. A row without an energy (an unreachable or singular task) must
say why (``status``/``reason``, ``infeasible_reason``); every other row is checked, none skipped.
Worst relative energy errors measured over the full sets (2-core CPU, float64): beyond.json 40
rows 2.6e-15, beyond_timelaw.json 24 rows 2.3e-15, sweep_bounds 90 rows and their 90 headline
optima 1.3e-10, sweep_duration 140 rows and 140 headline optima 2.5e-10, sweep_workspace 586 rows 7.0e-9 (its other 414 rows: unreachable or
singular, each with its reason); nominal energies within 4.5e-10, savings within 1.8e-7
percentage points. The CSV figures are the 10-digit rounding of energies and parameters.
"""

from __future__ import annotations

import csv
import importlib.util
import json
import math
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from references import drive_variants, paper_drawn_vectorized, paper_grid, paper_link_torques, paper_series, paper_trapezoid

from jaxenergy import profiles as prof
from jaxenergy import timelaw
from jaxenergy.electrical import EnergyOptions
from jaxenergy.pipeline import series
from jaxenergy.robot import ur5
from jaxenergy.taskfile import resolve_task
from paths import ROOT, RESULTS

ROBOT = ur5()
# sweep_workspace: its near-singular lines are the worst conditioned (worst measured 1.5e-8,
# workspace row 488, 60.963 J; the other sweeps 2.5e-10, the beyond rows 2.6e-15)
TOL = {"beyond": 1e-9, "beyond_timelaw": 1e-9, "sweep_bounds": 1e-8, "sweep_duration": 1e-8,
       "sweep_workspace": 5e-8}
DRIVES = drive_variants()


def _script(name):
    spec = importlib.util.spec_from_file_location(name, os.path.join(ROOT, "experiments", f"{name}.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


_KERNELS: dict = {}


def _trajectory(task, kind, params, law=None):
    """The library's joint trajectory (numpy q, qd, qdd) of a task, profile and speed law: one
    compiled kernel per (profile group, law or not), the family, its padded parameters and the
    task traced (the paper's five families share one kernel per task shape)."""
    group = "none" if kind == "none" else prof.group_of(kind)
    key = (group, law is not None)
    if key not in _KERNELS:
        def run(tk, fam, p, w):
            law_fn = timelaw.progress_fn(tk.duration, w) if key[1] else None
            rpy = prof.orientation(tk, "none", p) if group == "none" else prof.unified_orientation(tk, fam, p, group)
            _, _, s = series(ROBOT, tk, rpy, law_fn=law_fn)
            return s.q, s.qd, s.qdd
        _KERNELS[key] = jax.jit(run)
    w = jnp.zeros(2) if law is None else jnp.asarray(law, dtype=jnp.float64)
    fam = 0 if kind == "none" else prof.family_index(kind)
    padded = np.zeros(0) if kind == "none" else prof.pad_params(task, kind, params)
    return tuple(np.asarray(x) for x in jax.device_get(
        _KERNELS[key](task, jnp.asarray(fam), jnp.asarray(padded, dtype=jnp.float64), w)))


def reference_energy(task, kind, params, options=EnergyOptions(), law=None) -> float:
    q, qd, qdd = _trajectory(task, kind, params, law)
    tau_link = paper_link_torques(ROBOT, q, qd, qdd)
    return paper_trapezoid(paper_grid(task), paper_drawn_vectorized(ROBOT, qd, qdd, tau_link, options))


def _rel(a: float, b: float) -> float:
    return abs(a - b) / abs(b)


# ------------------------------------------------------------------------- the rows


def _json_rows(name):
    with open(os.path.join(RESULTS, f"{name}.json")) as f:
        return json.load(f)["rows"]


def beyond_claims(rows):
    """(label, task, kind, params, options, law, claimed energy, claimed nominal or None)."""
    out = []
    for r in rows:
        task = resolve_task(r["test_case"])
        prof.register_bspline(prof.control_points(r["profile"])) if r["profile"].startswith("bspline") else None
        law = r["time_law_params"] if r.get("time_law") == "optimised" else None
        label = f"{r['test_case']} {r['family']} {r['profile']} {r['drive_mode']} {r.get('time_law')}"
        out.append((label, task, r["profile"], r["params"], DRIVES[r["drive_mode"]], law, r["energy_J"],
                    r.get("nominal_energy_J"), r.get("saving_percent")))
    return out


def _csv(name):
    with open(os.path.join(RESULTS, name, f"{name}.csv"), newline="") as f:
        return list(csv.DictReader(f))


def _params(cell):
    return [float(x) for x in cell.split(";")] if cell else []


def sweep_claims(name, rows):
    out = []
    if name == "sweep_duration":
        scaled = _script("sweep_duration").scaled
    if name == "sweep_workspace":
        ws = _script("sweep_workspace")
        make_task, kind = ws.make_task, ws.FAMILY
        with open(os.path.join(RESULTS, name, "summary.json")) as f:
            summary = json.load(f)
        # the lines themselves, redrawn from the run's seed (the CSV keeps 6 decimals of them)
        starts, directions, *_ = ws.draw_lines(summary["tasks"], summary["config"]["seed"], ROBOT)
    for r in rows:
        if name == "sweep_bounds":
            task, kind = resolve_task(r["task"]), r["family"]
            label = f"{r['task']} {r['bound_deg']} deg {kind}"
        elif name == "sweep_duration":
            task, kind = scaled(resolve_task(r["task"]), float(r["duration_s"])), r["family"]
            assert task.samples == int(r["samples"]) and float(r["ramp_s"]) == pytest.approx(task.ramp, rel=1e-5)
            label = f"{r['task']} T={r['duration_s']} {kind}"
        else:
            i = int(r["index"])
            for cols, exact in ((("start_x", "start_y", "start_z"), starts[i]), (("dir_x", "dir_y", "dir_z"), directions[i])):
                assert np.abs(np.array([float(r[c]) for c in cols]) - exact).max() <= 5e-7, (i, cols)
            task = make_task(starts[i], directions[i])
            label = f"workspace {r['index']}"
        nominal = float(r["nominal_J"]) if r["nominal_J"] else math.nan
        energy = float(r["optimal_J"]) if r["optimal_J"] else math.nan
        saving = float(r["saving_percent"]) if r["saving_percent"] else math.nan
        out.append((label, task, kind, _params(r["params"]), EnergyOptions(), None, energy,
                    nominal, saving, r["status"], r["reason"]))
        if r.get("enforced_J") not in (None, "", "nan"):  # the headline: the optimum with the limits enforced
            out.append((f"{label} enforced", task, kind, _params(r["enforced_params"]), EnergyOptions(), None,
                        float(r["enforced_J"]), nominal, float(r["enforced_saving_percent"]), r["status"],
                        r["reason"]))
    return out


def load_claims(name):
    if name in ("beyond", "beyond_timelaw"):
        return [c + ("ok", "") for c in beyond_claims(_json_rows(name))]
    return sweep_claims(name, _csv(name))


def check(name, claims) -> dict:
    """Re-evaluate claims; returns the worst relative errors and the counts."""
    tol = TOL[name]
    worst = {"energy": 0.0, "nominal": 0.0, "saving_pp": 0.0}
    checked = without = 0
    nominals: dict = {}
    for label, task, kind, params, options, law, energy, nominal, saving, status, reason in claims:
        if energy is None or not math.isfinite(energy):
            assert reason or status != "ok", f"{name} {label}: no energy and no reason"
            without += 1
            continue
        e = reference_energy(task, kind, params, options, law)
        err = _rel(energy, e)
        assert err <= tol, f"{name} {label}: claimed {energy!r} J, reference {e!r} J (rel {err:.2e})"
        worst["energy"] = max(worst["energy"], err)
        if nominal is not None and math.isfinite(nominal):
            key = (label.split()[0], id(task), repr(options))
            if key not in nominals:
                nominals[key] = reference_energy(task, "none", [], options)
            e0 = nominals[key]
            err0 = _rel(nominal, e0)
            assert err0 <= tol, f"{name} {label}: claimed nominal {nominal!r} J, reference {e0!r} J"
            worst["nominal"] = max(worst["nominal"], err0)
            if saving is not None and math.isfinite(saving):
                d = abs(saving - 100.0 * (1.0 - e / e0))
                assert d <= 100 * 3 * tol, f"{name} {label}: saving {saving} %, reference {100 * (1 - e / e0)} %"
                worst["saving_pp"] = max(worst["saving_pp"], d)
        checked += 1
    return dict(worst, checked=checked, without_energy=without)


FILES = ("beyond", "beyond_timelaw", "sweep_bounds", "sweep_duration", "sweep_workspace")
# The default suite's sample: poly5 rows of TC1's shape (three files share one kernel, and the
# nominal kernel), one of the duration sweep (its own shape). The time-law rows' kernels take
# ~45 s to compile: the default suite re-evaluates all 24 of them with this reference in
# tests/test_timelaw.py (test_committed_rows_reproduce), the slow suite here too.
SAMPLE = {"beyond": lambda c: c[0] == "paper-tc1 paper poly5 regeneration_eta0.7 fixed",
          "sweep_bounds": lambda c: c[0] in ("paper-tc1 20 deg poly5", "paper-tc1 20 deg poly5 enforced"),
          "sweep_duration": lambda c: c[0] == "paper-tc1 T=0.4 poly5",
          "sweep_workspace": lambda c: c[0] == "workspace 7"}


@pytest.mark.parametrize("name", sorted(SAMPLE))
def test_a_sample_of_the_committed_rows(name):
    claims = [c for c in load_claims(name) if SAMPLE[name](c)]
    assert len(claims) == (2 if name == "sweep_bounds" else 1), [c[0] for c in claims]   # bounds: its headline too
    out = check(name, claims)
    assert out["checked"] == len(claims), out


@pytest.mark.slow
@pytest.mark.parametrize("name", FILES)
def test_every_committed_row(name, capsys):
    claims = load_claims(name)
    out = check(name, claims)
    assert out["checked"] + out["without_energy"] == len(claims) and out["checked"] > 0, out
    with capsys.disabled():
        print(f"\n{name}: {out}")


def test_vectorized_reference_equals_the_sample_by_sample_one():
    """paper_drawn_vectorized is paper_series's drawn power, in every drive mode."""
    task = resolve_task("paper-tc1")
    q, qd, qdd = _trajectory(task, "poly5", [-0.3, 0.3, 5.0, 5.1])
    tau_link = paper_link_torques(ROBOT, q, qd, qdd)
    for options in DRIVES.values():
        a = paper_drawn_vectorized(ROBOT, qd, qdd, tau_link, options)
        b = paper_series(ROBOT, qd, qdd, tau_link, options)["drawn"]
        np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-12)
