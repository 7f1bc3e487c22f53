"""scripts/bench.py: the --json object carries the keys the benchmark contract names, its anchors run, and its
energy check against the independent (Pinocchio + NumPy) reference passes - and fails the run
when the benchmarked kernel's energy is off."""

import importlib.util
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BENCH = os.path.join(ROOT, "scripts", "bench.py")
KEYS = ("pipeline_f64_samples_per_s", "pipeline_f32_samples_per_s", "grad_f64_samples_per_s",
        "rnea_f64_samples_per_s", "pinocchio_rnea_samples_per_s", "mjx_inverse_samples_per_s",
        "reproduce_wall_s", "compile_s", "device", "check_ok", "check_reference",
        "pinocchio_rnea_parallel_per_s", "pinocchio_rnea_parallel_threads", "pinocchio_rnea_derivatives_per_s",
        "pinocchio_rnea_derivatives_parallel_per_s")
# every anchor of the smallest run reports a rate
ANCHOR_RATES = ("pinocchio_rnea_samples_per_s", "pinocchio_rnea_parallel_per_s",
                "pinocchio_rnea_parallel_1thread_per_s", "pinocchio_rnea_derivatives_per_s",
                "mjx_inverse_samples_per_s", "rnea_f64_samples_per_s", "rnea_fused_f64_samples_per_s")


def _bench(*args):
    proc = subprocess.run([sys.executable, BENCH, *args, "--json"], capture_output=True, text=True, timeout=600)
    return proc, json.loads(proc.stdout)


@pytest.mark.slow  # ~60-150 s (bench --quick includes the gradients); CI's slow suite runs it
def test_bench_json_smallest_run():
    # --quick: small anchor batches, no gradient; K = 1, float64 and float32
    proc, out = _bench("--quick", "--ks", "1")
    assert proc.returncode == 0, proc.stderr[-2000:]
    for key in KEYS:
        assert key in out, key
    assert out["platform"] == "cpu"
    assert out["pipeline_f64_samples_per_s"] > 1e3 and out["pipeline_f32_samples_per_s"] > 1e3
    assert out["compile_s"] > 0
    assert out["flops_per_sample_f64"] > 1000
    # the anchors ran
    for key in ANCHOR_RATES:
        assert math.isfinite(out[key]) and out[key] > 0, (key, out[key])
    assert out["pinocchio_rnea_parallel_threads"] >= 1
    # the kernels agree with the independent reference, for both dtypes and both candidates
    assert out["check_ok"] is True
    assert out["check_reference"] == "pinocchio"
    rows = out["details"]["check"]["rows"]
    assert {(r["dtype"], r["candidate"]) for r in rows} == {
        (dt, c) for dt in ("float64", "float32") for c in ("nominal", "random1")}
    assert all(r["ok"] and r["rel_err"] <= r["rtol"] for r in rows)
    assert out["check_max_rel_err"]["float64"] < 1e-12
    assert all(t["ok"] for t in out["details"]["check"]["trajectories"])
    # and with the reference figure of test case 1 pinned at commit a823902
    assert abs(out["check_tc1_nominal_energy_J"] - 82.2183533434481) < 1e-9


@pytest.mark.slow  # ~12 s; the default-suite budget (tooling)
def test_bench_check_fails_on_a_wrong_kernel():
    # the benchmarked kernel's energies, off by 1e-6 relative: float64's tolerance is 1e-9
    proc, out = _bench("--ks", "1", "--dtypes", "float64", "--no-anchors", "--no-grad", "--repeats", "2",
                       "--self-test-perturb", "1e-6")
    assert proc.returncode != 0
    assert out["check_ok"] is False
    assert "ENERGY CHECK FAILED" in proc.stderr
    rows = out["details"]["check"]["rows"]
    assert rows and not any(r["ok"] for r in rows)
    assert all(abs(r["rel_err"] - 1e-6) < 1e-8 for r in rows)


def _load(name, path):
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_pin_reference_is_the_tests_model():
    """scripts/pin_reference.py (the bench's copy of the model builder) builds the model of
    tests/references.py: same torques and tool pose on random states, UR5 and a random robot."""
    import pinocchio as pin
    from references import pin_model, random_robot

    from jaxenergy.robot import ur5

    bench_ref = _load("pin_reference", os.path.join(ROOT, "scripts", "pin_reference.py"))
    rng = np.random.default_rng(0)
    for robot in (ur5(), random_robot(3)):
        a, b = pin_model(robot), bench_ref.pin_model(robot)
        q, qd, qdd = (rng.uniform(-3, 3, (16, 6)) for _ in range(3))
        da = a.createData()
        tau_a = np.stack([pin.rnea(a, da, *x) for x in zip(q, qd, qdd)])
        np.testing.assert_allclose(bench_ref.rnea_series(b, q, qd, qdd), tau_a, rtol=0, atol=1e-12)
        rot, pos = bench_ref.tool_poses(b, q)
        for i in range(len(q)):
            pin.framesForwardKinematics(a, da, q[i])
            ref = da.oMf[a.getFrameId("tool")]
            np.testing.assert_allclose(rot[i], ref.rotation, atol=1e-14)
            np.testing.assert_allclose(pos[i], ref.translation, atol=1e-14)


def test_check_without_pinocchio_uses_the_pinned_value_and_the_unfused_rnea(monkeypatch):
    """The fallback of a machine without Pinocchio: nominal against the pinned figure, the other
    candidate against NumPy's drive law on the library's unfused RNEA; both references agree
    with the Pinocchio one, and a perturbed energy still fails."""
    bench = _load("bench_script", BENCH)
    from jaxenergy.profiles import nominal_params
    from jaxenergy.robot import ur5
    from jaxenergy.taskfile import paper_tc1
    import jax
    import jax.numpy as jnp

    task, robot = paper_tc1(), ur5()
    params = np.stack([np.asarray(nominal_params(task, "poly5")),
                       bench.random_params(np, task, "poly5", 2, np.float64)[1]])

    def rows(energies):
        return [{"dtype": "float64", "K": 2, "candidate": c, "params": p, "energy_J": e}
                for c, p, e in zip(("nominal", "random1"), params, energies)]

    with_pin = rows([bench.TC1_NOMINAL_ENERGY, 1.0])
    bench.check_energies(jax, jnp, np, robot, task, "poly5", with_pin)
    reference = [r["reference_J"] for r in with_pin]

    def no_pinocchio():
        raise ImportError("no pinocchio here")

    monkeypatch.setattr(bench, "load_pin_reference", no_pinocchio)
    fallback = rows(reference)
    summary = bench.check_energies(jax, jnp, np, robot, task, "poly5", fallback)
    assert summary["ok"] and summary["reference"].startswith("pinned"), summary
    assert "pinned" in fallback[0]["reference"] and "unfused" in fallback[1]["reference"]
    assert all(r["rel_err"] < 1e-12 for r in fallback)
    wrong = rows(reference)
    assert not bench.check_energies(jax, jnp, np, robot, task, "poly5", wrong, perturb=1e-6)["ok"]
