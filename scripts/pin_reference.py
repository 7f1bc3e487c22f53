"""Pinocchio model of a jaxenergy ``Robot``, for the benchmark's anchors and its energy check.

The same construction as ``tests/references.py`` (kept there unchanged for the tests; the two
are compared by ``tests/test_bench_script.py``), without MuJoCo or any jaxenergy import, so
that ``scripts/bench.py`` can use it on a machine with Pinocchio but no MuJoCo:

Joint i is a ``JointModelRZ`` whose frame is DH frame ``i-1`` turned by ``q_i`` (its axis is
z_{i-1}). With ``T_{i-1,i} = Rz(q_i) C_i``, ``C_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``,
joint ``i+1`` is placed in joint ``i``'s frame at ``C_i`` (joint 1 at the base). Link i (given
in DH frame i) is appended to joint i with COM ``p_Ci + R_Ci com_i`` and inertia
``R_Ci I_i R_Ci^T``. Frames ``frame{i}`` (DH frame i) and ``tool`` (flange frame moved to the
tool point) are operational frames.

Only the robot's array fields are read (``dh_*``, ``mass``, ``com``, ``inertia``, ``gravity``,
``tool_offset``, ``q_min``, ``q_max``, ``name``); everything is numpy float64.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin


def _f64(x) -> np.ndarray:
    return np.asarray(x, dtype=np.float64)


def dh_fixed(robot, i: int) -> pin.SE3:
    """Constant part of the DH transform, ``C_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``."""
    def rot(axis, angle):
        return pin.SE3(pin.utils.rotate(axis, float(angle)), np.zeros(3))

    def trans(v):
        return pin.SE3(np.eye(3), _f64(v))

    return (rot("z", _f64(robot.dh_theta)[i]) * trans([0.0, 0.0, _f64(robot.dh_d)[i]])
            * trans([_f64(robot.dh_a)[i], 0.0, 0.0]) * rot("x", _f64(robot.dh_alpha)[i]))


def pin_model(robot) -> pin.Model:
    """A fresh Pinocchio model of ``robot`` (revolute z joints on the DH frames)."""
    n = len(_f64(robot.dh_a))
    model = pin.Model()
    model.name = str(getattr(robot, "name", "robot"))
    parent = 0  # universe
    for i in range(n):
        placement = pin.SE3.Identity() if i == 0 else dh_fixed(robot, i - 1)
        jid = model.addJoint(parent, pin.JointModelRZ(), placement, f"joint{i + 1}")
        C = dh_fixed(robot, i)
        inertia_dh = pin.Inertia(float(_f64(robot.mass)[i]), _f64(robot.com)[i], _f64(robot.inertia)[i])
        model.appendBodyToJoint(jid, C.act(inertia_dh), pin.SE3.Identity())
        jframe = model.addJointFrame(jid, -1)
        model.addBodyFrame(f"link{i + 1}", jid, pin.SE3.Identity(), jframe)
        model.addFrame(pin.Frame(f"frame{i + 1}", jid, jframe, C, pin.FrameType.OP_FRAME))
        parent = jid
    tool = dh_fixed(robot, n - 1) * pin.SE3(np.eye(3), _f64(robot.tool_offset))
    model.addFrame(pin.Frame("tool", parent, model.getFrameId(f"joint{n}"), tool, pin.FrameType.OP_FRAME))
    model.gravity = pin.Motion(_f64(robot.gravity), np.zeros(3))
    model.lowerPositionLimit = _f64(robot.q_min)
    model.upperPositionLimit = _f64(robot.q_max)
    return model


def rnea_series(model: pin.Model, q, qd, qdd) -> np.ndarray:
    """``pin.rnea`` of every row of (N, n) q, qd, qdd: link torques (N, n) [Nm], gravity included."""
    data = model.createData()
    q, qd, qdd = (np.ascontiguousarray(_f64(x)) for x in (q, qd, qdd))
    return np.stack([np.array(pin.rnea(model, data, a, b, c)) for a, b, c in zip(q, qd, qdd)])


def tool_poses(model: pin.Model, q):
    """Tool frame poses of every row of (N, n) q: rotations (N, 3, 3), positions (N, 3) [m]."""
    data = model.createData()
    fid = model.getFrameId("tool")
    rots, pos = [], []
    for a in np.ascontiguousarray(_f64(q)):
        pin.framesForwardKinematics(model, data, a)
        rots.append(data.oMf[fid].rotation.copy())
        pos.append(data.oMf[fid].translation.copy())
    return np.stack(rots), np.stack(pos)
