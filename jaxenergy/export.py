"""The motion out: a results row's planned joint trajectory at a controller's rate, as CSV,
URScript or a ROS 2 ``trajectory_msgs/JointTrajectory``, and its re-simulation from a CSV.

:func:`read_motion` reads the row, :func:`control_trajectory` evaluates the pipeline itself at
the control ticks (q, qd, qdd are the plan's own values), :func:`feasibility` is the row's limits
report, the writers turn a :class:`ControlTrajectory` into text and :func:`verify_csv` replays a
CSV in C MuJoCo. Like :mod:`jaxenergy.api`, this module jit-compiles its entry points.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os

import jax
import jax.numpy as jnp
import numpy as np

from jaxenergy.electrical import EnergyOptions
from jaxenergy.errors import JaxEnergyError
from jaxenergy.limits import SINGULARITY_THRESHOLD, limit_summary
from jaxenergy.mjcf import mj_model
from jaxenergy.pipeline import map_samples, power_from_link, sample
from jaxenergy.profiles import orientation
from jaxenergy.results import describe, dumps_json, limits_report_dict, outcome, parse_row, row_objects
from jaxenergy.robot import Robot
from jaxenergy.simulate import check_model, mujoco_inverse_batch, mujoco_rollout, stage_sequence, tool_site
from jaxenergy.task import Task
from jaxenergy.taskfile import MAX_SAMPLES
from jaxenergy.timelaw import progress_fn
from jaxenergy.trajectory import select_branch, tool_pose

FORMATS = ("csv", "urscript", "ros2")

# Controller rates [Hz] of the built-in arms: the CB3 controllers (UR3, UR5, UR10; the
# paper's UR5 is a CB3) run their servo loop at 125 Hz, the e-Series at 500 Hz (servoj's
# default t = 0.008 s on CB3, 0.002 s on e-Series: Universal Robots, "ServoJ command",
# https://universal-robots.com/articles/ur/programming/servoj-command).
CONTROL_RATE_HZ = {"ur3": 125.0, "ur5": 125.0, "ur10": 125.0,
                   "ur3e": 500.0, "ur5e": 500.0, "ur10e": 500.0, "ur16e": 500.0}
MAX_RATE_HZ = 10000.0

# Joint names of the UR arms in Universal Robots' ROS 2 description and driver
# (Universal_Robots_ROS2_Description, urdf/ur_macro.xacro); other arms: joint1..jointN.
UR_JOINT_NAMES = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
                  "wrist_1_joint", "wrist_2_joint", "wrist_3_joint")

# servoj(q, a, v, t, lookahead_time, gain): a and v are not used by servoj; lookahead_time
# [s] in [0.03, 0.2] (default 0.1) smooths the target, gain in [100, 2000] (default 300) is
# the proportional gain (URScript manual, servoj; the article cited above).
SERVOJ_LOOKAHEAD_S = 0.1
SERVOJ_GAIN = 300.0
LOOKAHEAD_RANGE = (0.03, 0.2)
GAIN_RANGE = (100.0, 2000.0)
# The move to the start configuration: movej at a quarter of URScript's default joint speed
# (1.05 rad/s) and about a third of its default acceleration (1.4 rad/s^2), then a pause so
# that the arm is at rest before the stream starts; stopj's deceleration at the end.
APPROACH_SPEED = 0.25      # rad/s
APPROACH_ACCEL = 0.5       # rad/s^2
SETTLE_S = 1.0             # s
STOP_ACCEL = 2.0           # rad/s^2

# ---------------------------------------------------------------------------------------
# The row to export.


@dataclasses.dataclass(frozen=True)
class Motion:
    """One planned motion read from a results file (:func:`read_motion`)."""

    task: Task
    profile: str
    params: tuple             # the profile's parameters [rad]
    law: tuple | None         # raw parameters of a co-designed time law; None: the task's own
    robot: Robot              # the robot the row names (the UR5 where it names none)
    robot_name: str           # that name, as in the row
    energy_J: float | None    # the energy the row states [J], or None
    source: str               # "FILE row N", for notes in the written files


def _resolve_robot(spec):
    from jaxenergy.robot_file import load_robot
    from jaxenergy.robots import get_robot

    if spec.lower().endswith((".xml", ".urdf", ".mjcf")):
        return load_robot(spec)
    return get_robot(spec)


def read_motion(path, row: int | None = None) -> Motion:
    """The motion of row ``row`` of a results file (``optimize --out``, ``reproduce``'s
    results.json, a study's rows); ``row`` may be omitted when the file holds one row.

    A row names its task (``task_spec``, ``task`` or a study's ``test_case``), ``profile``,
    ``params``, optionally ``robot`` (default ``ur5``) and ``time_law_params``.

    Raises:
      JaxEnergyError: one line naming the file, the row and what was expected.
    """
    path = os.fspath(path)
    rows = row_objects(path)
    if row is None:
        if len(rows) > 1:
            raise JaxEnergyError(f"results file {path!r} has {len(rows)} rows: expected --row N, 0 <= N < {len(rows)}")
        row = 0
    if isinstance(row, bool) or not isinstance(row, int) or not 0 <= row < len(rows):
        raise JaxEnergyError(f"--row {row!r}: expected an integer, 0 <= N < {len(rows)} (rows of {path!r})")
    obj = rows[row]
    if isinstance(obj, dict) and "task" not in obj and "task_spec" not in obj and isinstance(obj.get("test_case"), str):
        obj = dict(obj, task=obj["test_case"])  # a study's row names its built-in task as test_case
    r = parse_row(obj, row)
    law = r.extra.get("time_law_params")
    if law is not None:
        if not (isinstance(law, list) and len(law) >= 2
                and all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in law)):
            raise JaxEnergyError(f"results row {row}: time_law_params = {describe(law)}: expected a list of at least "
                                 "2 finite numbers or null")
        law = tuple(float(x) for x in law)
    name = r.extra.get("robot", "ur5")
    if not isinstance(name, str):
        raise JaxEnergyError(f"results row {row}: robot = {describe(name)}: expected a robot name or model file")
    energy = r.extra.get("energy_J")
    energy = float(energy) if isinstance(energy, (int, float)) and not isinstance(energy, bool) else None
    return Motion(r.task, r.profile, r.params, law, _resolve_robot(name), name, energy, f"{path} row {row}")


# ---------------------------------------------------------------------------------------
# The joint trajectory at the control ticks.


def control_rate(robot: Robot, rate=None) -> float:
    """The export rate [Hz]: ``rate``, else the robot's controller rate (:data:`CONTROL_RATE_HZ`)."""
    if rate is None:
        if robot.name not in CONTROL_RATE_HZ:
            raise JaxEnergyError(f"robot {robot.name!r} has no known controller rate: expected --rate HZ")
        return CONTROL_RATE_HZ[robot.name]
    if isinstance(rate, bool) or not isinstance(rate, (int, float)) or not (math.isfinite(rate)
                                                                              and 0 < rate <= MAX_RATE_HZ):
        raise JaxEnergyError(f"--rate {rate!r}: expected a control rate in (0, {MAX_RATE_HZ:g}] Hz")
    return float(rate)


def tick_times(duration: float, rate: float) -> np.ndarray:
    """Control ticks k / rate over [0, T]; the last is T itself (a shorter last period when
    the duration is not a whole number of periods, to 1e-9 of a period)."""
    n = duration * rate
    k = int(math.floor(n + 1e-9))
    t = np.arange(k + 1) / rate
    if n - k > 1e-9:
        t = np.append(t, duration)
    t[-1] = duration
    if t.size > MAX_SAMPLES:
        raise JaxEnergyError(f"--rate {rate:g}: {t.size} control ticks over {duration} s: expected at most "
                             f"{MAX_SAMPLES}")
    return t


@functools.partial(jax.jit, static_argnames=("kind", "options"))
def samples_at(robot: Robot, params, task: Task, kind: str, t, law=None, options: EnergyOptions = EnergyOptions()):
    """The pipeline (:func:`jaxenergy.pipeline.sample`) at the times ``t`` (K,) [s] of one
    motion, on the branch the task's grid starts on; stacked, ``q`` unwrapped along time
    (as :func:`jaxenergy.pipeline.series`)."""
    rpy_fn = orientation(task, kind, params)
    law_fn = None if law is None else progress_fn(task.duration, law)
    branch = select_branch(robot, task, rpy_fn, jnp.zeros((), t.dtype), law_fn)
    s = map_samples(lambda a, ti: sample(a[0], a[1], rpy_fn, branch, ti, options, law_fn), (robot, task), t).stacked()
    return s._replace(q=jnp.unwrap(s.q, axis=0))


def plan_series(motion: Motion, t=None):
    """``(t, Sample)`` of the motion at the times ``t`` (default the row's own grid), numpy."""
    t = np.linspace(0.0, float(motion.task.duration), motion.task.samples) if t is None else np.asarray(t, float)
    law = None if motion.law is None else jnp.asarray(motion.law)
    s = samples_at(motion.robot, jnp.asarray(motion.params, dtype=float), motion.task, motion.profile,
                   jnp.asarray(t), law)
    return t, jax.tree_util.tree_map(np.asarray, jax.device_get(s))


def feasibility(motion: Motion) -> tuple[str, str, dict]:
    """``(status, line, report)`` of the row's motion on its own grid: the limits report of
    ``jaxenergy evaluate`` (:func:`jaxenergy.limits.limit_summary`,
    :func:`jaxenergy.results.limits_report_dict`) and its outcome (``"feasible"``,
    ``"limits"`` or ``"infeasible"``, :func:`jaxenergy.results.outcome`)."""
    t, s = plan_series(motion)
    report = limits_report_dict(jax.device_get(limit_summary(motion.robot, jnp.asarray(t), s, SINGULARITY_THRESHOLD)))
    status, line = outcome(report)
    return status, line, report


@dataclasses.dataclass(frozen=True)
class ControlTrajectory:
    """A joint trajectory at the control ticks."""

    t: np.ndarray       # (K,) tick times [s] (0, 1/rate, ..., T)
    q: np.ndarray       # (K, n) joint positions [rad]
    qd: np.ndarray      # (K, n) velocities [rad/s]
    qdd: np.ndarray     # (K, n) accelerations [rad/s^2]
    drawn: np.ndarray   # (K,) power drawn from the supply [W] (the pipeline's)
    rate: float         # the control rate [Hz]
    joint_names: tuple  # n names
    note: str = ""      # a line every written file carries ("": none; a forced export's reason)

    @property
    def energy_J(self) -> float:
        """Energy drawn at the ticks [J]: trapezoidal rule (Eq. 6) over the tick times."""
        return float(np.sum(0.5 * (self.drawn[1:] + self.drawn[:-1]) * np.diff(self.t)))


def joint_names(robot: Robot) -> tuple:
    """ROS joint names of the robot (:data:`UR_JOINT_NAMES` for the UR family)."""
    if robot.name in CONTROL_RATE_HZ and robot.n_joints == 6:
        return UR_JOINT_NAMES
    return tuple(f"joint{i + 1}" for i in range(robot.n_joints))


def control_trajectory(motion: Motion, rate=None, note: str = "") -> ControlTrajectory:
    """The motion's joint trajectory at ``rate`` [Hz] (default the robot's controller rate)."""
    rate = control_rate(motion.robot, rate)
    t, s = plan_series(motion, tick_times(float(motion.task.duration), rate))
    out = ControlTrajectory(t, np.asarray(s.q), np.asarray(s.qd), np.asarray(s.qdd), np.asarray(s.drawn), rate,
                            joint_names(motion.robot), note)
    if not (np.all(np.isfinite(out.q)) and np.all(np.isfinite(out.qd)) and np.all(np.isfinite(out.qdd))
            and bool(np.all(s.valid))):
        raise JaxEnergyError(f"{motion.source}: the joint trajectory at {rate:g} Hz is not finite or leaves the "
                             "workspace (no IK solution on the branch)")
    return out


def tick_limits(traj: ControlTrajectory, robot: Robot) -> str:
    """"" when every tick is within the joint position and speed limits; else one phrase
    naming the first violation (joint, time, value, limit)."""
    q_min, q_max, qd_max = (np.asarray(x, float) for x in (robot.q_min, robot.q_max, robot.qd_max))
    for name, bad, value, limit in (("joint position", (traj.q < q_min) | (traj.q > q_max), traj.q,
                                     np.where(traj.q < q_min, q_min, q_max)),
                                    ("joint speed", np.abs(traj.qd) > qd_max, np.abs(traj.qd), qd_max[None])):
        if bad.any():
            k, j = np.argwhere(bad)[0]
            return (f"{name} over its limit at the control ticks (joint {j + 1}: {value[k, j]:.4f} against "
                    f"{np.broadcast_to(limit, bad.shape)[k, j]:.4f} at t = {traj.t[k]:.4f} s)")
    return ""


# ---------------------------------------------------------------------------------------
# Writers: text of a ControlTrajectory.


def _num(x) -> str:
    return repr(float(x))


def csv_text(traj: ControlTrajectory) -> str:
    """``t,q1..qn,qd1..qdn,qdd1..qddn`` [s, rad, rad/s, rad/s^2], one row per tick; a forced
    export starts with a ``# FORCED EXPORT: ...`` comment line."""
    n = traj.q.shape[1]
    head = ["t"] + [f"{k}{i + 1}" for k in ("q", "qd", "qdd") for i in range(n)]
    lines = [f"# FORCED EXPORT: {traj.note}"] if traj.note else []
    lines.append(",".join(head))
    for k in range(traj.t.size):
        lines.append(",".join(_num(x) for x in (traj.t[k], *traj.q[k], *traj.qd[k], *traj.qdd[k])))
    return "\n".join(lines) + "\n"


def _list(q) -> str:  # a URScript list, a YAML flow sequence
    return "[" + ", ".join(_num(x) for x in q) + "]"


def urscript_text(traj: ControlTrajectory, source: str = "", lookahead: float = SERVOJ_LOOKAHEAD_S,
                  gain: float = SERVOJ_GAIN) -> str:
    """A URScript program: movej to the start configuration at a safe speed, a pause, one
    ``servoj(q, 0, 0, t, lookahead_time, gain)`` per control tick (t = the tick's period), stopj."""
    lines = ["def jaxenergy_motion():"]
    if traj.note:
        lines.append(f"  # FORCED EXPORT: {traj.note}")
    lines += [f"  # written by jaxenergy from {source}" if source else "  # written by jaxenergy",
              f"  # {traj.t.size} control ticks at {traj.rate:g} Hz over {traj.t[-1]:g} s; servoj lookahead_time "
              f"{lookahead:g} s, gain {gain:g}",
              f"  movej({_list(traj.q[0])}, a={APPROACH_ACCEL:g}, v={APPROACH_SPEED:g})",
              f"  sleep({SETTLE_S:g})"]
    for k in range(1, traj.t.size):
        period = round(float(traj.t[k] - traj.t[k - 1]), 9)  # to 1 ns: 0.006, not 0.006000000000000005
        lines.append(f"  servoj({_list(traj.q[k])}, 0, 0, {period!r}, {lookahead:g}, {gain:g})")
    lines += [f"  stopj({STOP_ACCEL:g})", "end"]
    return "\n".join(lines) + "\n"


def _stamp(t: float) -> dict:
    ns = int(round(t * 1e9))
    return {"sec": ns // 10**9, "nanosec": ns % 10**9}


def ros2_message(traj: ControlTrajectory) -> dict:
    """``trajectory_msgs/msg/JointTrajectory`` as a dict (header, joint_names, points)."""
    return {
        "header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""},
        "joint_names": list(traj.joint_names),
        "points": [{"positions": [float(x) for x in traj.q[k]], "velocities": [float(x) for x in traj.qd[k]],
                    "accelerations": [float(x) for x in traj.qdd[k]], "effort": [],
                    "time_from_start": _stamp(traj.t[k])} for k in range(traj.t.size)],
    }


def ros2_text(traj: ControlTrajectory, fmt: str = "yaml", source: str = "") -> str:
    """The JointTrajectory as YAML (``ros2 topic pub`` / ``echo`` layout) or JSON; a forced
    export says so in a comment (YAML) or a ``comment`` key (JSON)."""
    msg = ros2_message(traj)
    if fmt == "json":
        if traj.note:
            msg = {"comment": f"FORCED EXPORT: {traj.note}", **msg}
        return dumps_json(msg) + "\n"
    lines = [f"# FORCED EXPORT: {traj.note}"] if traj.note else []
    lines += [f"# trajectory_msgs/msg/JointTrajectory written by jaxenergy from {source}".rstrip(),
              "header:", "  stamp:", "    sec: 0", "    nanosec: 0", "  frame_id: ''", "joint_names:"]
    lines += [f"- {name}" for name in msg["joint_names"]]
    lines.append("points:")
    for p in msg["points"]:
        lines += [f"- positions: {_list(p['positions'])}",
                  f"  velocities: {_list(p['velocities'])}",
                  f"  accelerations: {_list(p['accelerations'])}", "  effort: []",
                  "  time_from_start:",
                  f"    sec: {p['time_from_start']['sec']}", f"    nanosec: {p['time_from_start']['nanosec']}"]
    return "\n".join(lines) + "\n"


def ros2_format(path) -> str:
    """``"json"`` for a ``.json`` file, ``"yaml"`` for ``.yaml``/``.yml``; an error otherwise."""
    ext = os.path.splitext(os.fspath(path))[1].lower()
    if ext == ".json":
        return "json"
    if ext in (".yaml", ".yml"):
        return "yaml"
    raise JaxEnergyError(f"--out {os.fspath(path)!r}: a ros2 trajectory is written as .yaml, .yml or .json")


def check_servoj(lookahead: float, gain: float) -> None:
    """servoj's documented ranges (:data:`LOOKAHEAD_RANGE`, :data:`GAIN_RANGE`)."""
    if not (math.isfinite(lookahead) and LOOKAHEAD_RANGE[0] <= lookahead <= LOOKAHEAD_RANGE[1]):
        raise JaxEnergyError(f"--lookahead {lookahead!r}: expected servoj's lookahead_time in "
                             f"[{LOOKAHEAD_RANGE[0]:g}, {LOOKAHEAD_RANGE[1]:g}] s")
    if not (math.isfinite(gain) and GAIN_RANGE[0] <= gain <= GAIN_RANGE[1]):
        raise JaxEnergyError(f"--gain {gain!r}: expected servoj's gain in [{GAIN_RANGE[0]:g}, {GAIN_RANGE[1]:g}]")


def export_text(traj: ControlTrajectory, fmt: str, out=None, source: str = "", lookahead: float = SERVOJ_LOOKAHEAD_S,
                gain: float = SERVOJ_GAIN) -> str:
    """The file text of ``traj`` in format ``fmt`` (:data:`FORMATS`; ros2: YAML or JSON by
    ``out``'s extension)."""
    if fmt == "csv":
        return csv_text(traj)
    if fmt == "urscript":
        check_servoj(lookahead, gain)
        return urscript_text(traj, source, lookahead, gain)
    if fmt == "ros2":
        return ros2_text(traj, ros2_format(out) if out is not None else "yaml", source)
    raise JaxEnergyError(f"--format {fmt!r}: expected one of {', '.join(FORMATS)}")


# ---------------------------------------------------------------------------------------
# An exported CSV, read back and re-simulated.


def read_csv(path, n_joints: int):
    """``(t, q, qd, qdd)`` of a CSV written by :func:`csv_text` (``#`` lines skipped).

    Raises:
      JaxEnergyError: one line naming the file, the line and what was expected.
    """
    path = os.fspath(path)
    head = ["t"] + [f"{k}{i + 1}" for k in ("q", "qd", "qdd") for i in range(n_joints)]
    try:
        with open(path, encoding="utf-8") as f:
            lines = f.read().splitlines()
    except OSError as e:
        raise JaxEnergyError(f"trajectory file {path!r}: {e.strerror or e}") from None
    except UnicodeDecodeError:
        raise JaxEnergyError(f"trajectory file {path!r}: not UTF-8 text: expected a CSV of jaxenergy export") from None
    body = [(i + 1, s) for i, s in enumerate(lines) if s.strip() and not s.lstrip().startswith("#")]
    if not body or [c.strip() for c in body[0][1].split(",")] != head:
        raise JaxEnergyError(f"trajectory file {path!r}: expected the header {','.join(head)} "
                             f"({n_joints} joints of the robot)")
    rows = []
    for lineno, s in body[1:]:
        cells = s.split(",")
        try:
            values = [float(c) for c in cells]
        except ValueError:
            values = []
        if len(values) != len(head) or not all(math.isfinite(v) for v in values):
            raise JaxEnergyError(f"trajectory file {path!r} line {lineno}: {describe(s, 50)}: expected {len(head)} "
                                 "finite numbers")
        rows.append(values)
    if len(rows) < 2:
        raise JaxEnergyError(f"trajectory file {path!r}: {len(rows)} samples: expected at least 2")
    a = np.asarray(rows)
    t = a[:, 0]
    if t[0] != 0.0 or not np.all(np.diff(t) > 0):
        raise JaxEnergyError(f"trajectory file {path!r}: t must start at 0 and increase strictly")
    n = n_joints
    return t, a[:, 1:1 + n], a[:, 1 + n:1 + 2 * n], a[:, 1 + 2 * n:]


def hermite5(t, q, qd, qdd, tq):
    """Quintic Hermite interpolation of samples (t, q, qd, qdd) at the times ``tq``: the
    (q, qd, qdd) of the C2 piecewise quintic that matches every sample's position, velocity
    and acceleration (the trajectory between two controller ticks)."""
    j = np.clip(np.searchsorted(t, tq, side="right") - 1, 0, t.size - 2)
    h = (t[j + 1] - t[j])[:, None]
    s = ((tq - t[j]) / h[:, 0])[:, None]
    p0, v0, a0 = q[j], qd[j] * h, qdd[j] * h**2
    p1, v1, a1 = q[j + 1], qd[j + 1] * h, qdd[j + 1] * h**2
    # coefficients of p(s) = sum c_k s^k on [0, 1] with p, p', p'' given at both ends
    c3 = 10 * (p1 - p0) - 6 * v0 - 4 * v1 - 1.5 * a0 + 0.5 * a1
    c4 = -15 * (p1 - p0) + 8 * v0 + 7 * v1 + 1.5 * a0 - a1
    c5 = 6 * (p1 - p0) - 3 * (v0 + v1) - 0.5 * (a0 - a1)
    pos = p0 + s * (v0 + s * (0.5 * a0 + s * (c3 + s * (c4 + s * c5))))
    vel = v0 + s * (a0 + s * (3 * c3 + s * (4 * c4 + s * 5 * c5)))
    acc = a0 + s * (6 * c3 + s * (12 * c4 + s * 20 * c5))
    return pos, vel / h, acc / h**2


# Joint speed [rad/s] below which the replay takes a joint as still for Coulomb friction's
# sign, when the file has it still too (jaxenergy.verify.REST_SPEED, float64).
REST_SPEED = 1e-8


@functools.partial(jax.jit, static_argnames=("options",))
def _drawn_series(robot: Robot, tau_link, qd, qdd, options: EnergyOptions = EnergyOptions()):
    return jax.vmap(lambda a, b, c: power_from_link(robot, a, b, c, options)[1])(tau_link, qd, qdd)


def verify_csv(path, robot: Robot, task: Task | None = None, model=None, kp=0.0, kd=0.0,
               options: EnergyOptions = EnergyOptions()) -> dict:
    """Re-simulate an exported joint trajectory in C MuJoCo and recompute its energy.

    Between the file's ticks the trajectory is the quintic Hermite interpolant of its
    positions, velocities and accelerations (:func:`hermite5`); the feedforward torque is
    MuJoCo's inverse dynamics (``mj_inverse``) of it at the RK4 stage times, applied from the
    file's first state with the rollout of :mod:`jaxenergy.simulate` (plus an optional PD on
    the file's trajectory), on a uniform grid of as many steps as the file has periods. The
    energy is our electrical model of the *simulated* motion under the *applied* torque, as
    :mod:`jaxenergy.verify` computes it (link torque = applied - armature qacc - damping qd).

    Args:
      path: CSV of ``jaxenergy export --format csv``.
      robot: the arm (its drive and electrical model; the MJCF of :mod:`jaxenergy.mjcf`
        unless ``model`` is given).
      task: optional; the tool point is then compared with the task's path at the same time.

    Returns:
      dict: samples, duration_s, energy_J (simulated), energy_file_J (the file's motion,
      inverse dynamics at its ticks), max_tracking_error_rad, max_velocity_error_rad_s,
      and with a task max_path_error_mm.
    """
    t, q, qd, qdd = read_csv(path, robot.n_joints)
    if task is not None and abs(float(task.duration) - t[-1]) > 1e-9 * max(1.0, t[-1]):
        raise JaxEnergyError(f"trajectory file {os.fspath(path)!r} lasts {t[-1]:g} s: expected the task's duration "
                             f"{float(task.duration):g} s")
    model = mj_model(robot) if model is None else model
    check_model(model, robot)
    n = robot.n_joints
    M = t.size - 1
    grid = np.linspace(0.0, t[-1], M + 1)
    h = t[-1] / M
    # plan samples and the RK4 stage times t0, mid, t1 of every step (one-sided: the
    # interpolant of the step itself, so a tick where qdd jumps is not crossed)
    gq, gqd, gqdd = hermite5(t, q, qd, qdd, grid)
    mid = 0.5 * (grid[:-1] + grid[1:])
    mq, mqd, mqdd = hermite5(t, q, qd, qdd, mid)
    tau_grid = mujoco_inverse_batch(model, gq, gqd, gqdd)
    tau_mid = mujoco_inverse_batch(model, mq, mqd, mqdd)
    stage = lambda a, b: np.stack([a[:-1], b, a[1:]], axis=1)  # noqa: E731
    planned = {"q": gq[None], "qd": gqd[None], "tau": tau_grid[None],
               "stage_q": stage(gq, mq)[None], "stage_qd": stage(gqd, mqd)[None]}
    seq, rec = stage_sequence(planned, stage(tau_grid, tau_mid)[None], 1)
    kp_a, kd_a = (np.broadcast_to(np.asarray(x, float), (n,)).copy() for x in (kp, kd))
    out = mujoco_rollout(model, seq, (gq[None, 0], gqd[None, 0]), np.array([h]), kp_a, kd_a, tool_site(model))
    sim = {k: v[0, rec] for k, v in out.items()}
    armature, damping = np.asarray(model.dof_armature), np.asarray(model.dof_damping)
    tau_link = sim["tau_applied"] - armature * sim["qacc"] - damping * sim["v"]
    still = (np.abs(sim["v"]) < REST_SPEED) & (np.abs(gqd) < REST_SPEED)
    v_model = np.where(still, gqd, sim["v"])
    drawn = np.asarray(_drawn_series(robot, jnp.asarray(tau_link), jnp.asarray(v_model), jnp.asarray(sim["qacc"]),
                                     options))
    energy = float(np.sum(0.5 * (drawn[1:] + drawn[:-1])) * h)
    # the file's own motion at its ticks (no simulation): inverse dynamics less the drive terms
    tau_file = mujoco_inverse_batch(model, q, qd, qdd) - armature * qdd - damping * qd
    drawn_file = np.asarray(_drawn_series(robot, jnp.asarray(tau_file), jnp.asarray(qd), jnp.asarray(qdd), options))
    energy_file = float(np.sum(0.5 * (drawn_file[1:] + drawn_file[:-1]) * np.diff(t)))
    res = {"file": os.fspath(path), "robot": robot.name, "samples": int(t.size), "duration_s": float(t[-1]),
           "rate_hz": float(M / t[-1]), "energy_J": energy, "energy_file_J": energy_file,
           "max_tracking_error_rad": float(np.max(np.abs(sim["q"] - gq))),
           "max_velocity_error_rad_s": float(np.max(np.abs(sim["v"] - gqd))),
           "kp": kp_a.tolist(), "kd": kd_a.tolist()}
    if task is not None:
        rpy = orientation(task, "none", ())
        p_task = np.asarray(jax.vmap(lambda ti: tool_pose(task, rpy, ti)[1])(jnp.asarray(grid)))
        res["task"] = task.name
        res["max_path_error_mm"] = float(1e3 * np.max(np.linalg.norm(sim["tool_p"] - p_task, axis=-1)))
    if not all(math.isfinite(v) for v in res.values() if isinstance(v, float)):
        raise JaxEnergyError(f"trajectory file {os.fspath(path)!r}: the simulation is not finite")
    return res


__all__ = ["FORMATS", "CONTROL_RATE_HZ", "UR_JOINT_NAMES", "SERVOJ_LOOKAHEAD_S", "SERVOJ_GAIN", "Motion",
           "read_motion", "control_rate", "tick_times", "samples_at", "plan_series", "feasibility", "ControlTrajectory",
           "joint_names", "control_trajectory", "tick_limits", "csv_text", "urscript_text", "ros2_message",
           "ros2_text", "ros2_format", "check_servoj", "export_text", "read_csv", "hermite5", "verify_csv"]
