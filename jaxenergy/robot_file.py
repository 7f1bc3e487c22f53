"""Any revolute serial arm from a model file (MJCF or URDF, through MuJoCo's own parser).

:func:`load_robot` compiles the file with ``mujoco.MjModel`` and turns its chain of hinge joints
into a :class:`jaxenergy.robot.Robot` in standard DH (drive data from a TOML beside it,
:func:`load_drive`); an arm with the UR geometry gets the closed-form IK, any other the numerical
one. The frame conventions: docs/internals.md. NumPy, ``mujoco`` and ``tomllib`` only.
"""

from __future__ import annotations

import dataclasses
import math
import os
import tomllib
import xml.etree.ElementTree as ET

import mujoco
import numpy as np

from jaxenergy.errors import RobotError
from jaxenergy.ik import validate_ur_geometry
from jaxenergy.robot import Robot, validate_robot
from jaxenergy.taskfile import format_value

# Axes closer than this (sine of the angle, or distance [m]) count as parallel / intersecting.
_GEOM_TOL = 1e-9
# Drive fields a drive TOML may give (a number for every joint or a list of n numbers).
DRIVE_FIELDS = ("gear_ratio", "motor_kt", "motor_kb", "motor_R", "motor_Jm", "motor_Tc", "motor_fv",
                "reducer_Tc", "reducer_Jr", "reducer_eta", "tau_peak", "tau_cont", "qd_max", "q_min", "q_max")
_REQUIRED = ("gear_ratio", "motor_kt", "motor_kb", "motor_R", "reducer_eta", "tau_peak", "tau_cont", "qd_max")
_DEFAULTS = {"motor_Tc": 0.0, "reducer_Tc": 0.0, "reducer_Jr": 0.0}
# Joints of an arm read from a file: both inverse kinematics (closed-form UR, numerical) are 6R.
N_JOINTS = 6


def mj_model_of(source) -> mujoco.MjModel:
    """``mujoco.MjModel`` of a path (``.xml`` MJCF or ``.urdf``) or an XML string."""
    if isinstance(source, mujoco.MjModel):
        return source
    text = os.fspath(source) if isinstance(source, os.PathLike) else source
    if not isinstance(text, str):
        raise RobotError(f"model {source!r}: expected a file path, an XML string or a mujoco.MjModel")
    try:
        if text.lstrip().startswith("<"):
            return mujoco.MjModel.from_xml_string(text)
        return mujoco.MjModel.from_xml_path(text)
    except ValueError as e:  # MuJoCo's parse and compile errors
        raise RobotError(f"model {text[:80]!r}: MuJoCo could not load it: {str(e).splitlines()[0]}") from None


def _chain(model: mujoco.MjModel):
    """Hinge joints in chain order and, per body, the index of the link it belongs to (-1: base)."""
    n = model.njnt
    if n < 1:
        raise RobotError(f"model {model.names[:40]!r}: no joints")
    for j in range(n):
        if model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE:
            raise RobotError(f"joint {j + 1} ({mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j)}): "
                             "expected a hinge (revolute) joint; only revolute serial arms are supported")
    bodies = [int(model.jnt_bodyid[j]) for j in range(n)]
    if len(set(bodies)) != n:
        raise RobotError("a body with several joints: expected one hinge per link")
    link_of = np.full(model.nbody, -1)
    for b in range(1, model.nbody):
        parent = int(model.body_parentid[b])
        link_of[b] = bodies.index(b) if b in bodies else link_of[parent]
    for j in range(1, n):
        if link_of[model.body_parentid[bodies[j]]] != j - 1:
            raise RobotError(f"joint {j + 1} does not follow joint {j} in the body tree: expected a serial chain "
                             "(joints in model order, each on a descendant of the previous one)")
    return bodies, link_of


