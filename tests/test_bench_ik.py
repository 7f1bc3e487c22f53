"""scripts/bench_ik.py: its batched kernels (``--batch C``, ``jax.lax.map`` over batches of
candidates) compute what the one-``vmap`` kernels compute, and a bad ``--batch`` is one clear
error (the script's figures in BENCHMARKS.md come from both forms)."""

import importlib.util
import os
import subprocess
import sys

import jax.numpy as jnp
import numpy as np

from jaxenergy.grid import time_grid
from jaxenergy.profiles import param_bounds
from jaxenergy.robot import ur5
from jaxenergy.taskfile import resolve_task

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCRIPT = os.path.join(ROOT, "scripts", "bench_ik.py")


def _load():
    spec = importlib.util.spec_from_file_location("bench_ik", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_batched_kernel_equals_the_one_vmap_kernel():
    """Three candidates in batches of two (the last one padded by lax.map) against one vmap:
    the closed form's joint angles, each candidate's own (a batch that mixed candidates up, or
    dropped the padding wrongly, differs by radians)."""
    bench = _load()
    task = resolve_task("paper-tc1")
    t = time_grid(task, jnp.float64)[::50]
    lo, hi = (np.asarray(x) for x in param_bounds(task, "poly5"))
    params = jnp.asarray(np.random.default_rng(1).uniform(lo, hi, (3, lo.size)))
    whole = np.asarray(bench.kernels(ur5(), task, t)["joint_state"](params))
    batched = np.asarray(bench.kernels(ur5(), task, t, batch=2)["joint_state"](params))
    assert whole.shape == batched.shape == (3, t.shape[0], 6)
    assert np.max(np.abs(whole[0] - whole[1])) > 1e-3  # the candidates differ
    np.testing.assert_allclose(batched, whole, rtol=0, atol=1e-13)


def test_negative_batch_is_one_clear_error():
    proc = subprocess.run([sys.executable, SCRIPT, "--batch", "-3"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "--batch -3: expected 0 (one vmap) or a positive number of candidates" in proc.stderr
