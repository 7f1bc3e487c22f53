"""Rigid-body inverse dynamics of the links (recursive Newton-Euler in DH frames).

The recursion follows Siciliano et al., *Robotics: Modelling, Planning and Control*
(2010), Sec. 7.5, Eqs. 7.107-7.111, with every quantity of link i expressed in DH frame i.
It returns the *link* torques (the ``M q'' + C + G`` part of Eq. 1); rotor inertia, gears,
friction and efficiency are added on the motor side by :mod:`jaxenergy.drive`.

One sample per function; written on tuples of scalars (:mod:`jaxenergy._algebra`) so that
under ``jax.vmap`` the whole recursion is elementwise.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxenergy import _algebra as A
from jaxenergy.kinematics import dh_transform_cs, link_frames
from jaxenergy.robot import Robot


def rnea(robot: Robot, q, qd, qdd, *, gravity: bool = True):
    """Joint torques of the rigid links for a motion state (Eq. 1 without drive terms).

    Args:
      robot: parameters.
      q: (n,) joint angles [rad].
      qd: (n,) joint velocities [rad/s].
      qdd: (n,) joint accelerations [rad/s^2].
      gravity: include ``robot.gravity`` (base frame).

    Returns:
      tau: (n,) joint-side torques [Nm] = M(q) qdd + C(q, qd) + G(q).
    """
    return jnp.stack(rnea_tuple(robot, q, qd, qdd, gravity=gravity))


def rnea_tuple(robot: Robot, q, qd, qdd, *, gravity: bool = True):
    """:func:`rnea` returning an n-tuple of scalar torques [Nm].

    ``q, qd, qdd`` may be (n,) arrays or n-tuples of scalars. The pipeline uses this form so
    that no (n,) array is built between the kinematics and the energy: under ``vmap`` XLA
    then fuses the whole per-sample computation into one loop (docs/performance.md).
    """
    # A.cis: each (cos, sin) is computed once even when XLA splits the batched recursion into
    # one fused loop per output torque (docs/performance.md)
    theta = [robot.dh_theta[i] + q[i] for i in range(robot.n_joints)]
    return rnea_cs(robot, [A.cis(x) for x in theta], qd, qdd, gravity=gravity)


def rnea_cs(robot: Robot, cs, qd, qdd, *, gravity: bool = True):
    """:func:`rnea_tuple` from ``cs[i] = (cos, sin)`` of the DH angle ``dh_theta_i + q_i``.

    The joint angles enter the recursion only through these pairs; the pipeline gets them
    from the inverse kinematics without any trigonometric call (docs/performance.md).
    """
    return rnea_cs_values(robot, cs, qd, qdd, gravity=gravity).tau


class RneaValues(NamedTuple):
    """Every per-link value of one RNEA call (n-lists, link i in DH frame i), as
    :func:`rnea_cs_values` returns them; the hand-written adjoint (:mod:`jaxenergy.adjoint`)
    reads them in its reverse sweep."""

    consts: list  # (R_{i-1,i}, r_{i-1,i}^i, r_Ci, I_i, z_{i-1}^i, cos alpha_i, sin alpha_i)
    w: list       # angular velocity of link i
    wd: list      # angular acceleration
    acc_c: list   # linear acceleration of COM i
    w_prev: list  # w_{i-1} (frame i-1), with w_{-1} = 0
    wd_prev: list
    acc_prev: list
    f: list       # force on link i from link i-1
    mu: list      # moment
    f_in: list    # R_{i+1} f_{i+1} (frame i)
    tau: tuple    # the n link torques [Nm]


def rnea_cs_values(p, cs, qd, qdd, *, gravity: bool = True, keep=A.keep) -> RneaValues:
    """The recursion of :func:`rnea_cs` with every per-link value (one implementation for both).

    ``p``: a :class:`~jaxenergy.robot.Robot` or anything with its ``dh_a, dh_d, dh_alpha, mass,
    com, inertia, gravity`` leaves (:class:`jaxenergy.adjoint.LinkParams`). ``keep``: what marks
    the values stored once in derivative passes (:func:`jaxenergy._algebra.keep`, the identity
    in value); the adjoint, which recomputes the recursion, passes the plain identity.
    """
    n = len(cs)
    # stored once in derivative passes: inputs, per-link recursion values and torques
    cs, qd, qdd = keep(tuple(cs)), keep(tuple(qd)), keep(tuple(qdd))
    zero = jnp.zeros_like(cs[0][0] * qd[0] * qdd[0] * p.mass[0])
    # Link-fixed data in frame i: rotation R_{i-1,i}, r_{i-1,i}^i = (a, d sin(alpha), d cos(alpha)).
    consts = []
    for i in range(n):
        R, _ = dh_transform_cs(p.dh_a[i], p.dh_d[i], p.dh_alpha[i], cs[i][0], cs[i][1])
        ca, sa = A.cis(p.dh_alpha[i])  # computed once per call, not per fused sample
        r = keep((p.dh_a[i] + zero, p.dh_d[i] * sa + zero, p.dh_d[i] * ca + zero))
        axis = keep((zero, sa + zero, ca + zero))  # z_{i-1} in frame i = R_i^T z0
        consts.append((keep(R), r, A.vec(p.com[i]), A.mat(p.inertia[i]), axis, ca, sa))

    # Forward recursion: angular velocity/acceleration, linear acceleration of origin and COM.
    z3 = (zero, zero, zero)
    w, wd = z3, z3
    acc = A.neg(A.vec(p.gravity)) if gravity else z3  # a_0 = -g
    fw = dict(w=[], wd=[], acc_c=[], w_prev=[], wd_prev=[], acc_prev=[])
    for i in range(n):
        R, r, rc = consts[i][:3]
        fw["w_prev"].append(w)
        fw["wd_prev"].append(wd)
        fw["acc_prev"].append(acc)
        # w_i = R_i^T (w_{i-1} + qd_i z0)                                 (7.107)
        w_new = A.matTvec(R, (w[0], w[1], w[2] + qd[i]))
        # wd_i = R_i^T (wd_{i-1} + qdd_i z0 + qd_i w_{i-1} x z0)           (7.108)
        wd_new = A.matTvec(R, (wd[0] + qd[i] * w[1], wd[1] - qd[i] * w[0], wd[2] + qdd[i]))
        # a_i = R_i^T a_{i-1} + wd_i x r_i + w_i x (w_i x r_i)             (7.109)
        acc = A.add(A.add(A.matTvec(R, acc), A.cross(wd_new, r)), A.cross(w_new, A.cross(w_new, r)))
        # a_Ci = a_i + wd_i x r_Ci + w_i x (w_i x r_Ci)                     (7.110)
        fw["acc_c"].append(keep(A.add(A.add(acc, A.cross(wd_new, rc)), A.cross(w_new, A.cross(w_new, rc)))))
        w, wd, acc = keep(w_new), keep(wd_new), keep(acc)
        fw["w"].append(w)
        fw["wd"].append(wd)

    # Backward recursion: forces and moments.                              (7.111)
    f_l, mu_l, fin_l, tau = [None] * n, [None] * n, [None] * n, [None] * n
    f_next, mu_next = z3, z3
    for i in reversed(range(n)):
        if i == n - 1:
            f_in, mu_in = z3, z3
        else:
            R_next = consts[i + 1][0]
            f_in, mu_in = A.matvec(R_next, f_next), A.matvec(R_next, mu_next)
        _, r, rc, I, axis, _, _ = consts[i]
        wi, wdi = fw["w"][i], fw["wd"][i]
        f = A.add(f_in, A.scale(p.mass[i], fw["acc_c"][i]))
        mu = A.add(
            A.add(A.neg(A.cross(f, A.add(r, rc))), mu_in),
            A.add(A.cross(f_in, rc), A.add(A.matvec(I, wdi), A.cross(wi, A.matvec(I, wi)))),
        )
        f, mu = keep(f), keep(mu)
        f_l[i], mu_l[i], fin_l[i] = f, mu, f_in
        tau[i] = A.dot(mu, axis)
        f_next, mu_next = f, mu
    return RneaValues(consts, fw["w"], fw["wd"], fw["acc_c"], fw["w_prev"], fw["wd_prev"], fw["acc_prev"],
                      f_l, mu_l, fin_l, keep(tuple(tau)))


def gravity_torque(robot: Robot, q):
    """Gravity torques G(q) [Nm], (n,)."""
    z = jnp.zeros_like(q)
    return rnea(robot, q, z, z)


def mass_matrix(robot: Robot, q):
    """Joint-space mass matrix of the links, M(q): (n, n) [kg m^2].

    Exact: the Jacobian of the (linear in qdd) RNEA without gravity and velocity terms.
    Rotor and reducer inertia are not included (see :func:`jaxenergy.drive.reflected_inertia`).
    """
    z = jnp.zeros_like(q)
    return jax.jacfwd(lambda a: rnea(robot, q, z, a, gravity=False))(z)


def kinetic_energy(robot: Robot, q, qd):
    """Kinetic energy of the links, 0.5 qd^T M(q) qd [J]."""
    z = jnp.zeros_like(q)
    # qd^T M qd = qd . rnea(q, 0, qd) without gravity
    return 0.5 * jnp.dot(qd, rnea(robot, q, z, qd, gravity=False))


def potential_energy(robot: Robot, q):
    """Gravitational potential energy of the links, -sum_i m_i g . p_Ci [J]."""
    total = jnp.zeros_like(q[0] * robot.mass[0])
    g = A.vec(robot.gravity)
    for i, (R, p) in enumerate(link_frames(robot, q)):
        p_com = A.add(p, A.matvec(R, A.vec(robot.com[i])))
        total = total - robot.mass[i] * A.dot(g, p_com)
    return total
