"""The built-in robots: the Universal Robots family, and a registry by name (:func:`get_robot`).

Every arm here is a :class:`jaxenergy.robot.Robot` with the UR geometry, so the closed-form
IK (:mod:`jaxenergy.ik`) and every fast path of the pipeline apply. DH parameters, masses and
centres of mass: Universal Robots' published DH tables; link inertia tensors: the
``physical_parameters.yaml`` of Universal Robots' ROS 2 description; drives scaled from the
paper's UR5 by :func:`scaled_drive` (:data:`DRIVE_SCALE`); peak joint torques from Universal
Robots' published joint limits (:data:`PEAK_TORQUE`), rated payloads from the datasheets
(:data:`RATED_PAYLOAD`). Sources and assumptions: docs/model.md, "The UR family". The UR5 is
:func:`jaxenergy.robot.ur5` (Tables 1-4), unchanged.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from jaxenergy.errors import RobotError
from jaxenergy.robot import Robot, ur5

_PI = math.pi
_DEG = math.pi / 180.0


def _cyl(radial: float, axial: float, axis: int) -> np.ndarray:
    diag = [radial, radial, radial]
    diag[axis] = axial
    return np.diag(diag)


def _tensor(ixx, ixy, ixz, iyy, iyz, izz) -> np.ndarray:
    return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])


# Cylinder axis of each link in its DH frame (y1, x2, x3, y4, y5, z6), as for the UR5.
_CYL_AXES = (1, 0, 0, 1, 1, 2)


def _cylinders(pairs) -> np.ndarray:
    return np.stack([_cyl(r, a, ax) for (r, a), ax in zip(pairs, _CYL_AXES)])


# URSim tensors of Universal_Robots_ROS2_Description config/ur10e/physical_parameters.yaml
# (the same file gives them for config/ur10): ixx, ixy, ixz, iyy, iyz, izz [kg m^2].
_UR10E_TENSORS = np.stack([
    _tensor(0.03408, 0.00002, -0.00425, 0.03529, 0.00008, 0.02156),
    _tensor(0.02814, 0.00005, -0.01561, 0.77068, 0.00002, 0.76943),
    _tensor(0.01014, 0.00008, 0.00916, 0.30928, 0.0, 0.30646),
    _tensor(0.00296, -0.00001, 0.0, 0.00222, -0.00024, 0.00258),
    _tensor(0.00296, -0.00001, 0.0, 0.00222, -0.00024, 0.00258),
    _tensor(0.00040, 0.0, 0.0, 0.00041, 0.0, 0.00034),
])

# Per model: DH a, d (alpha = [pi/2, 0, 0, pi/2, -pi/2, 0] for all), masses, COMs (UR's DH
# page), inertia tensors (ROS 2 description), joint speed limits (UR datasheets) [rad/s].
_UR_DATA = {
    "ur3": dict(
        a=[0.0, -0.24365, -0.21325, 0.0, 0.0, 0.0],
        d=[0.1519, 0.0, 0.0, 0.11235, 0.08535, 0.0819],
        mass=[2.0, 3.42, 1.26, 0.8, 0.8, 0.35],
        com=[[0.0, -0.02, 0.0], [0.13, 0.0, 0.1157], [0.05, 0.0, 0.0238],
             [0.0, 0.0, 0.01], [0.0, 0.0, 0.01], [0.0, 0.0, -0.02]],
        # config/ur3/physical_parameters.yaml, "generated using cylinder approximation"
        inertia=_cylinders([(0.008093166666666665, 0.005625), (0.021728491912499998, 0.00961875),
                            (0.0065468090625, 0.00354375), (0.0016106414999999998, 0.00225),
                            (0.0015721739999999998, 0.00225), (0.00013626666666666665, 0.0001792)]),
        qd_max=[180 * _DEG] * 3 + [360 * _DEG] * 3,   # UR3 datasheet: base/shoulder/elbow 180, wrists 360 deg/s
    ),
    "ur10": dict(
        a=[0.0, -0.612, -0.5723, 0.0, 0.0, 0.0],
        d=[0.1273, 0.0, 0.0, 0.163941, 0.1157, 0.0922],
        mass=[7.1, 12.7, 4.27, 2.0, 2.0, 0.365],
        com=[[0.021, 0.0, 0.027], [0.38, 0.0, 0.158], [0.24, 0.0, 0.068],
             [0.0, 0.007, 0.018], [0.0, 0.007, 0.018], [0.0, 0.0, -0.026]],
        inertia=_UR10E_TENSORS,  # config/ur10/physical_parameters.yaml (= UR10e's URSim tensors)
        qd_max=[120 * _DEG] * 2 + [180 * _DEG] * 4,   # UR10 datasheet: base/shoulder 120, others 180 deg/s
    ),
    "ur3e": dict(
        a=[0.0, -0.24355, -0.2132, 0.0, 0.0, 0.0],
        d=[0.15185, 0.0, 0.0, 0.13105, 0.08535, 0.0921],
        mass=[1.98, 3.4445, 1.437, 0.871, 0.805, 0.261],
        com=[[0.0, -0.02, 0.0], [0.13, 0.0, 0.1157], [0.05, 0.0, 0.0238],
             [0.0, 0.0, 0.01], [0.0, 0.0, 0.01], [0.0, 0.0, -0.02]],
        inertia=_cylinders([(0.008093166666666665, 0.005625), (0.021728491912499998, 0.00961875),
                            (0.006544570199999999, 0.00354375), (0.0020849999999999996, 0.00225),
                            (0.0020849999999999996, 0.00225), (0.00013626666666666665, 0.0001792)]),
        qd_max=[180 * _DEG] * 3 + [360 * _DEG] * 3,   # UR3e datasheet
    ),
    "ur5e": dict(
        a=[0.0, -0.425, -0.3922, 0.0, 0.0, 0.0],
        d=[0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996],
        mass=[3.761, 8.058, 2.846, 1.37, 1.3, 0.365],
        com=[[0.0, -0.02561, 0.00193], [0.2125, 0.0, 0.11336], [0.15, 0.0, 0.0265],
             [0.0, -0.0018, 0.01634], [0.0, 0.0018, 0.01634], [0.0, 0.0, -0.001159]],
        inertia=_cylinders([(0.010267499999999999, 0.00666), (0.13388583541666665, 0.0151074),
                            (0.03120936758333333, 0.004095), (0.0025599, 0.0021942),
                            (0.0025599, 0.0021942), (9.890414008333333e-05, 0.0001321171875)]),
        qd_max=[180 * _DEG] * 6,                      # UR5e datasheet
    ),
    "ur10e": dict(
        a=[0.0, -0.6127, -0.57155, 0.0, 0.0, 0.0],
        d=[0.1807, 0.0, 0.0, 0.17415, 0.11985, 0.11655],
        mass=[7.369, 13.051, 3.989, 2.1, 1.98, 0.615],
        com=[[0.021, 0.0, 0.027], [0.38, 0.0, 0.158], [0.24, 0.0, 0.068],
             [0.0, 0.007, 0.018], [0.0, 0.007, 0.018], [0.0, 0.0, -0.026]],
        inertia=_UR10E_TENSORS,
        qd_max=[120 * _DEG] * 2 + [180 * _DEG] * 4,   # UR10e datasheet
    ),
    "ur16e": dict(
        a=[0.0, -0.4784, -0.36, 0.0, 0.0, 0.0],
        d=[0.1807, 0.0, 0.0, 0.17415, 0.11985, 0.11655],
        mass=[7.369, 10.45, 4.321, 2.18, 2.033, 0.907],
        com=[[0.0, -0.016, 0.030], [0.302, 0.0, 0.160], [0.194, 0.0, 0.065],
             [0.0, -0.009, 0.011], [0.0, 0.018, 0.012], [0.0, 0.0, -0.044]],
        # config/ur16e/physical_parameters.yaml (URSim tensors)
        inertia=np.stack([
            _tensor(0.03351, 0.00002, -0.00001, 0.03374, 0.00374, 0.02100),
            _tensor(0.02796, -0.00010, -0.00720, 0.47558, 0.00003, 0.47635),
            _tensor(0.01091, 0.00006, 0.01012, 0.12060, 0.00001, 0.11714),
            _tensor(0.00609, -0.00001, 0.0, 0.00245, 0.00083, 0.00579),
            _tensor(0.00389, -0.00001, 0.0, 0.00219, -0.00045, 0.00363),
            _tensor(0.00117, 0.0, 0.0, 0.00118, 0.0, 0.00084),
        ]),
        qd_max=[120 * _DEG] * 2 + [180 * _DEG] * 4,   # UR16e datasheet
    ),
}

# Drive scale factors (s_big for joints 1-3, s_small for joints 4-6) against the paper's UR5:
# the ratio of the static gravity torque of the links on joint 2 in the stretched, horizontal
# pose q = 0 (s_big), and on joint 4 in q = (0, 0, 0, -pi/2, 0, 0), the wrist horizontal
# (s_small); no payload (docs/model.md; tests/test_robots.py recomputes them with
# jaxenergy.dynamics.gravity_torque). Rounded to 4 digits.
DRIVE_SCALE = {
    "ur3": (0.3268, 0.7035),
    "ur10": (2.2151, 1.9593),
    "ur3e": (0.3392, 0.6607),
    "ur5e": (1.1107, 1.2330),
    "ur10e": (2.2544, 2.2199),
    "ur16e": (1.6266, 2.2516),
}
DRIVE_SCALE_POSES = ((0.0, 0.0, 0.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, -_PI / 2, 0.0, 0.0))

# Peak joint torque [Nm] per joint: Universal Robots' published joint limits, "max_effort" of
# Universal_Robots_ROS2_Description config/<model>/joint_limits.yaml (ur3 at commit 352a35c1,
# ur16e at 8ecc89ef, the others at 8ef39b34), whose sources are the UR user manuals and UR's
# support article "Max. joint torques" (universal-robots.com/articles/ur-articles/max-joint-torques,
# 2020-06-09). The UR5's are the paper's Section 3 (150 / 28 Nm), the same numbers.
PEAK_TORQUE = {
    "ur5": (150.0, 150.0, 150.0, 28.0, 28.0, 28.0),
    "ur3": (56.0, 56.0, 28.0, 12.0, 12.0, 12.0),
    "ur10": (330.0, 330.0, 150.0, 56.0, 56.0, 56.0),
    "ur3e": (56.0, 56.0, 28.0, 12.0, 12.0, 12.0),
    "ur5e": (150.0, 150.0, 150.0, 28.0, 28.0, 28.0),
    "ur10e": (330.0, 330.0, 150.0, 56.0, 56.0, 56.0),
    "ur16e": (330.0, 330.0, 150.0, 54.0, 54.0, 54.0),
}

# Rated payload [kg]: UR datasheets / user manuals ("Maximum Payload"); the UR10e's 12.5 kg is
# its current rating (user manual SW 10.6, "UR10e 10 kg / 12.5 kg": arms since 2021 carry 12.5).
RATED_PAYLOAD = {"ur5": 5.0, "ur3": 3.0, "ur10": 10.0, "ur3e": 3.0, "ur5e": 5.0, "ur10e": 12.5, "ur16e": 16.0}


def rated_torques(name: str, base: Robot) -> dict:
    """``tau_peak`` (UR's published peak joint torques, :data:`PEAK_TORQUE`) and ``tau_cont``
    of a UR arm.

    UR publishes no continuous rating. ``tau_cont`` (motor side, T_cs) keeps the UR5's ratio
    of continuous motor torque to peak joint torque in each joint group (Table 3 over Section
    3: 2.87 / 150 for joints 1-3, 1.41 / 28 for joints 4-6): an assumption (docs/model.md).
    """
    peak = np.asarray(PEAK_TORQUE[name], dtype=float)
    base_peak, base_cont = np.asarray(base.tau_peak, float), np.asarray(base.tau_cont, float)
    return {"tau_peak": peak, "tau_cont": base_cont * (peak / base_peak)}


# Fields scaled with the motor/reducer size by a factor s (rule of scaled_drive).
_SCALED_FIELDS = ("motor_kt", "motor_kb", "motor_R", "motor_Jm", "motor_Tc", "motor_fv",
                  "reducer_Tc", "reducer_Jr", "tau_peak", "tau_cont")


def scaled_drive(base: Robot, s_big: float, s_small: float) -> dict:
    """Drive fields of ``base`` scaled by ``s_big`` (joints 1-3) and ``s_small`` (joints 4-6).

    The rule (an assumption, docs/model.md, "Drive scaling"): torque and back-emf constants,
    resistance, rotor inertia, friction torques, reducer inertia, peak and continuous torque
    scale with ``s``; gear ratio (100:1) and reducer efficiency are kept.
    """
    scale = np.array([s_big] * 3 + [s_small] * 3)
    return {f: np.asarray(getattr(base, f)) * scale for f in _SCALED_FIELDS}


def ur_arm(name: str, *, point_masses: bool = False, dtype=np.float64) -> Robot:
    """A built-in UR arm by its lower-case name (``ur3, ur10, ur3e, ur5e, ur10e, ur16e``; ``ur5`` is
    :func:`ur5`); ``point_masses`` and ``dtype`` as :func:`jaxenergy.robot.ur5`."""
    if name == "ur5":
        return ur5(point_masses=point_masses, dtype=dtype)
    if name not in _UR_DATA:
        raise RobotError(f"robot {name!r}: expected one of {ROBOTS}")
    data = _UR_DATA[name]
    base = ur5()
    drive = scaled_drive(base, *DRIVE_SCALE[name])
    f = lambda x: np.asarray(x, dtype=dtype)  # noqa: E731
    robot = dataclasses.replace(
        base,
        dh_a=f(data["a"]), dh_d=f(data["d"]),
        dh_alpha=f([_PI / 2, 0.0, 0.0, _PI / 2, -_PI / 2, 0.0]), dh_theta=f([0.0] * 6),
        mass=f(data["mass"]), com=f(data["com"]), inertia=f(data["inertia"]),
        qd_max=f(data["qd_max"]),
        **{k: f(v) for k, v in {**drive, **rated_torques(name, base)}.items()},
        name=name,
    )
    robot = robot.astype(dtype)
    return robot.point_masses() if point_masses else robot


ROBOTS = ("ur5", "ur3", "ur10", "ur3e", "ur5e", "ur10e", "ur16e")


def get_robot(name: str, **kw) -> Robot:
    """The built-in robot ``name`` (one of :data:`ROBOTS`, case-insensitive); ``**kw`` as :func:`ur_arm`.

    Raises:
      RobotError: an unknown name, naming the known ones.
    """
    if not isinstance(name, str) or name.lower() not in ROBOTS:
        raise RobotError(f"robot {name!r}: expected one of {', '.join(ROBOTS)}")
    return ur_arm(name.lower(), **kw)


__all__ = ["DRIVE_SCALE", "PEAK_TORQUE", "RATED_PAYLOAD", "ROBOTS", "get_robot", "rated_torques", "scaled_drive",
           "ur_arm"]
