"""docs/api.md: every python block runs, in order, in one namespace (the documented API works);
README.md's Python example runs as a user runs it (slow)."""

import contextlib
import io
import os
import re

import pytest

from paths import user_environ

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def blocks():
    text = open(os.path.join(ROOT, "docs", "api.md"), encoding="utf-8").read()
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


def test_api_examples_run():
    code = blocks()
    assert len(code) >= 9
    from jaxenergy import profiles

    ns: dict = {}
    out = io.StringIO()
    registered = set(profiles.PROFILES)
    try:
        with contextlib.redirect_stdout(out):
            for i, block in enumerate(code):
                exec(compile(block, f"docs/api.md block {i + 1}", "exec"), ns)
    finally:  # the page registers a profile family: leave the registry as it was for other tests
        for name in set(profiles.PROFILES) - registered:
            del profiles.PROFILES[name]
    printed = out.getvalue()
    assert "82.22 J, index 0.0477" in printed               # the documented nominal figures
    assert "False 1.6666666666666" in printed                # the record's JSON: 1 m at 1 / 0.6 m/s
    assert ns["v"]["ok"] is True                             # the optimum verifies in MuJoCo
    assert 0.0 < ns["r"].energy < float(ns["base"].energy[0])  # the optimum saves energy


def test_former_names_warn_and_agree():
    """The former entry points (CHANGELOG.md, "Deprecated") warn and give the new ones' values."""
    import warnings

    import jax.numpy as jnp
    import pytest

    import jaxenergy as je
    from jaxenergy import metrics, optimizer, paper

    je.enable_x64()
    task, robot = je.paper_tc1(), je.ur5()
    new = float(je.evaluate(task).energy)
    assert abs(new - 82.22) < 0.005
    with pytest.warns(DeprecationWarning, match="evaluate_profile.*use evaluate"):
        assert float(je.evaluate_profile(task, "none").energy) == new
    with pytest.warns(DeprecationWarning, match="evaluate_params"):
        assert float(je.evaluate_params(robot, jnp.zeros(0), task, "none").energy) == new
    with pytest.warns(DeprecationWarning, match=r"time_series\(robot, params, task, kind"):
        t, _, s = je.time_series(robot, jnp.zeros(0), task, "none")
    t2, _, s2 = je.time_series(task)
    assert (t == t2).all() and (s.drawn == s2.drawn).all()
    for name, module in (("evaluate", metrics), ("optimize", optimizer), ("reproduce", paper)):
        with pytest.warns(DeprecationWarning, match=f"jaxenergy.{name}.{name}"):
            assert getattr(getattr(je, name), name) is getattr(module, name)
    with pytest.warns(DeprecationWarning, match="jaxenergy.optimize.OptimizerOptions"):
        assert je.optimize.OptimizerOptions is optimizer.OptimizerOptions
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the new names do not warn
        je.evaluate(task), je.OptimizerOptions, je.time_series(task)
    with pytest.warns(DeprecationWarning, match="Metrics is deprecated.*record.Figures"):
        assert je.Metrics is je.Figures
    rec, summary = pytest.deprecated_call(je.evaluate_profile_with_limits, task, "none")
    assert isinstance(rec, je.Figures) and summary is rec.limits and float(rec.energy) == new
    with pytest.raises(AttributeError):
        je.no_such_name


@pytest.mark.slow  # a fresh process compiles the full-robot gradient (about 10 CPU s)
def test_readme_example_runs_and_its_gradient_equals_the_default_compile():
    """README.md's Python block, run as a user runs it (a fresh process): the documented nominal
    figures, and the one-shot gradient equal to the default compile's to 1e-12 of each leaf's
    largest component (the backend optimisation level moves the last bits only)."""
    import subprocess
    import sys

    text = open(os.path.join(ROOT, "README.md"), encoding="utf-8").read()
    code = re.search(r"```python\n(.*?)```", text.split("## Python", 1)[1], re.S).group(1)
    check = """
import numpy as np
ref = jax.jit(jax.grad(energy))(robot)
worst = max(float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / np.max(np.abs(np.asarray(b))))
            for a, b in zip(jax.tree_util.tree_leaves(grads), jax.tree_util.tree_leaves(ref)) if np.any(np.asarray(b)))
print("WORST", worst)
"""
    out = subprocess.run([sys.executable, "-c", code + check], capture_output=True, text=True, timeout=1200,
                         env=user_environ())  # compiled as a user's process compiles (no test flag)
    assert out.returncode == 0, out.stderr[-2000:]
    first = out.stdout.splitlines()[0].split()
    assert abs(float(first[0]) - 82.22) < 0.005 and abs(float(first[1]) - 0.04765) < 5e-6   # README's comment
    worst = float(re.search(r"WORST (\S+)", out.stdout).group(1))
    assert worst < 1e-12
