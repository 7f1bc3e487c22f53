"""Joint trajectories from tool-pose trajectories.

q(t) comes from the closed-form IK on one branch (chosen at t = 0 as the valid branch
nearest the task's reference configuration); qd and qdd are exact, by forward-mode
differentiation of the IK along time (second-order Taylor jets propagated through the
closed-form IK, :func:`joint_state_cs`; equal to ``jax.jvp`` twice to rounding), not by
finite differences.

An *orientation function* ``rpy_fn(t) -> (3,)`` gives the task angles ``[roll, pitch, yaw]``
[rad] at time t; :mod:`jaxenergy.profiles` builds them from profile parameters.
"""

from __future__ import annotations

from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxenergy import _algebra as A
from jaxenergy import ik as ik_mod
from jaxenergy.path import straight_line, trapezoidal_law
from jaxenergy.robot import Robot
from jaxenergy.rotation import rpy_to_matrix
from jaxenergy.task import Task

OrientationFn = Callable[[jax.Array], jax.Array]


class JointTrajectory(NamedTuple):
    """A sampled joint trajectory.

    Attributes:
      t: (N,) sample times [s].
      q, qd, qdd: (N, n) joint angles [rad], velocities [rad/s], accelerations [rad/s^2].
      valid: (N,) IK branch exists at that sample (pose reachable).
    """

    t: jax.Array
    q: jax.Array
    qd: jax.Array
    qdd: jax.Array
    valid: jax.Array


def nominal_orientation(task: Task) -> OrientationFn:
    """The constant nominal orientation of the task (no optimisation)."""
    return lambda t: jnp.asarray(task.nominal, dtype=jnp.result_type(t)) + 0.0 * t


def time_grid(task: Task, dtype=None):
    """(N,) sample times from 0 to the duration, both included."""
    return jnp.linspace(0.0, task.duration, task.samples, dtype=dtype)


def tool_pose(task: Task, rpy_fn: OrientationFn, t):
    """Tool orientation (3, 3) and position (3,) [m] at time t along the task's path."""
    p = straight_line(t, task.start, task.end, task.duration, task.ramp).astype(jnp.result_type(t))
    return rpy_to_matrix(rpy_fn(t)), p


def tool_pose_tuple(task: Task, rpy_fn: OrientationFn, t):
    """:func:`tool_pose` as tuples: rows of the orientation and the 3 position components.

    Same formulas as :func:`tool_pose` / :func:`jaxenergy.path.straight_line`, in the dtype
    of ``t`` (float64: identical values; float32: computed in float32, where
    ``straight_line`` computes in float64 and rounds, so within a float32 rounding unit).
    The orientation's cosines and sines come from :func:`jaxenergy._algebra.cis`.
    """
    dtype = jnp.result_type(t)
    s = trapezoidal_law(t, task.duration, task.ramp)
    start = np.asarray(task.start, dtype=np.float64)
    delta = (np.asarray(task.end, dtype=np.float64) - start).astype(dtype)
    start = start.astype(dtype)
    p = tuple((start[i] + s * delta[i]).astype(dtype) for i in range(3))
    return _rpy_matrix_cs(*[A.cis(a) for a in _angles(rpy_fn(t))]), p


def _angles(rpy):
    return rpy[0], rpy[1], rpy[2]


def _rpy_matrix_cs(roll, pitch, yaw):
    """:func:`jaxenergy.rotation.rpy_to_matrix_tuple` from ``(cos, sin)`` pairs (same formula)."""
    (cr, sr), (cp, sp), (cy, sy) = roll, pitch, yaw
    # Ry(p) Rz(r)
    ryz = ((cp * cr, -cp * sr, sp), (sr, cr, 0.0 * cr), (-sp * cr, sp * sr, cp))
    # Rx(y) @ ryz
    return (
        ryz[0],
        A.sub(A.scale(cy, ryz[1]), A.scale(sy, ryz[2])),
        A.add(A.scale(sy, ryz[1]), A.scale(cy, ryz[2])),
    )


def select_branch(robot: Robot, task: Task, rpy_fn: OrientationFn, t0=None):
    """Sign triple (3,) of the valid IK branch nearest ``task.ik_reference`` at t0 (default 0)."""
    t0 = jnp.zeros(()) if t0 is None else t0
    R, p = tool_pose(task, rpy_fn, t0)
    sol = ik_mod.ik(robot, R, p)
    q_ref = jnp.asarray(task.ik_reference, dtype=sol.q.dtype)
    index = ik_mod.nearest_branch(sol.q, sol.valid, q_ref)
    return jnp.asarray(ik_mod.BRANCHES, dtype=sol.q.dtype)[index]


