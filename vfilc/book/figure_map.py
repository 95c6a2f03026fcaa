"""The paper's figures and numbers, each beside the place in the book that reproduces it.

The summary chapter's map is one table: a row for each of the paper's 17 figures and one for
each number of its Results and Discussion (:func:`vfilc.book.paper.paper_results`).  Which
book figure or section answers which paper figure is structure, not a result, and is written
down here (:data:`FIGURE_MAP`, :func:`number_places`); everything that is a result comes from
the run: a number's row is a row of :func:`vfilc.book.paper.compare`, the paper's value
beside ours with its 95 % interval, formatted as the headline table formats it
(:func:`vfilc.book.paper.fmt_with_interval`), and what ours rests on or why it is not
applicable.

Because a written-down map can go stale when a chapter renames a figure, it is checked:

- :func:`latex_figures` reads the ``figure`` environments of the paper's LaTeX (number,
  ``\\label`` and caption), so that a test can hold :data:`FIGURE_MAP` against them, each
  exactly once;
- :func:`map_problems` holds every place of the map against the book's sources: a figure
  must be glued by the chapter named (a ``figure(fig, name, caption)`` or
  ``figure_unavailable(name, ...)`` call of its code, read with :mod:`ast`) and placed there
  by a ``glue:figure`` directive with ``:name: fig-<name>``, a page's figure must carry that
  ``:name:``, and a section must be a heading of the chapter.

:func:`figure_map` gives the table as plain text; :func:`figure_map_markdown` as the chapter
shows it, each place a link (``{doc}`` to the chapter, ``{numref}`` to the figure).
"""

from __future__ import annotations

import ast
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from vfilc.book.checks import PAPER_FIGURES
from vfilc.book.notebook import NOTEBOOKS
from vfilc.book.paper import fmt_number, fmt_with_interval, paper_results
from vfilc.core.config import ROOT, ConfigError

__all__ = [
    "STATUSES",
    "Place",
    "PaperFigure",
    "FIGURE_MAP",
    "LatexFigure",
    "latex_figures",
    "number_places",
    "glued_figures",
    "placed_figures",
    "page_figures",
    "headings",
    "map_problems",
    "figure_map",
    "figure_map_markdown",
]

#: the book's pages that are not notebooks (``book/<name>.md``)
PAGES: Path = ROOT / "book"

#: what a paper figure's status says
STATUSES: dict[str, str] = {
    "reproduced": "the same plot, drawn from our runs",
    "counterpart": "what the paper shows in a photograph or a sketch, shown another way: a "
    "render of the simulation, a measurement",
    "drawn": "a diagram, drawn in the book",
    "not reproduced": "not in the book; the row says why, and where the book treats its "
    "subject instead",
    "computed": "a number of ours, computed from the run's results tables",
}


@dataclass(frozen=True)
class Place:
    """Where in the book: a chapter (a notebook's stem, ``"06_wiping"``, or a page of
    ``book/``, ``"intro"``), and in it a figure (its glued name, without ``fig-``) or a
    section (its heading), with ``what`` it shows there where the place alone does not say."""

    chapter: str
    figure: str | None = None
    section: str | None = None
    what: str = ""


@dataclass(frozen=True)
class PaperFigure:
    """One of the paper's figures: its number and ``\\label``, its :data:`STATUSES` key, how
    the book reproduces it or why it does not, and the places."""

    number: int
    label: str
    status: str
    note: str
    places: tuple[Place, ...] = ()


_BLOCK = "A block diagram, not drawn in the book: "
_PROCEDURE = (
    "Photographs of the real task, one per phase; the book renders one simulated "
    "demonstration at the end of each phase instead."
)

