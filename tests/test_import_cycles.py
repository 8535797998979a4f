"""The package's modules import one another without a circle.

Every ``import`` statement counts, at the top of a module or inside a function (a deferred import
still ties the two modules together): the graph of ``asrn`` modules they form must have no cycle.
A package's ``__init__`` is a module of its own; importing ``a.b.c`` counts as importing ``a.b.c``
(and not its parents, which Python runs first but which are not what the code uses).
"""

from __future__ import annotations

import ast
from pathlib import Path

import asrn

SRC = Path(asrn.__file__).resolve().parent


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(SRC.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _resolve(module: str, is_package: bool, level: int, name: str | None) -> str:
    if level == 0:
        return name or ""
    base = module.split(".")
    if not is_package:
        base = base[:-1]
    base = base[: len(base) - (level - 1)]
    return ".".join(base + ([name] if name else []))


def import_graph() -> dict[str, set[str]]:
    """``asrn`` module -> the ``asrn`` modules it imports."""
    files = {_module_name(p): p for p in SRC.rglob("*.py")}
    graph: dict[str, set[str]] = {m: set() for m in files}
    for module, path in files.items():
        is_package = path.name == "__init__.py"
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = _resolve(module, is_package, node.level, node.module)
                # ``from pkg import mod`` imports the module ``pkg.mod`` when there is one.
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in files else base for a in node.names]
            for target in targets:
                if target in files and target != module:
                    graph[module].add(target)
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(found)


def test_the_graph_sees_deferred_and_relative_imports():
    graph = import_graph()
    assert "asrn._io" in graph["asrn.cli"]
    # A function-level import is an edge too.
    assert any("asrn.experiments.registry" in targets for targets in graph.values())


KNOWN: list[list[str]] = []
"""Cycles that arrived with code still being written and are to be broken there; each entry must
still be a cycle (remove it once it is broken), and no other cycle may appear."""


def test_no_import_cycle_in_asrn():
    found = cycles(import_graph())
    new = [c for c in found if c not in KNOWN]
    assert new == [], "import cycles: " + "; ".join(" <-> ".join(c) for c in new)
    gone = [c for c in KNOWN if c not in found]
    assert gone == [], f"no longer a cycle, remove it from KNOWN: {gone}"


def test_cycles_finds_a_circle():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
