"""Numbered, captioned figures for the book, and the checks an executed chapter must pass.

A chapter draws a figure and hands it to :func:`figure` with a name and a caption computed
from its data; the figure and the caption are glued (myst-nb's ``glue``) under ``name`` and
``name-caption``.  A Markdown cell after it places them as a numbered figure::

    ```{glue:figure} wiping-frequency
    :name: fig-wiping-frequency

    {glue:md}`wiping-frequency-caption:myst`
    ```

The drawing cell is tagged ``remove-output`` (and ``hide-input``): the book shows the figure
once, in its numbered place, while a reader of the notebook in JupyterLab still sees it (and
its caption) below the cell.  Every caption names the paper's figure it corresponds to, or
says that the paper has none; :func:`figure` refuses one that does not.

:func:`figure_problems` checks an executed chapter: every glued figure is placed by a
``glue:figure`` directive with a ``:name:`` and its caption, and every directive's figure was
glued.  :func:`stderr_outputs` lists what a chapter wrote to stderr (the book does not show
it: ``nb_output_stderr: remove``).
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from typing import Any

from vfilc.core.config import ConfigError

__all__ = [
    "PAPER_FIGURES",
    "figure",
    "figure_unavailable",
    "figure_problems",
    "stderr_outputs",
]

#: The paper's figures, numbered in the order of its ``figure`` environments.
PAPER_FIGURES: dict[int, str] = {
    1: "concept of plain VFIL",
    2: "configurations of VFIL and VFILC",
    3: "block diagrams of four-channel bilateral control and of bilateral imitation learning",
    4: "the CRANE-X7 with the cross-structured hand",
    5: "block diagram of the manipulators' controller",
    6: "configuration of the NN model",
    7: "procedure of the wiping task",
    8: "procedure of the mixing task",
    9: "procedure of the shaking task",
    10: "real motion frequencies in the wiping task, four ILC gain sets",
    11: "absolute frequency errors in the wiping task, four ILC gain sets",
    12: "real motion frequencies in the mixing task",
    13: "absolute frequency errors in the mixing task",
    14: "spilling observed in the mixing task",
    15: "real motion frequencies in the shaking task",
    16: "absolute frequency errors in the shaking task",
    17: "mixed behaviours between pulling and shaking",
}

_KEY = re.compile(r"^[a-z0-9][a-z0-9-]*$")
_PAPER_REF = re.compile(r"the paper.s Figs?\.\s*(\d+)|no counterpart in the paper", re.IGNORECASE)
_DIRECTIVE = re.compile(
    r"```\{glue:figure\}\s+(?P<key>\S+)\s*\n(?P<body>.*?)```", re.DOTALL | re.MULTILINE
)


def _check_caption(name: str, caption: object) -> str:
    if not isinstance(name, str) or not _KEY.match(name):
        raise ConfigError(f"figure name must be lower-case letters, digits and '-', got {name!r}")
    if not isinstance(caption, str) or not caption.strip():
        raise ConfigError(f"figure {name!r} needs a caption, got {caption!r}")
    refs = _PAPER_REF.findall(caption)
    if not refs:
        raise ConfigError(
            f"the caption of figure {name!r} must name the paper's figure it corresponds to "
            '("cf. the paper\'s Fig. 10") or say it has "no counterpart in the paper"'
        )
    for ref in refs:
        if ref and int(ref) not in PAPER_FIGURES:
            raise ConfigError(
                f"the caption of figure {name!r} cites the paper's Fig. {ref}; "
                f"the paper has Figs. 1-{max(PAPER_FIGURES)}"
            )
    return caption.strip()


def figure(fig: Any, name: str, caption: str) -> None:
    """Glue ``fig`` as ``name`` and ``caption`` as ``name-caption``, and close the figure.

    Both are also displayed, for a reader of the notebook itself; the book hides the cell's
    output (tag ``remove-output``) and shows them where the ``glue:figure`` directive is.
    """
    caption = _check_caption(name, caption)
    import matplotlib.pyplot as plt
    from IPython.display import Markdown
    from myst_nb import glue

    glue(name, fig, display=True)
    glue(f"{name}-caption", Markdown(caption), display=True)
    plt.close(fig)


def figure_unavailable(name: str, reason: str, caption: str) -> None:
    """Stand in for a figure that could not be drawn (no offscreen rendering): the book keeps
    its numbered place and says why it is empty."""
    caption = _check_caption(name, caption)
    from IPython.display import Markdown
    from myst_nb import glue

    glue(name, Markdown(f"*Not drawn on this machine: {reason}.*"), display=True)
    glue(f"{name}-caption", Markdown(caption), display=True)


def _glued(nb: Mapping[str, Any], *, figures_only: bool = False) -> dict[str, int]:
    """Glued keys of an executed notebook -> index of the cell that glued them; with
    ``figures_only`` only the keys glued as images (a glued Markdown table or sentence is
    placed by ``{glue:md}``, not by ``glue:figure``)."""
    keys: dict[str, int] = {}
    for i, cell in enumerate(nb.get("cells", [])):
        for out in cell.get("outputs", []) if cell.get("cell_type") == "code" else []:
            meta = out.get("metadata", {}).get("scrapbook")
            if not meta or "name" not in meta:
                continue
            if figures_only and not any(k.startswith("image/") for k in out.get("data", {})):
                continue
            keys[meta["name"]] = i
    return keys


def _source(cell: Mapping[str, Any]) -> str:
    src = cell.get("source", "")
    return "".join(src) if isinstance(src, list) else str(src)


def figure_problems(nb: Mapping[str, Any]) -> list[str]:
    """What keeps the figures of an executed notebook from their numbered places."""
    glued = _glued(nb)
    problems: list[str] = []
    placed: set[str] = set()
    for i, cell in enumerate(nb.get("cells", [])):
        if cell.get("cell_type") != "markdown":
            continue
        for m in _DIRECTIVE.finditer(_source(cell)):
            key, body = m.group("key"), m.group("body")
            placed.add(key)
            if key not in glued:
                problems.append(f"cell {i}: glue:figure {key!r} was never glued")
            if f":name: fig-{key}" not in body:
                problems.append(f"cell {i}: glue:figure {key!r} lacks ':name: fig-{key}'")
            if f"{{glue:md}}`{key}-caption:myst`" not in body:
                problems.append(
                    f"cell {i}: glue:figure {key!r} lacks its caption "
                    f"{{glue:md}}`{key}-caption:myst`"
                )
    figures = _glued(nb, figures_only=True)
    for key, i in glued.items():
        if key.endswith("-caption"):
            if key[: -len("-caption")] not in glued:
                problems.append(f"cell {i}: caption {key!r} has no figure")
            continue
        if key not in figures:
            continue
        if key not in placed:
            problems.append(f"cell {i}: figure {key!r} is glued but no glue:figure places it")
        tags = nb["cells"][i].get("metadata", {}).get("tags", [])
        if "remove-output" not in tags:
            problems.append(
                f"cell {i}: glues figure {key!r} but is not tagged 'remove-output' "
                "(the book would show it twice)"
            )
    return problems


def stderr_outputs(nb: Mapping[str, Any]) -> list[tuple[int, str]]:
    """``(cell index, text)`` of every stderr stream an executed notebook holds."""
    found = []
    for i, cell in enumerate(nb.get("cells", [])):
        for out in cell.get("outputs", []) if cell.get("cell_type") == "code" else []:
            if out.get("output_type") == "stream" and out.get("name") == "stderr":
                text = out.get("text", "")
                found.append((i, "".join(text) if isinstance(text, list) else str(text)))
    return found
