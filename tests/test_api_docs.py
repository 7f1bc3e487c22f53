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
    assert ns["v"]["ok"] is True                             # the optimum verifies in MuJoCo
    assert 0.0 < ns["r"].energy < float(ns["base"].energy[0])  # the optimum saves energy
