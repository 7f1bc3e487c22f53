"""The drive train of each joint: rotor + harmonic reducer + friction + efficiency (Eq. 1).

Motor-side torque of joint i (docs/model.md, "Dynamics"; J_r and the reducer's T_C are quoted at
the input side, as Harmonic Drive catalogues give them):

    tau_m = (J_m + J_r) n qdd + f_v n qd + (T_C,motor + T_C,reducer) sign(qd) + tau_link / (n eta)

``sign`` is exact for reporting (0 at rest: ``|qd| <= rest_speed``) or ``tanh(qd / eps)`` in the
smooth variant.
With ``directional_efficiency`` the reducer loss follows the power flow: divide by eta while
the motor drives the link (tau_link * qd >= 0), multiply by eta while the link back-drives.
"""

from __future__ import annotations

import dataclasses
import math

import jax.numpy as jnp

from jaxenergy.errors import OptionsError
from jaxenergy.dynamics import rnea
from jaxenergy.robot import Robot


@dataclasses.dataclass(frozen=True)
class DriveOptions:
    """Static modelling choices of the drive (docs/model.md)."""

    sign_eps: float | None = None         # None: the exact sign(qd); a speed [rad/s]: tanh(qd/eps)
    directional_efficiency: bool = False  # eta divides while driving, multiplies back-driven
    # the exact sign's dead band [rad/s]: |qd| <= rest_speed is at rest, no Coulomb torque
    # (docs/model.md, "Coulomb friction at rest"); 0: the bare sign; unused by the smooth one
    rest_speed: float = 1e-4

    def __post_init__(self):
        if self.sign_eps is not None and not (isinstance(self.sign_eps, (int, float)) and self.sign_eps > 0
                                              and math.isfinite(self.sign_eps)):
            raise OptionsError(f"sign_eps {self.sign_eps!r}: expected None or a positive joint speed [rad/s]")
        if not (isinstance(self.rest_speed, (int, float)) and 0 <= self.rest_speed < math.inf):
            raise OptionsError(f"rest_speed {self.rest_speed!r}: expected a joint speed >= 0 [rad/s]")


def smooth_sign(x, eps: float | None, rest: float = 0.0):
    """``sign(x)`` with 0 for ``|x| <= rest`` (eps None) or ``tanh(x / eps)``."""
    if eps is not None:
        return jnp.tanh(x / eps)
    return jnp.where(jnp.abs(x) > rest, jnp.sign(x), 0.0) if rest > 0 else jnp.sign(x)


def reflected_inertia(robot: Robot):
    """Rotor + reducer inertia seen at the joint, (J_m + J_r) n^2 [kg m^2], (n,)."""
    return (robot.motor_Jm + robot.reducer_Jr) * robot.gear_ratio**2


def joints(x, n: int) -> tuple:
    """An (..., n) array (or an n-sequence) as an n-tuple along its last axis."""
    if isinstance(x, (tuple, list)):
        return tuple(x)
    return tuple(x[..., i] for i in range(n))


def motor_torque_tuple(robot: Robot, tau_link, qd, qdd, options: DriveOptions = DriveOptions()):
    """Motor-side torques (Eq. 1, Tables 3-4) as an n-tuple: the one implementation of the law.

        tau_m = (J_m + J_r) n qdd + f_v n qd + (T_C,m + T_C,r) sign(qd) + tau_link / (n eta)

    Args:
      tau_link, qd, qdd: n-tuples (or (n,) arrays) of link torques [Nm] (RNEA), joint
        velocities [rad/s] and accelerations [rad/s^2].

    The division by the (per-call constant) ``n eta`` is a multiplication by its reciprocal,
    computed once per call, not once per sample.
    """
    out = []
    for i in range(robot.n_joints):
        n, eta = robot.gear_ratio[i], robot.reducer_eta[i]
        inv_n_eta = 1.0 / (n * eta)
        if options.directional_efficiency:
            driving = tau_link[i] * qd[i] >= 0
            load = jnp.where(driving, tau_link[i] * inv_n_eta, tau_link[i] * (eta / n))
        else:
            load = tau_link[i] * inv_n_eta
        inertial = (robot.motor_Jm[i] + robot.reducer_Jr[i]) * n * qdd[i]
        viscous = robot.motor_fv[i] * n * qd[i]
        coulomb = (robot.motor_Tc[i] + robot.reducer_Tc[i]) * smooth_sign(qd[i], options.sign_eps, options.rest_speed)
        out.append(inertial + viscous + coulomb + load)
    return tuple(out)


def motor_torque_from_link(robot: Robot, tau_link, qd, qdd, options: DriveOptions = DriveOptions()):
    """:func:`motor_torque_tuple` stacked: (..., n) arrays in, motor torques (..., n) [Nm] out."""
    n = robot.n_joints
    return jnp.stack(motor_torque_tuple(robot, joints(tau_link, n), joints(qd, n), joints(qdd, n), options), axis=-1)


def motor_torque(robot: Robot, q, qd, qdd, options: DriveOptions = DriveOptions()):
    """Motor-side torques (n,) [Nm] for a joint state: RNEA followed by the drive model."""
    return motor_torque_from_link(robot, rnea(robot, q, qd, qdd), qd, qdd, options)


def joint_torque_from_link(robot: Robot, tau_link, qd, qdd):
    """Joint-side torque of links + reflected rotor inertia + viscous friction [Nm], (..., n).

    The quantity a rigid-body simulator with ``armature = (J_m + J_r) n^2`` and
    ``damping = f_v n^2`` reproduces (Coulomb friction and efficiency excluded).
    """
    return tau_link + reflected_inertia(robot) * qdd + robot.motor_fv * robot.gear_ratio**2 * qd


def joint_torque(robot: Robot, q, qd, qdd):
    """:func:`joint_torque_from_link` of the link RNEA torques at a joint state, (n,) [Nm]."""
    return joint_torque_from_link(robot, rnea(robot, q, qd, qdd), qd, qdd)


def motor_speed(robot: Robot, qd):
    """Motor shaft speeds n qd [rad/s], (n,)."""
    return robot.gear_ratio * qd
