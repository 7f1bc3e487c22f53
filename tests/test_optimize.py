"""The optimiser: unified profiles, screening sequence, exact block evaluation, the three
stages, infeasible candidates, determinism, bad input, and global optimality.

Default suite: one compiled kernel (test case 1, shared by every test of this file and of
tests/test_reproduce.py) and a real global check of the constant family against an exact
21 x 21 grid refined locally. The dense 201 x 201 grid and the scipy multi-start checks of
every family, case and objective are slow tests (and scripts/check_global_optimality.py).
"""

import importlib.util
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxenergy import grid
from jaxenergy import optimizer as O
from jaxenergy import profiles as prof
from jaxenergy.errors import JaxEnergyError, NumericalError
from jaxenergy.robot import ur5
from jaxenergy.taskfile import paper_tc1, paper_tc2

# one xdist worker with test_freeform.py / test_optimize.py: both compile the optimiser's stage programs
pytestmark = pytest.mark.xdist_group("optimiser-stages")

KINDS = prof.family_names()
TC1 = paper_tc1()


# --- unified profiles ------------------------------------------------------------------------


def _derivs(fn, t):
    """Angle, rate and acceleration of an orientation function at t (nested jvp)."""
    def f1(s):
        return jax.jvp(fn, (s,), (jnp.ones_like(s),))

    (a, ad), (_, add) = jax.jvp(f1, (t,), (jnp.ones_like(t),))
    return np.asarray(a), np.asarray(ad), np.asarray(add)


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("task", [paper_tc1(), paper_tc2()], ids=["tc1", "tc2"])
def test_unified_orientation_equals_per_profile(rng, kind, task):
    lo, hi = (np.asarray(b) for b in prof.param_bounds(task, kind))
    params = lo + (hi - lo) * rng.uniform(size=lo.size)
    ref = prof.orientation(task, kind, jnp.asarray(params))
    uni = prof.unified_orientation(task, jnp.asarray(prof.family_index(kind)),
                                   jnp.asarray(prof.pad_params(task, kind, params)))
    for t in (0.0, 0.1, task.ramp, 0.37, task.duration - task.ramp, task.duration):
        for x, y in zip(_derivs(ref, jnp.asarray(t)), _derivs(uni, jnp.asarray(t))):
            np.testing.assert_array_equal(x, y)  # exactly: the same operations are selected


def test_unified_orientation_unknown_family_is_nan():
    fn = prof.unified_orientation(TC1, jnp.asarray(len(prof.family_names())), jnp.zeros(prof.padded_size(TC1)))
    rpy = np.asarray(fn(jnp.asarray(0.2)))
    assert np.isnan(rpy[1]) and np.isnan(rpy[2]) and rpy[0] == 0.0


@pytest.mark.parametrize("kind", KINDS)
def test_pad_unpad_roundtrip(rng, kind):
    n = prof.n_params(TC1, kind)
    x = rng.normal(size=n)
    padded = prof.pad_params(TC1, kind, x)
    assert padded.shape == (prof.padded_size(TC1),)
    np.testing.assert_array_equal(prof.unpad_params(TC1, kind, padded), x)
    assert prof.param_mask(TC1, kind).sum() == n


def test_profile_rest_to_rest_shapes_hit_their_end_values():
    """Rest-to-rest families start at p0, end at pf, with zero rate at both ends (except linear)."""
    p = jnp.asarray([0.1, -0.2, 4.6, 4.9])
    for kind in ("linear", "trapezoidal", "poly3", "poly5"):
        fn = prof.orientation(TC1, kind, p)
        a0, r0, _ = _derivs(fn, jnp.asarray(0.0))
        a1, r1, _ = _derivs(fn, jnp.asarray(TC1.duration))
        np.testing.assert_allclose(a0[1:], [0.1, 4.6], atol=1e-15)
        np.testing.assert_allclose(a1[1:], [-0.2, 4.9], atol=1e-15)
        if kind == "linear":
            np.testing.assert_allclose(r0[1:], np.array([-0.3, 0.3]) / TC1.duration, rtol=1e-14)
        else:
            np.testing.assert_allclose(r0[1:], 0.0, atol=1e-12)
            np.testing.assert_allclose(r1[1:], 0.0, atol=1e-12)


