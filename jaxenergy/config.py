"""Numerical configuration, switched on explicitly by entry points (CLI, scripts, tests, users).

Importing :mod:`jaxenergy` changes neither JAX's configuration nor ``XLA_FLAGS``: call
:func:`enable_x64` and :func:`set_cpu_xla_flags` (:mod:`jaxenergy._xla_flags`) first.
"""

from __future__ import annotations

import jax

# The CPU XLA flags live in a module that imports no JAX (the CLI sets them before importing
# it); re-exported here, beside enable_x64, for the entry points.
from jaxenergy._xla_flags import (CPU_XLA_FLAGS, CPU_XLA_FLAGS_JAXLIB,  # noqa: F401 (re-exported)
                                  cpu_xla_flags_supported, set_cpu_xla_flags)


def enable_x64(enable: bool = True) -> None:
    """Switch JAX to float64 (the default for every jaxenergy entry point)."""
    jax.config.update("jax_enable_x64", enable)
