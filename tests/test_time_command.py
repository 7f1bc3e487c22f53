"""scripts/time_command.py: whole-process figures of real runs (a sleep's wall time, a child's
CPU seconds and peak memory), the paired ratio, and bad arguments refused."""

import json
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCRIPT = os.path.join(ROOT, "scripts", "time_command.py")


def _run(*args):
    return subprocess.run([sys.executable, SCRIPT, *args], capture_output=True, text=True, timeout=120)


def test_figures_of_a_sleep_and_a_busy_loop_and_their_ratio():
    py = sys.executable
    busy = f"{py} -c 'import time; t = time.process_time()\nwhile time.process_time() - t < 0.3: pass\nb = bytearray(64 << 20)'"
    p = _run("-n", "2", "--warmup", "0", "--vs", busy, "--", py, "-c", "import time; time.sleep(0.3)")
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert out["runs"] == 2 and out["A"]["exit"] == [0, 0] and out["B"]["exit"] == [0, 0]
    assert out["A"]["wall_s"]["min"] >= 0.3 and out["A"]["cpu_s"]["median"] < 0.25   # sleeping, not working
    assert out["B"]["cpu_s"]["min"] >= 0.3                                           # the child's CPU time
    assert out["B"]["peak_mib"]["min"] >= 64 and out["A"]["peak_mib"]["max"] < out["B"]["peak_mib"]["min"] - 32
    assert out["A/B"]["cpu_s"]["max"] < 1.0 and set(out["A/B"]) == {"wall_s", "cpu_s"}


def test_bad_arguments_are_refused():
    p = _run("-n", "0", "--", sys.executable, "-c", "pass")
    assert p.returncode == 2 and "-n 0" in p.stderr
    p = _run("-n", "1")
    assert p.returncode == 2 and "expected a command" in p.stderr