def test_unknown_profile_is_a_one_line_error():
    with pytest.raises(JaxEnergyError, match="unknown profile 'spline'.*linear"):
        prof.family_index("spline")
    with pytest.raises(JaxEnergyError, match=r"profile 'none' \(the nominal orientation\) has no family.*: "
                                             r"expected one of constant, linear"):
        prof.family_index("none")  # not "unknown profile 'none': expected one of none, ..."


# --- screening sequence and grids -------------------------------------------------------------


def test_halton_deterministic_in_unit_cube_and_balanced():
    a = O.halton(1024, 4, seed=0)
    np.testing.assert_array_equal(a, O.halton(1024, 4, seed=0))
    assert not np.array_equal(a, O.halton(1024, 4, seed=1))
    assert a.shape == (1024, 4) and a.min() >= 0.0 and a.max() < 1.0
    # low discrepancy: every one of the 2 x 3 x 5 x 7 = 210 boxes of the first digits is hit
    # 4 or 5 times (1024 / 210 = 4.9); i.i.d. uniform points would leave boxes nearly empty
    # (points with few nonzero digits lie exactly on a box edge: 1e-9 keeps rounding out of it)
    cells = (np.floor(a * [2, 3, 5, 7] + 1e-9)).astype(int)
    counts = np.zeros((2, 3, 5, 7), dtype=int)
    np.add.at(counts, tuple(cells.T), 1)
    assert counts.min() >= 4 and counts.max() <= 5, (counts.min(), counts.max())


@pytest.mark.parametrize("kind", ["constant", "poly5"])
def test_candidates_in_bounds_with_nominal_and_corners(kind):
    c = O.candidates(TC1, kind, 300)
    lo, hi = (np.asarray(b) for b in prof.param_bounds(TC1, kind))
    assert c.shape == (300, lo.size)
    assert np.all(c >= lo) and np.all(c <= hi)
    np.testing.assert_array_equal(c[0], prof.nominal_params(TC1, kind))
    corners = c[1:1 + 2 ** lo.size]
    assert len({tuple(x) for x in corners}) == 2 ** lo.size
    assert np.all((corners == lo) | (corners == hi))


def test_exact_blocks_are_the_trapezoidal_rule():
    for task in (paper_tc1(), paper_tc2()):
        t, w = grid.blocks(task, 64)
        live = w > 0
        assert live.sum() == task.samples
        np.testing.assert_allclose(t[live], np.linspace(0, task.duration, task.samples), rtol=0, atol=0)
        np.testing.assert_allclose(w.sum(), task.duration, rtol=1e-13)
        assert np.all(t[~live] == task.duration)


# --- compiled evaluation (one kernel for test case 1) -----------------------------------------


@pytest.mark.slow  # ~25-35 s; the default-suite budget (the row cache re-evaluates every reproduced row)
def test_exact_evaluation_equals_public_evaluate(rng):
    """Block sums of the optimiser's kernel == jaxenergy.api.evaluate_batch (independent path).

    Three candidates: the (3, 4) batch shape of tests/test_paper_tasks.py, so a whole-suite run
    reuses that compiled function."""
    from jaxenergy.api import evaluate_batch
    from jaxenergy.robot import ur5

    lo, hi = (np.asarray(b) for b in prof.param_bounds(TC1, "linear"))
    X = np.vstack([prof.nominal_params(TC1, "linear"), lo + (hi - lo) * rng.uniform(size=(2, 4))])
    ours = O.evaluate_candidates(TC1, "linear", X)
    ref = jax.device_get(evaluate_batch(ur5(), jnp.asarray(X), TC1, "linear"))
    # summation order differs (blocks of 64, then 12 partial sums): 1e-12 relative
    for f in ("energy", "manipulability_index", "inverse_manipulability", "min_manipulability",
              "peak_joint_speed", "peak_motor_torque"):
        np.testing.assert_allclose(getattr(ours, f), np.asarray(getattr(ref, f)), rtol=1e-11, err_msg=f)
    assert np.all(ours.valid) and np.all(ours.finite)
    # the nominal-as-linear point is the baseline; evaluate_candidates("none") computes the same
    base = O.baseline(TC1)
    np.testing.assert_allclose(base.energy, ours.energy[:1], rtol=1e-13)
    # docs/model.md: nominal test case 1, 82.22 J; equal to the independent reference
    # (tests/references.py: speed-law joint rates through Pinocchio's Jacobian at the public
    # api.time_series joint angles, Pinocchio link torques, Eqs. 1-6 in NumPy; that compile is
    # shared with tests/test_paper_tasks.py)
    from jaxenergy.api import time_series
    from references import paper_energy_from_q

    q = np.asarray(time_series(ur5(), jnp.zeros(0), TC1, "none")[2].q)
    np.testing.assert_allclose(base.energy[0], paper_energy_from_q(ur5(), TC1, q, O.EnergyOptions()), rtol=1e-10)


