"""The package's layers point down (STYLE.md, "Layers point down").

Every ``jaxenergy/*.py`` is parsed with :mod:`ast` (imports at module level and inside
functions alike, so a function-level import does not hide a cycle) into the graph
"module -> jaxenergy modules it imports". The tests fail on

* any cycle of that graph (the cycle is printed), and
* any private name taken from another module: ``from jaxenergy.x import _name`` or
  ``x._name`` where ``x`` is bound to a jaxenergy module. A private *module* shared on
  purpose (``jaxenergy._algebra``) may be imported; names with a leading underscore
  inside another module may not.

Nothing is imported: the source is read, so the tests run in milliseconds.
"""

from __future__ import annotations

import ast
import os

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
    assert {"cli", "reproduce", "optimize", "robot"} <= set(GRAPH)
    assert "optimize" in GRAPH["reproduce"][0] and "robot" in GRAPH["optimize"][0]


def test_no_import_cycles():
    graph = {m: deps for m, (deps, _) in GRAPH.items()}
    text = "\n".join(f"{', '.join(f'{m}.py' for m in comp)}: e.g. {' -> '.join(f'{m}.py' for m in cycle)}"
                     for comp, cycle in find_cycles(graph))
    assert not text, f"import cycles in jaxenergy/ (module-level and function-level imports):\n{text}"


@pytest.mark.parametrize("module", MODULES)
def test_no_private_names_across_modules(module):
    private = GRAPH[module][1]
    assert not private, "private names taken from another module:\n" + "\n".join(private)


def test_package_names_do_not_shadow_modules():
    """A name the package exports must not be a module's name: after ``from jaxenergy.x import
    x`` in ``__init__``, ``from jaxenergy import x`` gives the function, not the module."""
    with open(os.path.join(ROOT, "__init__.py"), encoding="utf-8") as f:
        tree = ast.parse(f.read())
    # ``from jaxenergy import x`` binds the module x itself: allowed
    exported = {a.asname or a.name for node in tree.body if isinstance(node, ast.ImportFrom)
                and node.module != "jaxenergy" for a in node.names}
    shadowed = sorted(exported & (set(MODULES) - {"__init__"}))
    assert not shadowed, f"jaxenergy/__init__.py binds module names to other objects: {shadowed}"


@pytest.mark.parametrize("source, cycles", [
    ({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}, [(["a", "b", "c"], ["a", "b", "c", "a"])]),
    ({"a": {"b"}, "b": set()}, []),
    ({"a": {"b"}, "b": {"a"}, "c": {"d"}, "d": {"c"}}, [(["a", "b"], ["a", "b", "a"]), (["c", "d"], ["c", "d", "c"])]),
    ({"a": {"b", "c"}, "b": {"c"}, "c": {"a"}}, [(["a", "b", "c"], ["a", "c", "a"])]),
])
def test_find_cycles(source, cycles):
    assert find_cycles(source) == cycles
