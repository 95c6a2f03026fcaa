"""Checks of the built book's HTML pages: what a reader would see as broken.

:func:`rendering_problems` finds raw Markdown tables and unrendered math; :func:`page_problems`
finds a script loaded twice (MathJax by more than one), a path of the build machine, a
visible parameters cell, and NaN or a truncated pandas table in an output or the prose.
:func:`vfilc.book.reproduce.build_book` refuses to finish on any of them.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from html.parser import HTMLParser
from pathlib import Path

from vfilc.core.config import (
    DATA_DIR,
    ROOT,
)

__all__ = [
    "rendering_problems",
    "page_problems",
    "PARAMETER_TAGS",
]


#: the tags of a chapter's parameters cell and of the cell papermill injects after it
PARAMETER_TAGS = ("parameters", "injected-parameters")
BOOK = ROOT / "book"


# a table's rule row, "|---|", also as Sphinx's smart quotes leave it: "|—|"
_RAW_TABLE = re.compile(r"\|\s*:?(?:-{3,}|[\u2013\u2014][-\u2013\u2014]*)\s*:?\|")


_RAW_MATH = re.compile(r"\$[^$\s][^$]*\$")


class _PageText(HTMLParser):
    """The text a reader sees on a page: not code, scripts, styles or rendered math."""

    _SKIP = {"pre", "code", "script", "style", "textarea", "kbd", "samp"}

    def __init__(self) -> None:
        super().__init__()
        self.depth = 0
        self.math = 0
        self.parts: list[str] = []
        self._stack: list[tuple[str, bool]] = []

    def handle_starttag(self, tag, attrs):  # noqa: D102
        if tag in ("br", "img", "meta", "link", "input", "hr"):
            return
        classes = (dict(attrs).get("class") or "").split()
        is_math = "math" in classes
        self._stack.append((tag, is_math))
        self.depth += tag in self._SKIP
        self.math += is_math

    def handle_endtag(self, tag):  # noqa: D102
        while self._stack:
            name, is_math = self._stack.pop()
            self.depth -= name in self._SKIP
            self.math -= is_math
            if name == tag:
                break

    def handle_data(self, data):  # noqa: D102
        if self.depth == 0 and self.math == 0:
            self.parts.append(data)


def rendering_problems(html_dir: Path) -> list[str]:
    """Pages of a built book that show Markdown unrendered: a table's ``|---|`` row or
    ``$...$`` math left as text (outside code, which may hold both)."""
    problems = []
    for page in sorted(Path(html_dir).rglob("*.html")):
        if "_static" in page.parts or "_sources" in page.parts:
            continue
        parser = _PageText()
        parser.feed(page.read_text(encoding="utf-8", errors="replace"))
        for line in "".join(parser.parts).splitlines():
            for pattern, what in ((_RAW_TABLE, "a raw Markdown table"), (_RAW_MATH, "raw $math$")):
                m = pattern.search(line)
                if m:
                    rel = page.relative_to(html_dir)
                    problems.append(f"{rel}: {what}: {line.strip()[:120]!r}")
    return problems


class _PageScan(HTMLParser):
    """What :func:`page_problems` looks at in a page: its scripts, the text of its cell
    outputs (``<pre>`` included), of its code and of its prose (code, scripts and math left
    out), and the classes of its cells."""

    _VOID = {"br", "img", "meta", "link", "input", "hr", "source", "col", "area", "wbr"}
    _CODE = {"pre", "code", "kbd", "samp", "textarea"}

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.scripts: list[tuple[str, str]] = []  # (src without its query, inline body)
        self.cell_classes: list[list[str]] = []
        self.output: list[str] = []
        self.prose: list[str] = []
        self.code: list[str] = []
        self._stack: list[tuple[str, bool, bool, bool]] = []  # tag, output, code, hidden
        self._script: tuple[str, list[str]] | None = None

    def _inside(self, k: int) -> bool:
        return any(entry[k] for entry in self._stack)

    def handle_starttag(self, tag, attrs):  # noqa: D102
        a = dict(attrs)
        if tag == "script":
            src = (a.get("src") or "").split("?", 1)[0]
            self._script = (src, [])
            return
        if tag in self._VOID:
            return
        classes = (a.get("class") or "").split()
        if tag == "div" and "cell" in classes:
            self.cell_classes.append(classes)
        output = "cell_output" in classes or "output" in classes
        hidden = tag in ("style",) or "math" in classes
        self._stack.append((tag, output, tag in self._CODE, hidden))

    def handle_endtag(self, tag):  # noqa: D102
        if tag == "script":
            if self._script is not None:
                self.scripts.append((self._script[0], "".join(self._script[1]).strip()))
            self._script = None
            return
        while self._stack:
            if self._stack.pop()[0] == tag:
                break

    def handle_data(self, data):  # noqa: D102
        if self._script is not None:
            self._script[1].append(data)
            return
        if self._inside(3):
            return
        if self._inside(1):
            self.output.append(data)
        elif self._inside(2):
            self.code.append(data)
        else:
            self.prose.append(data)


_NAN = re.compile(r"(?<![\w-])nan(?![\w-])", re.IGNORECASE)


_TRUNCATED = re.compile(r"\d+\s+rows\s*×\s*\d+\s+columns")  # pandas past max_rows


_PARAMETERS_CELL = re.compile(r"(?m)#\s*Parameters\s*$")  # papermill: "# Parameters\\n..."


def page_problems(html_dir: Path, machine_paths: Sequence[str | Path] | None = None) -> list[str]:
    """Leftovers of the notebooks and of the build on the pages of a built book.

    * a script that a page loads twice (the same ``src``, or the same inline body), and
      MathJax loaded by more than one script;
    * a path of the build machine (``machine_paths``, by default the repository root and the
      data folder) anywhere in a page;
    * a parameters cell that the page shows (tagged ``parameters`` or papermill's
      ``injected-parameters``, or code reading ``# Parameters``);
    * ``NaN`` in a cell's output or in the prose, and a table that pandas truncated
      ("108 rows × 7 columns").
    """
    html_dir = Path(html_dir)
    if machine_paths is None:
        machine_paths = [ROOT, DATA_DIR.resolve()]
    paths = sorted({str(p).rstrip("/") for p in machine_paths if str(p).startswith("/")}, key=len)
    paths = [p for p in paths if p not in ("", "/")]
    problems: list[str] = []
    for page in sorted(html_dir.rglob("*.html")):
        if "_static" in page.parts or "_sources" in page.parts:
            continue
        rel = page.relative_to(html_dir)
        raw = page.read_text(encoding="utf-8", errors="replace")
        scan = _PageScan()
        scan.feed(raw)
        seen: dict[tuple[str, str], int] = {}
        for src, body in scan.scripts:
            key = (src, "") if src else ("", body)
            if key != ("", ""):
                seen[key] = seen.get(key, 0) + 1
        for (src, body), n in seen.items():
            if n > 1:
                what = f"script {src}" if src else f"inline script {body[:60]!r}"
                problems.append(f"{rel}: {what} is loaded {n} times")
        mathjax = [src for src, _ in scan.scripts if "mathjax" in src.lower()]
        if len(mathjax) > 1:
            first = ", ".join(mathjax[:3])
            problems.append(f"{rel}: MathJax is loaded by {len(mathjax)} scripts ({first}, ...)")
        for p in paths:
            if p in raw:
                i = raw.index(p)
                problems.append(f"{rel}: a path of the build machine: {raw[i : i + 80]!r}")
                break
        for classes in scan.cell_classes:
            tags = [c for c in classes if c.startswith("tag_")]
            if any(f"tag_{t}" in tags for t in PARAMETER_TAGS):
                problems.append(f"{rel}: a parameters cell is shown ({' '.join(tags)})")
        if _PARAMETERS_CELL.search(" ".join(scan.code)):
            problems.append(f"{rel}: papermill's '# Parameters' cell is shown")
        for where, parts in (("an output", scan.output), ("the text", scan.prose)):
            text = " ".join(parts)  # one text node from the next: another cell, another word
            for pattern, what in ((_NAN, "NaN"), (_TRUNCATED, "a truncated table")):
                m = pattern.search(text)
                if m:
                    context = " ".join(text[max(0, m.start() - 40) : m.end() + 40].split())
                    problems.append(f"{rel}: {what} in {where}: {context!r}")
    return problems
