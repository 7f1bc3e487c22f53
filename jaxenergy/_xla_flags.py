"""The CPU XLA flags jaxenergy's kernels are tuned for, set by an explicit call (no JAX import).

XLA reads ``XLA_FLAGS`` once, when JAX creates its first backend: :func:`set_cpu_xla_flags` must
run before the first computation. The CLI calls it; a Python user calls ``je.set_cpu_xla_flags()``
(docs/performance.md, "The CPU flag"). ``import jaxenergy`` never edits ``XLA_FLAGS``.
"""

from __future__ import annotations

import os
import re
import sys

# XLA's CPU fusion emitters turn the elementwise structure-of-arrays kernels of this
# package into slow loops; the legacy emitters fuse them well (docs/performance.md: 1.6e5
# against 6.4e5 samples/s for the pipeline at the same load).
CPU_XLA_FLAGS = ("--xla_cpu_use_fusion_emitters=false",)

# XLA aborts the process on a flag it does not know, and jaxlib 0.11 removed this one
# (measured on the device machine, jaxlib 0.11.2: "Unknown flag in XLA_FLAGS"). The flags
# are added only for the jaxlib versions known to accept them: [min, max) below.
CPU_XLA_FLAGS_JAXLIB = ((0, 4), (0, 11))

OPT_OUT = "JAXENERGY_NO_CPU_FLAGS"


def jaxlib_version() -> tuple[int, ...] | None:
    from importlib import metadata

    try:
        text = metadata.version("jaxlib")
    except metadata.PackageNotFoundError:
        return None
    return tuple(int(x) for x in re.findall(r"\d+", text)[:3])


def cpu_xla_flags_supported(version: tuple[int, ...] | None = None) -> bool:
    """Whether the installed jaxlib (or ``version``) accepts :data:`CPU_XLA_FLAGS`."""
    version = jaxlib_version() if version is None else version
    if version is None:
        return False
    lo, hi = CPU_XLA_FLAGS_JAXLIB
    return lo <= tuple(version[:2]) < hi


def set_cpu_xla_flags() -> bool:
    """Add the CPU XLA flags jaxenergy's kernels are tuned for to ``XLA_FLAGS``.

    Call it before JAX's first computation (XLA reads the variable when it creates its backend;
    importing JAX or jaxenergy creates none). It changes which of XLA:CPU's emitters compiles a
    fusion, never a result beyond round-off, and halves the compile of the gradients. Flags the
    user already set win. A jaxlib outside :data:`CPU_XLA_FLAGS_JAXLIB` gets none (XLA would
    abort on an unknown flag); so does a process with ``JAXENERGY_NO_CPU_FLAGS`` set. Returns
    whether the flags are in ``XLA_FLAGS`` now (after a backend exists they no longer act:
    a :class:`RuntimeWarning` says so).
    """
    current = os.environ.get("XLA_FLAGS", "")
    if os.environ.get(OPT_OUT) or not cpu_xla_flags_supported():
        return False
    extra = [f for f in CPU_XLA_FLAGS if f.split("=")[0] not in current]
    if extra:
        if backends_initialized():
            import warnings

            warnings.warn("jaxenergy.set_cpu_xla_flags(): JAX's backend exists already, so XLA_FLAGS no longer "
                          "acts; call it before the first JAX computation", RuntimeWarning, stacklevel=2)
            return False
        os.environ["XLA_FLAGS"] = " ".join([current, *extra]).strip()
    return True


def backends_initialized() -> bool:
    """Whether JAX has created its backends (after which ``XLA_FLAGS`` has no effect)."""
    if "jax" not in sys.modules:
        return False
    xb = sys.modules.get("jax._src.xla_bridge")
    if xb is None:
        return False
    probe = getattr(xb, "backends_are_initialized", None)
    return bool(probe()) if probe is not None else bool(getattr(xb, "_backends", None))
