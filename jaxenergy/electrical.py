"""Electrical model of the motors and the energy drawn (Eqs. 2-6, Section 2).

    I = tau_m / k_t,   V = R I + k_b n qd,   W_i = V_i I_i,
    E = integral of sum_i max(W_i, 0) dt     (no regeneration, no sharing on the bus)

The exact positive part is used for reporting; ``temperature`` switches to the softplus
``T log(1 + exp(W / T))`` that is smooth for gradients and tends to the exact value as
T -> 0 (error at most T log 2 per motor and instant). Regeneration (no positive part) and
bus sharing (``max(sum_i W_i, 0)``) are options, off by default; so is a return efficiency
eta_r < 1 of the regenerated power in those two modes (docs/model.md, "Drive variants").
"""

from __future__ import annotations

import dataclasses
from typing import Literal, NamedTuple

import jax
import jax.numpy as jnp

from jaxenergy import _algebra as A
from jaxenergy.drive import DriveOptions, joints, motor_torque_tuple
from jaxenergy.errors import OptionsError
from jaxenergy.robot import Robot

PowerMode = Literal["per_motor", "regeneration", "bus"]


@dataclasses.dataclass(frozen=True)
class EnergyOptions:
    """Static choices of the energy model (docs/model.md)."""

    # "per_motor" (the paper): sum_i max(W_i, 0); "regeneration": sum_i W_i; "bus":
    # max(sum_i W_i, 0)
    mode: PowerMode = "per_motor"
    temperature: float | None = None     # None: the exact positive part; a power [W]: softplus
    drive: DriveOptions = DriveOptions()  # drive-train options (smooth sign, efficiency)
    # eta_r in [0, 1], the share of a motor's regenerated power that reaches the supply
    # ("regeneration": sum_i max(W_i, 0) - eta_r max(-W_i, 0)) or the other motors ("bus":
    # max of that sum and 0); 1: lossless; "per_motor" returns nothing and takes only 1
    return_efficiency: float = 1.0

    def __post_init__(self):
        if self.mode not in ("per_motor", "regeneration", "bus"):
            raise OptionsError(f"energy mode {self.mode!r}: expected 'per_motor', 'regeneration' or 'bus'")
        eta = self.return_efficiency
        if isinstance(eta, bool) or not isinstance(eta, (int, float)) or not 0.0 <= eta <= 1.0:
            raise OptionsError(f"return efficiency {eta!r}: expected a number in [0, 1]")
        if self.mode == "per_motor" and eta != 1.0:
            raise OptionsError(f"return efficiency {eta!r} with mode 'per_motor': the paper's mode returns no "
                               "power; expected mode 'regeneration' or 'bus'")
        if self.temperature is not None and not self.temperature > 0:
            raise OptionsError(f"softplus temperature {self.temperature!r}: expected a positive number of watts")

    def smooth(self, temperature: float = 1.0, sign_eps: float = 1e-3) -> "EnergyOptions":
        """The smoothed variant used for gradients (softplus + tanh sign)."""
        return dataclasses.replace(
            self, temperature=temperature, drive=dataclasses.replace(self.drive, sign_eps=sign_eps))


def positive_part(x, temperature: float | None = None):
    """``max(x, 0)`` exactly (temperature None) or ``T softplus(x / T)``."""
    if temperature is None:
        return jnp.maximum(x, 0.0)
    return temperature * jax.nn.softplus(x / temperature)


def _current(robot: Robot, i: int, tau_m):
    # I = tau_m / k_t  (Eq. 2), a product with the reciprocal: one division per call, not per sample
    return tau_m * (1.0 / robot.motor_kt[i])


def _voltage(robot: Robot, i: int, i_m, qd):
    # V = R I + k_b n qd  (Eq. 3)
    return robot.motor_R[i] * i_m + robot.motor_kb[i] * robot.gear_ratio[i] * qd


class MotorState(NamedTuple):
    """The electrical state of the n motors at one instant (n-tuples of scalars, Eqs. 1-4)."""

    tau_m: tuple     # motor torque [Nm]
    current: tuple   # I [A]
    voltage: tuple   # V [V]
    power: tuple     # W = V I [W]


def motor_state(robot: Robot, tau_link, qd, qdd, options: EnergyOptions = EnergyOptions()) -> MotorState:
    """Motor torque, current, voltage and power from the link torques (Eqs. 1-4).

    Args:
      tau_link, qd, qdd: n-tuples (or (n,) arrays) [Nm], [rad/s], [rad/s^2].
    """
    n = robot.n_joints
    # A.keep: stored once in derivative passes (the identity here; jaxenergy/_algebra.py)
    tau_m = A.keep(motor_torque_tuple(robot, tau_link, qd, qdd, options.drive))
    i_m = A.keep(tuple(_current(robot, i, tau_m[i]) for i in range(n)))
    v_m = A.keep(tuple(_voltage(robot, i, i_m[i], qd[i]) for i in range(n)))
    # W = V I  (Eq. 4)
    return MotorState(tau_m, i_m, v_m, A.keep(tuple(v * c for v, c in zip(v_m, i_m))))


def drawn_power(power, options: EnergyOptions = EnergyOptions()):
    """Power drawn from the supply at one instant [W] (Eq. 5 with the options' mode).

    Args:
      power: per-motor powers, an n-tuple of scalars or an (..., n) array [W].
    """
    w = list(power) if isinstance(power, (tuple, list)) else [power[..., i] for i in range(power.shape[-1])]
    if options.mode == "per_motor":
        return _sum([positive_part(x, options.temperature) for x in w])
    if options.return_efficiency != 1.0:
        # motoring power in full, regenerated power at eta_r (docs/model.md, "Drive variants")
        eta = options.return_efficiency
        w = [positive_part(x, options.temperature) - eta * positive_part(-x, options.temperature) for x in w]
    if options.mode == "regeneration":
        return _sum(w)
    return positive_part(_sum(w), options.temperature)


def _sum(xs):
    total = xs[0]
    for x in xs[1:]:
        total = total + x
    return total


def current(robot: Robot, tau_m):
    """Motor currents (..., n) [A] of (..., n) motor torques (Eq. 2)."""
    n = robot.n_joints
    tau_m = joints(tau_m, n)
    return jnp.stack([_current(robot, i, tau_m[i]) for i in range(n)], axis=-1)


def voltage(robot: Robot, i_m, qd):
    """Motor voltages (..., n) [V] of (..., n) currents and joint speeds (Eq. 3)."""
    n = robot.n_joints
    i_m, qd = joints(i_m, n), joints(qd, n)
    return jnp.stack([_voltage(robot, i, i_m[i], qd[i]) for i in range(n)], axis=-1)
