"""Pre-flight reachability of a task: fail in Python, before any optimisation, with one line.

Reachable means: at every sample of the task's grid the tool pose (nominal orientation, or
``rpy_fn``) and each of the ``3^k`` constant orientations at the lower bound, midpoint and upper
bound of each free angle has a solution of the robot's IK (any closed-form branch; for an
iterative IK, convergence from its start configuration). A failure names the time, the position,
its distance from the shoulder and the arm's reach (:func:`arm_reach`, the UR geometry's closed
form). The box is a sample, not a proof. Definitions and the reach formulas: docs/model.md,
"Task files and input validation".

The check is compiled here (an entry-point module): one vmapped program per task shape, kept
in the program cache (:func:`jaxenergy.programs.run`) where it is on.
"""

from __future__ import annotations

import functools
import itertools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxenergy import ik as ik_mod
from jaxenergy import programs
from jaxenergy.errors import IKConvergenceError, JaxEnergyError, UnreachableError
from jaxenergy.path import arc_length_at, nominal_frame, path_length, path_position, straight_line
from jaxenergy.robot import Robot
from jaxenergy.rotation import rpy_to_matrix
from jaxenergy.task import ANGLES, Task
from jaxenergy.trajectory import ik_strategy, joint_state, select_branch


class ReachReport(NamedTuple):
    """Summary of a passed reachability check.

    Attributes:
      samples: time samples checked.
      orientations: constant orientations checked along the path (nominal + box grid).
      reach: tool-point reach from the shoulder [m]; wrist_reach: wrist-centre reach [m].
      max_distance: largest distance of the path from the shoulder [m].
    """

    samples: int
    orientations: int
    reach: float
    wrist_reach: float
    max_distance: float


def shoulder_point(robot: Robot) -> np.ndarray:
    """(3,) origin of DH frame 1 (on the shoulder-lift axis) in the base frame [m]."""
    return np.array([0.0, 0.0, float(np.asarray(robot.dh_d)[0])])


def arm_reach(robot: Robot) -> tuple:
    """(tool-point reach, wrist-centre reach) from :func:`shoulder_point` [m], UR geometry."""
    a = np.abs(np.asarray(robot.dh_a, dtype=float))
    d = np.abs(np.asarray(robot.dh_d, dtype=float))
    L = a[1] + a[2]
    wrist = math.hypot(L + d[4], d[3])
    phi = np.linspace(0.0, math.pi, 20001)
    tool = np.sqrt((L + np.sqrt(d[4] ** 2 + (d[5] * np.sin(phi)) ** 2)) ** 2 + (d[3] + d[5] * np.cos(phi)) ** 2)
    offset = float(np.linalg.norm(np.asarray(robot.tool_offset, dtype=float)))
    return float(tool.max()) + offset, wrist


def box_orientations(task: Task) -> tuple:
    """The ``3^k`` box orientations checked (list of (3,) rpy) and their labels."""
    options = []
    for i in task.free_index:
        lo, up = task.lower[i], task.upper[i]
        options.append(((lo, "lower"), (0.5 * (lo + up), "mid"), (up, "upper")))
    rpys, labels = [], []
    for combo in itertools.product(*options):
        rpy = list(task.nominal)
        parts = []
        for i, (v, tag) in zip(task.free_index, combo):
            rpy[i] = v
            parts.append(f"{ANGLES[i]} {tag}")
        rpys.append(rpy)
        labels.append(", ".join(parts))
    return rpys, labels


def _positions(task: Task, t):
    if task.kind != "line" or task.law != "trapezoid":
        return jax.vmap(lambda s: path_position(task, s))(t).astype(t.dtype)
    return jax.vmap(lambda s: straight_line(s, task.start, task.end, task.duration, task.ramp))(t).astype(t.dtype)


def _frames(task: Task, t):
    """(N, 3, 3) turn from a constant orientation to the one about the slerped nominal."""
    return jax.vmap(lambda s: nominal_frame(task, s))(t)


def _any_branch(robot, R, p):
    return ik_mod.ik(robot, R, p).valid.any()


def _reach_constant(robot: Robot, task: Task, t, rpys):
    """(M, N) bool: some IK branch reaches the path position at t[j] with orientation rpys[i];
    and the (N, 3) path positions."""
    p = _positions(task, t)
    R = jax.vmap(rpy_to_matrix)(rpys.astype(t.dtype))
    if task.nominal_points:
        F = _frames(task, t)
        ok = jax.vmap(lambda Ri: jax.vmap(lambda Fj, pj: _any_branch(robot, Fj @ Ri, pj))(F, p))(R)
    else:
        ok = jax.vmap(lambda Ri: jax.vmap(lambda pj: _any_branch(robot, Ri, pj))(p))(R)
    return ok, p


