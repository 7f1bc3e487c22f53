"""Test configuration: float64, strict promotion, seeded RNG, a compilation cache of the session."""

import atexit
import os
import shutil
import tempfile

import jax
import numpy as np
import pytest

from jaxenergy.config import enable_x64, set_cpu_xla_flags

# The command line, run in-process by the tests (cli.main), switches on JAX's persistent
# compilation cache in $JAXENERGY_CACHE_DIR, else ~/.cache/jaxenergy/xla: the tests use a
# folder of their own (removed at exit; subprocesses inherit it), or the one already set (CI).
if not os.environ.get("JAXENERGY_CACHE_DIR"):
    os.environ["JAXENERGY_CACHE_DIR"] = tempfile.mkdtemp(prefix="jaxenergy-test-cache-")
    atexit.register(shutil.rmtree, os.environ["JAXENERGY_CACHE_DIR"], ignore_errors=True)

# Before the first computation: the CPU flags cut compile times ~10x (docs/performance.md).
set_cpu_xla_flags()
enable_x64()
jax.config.update("jax_numpy_rank_promotion", "raise")


@pytest.fixture
def rng():
    """Seeded NumPy generator (each test gets the same stream)."""
    return np.random.default_rng(0)
