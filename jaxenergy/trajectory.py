"""Joint motion from the task: orientation profile -> tool pose -> IK -> q, qd, qdd; the IK seam.

The first stages of the per-sample pipeline (:mod:`jaxenergy.pipeline`). :func:`tool_pose_jet`
gives the tool pose as a second-order Taylor jet in t; the robot's IK, chosen once by its name
(:data:`IK_STRATEGIES`, :func:`ik_strategy`: the only reader of ``robot.ik``), turns it into
q, qd, qdd: the UR closed form on one branch, the jets propagated through
:func:`jaxenergy.ik.ik_solve_branch` (equal to ``jax.jvp`` twice to rounding, with a smaller
program; docs/performance.md), or the numerical IK from its start configuration
(:mod:`jaxenergy.ik_numeric`). :func:`select_branch` gives the IK start at t = 0 (nearest the
task's reference configuration), :func:`joint_state` the motion at time t from it.

An *orientation function* ``rpy_fn(t) -> (3,)`` gives the task angles ``[roll, pitch, yaw]``
[rad] at time t (:mod:`jaxenergy.profiles`). The task is data (a pytree): its path and IK
reference may be traced.
"""

from __future__ import annotations

from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp

from jaxenergy import _algebra as A
from jaxenergy import ik as ik_mod
from jaxenergy import ik_numeric
from jaxenergy.kinematics import det_jacobian_ur_cs
from jaxenergy.path import nominal_rotation_jet, position_jet, speed_law, trapezoidal_law
from jaxenergy.robot import Robot
from jaxenergy.rotation import rpy_matrix_cs, rpy_to_matrix
from jaxenergy.task import Task

OrientationFn = Callable[[jax.Array], jax.Array]
ProgressFn = Callable[[jax.Array], jax.Array]
"""A *progress function* ``law_fn(t) -> s``: the normalised arc length s in [0, 1] along the
task's path at time t [s] (the speed law; :mod:`jaxenergy.timelaw`). Every function of this
module takes ``law_fn=None``: the task's own law (the trapezoid, the paper's setting, or the
double-S, :func:`jaxenergy.path.speed_law`)."""


class JointState(NamedTuple):
    """Joint motion at one instant on one IK branch (n-tuples of scalars).

    Attributes:
      q: joint angles [rad], each within pi of ``task.ik_reference``.
      qd, qdd: joint velocities [rad/s] and accelerations [rad/s^2] (exact).
      cs: ``(cos, sin)`` of every DH angle ``dh_theta_i + q_i`` (from the IK itself, no
        trigonometric call: what RNEA and the manipulability consume).
      valid: () bool, the pose has a solution on the branch.
    """

    q: tuple
    qd: tuple
    qdd: tuple
    cs: tuple
    valid: jax.Array


def _angles(rpy):
    return rpy[0], rpy[1], rpy[2]


def _task_vec(x, dtype):
    return tuple(jnp.asarray(v, dtype) for v in x)


def tool_pose_jet(task: Task, rpy_fn: OrientationFn, t, law_fn: ProgressFn | None = None):
    """Tool orientation (row tuples) and position (3-tuple) as second-order Taylor jets in t.

    Every entry is an ``A.J2`` (value, d/dt, d2/dt2). The angles' and the speed law's
    derivatives come from nested ``jax.jvp`` of those cheap scalar functions; the
    orientation's cosines and sines from :func:`A.cis`, their derivatives by the chain rule.
    Computed in the dtype of ``t``. ``law_fn``: the progress function s(t) along the path
    (None: the task's own speed law, :func:`jaxenergy.path.speed_law`). The position is the
    task's path at that progress (:func:`jaxenergy.path.position_jet`); with
    ``task.nominal_points`` the orientation is the profile's offset about the slerped nominal.
    """
    dtype = jnp.result_type(t)
    rpy, drpy, ddrpy = A.jet_of(lambda s: _angles(rpy_fn(s)), t)
    cs = [A.jet_cos_sin(*A.cis(rpy[i]), A.J2(rpy[i], drpy[i], ddrpy[i])) for i in range(3)]
    if law_fn is None and task.law == "trapezoid":
        s = A.J2(*A.jet_of(lambda u: trapezoidal_law(u, jnp.asarray(task.duration, dtype),
                                                      jnp.asarray(task.ramp, dtype)), t))
    elif law_fn is None:
        s = A.J2(*A.jet_of(lambda u: speed_law(task, u), t))
    else:
        s = A.J2(*A.jet_of(lambda u: jnp.asarray(law_fn(u), dtype), t))
    R = rpy_matrix_cs(*cs)
    if task.nominal_points:
        # R = R_n(sigma) R(nominal)^T R(rpy): the free angles are offsets about the slerped nominal
        Rn = nominal_rotation_jet(task, s, _nominal_rotations(task, dtype))
        R0 = rpy_to_matrix(jnp.asarray(task.nominal, dtype))
        M = tuple(tuple(sum((Rn[i][l] * R0[j, l] for l in range(3)), A.jet_const(jnp.zeros((), dtype)))
                        for j in range(3)) for i in range(3))
        R = tuple(tuple(sum((M[i][l] * R[l][j] for l in range(3)), A.jet_const(jnp.zeros((), dtype)))
                        for j in range(3)) for i in range(3))
    return R, position_jet(task, s)


