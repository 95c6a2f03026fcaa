"""A small Sphinx extension that keeps the book's pages clean (``book/_config.yml`` loads it).

* **MathJax once.**  Jupyter Book adds every ``.js`` under ``html_static_path`` to every page,
  so the MathJax that :func:`vfilc.book.reproduce._vendor_mathjax` copies into ``_static``
  was loaded twice (once by ``mathjax_path``, once as a plain script), with each of its TeX
  extensions and fonts as scripts of their own.  :func:`drop_vendored_mathjax` takes the
  vendored files out of ``html_js_files``: ``mathjax_path`` loads the combined component,
  which loads what else it needs itself.
* **Every script once.**  Sphinx 7.4 adds an inline script registered after its builder
  started (sphinx-thebe's ``THEBE_JS_URL``, sphinx-togglebutton's ``togglebuttonSelector``)
  to a page twice, once as filename ``None`` and once as ``''``; a ``const`` declared twice is
  a console error.  :func:`unique_scripts` keeps the first of each.
* **A default colour mode.**  :func:`light_mode_by_default` sets the theme's
  ``default_mode`` (an ``html_context`` value), without which its script logs a console
  error on a reader's first visit.
* **Alt text.**  A glued figure's image gets no alt text, so Sphinx writes its file name.
  :func:`figure_alt_text` gives every figure image without one the first sentence of its
  caption, which says what the figure shows.
"""

from __future__ import annotations

import re
from typing import Any

__all__ = [
    "drop_vendored_mathjax",
    "light_mode_by_default",
    "unique_scripts",
    "caption_alt",
    "figure_alt_text",
    "setup",
]

#: where ``_vendor_mathjax`` puts MathJax, relative to ``_static``
MATHJAX_DIR = "mathjax/"


def _js_name(entry: object) -> str:
    name = entry[0] if isinstance(entry, (tuple, list)) else entry
    return str(name or "")


def drop_vendored_mathjax(app: Any, config: Any) -> None:
    """Take the vendored MathJax files out of ``html_js_files`` (``mathjax_path`` loads it)."""
    config.html_js_files = [
        e for e in config.html_js_files if not _js_name(e).startswith(MATHJAX_DIR)
    ]


def light_mode_by_default(app: Any, config: Any) -> None:
    """Give the theme a default colour mode: light, the figures' own background.

    Without one, pydata-sphinx-theme's page script starts from an empty mode on a reader's
    first visit and logs "Got invalid theme mode" as a console error.  A reader's own choice
    (the theme's switch, kept in the browser) still wins over the default.
    """
    context = dict(config.html_context or {})
    context.setdefault("default_mode", "light")  # the theme reads it from html_context
    config.html_context = context


def _script_key(js: object) -> tuple:
    filename = getattr(js, "filename", js)
    attributes = getattr(js, "attributes", {})
    return (str(filename or ""), tuple(sorted((k, str(v)) for k, v in attributes.items())))


def unique_scripts(app: Any, pagename: str, templatename: str, context: dict, doctree) -> None:
    """Keep each of a page's scripts once (same file or same inline body, same attributes)."""
    files = context.get("script_files")
    if not isinstance(files, list):
        return
    seen: set[tuple] = set()
    kept = []
    for js in files:
        key = _script_key(js)
        if key not in seen:
            seen.add(key)
            kept.append(js)
    context["script_files"] = kept


_SENTENCE_END = re.compile(r"[.;](?=\s|$)")
#: words whose full stop ends no sentence ("cf. the paper's Fig. 10")
_ABBREVIATIONS = {"cf", "fig", "figs", "eq", "eqs", "e.g", "i.e", "vs", "approx", "resp", "no"}


def caption_alt(caption: str, limit: int = 200) -> str:
    """The first sentence of ``caption`` (to its first ``.`` or ``;`` before a space, not
    inside parentheses or after an abbreviation such as "cf." or "Fig."), on one line and
    at most ``limit`` characters long."""
    text = " ".join(caption.split())
    first = text
    for m in _SENTENCE_END.finditer(text):
        before = text[: m.start()]
        if before.count("(") > before.count(")"):  # "(grey; stall torque ...)" goes on
            continue
        words = before.split()
        word = words[-1].lower().lstrip("([") if words else ""
        if word not in _ABBREVIATIONS:
            first = text[: m.start()]
            break
    first = first.rstrip(".;: ")
    if len(first) > limit:
        first = first[: limit - 1].rsplit(" ", 1)[0] + "\u2026"
    return first


def figure_alt_text(app: Any, doctree, docname: str) -> None:
    """Give each figure's image without alt text the first sentence of the figure's caption."""
    from docutils import nodes

    for fig in doctree.findall(nodes.figure):
        captions = [c for c in fig.children if isinstance(c, nodes.caption)]
        if not captions:
            continue
        alt = caption_alt(captions[0].astext())
        if not alt:
            continue
        for image in fig.findall(nodes.image):
            if not image.get("alt"):
                image["alt"] = alt


def setup(app: Any) -> dict[str, Any]:
    app.connect("config-inited", drop_vendored_mathjax, priority=900)
    app.connect("config-inited", light_mode_by_default, priority=900)
    app.connect("html-page-context", unique_scripts, priority=900)
    app.connect("doctree-resolved", figure_alt_text)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
