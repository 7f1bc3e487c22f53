"""config: the CPU XLA flags are added only for jaxlib versions that accept them, by
``import jaxenergy`` itself while JAX has no backend, and never against the user's choice."""

import os
import subprocess
import sys

from jaxenergy import _xla_flags, config
from paths import source_pythonpath

FLAG = "--xla_cpu_use_fusion_emitters=false"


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


def test_import_applies_flags_before_the_backend():
    # a jaxlib that takes no CPU flag is outside constraints.in's bound: a failure, not a skip
    assert config.cpu_xla_flags_supported(), f"jaxlib {_xla_flags.jaxlib_version()}: outside constraints.in"
    # the README's Python example: import, then compute; no call to remember
    assert _flags_after("import jaxenergy") == repr(FLAG)
    assert _flags_after("import jax, jaxenergy") == repr(FLAG)  # importing JAX creates no backend
    # a backend that exists already read XLA_FLAGS: adding the flag then would only mislead
    assert _flags_after("import jax.numpy as jnp; jnp.ones(2).block_until_ready(); import jaxenergy") == "None"
    assert _flags_after("import jaxenergy", JAXENERGY_NO_CPU_FLAGS="1") == "None"
    assert _flags_after("import jaxenergy", XLA_FLAGS="--xla_cpu_use_fusion_emitters=true") == \
        repr("--xla_cpu_use_fusion_emitters=true")
    # importing the package still imports neither JAX nor MuJoCo (``jaxenergy --help`` answers at once)
    assert _flags_after("import jaxenergy, sys; assert 'jax' not in sys.modules and 'mujoco' not in sys.modules") \
        == repr(FLAG)