@functools.partial(jax.jit, static_argnames=("task", "rpy_fn"))
def _reach_profile(robot: Robot, task: Task, rpy_fn, t):
    """(N,) bool and (N, 3) rpy along the path with a time-varying orientation."""
    p = _positions(task, t)
    rpy = jax.vmap(rpy_fn)(t)
    if task.nominal_points:
        F = _frames(task, t)
        ok = jax.vmap(lambda a, f, b: _any_branch(robot, f @ rpy_to_matrix(a), b))(rpy, F, p)
    else:
        ok = jax.vmap(lambda a, b: _any_branch(robot, rpy_to_matrix(a), b))(rpy, p)
    return ok, rpy


def _fmt_vec(v, digits=4) -> str:
    return "[" + ", ".join(f"{float(x):.{digits}g}" for x in v) + "]"


def _diagnose(robot: Robot, rpy, p, reach, wrist_reach) -> str:
    """Why a pose is unreachable, in words with distances."""
    S = shoulder_point(robot)
    R = np.asarray(rpy_to_matrix(jnp.asarray(np.asarray(rpy, dtype=float))))
    p = np.asarray(p, dtype=float)
    d = np.asarray(robot.dh_d, dtype=float)
    a = np.abs(np.asarray(robot.dh_a, dtype=float))
    if robot.tool_rotation is not None:  # the flange's orientation from the TCP's
        R = R @ np.asarray(robot.tool_rotation, dtype=float).T
    o6 = p - R @ np.asarray(robot.tool_offset, dtype=float)
    o5 = o6 - d[5] * R[:, 2]
    dist, wdist = float(np.linalg.norm(p - S)), float(np.linalg.norm(o5 - S))
    head = f"tool position {_fmt_vec(p)} m is {dist:.4f} m from the shoulder {_fmt_vec(S)} m"
    if dist > reach or wdist > wrist_reach * (1 + 1e-9):
        return (f"{head}, beyond the {robot.name}'s reach of {reach:.4f} m (the wrist centre is {wdist:.4f} m "
                f"from the shoulder, reach {wrist_reach:.4f} m)")
    rxy = math.hypot(o5[0], o5[1])
    if rxy < abs(d[3]):
        return (f"{head} (reach {reach:.4f} m), but for this orientation the wrist centre is {rxy:.4f} m "
                f"from the base axis, inside the radius |d4| = {abs(d[3]):.4f} m no shoulder angle reaches")
    return (f"{head} (reach {reach:.4f} m; wrist centre {wdist:.4f} m, reach {wrist_reach:.4f} m), but for "
            f"this orientation the elbow cannot place the wrist (upper arm {a[1]:.4f} m, forearm {a[2]:.4f} m)")


def _grid(task: Task, n_check, dtype):
    N = task.samples
    if n_check is None or n_check >= N:
        idx = np.arange(N)
    else:
        if not isinstance(n_check, int) or isinstance(n_check, bool) or n_check < 2:
            raise JaxEnergyError(f"n_check = {n_check!r}: expected an integer >= 2 (or None for every sample)")
        idx = np.unique(np.round(np.linspace(0, N - 1, n_check)).astype(int))
    t = np.linspace(0.0, task.duration, N)[idx]
    return idx, jax.device_put(np.asarray(t, dtype=dtype))  # as jnp.asarray, no compile


def check_reachable(robot: Robot, task: Task, rpy_fn=None, n_check: int | None = None,
                    box: bool = True) -> ReachReport:
    """Raise :class:`UnreachableError` unless the task is reachable (module docstring).

    Args:
      robot: UR-geometry arm.
      task: a validated task.
      rpy_fn: orientation ``t -> (3,)`` of the path check (default: nominal).
      n_check: check this many samples, evenly spread with both ends (default: every sample).
      box: also check the ``3^k`` constant orientations of the bound box.

    Returns:
      ReachReport of the passed check.

    Raises:
      UnreachableError: one line naming the first unreachable time, the position, its
        distance from the shoulder and the arm's reach.
    """
    if not ik_strategy(robot).closed_form:
        return check_reachable_numeric(robot, task, rpy_fn, n_check, box)
    ik_mod.validate_ur_geometry(robot)  # RobotError (a JaxEnergyError) naming the DH entry
    dtype = jnp.result_type(float)
    idx, t = _grid(task, n_check, dtype)
    reach, wrist_reach = arm_reach(robot)
    rpys = [list(task.nominal)]
    labels = ["nominal"]
    if box and task.free:
        more, more_labels = box_orientations(task)
        rpys += more
        labels += more_labels
    ok, p = programs.run("reach.constant", _reach_constant,
                         (robot, task, t, jax.device_put(np.asarray(rpys, dtype=dtype))))
    ok, p, t_np = np.asarray(ok), np.asarray(p), np.asarray(t)

    def fail(kind: str, rpy, j: int, what: str):
        where = ""
        if task.kind != "line":
            sigma = float(arc_length_at(task, jnp.asarray(t_np[j], dtype)))
            where = f", arc length {sigma:.4g} m of {float(path_length(task, dtype)):.4g} m"
        raise UnreachableError(
            f"task {task.name!r} {kind}: at t = {t_np[j]:.6g} s{where} (sample {int(idx[j])} of {task.samples}) no IK "
            f"branch reaches the pose with [roll, pitch, yaw] = {_fmt_vec(rpy)} rad ({what}): "
            f"{_diagnose(robot, rpy, p[j], reach, wrist_reach)}")

    if rpy_fn is None:
        if not ok[0].all():
            fail("leaves the workspace", rpys[0], int(np.argmin(ok[0])), "nominal")
    else:
        ok_path, rpy_path = _reach_profile(robot, task, rpy_fn, t)
        ok_path = np.asarray(ok_path)
        if not ok_path.all():
            j = int(np.argmin(ok_path))
            fail("leaves the workspace", np.asarray(rpy_path)[j], j, "profile")
    for m in range(1 if rpy_fn is None or not box else 0, len(rpys)):
        if not ok[m].all():
            if m == 0:
                fail("leaves the workspace", rpys[0], int(np.argmin(ok[0])), "nominal")
            fail("has orientation bounds outside the reachable set", rpys[m], int(np.argmin(ok[m])),
                 f"{labels[m]} held along the path; narrow the bounds or move the path")
    S = shoulder_point(robot)
    return ReachReport(samples=len(idx), orientations=len(rpys), reach=reach, wrist_reach=wrist_reach,
                       max_distance=float(np.linalg.norm(p - S, axis=1).max()))


