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
glued.  :func:`caption_number_problems` holds a caption to its figure: every number the
caption states must be shown by the figure (:func:`figure` refuses a caption with one that
is not).  :func:`stderr_outputs` lists what a chapter wrote to stderr (the book does not show
it: ``nb_output_stderr: remove``).
"""

from __future__ import annotations

import re
from collections.abc import Iterator, Mapping
from typing import Any

from vfilc.core.config import ConfigError

__all__ = [
    "PAPER_FIGURES",
    "caption_numbers",
    "caption_number_problems",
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


#: A number of a caption: digits with an optional decimal part, not joined to a letter, a digit
#: or an underscore on either side (so not the "10" of the name ``h10cm``, the "2" of the joint
#: ``J2`` nor the "7" of ``CRANE-X7``), with an optional percent sign after it.
_NUMBER = re.compile(r"(?<![\w.])(\d+(?:\.\d+)?)(?!\w|\.\d)(\s*%)?")
#: A number a figure writes: as :data:`_NUMBER`, but a unit may follow it ("0.6Hz").
_WRITTEN = re.compile(r"(?<![\w.])(\d+(?:\.\d+)?)(?!\d|\.\d)")
#: A number that names something rather than states a value: the paper's figures
#: ("the paper's Fig. 12", "the paper's Figs. 10 and 11") and an equation ("equation 1",
#: "Eq. (1)").
_NOT_A_CLAIM = re.compile(
    r"the paper.s (?:Figs?\.|Figures?)\s*\d+(?:\s*(?:,|and|-|\u2013|to)\s*\d+)*"
    r"|\b(?:equations?|eqs?\.)\s*\(?\d+\)?",
    re.IGNORECASE,
)


def caption_numbers(caption: str) -> list[tuple[str, bool]]:
    """The numbers a caption states, as ``(digits, percent)``, in the order they appear.

    Left out, since they name rather than state a value:

    * the paper's figures: "the paper's Fig. 12", "the paper's Figs. 10 and 11" (or
      "Figure(s)"); :func:`figure` checks that they exist;
    * equations: "equation 1", "Eq. (1)";
    * digits joined to a letter, a digit or an underscore without a space, which are part
      of a name: the conditions ``h10cm`` and ``water25ml``, the joints ``J2`` and ``j7``, the
      robot ``CRANE-X7``, the demonstration ``wiping_h10cm_f0.80_r0``.

    A sign is not read: a hyphen before a digit in prose is most often a range's dash
    ("0.88-0.93"), so "-0.5" is the number 0.5 (and matches a drawn 0.5 or -0.5).
    """
    if not isinstance(caption, str):
        raise ConfigError(f"a caption must be a string, got {caption!r}")
    text = _NOT_A_CLAIM.sub(" ", caption)
    return [(m.group(1), bool(m.group(2))) for m in _NUMBER.finditer(text)]


def _shown_axes(fig: Any) -> Iterator[tuple[Any, Any, tuple[float, float]]]:
    """``(axes, axis, limits)`` of every axis the figure draws (not one of an axes turned
    off, nor a hidden one)."""
    for ax in fig.axes:
        if not (ax.get_visible() and ax.axison):
            continue
        for axis, lim in ((ax.xaxis, ax.get_xlim()), (ax.yaxis, ax.get_ylim())):
            if axis.get_visible():
                yield ax, axis, lim


def _artists(artist: Any) -> Iterator[Any]:
    """``artist`` and everything it holds that is drawn: not what is hidden, nor an axis of
    an axes turned off; and not the ticks of an axis (the ticks that are drawn are read from
    the axis, see :func:`_figure_values`)."""
    from matplotlib.axes import Axes
    from matplotlib.axis import Axis, Tick

    if not artist.get_visible():
        return
    yield artist
    off = isinstance(artist, Axes) and not artist.axison
    for child in artist.get_children():
        if not isinstance(child, Tick) and not (off and isinstance(child, Axis)):
            yield from _artists(child)


def _data_axes(artist: Any, transform: Any) -> tuple[bool, bool]:
    """Whether ``artist``'s x and y are in its axes' data coordinates (an ``axhline``'s y is,
    its x is not; a legend's handles are in neither)."""
    ax = getattr(artist, "axes", None)
    if ax is None or transform is None:
        return False, False
    return transform.contains_branch_seperately(ax.transData)


def _xy_values(xy: Any, data: tuple[bool, bool]) -> list[float]:
    import numpy as np

    try:
        a = np.ma.filled(np.ma.asarray(xy, dtype=float), np.nan).reshape(-1, 2)
    except (TypeError, ValueError):
        return []
    cols = [a[:, i] for i in (0, 1) if data[i]]
    return [float(v) for c in cols for v in c[np.isfinite(c)]]


def _figure_values(fig: Any) -> tuple[list[float], list[str]]:
    """What ``fig`` shows: the values it draws, and the texts it writes.

    Drawn values: the x and y of every line, the offsets of a scatter, the vertices of a
    collection's paths (errorbar segments, bands, bars, meshes) and of a patch (a bar's
    rectangle, a span), a contour's levels, an image's or a mesh's least and largest value,
    the limits of every axis drawn and the values of its ticks within them; each in its
    axes' data coordinates only (not a legend's handles, nor a marker's shape).  Nothing
    hidden counts, nor an axis of an axes turned off.  Texts: every visible text of the
    figure (titles, axis labels, legend entries, annotations, a colour bar's label) and the
    tick labels drawn.
    """
    import numpy as np
    from matplotlib.collections import Collection, PathCollection
    from matplotlib.contour import ContourSet
    from matplotlib.image import AxesImage
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch, Rectangle
    from matplotlib.text import Text

    fig.canvas.draw()  # the tick labels exist once the figure has been drawn
    values: list[float] = []
    texts: list[str] = []
    for a in _artists(fig):
        if isinstance(a, Text):
            texts.append(a.get_text())
        elif isinstance(a, Line2D):
            data = _data_axes(a, a.get_transform())
            values += _xy_values(np.column_stack(a.get_data(orig=False)), data)
        elif isinstance(a, Collection):
            if isinstance(a, ContourSet):
                values += [float(v) for v in np.ravel(a.levels)]
            if not isinstance(a, PathCollection):  # a scatter's paths are its markers
                data = _data_axes(a, a.get_transform())
                for path in a.get_paths():
                    values += _xy_values(path.vertices, data)
            offsets = a.get_offsets()
            if len(offsets):
                values += _xy_values(offsets, _data_axes(a, a.get_offset_transform()))
            arr = a.get_array()
            if arr is not None and np.ma.count(arr):
                values += [float(np.ma.min(arr)), float(np.ma.max(arr))]
        elif isinstance(a, Patch) and a is not getattr(a.axes, "patch", None):
            data = _data_axes(a, a.get_transform())
            if isinstance(a, Rectangle):
                x, y, w, h = a.get_x(), a.get_y(), a.get_width(), a.get_height()
                values += _xy_values([(x, y), (w, h), (x + w, y + h)], data)
            else:
                path = a.get_path().transformed(a.get_patch_transform())
                values += _xy_values(path.vertices, data)
        elif isinstance(a, AxesImage):
            arr = np.ma.masked_invalid(np.ma.asarray(a.get_array(), dtype=float))
            if np.ma.count(arr):
                values += [float(arr.min()), float(arr.max())]
    for _ax, axis, lim in _shown_axes(fig):
        lo, hi = min(lim), max(lim)
        values += [lo, hi]
        for minor in (False, True):
            locs = axis.get_minorticklocs() if minor else axis.get_majorticklocs()
            values += [float(v) for v in locs if lo <= v <= hi]
            texts += [t.get_text() for t in axis.get_ticklabels(minor=minor) if t.get_visible()]
    return values, [t for t in texts if t]


def _decimals(digits: str) -> int:
    return len(digits.partition(".")[2])


def _rounds_to(value: Any, number: float, decimals: int) -> Any:
    """Whether ``value`` (a float or an array) printed with ``decimals`` decimals reads
    ``number``, its sign aside."""
    half = 0.5 * 10.0**-decimals
    return abs(abs(value) - number) <= half * (1 + 1e-9)


def caption_number_problems(fig: Any, caption: str) -> list[str]:
    """The numbers of ``caption`` (see :func:`caption_numbers`) that ``fig`` does not show.

    A number is shown if a value the figure draws (see :func:`_figure_values`) reads as it
    when printed with the number's decimals: "0.13" is shown by a drawn 0.1297, "5" by a
    drawn 5.2.  It is also shown if the figure writes it (a tick label, a legend entry, an
    annotation, a title) with at least its decimals: "0.13" by a legend's "0.1297 Hz" or
    "0.13", "5" by an "n = 5", but "0.6" not by a tick label "1", nor "5" by "h5cm" (digits
    joined to a letter before them are a name; a unit after them, "0.6Hz", is read).  A
    percentage, "81 %", is also shown by the fraction 0.81, drawn or written.
    """
    numbers = caption_numbers(caption)
    if not numbers:
        return []
    import numpy as np

    values, texts = _figure_values(fig)
    drawn = np.unique(np.abs(np.asarray(values, dtype=float)))
    drawn = drawn[np.isfinite(drawn)]
    written: list[tuple[float, int]] = []
    for text in texts:
        for m in _WRITTEN.finditer(text):
            written.append((float(m.group(1)), _decimals(m.group(1))))
    missing: list[str] = []
    for digits, percent in numbers:
        number, decimals = float(digits), _decimals(digits)
        wanted = [(number, decimals)]
        if percent:
            wanted.append((number / 100, decimals + 2))
        shown = any(
            bool(np.any(_rounds_to(drawn, n, d)))
            or any(wd >= d and _rounds_to(w, n, d) for w, wd in written)
            for n, d in wanted
        )
        if not shown:
            label = f"{digits} %" if percent else digits
            if label not in missing:
                missing.append(label)
    return [f"{label} is not shown by the figure" for label in missing]


def figure(fig: Any, name: str, caption: str) -> None:
    """Glue ``fig`` as ``name`` and ``caption`` as ``name-caption``, and close the figure.

    Both are also displayed, for a reader of the notebook itself; the book hides the cell's
    output (tag ``remove-output``) and shows them where the ``glue:figure`` directive is.
    Every number the caption states must be shown by the figure
    (:func:`caption_number_problems`): a caption cannot drift from what it describes.
    """
    caption = _check_caption(name, caption)
    missing = caption_number_problems(fig, caption)
    if missing:
        raise ConfigError(
            f"the caption of figure {name!r} states numbers its figure does not show: "
            + "; ".join(missing)
        )
    import matplotlib.pyplot as plt
    from IPython.display import Markdown
    from myst_nb import glue

    glue(name, fig, display=True)
    glue(f"{name}-caption", Markdown(caption), display=True)
    plt.close(fig)


def figure_unavailable(name: str, reason: str, caption: str) -> None:
    """Stand in for a figure that could not be drawn (no offscreen rendering): the book keeps
    its numbered place and says why it is empty.  With no figure, the caption's numbers are
    not checked (:func:`caption_number_problems`)."""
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
