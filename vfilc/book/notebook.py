"""What a chapter notebook declares as its parameters, and the check that refuses the rest.

Every source notebook in ``notebooks/`` has one code cell tagged ``parameters``: plain
assignments ``name = default  # what it sets``.  That cell is the only list of a chapter's
parameters: :func:`declared_parameters` reads it, ``python -m vfilc.book.reproduce`` passes a
chapter only the names it declares and lists them in its ``--help``, and the README's list
is generated from it (:func:`parameters_markdown`).

The cell after it calls :func:`check_parameters` before any work starts.  It refuses

* a value a declared parameter may not hold (the rules are :data:`NOTEBOOK_PARAMETERS`),
  naming the parameter and what is allowed;
* a name the chapter does not declare.  Plain ``papermill -p NAME VALUE`` only warns about
  such a name and injects it into a cell of its own (tagged ``injected-parameters``, its
  source starting with the comment ``# Parameters``); the check finds that cell in the
  kernel's input history and refuses every name assigned there that the chapter lacks.
"""

from __future__ import annotations

import ast
import difflib
import io
import tokenize
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from vfilc.core.config import PROFILES, ROOT, ConfigError, check_seed, check_workers
from vfilc.core.parallel import LOCAL_DASK, check_address

__all__ = [
    "NotebookParameter",
    "NOTEBOOK_PARAMETERS",
    "check_notebook_parameter",
    "NOTEBOOKS",
    "PAPERMILL_MARKER",
    "Declared",
    "declared_parameters",
    "injected_names",
    "check_parameters",
    "parameters_markdown",
    "parameters_text",
]

#: the chapters' source notebooks
NOTEBOOKS: Path = ROOT / "notebooks"
#: first line of the cell papermill injects (its ``Parameters`` comment in Python)
PAPERMILL_MARKER = "# Parameters"


@dataclass(frozen=True)
class NotebookParameter:
    """What a notebook parameter of this name may hold."""

    check: Callable[[object, str], object]  #: returns the value or raises ConfigError
    allowed: str  #: what is allowed, in words (Markdown), for errors and the parameter list


def _check_profile_name(value: object, name: str) -> str:
    if not isinstance(value, str) or value not in PROFILES:
        raise ConfigError(
            f"{name} must be one of {', '.join(map(repr, sorted(PROFILES)))}, "
            f"got {value!r} ({type(value).__name__})"
        )
    return value


#: The rule of every parameter name a chapter may declare; each rule is a ``check_*`` of
#: :mod:`vfilc.core.config` (or of :mod:`vfilc.core.parallel` for the scheduler address).
NOTEBOOK_PARAMETERS: dict[str, NotebookParameter] = {
    "profile": NotebookParameter(
        _check_profile_name, "one of " + ", ".join(f"`{p}`" for p in sorted(PROFILES))
    ),
    "seed": NotebookParameter(check_seed, "an integer >= 0"),
    "workers": NotebookParameter(check_workers, "an integer >= 1"),
    "address": NotebookParameter(
        check_address, f"`None`, `{LOCAL_DASK!r}` or a scheduler address `'tcp://host:port'`"
    ),
}


def check_notebook_parameter(name: str, value: object) -> object:
    """Check one notebook parameter by the rule of its name; refuse a name without a rule."""
    if name not in NOTEBOOK_PARAMETERS:
        raise ConfigError(
            f"{name!r} is not a known notebook parameter; known: {sorted(NOTEBOOK_PARAMETERS)}"
        )
    return NOTEBOOK_PARAMETERS[name].check(value, name)


@dataclass(frozen=True)
class Declared:
    """One parameter as its chapter declares it."""

    name: str
    default: str  #: the default's source text
    comment: str  #: the comment after it: what the parameter sets


def _parameters_source(path: Path) -> str:
    import nbformat

    try:
        nb = nbformat.read(path, as_version=4)
    except (OSError, ValueError, nbformat.ValidationError) as exc:
        raise ConfigError(f"notebook {path} cannot be read: {exc}") from exc
    cells = [
        c for c in nb.cells if c.cell_type == "code" and "parameters" in c.metadata.get("tags", [])
    ]
    if len(cells) != 1:
        raise ConfigError(
            f"notebook {path} must have exactly one code cell tagged 'parameters', has {len(cells)}"
        )
    return cells[0].source


