"""Time-law co-design: the progress law, its threading through the pipeline, the default path
unchanged, and the co-designed rows re-evaluated by the test-side reference of Eqs. 1-6."""

import json
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxenergy.config import enable_x64

enable_x64()

from jaxenergy import grid, timelaw  # noqa: E402
from jaxenergy import profiles as prof  # noqa: E402
from jaxenergy.errors import JaxEnergyError  # noqa: E402
from jaxenergy.metrics import candidate_energy, evaluate  # noqa: E402
from jaxenergy.pipeline import series  # noqa: E402
from jaxenergy.robot import ur5  # noqa: E402
from jaxenergy.taskfile import resolve_task  # noqa: E402

from paths import ROOT  # noqa: E402

RESULTS = os.path.join(ROOT, "experiments", "results", "beyond_timelaw.json")


@pytest.fixture(scope="module")
def task():
    return resolve_task("paper-tc1")


def _raw(k=9, seed=0):
    return np.random.default_rng(seed).uniform(-3.0, 3.0, k)


def test_law_monotone_rest_to_rest(task):
    T = float(task.duration)
    for raw in (_raw(), _raw(4, 1), timelaw.trapezoid_params(task)):
        law = timelaw.progress_fn(T, jnp.asarray(raw))
        t = jnp.linspace(0.0, T, 2001)
        s = np.asarray(jax.vmap(law)(t))
        v = np.asarray(jax.vmap(jax.grad(law))(t))
        assert s[0] == 0.0 and s[-1] == 1.0
        assert np.all(np.diff(s) >= -1e-15) and np.all(v >= -1e-12)
        assert abs(v[0]) < 1e-12 and abs(v[-1]) < 1e-12  # rest to rest
        assert np.all(v[1:-1] > 0.0)
        # clamped outside [0, T]
        assert float(law(jnp.asarray(-0.1))) == 0.0 and float(law(jnp.asarray(T + 0.1))) == 1.0


def test_law_derivatives_match_central_differences(task):
    T = float(task.duration)
    law = timelaw.progress_fn(T, jnp.asarray(_raw()))
    d1, d2 = jax.grad(law), jax.grad(jax.grad(law))
    h = 1e-5
    for t in np.linspace(0.03, T - 0.03, 13):
        t = jnp.asarray(t)
        assert abs(float(d1(t)) - float((law(t + h) - law(t - h)) / (2 * h))) < 1e-7
        assert abs(float(d2(t)) - float((d1(t + h) - d1(t - h)) / (2 * h))) < 1e-5


def test_law_rejects_bad_input(task):
    with pytest.raises(JaxEnergyError, match="n_ctrl"):
        timelaw.progress_fn(1.0, jnp.zeros(1))
    with pytest.raises(JaxEnergyError, match="expected a vector"):
        timelaw.progress_fn(1.0, jnp.zeros((2, 3)))
    with pytest.raises(JaxEnergyError, match="n_ctrl"):
        timelaw.trapezoid_params(task, 3)


def test_warm_start_close_to_trapezoid(task):
    t = jnp.linspace(0.0, float(task.duration), 301)
    s = jax.vmap(timelaw.progress_fn(task.duration, jnp.asarray(timelaw.trapezoid_params(task))))(t)
    s0 = jax.vmap(timelaw.trapezoid_fn(task))(t)
    assert float(jnp.max(jnp.abs(s - s0))) < 0.03


def test_default_path_unchanged(task):
    """law_fn=None is the trapezoid: the same lowered program, and law_fn = the trapezoid gives
    the same energy (to rounding)."""
    robot = ur5()
    kind = "poly5"
    p = jnp.asarray(prof.nominal_params(task, kind)) + 0.05

    def energy(law_fn):
        return lambda x: candidate_energy(robot, task, prof.orientation(task, kind, x), law_fn=law_fn)

    plain = jax.jit(lambda x: candidate_energy(robot, task, prof.orientation(task, kind, x)))
    assert jax.jit(energy(None)).lower(p).as_text() == plain.lower(p).as_text()
    e0, e1 = float(plain(p)), float(jax.jit(energy(timelaw.trapezoid_fn(task)))(p))
    assert e0 == pytest.approx(e1, rel=1e-13)


