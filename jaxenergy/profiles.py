"""Motion profiles of the free orientation angles (Section 4).

A family is registered (:func:`register_profile`, :func:`register_bspline`) with a function
``angle(task, p, t)`` of its per-angle parameters; :func:`orientation` evaluates one family and
:func:`unified_orientation` every family of a *group* from a traced index and padded parameters,
so one compiled kernel serves the group (docs/internals.md; docs/model.md, "Free-form profiles").
"""

from __future__ import annotations

import dataclasses
import re
from typing import Callable

import jax.numpy as jnp
import numpy as np

from jaxenergy.errors import JaxEnergyError
from jaxenergy.path import trapezoidal_law
from jaxenergy.task import ANGLES, Task


@dataclasses.dataclass(frozen=True)
class Profile:
    """A profile family: ``n_params`` parameters per free angle and ``angle(task, p, t)``."""

    name: str
    n_params: int
    angle: Callable
    doc: str = ""
    group: str = "unified"   # the families sharing one unified kernel (module docstring)


PROFILES: dict[str, Profile] = {}

UNIFIED = "unified"
"""The group of the paper's five families (and of any family registered without a group)."""


def register_profile(name: str, n_params: int, doc: str = "", group: str = UNIFIED):
    """Decorator registering ``angle(task, p, t)`` as profile family ``name`` in ``group``."""

    def wrap(fn):
        PROFILES[name] = Profile(name, n_params, fn, doc or (fn.__doc__ or "").strip(), group)
        return fn

    return wrap


def _rest_to_rest(shape):
    """Profile ``p0 + (pf - p0) s(tau)`` from a normalised shape s(tau), tau = t / T."""

    def angle(task: Task, p, t):
        return p[0] + (p[1] - p[0]) * shape(task, t)

    return angle


register_profile("constant", 1, "constant angle")(lambda task, p, t: p[0] + 0.0 * t)
register_profile("linear", 2, "constant speed from start to end value")(
    _rest_to_rest(lambda task, t: t / task.duration))
register_profile("trapezoidal", 2, "symmetric trapezoidal speed law, ramp = the task's path ramp")(
    _rest_to_rest(lambda task, t: trapezoidal_law(t, task.duration, task.ramp)))
register_profile("poly3", 2, "rest-to-rest cubic 3 tau^2 - 2 tau^3")(
    _rest_to_rest(lambda task, t: (lambda x: x * x * (3.0 - 2.0 * x))(t / task.duration)))
register_profile("poly5", 2, "rest-to-rest quintic 10 tau^3 - 15 tau^4 + 6 tau^5")(
    _rest_to_rest(lambda task, t: (lambda x: x**3 * (10.0 + x * (-15.0 + 6.0 * x)))(t / task.duration)))


# ---------------------------------------------------------------------------------------
# Free-form families: clamped uniform cubic B-splines (docs/model.md, "Free-form profiles").

BSPLINE_DEGREE = 3
BSPLINE_MIN, BSPLINE_MAX = 4, 32
_BSPLINE_NAME = re.compile(r"bspline(\d+)(f?)")


def bspline_knots(n_ctrl: int, degree: int = BSPLINE_DEGREE) -> np.ndarray:
    """Clamped uniform knot vector on [0, 1] (n_ctrl + degree + 1,) of ``n_ctrl`` control points:
    ``degree + 1`` knots at each end, ``n_ctrl - degree - 1`` uniform interior knots."""
    spans = n_ctrl - degree
    if spans < 1:
        raise JaxEnergyError(f"B-spline of degree {degree} with {n_ctrl} control points: expected at least "
                             f"{degree + 1} points")
    inner = np.arange(1, spans) / spans
    return np.concatenate([np.zeros(degree + 1), inner, np.ones(degree + 1)])