def _numeric_valid(robot: Robot, task: Task, rpys, t):
    """(orientations, samples) convergence flags of the numerical IK, constant orientations
    ``rpys``; and the (N, 3) path positions."""
    def one(rpy):
        fn = lambda s: rpy  # noqa: E731  constant orientation
        q0 = select_branch(robot, task, fn, t[0])
        return jax.vmap(lambda ti: joint_state(robot, task, fn, q0, ti).valid)(t)

    return jax.vmap(one)(rpys), _positions(task, t)


def check_reachable_numeric(robot: Robot, task: Task, rpy_fn=None, n_check: int | None = None,
                            box: bool = True) -> ReachReport:
    """:func:`check_reachable` for an iterative IK (the numerical one): it must converge.

    Checks ``n_check`` samples (default: at most 101, evenly spread with both ends) of the
    nominal orientation (or ``rpy_fn``) and, with ``box``, of each of the ``3^k`` box
    orientations held along the path, each followed from its own start configuration.

    Raises:
      IKConvergenceError: naming the first time, the position and the orientation where it
        did not converge.
    """
    if robot.n_joints != 6:
        raise JaxEnergyError(f"robot {robot.name!r}: the numerical IK needs 6 joints, got {robot.n_joints}")
    dtype = jnp.result_type(float)
    idx, t = _grid(task, min(task.samples, 101) if n_check is None else n_check, dtype)
    rpys, labels = [list(task.nominal)], ["nominal"]
    if box and task.free:
        more, more_labels = box_orientations(task)
        rpys, labels = rpys + more, labels + more_labels
    ok, p = programs.run("reach.numeric", _numeric_valid,
                         (robot, task, jax.device_put(np.asarray(rpys, dtype=dtype)), t))
    ok, p, t_np = np.asarray(ok), np.asarray(p), np.asarray(t)
    checks = [(m, ok[m], rpys[m], labels[m]) for m in range(len(rpys))]
    if rpy_fn is not None:
        q0 = select_branch(robot, task, rpy_fn, t[0])
        ok_path = np.asarray(jax.jit(jax.vmap(lambda ti: joint_state(robot, task, rpy_fn, q0, ti).valid))(t))
        checks.insert(0, (-1, ok_path, np.asarray(rpy_fn(t[0])), "profile"))
    for m, flags, rpy, label in checks:
        if not flags.all():
            j = int(np.argmin(flags))
            raise IKConvergenceError(
                f"task {task.name!r}: the numerical IK of robot {robot.name!r} did not converge at t = "
                f"{t_np[j]:.6g} s (sample {int(idx[j])} of {task.samples}), tool point {_fmt_vec(p[j])} m, "
                f"[roll, pitch, yaw] = {_fmt_vec(rpy)} rad ({label}): the pose is out of reach, or the path "
                "from the start configuration meets a singularity; move the path or the IK reference")
    reach = float(np.sum(np.abs(np.asarray(robot.dh_a))) + np.sum(np.abs(np.asarray(robot.dh_d))[1:]))
    return ReachReport(samples=len(idx), orientations=len(rpys), reach=reach, wrist_reach=reach,
                       max_distance=float(np.linalg.norm(p - shoulder_point(robot), axis=1).max()))


__all__ = ["check_reachable", "check_reachable_numeric", "arm_reach", "shoulder_point", "box_orientations", "ReachReport"]
