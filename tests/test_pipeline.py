"""The one pipeline with tasks as data: one compile per task shape, batches of tasks under
``vmap``, derivatives with respect to the task's scalars, and the built-in task files."""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxenergy import api
from jaxenergy.electrical import EnergyOptions
from jaxenergy.metrics import candidate_energy, evaluate
from jaxenergy.pipeline import sample, series
from jaxenergy.profiles import orientation
from jaxenergy.robot import ur5
from jaxenergy.task import Task, stack_tasks
from jaxenergy.taskfile import load_builtin, paper_tc1, paper_tc2

ROBOT = ur5()
TC1 = paper_tc1()


def _variant(task, duration, ramp, start=None):
    """The task with another duration and ramp and the same sample count (same shape)."""
    return task.replace(duration=duration, ramp=ramp, start=start or task.start)


def test_builtin_tasks_are_the_paper_values():
    """The TOML files are the only definition of the paper's tasks (Section 4; docs/model.md)."""
    b = math.pi / 9
    t1, t2 = paper_tc1(), paper_tc2()
    assert t1 == load_builtin("paper-tc1") and t2 == load_builtin("paper-tc2")
    assert (t1.start, t1.end, t1.duration, t1.ramp, t1.samples) == ((-0.5, 0.5, 0.3), (0.5, 0.5, 0.3), 0.75, 0.15, 751)
    assert (t2.start, t2.end, t2.duration, t2.ramp, t2.samples) == ((0.5, 0.3, -0.4), (0.5, 0.3, 0.6), 1.25, 0.312, 1251)
    np.testing.assert_allclose(t1.nominal, (0.0, 0.0, 1.5 * math.pi), rtol=1e-15)
    np.testing.assert_allclose(t2.nominal, (0.0, 0.5 * math.pi, 1.5 * math.pi), rtol=1e-15)
    for t in (t1, t2):
        assert t.free == ("pitch", "yaw")
        np.testing.assert_allclose(np.subtract(t.upper, t.nominal), (0.0, b, b), atol=1e-15)
        np.testing.assert_allclose(np.subtract(t.nominal, t.lower), (0.0, b, b), atol=1e-15)


def test_task_is_a_pytree_with_static_shape():
    leaves, treedef = jax.tree_util.tree_flatten(TC1)
    assert len(leaves) == 3 + 3 + 1 + 1 + 3 + 3 + 3 + 1 + 6
    rebuilt = jax.tree_util.tree_unflatten(treedef, leaves)
    assert dataclasses.replace(rebuilt, name=TC1.name) == TC1
    other = _variant(TC1, 0.9, 0.2)
    assert jax.tree_util.tree_structure(other) == treedef          # same shape: same compiled kernel
    assert jax.tree_util.tree_structure(paper_tc2()) != treedef    # 1251 samples: another shape


def test_one_compile_serves_tasks_of_one_shape():
    """A new task value of the same shape reuses the compiled kernel; the figures are its own."""
    before = api.evaluate_params.jitted._cache_size()
    e1 = float(api.evaluate_profile(TC1, "none").energy)
    mid = api.evaluate_params.jitted._cache_size()
    slow = _variant(TC1, 1.0, 0.2)
    e2 = float(api.evaluate_profile(slow, "none").energy)
    assert api.evaluate_params.jitted._cache_size() == mid <= before + 1
    api.evaluate_params(ROBOT, jnp.zeros(0), slow, "none", EnergyOptions())  # the default, passed
    assert api.evaluate_params.jitted._cache_size() == mid
    assert e2 < e1  # the same path in more time draws less energy (speeds and torques fall)


def test_vmap_over_stacked_tasks_equals_one_by_one():
    tasks = [TC1, _variant(TC1, 0.9, 0.2), _variant(TC1, 0.75, 0.15, start=(-0.4, 0.5, 0.3))]
    batch = stack_tasks(tasks)
    assert batch.start[0].shape == (3,) and batch.name == "batch"

    @jax.jit
    def energies(b):
        return jax.vmap(lambda t: evaluate(ROBOT, t, orientation(t, "none", jnp.zeros(0))).energy)(b)

    got = np.asarray(energies(batch))
    want = [float(api.evaluate_profile(t, "none").energy) for t in tasks]
    np.testing.assert_allclose(got, want, rtol=1e-12)
    with pytest.raises(ValueError, match="different shapes"):
        stack_tasks([TC1, paper_tc2()])


@pytest.mark.slow  # dE/dT, dE/d(ramp) by jacfwd and grad: test_gradients.test_task_scalar_derivatives (slow too)
def test_derivative_with_respect_to_the_duration_matches_central_difference():
    """Forward mode reaches the task's scalars: dE/dT of the smoothed energy (same grid size).

    The sampled energy jumps where a grid point crosses a switch instant of the speed law
    (qdd jumps there), so T is chosen with no grid point near ramp or T - ramp (at T = 0.75 s
    both fall on grid points): samples 149.3 and 600.7 of 750 steps.
    """
    smooth = EnergyOptions().smooth(temperature=0.5, sign_eps=0.05)
    params = jnp.asarray([0.05, -0.05, 1.5 * math.pi + 0.1, 1.5 * math.pi - 0.1])

    @jax.jit
    def energy_and_slope(T):
        def e(T):
            task = TC1.replace(duration=T)
            return candidate_energy(ROBOT, task, orientation(task, "poly5", params), smooth)
        return jax.jvp(e, (T,), (jnp.ones_like(T),))

    T, h = 0.7537, 1e-5
    e0, slope = energy_and_slope(jnp.asarray(T))
    ep, _ = energy_and_slope(jnp.asarray(T + h))
    em, _ = energy_and_slope(jnp.asarray(T - h))
    fd = (float(ep) - float(em)) / (2 * h)
    assert float(slope) < 0  # slower motion, less energy
    assert float(slope) == pytest.approx(fd, rel=1e-5)  # central difference error O(h^2)


@pytest.mark.slow  # ~10 s; the default-suite budget
def test_sample_stacked_is_the_array_view():
    rpy = orientation(TC1, "none", jnp.zeros(0))
    t, branch, s = jax.jit(lambda: series(ROBOT, TC1, rpy))()
    one = jax.jit(lambda ti: sample(ROBOT, TC1, rpy, branch, ti).stacked())(t[100])
    for name in ("qd", "qdd", "tau_link", "tau_m", "current", "voltage", "power"):
        np.testing.assert_allclose(np.asarray(getattr(one, name)), np.asarray(getattr(s, name))[100], rtol=1e-14,
                                   atol=1e-14, err_msg=name)
    assert s.q.shape == (TC1.samples, 6) and s.rpy.shape == (TC1.samples, 3) and s.drawn.shape == (TC1.samples,)


def test_task_dict_round_trip_keeps_the_sample_count():
    t = _variant(TC1, 0.9, 0.2)
    assert Task.from_dict(t.to_dict()) == t and t.samples == 751 and t.step == pytest.approx(0.9 / 750)
    # dataclasses.replace recomputes the grid from dt; with_samples fixes it
    assert dataclasses.replace(TC1, duration=0.9).samples == 901
    assert TC1.replace(duration=0.9, ramp=0.2).with_samples(751) == t.with_samples(751)
    assert dataclasses.replace(TC1, dt=0.002).samples == 376
