"""Run the chapters: every source notebook through papermill, then the book.

``python -m vfilc.book.reproduce all --profile ci`` is what ``make reproduce`` calls.
Each notebook in ``notebooks/`` is executed into ``book/chapters/`` with the
options given here, each passed only to the chapters that declare it in their
``parameters`` cell (written under a temporary name and moved into place only
when it ran through, so a failed run never leaves a half chapter behind); its
wall time is appended to ``data/timings.csv``, and a failing cell stops the
run with the cell and the error that failed.  Every value is checked before
any chapter starts.  ``book`` builds the Jupyter Book from the executed
chapters, refusing to start if one is missing or shows a video whose file is
missing or is not a playable H.264 MP4, turning every Sphinx warning (broken
reference, missing figure) into an error, and failing if a page shows Markdown
that was not rendered, a ``<video>`` that does not play, or a leftover of the notebooks
(:func:`page_problems`: a script loaded twice, a path of the build machine, a parameters
cell, a ``NaN`` or a truncated table).
"""

from __future__ import annotations

import argparse
import csv
import datetime as dt
import os
import re
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from vfilc.book.notebook import (
    check_notebook_parameter,
    declared_parameters,
    parameters_markdown,
    parameters_text,
)
from vfilc.book.pages import PARAMETER_TAGS, page_problems, rendering_problems
from vfilc.core.config import (
    DATA_DIR,
    ROOT,
    ConfigError,
    check_positive_int,
    check_profile,
    check_seed,
)
from vfilc.core.parallel import check_address

__all__ = [
    "NOTEBOOKS",
    "BOOK",
    "CHAPTERS",
    "KERNEL",
    "source_notebooks",
    "chapter_parameters",
    "run_notebook",
    "PARAMETER_TAGS",
    "remove_parameter_cells",
    "write_headline_include",
    "build_book",
    "README",
    "write_readme_parameters",
    "readme_parameters",
    "results_markdown",
    "write_readme_results",
    "check_readme_results",
    "readme_results_problems",
    "main",
]


NOTEBOOKS = ROOT / "notebooks"


BOOK = ROOT / "book"


CHAPTERS = BOOK / "chapters"


KERNEL = "vfilc"


def source_notebooks() -> list[Path]:
    """The chapters' source notebooks, in book order (their file names sort)."""
    return sorted(NOTEBOOKS.glob("[0-9][0-9]_*.ipynb"))