def bspline_basis(knots: np.ndarray, degree: int, x):
    """Values (n_ctrl,) of the B-spline basis functions N_{i,degree}(x) at ``x`` in [0, 1].

    Cox-de Boor recursion (de Boor, "A Practical Guide to Splines", 2001, ch. IX) on the
    static knot vector: the degree-0 indicator picks the span that holds x (x = 1 the last),
    then ``N_{i,p} = (x - u_i) / (u_{i+p} - u_i) N_{i,p-1} + (u_{i+p+1} - x) /
    (u_{i+p+1} - u_{i+1}) N_{i+1,p-1}`` with 0/0 = 0 (the reciprocals are static NumPy). The
    indicator is constant in x, so ``jax.jvp`` along x gives the exact derivatives of the
    piecewise polynomial (those of the span holding x).
    """
    u = np.asarray(knots, dtype=float)
    inner = u[degree + 1:-(degree + 1)]
    # span index k in [0, spans - 1]: number of interior knots <= x
    k = jnp.zeros((), dtype=jnp.int32)
    for b in inner:
        k = k + (x >= b).astype(jnp.int32)
    dtype = jnp.result_type(x)
    N = (jnp.arange(u.size - 1, dtype=jnp.int32) == k + degree).astype(dtype)
    for p in range(1, degree + 1):
        den_a = u[p:-1] - u[:-p - 1]
        den_b = u[p + 1:] - u[1:-p]
        ra = np.where(den_a > 0, 1.0 / np.where(den_a > 0, den_a, 1.0), 0.0)
        rb = np.where(den_b > 0, 1.0 / np.where(den_b > 0, den_b, 1.0), 0.0)
        N = (jnp.asarray(ra, dtype) * (x - jnp.asarray(u[:-p - 1], dtype)) * N[:-1]
             + jnp.asarray(rb, dtype) * (jnp.asarray(u[p + 1:], dtype) - x) * N[1:])
    return N


def bspline_control_points(p, rest: bool):
    """Control points of a ``bspline<M>`` family from its M parameters (first and last doubled
    when ``rest``: a clamped spline's end rate is proportional to its first/last point difference)."""
    if rest:
        return jnp.concatenate([p[:1], p, p[-1:]])
    return p


def bspline_angle(n_params: int, rest: bool):
    """``angle(task, p, t)`` of the clamped cubic B-spline family with ``n_params`` parameters."""
    knots = bspline_knots(n_params + 2 if rest else n_params)

    def angle(task: Task, p, t):
        T = task.duration
        # clamp with where (not clip: its derivative is 1/2 at the ends), then x = t / T
        x = jnp.where(t < 0.0, 0.0, jnp.where(t > T, T, t)) / T
        return jnp.dot(bspline_basis(knots, BSPLINE_DEGREE, x), bspline_control_points(p, rest).astype(x.dtype))

    return angle


def bspline_name(m: int, rest: bool = True) -> str:
    """Family name of the B-spline with ``m`` control points: ``bspline<m>`` (rest to rest) or
    ``bspline<m>f`` (free end rates)."""
    return f"bspline{m}" if rest else f"bspline{m}f"


def register_bspline(m: int, rest: bool = True) -> str:
    """Register the free-form family ``bspline<m>`` (``rest``) or ``bspline<m>f``, its own group.

    Returns the family's name. ``m`` control points per free angle, 4 <= m <= 32.
    """
    if isinstance(m, bool) or not isinstance(m, (int, np.integer)) or not BSPLINE_MIN <= m <= BSPLINE_MAX:
        raise JaxEnergyError(f"B-spline control points m = {m!r}: expected an integer in "
                             f"[{BSPLINE_MIN}, {BSPLINE_MAX}]")
    name = bspline_name(int(m), rest)
    if name not in PROFILES:
        doc = (f"clamped cubic B-spline, {m} control points"
               + (" (ends doubled: rest to rest)" if rest else " (free end rates)"))
        register_profile(name, int(m), doc, group=name)(bspline_angle(int(m), rest))
    return name


def control_points(kind: str) -> int:
    """Control points per free angle of a B-spline family (0 for the other families)."""
    m = _BSPLINE_NAME.fullmatch(kind)
    return int(m.group(1)) if m else 0