@pytest.mark.slow  # ~16 s of its own compiles (two tasks stacked); the default-suite budget
def test_exact_of_many_tasks_reports_each_tasks_tool_peaks():
    """Candidates of two tasks on one time grid (test case 1, and a 0.8 m line in the same time):
    each candidate's limit report carries its own task's TCP peaks, equal to a one-task
    evaluator's and to the trapezoidal law's closed form L / (T - ramp)."""
    from jaxenergy.limits import singularity_threshold

    short = TC1.replace(end=(0.3, 0.5, 0.3))
    ev = O.evaluator(ur5(), [TC1, short], O.EnergyOptions(), O.OptimizerOptions())
    fam = np.full(2, prof.family_index("constant"))
    x = np.stack([prof.pad_params(TC1, "constant", prof.nominal_params(TC1, "constant"))] * 2)
    thr = singularity_threshold(ur5())
    both = ev.exact(fam, x, limits=thr, task_index=np.array([1, 0])).limits.tool
    for k, task in ((1, TC1), (0, short)):
        one = O.evaluator(ur5(), task, O.EnergyOptions(), O.OptimizerOptions()).exact(fam[:1], x[:1], limits=thr).limits.tool
        for f in one._fields:
            assert float(np.asarray(getattr(both, f))[k]) == float(np.asarray(getattr(one, f))[0]), (task.name, f)
        length = float(np.linalg.norm(np.subtract(task.end, task.start)))
        np.testing.assert_allclose(float(np.asarray(both.speed)[k]), length / (task.duration - task.ramp), rtol=1e-9)