def _frame_from_lines(o_prev, x_prev, z_prev, anchor, z):
    """Origin and axes (x, z) of DH frame i on the line (anchor, z), after frame i-1."""
    n = np.cross(z_prev, z)
    s = np.linalg.norm(n)
    w = anchor - o_prev
    if s < _GEOM_TOL:  # parallel: the perpendicular from o_{i-1} (d_i = 0)
        perp = w - (w @ z) * z
        dist = np.linalg.norm(perp)
        o = o_prev + perp
        x = perp / dist if dist > _GEOM_TOL else x_prev
    else:
        n = n / s
        # closest point of line (anchor, z) to line (o_prev, z_prev)
        # o_prev + t z_prev + a n = anchor + u z  ->  solve for (t, a, u)
        t, a, u = np.linalg.solve(np.stack([z_prev, n, -z], axis=1), w)
        o = anchor + u * z
        x = n
    if x @ x_prev < -_GEOM_TOL:  # keep x_i on the side of x_{i-1} (a perpendicular one stays z_{i-1} x z_i)
        x = -x
    return o, x, z


def _dh_of(F_prev, F):
    """(a, d, alpha, theta) of ``F_prev^-1 F = Rz(theta) Tz(d) Tx(a) Rx(alpha)``; checks conformity."""
    (R0, o0), (R1, o1) = F_prev, F
    R = R0.T @ R1
    p = R0.T @ (o1 - o0)
    theta = math.atan2(R[1, 0], R[0, 0])
    alpha = math.atan2(R[2, 1], R[2, 2])
    a = p[0] * math.cos(theta) + p[1] * math.sin(theta)
    err = max(abs(R[2, 0]), abs(p[0] * math.sin(theta) - p[1] * math.cos(theta)))
    if err > 1e-7:
        raise RobotError(f"DH construction failed (residual {err:.2e}): the joint axes are not a serial chain")
    return a, p[2], alpha, theta


def _link_inertials(model, data, link_of, n):
    """Per link: mass, COM (world) and inertia about the COM (world axes), welded bodies merged."""
    mass = np.zeros(n)
    first = np.zeros((n, 3))
    second = np.zeros((n, 3, 3))
    for b in range(1, model.nbody):
        i = link_of[b]
        if i < 0:
            continue
        m = float(model.body_mass[b])
        c = data.xipos[b].copy()
        Rb = data.ximat[b].reshape(3, 3)
        I = Rb @ np.diag(model.body_inertia[b]) @ Rb.T
        mass[i] += m
        first[i] += m * c
        # inertia about the world origin: I_c + m (|c|^2 1 - c c^T)
        second[i] += I + m * ((c @ c) * np.eye(3) - np.outer(c, c))
    if np.any(mass <= 0):
        raise RobotError(f"link masses {mass.tolist()}: expected every link to have a mass > 0")
    com = first / mass[:, None]
    inertia = np.stack([second[i] - mass[i] * ((com[i] @ com[i]) * np.eye(3) - np.outer(com[i], com[i]))
                        for i in range(n)])
    return mass, com, inertia


# Names of a chain's fixed end frame taken as the TCP, in order of preference (ROS-Industrial:
# "tool0" is the tool flange's frame, "flange" the mounting face; REP 199).
TCP_FRAMES = ("tool0", "flange")


def _rpy_matrix(rpy) -> np.ndarray:
    """URDF ``rpy``: ``Rz(yaw) Ry(pitch) Rx(roll)`` (fixed axes x, y, z)."""
    (cr, sr), (cp, sp), (cy, sy) = ((math.cos(a), math.sin(a)) for a in rpy)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def _pick_end(children: dict, start):
    """The fixed end frame below ``start`` in a tree ``children[node] -> [(child, payload)]``:
    the first of :data:`TCP_FRAMES` found, else the leaf of an unbranched fixed chain; the
    path as a list of payloads, or None."""
    paths, stack = {}, [(start, [])]
    while stack:
        node, path = stack.pop()
        paths[node] = path
        stack.extend((c, path + [x]) for c, x in children.get(node, ()))
    for name in TCP_FRAMES:
        if name in paths and paths[name]:
            return paths[name]
    leaves = [n for n in paths if n != start and not children.get(n)]
    return paths[leaves[0]] if len(leaves) == 1 else None