#: The paper's figures, in the order of its LaTeX, each with the book's places.
FIGURE_MAP: tuple[PaperFigure, ...] = (
    PaperFigure(1, "fig:vfil", "counterpart",
                "The concept shown on data: wiping demonstrations at their metronome "
                "frequencies before and after VFIL's resampling to the base frequency; the "
                "introduction's diagram draws it with the ILC around it.",
                (Place("04_vfil", "vfil-resampling"), Place("intro", "intro-diagram"))),
    PaperFigure(2, "fig:vfilc", "drawn",
                "Drawn by hand in the introduction, one picture for both configurations "
                "(VFILC's first iteration is plain VFIL); chapter 1 writes the ILC's law, "
                "equations 1 and 2, and runs it on a toy plant.",
                (Place("intro", "intro-diagram"),
                 Place("01_ilc", section="Iterative learning control of the motion frequency",
                       what="equations 1 and 2"))),
    PaperFigure(3, "fig:4chbcil", "not reproduced",
                _BLOCK + "chapter 2 writes the four-channel law and its two control "
                "objectives as equations and checks both, in free motion and pressing on a "
                "box; in the task chapters the learned model takes the leader's place.",
                (Place("02_robot_control", "robot-free-motion"),
                 Place("02_robot_control", "robot-press"))),
    PaperFigure(4, "fig:crane", "counterpart",
                "A photograph of the real arm; the book renders its MuJoCo model of both arms "
                "instead, the CRANE-X7's two-finger gripper standing in for the "
                "cross-structured hand.",
                (Place("02_robot_control", "robot-arms"),)),
    PaperFigure(5, "fig:dobrfob", "not reproduced",
                _BLOCK + "chapter 2 writes the DOB and the RFOB as equations and sets the "
                "RFOB's estimate beside the true contact torque.",
                (Place("02_robot_control", "robot-press"),)),
    PaperFigure(6, "fig:nnmodel", "not reproduced",
                _BLOCK + "chapter 5 states the LSTM's layout in words (its inputs, LSTM "
                "layers, one linear layer to its outputs) beside the schedule it was trained "
                "on.",
                (Place("05_learning", section="Learning"),)),
    PaperFigure(7, "fig:wptask", "counterpart", _PROCEDURE,
                (Place("03_demonstrations", "procedure-wiping"),)),
    PaperFigure(8, "fig:mxtask", "counterpart", _PROCEDURE,
                (Place("03_demonstrations", "procedure-mixing"),)),
    PaperFigure(9, "fig:shtask", "counterpart", _PROCEDURE,
                (Place("03_demonstrations", "procedure-shaking"),)),
    PaperFigure(10, "fig:wpfreq2", "reproduced",
                "Both commands, each gain set and the non-VFIL baseline, the command as "
                "red dashes, one column per surface height.",
                (Place("06_wiping", "wiping-frequency"),
                 Place("01_ilc", "ilc-toy-frequency", what="the same layout on the toy plant"),
                 Place("10_beyond", "beyond-d-filter",
                       what="the large-Kd oscillation, with and without a D filter"))),
    PaperFigure(11, "fig:wpabs2", "reproduced",
                "Both commands, each gain set and the non-VFIL baseline, one column per "
                "surface height.",
                (Place("06_wiping", "wiping-error"),
                 Place("01_ilc", "ilc-toy-error", what="the same layout on the toy plant"))),
    PaperFigure(12, "fig:mxfreq", "reproduced",
                "Both commands, VFILC with the basic gains and the non-VFIL baseline, the "
                "command as red dashes, one column per condition (salt; salt and sugar).",
                (Place("07_mixing", "mixing-frequency"),)),
    PaperFigure(13, "fig:mxabs", "reproduced",
                "Both commands, VFILC with the basic gains and the non-VFIL baseline, one "
                "column per condition (salt; salt and sugar).",
                (Place("07_mixing", "mixing-error"),)),
    PaperFigure(14, "fig:spilling", "counterpart",
                "Photographs of spilt powder and of a knocked-down mortar; the book weighs "
                "the powder outside the mortar instead.",
                (Place("07_mixing", "mixing-spillage", what="per trial"),
                 Place("03_demonstrations", "demos-spillage",
                       what="over time, in the demonstrations"))),
    PaperFigure(15, "fig:shfreq", "reproduced",
                "Both commands, VFILC with the basic gains and the non-VFIL baseline, the "
                "command as red dashes, one column per water volume.",
                (Place("08_shaking", "shaking-frequency"),)),
    PaperFigure(16, "fig:shabs", "reproduced",
                "Both commands, VFILC with the basic gains and the non-VFIL baseline, one "
                "column per water volume.",
                (Place("08_shaking", "shaking-error"),)),
    PaperFigure(17, "fig:conflation", "not reproduced",
                "Photographs of two behaviours of the real robot: the tube pulled out of its "
                "rack at an angle, and the rack removed with it. Our runs do not measure the "
                "angle of the pull, and our rack is fixed in place, so it cannot be "
                "removed."),
)  # fmt: skip


_TASK_CHAPTERS: dict[str, str] = {"wiping": "06_wiping", "mixing": "07_mixing",
                                  "shaking": "08_shaking"}  # fmt: skip


