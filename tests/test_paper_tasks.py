"""The paper's kinematic figures and baseline energies (Section 4, Tables 5-8).

Manipulability indices are the paper's published numbers (3 significant digits); the
energies are checked against an independent computation of the Tables 1-4 model
(tests/references.py: joint rates from the tool's speed law and Pinocchio's Jacobian,
link torques from Pinocchio, Eqs. 1-6 in NumPy), which gives 82-90 J (docs/model.md: the
paper's 220.4 / 222.7 J are not reachable with its own tables read literally).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxenergy.api import evaluate_batch, evaluate_params, time_series
from jaxenergy.electrical import EnergyOptions
from jaxenergy.kinematics import fk
from jaxenergy.profiles import nominal_params
from jaxenergy.robot import ur5
from jaxenergy.taskfile import paper_tc1, paper_tc2
from references import paper_energy_from_q

PAPER = {"paper-tc1": 0.0476, "paper-tc2": 0.0654}


@pytest.fixture(scope="module")
def nominal():
    robot = ur5()
    out = {}
    for task in (paper_tc1(), paper_tc2()):
        out[task.name] = (task, evaluate_params(robot, jnp.zeros(0), task, "none"),
                          time_series(robot, jnp.zeros(0), task, "none"))
    return out


@pytest.fixture(scope="module")
def reference_energy(nominal):
    """Independent baseline energies [J] of both tasks, from the nominal joint angles alone
    (``references.paper_energy_from_q``; measured agreement with the library 1e-15 relative)."""
    robot = ur5()
    return {name: paper_energy_from_q(robot, task, np.asarray(s.q), EnergyOptions())
            for name, (task, _, (_, _, s)) in nominal.items()}


@pytest.mark.parametrize("name", ["paper-tc1", "paper-tc2"])
def test_manipulability_index_matches_paper(nominal, name):
    task, m, _ = nominal[name]
    # The paper prints 3 significant digits; we accept one unit of the last digit
    # (tc1 gives 0.047655, whose rounding 0.0477 is one unit above the printed 0.0476).
    assert abs(float(m.manipulability_index) - PAPER[name]) <= 1.0e-4
    assert bool(m.valid) and bool(m.finite)


def test_manipulability_index_values(nominal):
    """Regression values (trapezoid on the 1 ms grid) with 1e-6 relative tolerance."""
    np.testing.assert_allclose(float(nominal["paper-tc1"][1].manipulability_index), 0.0476545901, rtol=1e-6)
    np.testing.assert_allclose(float(nominal["paper-tc2"][1].manipulability_index), 0.0654058086, rtol=1e-6)


@pytest.mark.parametrize("name", ["paper-tc1", "paper-tc2"])
def test_baseline_energy_in_literal_tables_range(nominal, reference_energy, name):
    _, m, _ = nominal[name]
    # the library's baseline is the independent reference's, which with Tables 1-4 read
    # literally lies in 80-90 J (82.22 J and 89.99 J)
    e = reference_energy[name]
    assert 80.0 <= e <= 90.0
    assert float(m.energy) == pytest.approx(e, rel=1e-10)


def test_tc1_start_configuration_and_still_joint6(nominal):
    task, m, (t, branch, s) = nominal["paper-tc1"]
    np.testing.assert_allclose(np.asarray(m.q0), task.ik_reference, atol=1e-3)
    assert t.shape == (751,) and float(t[-1]) == pytest.approx(0.75)
    # Figure 2: joint 6 does not move along test-case 1.
    assert float(jnp.max(jnp.abs(s.qd[:, 5]))) < 1e-12
    # The approach axis z6 points along +Y of the base all along the path.
    robot = ur5()
    R, p = jax.vmap(lambda q: fk(robot, q))(s.q)
    np.testing.assert_allclose(np.asarray(R[:, :, 2]), np.tile([0.0, 1.0, 0.0], (751, 1)), atol=1e-12)
    np.testing.assert_allclose(np.asarray(p[0]), task.start, atol=1e-12)
    np.testing.assert_allclose(np.asarray(p[-1]), task.end, atol=1e-12)


def test_tc2_start_configuration(nominal):
    task, m, _ = nominal["paper-tc2"]
    np.testing.assert_allclose(np.asarray(m.q0), task.ik_reference, atol=1e-3)


def test_exact_derivatives_against_finite_differences(nominal):
    """qd, qdd from forward-mode AD equal central differences of q on the grid."""
    task, _, (t, _, s) = nominal["paper-tc1"]
    h = task.step
    q, qd, qdd = (np.asarray(x) for x in (s.q, s.qd, s.qdd))
    # Away from the ramp switches (where qdd jumps) central differences are O(h^2) accurate.
    k = np.arange(1, len(t) - 1)
    smooth = np.all(np.abs(np.asarray(t)[k][:, None] - np.array([0.15, 0.6])) > 2.5 * h, axis=1)
    fd_qd = (q[2:] - q[:-2]) / (2 * h)
    np.testing.assert_allclose(qd[1:-1][smooth], fd_qd[smooth], atol=2e-5 * np.abs(qd).max())
    fd_qdd = (q[2:] - 2 * q[1:-1] + q[:-2]) / h**2
    np.testing.assert_allclose(qdd[1:-1][smooth], fd_qdd[smooth], atol=1e-3 * np.abs(qdd).max())


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_vmap_over_trajectories_equals_loop(dtype, reference_energy):
    """A batch of candidate profiles gives the same numbers as one-by-one evaluation."""
    robot = ur5().astype(dtype)  # the pipeline computes in the robot's dtype
    task = paper_tc1()
    base = np.array(nominal_params(task, "linear"))
    params = (base + np.array([[0, 0, 0, 0], [0.1, -0.1, 0.05, 0.2], [-0.2, 0.3, -0.1, 0.0]])).astype(dtype)
    batch = evaluate_batch(robot, jnp.asarray(params), task, "linear")
    loop = [evaluate_params(robot, jnp.asarray(p), task, "linear") for p in params]
    assert batch.energy.dtype == dtype
    tol = 1e-5 if dtype == np.float32 else 1e-11
    for k, m in enumerate(loop):
        np.testing.assert_allclose(float(batch.energy[k]), float(m.energy), rtol=tol)
        np.testing.assert_allclose(float(batch.manipulability_index[k]), float(m.manipulability_index), rtol=tol)
    # float32 stays within 1e-6 of the independent float64 reference (2e-7 measured; the exact
    # sign's dead band keeps rounding noise on the still joint 6 from switching its friction
    # on); float64 equals it.
    np.testing.assert_allclose(float(loop[0].energy), reference_energy["paper-tc1"],
                               rtol=1e-6 if dtype == np.float32 else 1e-9)


def test_time_series_q_is_continuous_when_a_joint_leaves_pi_of_the_reference():
    """Test case 1 with the IK reference of joint 1 moved to pi from the middle of its travel:
    each sample's IK angle lies within pi of the reference, so without unwrapping along time
    q1 would step by 2 pi mid-path. The series equals the original task's (same branch)."""
    import math

    from jaxenergy import api
    from jaxenergy.task import Task

    task = paper_tc1()
    empty = jnp.zeros((0,))
    _, b0, s0 = api.time_series(ur5(), empty, task, "none")
    q0 = np.asarray(s0.q)
    mid = 0.5 * (q0[:, 0].min() + q0[:, 0].max())
    ref = list(task.ik_reference)
    ref[0] = mid + math.pi - 1e-3
    shifted = Task.from_dict(dict(task.to_dict(), ik_reference=ref, name="tc1-shifted-reference"))
    _, b1, s1 = api.time_series(ur5(), empty, shifted, "none")
    q1 = np.asarray(s1.q)
    assert np.all(np.asarray(b1) == np.asarray(b0))
    assert q0[:, 0].max() - q0[:, 0].min() > 1.5  # joint 1 travels far enough to cross the wrap
    assert np.abs(np.diff(q1, axis=0)).max() < 0.01
    np.testing.assert_allclose(q1, q0, atol=1e-12)
    np.testing.assert_allclose(np.asarray(s1.qd), np.asarray(s0.qd), atol=1e-12)