def urdf_fixed_end(text: str):
    """The fixed frame a URDF chain ends in (``tool0``, ``flange``; the leaf of an unbranched
    chain of fixed joints after the last moving joint), as (R (3, 3), p (3,)) in the last
    moving link's frame; None if there is none. (MuJoCo fuses fixed links into their parent.)"""
    try:
        root = ET.fromstring(text)
    except ET.ParseError:
        return None
    if root.tag != "robot":
        return None
    fixed, last = {}, None
    for j in root.iter("joint"):
        parent, child = j.find("parent"), j.find("child")
        if parent is None or child is None:
            continue
        if j.get("type") == "fixed":
            o = j.find("origin")
            xyz = [float(v) for v in (o.get("xyz", "0 0 0") if o is not None else "0 0 0").split()]
            rpy = [float(v) for v in (o.get("rpy", "0 0 0") if o is not None else "0 0 0").split()]
            fixed.setdefault(parent.get("link"), []).append((child.get("link"), (xyz, rpy)))
        elif j.get("type") in ("revolute", "continuous"):
            last = child.get("link")
    path = None if last is None else _pick_end(fixed, last)
    if not path:
        return None
    R, p = np.eye(3), np.zeros(3)
    for xyz, rpy in path:
        p, R = p + R @ np.asarray(xyz, float), R @ _rpy_matrix(rpy)
    return R, p


def _mjcf_fixed_end(model, last_body):
    """Body id of the jointless end frame below ``last_body`` (as :func:`urdf_fixed_end`), or None."""
    name = lambda b: mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) or f"#{b}"  # noqa: E731
    tree = {}
    for b in range(1, model.nbody):
        if model.body_jntnum[b] == 0:
            tree.setdefault(name(int(model.body_parentid[b])), []).append((name(b), b))
    path = _pick_end(tree, name(last_body))
    return path[-1] if path else None


def _site_frame(model, data, tool_site, last_body, fixed_end=None):
    site = "tool" if tool_site is None else tool_site
    sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site)
    if sid < 0 and tool_site is not None:
        raise RobotError(f"tool_site {tool_site!r}: no such site in the model")
    if sid >= 0:
        return data.site_xmat[sid].reshape(3, 3).copy(), data.site_xpos[sid].copy()
    R_b, p_b = data.xmat[last_body].reshape(3, 3).copy(), data.xpos[last_body].copy()
    if fixed_end is not None:  # a URDF's fixed end frame, in the last link's frame
        R_e, p_e = fixed_end
        return R_b @ R_e, p_b + R_b @ p_e
    end = _mjcf_fixed_end(model, last_body)
    if end is not None:
        return data.xmat[end].reshape(3, 3).copy(), data.xpos[end].copy()
    return R_b, p_b


def _flange_and_tcp(R_tool, axis):
    """The flange frame's axes (z along the last joint axis, x nearest the TCP's) and the TCP's
    rotation in it (None when the TCP's z is the axis already)."""
    if np.linalg.norm(np.cross(R_tool[:, 2], axis)) <= 1e-9 and R_tool[:, 2] @ axis > 0:
        return R_tool, None
    for v in (R_tool[:, 0], R_tool[:, 1], R_tool[:, 2]):
        x = v - (v @ axis) * axis
        if np.linalg.norm(x) > 1e-6:
            break
    x = x / np.linalg.norm(x)
    R_n = np.stack([x, np.cross(axis, x), axis], axis=1)
    return R_n, R_n.T @ R_tool