def number_places(task: str, metric: str) -> tuple[Place, ...]:
    """Where the book shows the quantity of one of the paper's numbers (a row of
    :func:`vfilc.book.paper.paper_results`), beside the tables that hold every row (the task
    chapter's *Against the paper*, the summary's first): the task chapter's figure or table
    of that quantity, and the summary's figure or table that collects it."""
    if task == "all":
        return (Place("09_summary", section="Side by side", what="the table at its top"),)
    if task not in _TASK_CHAPTERS:
        raise ConfigError(f"the paper's number {metric!r} names an unknown task {task!r}")
    ch = _TASK_CHAPTERS[task]
    if "spillage" in metric:
        return (Place(ch, f"{task}-spillage"),)
    if "success rate" in metric:
        return (Place(ch, section="Success and failure"),
                Place("09_summary", section="Success rates"))  # fmt: skip
    if "grasp failures" in metric:
        return (Place(ch, section="Grasp failures"),)
    if "failed iterations" in metric:
        return (Place(ch, section="Success and failure"),)
    if "error reduction" in metric:
        return (Place(ch, f"{task}-error"), Place("09_summary", "summary-reductions"))
    if "frequency error" in metric:
        return (Place(ch, f"{task}-error"),)
    if "frequency" in metric:
        return (Place(ch, f"{task}-frequency"),)
    raise ConfigError(f"no place in the book is known for the paper's {task} {metric!r}")


# --- the paper's LaTeX ---------------------------------------------------------------------


@dataclass(frozen=True)
class LatexFigure:
    """A ``figure`` environment of the paper: its number (order in the text), ``\\label``
    and caption."""

    number: int
    label: str
    caption: str


_ENV = re.compile(r"\\begin\{figure\*?\}(.*?)\\end\{figure\*?\}", re.DOTALL)
_SUBENV = re.compile(r"\\begin\{subfigure\}.*?\\end\{subfigure\}", re.DOTALL)
_CAPTION = re.compile(r"\\caption(?:\[[^\]]*\])?\{")
_LABEL = re.compile(r"\\label\{([^}]*)\}")


def _braced(text: str, start: int) -> tuple[str, int]:
    """The text from ``start`` (just after an opening brace) to its closing brace, and the
    position after it."""
    depth, i = 1, start
    while i < len(text):
        c = text[i]
        if c == "\\":
            i += 2
            continue
        depth += {"{": 1, "}": -1}.get(c, 0)
        if depth == 0:
            return text[start:i], i + 1
        i += 1
    raise ConfigError("a caption's braces do not close")


def latex_figures(tex: str) -> list[LatexFigure]:
    """The ``figure`` environments of ``tex``, in order: each one's caption (its own
    ``\\caption``, not a subfigure's) and the ``\\label`` that follows it (a ``\\subfloat``'s
    labels come before). Comments are dropped first."""
    tex = re.sub(r"(?<!\\)%.*", "", tex)
    out = []
    for k, env in enumerate(_ENV.finditer(tex), start=1):
        body = _SUBENV.sub("", env.group(1))
        cap = _CAPTION.search(body)
        if cap is None:
            raise ConfigError(f"figure environment {k} of the paper has no caption")
        caption, end = _braced(body, cap.end())
        label = _LABEL.search(body, end)
        if label is None:
            raise ConfigError(f"figure environment {k} of the paper has no label after its caption")
        out.append(LatexFigure(k, label.group(1), " ".join(caption.split())))
    return out


# --- the book's sources --------------------------------------------------------------------


def _cells(path: Path, kind: str) -> list[str]:
    import nbformat

    nb = nbformat.read(path, as_version=4)
    return [c.source for c in nb.cells if c.cell_type == kind]


def _name_arg(call: ast.Call) -> ast.expr | None:
    func = call.func
    name = func.id if isinstance(func, ast.Name) else getattr(func, "attr", None)
    pos = {"figure": 1, "figure_unavailable": 0}.get(name)
    if pos is None:
        return None
    for kw in call.keywords:
        if kw.arg == "name":
            return kw.value
    return call.args[pos] if len(call.args) > pos else None


