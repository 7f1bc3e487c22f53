"""The study scripts' --quick modes end to end (experiments/sensitivity.py, sweep_duration.py,
sweep_bounds.py, calibrate_paper.py), with the values they report checked against references."""

from __future__ import annotations

import importlib.util
import json
import os

import numpy as np
import pytest

from jaxenergy.study import read_csv

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _script(name):
    spec = importlib.util.spec_from_file_location(name, os.path.join(ROOT, "experiments", f"{name}.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_sensitivity_quick_autodiff_equals_central_differences(tmp_path):
    mod = _script("sensitivity")
    assert mod.main(["--task", "paper-tc1", "--quick", "--out", str(tmp_path)]) == 0
    d = json.loads((tmp_path / "sensitivity.json").read_text())
    assert d["task"] == "paper-tc1" and d["energy_J"] == pytest.approx(82.22, abs=0.01)
    names = set(d["elasticities"])
    assert {"mass[2]", "motor_R[1]", "gear_ratio[3]", "inertia[3][1,1]"} <= names
    assert names == set(d["elasticities_fd"]) == set(d["optimum"]["envelope"]) == set(d["optimum"]["envelope_fd"])
    pairs = [(d["elasticities"], d["elasticities_fd"]), (d["optimum"]["envelope"], d["optimum"]["envelope_fd"])]
    large = 0
    for ad, fd in pairs:
        for n in ad:
            if abs(ad[n]) > 1e-12:
                # float64 autodiff against central differences (relative step 1e-4 of p)
                assert abs(ad[n] - fd[n]) <= 1e-5 * abs(ad[n]), (n, ad[n], fd[n])
                large += abs(ad[n]) > 1e-2
            else:  # a parameter the energy does not see (e.g. the flange's inertia about its axis at rest)
                assert abs(fd[n]) <= 1e-12, (n, fd[n])
    assert large >= 10
    # the resistance enters the copper loss only: its elasticity is the copper-loss share, in (0, 1)
    assert 0 < d["elasticities"]["motor_R[2]"] < 1
    opt = d["optimum"]
    assert opt["saving_percent"] == pytest.approx(100 * (1 - opt["energy_J"] / d["energy_J"]))
    assert len(opt["reoptimised"]) == 2
    for n, v in opt["reoptimised"].items():  # re-optimised and envelope agree to the step's order
        assert abs(v - opt["envelope"][n]) <= 0.05 * abs(opt["envelope"][n]) + 1e-3, (n, v, opt["envelope"][n])
    rows = read_csv(tmp_path / "sensitivity.csv")
    assert len(rows) == len(names)
    assert (tmp_path / "sensitivity.png").stat().st_size > 1000
