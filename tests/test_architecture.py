"""The package's layers point down (STYLE.md, "Layers point down").

Every ``jaxenergy/*.py`` is parsed with :mod:`ast` (imports at module level and inside
functions alike, so a function-level import does not hide a cycle) into the graph
"module -> jaxenergy modules it imports". The tests fail on

* any cycle of that graph (the cycle is printed), and
* any private name taken from another module (``from jaxenergy.x import _name``, ``x._name``;
  a private *module* shared on purpose, ``jaxenergy._algebra``, may be imported),
* a read of the robot's IK name (``robot.ik``) outside its seam (``trajectory.ik_strategy``;
  ``robot.py`` declares and validates it), and
* a module docstring over 15 lines.

The source is read, not imported (milliseconds), except by the check that no exported name
hides a module (:func:`shadowed_modules`).
"""

from __future__ import annotations

import ast
import functools
import os
import types

import pytest

from paths import Lazy

PACKAGE = "jaxenergy"
ROOT = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), PACKAGE)
MODULES = sorted(f[:-3] for f in os.listdir(ROOT) if f.endswith(".py"))


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _target(module: str, node: ast.ImportFrom) -> str | None:
    """The jaxenergy module an ``ImportFrom`` reads from ("" for the package itself)."""
    if node.level:  # relative: from . import x / from .x import y
        base = node.module or ""
        return base.split(".")[0] if base else ""
    if node.module == PACKAGE:
        return ""
    if node.module and node.module.startswith(PACKAGE + "."):
        return node.module.split(".")[1]
    return None


def parse(module: str):
    """(imported jaxenergy modules, private names taken from others) of one module."""
    with open(os.path.join(ROOT, module + ".py"), encoding="utf-8") as f:
        tree = ast.parse(f.read(), filename=module + ".py")
    deps: set[str] = set()
    private: list[str] = []
    bound: dict[str, str] = {}  # local name -> jaxenergy module it is bound to
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                parts = a.name.split(".")
                if parts[0] == PACKAGE and len(parts) > 1:
                    deps.add(parts[1])
                    if a.asname:
                        bound[a.asname] = parts[1]
        elif isinstance(node, ast.ImportFrom):
            target = _target(module, node)
            if target is None:
                continue
            for a in node.names:
                if target == "":  # from jaxenergy import x: x is a module
                    deps.add(a.name)
                    bound[a.asname or a.name] = a.name
                else:
                    deps.add(target)
                    if _private(a.name):
                        private.append(f"{module}.py, line {node.lineno}: from jaxenergy.{target} import {a.name}")
    for node in ast.walk(tree):
        if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in bound
                and bound[node.value.id] != module and _private(node.attr)):
            private.append(f"{module}.py, line {node.lineno}: {node.value.id}.{node.attr} "
                           f"(jaxenergy.{bound[node.value.id]})")
    deps.discard(module)
    return {d for d in deps if d in MODULES}, private


GRAPH = Lazy({m: functools.partial(parse, m) for m in MODULES})

# The IK seam: the modules that may read ``Robot.ik`` (trajectory.ik_strategy; robot.py validates it).
IK_SEAM = {"trajectory", "robot"}
MAX_DOCSTRING_LINES = 15


def _source(module: str) -> str:
    with open(os.path.join(ROOT, module + ".py"), encoding="utf-8") as f:
        return f.read()


def ik_name_reads(source: str, name: str = "module") -> list[str]:
    """Where ``source`` reads an ``ik`` attribute of something that is not a module
    (``robot.ik``, ``getattr(robot, "ik")``); ``ik_mod.ik(...)``, a module's function, is not one."""
    tree = ast.parse(source)
    modules = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            modules |= {(a.asname or a.name).split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith(PACKAGE) and node.module == PACKAGE:
            modules |= {a.asname or a.name for a in node.names}
    found = []
    for node in ast.walk(tree):
        if (isinstance(node, ast.Attribute) and node.attr == "ik" and isinstance(node.ctx, ast.Load)
                and not (isinstance(node.value, ast.Name) and node.value.id in modules)):
            found.append(f"{name}.py, line {node.lineno}: {ast.unparse(node)}")
        elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "getattr"
              and len(node.args) >= 2 and isinstance(node.args[1], ast.Constant) and node.args[1].value == "ik"):
            found.append(f"{name}.py, line {node.lineno}: {ast.unparse(node)}")
    return found


