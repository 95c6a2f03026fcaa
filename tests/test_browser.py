"""The browser check of the built book (vfilc.book.browser) on small sites made here.

Each site holds pages whose faults are known: a console error, a script loaded twice, a
video that cannot play, one drawn at half its width, and a clean page with a playing video.
The check must find each fault and nothing on the clean page.  Headless Chromium comes from
Debian (`make system-deps`); where it is missing the tests are skipped, except under
`.ci/run`, which sets VFILC_BROWSER_REQUIRED and so fails them instead.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from vfilc.book.browser import book_pages, browser_available, check_pages
from vfilc.core.config import ConfigError

_missing = browser_available()
if _missing and os.environ.get("VFILC_BROWSER_REQUIRED"):
    raise RuntimeError(f"VFILC_BROWSER_REQUIRED is set but {_missing}")
needs_browser = pytest.mark.skipif(bool(_missing), reason=str(_missing))


def _mp4(path: Path, seconds: float = 3.0, size=(64, 48), fps: int = 25) -> None:
    import imageio_ffmpeg

    w, h = size
    writer = imageio_ffmpeg.write_frames(
        str(path), (w, h), fps=fps, codec="libx264", pix_fmt_in="rgb24",
        pix_fmt_out="yuv420p", macro_block_size=2, ffmpeg_log_level="error",
        output_params=["-movflags", "+faststart"],
    )  # fmt: skip
    writer.send(None)
    for k in range(int(seconds * fps)):
        frame = np.zeros((h, w, 3), dtype=np.uint8)
        frame[:, : (k % w) + 1] = (200, 40, 40)  # a bar that grows: every frame differs
        writer.send(frame)
    writer.close()


def _page(body: str, head: str = "") -> str:
    return (
        f"<!doctype html><html><head><meta charset='utf-8'>{head}</head><body>{body}</body></html>"
    )


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("site")
    _mp4(root / "clip.mp4")
    (root / "a.js").write_text("window.loaded = (window.loaded || 0) + 1;\n")
    icon = "<link rel='icon' href='data:,'>"  # no favicon request
    video = "<video controls preload='metadata' src='clip.mp4'></video>"
    (root / "clean.html").write_text(
        _page(f"<p>fine</p>{video}", icon + "<script src='a.js'></script>")
    )
    (root / "console.html").write_text(
        _page("<script>console.error('boom: a script broke')</script>", icon)
    )
    twice = (
        "<script src='a.js'></script><script src='a.js?v=2'></script><script src='a.js'></script>"
    )
    (root / "twice.html").write_text(_page("<p>x</p>", icon + twice))
    (root / "novideo.html").write_text(_page("<video src='missing.mp4'></video>", icon))
    small = "<video src='clip.mp4' style='width:32px'></video>"
    (root / "small.html").write_text(_page(small, icon))
    (root / "noicon.html").write_text(
        _page("<p>no icon link: the browser asks for /favicon.ico</p>")
    )
    return root


@needs_browser
def test_a_clean_page_with_a_playing_video_has_no_problem(site):
    (rep,) = check_pages(site, ["clean.html"], min_scale=0.9)
    assert rep.problems == []
    assert len(rep.videos) == 1 and rep.videos[0]["advanced"] >= 0.5
    assert rep.videos[0]["videoWidth"] == 64 and rep.videos[0]["shownWidth"] == 64
    assert any(s.endswith("/a.js") for s in rep.scripts)


@needs_browser
def test_each_known_fault_is_found_on_its_page(site):
    pages = ["console.html", "twice.html", "novideo.html", "small.html", "noicon.html"]
    reps = {r.page: r for r in check_pages(site, pages, min_scale=0.9, wait_s=3.0)}
    assert any("boom: a script broke" in p for p in reps["console.html"].problems)
    (twice,) = reps["twice.html"].problems  # the same URL twice; another query is another URL
    assert "a.js loaded 2 times" in twice
    assert any("missing.mp4" in p or "failed to play" in p for p in reps["novideo.html"].problems)
    (small,) = reps["small.html"].problems
    assert "drawn at 50% of its width" in small
    assert any("favicon.ico" in p for p in reps["noicon.html"].problems)


def test_bad_arguments_are_refused_before_the_browser_starts(tmp_path):
    (tmp_path / "p.html").write_text(_page("x"))
    with pytest.raises(ConfigError, match="is not a folder"):
        check_pages(tmp_path / "nowhere")
    with pytest.raises(ConfigError, match="not a file"):
        check_pages(tmp_path, ["q.html"])
    with pytest.raises(ConfigError, match="min_scale"):
        check_pages(tmp_path, ["p.html"], min_scale=1.5)
    with pytest.raises(ConfigError, match="wait_s"):
        check_pages(tmp_path, ["p.html"], wait_s="long")
    with pytest.raises(ConfigError, match="no pages"):
        check_pages(tmp_path, [])


def test_the_pages_of_a_book_leave_out_search_index_and_static_files(tmp_path):
    for rel in ("intro.html", "chapters/01.html", "search.html", "genindex.html",
                "_static/x.html", "_sources/y.html"):  # fmt: skip
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(_page("x"))
    assert book_pages(tmp_path) == ["chapters/01.html", "intro.html"]
