"""Reachability pre-flight: the arm's reach against sampled FK, first unreachable times
against an independent closed-form condition, the paper tasks pass, test-case 2 as printed fails."""

import dataclasses
import math
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxenergy.errors import JaxEnergyError, UnreachableError
from jaxenergy.kinematics import fk
from jaxenergy.path import trapezoidal_law
from jaxenergy.profiles import orientation
from jaxenergy.reach import arm_reach, box_orientations, check_reachable, shoulder_point
from jaxenergy.robot import ur5
from jaxenergy.taskfile import paper_tc1, paper_tc2
from jaxenergy.taskfile import load_builtin


@pytest.fixture(scope="module")
def robot():
    return ur5()


def test_arm_reach_matches_sampled_fk(robot, rng):
    tool, wrist = arm_reach(robot)
    a2, a3 = 0.425, 0.39225
    d4, d5, d6 = 0.10915, 0.09465, 0.0823  # Table 1
    assert wrist == pytest.approx(math.hypot(a2 + a3 + d5, d4), abs=1e-15)
    # random configurations, half of them with the elbow stretched (q3 ~ 0), where the reach is
    q = rng.uniform(-np.pi, np.pi, (100_000, 6))
    q[::2, 2] = rng.uniform(-0.02, 0.02, 50_000)
    R, p = jax.jit(jax.vmap(lambda x: fk(robot, x)))(jnp.asarray(q))
    S = shoulder_point(robot)
    dist = np.linalg.norm(np.asarray(p) - S, axis=1)
    o5 = np.asarray(p) - d6 * np.asarray(R)[:, :, 2]
    wdist = np.linalg.norm(o5 - S, axis=1)
    # never beyond the reach (rounding only), and the sampled maxima come within 1 mm
    assert dist.max() <= tool + 1e-12 and wdist.max() <= wrist + 1e-12
    assert dist.max() > tool - 1e-3 and wdist.max() > wrist - 1e-3
    assert 0.9499 < tool < 0.9500


def test_paper_tasks_reachable(robot):
    for task in (paper_tc1(), paper_tc2()):
        report = check_reachable(robot, task)
        assert report.samples == task.samples
        assert report.orientations == 1 + 9  # nominal + 3 x 3 box grid of pitch and yaw
        assert report.max_distance < report.reach


def test_box_orientations_grid():
    task = paper_tc1()
    rpys, labels = box_orientations(task)
    assert len(rpys) == 9 and labels[0] == "pitch lower, yaw lower" and labels[-1] == "pitch upper, yaw upper"
    assert rpys[4] == pytest.approx(list(task.nominal), abs=1e-15)  # the centre is the nominal here
    assert all(r[0] == 0.0 for r in rpys)  # roll fixed


def _one_line(exc):
    msg = str(exc.value)
    assert "\n" not in msg
    return msg


def test_paper_tc2_as_printed_unreachable(robot):
    task = load_builtin("paper-tc2-as-printed")
    with pytest.raises(UnreachableError) as exc:
        check_reachable(robot, task)
    msg = _one_line(exc)
    # first unreachable time and position, its distance from the shoulder, the reach
    dist = float(np.linalg.norm(np.array([0.5, 3.0, -0.4]) - shoulder_point(robot)))
    for part in ("paper-tc2-as-printed", "leaves the workspace", "at t = 0 s", "[0.5, 3, -0.4] m",
                 f"{dist:.4f} m from the shoulder", "reach of 0.9499 m", "(nominal)"):
        assert part in msg, (part, msg)
    # the same with a subsampled grid
    with pytest.raises(UnreachableError, match="at t = 0 s"):
        check_reachable(robot, task, n_check=5)