def _assignments(source: str, where: str) -> list[tuple[str, int, str]]:
    """``(name, line, value source)`` of the top-level ``name = value`` lines of ``source``."""
    try:
        tree = ast.parse(source)
    except SyntaxError as exc:
        raise ConfigError(f"{where} is not valid Python: {exc}") from exc
    out = []
    for node in tree.body:
        if isinstance(node, ast.Assign) and all(isinstance(t, ast.Name) for t in node.targets):
            value = ast.get_source_segment(source, node.value) or ""
            out += [(t.id, node.lineno, value) for t in node.targets]  # type: ignore[attr-defined]
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            value = ast.get_source_segment(source, node.value) if node.value else ""
            out.append((node.target.id, node.lineno, value or ""))
        else:
            raise ConfigError(
                f"{where} may hold only assignments `name = value`; line {node.lineno} is not one"
            )
    return out


def declared_parameters(path: str | Path) -> dict[str, Declared]:
    """The parameters the notebook at ``path`` declares, in the order of its cell."""
    path = Path(path)
    source = _parameters_source(path)
    comments: dict[int, str] = {}
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        if tok.type == tokenize.COMMENT:
            comments[tok.start[0]] = tok.string.lstrip("#").strip()
    out: dict[str, Declared] = {}
    for name, line, value in _assignments(source, f"the parameters cell of {path.name}"):
        out[name] = Declared(name, value, comments.get(line, ""))
    return out


def injected_names(history: Iterable[object]) -> list[str]:
    """Names assigned in the cells papermill injected, from a kernel's input history."""
    names: list[str] = []
    for entry in history:
        lines = entry.strip().splitlines() if isinstance(entry, str) else []
        if not lines or lines[0].strip() != PAPERMILL_MARKER:
            continue
        try:
            found = _assignments(entry, "the cell papermill injected")
        except ConfigError:
            continue  # not papermill's: its cells hold nothing but assignments
        names += [n for n, _, _ in found if n not in names]
    return names


def _history(namespace: Mapping[str, object]) -> Sequence[object]:
    hist = namespace.get("In")
    if isinstance(hist, list):
        return hist
    try:  # the namespace of a function, not of the notebook: ask IPython
        from IPython import get_ipython

        shell = get_ipython()
    except ImportError:  # pragma: no cover - IPython comes with the kernel
        return []
    hist = shell.user_ns.get("In") if shell is not None else None
    return hist if isinstance(hist, list) else []


def check_parameters(chapter: str, namespace: Mapping[str, object]) -> None:
    """Refuse a notebook's parameters before it does any work.

    ``chapter`` is the source notebook's name without ``.ipynb`` (``"06_wiping"``);
    ``namespace`` is the notebook's ``globals()``.  Every declared parameter is checked by the
    rule of its name; a name papermill injected that the chapter does not declare is refused,
    with the chapter's parameters and the nearest declared name.
    """
    path = NOTEBOOKS / f"{chapter}.ipynb"
    if not path.is_file():
        raise ConfigError(f"chapter {chapter!r} has no source notebook {path}")
    declared = declared_parameters(path)
    listing = ", ".join(declared) or "none"
    for name in injected_names(_history(namespace)):
        if name not in declared:
            near = difflib.get_close_matches(name, list(declared), n=1)
            hint = f"; did you mean {near[0]!r}?" if near else ""
            raise ConfigError(
                f"{name!r} is not a parameter of {chapter}; its parameters are {listing}{hint}"
            )
    for name in declared:
        if name not in namespace:
            raise ConfigError(
                f"parameter {name!r} of {chapter} is not set: run the cell tagged 'parameters'"
            )
        check_notebook_parameter(name, namespace[name])


def _chapters(notebooks: Iterable[Path] | None) -> list[Path]:
    return sorted(NOTEBOOKS.glob("[0-9][0-9]_*.ipynb")) if notebooks is None else list(notebooks)


def parameters_markdown(notebooks: Iterable[Path] | None = None) -> str:
    """A Markdown table of every chapter's parameters (the README's list)."""
    rows = [
        "| chapter | parameter | default | allowed | what it sets |",
        "|---|---|---|---|---|",
    ]
    for path in _chapters(notebooks):
        for p in declared_parameters(path).values():
            rule = NOTEBOOK_PARAMETERS.get(p.name)
            allowed = rule.allowed if rule else "(no rule)"
            rows.append(f"| `{path.stem}` | `{p.name}` | `{p.default}` | {allowed} | {p.comment} |")
    return "\n".join(rows) + "\n"


def parameters_text(notebooks: Iterable[Path] | None = None) -> str:
    """Every chapter's parameters as plain text (``python -m vfilc.book.reproduce --help``)."""
    lines = []
    for path in _chapters(notebooks):
        lines.append(f"  {path.stem}:")
        for p in declared_parameters(path).values():
            rule = NOTEBOOK_PARAMETERS.get(p.name)
            allowed = rule.allowed.replace("`", "") if rule else "(no rule)"
            lines.append(f"    {p.name} = {p.default}  ({allowed}) {p.comment}".rstrip())
    return "\n".join(lines)