def _nominal_rotations(task: Task, dtype):
    """(m, 3, 3) rotations of the task's ``nominal_points``."""
    return jax.vmap(rpy_to_matrix)(jnp.asarray(task.nominal_points, dtype))


def tool_pose(task: Task, rpy_fn: OrientationFn, t, law_fn: ProgressFn | None = None):
    """Tool orientation (3, 3) and position (3,) [m] at time t: the values of :func:`tool_pose_jet`."""
    R, p = tool_pose_jet(task, rpy_fn, t, law_fn)
    return A.mat_to_array(tuple(tuple(x.v for x in row) for row in R)), jnp.stack([x.v for x in p])


class IKStrategy(NamedTuple):
    """One inverse kinematics as the functions the pipeline calls: the IK seam.

    ``robot.ik`` names one entry of :data:`IK_STRATEGIES` when the robot is built; every
    consumer asks :func:`ik_strategy` (the one reader of that name) for the functions, the way
    brax's environments choose a physics pipeline once.

    Attributes:
      start: ``(robot, task, R, p, pose_fn) -> start``, the *IK start* that fixes which
        solution the path follows, from the tool pose (R, p) at t0 (``pose_fn``: ``tau -> (R,
        p)`` along the path): the UR closed form's branch (a sign triple (3,) nearest
        ``task.ik_reference``), the numerical IK's path table (PATH_KNOTS + 1, 7, n) of q
        [rad] and ``J^-1`` at its knots, whose ``[0, 0]`` is its start configuration
        (:func:`jaxenergy.ik_numeric.solve_path`).
      joint_state: ``(robot, task, rpy_fn, start, t, law_fn) -> JointState`` at time t.
      manipulability: ``(robot, JointState) -> m = |det J|`` of that joint state.
      closed_form: every pose is solved exactly, so an unreachable pose is proven so (the
        numerical IK can only fail to converge).
    """

    start: Callable
    joint_state: Callable
    manipulability: Callable
    closed_form: bool


def _start_ur(robot: Robot, task: Task, R, p, pose_fn=None):
    sol = ik_mod.ik(robot, R, p)
    q_ref = jnp.stack(_task_vec(task.ik_reference, sol.q.dtype))
    index = ik_mod.nearest_branch(sol.q, sol.valid, q_ref)
    return jnp.asarray(ik_mod.BRANCHES, dtype=sol.q.dtype)[index]


def _start_numeric(robot: Robot, task: Task, R, p, pose_fn):
    q0 = ik_numeric.solve_start(robot, R, p, jnp.stack(_task_vec(task.ik_reference, R.dtype)))
    return ik_numeric.solve_path(robot, pose_fn, q0, jnp.asarray(task.duration, R.dtype))


def select_branch(robot: Robot, task: Task, rpy_fn: OrientationFn, t0=None, law_fn: ProgressFn | None = None):
    """The IK start at t0 (default 0) of the robot's IK (:attr:`IKStrategy.start`): the sign
    triple (3,) of the valid closed-form branch nearest ``task.ik_reference``, or the numerical
    IK's path table from the start configuration reached from it (row 0;
    :func:`jaxenergy.ik_numeric.solve_path`)."""
    t0 = jnp.zeros(()) if t0 is None else t0
    R, p = tool_pose(task, rpy_fn, t0, law_fn)
    return ik_strategy(robot).start(robot, task, R, p, lambda tau: tool_pose(task, rpy_fn, tau, law_fn))


