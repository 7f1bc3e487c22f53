"""experiments/beyond.py --quick end to end, the CLI round trip of its rows, and the unconstrained optimum beside
every committed main row."""

import importlib.util
import json
import logging
import math
import os

import numpy as np
import pytest

from jaxenergy import cli

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
FIELDS = {"test_case", "family", "profile", "params", "control_points", "drive_mode", "time_law", "energy_J",
          "saving_percent", "per_joint_peak_speed_rad_s", "speed_cap_rad_s", "feasible", "verified"}


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("beyond")
    spec = importlib.util.spec_from_file_location("beyond", os.path.join(ROOT, "experiments", "beyond.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    mod.main(["--quick", "--out", str(out)])
    with open(out / "beyond.json") as f:
        return out, json.load(f)


def test_quick_rows_figures_and_the_issue_target(quick):
    out, data = quick
    rows = data["rows"]
    assert [r["family"] for r in rows] == ["paper", "free-form", "free-form, no speed limit"]
    for r in rows:
        assert FIELDS <= set(r), sorted(FIELDS - set(r))
        assert r["time_law"] == "fixed" and r["drive_mode"] == "per_motor" and r["test_case"] == "paper-tc1"
        assert r["verified"] is True, r["verification"]
        assert len(r["params"]) == (4 if r["family"] == "paper" else 2 * r["control_points"])  # pitch, yaw
    paper, free = rows[0], rows[1]
    # the paper's best family (poly5) saves 18.38 % on TC1, as in the reproduction's Table 6 row
    assert paper["profile"] == "poly5" and paper["saving_percent"] == pytest.approx(18.38, abs=0.01)
    # the target: a free-form profile saves >= 25 % with every joint within its cap
    assert free["profile"] == "bspline4" and free["control_points"] == 4
    assert free["saving_percent"] >= 25.0 and free["feasible"]
    caps = np.asarray(free["speed_cap_rad_s"])
    np.testing.assert_allclose(caps, np.maximum(np.pi, caps))
    assert np.all(np.asarray(free["per_joint_peak_speed_rad_s"]) <= caps)
    for name in ("beyond_savings.png", "beyond_profiles.png", "beyond_speeds.png"):
        assert (out / name).stat().st_size > 1000


@pytest.mark.parametrize("drive", [[], pytest.param(["--energy-mode", "regeneration", "--return-efficiency", "0"],
                                                    marks=pytest.mark.slow)])
def test_cli_evaluate_reproduces_a_row(quick, capsys, monkeypatch, drive):
    """`jaxenergy evaluate TEST_CASE --profile PROFILE --params=...` gives the row's energy; so does
    the regeneration mode with a zero return efficiency (nothing returned: the paper's model)."""
    monkeypatch.delenv("TF_CPP_MIN_LOG_LEVEL", raising=False)
    level = logging.getLogger("jax").level
    _, data = quick
    row = data["rows"][1]
    try:
        rc = cli.main(["evaluate", row["test_case"], "--profile", row["profile"],
                       "--params=" + ",".join(repr(x) for x in row["params"]), "--json"] + drive)
    finally:
        logging.getLogger("jax").setLevel(level)
        for h in list(logging.getLogger("jaxenergy").handlers):
            logging.getLogger("jaxenergy").removeHandler(h)
    out = json.loads(capsys.readouterr().out)
    assert out["profile"] == row["profile"]
    # the optimiser's exact kernel and the API's evaluation differ only in summation order
    assert out["energy_J"] == pytest.approx(row["energy_J"], rel=1e-10)
    # the row is feasible against its caps max(pi, nominal peak) (torque limits included); evaluate
    # checks the robot's qd_max = pi: limits reported (exit 3) exactly when a peak exceeds pi
    over = any(v > math.pi for v in row["per_joint_peak_speed_rad_s"])
    assert row["feasible"] and rc == (cli.EXIT_LIMITS if over else cli.EXIT_OK), (rc, row["per_joint_peak_speed_rad_s"])


def test_optimize_many_groups_families_by_kernel(quick):
    """Paper and free-form families in one call run per kernel group and equal separate runs."""
    from jaxenergy import optimizer as O
    from jaxenergy import profiles as prof
    from jaxenergy.taskfile import resolve_task

    task = resolve_task("paper-tc1")
    opt = O.OptimizerOptions(candidates_4=16, n_starts=2, steps=5, gradient="fd")
    x0 = prof.fit_params(task, "bspline4", prof.orientation(task, "poly5", quick[1]["rows"][0]["params"]))[None]
    both = O.optimize_many([(task, "poly5", "energy"), (task, "bspline4", "energy")], opt=opt,
                           x0={(task, "bspline4"): x0})
    alone = [O.optimize(task, "poly5", opt=opt), O.optimize(task, "bspline4", opt=opt, x0=x0)]
    for a, b in zip(both, alone):
        assert a.profile == b.profile
        np.testing.assert_array_equal(a.params, b.params)
        assert a.energy == b.energy
    # the warm start is screened: the free-form optimum is no worse than the fit of poly5
    fit = O.evaluate_candidates(task, "bspline4", x0[0]).energy[0]
    assert both[1].energy <= fit + 1e-9


@pytest.mark.slow
def test_free_form_autodiff_gradient_equals_finite_differences(rng):
    """The optimiser's autodiff kernel of a B-spline group against central differences (with penalty)."""
    from jaxenergy import limits as lim
    from jaxenergy import optimizer as O
    from jaxenergy import profiles as prof
    from jaxenergy.electrical import EnergyOptions
    from jaxenergy.robot import ur5
    from jaxenergy.taskfile import resolve_task

    task, kind = resolve_task("paper-tc1"), "bspline8"
    opt = O.OptimizerOptions(gradient="autodiff")
    ev = O.evaluator(ur5(), task, EnergyOptions(), opt, lim.LimitOptions(enforce=True), prof.group_of(kind))
    lo, hi = (np.asarray(b) for b in prof.param_bounds(task, kind))
    x = prof.pad_params(task, kind, rng.uniform(lo + 0.05, hi - 0.05))
    fam, w = np.array([prof.family_index(kind)]), np.array([[1.0, 0.0]])
    val, g, ok = ev.value_and_grad(fam, x[None], w)
    assert ok[0]
    h = 1e-6
    for k in rng.choice(x.size, 4, replace=False):
        e = np.zeros_like(x)
        e[k] = h
        vp, _, _ = ev.value_and_grad(fam, (x + e)[None], w)
        vm, _, _ = ev.value_and_grad(fam, (x - e)[None], w)
        assert g[0, k] == pytest.approx((vp[0] - vm[0]) / (2 * h), rel=1e-5, abs=1e-6)


def _module():
    spec = importlib.util.spec_from_file_location("beyond_args", os.path.join(ROOT, "experiments", "beyond.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize("argv, part", [
    (["--time-law", "--real-jobs"], "--time-law and --real-jobs"),
    (["--warm-law", "nowhere.json", "--time-law"], "--warm-law nowhere.json"),
    (["--warm-law", os.path.join(ROOT, "experiments", "results", "beyond_timelaw.json")], "with --time-law"),
    (["--reverify", "nowhere.json"], "--reverify nowhere.json"),
    (["--reverify", os.path.join(ROOT, "experiments", "results", "beyond_timelaw.json")], "beyond_real_jobs"),
    (["--reverify", os.path.join(ROOT, "experiments", "results", "beyond_real_jobs_ur5.json"), "--real-jobs"],
     "alone"),
])
def test_bad_study_arguments_are_one_line_errors(tmp_path, capsys, argv, part):
    """Checked before any work: exit 2, one line naming the value, nothing written."""
    rc = _module().main(argv + ["--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and part in err and len(err.splitlines()) == 1, err
    assert not (tmp_path / "out").exists()


UNCONSTRAINED = {"profile", "params", "energy_J", "saving_percent", "feasible", "infeasible_reason", "status",
                 "corner"}


def _check_unconstrained(rows):
    """Every main row has the unconstrained optimum beside its headline, consistent with itself:
    its saving from its energy and the row's nominal, its status from its feasibility, the
    free-form rows' of the same family, the ``no speed limit`` row's that of the largest M."""
    for i, r in enumerate(rows):
        u = r.get("unconstrained")
        assert isinstance(u, dict) and UNCONSTRAINED <= set(u), (i, r["family"], r["profile"])
        assert isinstance(r["corner"], bool) and isinstance(u["corner"], bool)
        e0 = r["nominal_energy_J"]
        assert u["saving_percent"] == pytest.approx(100.0 * (e0 - u["energy_J"]) / e0, rel=1e-12)
        assert r["saving_percent"] == pytest.approx(100.0 * (e0 - r["energy_J"]) / e0, rel=1e-12)
        assert u["status"] == ("feasible" if u["feasible"] else "limits")
        assert u["feasible"] == (u["infeasible_reason"] == "")
        if r["family"] == "free-form":
            assert u["profile"] == r["profile"] and len(u["params"]) == 2 * r["control_points"]
        if r["family"] == "free-form, no speed limit":
            assert u == rows[i - 1]["unconstrained"] and rows[i - 1]["profile"] == r["profile"]


def _reevaluate(row):
    """The unconstrained optimum of ``row`` re-evaluated by the API (another code path than the
    optimiser's kernel) on the UR5 with the row's speed caps: (energy [J], within the limits)."""
    from jaxenergy import limits as lim
    from jaxenergy import profiles as prof
    from jaxenergy.api import evaluate
    from jaxenergy.results import limits_report_dict
    from jaxenergy.robot import ur5
    from jaxenergy.taskfile import resolve_task

    from references import drive_variants

    u = row["unconstrained"]
    if u["profile"].startswith("bspline"):
        prof.register_bspline(prof.control_points(u["profile"]))
    robot = lim.with_speed_caps(ur5(), np.asarray(row["speed_cap_rad_s"]))
    rec = evaluate(resolve_task(row["test_case"]), u["profile"], u["params"], robot=robot,
                   energy=drive_variants()[row["drive_mode"]], limits=True)
    return float(rec.energy), bool(limits_report_dict(rec.limits)["all_ok"])


def test_committed_main_rows_carry_the_unconstrained_optimum():
    """experiments/results/beyond.json: every main row has the unconstrained optimum beside the
    limits-enforced headline; one of them (paper-tc1, the paper's drive, bspline16: the speed cap
    binds) re-evaluated independently."""
    with open(os.path.join(ROOT, "experiments", "results", "beyond.json")) as f:
        rows = json.load(f)["rows"]
    assert len(rows) == 40
    _check_unconstrained(rows)
    r = next(x for x in rows if x["test_case"] == "paper-tc1" and x["drive_mode"] == "per_motor"
             and x["family"] == "free-form" and x["profile"] == "bspline16")
    energy, ok = _reevaluate(r)
    assert energy == pytest.approx(r["unconstrained"]["energy_J"], rel=1e-9)
    assert ok == r["unconstrained"]["feasible"]


def test_quick_rows_carry_the_unconstrained_optimum(quick):
    """The new code path on --quick: the columns, an independent re-evaluation, and where no limit
    binds (poly5 on paper-tc1, the paper's optimum) the unconstrained optimum is the enforced one."""
    out, data = quick
    rows = data["rows"]
    _check_unconstrained(rows)
    paper = rows[0]
    u = paper["unconstrained"]
    energy, ok = _reevaluate(paper)
    assert energy == pytest.approx(u["energy_J"], rel=1e-9) and ok == u["feasible"]
    assert u["profile"] == "poly5" and u["feasible"] and paper["active_constraints"] == []
    assert u["energy_J"] == pytest.approx(paper["energy_J"], rel=1e-9)
    md = (out / "beyond.md").read_text()
    assert "| unconstrained: profile | [J] | saving [%] | feasible |" in md
    assert f"| poly5 | {u['energy_J']:.3f}" in md
