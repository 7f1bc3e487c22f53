"""Robot parameters: a frozen pytree for any standard-DH serial arm, and the UR5.

Every array field is a pytree leaf, so ``jax.grad`` and ``jax.vmap`` reach every mass,
inertia, resistance and gear ratio; the name is static. Change a value with
``dataclasses.replace(robot, mass=...)``.

Frames follow the standard Denavit-Hartenberg convention: ``T_{i-1,i} = Rz(theta_i + q_i)
Tz(d_i) Tx(a_i) Rx(alpha_i)``; link ``i`` is rigidly attached to frame ``i``; its centre of
mass and inertia tensor are expressed in frame ``i``. Joint ``i`` turns about ``z_{i-1}``.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import jax
import numpy as np

from jaxenergy.errors import RobotError

Array = Any

_ARRAY_FIELDS = (
    "dh_a", "dh_d", "dh_alpha", "dh_theta",
    "mass", "com", "inertia", "gravity", "tool_offset",
    "gear_ratio", "motor_kt", "motor_kb", "motor_R", "motor_Jm", "motor_Tc", "motor_fv",
    "reducer_Tc", "reducer_Jr", "reducer_eta",
    "q_min", "q_max", "qd_max", "tau_peak", "tau_cont",
)

# Inverse kinematics a robot may name (Robot.ik): the UR closed form, or Newton along the path
# (the functions of each: jaxenergy.trajectory.IK_STRATEGIES, the one reader of the name).
IK_KINDS = ("ur", "numeric")


@dataclasses.dataclass(frozen=True)
class Robot:
    """Electro-mechanical parameters of an n-joint revolute serial arm (SI units; every array
    (n,) unless noted; motor-side quantities at the motor, reducer ones at its input)."""

    dh_a: Array          # standard DH parameters [m, m, rad, rad]; ``dh_theta`` is the constant
    dh_d: Array          # joint-angle offset
    dh_alpha: Array
    dh_theta: Array
    mass: Array          # link masses [kg]
    com: Array           # (n, 3) centre of mass of link i in DH frame i [m]
    inertia: Array       # (n, 3, 3) inertia of link i about its COM, axes of frame i [kg m^2]
    gravity: Array       # (3,) gravity acceleration in the base frame [m/s^2]
    tool_offset: Array   # (3,) tool centre point in the flange frame n [m]
    gear_ratio: Array    # reduction ratio n_i (motor speed = n_i * joint speed)
    motor_kt: Array      # torque constants [Nm/A]
    motor_kb: Array      # back-emf constants [V s/rad]
    motor_R: Array       # winding resistances [Ohm]
    motor_Jm: Array      # rotor inertias [kg m^2]
    motor_Tc: Array      # motor Coulomb friction [Nm]
    motor_fv: Array      # viscous friction [Nm s/rad, motor side]
    reducer_Tc: Array    # reducer Coulomb friction [Nm, input side]
    reducer_Jr: Array    # reducer inertia [kg m^2, input side]
    reducer_eta: Array   # average reducer efficiency (0, 1]
    q_min: Array         # joint position limits [rad]
    q_max: Array
    qd_max: Array        # joint speed limits [rad/s]
    tau_peak: Array      # peak joint torque the drive delivers [Nm, joint side]
    tau_cont: Array      # continuous (rated) motor torque T_cs [Nm, motor side]
    name: str = "robot"  # static label
    # static, the inverse kinematics chosen when the robot is built: "ur" (the closed form of
    # jaxenergy.ik, UR geometry) or "numeric" (jaxenergy.ik_numeric, any 6-joint arm); its
    # functions: jaxenergy.trajectory.ik_strategy
    ik: str = "ur"
    # (3, 3) orientation of the TCP in the flange frame, R_flange_tcp, or None: the TCP axes are
    # the flange's, and FK and IK run without a tool rotation (jaxenergy.tool.with_tool sets it)
    tool_rotation: Array = None

    @property
    def n_joints(self) -> int:
        """Number of joints (static: read from the shape of ``dh_a``)."""
        return int(np.shape(self.dh_a)[0])

    def astype(self, dtype) -> "Robot":
        """The same robot with every array field cast to ``dtype`` (e.g. float32)."""
        return jax.tree_util.tree_map(lambda x: np.asarray(x, dtype=dtype), self)

    def point_masses(self) -> "Robot":
        """The same robot with zero link inertia tensors (point-mass links)."""
        return dataclasses.replace(self, inertia=np.zeros_like(np.asarray(self.inertia)))


jax.tree_util.register_dataclass(Robot, data_fields=[*_ARRAY_FIELDS, "tool_rotation"], meta_fields=["name", "ik"])


def _cylinder_inertia(radial: float, axial: float, axis: int) -> np.ndarray:
    """Diagonal inertia tensor of a cylinder whose symmetry axis is frame axis ``axis``."""
    diag = [radial, radial, radial]
    diag[axis] = axial
    return np.diag(diag)


def ur5(*, point_masses: bool = False, dtype=np.float64) -> Robot:
    """The UR5 of Boscariol et al. 2020 (Tables 1-4), inertia from ros-industrial; the source
    of every value: docs/model.md, "Robot parameters".

    Args:
      point_masses: zero the link inertia tensors (links as point masses).
      dtype: floating dtype of every array.
    """
    pi = math.pi
    f = lambda x: np.asarray(x, dtype=dtype)  # noqa: E731
    inertia = np.stack([
        _cylinder_inertia(0.0102675, 0.00666, 1),       # link 1, axis y1
        _cylinder_inertia(0.133886, 0.0151074, 0),      # link 2, axis x2
        _cylinder_inertia(0.0311796, 0.004095, 0),      # link 3, axis x3
        _cylinder_inertia(0.0025599, 0.0021942, 1),     # link 4, axis y4
        _cylinder_inertia(0.0025599, 0.0021942, 1),     # link 5, axis y5
        _cylinder_inertia(9.90863e-5, 1.32134e-4, 2),   # link 6, axis z6
    ])
    six = lambda v: f([v] * 6)  # noqa: E731
    big = (0, 1, 2)  # shoulder and elbow drives; joints 4-6 are the small size

    def per_size(v_big: float, v_small: float) -> np.ndarray:
        return f([v_big if i in big else v_small for i in range(6)])

    robot = Robot(
        # Table 1
        dh_a=f([0.0, -0.425, -0.39225, 0.0, 0.0, 0.0]),
        dh_d=f([0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823]),
        dh_alpha=f([pi / 2, 0.0, 0.0, pi / 2, -pi / 2, 0.0]),
        dh_theta=f([0.0] * 6),
        # Table 2
        mass=f([3.7, 8.393, 2.33, 1.219, 1.219, 0.1879]),
        com=f([
            [0.0, -0.02561, 0.00193],
            [0.2125, 0.0, 0.11336],
            [0.15, 0.0, 0.0265],
            [0.0, -0.0018, 0.01634],
            [0.0, 0.0018, 0.01634],
            [0.0, 0.0, -0.001159],
        ]),
        inertia=f(inertia),
        gravity=f([0.0, 0.0, -9.81]),  # 9.81 m/s^2 along -z of the base (docs/model.md)
        tool_offset=f([0.0, 0.0, 0.0]),  # tool centre point at the flange
        gear_ratio=six(100.0),  # HFUS-2SH 100:1 (Section 3)
        # Table 3 (joints 1-3 "size 3", joints 4-6 "size 1")
        tau_cont=per_size(2.87, 1.41),
        motor_kb=per_size(0.61, 0.20),
        motor_kt=per_size(1.05, 0.34),
        motor_R=per_size(9.0, 2.9),
        motor_Jm=per_size(8.8e-5, 2.0e-5),
        motor_Tc=per_size(7.4e-2, 3.4e-2),
        motor_fv=per_size(6.6e-5, 3.4e-5),
        # Table 4
        reducer_Tc=per_size(0.069, 0.029),
        reducer_Jr=per_size(1.07e-4, 0.19e-4),
        reducer_eta=six(0.75),
        # UR5 datasheet / Section 3
        q_min=six(-2 * pi),
        q_max=six(2 * pi),
        qd_max=six(pi),
        tau_peak=per_size(150.0, 28.0),
        name="ur5",
    )
    return robot.point_masses() if point_masses else robot


def default_robot(robot: Robot | None = None) -> Robot:
    """``robot``, or the robot every entry point uses when none is given: the paper's UR5
    (:func:`ur5`). The one place that default is written."""
    return ur5() if robot is None else robot


def validate_robot(robot: Robot) -> None:
    """Check shapes and physical sanity in Python, before tracing.

    Raises:
      RobotError: naming the offending field, its value and what was expected.
    """
    n = robot.n_joints
    if robot.ik not in IK_KINDS:
        raise RobotError(f"robot {robot.name!r}: ik = {robot.ik!r}, expected one of {IK_KINDS}")
    if robot.ik == "numeric" and n != 6:
        raise RobotError(f"robot {robot.name!r}: {n} joints; the numerical IK (a non-UR geometry) needs 6")
    if n < 1:
        raise RobotError(f"robot {robot.name!r}: expected at least one joint, got {n}")
    expected = {name: (n,) for name in _ARRAY_FIELDS}
    expected.update(com=(n, 3), inertia=(n, 3, 3), gravity=(3,), tool_offset=(3,))
    for name, shape in expected.items():
        value = np.asarray(getattr(robot, name))
        if value.shape != shape:
            raise RobotError(f"robot {robot.name!r}: field {name} has shape {value.shape}, expected {shape}")
        if not np.all(np.isfinite(value)):
            raise RobotError(f"robot {robot.name!r}: field {name} = {value.tolist()} is not finite")
    positive = ("mass", "gear_ratio", "motor_kt", "reducer_eta", "qd_max", "tau_peak", "tau_cont")
    nonneg = ("motor_kb", "motor_R", "motor_Jm", "motor_Tc", "motor_fv", "reducer_Tc", "reducer_Jr")
    for names, below, bound in ((positive, np.less_equal, "> 0"), (nonneg, np.less, ">= 0")):
        for name in names:
            value = np.asarray(getattr(robot, name))
            if np.any(below(value, 0)):
                raise RobotError(f"robot {robot.name!r}: field {name} = {value.tolist()}, expected {bound}")
    eta = np.asarray(robot.reducer_eta)
    if np.any(eta > 1):
        raise RobotError(f"robot {robot.name!r}: reducer_eta = {eta.tolist()}, expected in (0, 1]")
    if np.any(np.asarray(robot.q_min) >= np.asarray(robot.q_max)):
        raise RobotError(
            f"robot {robot.name!r}: q_min = {np.asarray(robot.q_min).tolist()} not below "
            f"q_max = {np.asarray(robot.q_max).tolist()}")
    if robot.tool_rotation is not None:
        R = np.asarray(robot.tool_rotation)
        if R.shape != (3, 3) or not np.all(np.isfinite(R)) or not np.allclose(R.T @ R, np.eye(3), atol=1e-9) \
                or np.linalg.det(R) < 0:
            raise RobotError(f"robot {robot.name!r}: tool_rotation = {R.tolist()}, expected a (3, 3) rotation matrix")
    inertia = np.asarray(robot.inertia)
    if not np.allclose(inertia, np.swapaxes(inertia, -1, -2)):
        raise RobotError(f"robot {robot.name!r}: inertia tensors are not symmetric")
    if np.any(np.linalg.eigvalsh(inertia) < -1e-12):
        raise RobotError(f"robot {robot.name!r}: an inertia tensor is not positive semi-definite")