def fit_params(task: Task, kind: str, target, samples: int = 201):
    """Parameters of family ``kind`` fitted to a target orientation, clipped to the bounds.

    Least squares of each free angle over ``samples`` uniform times on [0, T]; the warm start
    of a free-form family from another family's optimum. Exact for families that are linear
    in their parameters and contain the target (a B-spline fitted to another B-spline of the
    same knots).

    Args:
      kind: a B-spline family (``bspline<M>``, ``bspline<M>f``).
      target: ``t -> [roll, pitch, yaw]`` (e.g. ``orientation(task, "poly5", params)``).

    Returns:
      (n_params(task, kind),) NumPy array [rad].
    """
    import jax

    m = _BSPLINE_NAME.fullmatch(kind)
    if not m:
        raise JaxEnergyError(f"fit_params: profile {kind!r}: expected a B-spline family (bspline<M>, bspline<M>f)")
    n, rest = get_profile(kind).n_params, not m.group(2)
    knots = bspline_knots(n + 2 if rest else n)
    t = np.linspace(0.0, float(task.duration), samples)
    B = np.asarray(jax.vmap(lambda x: bspline_basis(knots, BSPLINE_DEGREE, x))(jnp.asarray(t / float(task.duration))))
    if rest:  # control points (p0, p0, p1, ..., p_{n-1}, p_{n-1}): B E p
        E = np.zeros((n + 2, n))
        E[0, 0] = E[-1, -1] = 1.0
        E[1:-1] = np.eye(n)
        B = B @ E
    y = np.asarray(jax.vmap(target)(jnp.asarray(t)))
    lower, upper = (np.asarray(b, dtype=float) for b in param_bounds(task, kind))
    out = np.concatenate([np.linalg.lstsq(B, y[:, i], rcond=None)[0] for i in task.free_index])
    return np.clip(out, lower, upper)


for _m in (4, 8, 16, 32):
    register_bspline(_m)


def profile_names() -> tuple:
    """Names accepted by :func:`orientation` (``none`` = nominal orientation)."""
    return ("none", *PROFILES)


def expected_profiles() -> str:
    """Every name a profile argument accepts, as an error message lists them: the registered
    families and the B-spline families registered on first use."""
    return (f"one of {', '.join(profile_names())} (or bspline<M>, bspline<M>f with {BSPLINE_MIN} <= M <= "
            f"{BSPLINE_MAX})")


def n_params(task: Task, kind: str) -> int:
    """Length of the parameter vector of profile ``kind`` on ``task``."""
    if kind == "none":
        return 0
    return get_profile(kind).n_params * len(task.free)


def get_profile(kind: str) -> Profile:
    """The registered family ``kind``; ``bspline<M>`` / ``bspline<M>f`` (4 <= M <= 32) register on
    first use (:func:`register_bspline`)."""
    if kind not in PROFILES and isinstance(kind, str):
        m = _BSPLINE_NAME.fullmatch(kind)
        if m and BSPLINE_MIN <= int(m.group(1)) <= BSPLINE_MAX:
            register_bspline(int(m.group(1)), rest=not m.group(2))
    if kind == "none":  # a profile argument's name, not a registered family
        raise JaxEnergyError("profile 'none' (the nominal orientation) has no family of parameters here: expected "
                             f"one of {', '.join(family_names())} (or bspline<M>, bspline<M>f)")
    if kind not in PROFILES:
        raise JaxEnergyError(f"unknown profile {kind!r}: expected {expected_profiles()}")
    return PROFILES[kind]


def is_profile(kind) -> bool:
    """``kind`` names a registered family (or a B-spline family that :func:`get_profile` registers)."""
    try:
        get_profile(kind)
    except JaxEnergyError:
        return False
    return True


def group_of(kind: str) -> str:
    """The group (unified kernel) of family ``kind``."""
    return get_profile(kind).group


def orientation(task: Task, kind: str, params):
    """Orientation function ``t -> [roll, pitch, yaw]`` (3,) of a profile.

    Args:
      task: the task (fixes nominal angles, the free ones and the time scale).
      kind: ``"none"`` or a registered profile name.
      params: (n_params(task, kind),) parameters, absolute angles [rad].
    """
    if kind == "none":
        return lambda t: jnp.asarray(task.nominal, dtype=jnp.result_type(t)) + 0.0 * t
    prof = get_profile(kind)
    k = prof.n_params
    free = task.free_index

    def rpy(t):
        angles = [jnp.asarray(v, dtype=jnp.result_type(t)) + 0.0 * t for v in task.nominal]
        for j, i in enumerate(free):
            angles[i] = prof.angle(task, params[j * k:(j + 1) * k], t).astype(jnp.result_type(t))
        return jnp.stack(angles)

    return rpy


def family_names(group: str = UNIFIED) -> tuple:
    """Families of ``group`` in the order of :func:`family_index` (that unified kernel's order)."""
    return tuple(name for name, p in PROFILES.items() if p.group == group)


