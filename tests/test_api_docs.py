"""docs/api.md: every python block runs, in order, in one namespace (the documented API works)."""

import contextlib
import io
import os
import re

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
