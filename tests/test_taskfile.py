"""Task files: the built-ins, round trips, and one-line errors per rule."""

import dataclasses
import math

import pytest

from jaxenergy.errors import TaskError
from jaxenergy.task import symmetric_bounds
from jaxenergy.taskfile import (MAX_SAMPLES, builtin_task_names, check_profile_params, load_builtin,
                                load_task, loads_task, paper_tc1, paper_tc2, param_names, resolve_task,
                                task_to_toml, validate_task)

FORMAT_EXAMPLE = """
[path]         # straight line, trapezoidal speed law
start = [-0.5, 0.5, 0.3]
end = [0.5, 0.5, 0.3]
duration = 0.75
ramp = 0.15
[orientation]  # [roll, pitch, yaw], R = Rx(yaw) Ry(pitch) Rz(roll)
nominal = [0.0, 0.0, 4.71238898038469]
free = ["pitch", "yaw"]
bound = 0.3490658503988659   # either side of nominal
[sampling]
dt = 0.001
[ik]
reference = [-0.864, -0.937, 1.031, -0.094, 2.277, -3.14159]  # branch nearest this
"""


def _tc1_text():
    return task_to_toml(paper_tc1())


# ---------------------------------------------------------------------------------------
# Built-ins and the format.


def test_builtin_files():
    """The TOML files are the one definition of the built-in tasks (values: tests/test_pipeline.py)."""
    assert {"paper-tc1", "paper-tc2", "paper-tc2-as-printed"} <= set(builtin_task_names())
    assert load_builtin("paper-tc1") == paper_tc1() and paper_tc1().name == "paper-tc1"
    assert load_builtin("paper-tc2") == paper_tc2() and paper_tc2().name == "paper-tc2"
    assert resolve_task("paper-tc1") == paper_tc1()


def test_builtin_file_by_path_and_bounds(tmp_path):
    import jaxenergy

    path = jaxenergy.__path__[0] + "/tasks/paper-tc1.toml"
    task = load_task(path)
    assert task == paper_tc1()
    # pitch and yaw nominal +/- pi/9, roll fixed (Eq. 8; docs/model.md, "Tasks, orientation and
    # inverse kinematics")
    assert task.lower == (0.0, -math.pi / 9, 1.5 * math.pi - math.pi / 9)
    assert task.upper == (0.0, math.pi / 9, 1.5 * math.pi + math.pi / 9)


def test_as_printed_differs_from_tc2_only_in_y():
    printed = load_builtin("paper-tc2-as-printed")
    assert printed.start == (0.5, 3.0, -0.4) and printed.end == (0.5, 3.0, 0.6)
    assert dataclasses.replace(printed, start=(0.5, 0.3, -0.4), end=(0.5, 0.3, 0.6), name="paper-tc2") == paper_tc2()


def test_format_example_loads():
    task = loads_task(FORMAT_EXAMPLE)
    assert task.start == (-0.5, 0.5, 0.3) and task.duration == 0.75 and task.ramp == 0.15
    assert task.free == ("pitch", "yaw") and task.dt == 0.001
    assert task.ik_reference[-1] == -3.14159
    assert task.name == "task"
    assert task.samples == 751


def test_defaults_and_name_from_file(tmp_path):
    text = "\n".join(line for line in FORMAT_EXAMPLE.splitlines()
                     if not line.startswith(("[sampling]", "dt", "[ik]", "reference")))
    path = tmp_path / "my-line.toml"
    path.write_text(text)
    task = load_task(path)
    assert task.name == "my-line"
    assert task.dt == 1e-3 and task.ik_reference == (0.0,) * 6
    assert loads_task('name = "x"\n' + text).name == "x"


def test_integers_accepted_as_floats():
    task = loads_task(FORMAT_EXAMPLE.replace("duration = 0.75", "duration = 1").replace("end = [0.5,", "end = [1,"))
    assert task.duration == 1.0 and isinstance(task.duration, float)
    assert task.end == (1.0, 0.5, 0.3) and all(isinstance(x, float) for x in task.end)