def family_index(kind: str) -> int:
    """Integer code of a registered family for :func:`unified_orientation` (within its group)."""
    return family_names(group_of(kind)).index(kind)


def max_params(group: str = UNIFIED) -> int:
    """Slots per free angle of the padded parameter vector of ``group`` (largest ``n_params``)."""
    return max(p.n_params for p in PROFILES.values() if p.group == group)


def padded_size(task: Task, group: str = UNIFIED) -> int:
    """Length of the padded parameter vector: ``max_params(group) * len(task.free)``."""
    return max_params(group) * len(task.free)


def pad_params(task: Task, kind: str, params, fill=None):
    """Native parameters (n_params(task, kind),) -> padded (padded_size(task),) NumPy array.

    Unused slots of each free angle take ``fill`` (default: that angle's first parameter).
    """
    k = get_profile(kind).n_params
    kmax = max_params(group_of(kind))
    params = np.asarray(params, dtype=float).reshape(-1)
    out = np.empty(kmax * len(task.free))
    for j in range(len(task.free)):
        block = params[j * k:(j + 1) * k]
        out[j * kmax:j * kmax + k] = block
        out[j * kmax + k:(j + 1) * kmax] = block[0] if fill is None else fill
    return out


def unpad_params(task: Task, kind: str, padded):
    """Padded parameters (padded_size(task),) -> native (n_params(task, kind),) NumPy array."""
    k = get_profile(kind).n_params
    kmax = max_params(group_of(kind))
    padded = np.asarray(padded, dtype=float).reshape(-1)
    return np.concatenate([padded[j * kmax:j * kmax + k] for j in range(len(task.free))])


def param_mask(task: Task, kind: str):
    """(padded_size(task),) 1.0 where a padded slot is a parameter of ``kind``, else 0.0."""
    k = get_profile(kind).n_params
    kmax = max_params(group_of(kind))
    return np.array([1.0 if i % kmax < k else 0.0 for i in range(kmax * len(task.free))])


def unified_orientation(task: Task, family, params, group: str = UNIFIED):
    """Orientation function ``t -> [roll, pitch, yaw]`` of any family of ``group``, traceable.

    Args:
      task: the task; its numeric fields (``nominal``, ``duration``, ``ramp``) may be traced.
      family: () int, :func:`family_index` of the family (may be traced).
      params: (padded_size(task, group),) padded parameters (:func:`pad_params`) [rad].
      group: static, the group of the family (default: the paper's families).

    Agrees exactly with ``orientation(task, kind, unpad_params(task, kind, params))``.
    """
    profs = tuple(PROFILES[name] for name in family_names(group))
    kmax = max_params(group)
    free = task.free_index

    def rpy(t):
        dtype = jnp.result_type(t)
        angles = [jnp.asarray(v, dtype=dtype) + 0.0 * t for v in task.nominal]
        for j, i in enumerate(free):
            block = params[j * kmax:(j + 1) * kmax]
            values = [prof.angle(task, block[:prof.n_params], t).astype(dtype) for prof in profs]
            conds = [family == f for f in range(len(profs))]
            angles[i] = jnp.select(conds, values, jnp.nan)
        return jnp.stack(angles)

    return rpy


def nominal_params(task: Task, kind: str):
    """Parameters reproducing the nominal orientation with profile ``kind`` (list of floats)."""
    if kind == "none":
        return []
    k = get_profile(kind).n_params
    return [v for v in task.free_nominal for _ in range(k)]


def param_bounds(task: Task, kind: str):
    """Box bounds (lower, upper) of the parameter vector, lists of floats [rad]."""
    k = 0 if kind == "none" else get_profile(kind).n_params
    lower = [v for v in task.free_lower for _ in range(k)]
    upper = [v for v in task.free_upper for _ in range(k)]
    return lower, upper


__all__ = ["ANGLES", "PROFILES", "Profile", "register_profile", "orientation", "n_params",
           "nominal_params", "param_bounds", "profile_names", "get_profile", "family_names",
           "family_index", "max_params", "padded_size", "pad_params", "unpad_params", "param_mask",
           "unified_orientation", "UNIFIED", "group_of", "is_profile", "bspline_knots", "bspline_basis",
           "bspline_name", "register_bspline", "control_points", "fit_params"]