def kinematics_from_model(model: mujoco.MjModel, tool_site: str | None = None, fixed_end=None) -> dict:
    """DH parameters, tool offset, link inertials (DH frames), gravity, armature and damping.

    The TCP: the site ``tool_site`` (default ``"tool"``), else the chain's fixed end frame
    (``fixed_end``, a URDF's (:func:`urdf_fixed_end`), or a jointless end body of an MJCF:
    ``tool0``, ``flange``, the leaf of an unbranched chain), else the last link's body frame.
    A TCP whose z is not the last joint axis gives ``tool_rotation`` (its axes in the flange
    frame, whose z is the axis); else ``tool_rotation`` is None.

    Returns:
      dict of NumPy arrays: dh_a, dh_d, dh_alpha, dh_theta (n,), tool_offset (3,), tool_rotation
      (3, 3) or None, mass (n,),
      com (n, 3), inertia (n, 3, 3), gravity (3,), armature (n,), damping (n,), q_min, q_max
      (n,) (the joint ranges where limited, else +/- 2 pi).
    """
    bodies, link_of = _chain(model)
    n = len(bodies)
    data = mujoco.MjData(model)
    data.qpos[:] = 0.0
    mujoco.mj_kinematics(model, data)
    axes = [data.xaxis[j] / np.linalg.norm(data.xaxis[j]) for j in range(n)]
    anchors = [data.xanchor[j].copy() for j in range(n)]
    if np.linalg.norm(axes[0] - [0, 0, 1]) > 1e-9 or np.linalg.norm(anchors[0][:2]) > 1e-9:
        raise RobotError(f"joint 1 turns about {axes[0].tolist()} through {anchors[0].tolist()}: expected the "
                         "world +z axis through the origin (put the arm's base at the world origin)")
    R_tool, p_tool = _site_frame(model, data, tool_site, bodies[-1], fixed_end)
    R_tool, tool_rotation = _flange_and_tcp(R_tool, axes[-1])
    frames = [(np.eye(3), np.zeros(3))]
    o, x, z = np.zeros(3), np.array([1.0, 0.0, 0.0]), axes[0]
    for i in range(1, n):
        o, x, z = _frame_from_lines(o, x, z, anchors[i], axes[i])
        frames.append((np.stack([x, np.cross(z, x), z], axis=1), o))
    # flange frame n: z along the last axis, x the tool site's, origin at the site's height on the axis
    z_last, o_last = axes[-1], frames[-1][1]
    o_n = o_last + ((p_tool - o_last) @ z_last) * z_last
    frames.append((R_tool, o_n))
    dh = np.array([_dh_of(frames[i], frames[i + 1]) for i in range(n)])
    mass, com_w, inertia_w = _link_inertials(model, data, link_of, n)
    com = np.stack([frames[i + 1][0].T @ (com_w[i] - frames[i + 1][1]) for i in range(n)])
    inertia = np.stack([frames[i + 1][0].T @ inertia_w[i] @ frames[i + 1][0] for i in range(n)])
    inertia = 0.5 * (inertia + np.swapaxes(inertia, 1, 2))
    dofs = [int(model.jnt_dofadr[j]) for j in range(n)]
    limited = np.asarray(model.jnt_limited[:n], bool)
    rng = np.asarray(model.jnt_range[:n], float)
    return dict(
        dh_a=dh[:, 0], dh_d=dh[:, 1], dh_alpha=dh[:, 2], dh_theta=dh[:, 3],
        tool_offset=R_tool.T @ (p_tool - o_n), tool_rotation=tool_rotation, mass=mass, com=com, inertia=inertia,
        gravity=np.asarray(model.opt.gravity, float).copy(),
        armature=np.asarray(model.dof_armature[dofs], float), damping=np.asarray(model.dof_damping[dofs], float),
        q_min=np.where(limited, rng[:, 0], -2 * math.pi), q_max=np.where(limited, rng[:, 1], 2 * math.pi),
    )


