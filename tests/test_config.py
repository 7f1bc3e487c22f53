"""config: the CPU XLA flags are added by an explicit call only (never by ``import jaxenergy``),
only for jaxlib versions that accept them, never against the user's choice, and not once
JAX's backend exists (where they could no longer act).
The garbage collector's set-up likewise: only by the explicit call (the CLI makes it), never by
an import."""

import ast
import os
import subprocess
import sys

import pytest

from jaxenergy import _xla_flags, config
from paths import source_pythonpath

FLAG = "--xla_cpu_use_fusion_emitters=false"


@pytest.fixture(autouse=True)
def _no_backend_yet(monkeypatch):
    """The calls below act as before JAX's first computation (this process may have made one)."""
    monkeypatch.setattr(_xla_flags, "backends_initialized", lambda: False)


def test_flags_gated_by_jaxlib_version(monkeypatch):
    assert config.cpu_xla_flags_supported((0, 10, 2))
    # jaxlib 0.11.2 aborts the process on the flag (measured on the device machine)
    assert not config.cpu_xla_flags_supported((0, 11, 2))
    monkeypatch.delenv("JAXENERGY_NO_CPU_FLAGS", raising=False)
    monkeypatch.setenv("XLA_FLAGS", "--xla_foo=1")
    monkeypatch.setattr(_xla_flags, "jaxlib_version", lambda: (0, 11, 2))
    assert config.set_cpu_xla_flags() is False
    assert os.environ["XLA_FLAGS"] == "--xla_foo=1"
    monkeypatch.setattr(_xla_flags, "jaxlib_version", lambda: (0, 10, 2))
    assert config.set_cpu_xla_flags() is True
    assert os.environ["XLA_FLAGS"] == "--xla_foo=1 " + FLAG
    monkeypatch.setenv("JAXENERGY_NO_CPU_FLAGS", "1")
    monkeypatch.setenv("XLA_FLAGS", "")
    assert config.set_cpu_xla_flags() is False
    assert os.environ["XLA_FLAGS"] == ""


def test_user_flag_wins(monkeypatch):
    monkeypatch.delenv("JAXENERGY_NO_CPU_FLAGS", raising=False)
    monkeypatch.setattr(_xla_flags, "jaxlib_version", lambda: (0, 10, 2))
    monkeypatch.setenv("XLA_FLAGS", "--xla_cpu_use_fusion_emitters=true")
    assert config.set_cpu_xla_flags() is True
    assert os.environ["XLA_FLAGS"] == "--xla_cpu_use_fusion_emitters=true"


def _flags_after(code, **env):
    """XLA_FLAGS as a fresh interpreter sees it after ``code``."""
    e = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "JAXENERGY_NO_CPU_FLAGS")}
    e.update(env, PYTHONPATH=source_pythonpath())
    p = subprocess.run([sys.executable, "-c", code + "\nimport os; print(repr(os.environ.get('XLA_FLAGS')))"],
                       env=e, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]
    return p.stdout.strip().splitlines()[-1]


def test_only_the_explicit_call_sets_the_flag():
    # a jaxlib that takes no CPU flag is outside constraints.in's bound: a failure, not a skip
    assert config.cpu_xla_flags_supported(), f"jaxlib {_xla_flags.jaxlib_version()}: outside constraints.in"
    # no import side effect, not even when the API is loaded
    assert _flags_after("import jaxenergy") == "None"
    assert _flags_after("import jaxenergy as je; je.evaluate, je.ur5") == "None"
    # the README's set-up line
    assert _flags_after("import jaxenergy as je; je.set_cpu_xla_flags()") == repr(FLAG)
    assert _flags_after("import jax, jaxenergy as je; je.set_cpu_xla_flags()") == repr(FLAG)  # no backend yet
    # a backend that exists already read XLA_FLAGS: adding the flag then would only mislead
    late = ("import warnings, jax.numpy as jnp, jaxenergy as je; jnp.ones(2).block_until_ready()\n"
            "with warnings.catch_warnings(record=True) as w:\n    warnings.simplefilter('always')\n"
            "    assert je.set_cpu_xla_flags() is False and 'backend' in str(w[0].message)")
    assert _flags_after(late) == "None"
    assert _flags_after("import jaxenergy as je; je.set_cpu_xla_flags()", JAXENERGY_NO_CPU_FLAGS="1") == "None"
    assert _flags_after("import jaxenergy as je; je.set_cpu_xla_flags()",
                        XLA_FLAGS="--xla_cpu_use_fusion_emitters=true") == repr("--xla_cpu_use_fusion_emitters=true")
    # importing the package imports neither JAX nor MuJoCo (``jaxenergy --help`` answers at once)
    assert _flags_after("import jaxenergy, sys; assert 'jax' not in sys.modules and 'mujoco' not in sys.modules; "
                        "jaxenergy.set_cpu_xla_flags(); assert 'jax' not in sys.modules") == repr(FLAG)