def test_codesigned_energy_reevaluated(task):
    """An (orientation, time law) pair: evaluate's energy equals the trapezoid rule over
    pipeline.series' drawn power, and differs from the fixed law's."""
    robot = ur5()
    kind = prof.register_bspline(4)
    p = jnp.asarray(prof.nominal_params(task, kind)) + 0.02
    law = timelaw.progress_fn(task.duration, jnp.asarray(_raw(9, 3) * 0.3))
    rpy = prof.orientation(task, kind, p)
    e = float(jax.jit(lambda: evaluate(robot, task, rpy, law_fn=law).energy)())
    _, _, s = jax.jit(lambda: series(robot, task, rpy, law_fn=law))()
    e_series = float(grid.trapezoid(s.drawn, task.step))
    e_fixed = float(jax.jit(lambda: evaluate(robot, task, rpy).energy)())
    assert e == pytest.approx(e_series, rel=1e-12)
    assert abs(e - e_fixed) > 1e-3


def test_committed_rows_reproduce():
    """Every committed time-law row (24: all drive modes), its energy re-evaluated by the
    test-side reference of Eqs. 1-6 (tests/references.py: Pinocchio's RNEA and NumPy on the
    joint trajectory of the row's orientation and speed law), and its peak joint speeds."""
    from references import drive_variants, paper_drawn_vectorized, paper_grid, paper_link_torques, paper_trapezoid

    DRIVES = drive_variants()

    with open(RESULTS) as f:
        rows = json.load(f)["rows"]
    robot = ur5()
    assert len(rows) == 24 and {r["time_law"] for r in rows} == {"fixed", "optimised"}
    assert set(DRIVES) == {r["drive_mode"] for r in rows}
    kernels = {}  # one compiled series per (test case, profile, fixed / optimised law)

    def kernel(task, kind, fixed):
        def run(p, w):
            law = None if fixed else timelaw.progress_fn(task.duration, w)
            _, _, s = series(robot, task, prof.orientation(task, kind, p), law_fn=law)
            return s.q, s.qd, s.qdd
        return kernels.setdefault((task.name, kind, fixed), jax.jit(run))

    worst = 0.0
    for r in rows:
        assert r["verified"] is True
        task = resolve_task(r["test_case"])
        prof.register_bspline(prof.control_points(r["profile"]))
        fixed = r["time_law"] == "fixed"
        w = jnp.zeros(2) if fixed else jnp.asarray(r["time_law_params"])
        q, qd, qdd = (np.asarray(x) for x in jax.device_get(kernel(task, r["profile"], fixed)(
            jnp.asarray(r["params"]), w)))
        drawn = paper_drawn_vectorized(robot, qd, qdd, paper_link_torques(robot, q, qd, qdd), DRIVES[r["drive_mode"]])
        e = paper_trapezoid(paper_grid(task), drawn)
        assert e == pytest.approx(r["energy_J"], rel=1e-9), (r["test_case"], r["family"], r["drive_mode"])
        worst = max(worst, abs(e - r["energy_J"]) / e)
        peak = np.max(np.abs(qd), axis=0)
        # (atol: a joint at rest peaks at ~1e-13 rad/s, rounding of the engine's summation order)
        np.testing.assert_allclose(peak, r["per_joint_peak_speed_rad_s"], rtol=1e-9, atol=1e-12)
        if r["feasible"]:
            assert np.all(peak <= np.asarray(r["speed_cap_rad_s"]) * (1 + 1e-9))
    assert worst < 1e-9, worst


@pytest.mark.slow
def test_quick_run(tmp_path):
    import importlib.util

    spec = importlib.util.spec_from_file_location("beyond", os.path.join(ROOT, "experiments", "beyond.py"))
    beyond = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(beyond)
    rows = beyond.main(["--time-law", "--quick", "--out", str(tmp_path)])
    assert [r["time_law"] for r in rows] == ["fixed", "optimised", "optimised"]
    assert all(r["verified"] for r in rows)
    assert rows[2]["energy_J"] < rows[0]["energy_J"]
    assert os.path.exists(tmp_path / "beyond_timelaw.json")


def test_verify_rejects_bad_law_params():
    from jaxenergy.verify import verify_rows

    row = {"task": "paper-tc1", "profile": "none", "params": []}
    with pytest.raises(JaxEnergyError, match="time-law parameters"):
        verify_rows([row], law_params=[[0.0]], claims=False)
    with pytest.raises(JaxEnergyError, match="claims=False"):
        verify_rows([row], law_params=[[0.0, 0.0]])


