"""The package's layers, kept: a lower layer never imports a higher one.

Data flow one way, robot -> demonstrations -> datasets -> models -> runs -> tables -> figures,
and the imports follow it.  Every import statement of every module is read (function-level
imports included, since a lazy import is still a dependency), resolved to the layer it names,
and held against the order of :data:`vfilc.LAYERS`.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import vfilc

PKG = Path(vfilc.__file__).resolve().parent
RANK = {name: k for k, name in enumerate(vfilc.LAYERS)}


def _modules() -> list[Path]:
    return sorted(p for p in PKG.rglob("*.py") if "__pycache__" not in p.parts)


def _dotted(path: Path) -> list[str]:
    parts = list(path.relative_to(PKG.parent).with_suffix("").parts)
    return parts[:-1] if parts[-1] == "__init__" else parts


def _imported(path: Path) -> list[tuple[int, str]]:
    """``(line, dotted name)`` of every vfilc module or name that ``path`` imports."""
    tree = ast.parse(path.read_text(), filename=str(path))
    here = _dotted(path)
    package = here if path.name == "__init__.py" else here[:-1]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names if a.name.split(".")[0] == "vfilc"]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if mod.split(".")[0] != "vfilc":
                continue
            # ``from vfilc.sim import robot`` imports vfilc.sim.robot
            out += [(node.lineno, f"{mod}.{a.name}") for a in node.names]
    return out


def _layer(dotted: str) -> str | None:
    parts = dotted.split(".")
    return parts[1] if len(parts) > 1 and parts[1] in RANK else None


def test_every_module_belongs_to_a_layer_or_is_one_of_the_few_flat_ones():
    flat = sorted(p.name for p in PKG.glob("*.py"))
    assert len(flat) <= 4, f"more than four modules left flat in vfilc/: {flat}"
    for p in _modules():
        rel = p.relative_to(PKG)
        if len(rel.parts) > 1:
            assert rel.parts[0] in RANK, f"vfilc/{rel} is in no layer of vfilc.LAYERS"


def test_no_layer_imports_a_higher_one():
    up = []
    for p in _modules():
        mine = _layer(".".join(_dotted(p)))
        for line, name in _imported(p):
            theirs = _layer(name)
            if theirs is None:
                continue  # vfilc itself (the pins) or a flat module
            if mine is None:
                continue  # the package's face may re-export anything
            if RANK[theirs] > RANK[mine]:
                up.append(f"vfilc/{p.relative_to(PKG)}:{line} ({mine}) imports {name} ({theirs})")
    assert not up, "imports that run up the layers:\n" + "\n".join(up)


def test_the_contract_catches_an_upward_import(tmp_path, monkeypatch):
    """The check itself can fail: a sim module importing the book is reported."""
    fake = PKG / "sim" / "_upward_probe.py"
    try:
        fake.write_text("from vfilc.book.plots import iteration_plot\n")
        with pytest.raises(AssertionError, match="_upward_probe.py:1 .sim. imports vfilc.book"):
            test_no_layer_imports_a_higher_one()
    finally:
        fake.unlink()


def test_no_module_is_longer_than_700_lines():
    long = [
        f"vfilc/{p.relative_to(PKG)}: {n} lines"
        for p in _modules()
        if (n := len(p.read_text().splitlines())) > 700
    ]
    assert not long, "modules over 700 lines:\n" + "\n".join(long)


def test_the_package_docstring_lists_every_module():
    doc = vfilc.__doc__ or ""
    names = [".".join(_dotted(p)) for p in _modules() if not p.name.startswith("_")]
    missing = [n for n in names if n not in doc]
    assert not missing, f"the layer table of vfilc/__init__.py leaves out: {missing}"