def test_the_cli_sets_the_flag_before_jax_computes():
    """``cli.main`` calls :func:`set_cpu_xla_flags` before the command runs (its source, read)."""
    import inspect

    from jaxenergy import cli

    src = inspect.getsource(cli.main)
    assert src.index("set_cpu_xla_flags()") < src.index("args.func(args)")


def test_the_tests_compile_at_backend_level_0_and_user_subprocesses_do_not():
    """tests/paths.py: the suite's XLA_FLAGS carry the backend optimisation level 0 (unless
    JAXENERGY_TEST_FULL_COMPILE=1), and user_environ drops that flag alone."""
    from paths import FULL_COMPILE, TEST_XLA_FLAG, user_environ

    flags = os.environ.get("XLA_FLAGS", "").split()
    assert (TEST_XLA_FLAG in flags) != FULL_COMPILE
    env = user_environ({"XLA_FLAGS": f"--xla_foo=1 {TEST_XLA_FLAG} --xla_bar=2", "PATH": "/bin"})
    assert env == {"XLA_FLAGS": "--xla_foo=1 --xla_bar=2", "PATH": "/bin"}
    assert "XLA_FLAGS" not in user_environ({"XLA_FLAGS": TEST_XLA_FLAG})


def _gc_after(code):
    """The garbage collector's thresholds and frozen count as a fresh interpreter sees them after ``code``."""
    e = dict(os.environ, PYTHONPATH=source_pythonpath())
    p = subprocess.run([sys.executable, "-c", code + "\nimport gc; print(gc.get_threshold(), gc.get_freeze_count())"],
                       env=e, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]
    return p.stdout.strip().splitlines()[-1]


def test_garbage_collector_set_up_by_the_explicit_call_only():
    default = _gc_after("pass")  # this Python's own thresholds, nothing frozen
    assert default.endswith(" 0"), default
    # importing the package and the API changes nothing
    assert _gc_after("import jaxenergy as je; je.evaluate, je.ur5; import jax") == default
    young, middle, old = ast.literal_eval(default.rsplit(" ", 1)[0])
    assert young != 10_000  # else the call below could not be told from the default
    tuned = _gc_after("import jaxenergy as je; je.collect_garbage_rarely()")
    thresholds, frozen = tuned.rsplit(" ", 1)
    assert thresholds == str((10_000, middle, old)), tuned  # the older generations' as they were
    assert int(frozen) > 10_000, tuned  # JAX's and the package's modules are out of later scans
    assert _gc_after("import jaxenergy as je; je.collect_garbage_rarely(50_000)").startswith(f"(50000, {middle}, {old}) ")


@pytest.mark.parametrize("bad", [0, -5, 2.5, True, "1000"])
def test_garbage_collector_threshold_checked(bad):
    from jaxenergy.errors import OptionsError

    with pytest.raises(OptionsError, match=f"young generation threshold {bad!r}: expected a positive whole number"):
        config.collect_garbage_rarely(bad)


def test_the_command_line_sets_the_collector_up_before_its_work(monkeypatch, tmp_path):
    from jaxenergy import cli

    calls = []
    monkeypatch.setattr(config, "collect_garbage_rarely", lambda: calls.append("gc"))
    missing = str(tmp_path / "missing.json")
    assert cli.main(["verify", missing, "--no-cache"]) == cli.EXIT_USAGE  # after the set-up, the file is missing
    assert calls == ["gc"]
