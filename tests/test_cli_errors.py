"""Bad task files and arguments on the command line: exit status 2, one line on stderr naming
the value and what was expected, no traceback (the rules: jaxenergy/taskfile.py's docstring and
docs/model.md, "Task files and input validation"). Negative numbers are values, not options.

Most cases call :func:`jaxenergy.cli.main` in-process (they fail before any JAX computation);
three run the installed console script / ``python -m`` in a subprocess to check the real
process: exit status, stderr, no traceback.
"""

import json
import os
import subprocess
import sys

import pytest

from jaxenergy import cli
from jaxenergy.taskfile import paper_tc1
from jaxenergy.taskfile import task_to_toml

TC1 = task_to_toml(paper_tc1())


def _file(tmp_path, old, new, name="bad.toml"):
    assert old in TC1, old
    path = tmp_path / name
    path.write_text(TC1.replace(old, new, 1))
    return str(path)


def _run_main(capsys, argv):
    rc = cli.main(argv)
    out, err = capsys.readouterr()
    return rc, out, err


def _assert_one_line_error(rc, err, parts):
    assert rc == 2
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("jaxenergy: error: ")
    assert "Traceback" not in err
    for part in parts:
        assert part in lines[0], (part, lines[0])


# (replacement in the paper-tc1 file, parts of the message): one per rule of the task-file format
FILE_CASES = {
    "unknown key": ("ramp = 0.15", "ramp = 0.15\nspeed = 3", ["[path] speed = 3", "unknown key"]),
    "unknown table": ("[sampling]", "[foo]\nx = 1\n[sampling]", ["[foo]", "unknown table"]),
    "wrong type": ("duration = 0.75", 'duration = "fast"', ['[path] duration = "fast"', "expected"]),
    "wrong length": ("start = [-0.5, 0.5, 0.3]", "start = [1, 2]", ["[path] start = [1, 2]", "list of 3"]),
    "non-finite": ("end = [0.5, 0.5, 0.3]", "end = [0.5, nan, 0.3]", ["[path] end[1] = nan", "finite"]),
    "negative duration": ("duration = 0.75", "duration = -1.0", ["[path] duration = -1.0", "positive"]),
    "zero duration": ("duration = 0.75", "duration = 0.0", ["[path] duration = 0.0", "positive"]),
    "ramp too long": ("ramp = 0.15", "ramp = 0.4", ["[path] ramp = 0.4", "ramp <= duration / 2 = 0.375"]),
    "bounds reversed": ("bound = 0.3490658503988659", "lower = [0, 0.2, 4.8]\nupper = [0, -0.2, 5.0]",
                        ["[orientation] upper[1] (pitch) = -0.2", "bounds reversed"]),
    "dt not below duration": ("dt = 0.001", "dt = 1.0", ["[sampling] dt = 1.0", "dt < duration = 0.75"]),
    "no such free angle": ('free = ["pitch", "yaw"]', 'free = ["pitch", "spin"]',
                           ['[orientation] free[1] = "spin"', '"roll", "pitch", "yaw"']),
    "invalid TOML": ("[path]", "[path", ["invalid TOML"]),
}


@pytest.mark.parametrize("case", list(FILE_CASES))
def test_bad_task_file(tmp_path, capsys, case):
    old, new, parts = FILE_CASES[case]
    path = _file(tmp_path, old, new)
    rc, out, err = _run_main(capsys, ["evaluate", path])
    _assert_one_line_error(rc, err, [f"task file {path}: ", *parts])
    assert out == ""


@pytest.mark.parametrize("argv, parts", [
    (["evaluate", "paper-tc1", "--profile", "spline"], ['profile "spline": unknown', "linear"]),
    (["evaluate", "paper-tc1", "--profile", "linear", "--params", "0.1,0.2"],
     ["params = [0.1, 0.2]", "expected 4 values [pitch0, pitch_f, yaw0, yaw_f]"]),
    (["evaluate", "paper-tc1", "--profile", "constant", "--params", "0.5,4.7"],
     ["params[0] (pitch) = 0.5", "bounds of pitch [-0.349066, 0.349066] rad"]),
    (["evaluate", "paper-tc1", "--profile", "linear", "--params", "0,0,4.7,5.5"],
     ["params[3] (yaw_f) = 5.5", "bounds of yaw"]),
    (["evaluate", "paper-tc1", "--profile", "constant", "--params", "nan,4.7"], ["params[0] (pitch) = nan", "finite"]),
    # a negative first value is the option's value (not "expected one argument")
    (["evaluate", "paper-tc1", "--profile", "constant", "--params", "-0.5,4.7"],
     ["params[0] (pitch) = -0.5", "bounds of pitch"]),
    (["evaluate", "paper-tc1", "--profile", "trapezoidal", "--params", "-0.349,0.349,4.363,4.363"],
     ["params[2] (yaw0) = 4.363", "bounds of yaw"]),
    (["evaluate", "paper-tc1", "--profile", "constant", "--params", "-1e-3"],
     ["params = [-0.001]", "expected 2 values"]),
    (["evaluate", "paper-tc1", "--profile", "constant", "--params", "0.1,fast"], ["'fast'", "comma-separated"]),
    (["evaluate", "no-such-task"], ["task file no-such-task: not found", "paper-tc1, paper-tc2"]),
    (["evaluate", "paper-tc1", "--bogus"], ["unrecognized arguments: --bogus"]),
])
def test_bad_arguments(capsys, argv, parts):
    try:
        rc, out, err = _run_main(capsys, argv)
    except SystemExit as e:  # argparse errors exit through the parser
        rc, err = e.code, capsys.readouterr().err
    _assert_one_line_error(rc, err, parts)