# Drive values: what each key holds and the range it must lie in (the task file's rules: a number,
# not a bool, string, table or date; finite; in range), as in jaxenergy.robot.validate_robot.
_UNITS = {"gear_ratio": "", "motor_kt": " [Nm/A]", "motor_kb": " [V s/rad]", "motor_R": " [ohm]",
          "motor_Jm": " [kg m^2]", "motor_Tc": " [Nm]", "motor_fv": " [Nm s/rad]", "reducer_Tc": " [Nm]",
          "reducer_Jr": " [kg m^2]", "reducer_eta": "", "tau_peak": " [Nm]", "tau_cont": " [Nm]",
          "qd_max": " [rad/s]", "q_min": " [rad]", "q_max": " [rad]"}
_POSITIVE = ("gear_ratio", "motor_kt", "tau_peak", "tau_cont", "qd_max")


def _range(key: str):
    """(text, test) of the range a drive value must lie in."""
    if key == "reducer_eta":
        return "in (0, 1]", lambda x: 0.0 < x <= 1.0
    if key in _POSITIVE:
        return "> 0", lambda x: x > 0.0
    if key in ("q_min", "q_max"):
        return "finite", lambda x: True
    return ">= 0", lambda x: x >= 0.0


def check_drive(table: dict, n: int, where: str = "drive") -> dict:
    """Drive fields (a TOML ``[drive]`` table or a dict) validated and broadcast to ``(n,)`` arrays.

    Each value is a number or a list of ``n`` numbers: not a bool, string, table or date;
    finite; in its range (``gear_ratio``, ``motor_kt``, ``tau_peak``, ``tau_cont``, ``qd_max``
    > 0; ``reducer_eta`` in (0, 1]; the other drive terms >= 0; ``q_min < q_max`` per joint).
    Joints are counted from 1. Raises a one-line :class:`RobotError` naming ``where`` (the file),
    the key, the joint and the value.
    """
    out = {}
    for key, value in table.items():
        if key == "name":
            continue
        if key not in DRIVE_FIELDS:
            raise RobotError(f"{where}: unknown key {key!r}, expected one of {', '.join(DRIVE_FIELDS)}")
        text, in_range = _range(key)
        what = f"a number{_UNITS[key]} {text}"
        expected = f"expected {what} or a list of {n} numbers (one per joint)"
        if hasattr(value, "__array__") and not isinstance(value, (bool, int, float, str)):
            arr_in = np.asarray(value)
            if arr_in.ndim <= 1 and arr_in.dtype.kind in "iuf":
                value = arr_in.tolist()
        if isinstance(value, (list, tuple)):
            if len(value) != n:
                raise RobotError(f"{where}: {key} = {format_value(value)}: {expected}")
            items = list(value)
        else:
            items = None
        arr = np.empty(n)
        for j, x in enumerate(items if items is not None else [value] * n):
            label = f"{key} = " if items is None else f"{key}[{j + 1}] (joint {j + 1}) = "
            if isinstance(x, np.generic) and not isinstance(x, np.bool_):
                x = x.item()
            if not isinstance(x, (int, float)) or isinstance(x, bool):
                raise RobotError(f"{where}: {label}{format_value(x)}: "
                                 + (f"expected {what}" if items is not None else expected))
            try:
                f = float(x)
            except OverflowError:
                f = math.inf
            if not math.isfinite(f):
                raise RobotError(f"{where}: {label}{format_value(x)}: expected {what} (a finite number, not nan or inf)")
            if not in_range(f):
                raise RobotError(f"{where}: {label}{format_value(x)}: expected {what}")
            arr[j] = f
        out[key] = arr
    if "q_min" in out and "q_max" in out:
        for j in range(n):
            if not out["q_min"][j] < out["q_max"][j]:
                raise RobotError(f"{where}: q_min[{j + 1}] (joint {j + 1}) = {float(out['q_min'][j])!r}: expected below "
                                 f"q_max[{j + 1}] = {float(out['q_max'][j])!r}")
    return out