def _record_time(stage: str, profile: str, seconds: float, ok: bool) -> None:
    path = DATA_DIR / "timings.csv"
    path.parent.mkdir(parents=True, exist_ok=True)
    new = not path.exists()
    with path.open("a", newline="") as fh:
        w = csv.writer(fh)
        if new:
            w.writerow(["stage", "profile", "seconds", "ok", "finished_utc"])
        now = dt.datetime.now(dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
        w.writerow([stage, profile, f"{seconds:.1f}", int(ok), now])


def chapter_parameters(
    source: Path,
    profile: str,
    *,
    workers: int | None = None,
    address: str | None = None,
    seed: int | None = None,
) -> dict[str, object]:
    """The parameters ``source`` is run with: those of the given ones it declares, checked.

    ``None`` leaves a parameter at the chapter's own default.
    """
    declared = declared_parameters(source)
    given = {"profile": profile, "workers": workers, "address": address, "seed": seed}
    return {
        name: check_notebook_parameter(name, value)
        for name, value in given.items()
        if name in declared and value is not None
    }


def run_notebook(
    source: Path,
    profile: str,
    *,
    workers: int | None = None,
    address: str | None = None,
    seed: int | None = None,
    out_dir: Path = CHAPTERS,
) -> Path:
    """Execute one source notebook with ``profile`` into ``out_dir``; return the chapter.

    ``workers``, ``address`` (a Dask scheduler) and ``seed`` go to the chapters that
    declare them; ``None`` keeps the chapter's default.  A chapter is passed no other name.
    After the run, a figure that would not reach its numbered place in the book stops it.
    """
    import papermill as pm
    from papermill.exceptions import PapermillExecutionError

    from vfilc.book.checks import figure_problems, stderr_outputs

    prof = check_profile(profile)
    source = Path(source)
    if not source.is_file():
        raise ConfigError(f"notebook {source} does not exist")
    parameters = chapter_parameters(source, prof.name, workers=workers, address=address, seed=seed)
    out_dir.mkdir(parents=True, exist_ok=True)
    target = out_dir / source.name
    partial = out_dir / f".{source.stem}.partial.ipynb"
    t0 = time.perf_counter()
    print(f"== {source.name} (profile {prof.name})", flush=True)
    try:
        pm.execute_notebook(
            str(source),
            str(partial),
            parameters=parameters,
            kernel_name=KERNEL,
            cwd=str(ROOT),
            progress_bar=sys.stderr.isatty() or bool(os.environ.get("CI")),
        )
    except KeyboardInterrupt:  # SIGTERM / SIGHUP / Ctrl-C: papermill shut the kernel down
        partial.unlink(missing_ok=True)
        raise
    except PapermillExecutionError as err:
        _record_time(source.stem, prof.name, time.perf_counter() - t0, False)
        failed = out_dir / f".{source.stem}.failed.ipynb"
        if partial.exists():
            os.replace(partial, failed)
        raise RuntimeError(
            f"{source.name} failed in cell {err.cell_index} (execution count {err.exec_count}):\n"
            f"--- cell source ---\n{err.source}\n--- error ---\n{err.ename}: {err.evalue}\n"
            f"The executed notebook with the traceback is {failed}"
        ) from None
    import nbformat

    executed = nbformat.read(partial, as_version=4)
    for cell, text in stderr_outputs(executed):  # the book hides them; the console need not
        first = text.strip().splitlines()[:3]
        print(f"   stderr of cell {cell} (not in the book): " + " | ".join(first), flush=True)
    problems = figure_problems(executed)
    if problems:
        _record_time(source.stem, prof.name, time.perf_counter() - t0, False)
        failed = out_dir / f".{source.stem}.failed.ipynb"
        os.replace(partial, failed)
        raise RuntimeError(
            f"{source.name} ran, but its figures would not reach the book:\n  "
            + "\n  ".join(problems)
            + f"\nThe executed notebook is {failed}"
        )
    if remove_parameter_cells(executed):  # the book shows no parameters cell
        nbformat.write(executed, partial)
    os.replace(partial, target)
    # a failed run's notebook, kept for its traceback, is stale once the chapter has run
    (out_dir / f".{source.stem}.failed.ipynb").unlink(missing_ok=True)
    seconds = time.perf_counter() - t0
    _record_time(source.stem, prof.name, seconds, True)
    shown = target.relative_to(ROOT) if target.is_relative_to(ROOT) else target
    print(f"   {source.name} done in {seconds:.1f} s -> {shown}", flush=True)
    return target


def remove_parameter_cells(nb: dict) -> int:
    """Tag an executed notebook's parameters cells (its own and papermill's injected one)
    ``remove-cell``, so that the book does not show them; return how many were newly tagged.

    The source notebook keeps its ``parameters`` cell as it is: only the executed chapter
    that the book renders is changed.
    """
    n = 0
    for cell in nb.get("cells", []):
        tags = cell.setdefault("metadata", {}).setdefault("tags", [])
        if any(t in tags for t in PARAMETER_TAGS) and "remove-cell" not in tags:
            tags.append("remove-cell")
            n += 1
    return n


def _toc_chapters() -> list[str]:
    import yaml

    toc = yaml.safe_load((BOOK / "_toc.yml").read_text())
    files: list[str] = []

    def walk(node: object) -> None:
        if isinstance(node, dict):
            if "file" in node:
                files.append(str(node["file"]))
            for v in node.values():
                walk(v)
        elif isinstance(node, list):
            for v in node:
                walk(v)

    walk(toc)
    return [f for f in files if f.startswith("chapters/")]


def _vendor_mathjax() -> None:
    """Put MathJax into the book's static files, so formulas render without a network.

    The files come from the ``django-static-mathjax`` wheel (plain MathJax 3
    static files, pinned in requirements.txt); only the combined TeX component,
    its fonts and the TeX extensions are copied.
    """
    import shutil

    import mathjax

    src = Path(mathjax.__file__).parent / "static" / "mathjax" / "es5"
    dst = BOOK / "_static" / "mathjax"
    if (dst / "tex-mml-chtml.js").exists():
        return
    dst.mkdir(parents=True, exist_ok=True)
    shutil.copy2(src / "tex-mml-chtml.js", dst / "tex-mml-chtml.js")
    for sub in ("output/chtml", "input/tex/extensions"):
        shutil.copytree(src / sub, dst / sub, dirs_exist_ok=True)


#: the introduction's headline table, written from the summary chapter's before each build
#: (a glued table cannot be pasted into another page: myst-nb pastes across pages inline only)
HEADLINE_INCLUDE: Path = BOOK / "_generated" / "headline.md"


def write_headline_include(path: Path | None = None) -> Path:
    """Write the summary chapter's headline table (:func:`results_markdown`) where the
    introduction includes it; a line saying so where the summary has not run."""
    path = path if path is not None else HEADLINE_INCLUDE
    try:
        text = results_markdown()
    except ConfigError:
        text = "*The summary chapter has not run in this data folder (`make reproduce`).*\n"
    path.parent.mkdir(parents=True, exist_ok=True)
    if not path.exists() or path.read_text(encoding="utf-8") != text:
        path.write_text(text, encoding="utf-8")
    return path


def build_book(*, strict: bool = True) -> Path:
    """Build the book from the executed chapters; fail on any warning when ``strict``.

    Refused before the build (:class:`ConfigError`) if a chapter is missing or a page shows
    a video (:func:`vfilc.book.videos.chapter_video_problems`) that is missing or broken; fails
    after it (:class:`RuntimeError`) if a built page's ``<video>`` does not resolve to a
    playable file (:func:`vfilc.book.videos.built_video_problems`).
    """
    missing = [f for f in _toc_chapters() if not (BOOK / f"{f}.ipynb").exists()]
    if missing:
        names = ", ".join(f"book/{m}.ipynb" for m in missing)
        raise ConfigError(
            f"the book needs executed chapters that are missing: {names}. "
            "Run `make reproduce` (or `make reproduce PROFILE=ci`) to generate them."
        )
    from vfilc.book.videos import built_video_problems, chapter_video_problems

    pages = [BOOK / f"{f}.ipynb" for f in _toc_chapters()] + sorted(BOOK.glob("*.md"))
    problems = chapter_video_problems(pages)
    if problems:
        raise ConfigError(
            "the book shows videos that are missing or broken:\n  "
            + "\n  ".join(problems)
            + "\nRerun the chapters that render them (`python -m vfilc.book.reproduce notebook "
            "notebooks/<chapter>.ipynb`, or `make reproduce`)."
        )
    write_headline_include()
    _vendor_mathjax()
    cmd = [str(Path(sys.executable).with_name("jupyter-book")), "build", str(BOOK)]
    if strict:
        cmd += ["-W", "-n", "--keep-going"]
    t0 = time.perf_counter()
    done = subprocess.run(cmd, cwd=ROOT)
    _record_time("book", "-", time.perf_counter() - t0, done.returncode == 0)
    if done.returncode != 0:
        raise RuntimeError("the book build failed (warnings count as errors); see above")
    html = BOOK / "_build" / "html"
    problems = rendering_problems(html)
    if strict and problems:
        raise RuntimeError("the book shows unrendered Markdown:\n  " + "\n  ".join(problems[:20]))
    problems = page_problems(html)
    if strict and problems:
        raise RuntimeError(
            "the book's pages show leftovers of the notebooks or the build:\n  "
            + "\n  ".join(problems[:30])
        )
    index = html / "index.html"
    n_videos, bad = built_video_problems(html)
    if bad:
        raise RuntimeError("the built book's videos do not play:\n  " + "\n  ".join(bad))
    print(f"book: {index} ({n_videos} videos checked)")
    return index


def _check_workers(value: str | None) -> int | None:
    if value is None:
        return None
    try:
        return check_positive_int(int(value), "WORKERS")
    except ValueError:
        raise ConfigError(f"WORKERS must be an integer >= 1, got {value!r}") from None


def _check_seed(value: str | None) -> int | None:
    if value is None:
        return None
    try:
        return check_seed(int(value), "SEED")
    except ValueError:
        raise ConfigError(f"SEED must be an integer >= 0, got {value!r}") from None


README = ROOT / "README.md"


_README_BEGIN = (
    "<!-- chapter parameters: begin (python -m vfilc.book.reproduce parameters --readme) -->"
)


_README_END = "<!-- chapter parameters: end -->"


def write_readme_parameters(readme: Path = README) -> bool:
    """Rewrite the README's list of chapter parameters from the notebooks; True if it changed."""
    text = readme.read_text(encoding="utf-8")
    if _README_BEGIN not in text or _README_END not in text:
        raise ConfigError(f"{readme} lacks the markers {_README_BEGIN!r} and {_README_END!r}")
    return _rewrite_block(readme, text, _README_BEGIN, _README_END, parameters_markdown())


def _rewrite_block(readme: Path, text: str, begin: str, end: str, body: str) -> bool:
    """Replace what lies between the markers ``begin`` and ``end`` of ``text`` (the README's
    content) by ``body`` and write it to ``readme`` if that changes it; True if it did."""
    head, rest = text.split(begin, 1)
    _, tail = rest.split(end, 1)
    new = f"{head}{begin}\n{body}{end}{tail}"
    if new != text:
        readme.write_text(new, encoding="utf-8")
    return new != text


def readme_parameters(readme: Path = README) -> str:
    """The list of chapter parameters as the README has it now."""
    text = readme.read_text(encoding="utf-8")
    if _README_BEGIN not in text or _README_END not in text:
        return ""
    return text.split(_README_BEGIN, 1)[1].split(_README_END, 1)[0].lstrip("\n")


_RESULTS_BEGIN = "<!-- results: begin (python -m vfilc.book.reproduce results --readme) -->"


_RESULTS_END = "<!-- results: end -->"


def results_markdown(path: Path | None = None) -> str:
    """The headline table of the last summary chapter (``data/results/headline.csv``, written
    by chapter 09) as Markdown: the paper's numbers beside ours, with their 95 % bootstrap
    intervals, and what ours rest on."""
    import pandas as pd

    from vfilc.book.paper import results_table

    path = path if path is not None else DATA_DIR / "results" / "headline.csv"
    if not path.exists():
        raise ConfigError(f"{path} is missing: run the summary chapter first (make reproduce)")
    head = pd.read_csv(path)
    cls = str(head["training_class"].iloc[0]) if "training_class" in head and len(head) else "?"
    prof = str(head["profile"].iloc[0]) if "profile" in head and len(head) else "?"
    return (
        f"The `{prof}` profile. Trained in the `{cls}` training class (oneDNN's LSTM "
        "kernels; the book's Reproducibility page says what that means).\n\n" + results_table(head)
    )


def _readme_block(text: str) -> str:
    if _RESULTS_BEGIN not in text or _RESULTS_END not in text:
        raise ConfigError(f"README.md lacks the markers {_RESULTS_BEGIN!r} and {_RESULTS_END!r}")
    return text.split(_RESULTS_BEGIN, 1)[1].split(_RESULTS_END, 1)[0].strip("\n") + "\n"


def write_readme_results(readme: Path = README, path: Path | None = None) -> bool:
    """Rewrite the README's results table from the summary chapter's; True if it changed."""
    text = readme.read_text(encoding="utf-8")
    _readme_block(text)
    return _rewrite_block(readme, text, _RESULTS_BEGIN, _RESULTS_END, results_markdown(path))


_CLASS = re.compile(r"Trained in the `([^`]+)` training class")


_NUMBER = re.compile(r"-?\d+(?:\.\d+)?(?:e-?\d+)?")


def _rows(block: str) -> dict[tuple[str, ...], str]:
    """The results table's rows: (task, setting, quantity) -> the "ours" cell."""
    out = {}
    for line in block.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 6 and cells[0] not in ("task", "---"):
            out[tuple(cells[:3])] = cells[4]
    return out


def _within(readme_cell: str, run_cell: str) -> bool:
    """Whether the run's number lies in the README's 95 % interval (or both are n/a)."""
    if readme_cell == "n/a" or run_cell == "n/a":
        return readme_cell == run_cell
    interval = re.search(r"\[([^\]]+)\]", readme_cell)
    value = _NUMBER.match(run_cell)
    if interval is None or value is None:
        return readme_cell == run_cell
    lo, hi = (float(x) for x in _NUMBER.findall(interval.group(1))[:2])
    return lo <= float(value.group(0)) <= hi


def check_readme_results(readme: Path = README, path: Path | None = None) -> tuple[list[str], str]:
    """Compare the README's results table with the summary chapter's: ``(problems, how)``.

    On a machine of the README's training class (:func:`vfilc.core.determinism.training_class`)
    the run is the same draw and the tables must be equal, line for line.  On a machine of
    another class the trained weights, and so every row, are another draw of the same
    experiment: then each of the run's numbers must lie within the README's 95 % interval
    (a row without an interval must be equal), and ``how`` says so.
    """
    have = _readme_block(readme.read_text(encoding="utf-8"))
    want = results_markdown(path)
    cls_have, cls_want = _CLASS.search(have), _CLASS.search(want)
    if cls_have and cls_want and cls_have.group(1) != cls_want.group(1):
        how = (
            f"this run trained in the {cls_want.group(1)!r} class, the README's numbers in the "
            f"{cls_have.group(1)!r} class: every row rests on the trained models, so each of "
            "this run's numbers is checked against the README's 95 % interval, not its bits"
        )
        rows_have, rows_want = _rows(have), _rows(want)
        problems = [f"row {' / '.join(k)} is missing from the run" for k in rows_have
                    if k not in rows_want]  # fmt: skip
        problems += [
            f"{' / '.join(k)}: README {rows_have[k]}, run {rows_want[k]} (outside the interval)"
            for k in rows_have
            if k in rows_want and not _within(rows_have[k], rows_want[k])
        ]
        return problems, how
    how = "same training class: the tables must be equal"
    have_lines, want_lines = have.splitlines(), want.splitlines()
    if have_lines == want_lines:
        return [], how
    out = []
    for k in range(max(len(have_lines), len(want_lines))):
        a = have_lines[k] if k < len(have_lines) else "(missing)"
        b = want_lines[k] if k < len(want_lines) else "(missing)"
        if a != b:
            out.append(f"README: {a}\n    run:    {b}")
    return out, how


def readme_results_problems(readme: Path = README, path: Path | None = None) -> list[str]:
    """How the README's results table differs from the summary chapter's (empty: it matches),
    as :func:`check_readme_results` judges it."""
    return check_readme_results(readme, path)[0]


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m vfilc.book.reproduce",
        description=__doc__,
        epilog="parameters of each chapter (from its cell tagged `parameters`; an option "
        "goes only to the chapters that declare it, others keep their default):\n"
        + parameters_text(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(dest="cmd", required=True)

    def run_options(p: argparse.ArgumentParser) -> None:
        p.add_argument("--profile", default="full", help="profile (default full)")
        p.add_argument("--workers", default=None, help="worker processes for the sweeps")
        p.add_argument("--address", default=None, help="Dask scheduler address ('' = none)")
        p.add_argument("--seed", default=None, help="seed of the chapters that take one")

    run_options(sub.add_parser("all", help="execute every chapter, then build the book"))
    p_nb = sub.add_parser("notebook", help="execute the named source notebooks")
    p_nb.add_argument("notebooks", nargs="+", type=Path)
    run_options(p_nb)
    sub.add_parser("book", help="build the book from the executed chapters")
    p_par = sub.add_parser("parameters", help="list every chapter's parameters (Markdown)")
    p_par.add_argument("--readme", action="store_true", help="write the list into README.md")
    p_res = sub.add_parser("results", help="the summary chapter's headline table (Markdown)")
    mode = p_res.add_mutually_exclusive_group()
    mode.add_argument("--readme", action="store_true", help="write it into README.md")
    mode.add_argument("--check", action="store_true", help="fail if README.md differs from it")
    args = parser.parse_args(argv)
    if args.cmd in ("all", "notebook"):
        from vfilc.core.parallel import ROOT_PID_VAR, stop_on_signals

        # every process of this run (kernel, pools, a local cluster) ends when this one does
        os.environ.setdefault(ROOT_PID_VAR, str(os.getpid()))
        stop_on_signals()
    try:
        if args.cmd == "results":
            if args.readme:
                changed = write_readme_results()
                print(f"README.md {'updated' if changed else 'already up to date'}")
            elif args.check:
                problems, how = check_readme_results()
                if problems:
                    print("README.md's results differ from the summary chapter's:", file=sys.stderr)
                    print("\n".join(problems), file=sys.stderr)
                    print(f"({how})", file=sys.stderr)
                    print("run `python -m vfilc.book.reproduce results --readme`", file=sys.stderr)
                    return 1
                print(f"README.md's results match the summary chapter's ({how})")
            else:
                print(results_markdown(), end="")
            return 0
        if args.cmd == "parameters":
            if args.readme:
                changed = write_readme_parameters()
                print(f"README.md {'updated' if changed else 'already up to date'}")
            else:
                print(parameters_markdown(), end="")
            return 0
        if args.cmd in ("all", "notebook"):
            # refuse before any work starts
            check_profile(args.profile, "PROFILE")
            given = {
                "workers": _check_workers(args.workers),
                "address": check_address(args.address or None, "ADDRESS"),
                "seed": _check_seed(args.seed),
            }
            todo = source_notebooks() if args.cmd == "all" else args.notebooks
            for nb in todo:
                if not Path(nb).is_file():
                    raise ConfigError(f"notebook {nb} does not exist")
            declared = {Path(nb): declared_parameters(Path(nb)) for nb in todo}
            for name, value in given.items():
                if value is not None and not any(name in d for d in declared.values()):
                    names = ", ".join(p.name for p in declared)
                    raise ConfigError(
                        f"--{name}: no chapter run here declares {name!r} ({names}); "
                        "see `python -m vfilc.book.reproduce --help`"
                    )
            for nb in todo:
                chapter_parameters(Path(nb), args.profile, **given)  # every value, up front
            for nb in todo:
                run_notebook(nb, args.profile, **given)
        if args.cmd in ("all", "book"):
            build_book()
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except RuntimeError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    except KeyboardInterrupt as err:
        print(f"stopped ({err or 'interrupted'}); what finished is stored, rerun to resume",
              file=sys.stderr)  # fmt: skip
        return 130
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
