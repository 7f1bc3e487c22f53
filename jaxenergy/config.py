"""Numerical configuration, switched on explicitly by entry points (CLI, scripts, tests).

Importing :mod:`jaxenergy` never changes JAX's configuration (call :func:`enable_x64` from an
entry point); it adds the CPU XLA flags of :func:`set_cpu_xla_flags` to ``XLA_FLAGS`` while JAX
has no backend yet (:mod:`jaxenergy._xla_flags`; opt out with ``JAXENERGY_NO_CPU_FLAGS=1``).
"""

from __future__ import annotations

import jax

# The CPU XLA flags live in a module that imports no JAX (``import jaxenergy`` applies them);
# re-exported here, beside enable_x64, for the entry points.
from jaxenergy._xla_flags import (CPU_XLA_FLAGS, CPU_XLA_FLAGS_JAXLIB,  # noqa: F401 (re-exported)
                                  cpu_xla_flags_supported, set_cpu_xla_flags)


def enable_x64(enable: bool = True) -> None:
    """Switch JAX to float64 (the default for every jaxenergy entry point)."""
    jax.config.update("jax_enable_x64", enable)