def load_drive(path, n: int) -> dict:
    """Drive data from a TOML file: ``[drive]`` keys of :data:`DRIVE_FIELDS`, each a number
    (every joint) or a list of ``n`` numbers; SI units, motor side as :class:`Robot`; validated
    by :func:`check_drive`.

    ``motor_Jm`` and ``motor_fv`` may be left out where the model gives them: they are then taken
    from the model's joint ``armature = (J_m + J_r) n^2`` and ``damping = f_v n^2``
    (:mod:`jaxenergy.mjcf`'s mapping). A URDF has no armature: its drive file gives ``motor_Jm``
    (:func:`load_robot` says so otherwise); ``<dynamics damping>`` gives ``motor_fv``.
    """
    path = os.fspath(path)
    try:
        with open(path, "rb") as f:
            doc = tomllib.load(f)
    except OSError as e:
        raise RobotError(f"drive file {path!r}: {e.strerror or e}") from None
    except tomllib.TOMLDecodeError as e:
        raise RobotError(f"drive file {path!r}: not valid TOML ({e})") from None
    where = f"drive file {path!r}"
    if "drive" in doc:
        unknown = [k for k in doc if k not in ("drive", "name")]
        if unknown:
            raise RobotError(f"{where}: unknown key or table {unknown[0]!r} beside [drive]: expected only [drive]")
        table = doc["drive"]
        if not isinstance(table, dict):
            raise RobotError(f"{where}: drive = {format_value(table)}: expected the table [drive]")
        where += ": [drive]"
    else:  # the keys at the top level
        table = doc
    out = check_drive(table, n, where)
    missing = [k for k in _REQUIRED if k not in out]
    if missing:
        raise RobotError(f"{where}: missing {', '.join(missing)}")
    return out


def drive_path(model_path) -> str:
    """The drive file beside a model file: the same name with ``.toml`` (``arm.xml`` -> ``arm.toml``)."""
    root, _ = os.path.splitext(os.fspath(model_path))
    return root + ".toml"


def load_robot(source, drive=None, *, tool_site: str | None = None, name: str | None = None) -> Robot:
    """A :class:`Robot` from an MJCF/URDF file (or XML string, or ``MjModel``) and a drive TOML.

    Args:
      source: model file path (``.xml``, ``.urdf``), an XML string or a ``mujoco.MjModel``.
      drive: drive TOML path (:func:`load_drive`), a dict of its fields, or None for the file
        beside ``source`` (:func:`drive_path`).
      tool_site: the site that is the tool frame (default ``"tool"``, else the last link's body).
      name: the robot's name (default: the model's name).

    Raises:
      RobotError: a model that is not a revolute serial chain with joint 1 on the world z
        axis and the tool z along the last joint, or drive data that fail validation.
    """
    model = mj_model_of(source)
    label = _model_label(source, model)
    if model.njnt != N_JOINTS:  # before any tool-axis or drive check: nothing else can fix this
        raise RobotError(f"{label}: {model.njnt} joints: jaxenergy needs {N_JOINTS} joints (its inverse kinematics, "
                         "closed-form UR or numerical, is for 6R arms)")
    kin = kinematics_from_model(model, tool_site, _urdf_end_of(source))
    n = len(kin["mass"])
    if drive is None:
        if not isinstance(source, (str, os.PathLike)) or os.fspath(source).lstrip().startswith("<"):
            raise RobotError("drive: expected a drive TOML path or dict for a model given as XML text or MjModel")
        drive = drive_path(source)
    if isinstance(drive, dict):
        drv = check_drive(drive, n, "drive")
        missing = [k for k in _REQUIRED if k not in drv]
        if missing:
            raise RobotError(f"drive: missing {', '.join(missing)}")
        where = "drive"
    else:
        drv = load_drive(drive, n)
        where = f"drive file {os.fspath(drive)!r}"
    for k, v in _DEFAULTS.items():
        drv.setdefault(k, np.full(n, v))
    gear = drv["gear_ratio"]
    if "motor_Jm" not in drv:
        # armature = (J_m + J_r) n^2; a URDF has no armature (0): the drive file must say J_m
        jm = kin["armature"] / gear**2 - drv["reducer_Jr"]
        for j in range(n):
            if kin["armature"][j] <= 0 or jm[j] < 0:
                raise RobotError(
                    f"{where}: motor_Jm missing and the model's joint {j + 1} armature = {float(kin['armature'][j])!r} "
                    + ("(none given; a URDF has no armature)" if kin["armature"][j] <= 0 else
                       f"is below reducer_Jr n^2 = {float(drv['reducer_Jr'][j] * gear[j] ** 2)!r}")
                    + ": expected motor_Jm [kg m^2] (rotor inertia) in the drive file, or the model's "
                    "armature = (J_m + J_r) n^2")
        drv["motor_Jm"] = jm
    if "motor_fv" not in drv:
        drv["motor_fv"] = kin["damping"] / gear**2
    drv.setdefault("q_min", kin["q_min"])
    drv.setdefault("q_max", kin["q_max"])
    model_name = bytes(model.names).split(b"\x00")[0].decode() if model.nnames else None
    robot = Robot(
        dh_a=kin["dh_a"], dh_d=kin["dh_d"], dh_alpha=kin["dh_alpha"], dh_theta=kin["dh_theta"],
        mass=kin["mass"], com=kin["com"], inertia=kin["inertia"], gravity=kin["gravity"],
        tool_offset=kin["tool_offset"], **{k: drv[k] for k in DRIVE_FIELDS},
        name=name or model_name or "robot", ik="numeric", tool_rotation=kin["tool_rotation"])
    robot = _snap_ur(robot)
    validate_robot(robot)
    return robot