def glued_figures(notebook: Path) -> list[str]:
    """The names a chapter glues its figures under: the name of each ``figure(fig, name,
    caption)`` and ``figure_unavailable(name, reason, caption)`` call in its code cells, an
    f-string's fields written ``{}`` (``"procedure-{}"``)."""
    names = []
    for src in _cells(notebook, "code"):
        code = "\n".join("" if ln.lstrip()[:1] in "%!" else ln for ln in src.splitlines())
        for node in ast.walk(ast.parse(code)):
            arg = _name_arg(node) if isinstance(node, ast.Call) else None
            if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
                names.append(arg.value)
            elif isinstance(arg, ast.JoinedStr):
                names.append("".join(v.value if isinstance(v, ast.Constant) else "{}"
                                     for v in arg.values))  # fmt: skip
    return names


_GLUE_FIGURE = re.compile(r"```\{glue:figure\}\s+(\S+)[^\n]*\n(.*?)```", re.DOTALL)
_PAGE_FIGURE = re.compile(r"```\{figure\}[^\n]*\n(.*?)```", re.DOTALL)
_NAME = re.compile(r"^:name:\s*fig-(\S+)\s*$", re.MULTILINE)


def placed_figures(notebook: Path) -> set[str]:
    """The figures a chapter places: each ``glue:figure`` directive whose ``:name:`` is
    ``fig-`` and its key."""
    found = (m for src in _cells(notebook, "markdown") for m in _GLUE_FIGURE.finditer(src))
    return {m.group(1) for m in found if m.group(1) in _NAME.findall(m.group(2))}


def page_figures(page: Path) -> set[str]:
    """The ``:name:`` (without ``fig-``) of each ``figure`` directive of a Markdown page."""
    text = page.read_text(encoding="utf-8")
    return {n for m in _PAGE_FIGURE.finditer(text) for n in _NAME.findall(m.group(1))}


def headings(path: Path) -> set[str]:
    """The headings of a chapter's Markdown cells, or of a Markdown page."""
    texts = [path.read_text(encoding="utf-8")] if path.suffix == ".md" else _cells(path, "markdown")
    return {m.group(1).strip() for t in texts for m in re.finditer(r"^#+\s+(.+)$", t, re.MULTILINE)}


def _matches(glued: str, name: str) -> bool:
    pattern = "^" + re.escape(glued).replace(r"\{\}", "[a-z0-9-]+") + "$"
    return re.match(pattern, name) is not None


def _all_places(paper: pd.DataFrame) -> list[tuple[str, Place]]:
    out = [(f"Fig. {f.number}", p) for f in FIGURE_MAP for p in f.places]
    for r in paper.itertuples():
        out += [(f"{r.task}, {r.setting}: {r.metric}", p) for p in number_places(r.task, r.metric)]
    return out


def map_problems(notebooks: Path = NOTEBOOKS, pages: Path = PAGES,
                 paper: pd.DataFrame | None = None) -> list[str]:  # fmt: skip
    """What in the map does not resolve in the book's sources (empty when all does): a
    chapter that is neither ``notebooks/<chapter>.ipynb`` nor ``book/<chapter>.md``, a figure
    the chapter does not glue (a notebook) or name (a page) or does not place as
    ``fig-<name>``, a section that is not one of its headings, a status not in
    :data:`STATUSES`.  ``paper``: the paper's numbers (default
    :func:`vfilc.book.paper.paper_results`), whose places are checked too."""
    problems = [f"Fig. {f.number}: status {f.status!r} is not one of {sorted(STATUSES)}"
                for f in FIGURE_MAP if f.status not in STATUSES]  # fmt: skip
    # chapter -> (the names it glues, the names it places, its headings), None: no chapter
    seen: dict[str, tuple[list[str], set[str], set[str]] | None] = {}
    for what, p in _all_places(paper_results() if paper is None else paper):
        if p.chapter not in seen:
            nb, md = notebooks / f"{p.chapter}.ipynb", pages / f"{p.chapter}.md"
            if nb.is_file():
                seen[p.chapter] = (glued_figures(nb), placed_figures(nb), headings(nb))
            elif md.is_file():  # a page's figure is a file, named where it is placed
                names = page_figures(md)
                seen[p.chapter] = (sorted(names), names, headings(md))
            else:
                seen[p.chapter] = None
        src = seen[p.chapter]
        if src is None:
            problems.append(f"{what}: no chapter {p.chapter!r} in {notebooks} or {pages}")
            continue
        glued, placed, heads = src
        if p.figure is not None:
            if not any(_matches(g, p.figure) for g in glued):
                problems.append(f"{what}: {p.chapter} glues no figure {p.figure!r}")
            elif p.figure not in placed:
                problems.append(
                    f"{what}: {p.chapter} does not place {p.figure!r} as fig-{p.figure}"
                )
        if p.section is not None and p.section not in heads:
            problems.append(f"{what}: {p.chapter} has no section {p.section!r}")
    return problems