def test_asymmetric_bounds_forms():
    base = FORMAT_EXAMPLE.replace("bound = 0.3490658503988659", "{}")
    t_lu = loads_task(base.format("lower = [0.0, -0.1, 4.5]\nupper = [0.0, 0.3, 4.8]"))
    assert t_lu.lower == (0.0, -0.1, 4.5) and t_lu.upper == (0.0, 0.3, 4.8)
    t_tab = loads_task(base.format("bound = {pitch = 0.1, yaw = 0.2}"))
    n = 4.71238898038469
    assert t_tab.lower == (0.0, -0.1, n - 0.2) and t_tab.upper == (0.0, 0.1, n + 0.2)
    # bound = pi: the box spans 2 pi (rounding must not reject it)
    t_pi = loads_task(base.format(f"bound = {math.pi!r}"))
    assert t_pi.upper[2] - t_pi.lower[2] == pytest.approx(2 * math.pi)
    # no free angle: no bound needed
    t_fixed = loads_task(base.format("").replace('free = ["pitch", "yaw"]', "free = []"))
    assert t_fixed.lower == t_fixed.upper == t_fixed.nominal


@pytest.mark.parametrize("task", [
    paper_tc1(), paper_tc2(),
    dataclasses.replace(paper_tc1(), lower=(0.0, -0.1, 4.5), upper=(0.0, 0.3, 4.8), name='odd "name" \u00e9'),
    dataclasses.replace(paper_tc2(), free=("yaw", "roll"), lower=(-0.2, math.pi / 2, 4.0),
                        upper=(0.2, math.pi / 2, 5.0), dt=0.0123, name="a\U0001F600"),
    dataclasses.replace(paper_tc1(), free=(), lower=paper_tc1().nominal, upper=paper_tc1().nominal),
])
def test_round_trip(task):
    text = task_to_toml(task)
    assert loads_task(text) == task
    if task.free and task.lower[1] == -math.pi / 9:
        assert "bound = " in text and "lower" not in text


# ---------------------------------------------------------------------------------------
# One line per violated rule, naming key, value and expectation.