def test_first_unreachable_time_through_base_axis(robot):
    """A line through the base axis: unreachable exactly where the wrist centre enters the
    |d4| cylinder (independent closed form: approach axis +Y, o5 = p - d6 y_base)."""
    task = dataclasses.replace(paper_tc1(), start=(-0.5, 0.0, 0.3), end=(0.5, 0.0, 0.3), name="through-axis")
    with pytest.raises(UnreachableError) as exc:
        check_reachable(robot, task)
    msg = _one_line(exc)
    t = np.linspace(0.0, task.duration, task.samples)
    s = np.array([float(trapezoidal_law(x, task.duration, task.ramp)) for x in t])
    x = -0.5 + s * 1.0
    d4, d6 = 0.10915, 0.0823
    rxy = np.hypot(x, 0.0 - d6)  # z6 = +Y for yaw = 3 pi / 2 (rotation module docstring)
    first = int(np.argmax(rxy < d4 * (1 - 1e-9)))
    assert first > 0
    assert f"at t = {t[first]:.6g} s (sample {first} of {task.samples})" in msg, msg
    assert "inside the radius |d4| = 0.1091 m" in msg


def test_box_outside_reachable_set(robot):
    """Nominal path reachable, but a box corner held along the path is not."""
    task = dataclasses.replace(paper_tc1(), end=(0.5, 0.7, 0.3), name="far-end")
    with pytest.raises(UnreachableError) as exc:
        check_reachable(robot, task)
    msg = _one_line(exc)
    assert "orientation bounds outside the reachable set" in msg and "pitch lower" in msg, msg
    # the nominal path alone is fine
    check_reachable(robot, task, box=False)


def test_profile_orientation_checked(robot):
    task = paper_tc1()
    check_reachable(robot, task, rpy_fn=orientation(task, "linear", [0.0, 0.3, 4.5, 5.0]), box=False)
    far = dataclasses.replace(task, start=(-0.5, 2.0, 0.3), end=(0.5, 2.0, 0.3), name="far")
    with pytest.raises(UnreachableError, match=r"at t = 0 s .*\(profile\).*beyond the ur5's reach"):
        check_reachable(robot, far, rpy_fn=orientation(far, "constant", [0.1, 4.8]), box=False)


def test_bad_arguments(robot):
    with pytest.raises(JaxEnergyError, match="n_check = 1"):
        check_reachable(robot, paper_tc1(), n_check=1)
    bent = dataclasses.replace(robot, dh_a=np.array([0.0, -0.425, -0.39225, 0.01, 0.0, 0.0]))
    with pytest.raises(JaxEnergyError, match="dh_a"):
        check_reachable(bent, paper_tc1())


def test_preflight_from_the_program_cache_same_answers(robot, tmp_path, monkeypatch):
    """The pre-flight through the program cache: one entry, written once and then read back
    without tracing (a 'later process': the in-memory programs forgotten); the same report, and
    the same one-line failure, as the plain traced check."""
    from jaxenergy import programs
    from jaxenergy import reach

    traced = []
    kernel = reach._reach_constant

    def counting(*args):
        traced.append(1)
        return kernel(*args)

    monkeypatch.setattr(reach, "_reach_constant", counting)
    task = paper_tc1()
    far = dataclasses.replace(task, end=(0.5, 0.7, 0.3), name="far-end")

    def both():
        monkeypatch.setattr(programs, "_RUN", {})
        report = check_reachable(robot, task)
        with pytest.raises(UnreachableError) as exc:
            check_reachable(robot, far)
        return report, _one_line(exc)

    monkeypatch.setattr(programs, "_DIR", None)
    plain = both()
    assert len(traced) == 1  # one program for both tasks (the task is an argument)
    monkeypatch.setattr(programs, "_DIR", str(tmp_path))
    cold = both()
    # one program entry and its executable (compiled here: XLA's cache keeps no kept program)
    assert len(traced) == 2 and sorted(os.path.splitext(n)[1] for n in os.listdir(tmp_path)) == [".exe", ".prog"]
    warm = both()
    assert len(traced) == 2  # read back, not traced
    assert plain == cold == warm
    assert plain[0].orientations == 10 and "pitch lower" in plain[1]
