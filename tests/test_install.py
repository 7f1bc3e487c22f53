"""What is tested is what is installed: the package under test has every module and task file of
the checkout, comes from where the mode says (tests/paths.py), with the versions CI pins; the
time limits are in force."""

import ast
import os
import re
import sysconfig
import tomllib
from importlib import metadata

import jaxenergy
from conftest import SLOW_TIMEOUT_S
from paths import INSTALLED, ROOT

PACKAGE_DIR = os.path.dirname(os.path.realpath(jaxenergy.__file__))


def _name(name: str) -> str:
    """A distribution's name normalised as pip compares them (PEP 503)."""
    return re.sub(r"[-_.]+", "-", name).lower()


def _requirement_lines(filename: str):
    """The non-comment lines of a requirements file of the checkout."""
    with open(os.path.join(ROOT, filename)) as f:
        for line in f:
            line = line.split("#")[0].strip()
            if line:
                yield line


def _pins():
    pins = {}
    for line in _requirement_lines("constraints.txt"):
        name, version = line.split("==")
        pins[_name(name)] = version
    return pins


def _bounds():
    """(normalised name, specifier) of every requirement line of constraints.in."""
    from packaging.requirements import Requirement

    return [(_name(req.name), req.specifier) for req in map(Requirement, _requirement_lines("constraints.in"))]


def test_the_package_under_test_is_the_installed_one_in_installed_mode():
    root = os.path.realpath(ROOT)
    if INSTALLED:  # CI: the wheel's files in site-packages, nothing from the checkout
        assert PACKAGE_DIR.startswith(os.path.realpath(sysconfig.get_paths()["purelib"]) + os.sep), PACKAGE_DIR
        assert not PACKAGE_DIR.startswith(root + os.sep), PACKAGE_DIR
    else:  # developers: the checkout itself (PYTHONPATH or the editable install)
        assert PACKAGE_DIR == os.path.join(root, "jaxenergy"), PACKAGE_DIR


def test_every_module_and_task_file_is_in_the_package():
    """A module or task file the wheel leaves out fails here (and in every test that needs it)."""
    src = os.path.join(ROOT, "jaxenergy")
    want = {os.path.relpath(os.path.join(d, f), src) for d, _, fs in os.walk(src) for f in fs
            if f.endswith((".py", ".toml")) and "__pycache__" not in d}
    have = {os.path.relpath(os.path.join(d, f), PACKAGE_DIR) for d, _, fs in os.walk(PACKAGE_DIR) for f in fs}
    assert want and "tasks/paper-tc1.toml" in want
    assert sorted(want - have) == []


def test_installed_versions_are_the_pinned_ones():
    """constraints.txt pins every dependency (runtime and dev extras) within constraints.in's
    bounds; CI's environment has exactly those versions."""
    pins = _pins()
    with open(os.path.join(ROOT, "pyproject.toml"), "rb") as f:
        project = tomllib.load(f)["project"]
    deps = project["dependencies"] + project["optional-dependencies"]["dev"]
    names = {_name(re.match(r"[A-Za-z0-9_.-]+", d).group(0)) for d in deps}
    assert names <= set(pins), sorted(names - set(pins))
    # every bound of constraints.in (jax, jaxlib < 0.11: no CPU flag beyond; ml_dtypes < 0.7: its
    # import's 0.55 s) holds for the pinned version
    bounds = _bounds()
    assert {"jax", "jaxlib", "ml-dtypes"} <= {name for name, _ in bounds}, bounds
    assert [(name, pins.get(name), str(spec)) for name, spec in bounds
            if name not in pins or not spec.contains(pins[name])] == []
    if INSTALLED:  # a pin of a package nothing requires (constraints only constrain) is not installed
        installed = {}
        for n in pins:
            try:
                installed[n] = metadata.version(n)
            except metadata.PackageNotFoundError:
                pass
        assert names <= set(installed), sorted(names - set(installed))
        assert {n: (v, pins[n]) for n, v in installed.items() if v != pins[n]} == {}


def test_time_limits():
    """pytest-timeout is on: 600 s per test, 1,800 s for slow tests, and no test needs its own."""
    from importlib.util import find_spec

    assert find_spec("pytest_timeout") is not None
    with open(os.path.join(ROOT, "pyproject.toml"), "rb") as f:
        ini = tomllib.load(f)["tool"]["pytest"]["ini_options"]
    assert ini["timeout"] == 600 and ini["timeout_method"] == "thread" and SLOW_TIMEOUT_S == 1800
    own = []  # a test with its own limit (@pytest.mark.timeout(...)) would escape these
    for name in sorted(os.listdir(os.path.join(ROOT, "tests"))):
        if name.startswith("test_") and name.endswith(".py"):
            for node in ast.walk(ast.parse(open(os.path.join(ROOT, "tests", name)).read())):
                if isinstance(node, ast.Call) and getattr(node.func, "attr", "") == "timeout" \
                        and getattr(getattr(node.func, "value", None), "attr", "") == "mark":
                    own.append(f"{name}:{node.lineno}")
    assert own == []
