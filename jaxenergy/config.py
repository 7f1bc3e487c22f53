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


#: The young generation's collection threshold of :func:`collect_garbage_rarely` (Python's
#: default is 700 allocations).
GC_YOUNG_THRESHOLD = 10_000


def collect_garbage_rarely(young: int = GC_YOUNG_THRESHOLD) -> None:
    """Set Python's cyclic garbage collector up for a process that traces many programs.

    Tracing, lowering and transposing allocate millions of short-lived objects; Python's
    collector then scans the young generation every 700 allocations and, often, every live
    object. This collects once, moves what is alive now (the imported modules, jax's own
    tables) out of every later collection (:func:`gc.freeze`) and collects the young generation
    every ``young`` allocations (the older generations' thresholds stay relative to it). The
    results are unchanged; memory held by reference cycles is freed a little later. Entry
    points call it after their imports (the CLI, the test suite); importing jaxenergy never
    does (a library import changes no process-wide setting). docs/performance.md, "Garbage
    collection", has the measurements.
    """
    import gc

    from jaxenergy.errors import OptionsError

    if isinstance(young, bool) or not isinstance(young, int) or young <= 0:
        raise OptionsError(f"young generation threshold {young!r}: expected a positive whole number of allocations")
    gc.collect()
    gc.freeze()
    _, middle, old = gc.get_threshold()
    gc.set_threshold(young, middle, old)
