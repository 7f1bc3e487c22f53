"""Hand-written reverse-mode derivative (adjoint) of the link dynamics, RNEA.

:func:`rnea_cs_forward` is the recursion of :func:`jaxenergy.dynamics.rnea_cs` (Siciliano et
al. 2010, Eqs. 7.107-7.111, every quantity of link i in DH frame i) that also returns its
per-link values; :func:`rnea_cs_backward` is its adjoint: given the cotangent ``tau_bar`` of
the n link torques it returns the cotangents of every input, the joint state ``(cos, sin)``
pairs, ``qd``, ``qdd`` and the inertial and geometric parameters, by the reverse sweep of the
two recursions written out by hand (a cotangent of ``y = a x b`` is ``a_bar += b x y_bar``,
``b_bar += y_bar x a``; of ``y = R^T x`` it is ``x_bar += R y_bar``, ``R_bar += x y_bar^T``).

Why by hand: jax's own reverse pass of the recursion stores every intermediate of every
sample (hundreds of scalars) between its forward and backward halves. The adjoint needs only
the inputs: :func:`rnea_cs_adjoint` attaches it to the recursion with ``jax.custom_vjp``, the
recursion recomputed inside the backward pass, so the residuals are the 18 joint scalars and
the parameters. Measured (docs/performance.md, "Gradients, part 2"): it cuts the memory traffic
of the dynamics' gradient 3.6x on the CPU, but XLA:CPU, which has no multi-output loop fusion,
copies the recomputation into the loop of each of the 24 cotangents it returns (4.6x the
arithmetic), so it is not faster there and the pipeline keeps jax's own reverse mode
(:func:`jaxenergy.dynamics.rnea_cs`). RNEA as two ``lax.scan`` over the links, the other
structure measured, was no faster either (commit c4b5dca had it).

The adjoint is also a vector-Jacobian product of RNEA for any DH arm in its own right (what
Pinocchio's ``computeRNEADerivatives`` gives as full matrices). ``custom_vjp`` functions have
no forward mode: :func:`rnea_cs_adjoint` serves ``jax.grad``/``jax.vjp`` and their ``vmap``,
not ``jax.jvp``/``jax.jacfwd``.

Written on tuples of scalars like :mod:`jaxenergy.dynamics` (one sample per call; any
common array shape works elementwise). tests/test_adjoint.py checks it against jax's reverse
mode of :func:`jaxenergy.dynamics.rnea_cs` and against central differences.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxenergy import _algebra as A
from jaxenergy.dynamics import RneaValues, rnea_cs_values


class LinkParams(NamedTuple):
    """The parameters RNEA reads, as arrays: (n,) DH a, d, alpha [m, m, rad]; (n,) masses
    [kg]; (n, 3) centres of mass in frame i [m]; (n, 3, 3) inertia tensors about the COM in
    frame i [kg m^2]; (3,) gravity in the base frame [m/s^2]."""

    dh_a: object
    dh_d: object
    dh_alpha: object
    mass: object
    com: object
    inertia: object
    gravity: object


def _outer_add(m, a, b):
    """m + a b^T (row-tuple matrices)."""
    return tuple(tuple(m[i][j] + a[i] * b[j] for j in range(3)) for i in range(3))


def _zeros_mat(z):
    return ((z, z, z), (z, z, z), (z, z, z))


def _identity(x):
    return x


def rnea_cs_forward(p: LinkParams, cs, qd, qdd, gravity: bool = True) -> RneaValues:
    """The RNEA recursion of :func:`jaxenergy.dynamics.rnea_cs` with every per-link value
    (:func:`jaxenergy.dynamics.rnea_cs_values`, nothing marked for storage: the backward pass
    recomputes it)."""
    return rnea_cs_values(p, cs, qd, qdd, gravity=gravity, keep=_identity)


def _cross_bar(a, b, y_bar):
    """Cotangents (a_bar, b_bar) of y = a x b."""
    return A.cross(b, y_bar), A.cross(y_bar, a)


def _acc_term_bar(wd, w, r, y_bar):
    """Cotangents (wd_bar, w_bar, r_bar) of y = wd x r + w x (w x r)."""
    wd_bar, r_bar = _cross_bar(wd, r, y_bar)
    u = A.cross(w, r)
    w_bar, u_bar = _cross_bar(w, u, y_bar)
    w_bar2, r_bar2 = _cross_bar(w, r, u_bar)
    return wd_bar, A.add(w_bar, w_bar2), A.add(r_bar, r_bar2)


def rnea_cs_backward(p: LinkParams, cs, qd, qdd, tau_bar, gravity: bool = True):
    """Cotangents of :func:`rnea_cs_forward`'s inputs for the torque cotangent ``tau_bar`` (n-tuple).

    Returns ``(p_bar, cs_bar, qd_bar, qdd_bar)``: a :class:`LinkParams` of arrays shaped as
    ``p`` and n-tuples (``cs_bar`` of ``(cos_bar, sin_bar)`` pairs).
    """
    n = len(cs)
    F = rnea_cs_forward(p, cs, qd, qdd, gravity)
    zero = jnp.zeros_like(F.tau[0] * tau_bar[0])
    z3 = (zero, zero, zero)
    R_bar = [_zeros_mat(zero) for _ in range(n)]
    r_bar = [z3] * n
    rc_bar = [z3] * n
    I_bar = [_zeros_mat(zero) for _ in range(n)]
    ax_bar = [z3] * n
    m_bar = [zero] * n
    w_bar = [z3] * n
    wd_bar = [z3] * n
    acc_c_bar = [z3] * n

    # Reverse of the backward (force) recursion: i = 0 .. n-1.
    f_bar_in, mu_bar_in = z3, z3    # cotangents of f_i, mu_i received from link i-1's f_in, mu_in
    for i in range(n):
        _, r, rc, I, ax, _, _ = F.consts[i]
        f, mu, f_in = F.f[i], F.mu[i], F.f_in[i]
        wi, wdi = F.w[i], F.wd[i]
        mu_bar = A.add(mu_bar_in, A.scale(tau_bar[i], ax))
        ax_bar[i] = A.scale(tau_bar[i], mu)
        # mu = -f x (r + rc) + mu_in + f_in x rc + I wd + w x (I w)
        rp = A.add(r, rc)
        fb, rpb = _cross_bar(f, rp, A.neg(mu_bar))
        f_bar = A.add(f_bar_in, fb)
        r_bar[i] = A.add(r_bar[i], rpb)
        rc_bar[i] = A.add(rc_bar[i], rpb)
        mu_in_bar = mu_bar
        fin_b, rcb = _cross_bar(f_in, rc, mu_bar)
        rc_bar[i] = A.add(rc_bar[i], rcb)
        I_bar[i] = _outer_add(I_bar[i], mu_bar, wdi)
        wd_bar[i] = A.add(wd_bar[i], A.matTvec(I, mu_bar))
        Iw = A.matvec(I, wi)
        wb, Iwb = _cross_bar(wi, Iw, mu_bar)
        I_bar[i] = _outer_add(I_bar[i], Iwb, wi)
        w_bar[i] = A.add(w_bar[i], A.add(wb, A.matTvec(I, Iwb)))
        # f = f_in + m ac
        f_in_bar = A.add(fin_b, f_bar)
        m_bar[i] = A.dot(f_bar, F.acc_c[i])
        acc_c_bar[i] = A.scale(p.mass[i], f_bar)
        # f_in = R_{i+1} f_{i+1}, mu_in = R_{i+1} mu_{i+1}
        if i < n - 1:
            R_next = F.consts[i + 1][0]
            f_bar_in = A.matTvec(R_next, f_in_bar)
            mu_bar_in = A.matTvec(R_next, mu_in_bar)
            R_bar[i + 1] = _outer_add(_outer_add(R_bar[i + 1], f_in_bar, F.f[i + 1]), mu_in_bar, F.mu[i + 1])

    # Reverse of the forward (velocity) recursion: i = n-1 .. 0.
    acc_bar = z3
    wp_bar, wdp_bar = z3, z3
    qd_bar, qdd_bar = [zero] * n, [zero] * n
    for i in reversed(range(n)):
        R, r, rc, _, _, _, _ = F.consts[i]
        w, wd, w_prev, wd_prev, acc_prev = F.w[i], F.wd[i], F.w_prev[i], F.wd_prev[i], F.acc_prev[i]
        wb = A.add(w_bar[i], wp_bar)
        wdb = A.add(wd_bar[i], wdp_bar)
        # acc_c = acc + wd x rc + w x (w x rc)
        accb = A.add(acc_bar, acc_c_bar[i])
        b1, b2, b3 = _acc_term_bar(wd, w, rc, acc_c_bar[i])
        wdb, wb, rc_bar[i] = A.add(wdb, b1), A.add(wb, b2), A.add(rc_bar[i], b3)
        # acc = R^T acc_prev + wd x r + w x (w x r)
        b1, b2, b3 = _acc_term_bar(wd, w, r, accb)
        wdb, wb, r_bar[i] = A.add(wdb, b1), A.add(wb, b2), A.add(r_bar[i], b3)
        acc_bar = A.matvec(R, accb)
        R_bar[i] = _outer_add(R_bar[i], acc_prev, accb)
        # wd = R^T u, u = (wd0 + qd w1, wd1 - qd w0, wd2 + qdd)
        u = (wd_prev[0] + qd[i] * w_prev[1], wd_prev[1] - qd[i] * w_prev[0], wd_prev[2] + qdd[i])
        ub = A.matvec(R, wdb)
        R_bar[i] = _outer_add(R_bar[i], u, wdb)
        qdd_bar[i] = ub[2]
        qd_b = ub[0] * w_prev[1] - ub[1] * w_prev[0]
        wdp_bar = ub
        wp_from_wd = (-qd[i] * ub[1], qd[i] * ub[0], zero)
        # w = R^T v, v = (w0, w1, w2 + qd)
        v = (w_prev[0], w_prev[1], w_prev[2] + qd[i])
        vb = A.matvec(R, wb)
        R_bar[i] = _outer_add(R_bar[i], v, wb)
        qd_bar[i] = qd_b + vb[2]
        wp_bar = A.add(vb, wp_from_wd)
    g_bar = A.neg(acc_bar) if gravity else z3

    # Link constants -> (cos, sin) of theta, DH a, d, alpha.
    cs_bar, a_bar, d_bar, al_bar = [], [], [], []
    for i in range(n):
        ct, st = cs[i]
        _, _, _, _, _, ca, sa = F.consts[i]
        Rb, rb, axb = R_bar[i], r_bar[i], ax_bar[i]
        c_b = Rb[0][0] + Rb[1][1] * ca - Rb[1][2] * sa
        s_b = -Rb[0][1] * ca + Rb[0][2] * sa + Rb[1][0]
        ca_b = -Rb[0][1] * st + Rb[1][1] * ct + Rb[2][2] + rb[2] * p.dh_d[i] + axb[2]
        sa_b = Rb[0][2] * st - Rb[1][2] * ct + Rb[2][1] + rb[1] * p.dh_d[i] + axb[1]
        cs_bar.append((c_b, s_b))
        a_bar.append(rb[0])
        d_bar.append(rb[1] * sa + rb[2] * ca)
        al_bar.append(sa_b * ca - ca_b * sa)
    p_bar = LinkParams(
        dh_a=jnp.stack(a_bar), dh_d=jnp.stack(d_bar), dh_alpha=jnp.stack(al_bar), mass=jnp.stack(m_bar),
        com=jnp.stack([A.to_array(x) for x in rc_bar]),
        inertia=jnp.stack([A.mat_to_array(x) for x in I_bar]),
        gravity=A.to_array(g_bar))
    return p_bar, tuple(cs_bar), tuple(qd_bar), tuple(qdd_bar)


@functools.partial(jax.custom_vjp, nondiff_argnums=(4,))
def _rnea(p, cs, qd, qdd, gravity):
    return rnea_cs_forward(p, cs, qd, qdd, gravity).tau


def _rnea_fwd(p, cs, qd, qdd, gravity):
    return _rnea(p, cs, qd, qdd, gravity), (p, cs, qd, qdd)


def _rnea_bwd(gravity, res, tau_bar):
    return rnea_cs_backward(*res, tau_bar, gravity)


_rnea.defvjp(_rnea_fwd, _rnea_bwd)


def link_params(robot) -> LinkParams:
    """The :class:`LinkParams` of a :class:`jaxenergy.robot.Robot` (its leaves, not copies)."""
    return LinkParams(robot.dh_a, robot.dh_d, robot.dh_alpha, robot.mass, robot.com, robot.inertia, robot.gravity)


def rnea_cs_adjoint(robot, cs, qd, qdd, *, gravity: bool = True):
    """:func:`jaxenergy.dynamics.rnea_cs` (n-tuple of link torques [Nm]) whose reverse-mode
    derivative is :func:`rnea_cs_backward` (``jax.custom_vjp``; no forward mode)."""
    return _rnea(link_params(robot), tuple(tuple(c) for c in cs), tuple(qd), tuple(qdd), bool(gravity))
