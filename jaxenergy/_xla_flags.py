"""The CPU XLA flags jaxenergy's kernels are tuned for, without importing JAX.

``import jaxenergy`` calls :func:`apply_default` (docs/performance.md, "The CPU flag, set by the import"): XLA reads
``XLA_FLAGS`` once, when JAX creates its first backend, so a library that waited for an entry
point to set them left every user of the Python API with twice the compile times (the README's
gradient example: 46.0 s as written against 27.6 s with the flag, BENCHMARKS.md 2026-12-18).
The flag changes only which of XLA:CPU's code emitters compiles a fusion, never a result
beyond round-off. Opt out with ``JAXENERGY_NO_CPU_FLAGS=1``; a flag the user already set wins.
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

    Must run before JAX initialises its backend (i.e. before the first computation).
    ``import jaxenergy`` calls it when that still holds (:func:`apply_default`); entry points
    call it again (a no-op then), so that a script importing JAX first still gets it. Flags the
    user already set win. A jaxlib outside :data:`CPU_XLA_FLAGS_JAXLIB` gets none (XLA would
    abort on an unknown flag); so does a process with ``JAXENERGY_NO_CPU_FLAGS`` set. Returns
    whether flags were added or already present.
    """
    current = os.environ.get("XLA_FLAGS", "")
    if os.environ.get(OPT_OUT) or not cpu_xla_flags_supported():
        return False
    extra = [f for f in CPU_XLA_FLAGS if f.split("=")[0] not in current]
    if extra:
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


def apply_default() -> bool:
    """What ``import jaxenergy`` does: :func:`set_cpu_xla_flags` unless JAX's backends exist.

    Returns whether the flags are in effect for this process's CPU backend.
    """
    if backends_initialized():
        return any(f.split("=")[0] in os.environ.get("XLA_FLAGS", "") for f in CPU_XLA_FLAGS)
    return set_cpu_xla_flags()
