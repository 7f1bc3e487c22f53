"""Rigid-body inverse dynamics of the links (recursive Newton-Euler in DH frames).

The recursion follows Siciliano et al., *Robotics: Modelling, Planning and Control*
(2010), Sec. 7.5, Eqs. 7.107-7.111, with every quantity of link i expressed in DH frame i.
It returns the *link* torques (the ``M q'' + C + G`` part of Eq. 1); rotor inertia, gears,
friction and efficiency are added on the motor side by :mod:`jaxenergy.drive`.

One sample per function; written on tuples of scalars (:mod:`jaxenergy._algebra`) so that
under ``jax.vmap`` the whole recursion is elementwise.
"""

from __future__ import annotations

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
    from the inverse kinematics without any trigonometric call (docs/performance.md). The
    recursion's inputs, per-link values and torques pass through :func:`jaxenergy._algebra.keep`
    (the identity in value): derivative passes store them once instead of recomputing them.
    """
    keep = A.keep
    n = len(cs)
    cs, qd, qdd = keep(tuple(cs)), keep(tuple(qd)), keep(tuple(qdd))
    zero = jnp.zeros_like(cs[0][0] * qd[0] * qdd[0] * robot.mass[0])
    # Link-fixed data in frame i: rotation R_{i-1,i}, r_{i-1,i}^i = (a, d sin(alpha), d cos(alpha)).
    consts = []
    for i in range(n):
        R, _ = dh_transform_cs(robot.dh_a[i], robot.dh_d[i], robot.dh_alpha[i], cs[i][0], cs[i][1])
        ca, sa = A.cis(robot.dh_alpha[i])  # computed once per call, not per fused sample
        r = keep((robot.dh_a[i] + zero, robot.dh_d[i] * sa + zero, robot.dh_d[i] * ca + zero))
        axis = keep((zero, sa + zero, ca + zero))  # z_{i-1} in frame i = R_i^T z0
        consts.append((keep(R), r, A.vec(robot.com[i]), A.mat(robot.inertia[i]), axis))

    # Forward recursion: angular velocity/acceleration, linear acceleration of origin and COM.
    z3 = (zero, zero, zero)
    w, wd = z3, z3
    acc = A.neg(A.vec(robot.gravity)) if gravity else z3  # a_0 = -g
    ws, wds, acc_c = [], [], []
    for i in range(n):
        R, r, rc = consts[i][:3]
        # w_i = R_i^T (w_{i-1} + qd_i z0)                                 (7.107)
        w_new = A.matTvec(R, (w[0], w[1], w[2] + qd[i]))
        # wd_i = R_i^T (wd_{i-1} + qdd_i z0 + qd_i w_{i-1} x z0)           (7.108)
        wd_new = A.matTvec(R, (wd[0] + qd[i] * w[1], wd[1] - qd[i] * w[0], wd[2] + qdd[i]))
        # a_i = R_i^T a_{i-1} + wd_i x r_i + w_i x (w_i x r_i)             (7.109)
        acc = A.add(A.add(A.matTvec(R, acc), A.cross(wd_new, r)), A.cross(w_new, A.cross(w_new, r)))
        # a_Ci = a_i + wd_i x r_Ci + w_i x (w_i x r_Ci)                     (7.110)
        acc_c.append(keep(A.add(A.add(acc, A.cross(wd_new, rc)), A.cross(w_new, A.cross(w_new, rc)))))
        w, wd, acc = keep(w_new), keep(wd_new), keep(acc)
        ws.append(w)
        wds.append(wd)

    # Backward recursion: forces and moments.                              (7.111)
    tau = [None] * n
    f_next, mu_next = z3, z3
    for i in reversed(range(n)):
        if i == n - 1:
            f_in, mu_in = z3, z3
        else:
            R_next = consts[i + 1][0]
            f_in, mu_in = A.matvec(R_next, f_next), A.matvec(R_next, mu_next)
        _, r, rc, I, axis = consts[i]
        wi, wdi = ws[i], wds[i]
        f = A.add(f_in, A.scale(robot.mass[i], acc_c[i]))
        mu = A.add(
            A.add(A.neg(A.cross(f, A.add(r, rc))), mu_in),
            A.add(A.cross(f_in, rc), A.add(A.matvec(I, wdi), A.cross(wi, A.matvec(I, wi)))),
        )
        f, mu = keep(f), keep(mu)
        tau[i] = A.dot(mu, axis)
        f_next, mu_next = f, mu
    return keep(tuple(tau))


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