BAD = [
    # (old, new, substrings of the message)
    ("duration = 0.75", "duration = -1.0", ["[path] duration = -1.0", "expected a positive number of seconds"]),
    ("duration = 0.75", "duration = 0", ["[path] duration = 0", "positive"]),
    ("duration = 0.75", 'duration = "fast"', ['[path] duration = "fast"', "expected a positive number"]),
    ("duration = 0.75", "duration = true", ["[path] duration = true", "expected"]),
    ("duration = 0.75", "duration = nan", ["[path] duration = nan", "finite"]),
    ("duration = 0.75", "duration = 1e6", ["[path] duration = 1000000.0", "at most"]),
    ("start = [-0.5, 0.5, 0.3]", "start = [1, 2]", ["[path] start = [1, 2]", "list of 3 coordinates"]),
    ("start = [-0.5, 0.5, 0.3]", "start = [-0.5, inf, 0.3]", ["[path] start[1] = inf", "finite"]),
    ("start = [-0.5, 0.5, 0.3]", "start = [-0.5, 5000, 0.3]", ["[path] start[1] = 5000", "within"]),
    ("start = [-0.5, 0.5, 0.3]", 'start = "origin"', ['[path] start = "origin"', "list of 3"]),
    ("start = [-0.5, 0.5, 0.3]", "", ["[path] start", "missing"]),
    ("ramp = 0.15", "ramp = 0.5", ["[path] ramp = 0.5", "duration / 2 = 0.375"]),
    ("ramp = 0.15", "ramp = 0.0", ["[path] ramp = 0.0", "dt = 0.001 <= ramp"]),
    ("ramp = 0.15", "ramp = 0.15\nspeed = 3", ["[path] speed = 3", "unknown key", "start, end, duration, ramp"]),
    ("dt = 0.001", "dt = 0.75", ["[sampling] dt = 0.75", "dt < duration = 0.75"]),
    ("dt = 0.001", "dt = -0.001", ["[sampling] dt = -0.001", "0 < dt"]),
    ("dt = 0.001", "dt = 1e-9", ["[sampling] dt = 1e-09", f"at most {MAX_SAMPLES} samples"]),
    ("dt = 0.001", "dt = 0.001\n[foo]\nx = 1", ["[foo]", "unknown table"]),
    ("dt = 0.001", "step = 0.001", ["[sampling] step = 0.001", "unknown key", "dt"]),
    ('free = ["pitch", "yaw"]', 'free = ["spin"]', ['[orientation] free[0] = "spin"', '"roll", "pitch", "yaw"']),
    ('free = ["pitch", "yaw"]', 'free = ["pitch", "pitch"]', ['[orientation] free[1] = "pitch"', "duplicate"]),
    ('free = ["pitch", "yaw"]', 'free = "pitch"', ['[orientation] free = "pitch"', "list of angle names"]),
    ("bound = 0.3490658503988659", "bound = -0.1", ["[orientation] bound = -0.1", "0 <= bound <= pi"]),
    ("bound = 0.3490658503988659", "bound = 4.0", ["[orientation] bound = 4.0", "0 <= bound <= pi"]),
    ("bound = 0.3490658503988659", "bound = [0.1, 0.2]", ["[orientation] bound = [0.1, 0.2]", "table per free"]),
    ("bound = 0.3490658503988659", "bound = {pitch = 0.1}", ["[orientation] bound.yaw", "missing"]),
    ("bound = 0.3490658503988659", "bound = {pitch = 0.1, yaw = 0.1, roll = 0.1}",
     ["[orientation] bound.roll = 0.1", "not a free angle"]),
    ("bound = 0.3490658503988659", "", ["[orientation] bound", "missing"]),
    ("bound = 0.3490658503988659", "lower = [0, 0.3, 4.6]\nupper = [0, -0.3, 4.8]",
     ["[orientation] upper[1] (pitch) = -0.3", "bounds reversed"]),
    ("bound = 0.3490658503988659", "lower = [0, -0.3, 4.8]\nupper = [0, 0.3, 5.0]",
     ["[orientation] nominal[2] (yaw) = 4.71238898038469", "within its bounds"]),
    ("bound = 0.3490658503988659", "lower = [0.1, -0.3, 4.6]\nupper = [0, 0.3, 4.8]",
     ["[orientation] lower[0] (roll) = 0.1", "roll is not free"]),
    ("bound = 0.3490658503988659", "lower = [0, -0.3, 4.6]", ["[orientation] upper", "missing"]),
    ("bound = 0.3490658503988659", "bound = 0.3\nlower = [0, -0.3, 4.6]\nupper = [0, 0.3, 4.8]",
     ["[orientation] bound = 0.3", "not both"]),
    ("nominal = [0.0, 0.0, 4.71238898038469]", "nominal = [0.0, 0.0]", ["[orientation] nominal = [0.0, 0.0]", "3"]),
    ("reference = [-0.864", "reference = [nan", ["[ik] reference[0] = nan", "finite"]),
    ("reference = [-0.864, -0.937, ", "reference = [", ["[ik] reference = [", "list of 6 joint angles"]),
    ("[ik]", "[[ik]]", ["ik = [{reference", "expected a table [ik]"]),
    ("[path]", "colour = 'red'\n[path]", ['colour = "red"', "unknown key"]),
    ('name = "paper-tc1"', "name = 3", ["name = 3", "non-empty string"]),
    ('name = "paper-tc1"', 'name = ""', ['name = ""', "non-empty string"]),
    ('name = "paper-tc1"', 'name = "a\\nb"', ['name = "a\\u000Ab"', "printable"]),
    ('name = "paper-tc1"', 'name = "' + "x" * 300 + '"', ["name = ", "at most 200 characters"]),
    ("[path]", "[pathx]", ["[pathx]", "unknown table"]),
    ("start = [-0.5, 0.5, 0.3]", "start = [-0.5, 0.5, 0.3", ["invalid TOML", "line"]),
    ("duration = 0.75", "duration = " + "9" * 5000, ["invalid TOML"]),
    ("duration = 0.75", "duration = " + "9" * 400, ["[path] duration = <integer with 400 digits>", "finite"]),
]


@pytest.mark.parametrize("old, new, parts", BAD, ids=[b[1][:30] for b in BAD])
def test_bad_file_one_line(old, new, parts):
    text = _tc1_text()
    text = text.replace(" # either side of nominal", "").replace("  # branch nearest this at t = 0", "")
    assert old in text, old
    with pytest.raises(TaskError) as exc:
        loads_task(text.replace(old, new, 1), source="foo.toml")
    msg = str(exc.value)
    assert "\n" not in msg and msg.startswith("task file foo.toml: ")
    for part in parts:
        assert part in msg, (part, msg)


def test_deep_nesting_and_non_toml():
    for text in ("a = " + "[" * 5000 + "]" * 5000, "\x00\x01", "[path\n", "= 3"):
        with pytest.raises(TaskError, match="invalid TOML"):
            loads_task(text)


def test_resolve_task(tmp_path):
    """A built-in name or a TOML path, as the command line and results files name tasks."""
    for name in builtin_task_names():
        assert resolve_task(name) == load_builtin(name)
    assert resolve_task("paper-tc1") == paper_tc1()
    path = tmp_path / "mine.toml"
    path.write_text(FORMAT_EXAMPLE)
    assert resolve_task(str(path)) == loads_task(FORMAT_EXAMPLE, default_name="mine")
    with pytest.raises(TaskError, match="no-such-task: not found.*paper-tc1, paper-tc2"):
        resolve_task("no-such-task")


