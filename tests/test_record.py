"""The one record of a motion (jaxenergy.record.Figures) and its JSON mapping (jaxenergy.results).

The optimiser's record against the public per-candidate evaluation (metrics.evaluate and the
limit summary of its time series), a JSON round trip, files written before the record
(``optimize --out`` rows of tests/data, the committed study results) loading, and the
results file's schema version.
"""

import json
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxenergy import limits as lim
from jaxenergy import optimizer as O
from jaxenergy import profiles as prof
from jaxenergy.errors import JaxEnergyError
from jaxenergy.record import Figures, figures
from jaxenergy.results import (SCHEMA_VERSION, figures_from_json, figures_to_json, limits_report_dict, load_rows,
                               results_document, write_json)
from jaxenergy.robot import ur5
from jaxenergy.taskfile import paper_tc1

HERE = os.path.dirname(__file__)
ROOT = os.path.dirname(HERE)
TC1 = paper_tc1()


@pytest.fixture(scope="module")
def tc1_records():
    """Exact records of three tc1 candidates (the nominal, a corner, an inner point), with limits."""
    lo, hi = (np.asarray(b) for b in prof.param_bounds(TC1, "constant"))
    params = np.stack([np.asarray(prof.nominal_params(TC1, "constant")), lo, 0.3 * lo + 0.7 * hi])
    ev = O.evaluator(ur5(), TC1, O.EnergyOptions(), O.OptimizerOptions())
    padded = np.stack([prof.pad_params(TC1, "constant", p) for p in params])
    return params, ev.exact(np.full(3, prof.family_index("constant")), padded, lim.SINGULARITY_THRESHOLD)


def test_record_is_a_pytree_that_batches_and_indexes(tc1_records):
    _, fig = tc1_records
    leaves = jax.tree_util.tree_leaves(fig)
    assert all(np.shape(x)[0] == 3 for x in leaves)
    one = fig.take(1)
    assert isinstance(one, Figures) and np.shape(one.energy) == () and one.rms_motor_torque.shape == (6,)
    assert float(one.energy) == float(fig.energy[1])
    # a record is a valid jit/vmap argument and output (arrays are leaves)
    doubled = jax.jit(lambda f: f.replace(energy=2 * f.energy))(fig)
    np.testing.assert_array_equal(np.asarray(doubled.energy), 2 * fig.energy)
    traced = jax.vmap(lambda e, v: figures(energy=e, manipulability_index=e, inverse_manipulability=e,
                                           min_manipulability=e, peak_joint_speed=e, peak_motor_torque=e,
                                           valid=v, finite=v, physical=v))(jnp.array([1.0, jnp.nan]),
                                                                             jnp.array([True, True]))
    assert np.asarray(traced.reason).tolist() == [0, lim.NONFINITE_ENERGY]
    assert np.asarray(traced.feasible).tolist() == [True, False]


def test_record_equals_the_public_evaluation_and_limit_report(tc1_records):
    from jaxenergy.metrics import evaluate
    from jaxenergy.pipeline import series as pipeline_series

    params, fig = tc1_records
    robot = ur5()
    for k in range(3):
        fn = prof.orientation(TC1, "constant", jnp.asarray(params[k]))
        m = evaluate(robot, TC1, fn)
        np.testing.assert_allclose(fig.energy[k], float(m.energy), rtol=1e-12)
        np.testing.assert_allclose(fig.manipulability_index[k], float(m.manipulability_index), rtol=1e-12)
        np.testing.assert_allclose(fig.peak_joint_speed[k], float(m.peak_joint_speed), rtol=1e-12)
        t, _, s = pipeline_series(robot, TC1, fn)
        summary = lim.limit_summary(robot, t, s)
        # the RMS torque is the limit report's, and the reason its failed checks
        np.testing.assert_allclose(fig.rms_motor_torque[k], np.asarray(summary.torque_rms.per_joint), rtol=1e-12,
                                   atol=1e-15)  # joint 6 carries ~1e-17 Nm of rounding
        assert int(fig.reason[k]) == int(lim.reason_codes(m, None, summary))
        assert bool(fig.feasible[k]) == bool(lim.feasible(summary))
    # test case 1 is too fast for the UR5's speed limit at every constant orientation
    assert np.all(fig.reason & lim.SPEED_LIMIT) and not fig.feasible.any() and fig.admissible.all()


