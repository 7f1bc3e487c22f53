"""Numerical configuration, switched on explicitly by entry points (CLI, scripts, tests).

Importing :mod:`jaxenergy` never changes global JAX state; call :func:`enable_x64`
from an entry point instead.
"""

from __future__ import annotations

import os
import re

import jax


def enable_x64(enable: bool = True) -> None:
    """Switch JAX to float64 (the default for every jaxenergy entry point)."""
    jax.config.update("jax_enable_x64", enable)


# XLA's CPU fusion emitters turn the elementwise structure-of-arrays kernels of this
# package into slow loops; the legacy emitters fuse them well (docs/performance.md: 1.6e5
# against 6.4e5 samples/s for the pipeline at the same load).
CPU_XLA_FLAGS = ("--xla_cpu_use_fusion_emitters=false",)

# XLA aborts the process on a flag it does not know, and jaxlib 0.11 removed this one
# (measured on the device machine, jaxlib 0.11.2: "Unknown flag in XLA_FLAGS"). The flags
# are added only for the jaxlib versions known to accept them: [min, max) below.
CPU_XLA_FLAGS_JAXLIB = ((0, 4), (0, 11))


def _jaxlib_version() -> tuple[int, ...] | None:
    from importlib import metadata

    try:
        text = metadata.version("jaxlib")
    except metadata.PackageNotFoundError:
        return None
    return tuple(int(x) for x in re.findall(r"\d+", text)[:3])


def cpu_xla_flags_supported(version: tuple[int, ...] | None = None) -> bool:
    """Whether the installed jaxlib (or ``version``) accepts :data:`CPU_XLA_FLAGS`."""
    version = _jaxlib_version() if version is None else version
    if version is None:
        return False
    lo, hi = CPU_XLA_FLAGS_JAXLIB
    return lo <= tuple(version[:2]) < hi


def set_cpu_xla_flags() -> bool:
    """Add the CPU XLA flags jaxenergy's kernels are tuned for to ``XLA_FLAGS``.

    Must run before JAX initialises its backend (i.e. before the first computation).
    Entry points call it; library modules never do. Flags the user already set win.
    A jaxlib outside :data:`CPU_XLA_FLAGS_JAXLIB` gets none (XLA would abort on an unknown
    flag); so does a process with ``JAXENERGY_NO_CPU_FLAGS`` set. Returns whether flags
    were added or already present.
    """
    current = os.environ.get("XLA_FLAGS", "")
    if os.environ.get("JAXENERGY_NO_CPU_FLAGS") or not cpu_xla_flags_supported():
        return False
    extra = [f for f in CPU_XLA_FLAGS if f.split("=")[0] not in current]
    if extra:
        os.environ["XLA_FLAGS"] = " ".join([current, *extra]).strip()
    return True