def joint_state(robot: Robot, task: Task, rpy_fn: OrientationFn, start, t,
                law_fn: ProgressFn | None = None) -> JointState:
    """The joint motion at time t from the IK start ``start`` (:func:`select_branch`), by the
    robot's IK (:attr:`IKStrategy.joint_state`)."""
    return ik_strategy(robot).joint_state(robot, task, rpy_fn, start, t, law_fn)


def joint_state_ur(robot: Robot, task: Task, rpy_fn: OrientationFn, branch, t,
                   law_fn: ProgressFn | None = None) -> JointState:
    """:func:`joint_state` by the UR closed form on the branch ``branch`` (a sign triple).

    A caller that uses ``cs, qd, qdd`` but not ``q`` never evaluates an ``atan2`` (dead code).
    """
    dtype = jnp.result_type(t)
    signs = jnp.asarray(branch).astype(dtype)
    R, p = tool_pose_jet(task, rpy_fn, t, law_fn)
    thetas, cs, valid = ik_mod.ik_solve_branch(robot, R, p, signs[0], signs[1], signs[2])
    q = ik_mod.joint_angles(robot, tuple(th.v for th in thetas))
    ref = _task_vec(task.ik_reference, dtype)
    q = tuple(ik_mod.unwrap_near(qi, ref[i]) for i, qi in enumerate(q))
    # wrapping and unwrapping add constants 2 pi k: q' = theta', q'' = theta''
    return JointState(q, tuple(th.d for th in thetas), tuple(th.dd for th in thetas), cs, valid)


def joint_state_numeric(robot: Robot, task: Task, rpy_fn: OrientationFn, q_start, t,
                        law_fn: ProgressFn | None = None) -> JointState:
    """:func:`joint_state` by the numerical IK (:mod:`jaxenergy.ik_numeric`), any 6-joint arm.

    q by Newton polish from the path table ``q_start`` (:func:`select_branch`) interpolated at
    t (:func:`jaxenergy.ik_numeric.seed_inverse`), differentiable by the implicit function
    theorem; qd and qdd from the tool pose's Taylor jet through ``J^-1``; each q within pi of
    ``task.ik_reference`` as in the closed form.
    """
    dtype = jnp.result_type(t)
    Rj, pj = tool_pose_jet(task, rpy_fn, t, law_fn)

    def part(jets, k):
        return jnp.stack([jnp.stack([getattr(x, k) for x in row]) for row in jets])

    R, Rd, Rdd = part(Rj, "v"), part(Rj, "d"), part(Rj, "dd")
    p, pd, pdd = (jnp.stack([getattr(x, k) for x in pj]) for k in ("v", "d", "dd"))
    guess, J_inv = ik_numeric.seed_inverse(jnp.asarray(q_start, dtype), t, jnp.asarray(task.duration, dtype))
    q = ik_numeric.solve_pose(robot, R, p, guess, J_inv)
    n = robot.n_joints
    cs = tuple(A.cis(robot.dh_theta[i] + q[i]) for i in range(n))
    cs_arrays = (jnp.stack([c for c, _ in cs]), jnp.stack([s for _, s in cs]))  # one trigonometry of q
    valid = ik_numeric.converged(robot, q, R, p, cs_arrays)
    qd, qdd = ik_numeric.joint_rates(robot, q, R, Rd, Rdd, pd, pdd, cs_arrays, J_inv)
    ref = _task_vec(task.ik_reference, dtype)
    qs = tuple(ik_mod.unwrap_near(q[i], ref[i]) for i in range(n))
    return JointState(qs, tuple(qd[i] for i in range(n)), tuple(qdd[i] for i in range(n)), cs, valid)


IK_STRATEGIES = {
    # UR geometry: closed form on jets; m(q) by the closed-form det J from the IK's (cos, sin)
    "ur": IKStrategy(start=_start_ur, joint_state=joint_state_ur,
                     manipulability=lambda robot, js: jnp.abs(det_jacobian_ur_cs(robot, js.cs)),
                     closed_form=True),
    # any 6-joint arm: Newton along the path; m(q) = |det J| by Laplace expansion from the (cos, sin)
    "numeric": IKStrategy(start=_start_numeric, joint_state=joint_state_numeric,
                          manipulability=lambda robot, js: ik_numeric.manipulability_cs(
                              robot, tuple(c for c, _ in js.cs), tuple(s for _, s in js.cs)),
                          closed_form=False),
}


def ik_strategy(robot: Robot) -> IKStrategy:
    """The robot's IK, :data:`IK_STRATEGIES` ``[robot.ik]`` (the one place that reads the name)."""
    return IK_STRATEGIES[robot.ik]