def test_every_limit_report_carries_the_tool_peaks(tc1_records):
    """The batch engine's limit report (optimize, reproduce, verify, the studies) carries the TCP's
    peak speed and acceleration, :func:`jaxenergy.limits.tool_peaks`' and the line's closed form
    (1 m in 0.75 s, 0.15 s ramps: v = L / (T - ramp), a = v / ramp), and its JSON keeps them."""
    from jaxenergy.grid import time_grid

    _, fig = tc1_records
    tool = fig.limits.tool
    np.testing.assert_allclose(np.asarray(tool.speed), 1.0 / 0.6, rtol=1e-12)
    np.testing.assert_allclose(np.asarray(tool.acceleration), 1.0 / 0.6 / 0.15, rtol=1e-12)
    public = lim.tool_peaks(TC1, time_grid(TC1, jnp.float64))
    for a, b in zip(tool, public):
        np.testing.assert_allclose(np.asarray(a), float(b), rtol=1e-12)
    report = figures_to_json(fig.take(0))["limits"]["tool"]
    assert report["peak_speed_m_s"] == pytest.approx(1.0 / 0.6, rel=1e-12)
    assert report["peak_acceleration_time_s"] == pytest.approx(float(public.acceleration_time), abs=1e-15)


def test_json_round_trip(tc1_records, tmp_path):
    _, fig = tc1_records
    one = fig.take(2)
    d = figures_to_json(one, duration=TC1.duration)
    assert d["reasons"] == lim.describe_reasons(int(one.reason)) and d["reason_code"] == int(one.reason)
    assert d["limits"] == limits_report_dict(one.limits) and "tool" in d["limits"]
    path = tmp_path / "r.json"
    write_json(path, d)
    back = figures_from_json(json.loads(path.read_text()))
    for a, b in zip(jax.tree_util.tree_leaves(one), jax.tree_util.tree_leaves(back)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert figures_to_json(back, duration=TC1.duration) == d


def test_optimize_result_carries_its_record_and_old_optimize_files_load():
    """A row written by `jaxenergy optimize --out` before the record (tests/data) reads back as the
    record; the optimiser's record of that task and family gives the same figures."""
    row = json.load(open(os.path.join(HERE, "data", "optimize_tc2_constant.json")))
    old = figures_from_json(row)
    assert float(old.energy) == row["energy_J"] and bool(old.feasible) == row["feasible"] is True
    assert int(old.reason) == 0 and float(old.limits.speed.peak) == row["limits"]["joint_speed"]["peak"]
    assert figures_to_json(old)["limits"] == row["limits"]   # the report survives the round trip exactly


def test_old_row_beyond_a_limit_loads_with_its_reason():
    """test case 1's linear optimum (tests/data, written by `optimize --out` before the record) runs
    beyond the UR5's joint speed limit: the row reads back infeasible with the speed bit alone."""
    row = json.load(open(os.path.join(HERE, "data", "optimize_tc1_linear.json")))
    fig = figures_from_json(row)
    assert row["feasible"] is False and not bool(fig.feasible)
    assert int(fig.reason) == lim.SPEED_LIMIT and bool(fig.admissible)
    assert float(fig.limits.speed.ratio) == row["limits"]["joint_speed"]["ratio"] > 1


def test_committed_study_rows_load():
    for name in ("beyond.json", "beyond_timelaw.json"):
        data = json.load(open(os.path.join(ROOT, "experiments", "results", name)))
        for row in data["rows"]:
            fig = figures_from_json(row)
            assert (float(fig.energy) == row["energy_J"]) or (row["energy_J"] is None and np.isnan(fig.energy))
    import csv
    with open(os.path.join(ROOT, "experiments", "results", "sweep_bounds", "sweep_bounds.csv")) as f:
        rows = list(csv.DictReader(f))
    fig = figures_from_json(rows[0])
    assert np.isfinite(fig.energy) and float(fig.energy) == float(rows[0]["optimal_J"])


def test_results_document_carries_the_schema_version(tmp_path):
    row = json.load(open(os.path.join(HERE, "data", "optimize_tc2_constant.json")))
    doc = results_document([row])
    assert doc["schema_version"] == SCHEMA_VERSION
    write_json(tmp_path / "new.json", doc)
    assert load_rows(tmp_path / "new.json")[0].params == tuple(row["params"])
    assert load_rows(os.path.join(HERE, "data", "optimize_tc2_constant.json"))[0].profile == "constant"  # version 1
    write_json(tmp_path / "future.json", dict(doc, schema_version=SCHEMA_VERSION + 1))
    with pytest.raises(JaxEnergyError, match="schema_version = 3: expected an integer from 1 to 2"):
        load_rows(tmp_path / "future.json")


@pytest.mark.parametrize("row, match", [({"energy_J": "x"}, "energy_J = \"x\": expected a number"),
                                        ({"reachable": 3}, "reachable = 3: expected true or false"),
                                        ({"limits": {"joint_speed": {}}}, "limits report: KeyError"),
                                        ({"reason_code": -1}, "reason_code = -1")])
def test_bad_rows_are_one_line_errors(row, match):
    with pytest.raises(JaxEnergyError, match=match):
        figures_from_json(row)
