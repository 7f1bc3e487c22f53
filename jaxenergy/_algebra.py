"""Structure-of-arrays 3-vector algebra on tuples of scalars.

A 3-vector is a tuple ``(x, y, z)`` of scalar arrays and a 3x3 matrix a tuple of three row
tuples. Under ``jax.vmap`` every component becomes one flat batch array, so the kinematics
and dynamics kernels are purely elementwise and XLA fuses them into a few loops instead of
many tiny batched matmuls (docs/performance.md).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def vec(x):
    """(3,) array -> 3-tuple of scalars."""
    return (x[0], x[1], x[2])


def mat(m):
    """(3, 3) array -> tuple of row tuples."""
    return (vec(m[0]), vec(m[1]), vec(m[2]))


def to_array(v):
    """3-tuple -> (3,) array."""
    return jnp.stack(v)


def mat_to_array(m):
    """Row-tuple matrix -> (3, 3) array."""
    return jnp.stack([jnp.stack(r) for r in m])


def add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def scale(s, a):
    return (s * a[0], s * a[1], s * a[2])


def neg(a):
    return (-a[0], -a[1], -a[2])


def dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def matvec(m, v):
    """m @ v."""
    return (dot(m[0], v), dot(m[1], v), dot(m[2], v))


def matTvec(m, v):
    """m.T @ v."""
    return add(add(scale(v[0], m[0]), scale(v[1], m[1])), scale(v[2], m[2]))


def transpose(m):
    return ((m[0][0], m[1][0], m[2][0]), (m[0][1], m[1][1], m[2][1]), (m[0][2], m[1][2], m[2][2]))


def matmul(a, b):
    """a @ b."""
    bt = transpose(b)
    return tuple(tuple(dot(a[i], bt[j]) for j in range(3)) for i in range(3))


def column(m, j):
    return (m[0][j], m[1][j], m[2][j])


@jax.custom_jvp
def cis(x):
    """``(cos x, sin x)`` of a real scalar, computed once and stored (to 1 ulp).

    Returns ``(c, s) / (c^2 + s^2)`` with ``c, s = cos x, sin x`` (the divisor is 1 to a
    rounding unit, and makes XLA:CPU store the pair instead of recomputing it in every fused
    loop: docs/performance.md); the derivative is exact, ``(-s, c) dx``.
    """
    c, s = jnp.cos(x), jnp.sin(x)
    r = c * c + s * s
    return c / r, s / r


@cis.defjvp
def _cis_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    c, s = cis(x)
    return (c, s), (-s * dx, c * dx)


# ---------------------------------------------------------------------------------------
# Second-order Taylor arithmetic along time: a scalar with its first two time derivatives,
# propagated through the inverse kinematics instead of nesting jax.jvp twice (the same exact
# derivatives, a smaller program; docs/performance.md).


class J2:
    """``(v, d, dd)``: a scalar (array) value and its first and second time derivatives.

    Supports ``+ - * /`` with another ``J2`` or a plain scalar/array (a constant in time).
    Not a pytree: lives inside one traced function.
    """

    __slots__ = ("v", "d", "dd")
    __array_ufunc__ = None  # NumPy scalars defer to the reflected operators below

    def __init__(self, v, d, dd):
        self.v, self.d, self.dd = v, d, dd

    def __add__(self, o):
        if isinstance(o, J2):
            return J2(self.v + o.v, self.d + o.d, self.dd + o.dd)
        return J2(self.v + o, self.d, self.dd)

    __radd__ = __add__

    def __neg__(self):
        return J2(-self.v, -self.d, -self.dd)

    def __sub__(self, o):
        if isinstance(o, J2):
            return J2(self.v - o.v, self.d - o.d, self.dd - o.dd)
        return J2(self.v - o, self.d, self.dd)

    def __rsub__(self, o):
        return J2(o - self.v, -self.d, -self.dd)

    def __mul__(self, o):
        if isinstance(o, J2):
            # (ab)'' = a'' b + 2 a' b' + a b''
            return J2(self.v * o.v, self.d * o.v + self.v * o.d,
                      self.dd * o.v + 2.0 * (self.d * o.d) + self.v * o.dd)
        return J2(self.v * o, self.d * o, self.dd * o)

    __rmul__ = __mul__

    def __truediv__(self, o):
        if isinstance(o, J2):
            return self * jet_recip(o)
        return J2(self.v / o, self.d / o, self.dd / o)


def jet_value(x):
    """The value of a ``J2`` (or ``x`` itself)."""
    return x.v if isinstance(x, J2) else x


def jet_const(x):
    """``x`` as a ``J2`` constant in time."""
    z = jnp.zeros_like(x)
    return J2(x, z, z)


def jet_recip(x):
    """``1 / x``: y' = -y^2 x', y'' = y^2 (2 y x'^2 - x'')."""
    y = 1.0 / x.v
    y2 = y * y
    return J2(y, -y2 * x.d, y2 * (2.0 * y * x.d * x.d - x.dd))


def jet_where(c, a, b):
    """``jnp.where`` on values and both derivatives (``a``, ``b``: J2 or constants)."""
    a = a if isinstance(a, J2) else jet_const(jnp.asarray(a) + 0.0 * b.v)
    b = b if isinstance(b, J2) else jet_const(jnp.asarray(b) + 0.0 * a.v)
    return J2(jnp.where(c, a.v, b.v), jnp.where(c, a.d, b.d), jnp.where(c, a.dd, b.dd))


def jet_sqrt0(x):
    """``sqrt(max(x, 0))`` with derivatives 0 where ``x <= 0`` (the double-where rule).

    y' = x' / (2 y), y'' = (x'' - 2 y'^2) / (2 y).
    """
    ok = x.v > 0
    y = jnp.sqrt(jnp.where(ok, x.v, 1.0))
    inv = 0.5 / y
    d = x.d * inv
    dd = (x.dd - 2.0 * d * d) * inv
    nan0 = 0.0 * x.v  # NaN stays NaN (ik._safe_sqrt)
    return J2(jnp.where(ok, y, nan0), jnp.where(ok, d, nan0), jnp.where(ok, dd, nan0))


def jet_angle(y, x, theta):
    """The ``J2`` of ``theta = atan2(y, x)`` (value given): derivatives 0 where x = y = 0.

    theta' = (x y' - y x') / r^2,  theta'' = (x y'' - y x'') / r^2 - 2 theta' (x x' + y y') / r^2.
    """
    y = y if isinstance(y, J2) else jet_const(y)
    x = x if isinstance(x, J2) else jet_const(x)
    r2 = x.v * x.v + y.v * y.v
    ok = r2 > 0
    inv = 1.0 / jnp.where(ok, r2, 1.0)
    d = (x.v * y.d - y.v * x.d) * inv
    dd = (x.v * y.dd - y.v * x.dd) * inv - 2.0 * d * (x.v * x.d + y.v * y.d) * inv
    nan0 = 0.0 * r2  # NaN stays NaN (ik._safe_sqrt)
    return J2(theta, jnp.where(ok, d, nan0), jnp.where(ok, dd, nan0))


def jet_cos_sin(c, s, theta):
    """``J2`` of ``(cos theta, sin theta)`` from their values and the angle's ``J2``."""
    return (J2(c, -s * theta.d, -c * theta.d * theta.d - s * theta.dd),
            J2(s, c * theta.d, -s * theta.d * theta.d + c * theta.dd))


def jet_of(fn, t):
    """``(f, f', f'')`` of a function of time (tuple-valued allowed) by nested ``jax.jvp``.

    For the cheap inputs of the pipeline only (profile angles, the path's speed law).
    """
    one = jnp.ones_like(t)

    def f1(s):
        return jax.jvp(fn, (s,), (one,))

    (v, d), (_, dd) = jax.jvp(f1, (t,), (one,))
    return v, d, dd


# ---------------------------------------------------------------------------------------
# Materialisation points of derivative passes: :func:`keep` is the identity, and under
# differentiation it divides the value and the tangent by a runtime 1.0 (exact), which XLA
# stores instead of copying the forward computation into every derivative output
# (docs/performance.md, "Gradients: materialisation points").


def _one(x):
    """A runtime 1.0 of x's dtype that XLA cannot fold (2 where x is NaN; x / 2 stays NaN)."""
    return jax.lax.stop_gradient(jnp.where(x == x, 1.0, 2.0).astype(jnp.result_type(x)))


@jax.custom_jvp
def _keep(x):
    return x


@_keep.defjvp
def _keep_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    one = _one(x)
    return x / one, dx / one


def keep(x):
    """``x`` (a scalar array, a tuple of them, or a :class:`J2`), stored once in derivative
    passes: the identity, whose derivative rules materialise the value, tangent and cotangent."""
    if isinstance(x, (tuple, list)):
        return type(x)(keep(y) for y in x)
    if isinstance(x, J2):
        return J2(keep(x.v), keep(x.d), keep(x.dd))
    return _keep(x)