# --- the time law as an option of the one optimiser ------------------------------------------


def _beyond():
    import importlib.util

    spec = importlib.util.spec_from_file_location("beyond_tl", os.path.join(ROOT, "experiments", "beyond.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


TL_CFG = dict(CTRL=6, STEPS=3, LR_PARAMS=0.01, LR_LAW=0.05, FINAL_LR=0.005, CANDIDATES=4)


@pytest.fixture(scope="module")
def codesigned():
    """beyond.py's time-law co-design of bspline4 on a coarse test case 1 (101 samples), and
    the same problem through optimize() directly."""
    from jaxenergy import limits as lim
    from jaxenergy import optimizer as O

    beyond = _beyond()
    task = resolve_task("paper-tc1").with_samples(101)
    kind = prof.register_bspline(4)
    x0 = prof.fit_params(task, kind, prof.orientation(task, "poly5", [0.1, -0.1, 0.05, -0.05]))
    robot = lim.with_speed_caps(ur5(), np.full(6, 2.0 * np.pi))  # (test case 1's nominal exceeds pi rad/s)
    study = beyond.codesign(robot, task, kind, x0, beyond.DRIVES["per_motor"], TL_CFG)
    law = O.TimeLawOptions(control_points=6, learning_rate=0.05)
    opt = O.OptimizerOptions(candidates_4=4, n_starts=1, steps=3, learning_rate=0.01, final_learning_rate=0.005,
                             screen_samples=101, chunk=2)
    direct = O.optimize(task, kind, robot=robot, opt=opt, limits=lim.LimitOptions(enforce=True), x0=x0[None],
                        time_law=law)
    return task, kind, x0, study, direct, robot


@pytest.mark.slow
def test_time_law_option_is_the_study(codesigned):
    """The study's co-design is optimize(..., time_law=...): the same parameters and energy."""
    task, kind, x0, study, direct, _ = codesigned
    np.testing.assert_array_equal(study.params, direct.params)
    np.testing.assert_array_equal(study.time_law_params, direct.time_law_params)
    assert study.energy == direct.energy
    assert study.time_law_params.shape == (3,)


@pytest.mark.slow
def test_time_law_optimum_reevaluated_and_no_worse_than_its_warm_start(codesigned):
    """The optimiser's exact energy of (orientation, law) equals metrics.evaluate along that law
    (another path through the pipeline), and is no worse than the warm start (a finalist)."""
    task, kind, x0, _, r, robot = codesigned
    law = timelaw.progress_fn(task.duration, jnp.asarray(r.time_law_params))
    e = float(jax.jit(lambda: evaluate(robot, task, prof.orientation(task, kind, jnp.asarray(r.params)),
                                       law_fn=law).energy)())
    assert r.energy == pytest.approx(e, rel=1e-10)
    warm_law = timelaw.progress_fn(task.duration, jnp.asarray(timelaw.trapezoid_params(task, 6)))
    e_warm = float(jax.jit(lambda: evaluate(robot, task, prof.orientation(task, kind, jnp.asarray(x0)),
                                            law_fn=warm_law).energy)())
    assert r.feasible and r.energy <= e_warm * (1 + 1e-12)
    assert len(r.history["finalists"]) >= 4  # descent best, screening best(s), warm start, nominal


@pytest.mark.slow
def test_time_law_params_stay_in_their_box():
    """A law optimised alone with a large step: the raw parameters within +/-RAW_BOUND, the
    orientation held at the warm start, the law monotone from 0 to 1."""
    from jaxenergy import optimizer as O

    task = resolve_task("paper-tc1").with_samples(101)
    kind = prof.register_bspline(4)
    x0 = np.asarray(prof.nominal_params(task, kind)) + 0.05
    opt = O.OptimizerOptions(candidates_4=4, n_starts=1, steps=4, learning_rate=0.01, final_learning_rate=0.01,
                             screen_samples=101, chunk=2)
    law = O.TimeLawOptions(control_points=6, learning_rate=0.9, free_orientation=False, spread=20.0)
    r = O.optimize(task, kind, opt=opt, x0=x0[None], time_law=law)
    assert np.all(np.abs(r.time_law_params) <= timelaw.RAW_BOUND)
    np.testing.assert_allclose(r.params, x0, rtol=0, atol=1e-12)
    s = jax.vmap(timelaw.progress_fn(task.duration, jnp.asarray(r.time_law_params)))(
        jnp.linspace(0.0, float(task.duration), 201))
    assert float(s[0]) == 0.0 and float(s[-1]) == pytest.approx(1.0, abs=1e-12)
    assert np.all(np.diff(np.asarray(s)) >= -1e-15)


def test_time_law_work_items_without_a_compile(task):
    """The default stand-in of the slow tests above (no kernel compiled): the law's candidates
    in their box with the special points first, a problem's slots (the law's after the padded
    profile's, its raw box, frozen orientation when the law is alone, the warm starts) and the
    split back to (orientation, law)."""
    from jaxenergy import optimizer as O

    kind = prof.register_bspline(4)
    lo, hi = (np.asarray(b) for b in prof.param_bounds(task, kind))
    x0 = np.asarray(prof.nominal_params(task, kind)) + 0.05
    w0 = timelaw.trapezoid_params(task, 6) + 0.5
    for free in (True, False):
        law = O.TimeLawOptions(control_points=6, free_orientation=free, x0=tuple(w0), spread=2.0)
        c = O.law_candidates(task, kind, 16, law, seed=0, x0=x0[None])
        assert c.shape == (16, lo.size + 3)
        assert np.all((c[:, :lo.size] >= lo) & (c[:, :lo.size] <= hi))
        assert np.all(np.abs(c[:, lo.size:]) <= timelaw.RAW_BOUND)
        np.testing.assert_array_equal(c[1], np.concatenate([x0, w0]))          # the warm start
        np.testing.assert_array_equal(c[0, lo.size:], timelaw.trapezoid_params(task, 6))  # nominal's law
        assert np.max(np.abs(c[2:, lo.size:] - w0)) <= 2.0 + 1e-12
        assert np.ptp(c[2:, lo.size:], axis=0).min() > 0.1                    # perturbed
        if not free:  # the orientation held at the warm start
            np.testing.assert_array_equal(c[:, :lo.size], np.broadcast_to(x0, (16, lo.size)))
        p = O.Problem.of(task, kind, "energy", law=law, held=x0[None])
        P = prof.padded_size(task, prof.group_of(kind))
        assert p.lower.size == P + 3 and p.n_profile == P
        np.testing.assert_array_equal(p.lower[P:], -timelaw.RAW_BOUND)
        np.testing.assert_array_equal(p.span[P:], 2 * timelaw.RAW_BOUND)
        assert p.free[:P].sum() == (prof.param_mask(task, kind).sum() if free else 0) and p.free[P:].all()
        assert p.warm.shape == (1, P + 3)
        orient, raw = p.split(p.warm[0])
        np.testing.assert_allclose(orient, x0, rtol=0, atol=1e-15)
        np.testing.assert_array_equal(raw, w0)
    plain = O.Problem.of(task, kind, "energy")
    assert plain.free is None and plain.warm is None and plain.law is None
    assert plain.split(plain.nominal)[1] is None


@pytest.mark.parametrize("kwargs, match", [
    (dict(control_points=3), "n_ctrl = 3"),
    (dict(control_points=2.5), "n_ctrl = 2.5"),
    (dict(learning_rate=0.0), "learning_rate = 0.0"),
    (dict(learning_rate=float("nan")), "learning_rate = nan"),
    (dict(spread=-1.0), "spread = -1.0"),
    (dict(free_orientation="yes"), "free_orientation = 'yes'"),
    (dict(control_points=6, x0=[0.0, 0.0]), "x0 of shape \\(2,\\)"),
    (dict(control_points=6, x0=[0.0, 0.0, 7.0]), "within \\+/-6.0"),
    (dict(control_points=6, x0=[[0.0, 0.0, 0.0]]), "x0 of shape \\(1, 3\\)"),
])
def test_bad_time_law_option_is_a_one_line_error(kwargs, match):
    from jaxenergy import optimizer as O

    with pytest.raises(JaxEnergyError, match=match) as e:
        O.TimeLawOptions(**kwargs)
    assert "\n" not in str(e.value)


def test_time_law_option_of_the_wrong_type_is_a_one_line_error(task):
    from jaxenergy import optimizer as O

    with pytest.raises(JaxEnergyError, match="time_law = 12: expected a TimeLawOptions") as e:
        O.optimize(task, "poly5", time_law=12)
    assert "\n" not in str(e.value)
