"""The per-sample pipeline, written once: every consumer calls it.

    rpy_fn(t) -> tool pose (jet in t) -> IK -> q, qd, qdd, (cos, sin) -> RNEA -> tau_link
      -> drive -> tau_m, I, V, W (Eqs. 1-4) -> drawn power (Eq. 5);  m(q) = |det J|

The IK and the manipulability are the robot's (:func:`jaxenergy.trajectory.ik_strategy`).
:func:`sample` is that sequence at one instant; :func:`series` runs it over the task's grid;
:func:`power_from_link` is its electrical tail for link torques from elsewhere. Quantities are
n-tuples of scalars, so under ``jax.vmap`` the whole sample stays elementwise (one fused loop);
:meth:`Sample.stacked` is the array view. One sample per call; batch with ``jax.vmap``.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxenergy.dynamics import rnea, rnea_cs
from jaxenergy.electrical import EnergyOptions, MotorState, drawn_power, motor_state
from jaxenergy.grid import time_grid, trapezoid
from jaxenergy.robot import Robot
from jaxenergy.task import Task
from jaxenergy.trajectory import OrientationFn, ProgressFn, ik_strategy, select_branch

# Below this manipulability 1/m is capped (keeps Eq. 10 finite at exact singularities).
MIN_MANIPULABILITY = 1e-9

_JOINT_FIELDS = ("q", "qd", "qdd", "tau_link", "tau_m", "current", "voltage", "power")


class Sample(NamedTuple):
    """Every quantity of the pipeline at one instant.

    Joint quantities are n-tuples of scalars (or, after :meth:`stacked`, arrays whose last
    axis is the joint); ``rpy`` a 3-tuple; the rest scalars.
    """

    rpy: tuple             # task angles [roll, pitch, yaw] [rad]
    q: tuple               # joint angles [rad]
    qd: tuple              # [rad/s]
    qdd: tuple             # [rad/s^2]
    tau_link: tuple        # link torques from RNEA [Nm]
    tau_m: tuple           # motor torques [Nm]
    current: tuple         # [A]
    voltage: tuple         # [V]
    power: tuple           # per-motor electrical power [W]
    drawn: jax.Array       # power drawn from the supply [W] (Eq. 5 with the options' mode)
    manipulability: jax.Array  # m(q) = |det J|
    valid: jax.Array       # the pose has an IK solution on the branch (bool)

    def stacked(self) -> "Sample":
        """The same sample with every tuple field stacked along a last axis (arrays)."""
        return self._replace(rpy=jnp.stack(self.rpy, axis=-1),
                             **{f: jnp.stack(getattr(self, f), axis=-1) for f in _JOINT_FIELDS})


def map_samples(fn, args, t):
    """``jax.vmap(lambda ti: fn(args, ti))(t)``, with ``args`` given to every sample as its own row.

    The floating leaves of ``args`` (robot, task, parameters) are concatenated, per dtype,
    into one vector and broadcast to (N, P); each sample unflattens its row. The values are
    those of the plain ``vmap``; a reverse pass sums the cotangents in one reduction over the
    samples (docs/performance.md, "Gradients").
    """
    leaves, treedef = jax.tree_util.tree_flatten(args)
    arrays = [jnp.asarray(x) for x in leaves]
    groups: dict = {}
    for k, x in enumerate(arrays):
        if jnp.issubdtype(x.dtype, jnp.floating):
            groups.setdefault(x.dtype, []).append(k)
    n = t.shape[0]
    rows = {d: jnp.broadcast_to(jnp.concatenate([jnp.ravel(arrays[k]) for k in ks]),
                                (n, sum(arrays[k].size for k in ks)))
            for d, ks in groups.items()}

    def one(ti, row):
        out = list(arrays)
        for d, ks in groups.items():
            at = 0
            for k in ks:
                size = arrays[k].size
                out[k] = row[d][at:at + size].reshape(arrays[k].shape)
                at += size
        return fn(jax.tree_util.tree_unflatten(treedef, out), ti)

    return jax.vmap(one)(t, rows)


def power_from_link(robot: Robot, tau_link, qd, qdd, options: EnergyOptions = EnergyOptions()):
    """The pipeline's electrical tail: (:class:`MotorState`, drawn power [W]) from link torques.

    Args:
      tau_link, qd, qdd: n-tuples or (n,) arrays [Nm], [rad/s], [rad/s^2].
    """
    ms: MotorState = motor_state(robot, tau_link, qd, qdd, options)
    return ms, drawn_power(ms.power, options)


def motor_state_at(robot: Robot, q, qd, qdd, options: EnergyOptions = EnergyOptions()) -> MotorState:
    """The motors' electrical state at a joint state (RNEA, then :func:`power_from_link`), each
    field stacked to an (n,) array: torque [Nm], current [A], voltage [V], power [W]."""
    ms, _ = power_from_link(robot, rnea(robot, q, qd, qdd), qd, qdd, options)
    return MotorState(*(jnp.stack(x) for x in ms))


def sample(robot: Robot, task: Task, rpy_fn: OrientationFn, ik_start, t,
           options: EnergyOptions = EnergyOptions(), law_fn: ProgressFn | None = None) -> Sample:
    """The full pipeline at one time instant ``t`` [s] from the IK start ``ik_start``
    (:func:`jaxenergy.trajectory.select_branch`: a UR branch's sign triple, or the numerical
    IK's start configuration). The joint state and the manipulability come from the robot's
    IK (:func:`jaxenergy.trajectory.ik_strategy`). ``law_fn``: the speed law along the path
    (None: the task's trapezoid; :mod:`jaxenergy.timelaw`).
    """
    ik = ik_strategy(robot)
    js = ik.joint_state(robot, task, rpy_fn, ik_start, t, law_fn)
    tau_link = rnea_cs(robot, js.cs, js.qd, js.qdd)
    ms, drawn = power_from_link(robot, tau_link, js.qd, js.qdd, options)
    rpy = rpy_fn(t)
    m = ik.manipulability(robot, js)
    return Sample(rpy=(rpy[0], rpy[1], rpy[2]), q=js.q, qd=js.qd, qdd=js.qdd, tau_link=tau_link,
                  tau_m=ms.tau_m, current=ms.current, voltage=ms.voltage, power=ms.power, drawn=drawn,
                  manipulability=m, valid=js.valid)


def series(robot: Robot, task: Task, rpy_fn: OrientationFn, options: EnergyOptions = EnergyOptions(),
           dtype=None, law_fn: ProgressFn | None = None):
    """Time grid (N,), IK branch (3,) and the stacked :class:`Sample` series (leading axis N).

    ``q`` is continuous along time: each sample's IK angle lies within pi of the task's
    reference configuration, and ``jnp.unwrap`` along time removes the 2 pi steps of a joint
    that travels further than that (a step between samples is ~1e-2 rad, far below pi).
    ``q[0]`` is the start configuration near the reference. ``law_fn``: as in :func:`sample`.
    """
    t = time_grid(task, dtype)
    branch = select_branch(robot, task, rpy_fn, t[0], law_fn)
    s = map_samples(lambda a, ti: sample(a[0], a[1], rpy_fn, branch, ti, options, law_fn), (robot, task), t).stacked()
    return t, branch, s._replace(q=jnp.unwrap(s.q, axis=0))


def joint_trajectory_energy(robot: Robot, q, qd, qdd, h, options: EnergyOptions = EnergyOptions()):
    """Energy drawn [J] (Eq. 6) along a joint trajectory given as data.

    Args:
      q, qd, qdd: (N, n) joint trajectory on a uniform grid of step ``h`` [s].
    """
    def drawn(a, b, c):
        return power_from_link(robot, rnea(robot, a, b, c), b, c, options)[1]

    return trapezoid(jax.vmap(drawn)(q, qd, qdd), h)
