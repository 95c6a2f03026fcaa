"""The package's modules import one another without a cycle (issue 12).

Every import of a ``vfilc`` module counts, also one inside a function: a cycle hidden in a
function-level import still ties the two modules together.
"""

from __future__ import annotations

import ast
from pathlib import Path

import vfilc

PACKAGE = Path(vfilc.__file__).parent


def _modules() -> dict[str, Path]:
    mods = {}
    for path in PACKAGE.rglob("*.py"):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        mods[".".join(parts)] = path
    return mods


def _imported(module: str, node: ast.AST, mods: dict[str, Path]) -> list[str]:
    """The package modules one import statement of ``module`` names."""
    if isinstance(node, ast.Import):
        return [a.name for a in node.names if a.name in mods]
    assert isinstance(node, ast.ImportFrom)
    if node.level:
        package = module if mods[module].name == "__init__.py" else module.rsplit(".", 1)[0]
        parts = package.split(".")
        parts = parts[: len(parts) - (node.level - 1)]
        target = ".".join(parts + ([node.module] if node.module else []))
    else:
        target = node.module or ""
    submodules = [f"{target}.{a.name}" for a in node.names if f"{target}.{a.name}" in mods]
    return submodules or ([target] if target in mods else [])


def import_graph() -> dict[str, set[str]]:
    """``module -> modules it imports`` within the package (the package itself left out)."""
    mods = _modules()
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for module, path in mods.items():
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                graph[module] |= {
                    t for t in _imported(module, node, mods) if t not in (module, "vfilc")
                }
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of ``graph`` as ``[a, b, ..., a]``, or None (depth-first search)."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return path[path.index(nxt) :] + [nxt]
            if nxt not in state and (found := visit(nxt)):
                return found
        path.pop()
        state[node] = 2
        return None

    for start in sorted(graph):
        if start not in state and (found := visit(start)):
            return found
    return None


def test_cycle_finder_on_hand_made_graphs() -> None:
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": set()}) is None
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b", "c"}, "b": {"c"}, "c": set(), "d": {"d2"}, "d2": {"d"}}) == [
        "d",
        "d2",
        "d",
    ]


def test_graph_sees_function_level_and_absolute_imports() -> None:
    graph = import_graph()
    assert "vfilc.core.config" in graph["vfilc.learning.training"]
    assert "vfilc.core.config" in graph["vfilc.runs.demos"]  # `from vfilc import config`
    assert "vfilc.core.parallel" in graph["vfilc.learning.training"]  # imported inside train_all


def test_no_import_cycle() -> None:
    cycle = find_cycle(import_graph())
    assert cycle is None, "import cycle: " + " -> ".join(cycle or [])