def test_join_negative_values():
    j = cli.join_negative_values
    assert j(["evaluate", "t", "--params", "-0.349,0.349", "--json"]) == ["evaluate", "t", "--params=-0.349,0.349",
                                                                         "--json"]
    assert j(["verify", "r.json", "--kp", "-1e-3", "--kd", "-.5"]) == ["verify", "r.json", "--kp=-1e-3", "--kd=-.5"]
    assert j(["--params", "0.1,-0.2"]) == ["--params", "0.1,-0.2"]          # not negative first: untouched
    assert j(["--params", "--json"]) == ["--params", "--json"]              # a missing value stays an error
    assert j(["--profile", "-1"]) == ["--profile", "-1"]                    # not an option that takes numbers
    assert j(["--", "--params", "-1"]) == ["--", "--params", "-1"]          # nothing after --


def test_negative_params_evaluate(capsys):
    """``--params`` with a negative first value runs (as users type it, and in the = form)."""
    params = [-0.349, 0.349, 4.4, 5.0]
    for argv in (["--params", ",".join(map(str, params))], ["--params=" + ",".join(map(str, params))]):
        rc, out, err = _run_main(capsys, ["evaluate", "paper-tc1", "--profile", "trapezoidal", *argv, "--json"])
        assert rc == cli.EXIT_LIMITS, err    # runs; test case 1 exceeds the joint speed limit (docs/model.md)
        d = json.loads(out)
        assert d["params"] == params and d["profile"] == "trapezoidal" and d["energy_J"] > 0


def test_negative_numbers_of_other_options(tmp_path, capsys):
    rc, out, err = _run_main(capsys, ["evaluate", "paper-tc1", "--singularity-threshold", "-1e-3"])
    _assert_one_line_error(rc, err, ["singularity threshold -0.001", "non-negative"])
    path = tmp_path / "rows.json"
    path.write_text(json.dumps({"task": "paper-tc1", "profile": "none", "params": []}))
    rc, out, err = _run_main(capsys, ["verify", str(path), "--backend", "mujoco", "--kp", "-1e-3", "--no-cache"])
    _assert_one_line_error(rc, err, ["PD gains kp=-0.001", "non-negative"])


def test_paper_tc2_as_printed_in_process(tmp_path, capsys):
    rc, out, err = _run_main(capsys, ["evaluate", "paper-tc2-as-printed"])
    _assert_one_line_error(rc, err, ["leaves the workspace", "at t = 0 s", "[0.5, 3, -0.4] m",
                                     "from the shoulder", "reach of 0.9499 m"])
    assert out == ""


def test_bounds_outside_reachable_set(tmp_path, capsys):
    path = _file(tmp_path, "end = [0.5, 0.5, 0.3]", "end = [0.5, 0.7, 0.3]")
    rc, out, err = _run_main(capsys, ["evaluate", path])
    _assert_one_line_error(rc, err, ["orientation bounds outside the reachable set", "pitch lower",
                                     "at t = 0.744 s", "narrow the bounds"])


# --- real processes ------------------------------------------------------------------

JAXENERGY = os.path.join(os.path.dirname(sys.executable), "jaxenergy")


def _subprocess(args):
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    return subprocess.run(args, capture_output=True, text=True, env=env, timeout=300)


@pytest.mark.parametrize("how", ["script", "module"])
def test_subprocess_bad_file(tmp_path, how):
    path = _file(tmp_path, "duration = 0.75", "duration = -1.0")
    cmd = [JAXENERGY] if how == "script" and os.path.exists(JAXENERGY) else [sys.executable, "-m", "jaxenergy"]
    proc = _subprocess([*cmd, "evaluate", path])
    assert proc.returncode == 2, proc
    assert proc.stdout == ""
    assert proc.stderr.splitlines() == [
        f"jaxenergy: error: task file {path}: [path] duration = -1.0: expected a positive number of seconds"]


def test_subprocess_unreachable_as_printed():
    proc = _subprocess([sys.executable, "-m", "jaxenergy.cli", "evaluate", "paper-tc2-as-printed"])
    assert proc.returncode == 2, proc
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert "at t = 0 s" in lines[0] and "[0.5, 3, -0.4] m" in lines[0] and "reach" in lines[0]


@pytest.mark.parametrize("command", ["evaluate", "optimize"])
def test_unknown_profile_lists_every_family(capsys, command):
    """The message names every registered family and the B-spline families registered on first
    use (bspline<M>, bspline<M>f), whichever command reads the profile."""
    from jaxenergy.profiles import BSPLINE_MAX, BSPLINE_MIN, profile_names

    rc, _, err = _run_main(capsys, [command, "paper-tc1", "--profile", "poly9", "--no-cache"])
    _assert_one_line_error(rc, err, ['"poly9"', f"bspline<M>, bspline<M>f with {BSPLINE_MIN} <= M <= {BSPLINE_MAX}"])
    listed = err.split("expected one of ")[1].split(" (or")[0].split(", ")
    assert listed == list(profile_names())