# --- the table -----------------------------------------------------------------------------

_COLUMNS = ["in the paper", "the paper's number", "ours [95 % interval]", "status",
            "in the book", "how, or why not"]  # fmt: skip


def _plain(p: Place) -> str:
    where = p.chapter + (f": {p.figure}" if p.figure else "")
    where += f": section '{p.section}'" if p.section else ""
    return where + (f" ({p.what})" if p.what else "")


def _link(p: Place, pages: Path = PAGES) -> str:
    # the summary is book/chapters/09_summary: a chapter lies beside it, a page one folder up
    page = (pages / f"{p.chapter}.md").is_file()
    where = f"{{doc}}`../{p.chapter}`" if page else f"{{doc}}`{p.chapter}`"
    where += f", {{numref}}`fig-{p.figure}`" if p.figure else ""
    where += f", section *{p.section}*" if p.section else ""
    return where + (f" ({p.what})" if p.what else "")


def _num(r: Mapping, key: str) -> float:
    v = r.get(key, math.nan)
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def _rows(cmp: pd.DataFrame) -> list[tuple[dict[str, str], tuple[Place, ...]]]:
    rows = []
    for f in FIGURE_MAP:
        row = dict.fromkeys(_COLUMNS, "")
        row.update({"in the paper": f"Fig. {f.number}: {PAPER_FIGURES[f.number]}",
                    "status": f.status, "how, or why not": f.note})  # fmt: skip
        rows.append((row, f.places))
    for r in cmp.to_dict("records"):
        ours, unit = _num(r, "ours"), str(r["unit"])
        where = f" ({r['where_in_paper']})" if isinstance(r.get("where_in_paper"), str) else ""
        how = str(r.get("basis", ""))
        pr, orr = _num(r, "paper_rate"), _num(r, "ours_rate")
        if math.isfinite(pr) and math.isfinite(orr):  # a count before N successes, as rates
            how += f"; as a share of the attempts: the paper's {pr:.0f} %, ours {orr:.0f} %"
        row = {
            "in the paper": f"{r['task']}, {r['setting']}: {r['metric']}{where}",
            "the paper's number": fmt_number(_num(r, "paper"), unit),
            "ours [95 % interval]": fmt_with_interval(
                ours, _num(r, "ci_low"), _num(r, "ci_high"), unit
            ),
            "status": "computed" if math.isfinite(ours) else "not reproduced",
            "how, or why not": how,
        }
        rows.append((row, number_places(r["task"], r["metric"])))
    return rows


def figure_map(cmp: pd.DataFrame) -> pd.DataFrame:
    """The map as plain text, one row per paper figure (:data:`FIGURE_MAP`, in the paper's
    order), then one per row of ``cmp`` (:func:`vfilc.book.paper.compare`'s table, or the
    summary's ``headline.csv``): the paper's number beside ours with its interval, status
    ``computed`` or, where ours is n/a, ``not reproduced`` with the reason (its basis)."""
    return pd.DataFrame(
        [{**row, "in the book": "; ".join(_plain(p) for p in places) or "none"}
         for row, places in _rows(cmp)],
        columns=_COLUMNS,
    )  # fmt: skip


def _cell(text: str) -> str:
    return " ".join(text.replace("|", "\\|").split())


def figure_map_markdown(cmp: pd.DataFrame, pages: Path = PAGES) -> str:
    """:func:`figure_map` as the summary chapter's Markdown table, each place a link (the
    chapter by ``{doc}``, the figure by ``{numref}``: its number in the book), and below it
    what each status means (:data:`STATUSES`)."""
    lines = ["| " + " | ".join(_COLUMNS) + " |", "|" + "---|" * len(_COLUMNS)]
    for row, places in _rows(cmp):
        cells = {**row, "in the book": "; ".join(_link(p, pages) for p in places) or "none"}
        lines.append("| " + " | ".join(_cell(cells[c]) for c in _COLUMNS) + " |")
    legend = "; ".join(f"*{s}*: {meaning}" for s, meaning in STATUSES.items())
    return "\n".join(lines) + f"\n\nStatus: {legend}.\n"