def test_series_matches_figures():
    ev = O.evaluator(ur5(), TC1, O.EnergyOptions(), O.OptimizerOptions())
    s = ev.series("constant", prof.nominal_params(TC1, "constant"))
    assert s["t"].shape == (TC1.samples,) and s["qd"].shape == (TC1.samples, 6)
    h = TC1.step
    e = h * (s["drawn"].sum() - 0.5 * (s["drawn"][0] + s["drawn"][-1]))
    np.testing.assert_allclose(e, O.baseline(TC1).energy[0], rtol=1e-12)
    np.testing.assert_allclose(s["drawn"], np.maximum(s["power"], 0).sum(axis=1), rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(s["rpy"][:, 2], TC1.nominal[2])


# --- the optimiser ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def constant_tc1():
    return O.optimize(TC1, "constant", "energy")


def test_constant_tc1_global_against_refined_grid(constant_tc1):
    """Real global check (fast): a 21 x 21 exact grid over the bounds, then an 11 x 11 exact grid
    around its best cell. The optimiser must not be worse than that by more than 0.01 J."""
    r = constant_tc1
    lo, hi = (np.asarray(b) for b in prof.param_bounds(TC1, "constant"))
    axes = [np.linspace(lo[i], hi[i], 21) for i in range(2)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 2)
    fig = O.evaluate_candidates(TC1, "constant", grid)
    best = grid[np.argmin(np.where(fig.feasible, fig.energy, np.inf))]
    cell = (hi - lo) / 20
    fine = [np.clip(np.linspace(best[i] - cell[i], best[i] + cell[i], 11), lo[i], hi[i]) for i in range(2)]
    grid2 = np.stack(np.meshgrid(*fine, indexing="ij"), -1).reshape(-1, 2)
    fig2 = O.evaluate_candidates(TC1, "constant", grid2)
    ref = min(fig.energy.min(), fig2.energy.min())
    assert r.energy <= ref + 0.01, (r.energy, ref, r.params)
    # and the optimiser beats the coarse grid (it is not merely a grid search)
    assert r.energy <= fig.energy.min() + 1e-9
    assert np.all(r.params >= lo) and np.all(r.params <= hi)
    # the reported figures are the exact figures of the reported parameters
    again = O.evaluate_candidates(TC1, "constant", r.params[None])
    np.testing.assert_allclose(again.energy, [r.energy], rtol=1e-13)
    np.testing.assert_allclose(again.manipulability_index, [r.manipulability_index], rtol=1e-13)


def test_result_structure(constant_tc1):
    r = constant_tc1
    opt = O.OptimizerOptions()
    assert set(r.stages) == {"screening", "descent", "final"}
    assert r.stages["screening"].evaluations == opt.candidates
    # finalists: each start's best, the best screening candidate and the nominal orientation
    assert r.stages["final"].evaluations == opt.n_starts + 2
    assert float(r.nominal.energy) >= r.energy and r.figures.energy == r.energy
    assert r.converged.shape == (opt.n_starts,) and r.converged.dtype == bool
    assert r.history["descent"].shape[1] == opt.n_starts
    assert np.all(np.diff(r.history["screening"]) <= 0)  # best-so-far
    assert r.evaluations == sum(s.evaluations for s in r.stages.values())
    assert r.wall_s > 0 and all(s.wall_s >= 0 for s in r.stages.values())
    assert r.objective_value == r.energy and np.isfinite(r.inverse_manipulability)
    # the descent improves on its starts (smoothed objective, screening grid)
    d = r.history["descent"]
    assert np.nanmin(d) <= np.nanmin(d[0]) + 1e-12


def test_deterministic(constant_tc1):
    again = O.optimize(TC1, "constant", "energy")
    np.testing.assert_array_equal(again.params, constant_tc1.params)
    assert again.energy == constant_tc1.energy


def test_lockstep_equals_one_by_one(constant_tc1):
    both = O.optimize_many([(TC1, "constant", "manipulability"), (TC1, "constant", "energy")])
    np.testing.assert_allclose(both[1].params, constant_tc1.params, rtol=0, atol=1e-12)
    assert both[0].objective == "manipulability"
    # manipulability optimum: the integral of 1/m is lower, the energy higher than at the energy optimum
    assert both[0].inverse_manipulability < constant_tc1.inverse_manipulability
    assert both[0].energy > constant_tc1.energy


class _Poisoned(O.Evaluator):
    """An evaluator whose power is NaN for candidates with pitch > 0.1 rad (infeasible)."""

    def streams(self, family, params, t, task_index=None):
        st = super().streams(family, params, t, task_index)
        bad = np.asarray(params)[:, 0] > 0.1
        drawn = np.where(bad[:, None], np.nan, st.drawn)
        return st._replace(drawn=drawn, drawn_smooth=np.where(bad[:, None], np.nan, st.drawn_smooth))


def test_nan_candidates_are_excluded_and_counted():
    opt = O.OptimizerOptions()
    ev = _Poisoned(ur5(), TC1, O.EnergyOptions(), O.EnergyOptions().smooth(opt.temperature, opt.sign_eps),
                   opt.chunk, opt.screen_samples)
    # the manipulability optimum of test case 1 has pitch ~ +0.19 rad: inside the poisoned region
    (r,) = O._optimize_group(ev, [(TC1, "constant", "manipulability")], opt, None)
    assert r.params[0] <= 0.1 + 1e-12
    assert r.stages["screening"].infeasible > 0
    assert np.isfinite(r.energy) and np.isfinite(r.inverse_manipulability)


class _AllNaN(O.Evaluator):
    def streams(self, family, params, t, task_index=None):
        st = super().streams(family, params, t, task_index)
        return st._replace(drawn=st.drawn * np.nan)


def test_all_nan_is_an_error_naming_the_stage():
    opt = O.OptimizerOptions(candidates=64)
    ev = _AllNaN(ur5(), TC1, O.EnergyOptions(), O.EnergyOptions().smooth(opt.temperature, opt.sign_eps),
                 opt.chunk, opt.screen_samples)
    with pytest.raises(NumericalError, match="stage 1: screening"):
        O._optimize_group(ev, [(TC1, "constant", "energy")], opt, None)


# --- bad input ----------------------------------------------------------------------------------


@pytest.mark.parametrize("kind, objective, match", [
    ("spline", "energy", "unknown profile 'spline'"),
    ("none", "energy", "profile 'none' has no parameters"),
    ("linear", "speed", "objective 'speed': expected one of energy, manipulability"),
])
def test_bad_problem(kind, objective, match):
    with pytest.raises(JaxEnergyError, match=match):
        O.optimize(TC1, kind, objective)


def test_reversed_bounds():
    import dataclasses

    bad = dataclasses.replace(TC1, lower=(0.0, 0.2, 4.4), upper=(0.0, -0.2, 5.0))
    with pytest.raises(JaxEnergyError, match=r"bounds of free angle pitch \[0.2, -0.2\]: expected lower < upper"):
        O.optimize(bad, "constant")


@pytest.mark.parametrize("field, value, match", [
    ("n_starts", 0, "n_starts = 0: expected a positive integer"),
    ("temperature", -1.0, "temperature = -1.0: expected a positive number"),
    ("screen_samples", 2, "screen_samples = 2: expected at least 3"),
])
def test_bad_options(field, value, match):
    with pytest.raises(JaxEnergyError, match=match):
        O.OptimizerOptions(**{field: value})


def test_parameter_count_mismatch():
    with pytest.raises(JaxEnergyError, match=r"params = \[0.0, 4.7\]: expected 4 values \[pitch0, pitch_f, yaw0, yaw_f\]"):
        O.evaluate_candidates(TC1, "linear", [[0.0, 4.7]])


# --- CLI --------------------------------------------------------------------------------------


def test_cli_optimize_json_and_out(tmp_path, capsys):
    import json

    from jaxenergy import cli

    out = tmp_path / "r.json"
    rc = cli.main(["optimize", "paper-tc1", "--profile", "constant", "--json", "--out", str(out), "--no-cache",
                   "--quiet"])
    stdout, err = capsys.readouterr()
    assert rc == cli.EXIT_LIMITS, err      # test case 1 exceeds the joint speed limit (docs/model.md)
    d = json.loads(stdout)
    assert json.loads(out.read_text()) == {**d, "wall_s": json.loads(out.read_text())["wall_s"]}
    for key in ("params", "energy_J", "baseline_energy_J", "saving_percent", "manipulability_index",
                "evaluations", "wall_s"):
        assert key in d
    np.testing.assert_allclose(d["saving_percent"], 100 * (d["baseline_energy_J"] - d["energy_J"]) / d["baseline_energy_J"])
    assert abs(d["baseline_energy_J"] - O.baseline(TC1).energy[0]) < 1e-9
    assert len(d["params"]) == 2 and d["energy_J"] < d["baseline_energy_J"]


@pytest.mark.parametrize("argv, part", [
    (["optimize", "paper-tc1", "--profile", "spline"], "spline"),
    (["optimize", "paper-tc1", "--profile", "none"], "--profile none has no parameters"),
    (["optimize", "paper-tc1", "--profile", "linear", "--objective", "speed"], "invalid choice: 'speed'"),
])
def test_cli_optimize_bad_arguments(capsys, argv, part):
    from jaxenergy import cli

    try:
        rc = cli.main(argv)
        err = capsys.readouterr().err
    except SystemExit as e:
        rc, err = e.code, capsys.readouterr().err
    assert rc == 2
    assert len(err.splitlines()) == 1 and err.startswith("jaxenergy: error: ") and "Traceback" not in err
    assert part in err


# --- global optimality, all families, cases and objectives (slow) -----------------------------


def _script():
    path = os.path.join(os.path.dirname(__file__), "..", "scripts", "check_global_optimality.py")
    spec = importlib.util.spec_from_file_location("check_global_optimality", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.slow
@pytest.mark.parametrize("case", ["paper-tc1", "paper-tc2"])
def test_global_optimality_grid_201(case):
    """Constant family: within 0.01 J (and 0.01 s of the 1/m integral) of a dense 201 x 201 grid."""
    mod = _script()
    task = paper_tc1() if case == "paper-tc1" else paper_tc2()
    ref = mod.grid_reference(task, 201, 256)
    res = O.optimize_many([(task, "constant", "energy"), (task, "constant", "manipulability")])
    assert res[0].energy <= ref["energy"]["value"] + 0.01, (res[0].energy, ref["energy"])
    assert res[1].inverse_manipulability <= ref["manipulability"]["value"] + 0.01, (res[1], ref["manipulability"])


@pytest.mark.slow
@pytest.mark.parametrize("case", ["paper-tc1", "paper-tc2"])
@pytest.mark.parametrize("objective", ["energy", "manipulability"])
def test_global_optimality_scipy_multistart(case, objective):
    """4-parameter families: within 0.05 of the best of 20 seeded L-BFGS-B runs (exact objective)."""
    mod = _script()
    task = paper_tc1() if case == "paper-tc1" else paper_tc2()
    kinds = ["linear", "trapezoidal", "poly3", "poly5"]
    res = O.optimize_many([(task, k, objective) for k in kinds])
    vg = mod._exact_fns(task)
    for k, r in zip(kinds, res):
        ref = mod.scipy_reference(task, k, objective, 20, 0, vg)
        assert r.objective_value <= ref["value"] + 0.05, (k, r.objective_value, ref)


@pytest.mark.slow
def test_autodiff_gradient_equals_finite_differences(rng):
    """The autodiff option: jax.value_and_grad of the smoothed objective == the FD stencil's slope,
    and the optimiser reaches the same optimum with it (compiles the gradient kernel: slow on CPU)."""
    opt = O.OptimizerOptions()
    ev = O.evaluator(ur5(), TC1, O.EnergyOptions(), opt)
    lo, hi = (np.asarray(b) for b in prof.param_bounds(TC1, "linear"))
    X = lo + (hi - lo) * rng.uniform(size=(3, 4))
    fam = np.full(3, prof.family_index("linear"))
    for weights in ((1.0, 0.0), (0.0, 1.0)):
        W = np.tile(weights, (3, 1))
        value, grad, valid = ev.value_and_grad(fam, X, W)
        assert valid.all()
        base = ev.screen(fam, X)
        np.testing.assert_allclose(value, weights[0] * base.energy_smooth + weights[1] * base.inverse_manipulability,
                                   rtol=1e-12)
        for d in range(4):
            h = 1e-6
            Xp = X.copy()
            Xp[:, d] += h
            Xm = X.copy()
            Xm[:, d] -= h
            fp, fm = ev.screen(fam, Xp), ev.screen(fam, Xm)
            slope = (weights[0] * (fp.energy_smooth - fm.energy_smooth)
                     + weights[1] * (fp.inverse_manipulability - fm.inverse_manipulability)) / (2 * h)
            np.testing.assert_allclose(grad[:, d], slope, rtol=2e-5, atol=1e-6 * np.abs(value).max())
    fd = O.optimize(TC1, "poly3", "manipulability")
    ad = O.optimize(TC1, "poly3", "manipulability", opt=O.OptimizerOptions(gradient="autodiff"))
    assert abs(ad.objective_value - fd.objective_value) < 1e-3


def test_a_new_family_joins_by_one_function():
    """Registering one angle function adds a family to the registry and to the unified kernel."""
    @prof.register_profile("cosine", 2, "rest-to-rest half cosine")
    def cosine(task, p, t):
        return p[0] + (p[1] - p[0]) * 0.5 * (1.0 - jnp.cos(jnp.pi * t / task.duration))

    try:
        assert "cosine" in prof.profile_names() and prof.n_params(TC1, "cosine") == 4
        params = np.array([0.1, -0.2, 4.6, 4.9])
        ref = prof.orientation(TC1, "cosine", jnp.asarray(params))
        uni = prof.unified_orientation(TC1, jnp.asarray(prof.family_index("cosine")),
                                       jnp.asarray(prof.pad_params(TC1, "cosine", params)))
        for t in (0.0, 0.2, TC1.duration):
            for x, y in zip(_derivs(ref, jnp.asarray(t)), _derivs(uni, jnp.asarray(t))):
                np.testing.assert_array_equal(x, y)
        _, rate, _ = _derivs(ref, jnp.asarray(0.5 * TC1.duration))
        np.testing.assert_allclose(rate[1], -0.3 * 0.5 * np.pi / TC1.duration, rtol=1e-14)  # exact derivative
        # the earlier families keep their indices
        assert prof.family_names()[:5] == ("constant", "linear", "trapezoidal", "poly3", "poly5")
    finally:
        del prof.PROFILES["cosine"]


def test_gradient_option_is_checked_by_name():
    """The default is the one rule ('auto': the stencil up to FD_MAX_PARAMS padded parameters,
    measured cheaper on the CPU for every registered family, reverse mode beyond); anything but
    'auto', 'fd' or 'autodiff' is refused with the value named."""
    assert O.OptimizerOptions().gradient == "auto"
    ev = O.evaluator(ur5(), TC1, O.EnergyOptions(), O.OptimizerOptions())
    assert O._gradient(O.OptimizerOptions(), ev) == "fd"          # the paper's families: P = 4
    big = O.evaluator(ur5(), TC1, O.EnergyOptions(), O.OptimizerOptions(), group=prof.group_of("bspline32"))
    assert prof.padded_size(TC1, big.group) == O.FD_MAX_PARAMS == 64
    assert O._gradient(O.OptimizerOptions(), big) == "fd"             # bspline32: measured cheaper too
    assert O._gradient(O.OptimizerOptions(gradient="autodiff"), big) == "autodiff"
    with pytest.raises(JaxEnergyError, match="'reverse'"):
        O.OptimizerOptions(gradient="reverse")


def test_precompile_runs_in_the_background_and_is_reused():
    """batch.precompile starts the compile; executable() waits for it and returns that very
    executable (one compile, counted once), whose result is the plain jit's."""
    from jaxenergy import batch

    key = ("test-precompile", float(np.pi))
    x = np.linspace(0.0, 1.0, 7)

    def build():
        return lambda a: jnp.sin(a) * 2.0

    before = batch.compile_stats()["count"]
    batch.precompile(key, build, (x,))
    batch.precompile(key, build, (x,))  # a second request is a no-op
    exe, _ = batch.executable(key, build, (x,))
    exe2, waited = batch.executable(key, build, (x,))
    assert exe2 is exe and waited == 0.0
    assert batch.compile_stats()["count"] == before + 1
    np.testing.assert_allclose(np.asarray(exe(x)), 2.0 * np.sin(x), rtol=0, atol=1e-15)


def test_precompile_lowered_here_traces_in_the_caller_and_compiles_in_the_background():
    """``precompile(..., lower_here=True)``: the kernel is traced in the calling thread (the
    Python work) and only XLA's compilation runs in the pool; the executable is the one a
    later executable() call returns, computing what the plain jit does."""
    import threading

    from jaxenergy import batch

    traced_in = []

    def build():
        def f(a):
            traced_in.append(threading.current_thread().name)
            return jnp.cos(a) + a

        return f

    key = ("test-precompile-lowered-here", float(np.e))
    x = np.linspace(0.0, 1.0, 5)
    batch.precompile(key, build, (x,), lower_here=True)
    assert traced_in == [threading.current_thread().name]
    exe, _ = batch.executable(key, build, (x,))
    assert traced_in == [threading.current_thread().name]  # not traced again
    np.testing.assert_allclose(np.asarray(exe(x)), np.cos(x) + x, rtol=0, atol=1e-15)


def test_the_optimiser_prepares_exactly_the_programs_it_runs(monkeypatch):
    """Stage 1's kernel and stage 3's limit report are prepared before the screening, at the
    shapes the stages then call: every prepared kernel is one the stages use (no program
    compiled in vain), and the result equals the run without preparing."""
    from jaxenergy import batch

    opt = O.OptimizerOptions(candidates=16, candidates_4=16, n_starts=1, steps=2)
    prepared, used = [], []
    real_pre, real_exe = batch.precompile, batch.executable
    monkeypatch.setattr(batch, "precompile", lambda key, build, args, lower_here=False: (
        prepared.append(batch._full_key(key, args)), real_pre(key, build, args, lower_here))[1])
    monkeypatch.setattr(batch, "executable", lambda key, build, args: (
        used.append(batch._full_key(key, args)), real_exe(key, build, args))[1])
    r = O.optimize(TC1, "poly3", opt=opt)
    assert {k[0][0] for k in prepared} == {"forward", "limits"}
    assert set(prepared) <= set(used)
    monkeypatch.setattr(batch.Evaluator, "prepare_streams", lambda *a: None)
    monkeypatch.setattr(batch.Evaluator, "prepare_limits", lambda *a: None)
    r0 = O.optimize(TC1, "poly3", opt=opt)
    np.testing.assert_array_equal(r.params, r0.params)
    assert r.energy == r0.energy and r.limits == r0.limits
