"""The package's layers point down (STYLE.md, "Layers point down").

Every ``jaxenergy/*.py`` is parsed with :mod:`ast` (imports at module level and inside
functions alike, so a function-level import does not hide a cycle) into the graph
"module -> jaxenergy modules it imports". The tests fail on

* any cycle of that graph (the cycle is printed), and
* any private name taken from another module: ``from jaxenergy.x import _name`` or
  ``x._name`` where ``x`` is bound to a jaxenergy module. A private *module* shared on
  purpose (``jaxenergy._algebra``) may be imported; names with a leading underscore
  inside another module may not.

Nothing is imported: the source is read, so the tests run in milliseconds. The exception is
the check that no exported name hides a module (:func:`shadowed_modules`): ``__init__``
loads its API lazily, so it checks what the package's names resolve to.
"""

from __future__ import annotations

import ast
import os
import types

import pytest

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


GRAPH = {m: parse(m) for m in MODULES}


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


def shadowed_modules(package, modules) -> list[str]:
    """The names ``package`` exports that are one of its ``modules``' names but resolve to
    something other than that module, each with what it resolves to.

    Exported: ``__all__`` and the names of the lazy API table (``_import_api()``, PEP 562:
    ``__init__`` imports them on first access). Every name is accessed first, so that the
    table has been loaded into the package's namespace as it is after any use. A module's name
    may be exported as the module itself (``_MODULES``: ``evaluate``, ``optimize``,
    ``reproduce``), never as an entry of the table, whose objects would replace the module.
    """
    table = package._import_api()
    exported = set(package.__all__) | set(table)
    for name in sorted(exported):
        getattr(package, name)
    bad = []
    for name in sorted(exported & set(modules)):
        value = getattr(package, name)
        module = f"{package.__name__}.{name}"
        if name in table or not (isinstance(value, types.ModuleType) and value.__name__ == module):
            bad.append(f"{name}: {_describe(value)}{' (an entry of the lazy table)' if name in table else ''}, "
                       f"not the module {module}")
    return bad


def _describe(value) -> str:
    if isinstance(value, types.ModuleType):
        return f"the module {value.__name__}"
    if hasattr(value, "__module__") and hasattr(value, "__qualname__"):
        return f"{value.__module__}.{value.__qualname__}"
    return repr(value)[:80]


def test_package_names_do_not_shadow_modules():
    """A name the package exports must not be a module's name bound to another object: after
    ``from jaxenergy.x import x`` in ``__init__``, ``from jaxenergy import x`` gives the
    function, not the module. (Imports the package's API, unlike the tests above.)"""
    import jaxenergy

    modules = set(MODULES) - {"__init__", "__main__"}
    assert {"evaluate", "optimize", "reproduce"} <= set(jaxenergy.__all__)  # bound to modules
    assert set(jaxenergy._MODULES.values()) <= modules
    bad = shadowed_modules(jaxenergy, modules)
    assert not bad, "jaxenergy/__init__.py binds module names to other objects:\n" + "\n".join(bad)
    assert all(isinstance(getattr(jaxenergy, m), types.ModuleType) for m in ("evaluate", "optimize", "reproduce"))


def test_shadowing_is_detected():
    """The check above fails on a function exported under a module's name (``metrics``: a
    package like jaxenergy's ``__init__``, lazy table and all)."""
    import jaxenergy
    from jaxenergy.metrics import candidate_energy

    def fake(table):
        pkg = types.ModuleType("jaxenergy")
        pkg.__all__ = ["metrics", "ur5"]
        pkg._import_api = lambda: table
        pkg.metrics = table.get("metrics", jaxenergy.metrics)
        pkg.ur5 = table["ur5"]
        return pkg

    assert shadowed_modules(fake({"ur5": jaxenergy.ur5}), MODULES) == []
    bad = shadowed_modules(fake({"ur5": jaxenergy.ur5, "metrics": candidate_energy}), MODULES)
    assert len(bad) == 1 and bad[0].startswith("metrics: jaxenergy.metrics.candidate_energy"), bad
    # the module itself, but through the lazy table (whose loading would overwrite it)
    assert shadowed_modules(fake({"ur5": jaxenergy.ur5, "metrics": jaxenergy.metrics}), MODULES)


@pytest.mark.parametrize("source, cycles", [
    ({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}, [(["a", "b", "c"], ["a", "b", "c", "a"])]),
    ({"a": {"b"}, "b": set()}, []),
    ({"a": {"b"}, "b": {"a"}, "c": {"d"}, "d": {"c"}}, [(["a", "b"], ["a", "b", "a"]), (["c", "d"], ["c", "d", "c"])]),
    ({"a": {"b", "c"}, "b": {"c"}, "c": {"a"}}, [(["a", "b", "c"], ["a", "c", "a"])]),
])
def test_find_cycles(source, cycles):
    assert find_cycles(source) == cycles
