"""Numerical configuration, switched on explicitly by entry points (CLI, scripts, tests).

Importing :mod:`jaxenergy` never changes JAX's configuration (call :func:`enable_x64` from an
entry point); it adds the CPU XLA flags of :func:`set_cpu_xla_flags` to ``XLA_FLAGS`` while JAX
has no backend yet (:mod:`jaxenergy._xla_flags`; opt out with ``JAXENERGY_NO_CPU_FLAGS=1``).
"""

from __future__ import annotations

import jax

from jaxenergy._xla_flags import (CPU_XLA_FLAGS, CPU_XLA_FLAGS_JAXLIB,  # noqa: F401 (re-exported)
                                  cpu_xla_flags_supported, jaxlib_version as _jaxlib_version)
from jaxenergy._xla_flags import set_cpu_xla_flags as _set_cpu_xla_flags


def enable_x64(enable: bool = True) -> None:
    """Switch JAX to float64 (the default for every jaxenergy entry point)."""
    jax.config.update("jax_enable_x64", enable)


def set_cpu_xla_flags() -> bool:
    """Add the CPU XLA flags jaxenergy's kernels are tuned for to ``XLA_FLAGS``.

    Must run before JAX initialises its backend (i.e. before the first computation).
    ``import jaxenergy`` calls it when that still holds; entry points call it again (a no-op
    then), so that a script importing JAX first still gets it. Flags the user already set win.
    A jaxlib outside :data:`CPU_XLA_FLAGS_JAXLIB` gets none (XLA would abort on an unknown
    flag); so does a process with ``JAXENERGY_NO_CPU_FLAGS`` set. Returns whether flags
    were added or already present.
    """
    return _set_cpu_xla_flags()
