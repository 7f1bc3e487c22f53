"""The CLI's default ``verify`` backend, MJX, in the default suite: one batched MJX rollout
(float64) of a short task, equal to the C MuJoCo rollout of the same row and within the
verification's thresholds. The paper tasks' MJX rollouts (float64 and float32) are in the slow
suite (tests/test_verify.py)."""

import numpy as np
import pytest

from jaxenergy import verify as vf
from jaxenergy.task import Task
from jaxenergy.taskfile import paper_tc1

# A 0.12 s, 4 cm stretch of test case 1's line (its orientation, IK reference and 1 ms step):
# 121 samples, so the rollout is cheap and the compile is the step function's alone.
TC1 = paper_tc1()
START = np.asarray(TC1.start, float)
DIRECTION = (np.asarray(TC1.end, float) - START) / np.linalg.norm(np.asarray(TC1.end, float) - START)
SHORT = Task(start=tuple(START.tolist()), end=tuple((START + 0.04 * DIRECTION).tolist()), duration=0.12, ramp=0.03,
             nominal=TC1.nominal, free=TC1.free, lower=TC1.lower, upper=TC1.upper, dt=TC1.dt,
             ik_reference=TC1.ik_reference, name="tc1-short")
ROWS = [{"task_spec": SHORT.to_dict(), "profile": "poly5",
         "params": [TC1.nominal[1] + 0.1, TC1.nominal[1] - 0.1, TC1.nominal[2] + 0.1, TC1.nominal[2] - 0.05]}]


def test_mjx_rollout_of_a_short_task_equals_c_mujoco():
    assert SHORT.samples == 121
    (mjx,) = vf.verify_rows(ROWS, backend="mjx", series=True)
    (c,) = vf.verify_rows(ROWS, backend="mujoco", series=True)
    assert mjx["backend"] == "mjx" and mjx["dtype"] == "float64" and mjx["ok"], mjx
    assert c["ok"], c
    # the same float64 integration of the same model and feedforward (measured ~1e-14 rad)
    np.testing.assert_allclose(mjx["series"]["sim_q"], c["series"]["sim_q"], rtol=0, atol=1e-11)
    assert mjx["energy_rollout_J"] == pytest.approx(c["energy_rollout_J"], rel=1e-10)
    assert mjx["energy_planned_J"] == pytest.approx(c["energy_planned_J"], rel=1e-12)
    # stage-exact feedforward: tracking and path errors far below the thresholds (1e-3 rad, 0.5 mm)
    assert mjx["max_tracking_error_rad"] < 1e-8 and mjx["max_path_deviation_mm"] < 1e-5
    assert mjx["energy_rel_error"] < 1e-9
