"""Test configuration: which package is tested, time limits, float64, strict promotion, seeded
RNG, a compilation cache of the session."""

import atexit
import os
import shutil
import sysconfig
import tempfile

import jax
import numpy as np
import pytest

import jaxenergy
from jaxenergy.config import enable_x64, set_cpu_xla_flags
from paths import INSTALLED, ROOT

# Installed mode (CI): the package must come from site-packages, never from the checkout, so a
# module or data file the wheel leaves out fails the tests that need it. PYTHONSAFEPATH keeps
# subprocesses started in the checkout (cwd, a script's folder) from importing it too; a study
# script run as a subprocess that inserts the checkout into its own path still would (none of
# the tests does: they load experiments/*.py in-process, where jaxenergy is already imported).
if INSTALLED:
    _where = os.path.realpath(jaxenergy.__file__)
    _site = os.path.realpath(sysconfig.get_paths()["purelib"])
    if not _where.startswith(_site + os.sep) or _where.startswith(os.path.realpath(ROOT) + os.sep):
        raise pytest.UsageError(f"JAXENERGY_TEST_INSTALLED=1 but jaxenergy was imported from {_where}: expected "
                                f"the installed package under {_site} (run pytest outside the checkout)")
    os.environ["PYTHONSAFEPATH"] = "1"
    # scripts/bench.py puts this folder (else the checkout) first on its path: an empty one
    os.environ.setdefault("JAXENERGY_BENCH_ROOT", tempfile.mkdtemp(prefix="jaxenergy-no-source-"))

# Time limits (pytest-timeout; the default suite's 600 s is pyproject.toml's): a slow test gets
# 1,800 s unless it carries its own @pytest.mark.timeout.
SLOW_TIMEOUT_S = 1800


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.get_closest_marker("slow") and not item.get_closest_marker("timeout"):
            item.add_marker(pytest.mark.timeout(SLOW_TIMEOUT_S))


# The command line, run in-process by the tests (cli.main), switches on JAX's persistent
# compilation cache in $JAXENERGY_CACHE_DIR, else ~/.cache/jaxenergy/xla. The tests use a
# folder of their own, removed at exit and inherited by their subprocesses, unless one is set
# already (CI sets none: each run starts from an empty cache).
if not os.environ.get("JAXENERGY_CACHE_DIR"):
    os.environ["JAXENERGY_CACHE_DIR"] = tempfile.mkdtemp(prefix="jaxenergy-test-cache-")
    atexit.register(shutil.rmtree, os.environ["JAXENERGY_CACHE_DIR"], ignore_errors=True)

# Before the first computation (import jaxenergy above has set it already; a no-op then): without
# the CPU flag XLA:CPU compiles take about twice as long (docs/performance.md).
set_cpu_xla_flags()
enable_x64()
jax.config.update("jax_numpy_rank_promotion", "raise")


@pytest.fixture
def rng():
    """Seeded NumPy generator (each test gets the same stream)."""
    return np.random.default_rng(0)