def docstring_lines(source: str) -> int:
    doc = ast.get_docstring(ast.parse(source), clean=False)
    return len(doc.strip().splitlines()) if doc else 0


def strongly_connected(graph: dict[str, set[str]]) -> list[list[str]]:
    """The components of more than one module that import each other (Tarjan), sorted."""
    index, low, stack, on, comps = {}, {}, [], set(), []

    def strong(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                comps.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            strong(v)
    return sorted(comps)


def shortest_cycle(graph: dict[str, set[str]], start: str) -> list[str]:
    """A shortest import path from ``start`` back to itself (breadth first), or []."""
    prev, frontier = {}, [start]
    while frontier:
        nxt = []
        for v in frontier:
            for w in sorted(graph[v]):
                if w == start:
                    path = [v]
                    while path[-1] != start:
                        path.append(prev[path[-1]])
                    return [start] + path[::-1][1:] + [start]
                if w not in prev and w != start:
                    prev[w] = v
                    nxt.append(w)
        frontier = nxt
    return []


def find_cycles(graph: dict[str, set[str]]) -> list[tuple[list[str], list[str]]]:
    """(modules of a strongly connected component, one shortest cycle through its first)."""
    return [(comp, shortest_cycle(graph, comp[0])) for comp in strongly_connected(graph)]


def test_the_graph_is_read():
    assert {"cli", "paper", "optimizer", "robot"} <= set(GRAPH)
    assert "optimizer" in GRAPH["paper"][0] and "robot" in GRAPH["optimizer"][0]


def test_no_import_cycles():
    graph = {m: deps for m, (deps, _) in GRAPH.items()}
    text = "\n".join(f"{', '.join(f'{m}.py' for m in comp)}: e.g. {' -> '.join(f'{m}.py' for m in cycle)}"
                     for comp, cycle in find_cycles(graph))
    assert not text, f"import cycles in jaxenergy/ (module-level and function-level imports):\n{text}"


@pytest.mark.parametrize("module", MODULES)
def test_no_private_names_across_modules(module):
    private = GRAPH[module][1]
    assert not private, "private names taken from another module:\n" + "\n".join(private)


def test_ik_name_is_read_only_in_its_seam():
    reads = [r for m in sorted(set(MODULES) - IK_SEAM) for r in ik_name_reads(_source(m), m)]
    assert not reads, ("the robot's IK name read outside its seam (ask jaxenergy.trajectory.ik_strategy(robot) "
                       "for the IK's functions instead):\n" + "\n".join(reads))


def test_ik_name_reads_are_detected():
    src = ("from jaxenergy import ik as ik_mod\nimport numpy as np\n"
           "def f(robot, r2):\n    a = ik_mod.ik(robot, 1, 2)\n    robot2 = robot.replace(ik='ur')\n"
           "    if robot.ik == 'numeric':\n        return getattr(r2, 'ik')\n")
    assert ik_name_reads(src, "x") == ["x.py, line 6: robot.ik", "x.py, line 7: getattr(r2, 'ik')"]


def test_module_docstrings_are_short():
    long = [f"{m}.py: {n} lines" for m in MODULES if (n := docstring_lines(_source(m))) > MAX_DOCSTRING_LINES]
    assert not long, (f"module docstrings over {MAX_DOCSTRING_LINES} lines (say what the file owns; measurements "
                      "go to BENCHMARKS.md, decisions to docs/):\n" + "\n".join(long))


def test_docstring_length_is_measured():
    assert docstring_lines('"""One line."""\nx = 1\n') == 1
    assert docstring_lines('"""Head.\n\n' + "more\n" * 20 + '"""\n') == 22
    assert docstring_lines("x = 1\n") == 0


def shadowed_modules(package, modules) -> list[str]:
    """The names ``package`` exports that are one of its ``modules``' names but resolve to
    something other than that module, each with what it resolves to.

    Exported: ``__all__`` and the deprecated names (``_DEPRECATED``), each accessed first, so
    that the lazy table (PEP 562) has loaded it into the package's namespace as after any use:
    after ``from jaxenergy.x import x``, ``from jaxenergy import x`` would give the function.
    """
    exported = set(package.__all__) | set(getattr(package, "_DEPRECATED", {}))
    for name in sorted(exported):
        getattr(package, name)
    bad = []
    for name in sorted(exported & set(modules)):
        value = getattr(package, name)
        module = f"{package.__name__}.{name}"
        if not (isinstance(value, types.ModuleType) and value.__name__ == module):
            bad.append(f"{name}: {_describe(value)}, not the module {module}")
    return bad


def _describe(value) -> str:
    if isinstance(value, types.ModuleType):
        return f"the module {value.__name__}"
    if hasattr(value, "__module__") and hasattr(value, "__qualname__"):
        return f"{value.__module__}.{value.__qualname__}"
    return repr(value)[:80]


def test_package_names_do_not_shadow_modules():
    """No name the package exports is a module's name bound to another object. (Imports the
    package's API, unlike the tests above.)"""
    import jaxenergy

    modules = set(MODULES) - {"__init__", "__main__"}
    assert {"evaluate", "optimize", "reproduce", "time_series"} <= set(jaxenergy.__all__)
    assert {m for m, _ in jaxenergy._API.values()} <= modules | {"_xla_flags"}
    bad = shadowed_modules(jaxenergy, modules)
    assert not bad, "jaxenergy/__init__.py binds module names to other objects:\n" + "\n".join(bad)
    assert all(callable(getattr(jaxenergy, m)) for m in ("evaluate", "optimize", "reproduce", "time_series"))


def test_shadowing_is_detected():
    """The check above fails on a function exported under a module's name (``metrics``)."""
    import jaxenergy
    from jaxenergy.metrics import candidate_energy

    def fake(metrics):
        pkg = types.ModuleType("jaxenergy")
        pkg.__all__ = ["metrics", "ur5"]
        pkg.metrics, pkg.ur5 = metrics, jaxenergy.ur5
        return pkg

    assert shadowed_modules(fake(jaxenergy.metrics), MODULES) == []
    bad = shadowed_modules(fake(candidate_energy), MODULES)
    assert len(bad) == 1 and bad[0].startswith("metrics: jaxenergy.metrics.candidate_energy"), bad


def test_init_is_one_line_a_name():
    """``__init__`` is a table: every public name on its own line, resolving to its module's object."""
    import importlib

    import jaxenergy

    src = _source("__init__")
    for name, (module, attr) in jaxenergy._API.items():
        assert sum(f'"{name}":' in line for line in src.splitlines()) == 1, name
        assert getattr(jaxenergy, name) is getattr(importlib.import_module(f"jaxenergy.{module}"), attr)


@pytest.mark.parametrize("source, cycles", [
    ({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}, [(["a", "b", "c"], ["a", "b", "c", "a"])]),
    ({"a": {"b"}, "b": set()}, []),
    ({"a": {"b"}, "b": {"a"}, "c": {"d"}, "d": {"c"}}, [(["a", "b"], ["a", "b", "a"]), (["c", "d"], ["c", "d", "c"])]),
    ({"a": {"b", "c"}, "b": {"c"}, "c": {"a"}}, [(["a", "b", "c"], ["a", "c", "a"])]),
])
def test_find_cycles(source, cycles):
    assert find_cycles(source) == cycles