def _model_label(source, model) -> str:
    if isinstance(source, (str, os.PathLike)) and not os.fspath(source).lstrip().startswith("<"):
        return f"model {os.fspath(source)!r}"
    name = bytes(model.names).split(b"\x00")[0].decode() if model.nnames else ""
    return f"model {name!r}" if name else "model"


def _urdf_end_of(source):
    """:func:`urdf_fixed_end` of a URDF path or text (None for MJCF, an MjModel or no end frame)."""
    if isinstance(source, (str, os.PathLike)):
        text = os.fspath(source)
        if not text.lstrip().startswith("<"):
            if not text.lower().endswith(".urdf"):
                return None
            try:
                with open(text, encoding="utf-8") as f:
                    text = f.read()
            except (OSError, UnicodeDecodeError):
                return None
        return urdf_fixed_end(text)
    return None


def _snap_ur(robot: Robot) -> Robot:
    """The UR geometry's exact zeros and right angles where the model has them to 1e-9; ``ik="ur"``."""
    try:
        validate_ur_geometry(robot, atol=1e-9)
    except RobotError:
        return robot
    a, d = np.asarray(robot.dh_a).copy(), np.asarray(robot.dh_d).copy()
    a[[0, 3, 4, 5]] = 0.0
    d[[1, 2]] = 0.0
    alpha = np.array([math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0])
    return dataclasses.replace(robot, dh_a=a, dh_d=d, dh_alpha=alpha, ik="ur")


def drive_toml(robot: Robot) -> str:
    """The drive fields of ``robot`` as a drive TOML document (:func:`load_drive` reads it back)."""
    lines = [f"# drive data of {robot.name} (jaxenergy.robot_file.load_drive)", "[drive]"]
    for k in DRIVE_FIELDS:
        lines.append(f"{k} = [{', '.join(repr(float(x)) for x in np.asarray(getattr(robot, k)))}]")
    return "\n".join(lines) + "\n"


__all__ = ["DRIVE_FIELDS", "N_JOINTS", "check_drive", "drive_path", "drive_toml", "kinematics_from_model",
           "load_drive", "load_robot", "mj_model_of"]