def tool_pose_jet(task: Task, rpy_fn: OrientationFn, t):
    """:func:`tool_pose_tuple` as second-order Taylor jets along time (``A.J2`` entries).

    The angles' and the speed law's derivatives come from nested ``jax.jvp`` of those cheap
    scalar functions; the orientation's cosines and sines from :func:`A.cis`, their
    derivatives by the chain rule. Values equal :func:`tool_pose_tuple`'s.
    """
    dtype = jnp.result_type(t)
    rpy, drpy, ddrpy = A.jet_of(lambda s: _angles(rpy_fn(s)), t)
    cs = [A.jet_cos_sin(*A.cis(rpy[i]), A.J2(rpy[i], drpy[i], ddrpy[i])) for i in range(3)]
    s = A.J2(*A.jet_of(lambda u: trapezoidal_law(u, task.duration, task.ramp), t))
    start = np.asarray(task.start, dtype=np.float64)
    delta = (np.asarray(task.end, dtype=np.float64) - start).astype(dtype)
    start = start.astype(dtype)
    # same operation order as tool_pose_tuple: start + s * delta
    p = tuple(A.J2(start[i] + s.v * delta[i], s.d * delta[i], s.dd * delta[i]) for i in range(3))
    return _rpy_matrix_cs(*cs), p


def joint_state_cs(robot: Robot, task: Task, rpy_fn: OrientationFn, branch, t):
    """:func:`joint_state` as tuples, plus ``(cos, sin)`` of every DH joint angle.

    Returns:
      q, qd, qdd: 6-tuples of scalars; cs: 6-tuple of ``(cos, sin)`` of ``dh_theta_i + q_i``
      (from the IK itself, no trigonometric call); valid: () bool.

    qd and qdd are exact: the tool pose's second-order Taylor jet (:func:`tool_pose_jet`)
    propagated through the closed-form IK (``ik._ik_full`` on ``A.J2`` jets), i.e. forward-mode
    differentiation written out to second order. Equal to the nested-``jvp`` derivatives
    (:func:`_joint_state_cs_jvp`) to rounding, with fewer divisions and square roots, a
    smaller program to compile and a cheaper one to differentiate (docs/performance.md).
    A caller that uses ``cs, qd, qdd`` but not ``q`` never evaluates an ``atan2``.
    """
    dtype = jnp.result_type(t)
    signs = jnp.asarray(branch).astype(dtype)
    R, p = tool_pose_jet(task, rpy_fn, t)
    thetas, cs, valid = ik_mod._ik_full(robot, R, p, signs[0], signs[1], signs[2])
    q = ik_mod._assemble_tuple(robot, tuple(th.v for th in thetas))
    q = tuple(ik_mod.unwrap_near(qi, jnp.asarray(task.ik_reference[i], dtype)) for i, qi in enumerate(q))
    # wrapping and unwrapping add constants 2 pi k: q' = theta', q'' = theta''
    return q, tuple(th.d for th in thetas), tuple(th.dd for th in thetas), cs, valid


def _joint_state_cs_jvp(robot: Robot, task: Task, rpy_fn: OrientationFn, branch, t):
    """:func:`joint_state_cs` by nested ``jax.jvp`` of the IK along time (the reference).

    The first formulation of the trajectory's derivatives, kept to test the Taylor form
    against (tests/test_fast_paths.py).
    """
    dtype = jnp.result_type(t)
    signs = jnp.asarray(branch).astype(dtype)
    s1, s5, s3 = signs[0], signs[1], signs[2]
    q_ref = task.ik_reference

    def q_of_t(s):
        R, p = tool_pose_tuple(task, rpy_fn, s)
        thetas, cs, valid = ik_mod._ik_full(robot, R, p, s1, s5, s3)
        q = ik_mod._assemble_tuple(robot, thetas)
        q = tuple(ik_mod.unwrap_near(qi, jnp.asarray(q_ref[i], dtype)) for i, qi in enumerate(q))
        return q, (cs, valid)

    def q_and_qd(s):
        q, qd, aux = jax.jvp(q_of_t, (s,), (jnp.ones_like(s),), has_aux=True)
        return (q, qd), aux

    (q, qd), (_, qdd), (cs, valid) = jax.jvp(q_and_qd, (t,), (jnp.ones_like(t),), has_aux=True)
    return q, qd, qdd, cs, valid


def joint_state_tuple(robot: Robot, task: Task, rpy_fn: OrientationFn, branch, t):
    """:func:`joint_state` returning 6-tuples of scalars ``(q, qd, qdd)`` and ``valid``."""
    q, qd, qdd, _, valid = joint_state_cs(robot, task, rpy_fn, branch, t)
    return q, qd, qdd, valid


def joint_state(robot: Robot, task: Task, rpy_fn: OrientationFn, branch, t):
    """Joint angles, velocities and accelerations at time t on one IK branch.

    Args:
      branch: (3,) IK sign triple (from :func:`select_branch`).
      t: () time [s].

    Returns:
      q, qd, qdd: (n,) each, q kept within pi of ``task.ik_reference``; valid: () bool.
    """
    q, qd, qdd, valid = joint_state_tuple(robot, task, rpy_fn, branch, t)
    return jnp.stack(q), jnp.stack(qd), jnp.stack(qdd), valid


def joint_trajectory(robot: Robot, task: Task, rpy_fn: OrientationFn, branch=None, dtype=None) -> JointTrajectory:
    """The sampled joint trajectory of a task on the time grid (one candidate)."""
    t = time_grid(task, dtype)
    if branch is None:
        branch = select_branch(robot, task, rpy_fn, t[0])
    q, qd, qdd, valid = jax.vmap(lambda s: joint_state(robot, task, rpy_fn, branch, s))(t)
    return JointTrajectory(t, q, qd, qdd, valid)
