"""Where the tests find the checkout's files, and whether they test an installed package.

``ROOT`` is the checkout (the folder above ``tests/``): committed results, models, scripts and
docs are read from there, never through ``jaxenergy.__file__``. With
``JAXENERGY_TEST_INSTALLED=1`` (CI, ``make test INSTALLED=1``) the package under test is the
one installed in the interpreter's site-packages from the wheel; ``tests/conftest.py`` fails
the run if ``jaxenergy`` was imported from anywhere else, and subprocesses get no source path.
"""

from __future__ import annotations

import collections.abc
import os

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MODELS = os.path.join(ROOT, "tests", "models")
RESULTS = os.path.join(ROOT, "experiments", "results")
INSTALLED = os.environ.get("JAXENERGY_TEST_INSTALLED") == "1"

# The tests compile with XLA's backend (LLVM) optimisation at level 0: the suites are
# compile-bound, and the same programs then compile in about 0.7x the CPU time, run about 2x
# slower and agree with the full compile to the last bits (FMA contraction; BENCHMARKS.md,
# "Test suites"). The commands, the API and the benchmarks compile in full, and
# ``JAXENERGY_TEST_FULL_COMPILE=1`` runs the tests so too. ``tests/conftest.py`` adds the flag
# to ``XLA_FLAGS`` before JAX's first computation; subprocesses inherit it, except where a test
# runs a block as a user does (:func:`user_environ`).
TEST_XLA_FLAG = "--xla_backend_optimization_level=0"
FULL_COMPILE = os.environ.get("JAXENERGY_TEST_FULL_COMPILE") == "1"


def add_test_xla_flag() -> None:
    """Add :data:`TEST_XLA_FLAG` to ``XLA_FLAGS`` (unless :data:`FULL_COMPILE`, or a backend
    optimisation level is set there already)."""
    current = os.environ.get("XLA_FLAGS", "")
    if not FULL_COMPILE and "--xla_backend_optimization_level" not in current:
        os.environ["XLA_FLAGS"] = f"{current} {TEST_XLA_FLAG}".strip()


def run_in_full_compile(module: str, function: str, timeout: float = 1500) -> None:
    """Run ``tests/<module>.py``'s ``function()`` in a fresh interpreter that compiles in full
    (:func:`user_environ`; float64, the CPU flag, strict rank promotion and the session's
    caches, as tests/conftest.py sets them). For the tests that replay committed optimiser
    output to the last digits: the optimiser's descent amplifies the level-0 compile's
    last-bit differences (an optimum moved by 2e-9 rad). An assertion fails the test with the
    subprocess's output."""
    import subprocess
    import sys

    code = (f"import sys; sys.path.insert(0, {os.path.join(ROOT, 'tests')!r})\n"
            "import jax, jaxenergy as je\n"
            "je.set_cpu_xla_flags(); je.enable_x64(); jax.config.update('jax_numpy_rank_promotion', 'raise')\n"
            "from jaxenergy.batch import enable_compilation_cache; enable_compilation_cache()\n"
            f"import {module}; {module}.{function}()\n")
    env = user_environ()
    env["PYTHONPATH"] = source_pythonpath()
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=timeout, env=env)
    assert out.returncode == 0, f"{module}.{function}() in full compile:\n{out.stdout[-3000:]}\n{out.stderr[-6000:]}"


def user_environ(env: dict | None = None) -> dict:
    """``env`` (default: this process's environment) without :data:`TEST_XLA_FLAG`: a
    subprocess that compiles as a user's process does."""
    env = dict(os.environ if env is None else env)
    flags = " ".join(f for f in env.get("XLA_FLAGS", "").split() if f != TEST_XLA_FLAG)
    if flags:
        env["XLA_FLAGS"] = flags
    else:
        env.pop("XLA_FLAGS", None)
    return env


def source_pythonpath() -> str:
    """The PYTHONPATH a subprocess needs to import the package under test: the checkout when
    testing the tree, nothing extra when testing the installed package."""
    extra = os.environ.get("PYTHONPATH", "")
    if INSTALLED:
        return extra
    return ROOT + (os.pathsep + extra if extra else "")


class Lazy(collections.abc.Mapping):
    """A module's table of values built on first use: every xdist worker imports every test
    module to collect it, and only the worker that runs the file should pay for its values
    (tasks of waypoints build their path tables, the architecture check parses the package)."""

    def __init__(self, build: dict):
        self._build, self._values = build, {}

    def __getitem__(self, key):
        if key not in self._values:
            self._values[key] = self._build[key]()
        return self._values[key]

    def __iter__(self):
        return iter(self._build)

    def __len__(self):
        return len(self._build)
