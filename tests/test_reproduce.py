"""The reproduce entry point refuses bad input before work, and the book build is strict."""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from vfilc import reproduce
from vfilc.config import ConfigError

ROOT = Path(__file__).resolve().parent.parent


def test_unknown_profile_is_refused_before_any_notebook_runs(tmp_path, monkeypatch, capsys):
    ran = []
    monkeypatch.setattr(reproduce, "run_notebook", lambda *a, **k: ran.append(a))
    assert reproduce.main(["all", "--profile", "tiny"]) == 2
    assert ran == []
    err = capsys.readouterr().err
    assert "PROFILE" in err and "'tiny'" in err and "ci" in err and "full" in err


def test_make_refuses_unknown_profile():
    done = subprocess.run(
        ["make", "-s", "reproduce", "PROFILE=tiny"], cwd=ROOT, capture_output=True, text=True
    )
    assert done.returncode != 0
    assert "unknown profile 'tiny'" in done.stderr


def test_missing_notebook_is_named(capsys):
    assert reproduce.main(["notebook", "notebooks/99_nothing.ipynb", "--profile", "ci"]) == 2
    assert "99_nothing" in capsys.readouterr().err


def test_book_refuses_missing_chapters(tmp_path, monkeypatch):
    book = tmp_path / "book"
    shutil.copytree(ROOT / "book", book, ignore=shutil.ignore_patterns("_build", "*.ipynb"))
    monkeypatch.setattr(reproduce, "BOOK", book)
    with pytest.raises(ConfigError, match=r"chapters/01_ilc\.ipynb.*make reproduce"):
        reproduce.build_book()


def _mini_book(tmp_path: Path, page: str) -> Path:
    book = tmp_path / "book"
    book.mkdir(parents=True)
    (book / "_static").mkdir()  # the config serves MathJax from there
    shutil.copy(ROOT / "book" / "_config.yml", book)
    shutil.copy(ROOT / "book" / "references.bib", book)
    (book / "_toc.yml").write_text("format: jb-book\nroot: intro\nchapters:\n  - file: page\n")
    (book / "intro.md").write_text("# Intro\n\nSee {doc}`page`.\n")
    (book / "page.md").write_text(page)
    return book


def _build(book: Path) -> subprocess.CompletedProcess:
    jb = str(Path(sys.executable).with_name("jupyter-book"))
    return subprocess.run(
        [jb, "build", str(book), "-W", "-n", "--keep-going"], capture_output=True, text=True
    )


@pytest.mark.slow
def test_strict_build_fails_on_broken_reference_and_missing_figure(tmp_path):
    ok = _build(_mini_book(tmp_path / "a", "# Page\n\nBack to {doc}`intro`.\n"))
    assert ok.returncode == 0, ok.stdout[-2000:] + ok.stderr[-2000:]
    bad = _build(_mini_book(tmp_path / "b", "# Page\n\n{doc}`nowhere`\n\n![x](gone.png)\n"))
    assert bad.returncode != 0
    log = bad.stdout + bad.stderr
    assert "unknown document" in log and "gone.png" in log


@pytest.mark.slow
def test_a_failing_chapter_stops_with_its_cell_and_error(tmp_path, monkeypatch):
    import nbformat

    monkeypatch.setenv("VFILC_DATA", str(tmp_path / "data"))
    monkeypatch.setattr(reproduce, "DATA_DIR", tmp_path / "data")  # keep timings.csv clean
    nb = nbformat.v4.new_notebook()
    nb.cells = [
        nbformat.v4.new_code_cell('profile = "full"', metadata={"tags": ["parameters"]}),
        nbformat.v4.new_code_cell("x = 1"),
        nbformat.v4.new_code_cell("raise ValueError('the demonstrations are gone')"),
    ]
    nb.metadata["kernelspec"] = {"name": "vfilc", "display_name": "vfilc", "language": "python"}
    src = tmp_path / "99_broken.ipynb"
    nbformat.write(nb, src)
    out = tmp_path / "chapters"
    with pytest.raises(RuntimeError) as err:
        reproduce.run_notebook(src, "ci", out_dir=out)
    text = str(err.value)
    assert "99_broken.ipynb failed in cell" in text
    assert "raise ValueError" in text and "the demonstrations are gone" in text
    assert not (out / "99_broken.ipynb").exists()  # no half chapter left for the book
    assert (out / ".99_broken.failed.ipynb").exists()
