"""Videos in the book: publishing a clip beside its page, and checking the pages' videos.

:func:`show_video` publishes the MP4 and its poster into ``book/_static/videos/`` (copied to
``_build/html/_static/videos/`` by Sphinx's ``html_static_path``) and shows a ``<video>``
element whose paths are relative to the chapter's page.  :func:`chapter_video_problems` and
:func:`built_video_problems` find the ``<video>`` elements of executed chapters and of the
built HTML and check that each file exists and is an H.264 MP4 of non-zero duration
(:func:`vfilc.media.mp4.mp4_info`); :func:`vfilc.book.reproduce.build_book` refuses to build
or to finish on any problem.
"""

from __future__ import annotations

import dataclasses
import html
import os
import shutil
from collections.abc import Iterable
from html.parser import HTMLParser
from pathlib import Path

from vfilc.core.config import (
    ROOT,
    ConfigError,
)
from vfilc.media.mp4 import video_file_problem
from vfilc.media.render import Video, check_mp4_path

__all__ = [
    "VIDEO_DIR",
    "video_html",
    "show_video",
    "VideoRef",
    "find_video_refs",
    "chapter_video_problems",
    "built_video_problems",
]


#: where the book's pages find their videos (published by :func:`show_video`)
VIDEO_DIR: Path = ROOT / "book" / "_static" / "videos"


_CHAPTER_DIR = ROOT / "book" / "chapters"


def _check_name(path: Path) -> str:
    name = path.name
    ok = name[:1].isalnum() and all(c.isalnum() or c in "._-" for c in name)
    if not ok:
        raise ConfigError(
            f"video file name {name!r} must be letters, digits, '.', '_' or '-' (it becomes a URL)"
        )
    return name


def video_html(
    name: str, poster: str, *, caption: str = "", width: int | None = None, base: str = ""
) -> str:
    """The ``<video>`` element of a published file ``name`` and its ``poster`` under
    ``base`` (the path from the page to the videos folder).

    The figure has no side padding (the theme gives a figure 8 px each side), so a video
    wider than the page's content column fills all of it: 676 px at a 1280 px window, where
    the padding left 660."""
    src = html.escape(f"{base}/{name}" if base else name, quote=True)
    pos = html.escape(f"{base}/{poster}" if base else poster, quote=True)
    style = f' width="{int(width)}"' if width else ' style="max-width: 100%; height: auto"'
    parts = [
        '<figure class="vfilc-video" style="padding-left: 0; padding-right: 0">',
        f'<video controls preload="metadata" playsinline poster="{pos}"{style}>',
        f'<source src="{src}" type="video/mp4">',
        f'Your browser does not play this video: <a href="{src}">download it</a>.',
        "</video>",
    ]
    if caption:
        parts.append(f"<figcaption>{html.escape(caption)}</figcaption>")
    parts.append("</figure>")
    return "".join(parts)


def show_video(
    video: Video | Path | str,
    *,
    caption: str = "",
    width: int | None = None,
    video_dir: Path = VIDEO_DIR,
    page_dir: Path = _CHAPTER_DIR,
) -> str:
    """Publish ``video`` (an MP4 with its ``.png`` poster beside it) into ``video_dir`` and
    display its ``<video>`` element; return the HTML.

    The element's paths are relative from ``page_dir`` (where the executed chapters are;
    their pages are built at the same depth under ``_build/html``) to ``video_dir``, so
    they resolve in the built book and in the executed notebook alike.
    """
    src = Path(video.path if isinstance(video, Video) else video)
    check_mp4_path(src)
    poster = src.with_suffix(".png")
    problem = video_file_problem(src)
    if problem:
        raise ConfigError(f"video {src} {problem}")
    if not poster.is_file():
        raise ConfigError(f"video {src} has no poster {poster.name} beside it")
    name = _check_name(src)
    video_dir = Path(video_dir)
    video_dir.mkdir(parents=True, exist_ok=True)
    for f in (src, poster):
        dst = video_dir / f.name
        if f.resolve() != dst.resolve():
            shutil.copyfile(f, dst)
    base = Path(os.path.relpath(video_dir, page_dir)).as_posix()
    text = video_html(name, poster.name, caption=caption, width=width, base=base)
    try:
        from IPython.display import HTML, display
    except ImportError:  # pragma: no cover - IPython is in requirements
        return text
    display(HTML(text))
    return text


@dataclasses.dataclass(frozen=True)
class VideoRef:
    """One ``<video>`` element: its sources and its poster, as written in the page."""

    sources: tuple[str, ...]
    poster: str


class _VideoParser(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.refs: list[VideoRef] = []
        self._open: tuple[list[str], str] | None = None

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = {k: v or "" for k, v in attrs}
        if tag == "video":
            self._open = ([a["src"]] if a.get("src") else [], a.get("poster", ""))
        elif tag == "source" and self._open is not None and a.get("src"):
            self._open[0].append(a["src"])

    def handle_endtag(self, tag: str) -> None:
        if tag == "video" and self._open is not None:
            self.refs.append(VideoRef(tuple(self._open[0]), self._open[1]))
            self._open = None


def find_video_refs(text: str) -> list[VideoRef]:
    """Every ``<video>`` element of an HTML text, with its ``<source>`` s and poster."""
    p = _VideoParser()
    p.feed(text)
    p.close()
    return p.refs


def _ref_problems(refs: Iterable[VideoRef], folder: Path, where: str) -> list[str]:
    problems = []
    for ref in refs:
        if not ref.sources:
            problems.append(f"{where}: a <video> without a source")
        if not ref.poster:
            problems.append(f"{where}: a <video> without a poster")
        for src in ref.sources:
            if "://" in src or src.startswith("/"):
                problems.append(f"{where}: video {src} is not a relative path inside the book")
                continue
            why = video_file_problem(folder / src)
            if why:
                problems.append(f"{where}: video {src} ({(folder / src).resolve()}) {why}")
        if ref.poster and not (folder / ref.poster).is_file():
            problems.append(
                f"{where}: poster {ref.poster} ({(folder / ref.poster).resolve()}) is missing"
            )
    return problems


def _notebook_html(path: Path) -> str:
    import nbformat

    nb = nbformat.read(path, as_version=4)  # sources and outputs joined into strings
    texts = []
    for cell in nb.cells:
        texts.append(cell.source)
        for out in cell.get("outputs", []):
            data = out.get("data", {}).get("text/html")
            if data is not None:
                texts.append(data)
    return "\n".join(texts)


def chapter_video_problems(chapters: Iterable[Path | str]) -> list[str]:
    """For executed chapters (``.ipynb`` or ``.md``): each ``<video>`` whose file or poster
    is missing or is not a valid H.264 MP4, as one message per problem."""
    problems = []
    for ch in map(Path, chapters):
        text = _notebook_html(ch) if ch.suffix == ".ipynb" else ch.read_text()
        problems += _ref_problems(find_video_refs(text), ch.parent, str(ch))
    return problems


def built_video_problems(html_dir: Path | str) -> tuple[int, list[str]]:
    """(number of ``<video>`` elements, problems) over every page of a built book."""
    root = Path(html_dir)
    n, problems = 0, []
    for page in sorted(root.rglob("*.html")):
        refs = find_video_refs(page.read_text(errors="replace"))
        n += len(refs)
        problems += _ref_problems(refs, page.parent, str(page.relative_to(root)))
    return n, problems
