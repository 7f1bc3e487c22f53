"""scripts/bench.py: the --json object carries the keys issue 5 names and a correct check."""

import json
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
KEYS = ("pipeline_f64_samples_per_s", "pipeline_f32_samples_per_s", "grad_f64_samples_per_s",
        "rnea_f64_samples_per_s", "pinocchio_rnea_samples_per_s", "mjx_inverse_samples_per_s",
        "reproduce_wall_s", "compile_s", "device")


def test_bench_json_smallest_run():
    proc = subprocess.run([sys.executable, os.path.join(ROOT, "scripts", "bench.py"), "--ks", "1",
                           "--dtypes", "float64,float32", "--no-grad", "--no-anchors", "--repeats", "2", "--json"],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = json.loads(proc.stdout)
    for key in KEYS:
        assert key in out, key
    assert out["platform"] == "cpu"
    assert out["pipeline_f64_samples_per_s"] > 1e3 and out["pipeline_f32_samples_per_s"] > 1e3
    assert out["compile_s"] > 0
    # the bench checks its kernels against the reference figure of test case 1
    assert abs(out["check_tc1_nominal_energy_J"] - 82.2183533434481) < 1e-9
    assert out["flops_per_sample_f64"] > 1000