def test_load_task_file_errors(tmp_path):
    with pytest.raises(TaskError, match="not found.*paper-tc1"):
        load_task(tmp_path / "missing.toml")
    with pytest.raises(TaskError, match="is a directory"):
        load_task(tmp_path)
    bad = tmp_path / "latin1.toml"
    bad.write_bytes(b'name = "caf\xe9"\n')
    with pytest.raises(TaskError, match="not UTF-8"):
        load_task(bad)


# ---------------------------------------------------------------------------------------
# Programmatic tasks and profile parameters.


@pytest.mark.parametrize("changes, parts", [
    (dict(duration=-1.0), ["duration = -1.0", "positive"]),
    (dict(ramp=0.5), ["ramp = 0.5", "duration / 2"]),
    (dict(dt=1.0), ["dt = 1.0", "dt < duration"]),
    (dict(start=(0.0, math.nan, 0.0)), ["start[1] = nan", "finite"]),
    (dict(start=(0.0, 0.0)), ["start = [0.0, 0.0]", "3"]),
    (dict(free=("spin",)), ['free[0] = "spin"', "one of"]),
    (dict(lower=(0.0, 0.5, 4.0)), ["upper[1] (pitch) = 0.3490658503988659", "bounds reversed"]),
    (dict(upper=(0.1, math.pi / 9, 5.0)), ["upper[0] (roll) = 0.1", "not free"]),
    (dict(ik_reference=(0.0,) * 5), ["ik_reference = [", "6"]),
    (dict(duration="1"), ['duration = "1"', "finite number"]),
])
def test_validate_task(changes, parts):
    task = dataclasses.replace(paper_tc1(), **changes)
    with pytest.raises(TaskError) as exc:
        validate_task(task)
    msg = str(exc.value)
    assert msg.startswith("task 'paper-tc1': ") and "\n" not in msg
    for part in parts:
        assert part in msg, (part, msg)


def test_validate_builtins_pass():
    for name in builtin_task_names():
        assert validate_task(load_builtin(name)) == load_builtin(name)
    lo, up = symmetric_bounds(paper_tc1().nominal, ("yaw",), 0.2)
    validate_task(dataclasses.replace(paper_tc1(), free=("yaw",), lower=lo, upper=up))


def test_profile_params():
    task = paper_tc1()
    assert param_names(task, "linear") == ["pitch0", "pitch_f", "yaw0", "yaw_f"]
    assert param_names(task, "constant") == ["pitch", "yaw"]
    assert check_profile_params(task, "constant", [0.1, 4.8]) == [0.1, 4.8]
    assert check_profile_params(task, "none", []) == []
    # at the bound exactly, and within the typed-in slack
    upper_yaw = 1.5 * math.pi + math.pi / 9
    check_profile_params(task, "linear", [-math.pi / 9, math.pi / 9, upper_yaw, upper_yaw + 1e-12])
    cases = [
        ("spline", [0.0], ['profile "spline": unknown', "none, constant, linear"]),
        ("linear", [0.1, 0.2], ["params = [0.1, 0.2]", "expected 4 values [pitch0, pitch_f, yaw0, yaw_f]", "got 2"]),
        ("none", [0.1], ["params = [0.1]", "expected no values"]),
        ("linear", [0.0, 0.0, 4.7, 5.5], ["params[3] (yaw_f) = 5.5", "bounds of yaw [4.36332, 5.06145]"]),
        ("constant", [-0.4, 4.7], ["params[0] (pitch) = -0.4", "bounds of pitch [-0.349066, 0.349066]"]),
        ("constant", [math.nan, 4.7], ["params[0] (pitch) = nan", "finite angle"]),
        ("constant", [math.inf, 4.7], ["params[0] (pitch) = inf", "finite angle"]),
        ("constant", ["a", 4.7], ['params[0] (pitch) = "a"', "finite angle"]),
        ("constant", 3.0, ["params = 3.0", "list of numbers"]),
    ]
    for kind, params, parts in cases:
        with pytest.raises(TaskError) as exc:
            check_profile_params(task, kind, params)
        msg = str(exc.value)
        assert "\n" not in msg
        for part in parts:
            assert part in msg, (part, msg)
    # bounds check can be switched off (exploration outside the box)
    assert check_profile_params(task, "constant", [-0.4, 4.7], check_bounds=False) == [-0.4, 4.7]
