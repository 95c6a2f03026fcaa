"""The built book in a real browser: pages that load cleanly and videos that play.

The static checks (:mod:`vfilc.book.pages`, :func:`vfilc.book.videos.built_video_problems`)
read the HTML and the MP4 files; this module asks what only a browser can answer.  It serves
the built book on ``127.0.0.1`` (the pages load their scripts by relative URLs, as they would
from any web server), opens each page in headless Chromium through ChromeDriver, and reports:

* every message the page wrote to the console at level ``WARNING`` or ``SEVERE``: a
  ``console.error`` of a script, an uncaught exception, a resource that failed to load;
* a script that the page holds more than once (the same URL in two ``<script>`` elements,
  also those that scripts insert, as MathJax does for its components): a MathJax loaded
  twice shows itself so, and the browser's cache would hide it from resource timing;
* math on the page that MathJax did not typeset;
* a ``<video>`` that does not play: muted and started by the script, its ``currentTime``
  must advance by at least ``min_play_s`` within ``wait_s`` without a media error; and a
  video drawn at less than ``min_scale`` of its native width, whose labels a reader could
  not read.

Chromium and ChromeDriver are Debian's ``chromium`` and ``chromium-driver`` (installed by
``.ci/system-deps``), driven by Selenium.  ``python -m vfilc.book.browser [HTML_DIR]``
checks the built book (``make check-book``, called by ``.ci/run``) and exits 1 on a problem.
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import http.server
import shutil
import sys
import tempfile
import threading
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from vfilc.core.config import ROOT, ConfigError

__all__ = [
    "CHROMIUM",
    "CHROMEDRIVER",
    "PageReport",
    "browser_available",
    "check_pages",
    "book_pages",
    "main",
]

#: Debian's paths of the browser and its driver (packages chromium and chromium-driver)
CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"
#: the console levels that count as a problem
BAD_LEVELS = ("WARNING", "SEVERE")
#: the window a reader of the book would have: a laptop's width
WINDOW = (1280, 900)

# Flags for a root user in a container with no network: no sandbox (root), no GPU, and none
# of Chromium's background connections, which this machine's closed network refuses.
_FLAGS = (
    "--headless=new",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--mute-audio",
)

# Run in the page: the scripts it fetched, its math, and what each video does when played.
_PROBE = """
const done = arguments[arguments.length - 1];
const [waitMs, minPlay] = [arguments[0], arguments[1]];
const scripts = Array.from(document.scripts).filter(s => s.src).map(s => s.src);
const mathNodes = document.querySelectorAll('.math').length;
const typeset = document.querySelectorAll('mjx-container').length;
const videos = Array.from(document.querySelectorAll('video'));
function play(v) {
  return new Promise(resolve => {
    v.muted = true;
    const t0 = v.currentTime;
    const report = note => resolve({
      src: v.currentSrc || (v.querySelector('source') || {}).src || '',
      advanced: v.currentTime - t0, error: v.error ? v.error.code : null,
      videoWidth: v.videoWidth, shownWidth: v.getBoundingClientRect().width, note: note});
    const started = Date.now();
    const poll = () => {
      if (v.error) return report('error');
      if (v.currentTime - t0 >= minPlay) return report('played');
      if (Date.now() - started > waitMs) return report('timeout');
      setTimeout(poll, 50);
    };
    v.scrollIntoView();
    const p = v.play();
    (p && p.catch ? p.catch(e => resolve({src: v.currentSrc, advanced: 0, error: null,
      videoWidth: v.videoWidth, shownWidth: v.getBoundingClientRect().width,
      note: 'play() refused: ' + e})) : null);
    poll();
  });
}
(async () => {
  if (window.MathJax && MathJax.startup && MathJax.startup.promise) {
    try { await MathJax.startup.promise; } catch (e) {}
  }
  const shown = [];
  for (const v of videos) shown.push(await play(v));
  done({scripts: scripts, mathNodes: mathNodes,
        typeset: document.querySelectorAll('mjx-container').length, videos: shown});
})();
"""


@dataclass
class PageReport:
    """What the browser saw on one page."""

    page: str
    console: list[tuple[str, str]] = field(default_factory=list)
    scripts: list[str] = field(default_factory=list)
    math_nodes: int = 0
    typeset: int = 0
    videos: list[dict[str, Any]] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)


def browser_available() -> str | None:
    """None where Chromium, ChromeDriver and Selenium are there; else what is missing."""
    missing = [p for p in (CHROMIUM, CHROMEDRIVER) if not Path(p).exists()]
    try:
        import selenium  # noqa: F401
    except ImportError:
        missing.append("the selenium package")
    if not missing:
        return None
    return (
        f"missing {', '.join(missing)} (Debian: apt-get install chromium chromium-driver; "
        "`bash .ci/system-deps` does it as root)"
    )


class _QuietHandler(http.server.SimpleHTTPRequestHandler):
    def log_message(self, format: str, *args: Any) -> None:  # noqa: A002, D102
        pass


@contextlib.contextmanager
def _serve(root: Path) -> Iterator[str]:
    handler = functools.partial(_QuietHandler, directory=str(root))
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}"
    finally:
        server.shutdown()
        server.server_close()


@contextlib.contextmanager
def _chromium() -> Iterator[Any]:
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    profile = tempfile.mkdtemp(prefix="vfilc-chromium-")
    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for flag in (*_FLAGS, f"--user-data-dir={profile}", f"--window-size={WINDOW[0]},{WINDOW[1]}"):
        opts.add_argument(flag)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(options=opts, service=Service(CHROMEDRIVER))
    try:
        yield driver
    finally:
        driver.quit()
        shutil.rmtree(profile, ignore_errors=True)


def book_pages(html_dir: Path | str) -> list[str]:
    """The pages of a built book, relative to ``html_dir`` (not search, index or sources)."""
    root = Path(html_dir)
    skip = {"search.html", "genindex.html"}
    return [
        p.relative_to(root).as_posix()
        for p in sorted(root.rglob("*.html"))
        if not ({"_static", "_sources", "_images"} & set(p.parts)) and p.name not in skip
    ]


def _check_number(name: str, value: object, low: float, high: float) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not low <= value <= high:
        raise ConfigError(f"{name} must be a number in [{low}, {high}], got {value!r}")
    return float(value)


def check_pages(
    html_dir: Path | str,
    pages: Sequence[str] | None = None,
    *,
    min_play_s: float = 0.5,
    wait_s: float = 8.0,
    min_scale: float = 0.0,
    settle_s: float = 0.5,
) -> list[PageReport]:
    """Open each of ``pages`` (default: :func:`book_pages`) of the site at ``html_dir`` in
    headless Chromium and report what it saw; each report's ``problems`` lists what is wrong.

    ``min_scale`` (0 to 1) is the least share of its native width a video may be drawn at.
    Everything is checked before the browser starts.
    """
    root = Path(html_dir)
    if not root.is_dir():
        raise ConfigError(f"html_dir {str(root)!r} is not a folder (build the book first)")
    names = book_pages(root) if pages is None else list(pages)
    if not names:
        raise ConfigError(f"no pages to check under {str(root)!r}")
    for name in names:
        if not isinstance(name, str) or not (root / name).is_file():
            raise ConfigError(f"page {name!r} is not a file under {str(root)!r}")
    min_play_s = _check_number("min_play_s", min_play_s, 0.0, 60.0)
    wait_s = _check_number("wait_s", wait_s, 0.1, 120.0)
    min_scale = _check_number("min_scale", min_scale, 0.0, 1.0)
    settle_s = _check_number("settle_s", settle_s, 0.0, 10.0)
    missing = browser_available()
    if missing:
        raise ConfigError(f"the browser check needs headless Chromium: {missing}")

    reports: list[PageReport] = []
    with _serve(root) as base, _chromium() as driver:
        driver.set_script_timeout(wait_s * 10 + 30)
        for name in names:
            driver.get(f"{base}/{name}")
            time.sleep(settle_s)
            seen = driver.execute_async_script(_PROBE, int(wait_s * 1000), min_play_s)
            rep = PageReport(
                page=name,
                console=[(e["level"], e["message"]) for e in driver.get_log("browser")],
                scripts=list(seen["scripts"]),
                math_nodes=int(seen["mathNodes"]),
                typeset=int(seen["typeset"]),
                videos=list(seen["videos"]),
            )
            rep.problems = _problems(rep, min_play_s, min_scale)
            reports.append(rep)
    return reports


def _problems(rep: PageReport, min_play_s: float, min_scale: float) -> list[str]:
    out = [f"{rep.page}: console {lvl}: {msg}" for lvl, msg in rep.console if lvl in BAD_LEVELS]
    counts: dict[str, int] = {}
    for src in rep.scripts:
        counts[src] = counts.get(src, 0) + 1
    out += [f"{rep.page}: script {s} loaded {n} times" for s, n in counts.items() if n > 1]
    if rep.math_nodes and not rep.typeset:
        out.append(f"{rep.page}: {rep.math_nodes} math elements, none typeset by MathJax")
    for v in rep.videos:
        src = str(v.get("src") or "?").rsplit("/", 1)[-1]
        if v.get("error") is not None:
            out.append(f"{rep.page}: video {src} failed to play (media error {v['error']})")
        elif float(v.get("advanced") or 0.0) < min_play_s:
            out.append(
                f"{rep.page}: video {src} advanced {float(v.get('advanced') or 0):.2f} s, "
                f"less than {min_play_s:g} s ({v.get('note')})"
            )
        native, shown = float(v.get("videoWidth") or 0), float(v.get("shownWidth") or 0)
        if native > 0 and shown / native < min_scale:
            out.append(
                f"{rep.page}: video {src} is drawn at {shown / native:.0%} of its width "
                f"({shown:.0f} of {native:.0f} px), less than {min_scale:.0%}"
            )
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m vfilc.book.browser [HTML_DIR] [--page P ...]``: exit 1 on a problem."""
    ap = argparse.ArgumentParser(prog="python -m vfilc.book.browser", description=__doc__)
    ap.add_argument("html_dir", nargs="?", default=str(ROOT / "book" / "_build" / "html"))
    ap.add_argument("--page", action="append", help="a page to check (default: every page)")
    ap.add_argument("--min-scale", type=float, default=0.0,
                    help="least share of its native width a video may be drawn at")  # fmt: skip
    args = ap.parse_args(argv)
    try:
        tic = time.perf_counter()
        reports = check_pages(args.html_dir, args.page, min_scale=args.min_scale)
    except ConfigError as exc:
        print(f"browser check: {exc}", file=sys.stderr)
        return 2
    problems = [p for r in reports for p in r.problems]
    n_videos = sum(len(r.videos) for r in reports)
    for r in reports:
        scales = ", ".join(
            f"{float(v['shownWidth']) / float(v['videoWidth']):.0%}"
            for v in r.videos
            if float(v.get("videoWidth") or 0) > 0
        )
        extra = f"; videos drawn at {scales} of their width" if scales else ""
        print(f"  {r.page}: {len(r.scripts)} scripts, {r.typeset} formulas{extra}")
    for p in problems:
        print(f"browser check: {p}", file=sys.stderr)
    print(
        f"browser check: {len(reports)} pages, {n_videos} videos played, "
        f"{len(problems)} problems ({time.perf_counter() - tic:.0f} s)"
    )
    return 1 if problems else 0


if __name__ == "__main__":
    raise SystemExit(main())
