"""The reproduce entry point refuses bad input before work, and the book build is strict."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import nbformat
import pytest

from vfilc.book import reproduce
from vfilc.core.config import ConfigError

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
    shutil.copy(ROOT / "book" / "_static" / "favicon.svg", book / "_static")  # the config's icon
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


# --- parameters: only the declared ones, each checked before anything runs ----------------


def test_each_chapter_gets_only_the_parameters_it_declares():
    nb = ROOT / "notebooks"
    given = {"workers": 2, "address": None, "seed": 5}
    assert reproduce.chapter_parameters(nb / "01_ilc.ipynb", "ci", **given) == {
        "profile": "ci",
        "seed": 5,
    }
    assert reproduce.chapter_parameters(nb / "06_wiping.ipynb", "ci", **given) == {
        "profile": "ci",
        "workers": 2,
    }
    # None keeps the chapter's own default
    assert reproduce.chapter_parameters(nb / "02_robot_control.ipynb", "full") == {
        "profile": "full"
    }
    with pytest.raises(ConfigError, match="workers must be an integer >= 1"):
        reproduce.chapter_parameters(nb / "06_wiping.ipynb", "ci", workers=0)


def test_run_notebook_passes_papermill_nothing_undeclared(tmp_path, monkeypatch):
    import papermill

    seen = {}

    def fake_execute(src, out, *, parameters, **kw):
        seen.update(parameters)
        nb = nbformat.v4.new_notebook()
        nbformat.write(nb, out)

    monkeypatch.setattr(papermill, "execute_notebook", fake_execute)
    monkeypatch.setattr(reproduce, "DATA_DIR", tmp_path / "data")
    reproduce.run_notebook(
        ROOT / "notebooks" / "04_vfil.ipynb", "ci", workers=2, seed=1, out_dir=tmp_path
    )
    assert seen == {"profile": "ci"}


def test_run_notebook_writes_the_chapter_with_its_parameter_cells_removed(tmp_path, monkeypatch):
    import papermill

    def fake_execute(src, out, *, parameters, **kw):
        nb = nbformat.v4.new_notebook()
        nb.cells = [
            nbformat.v4.new_code_cell('profile = "full"\nseed = 0\n',
                                      metadata={"tags": ["parameters"]}),
            nbformat.v4.new_code_cell('# Parameters\nprofile = "ci"\n',
                                      metadata={"tags": ["injected-parameters"]}),
            nbformat.v4.new_code_cell("print('a')\nprint('b')", outputs=[
                nbformat.v4.new_output("stream", name="stdout", text="a\nb\n")]),
        ]  # fmt: skip
        nbformat.write(nb, out)

    monkeypatch.setattr(papermill, "execute_notebook", fake_execute)
    monkeypatch.setattr(reproduce, "DATA_DIR", tmp_path / "data")
    chapter = reproduce.run_notebook(ROOT / "notebooks" / "04_vfil.ipynb", "ci", out_dir=tmp_path)
    nb = nbformat.read(chapter, as_version=4)
    nbformat.validate(nb)
    assert [c.metadata.get("tags", []) for c in nb.cells] == [
        ["parameters", "remove-cell"], ["injected-parameters", "remove-cell"], []]  # fmt: skip
    assert nb.cells[2].outputs[0].text == "a\nb\n"
    raw = json.loads(chapter.read_text(encoding="utf-8"))  # written as nbformat writes: lines
    assert raw["cells"][0]["source"] == ['profile = "full"\n', "seed = 0\n"]
    assert not list(tmp_path.glob(".*.ipynb"))  # no partial or failed notebook left


def test_an_option_no_chapter_declares_is_refused_before_any_run(monkeypatch, capsys):
    ran = []
    monkeypatch.setattr(reproduce, "run_notebook", lambda *a, **k: ran.append(a))
    argv = ["notebook", "notebooks/04_vfil.ipynb", "--profile", "ci", "--seed", "3"]
    assert reproduce.main(argv) == 2
    err = capsys.readouterr().err
    assert "--seed" in err and "04_vfil" in err and ran == []


@pytest.mark.parametrize(
    "option, value, words",
    [
        ("--workers", "0", ["WORKERS", ">= 1"]),
        ("--seed", "-1", ["SEED", ">= 0"]),
        ("--address", "nowhere", ["ADDRESS", "tcp://"]),
    ],
)
def test_bad_option_values_are_refused_before_any_run(option, value, words, monkeypatch, capsys):
    ran = []
    monkeypatch.setattr(reproduce, "run_notebook", lambda *a, **k: ran.append(a))
    assert reproduce.main(["all", "--profile", "ci", option, value]) == 2
    err = capsys.readouterr().err
    assert ran == [] and all(w in err for w in words)


def test_help_lists_every_parameter_of_every_chapter(capsys):
    from vfilc.book.notebook import declared_parameters

    with pytest.raises(SystemExit):
        reproduce.main(["--help"])
    out = capsys.readouterr().out
    for path in reproduce.source_notebooks():
        assert f"{path.stem}:" in out
        for name, p in declared_parameters(path).items():
            assert f"{name} = {p.default}" in out


def test_readme_lists_the_chapter_parameters_as_the_notebooks_declare_them():
    from vfilc.book.notebook import parameters_markdown

    assert reproduce.readme_parameters() == parameters_markdown(), (
        "README.md is out of date: run `python -m vfilc.book.reproduce parameters --readme`"
    )


def test_write_readme_parameters_rewrites_only_the_block(tmp_path):
    readme = tmp_path / "README.md"
    readme.write_text(f"before\n{reproduce._README_BEGIN}\nstale\n{reproduce._README_END}\nafter\n")
    assert reproduce.write_readme_parameters(readme) is True
    text = readme.read_text()
    assert text.startswith("before\n") and text.endswith("after\n") and "stale" not in text
    assert "| `01_ilc` | `profile` |" in text
    assert reproduce.write_readme_parameters(readme) is False


# --- the built book shows no unrendered Markdown --------------------------------------


def test_rendering_problems_finds_raw_tables_and_math_but_not_code(tmp_path):
    (tmp_path / "ok.html").write_text(
        "<p>rendered <span class='math notranslate'>\\(K_p\\)</span></p>"
        "<pre>| a |\n|---|\nx = '$K_p$'</pre><code>$f$</code><script>var a='$x$'</script>"
        "<table><tr><td>1</td></tr></table><p>costs 5 $ or 6 $</p>"
    )
    assert reproduce.rendering_problems(tmp_path) == []
    (tmp_path / "bad.html").write_text("<p>| a | b |\n|---|---|\n| 1 | 2 |</p><p>$K_p$=0.25</p>")
    (tmp_path / "smart.html").write_text("<p>| a | b |\n|\u2014|\u2014|\n| 1 | 2 |</p>")
    problems = reproduce.rendering_problems(tmp_path)
    assert len(problems) == 3
    assert "bad.html: a raw Markdown table" in problems[0] and "raw $math$" in problems[1]
    assert "smart.html: a raw Markdown table" in problems[2]


# --- the built book shows no leftovers of the notebooks or the build -----------------------

_CLEAN_PAGE = """<html><head>
<script src="../_static/doctools.js?v=1"></script>
<script>const THEBE_JS_URL = "x"</script>
<script defer="defer" src="../_static/mathjax/tex-mml-chtml.js?v=2"></script>
</head><body>
<div class="cell tag_hide-input docutils container"><div class="cell_input"><pre>x = 1</pre></div>
<div class="cell_output docutils container"><div class="output text_html">
<table class="dataframe"><tr><td>n/a</td><td>0.346</td></tr></table></div>
<div class="output stream highlight-myst-ansi"><pre>demo.csv: 7501 rows x 40 columns</pre></div>
</div></div>
<p>Our numbers lie in data/results/ilc_toy.csv; a nanometre is no problem, nor is code:</p>
<pre>df.fillna(np.nan)</pre><span class="math">\\(nan\\)</span>
</body></html>"""


def _page(tmp_path: Path, name: str, html: str) -> None:
    (tmp_path / name).write_text(html)


def test_page_problems_passes_a_clean_page(tmp_path):
    _page(tmp_path, "ok.html", _CLEAN_PAGE)
    assert reproduce.page_problems(tmp_path, ["/build/repo"]) == []


@pytest.mark.parametrize(
    "bad, words",
    [
        ('<script src="../_static/a.js?v=1"></script>', "script ../_static/a.js is loaded 2"),
        ('<script>const THEBE_JS_URL = "x"</script>', "inline script 'const THEBE_JS_URL"),
        (
            '<script src="../_static/mathjax/input/tex/extensions/ams.js"></script>',
            "MathJax is loaded by 2 scripts",
        ),
        ("<pre>written to /build/repo/data/results/ilc_toy.csv</pre>", "a path of the build"),
        ('<img alt="x" src="file:///build/repo/book/a.png">', "a path of the build"),
        (
            '<div class="cell tag_injected-parameters docutils container"><pre>x</pre></div>',
            "a parameters cell is shown (tag_injected-parameters)",
        ),
        ('<div class="cell tag_parameters container"></div>', "a parameters cell is shown"),
        (
            '<div class="cell docutils container"><pre><span class="c1"># Parameters</span>\n'
            '<span class="n">profile</span> = "ci"</pre></div>',
            "'# Parameters' cell is shown",
        ),
        ('<div class="cell_output"><pre>speed  NaN  0.3</pre></div>', "NaN in an output"),
        ('<div class="cell_output"><td>NaN</td></div>', "NaN in an output"),
        ("<p>the error is nan Hz</p>", "NaN in the text"),
        ('<div class="cell_output"><p>108 rows × 7 columns</p></div>', "a truncated table"),
    ],
)
def test_page_problems_finds_each_leftover(tmp_path, bad, words):
    """Each check can fail: the clean page with one bad thing added."""
    extra = "<script src='../_static/a.js?v=2'></script>" if "a.js is" in words else ""
    html = _CLEAN_PAGE.replace("</body>", extra + bad + "</body>")
    _page(tmp_path, "bad.html", html)
    problems = reproduce.page_problems(tmp_path, ["/build/repo"])
    assert len(problems) == 1 and words in problems[0], problems
    assert problems[0].startswith("bad.html: ")


def test_page_problems_looks_for_the_repository_and_data_folder_by_default(tmp_path):
    _page(tmp_path, "p.html", f"<p>see {reproduce.ROOT / 'data' / 'x.csv'}</p>")
    (tmp_path / "_static").mkdir()
    _page(tmp_path / "_static", "s.html", f"<p>{reproduce.ROOT}</p>")  # not a page
    problems = reproduce.page_problems(tmp_path)
    assert len(problems) == 1 and "p.html: a path of the build machine" in problems[0]


def test_parameter_cells_are_removed_from_the_executed_chapter():
    nb = nbformat.v4.new_notebook()
    nb.cells = [
        nbformat.v4.new_code_cell('profile = "full"', metadata={"tags": ["parameters"]}),
        nbformat.v4.new_code_cell('# Parameters\nprofile = "ci"\n',
                                  metadata={"tags": ["injected-parameters"]}),
        nbformat.v4.new_code_cell("x = 1", metadata={"tags": ["hide-input"]}),
        nbformat.v4.new_markdown_cell("text"),
    ]  # fmt: skip
    nb = nbformat.from_dict(nb)
    assert reproduce.remove_parameter_cells(nb) == 2
    tags = [c.metadata.get("tags", []) for c in nb.cells]
    assert tags == [["parameters", "remove-cell"], ["injected-parameters", "remove-cell"],
                    ["hide-input"], []]  # fmt: skip
    assert reproduce.remove_parameter_cells(nb) == 0  # once
    # the source notebooks keep their parameters cell as papermill needs it
    for src in reproduce.source_notebooks():
        cells = nbformat.read(src, as_version=4).cells
        params = [c for c in cells if "parameters" in c.metadata.get("tags", [])]
        assert len(params) == 1 and "remove-cell" not in params[0].metadata["tags"]


def _executed_chapter(tmp_path: Path) -> Path:
    """A small chapter executed for real: printed Markdown (a table, math), stderr, a figure."""
    import papermill as pm

    nb = nbformat.v4.new_notebook()
    nb.metadata["kernelspec"] = {"name": "vfilc", "display_name": "vfilc", "language": "python"}
    nb.cells = [
        nbformat.v4.new_markdown_cell("# A chapter\n\nOne {term}`attempt`, then a table."),
        nbformat.v4.new_code_cell(
            "import sys\n"
            "from IPython.display import Markdown, display\n"
            "display(Markdown('| gain | value |\\n|---|---|\\n| $K_p$ | 0.25 |'))\n"
            "display(Markdown('Every recorded $f^{ref}$ follows equation 1.'))\n"
            "print('-'.join(['stderr', 'marker']), file=sys.stderr)  # not in the book"
        ),
        nbformat.v4.new_code_cell(
            "import matplotlib.pyplot as plt\n"
            "from vfilc.book.checks import figure\n"
            "fig, ax = plt.subplots()\n"
            "ax.plot([0, 1], [0, 2])\n"
            "figure(fig, 'toy-line', f'A line of slope {2.0:.1f}; cf. the paper\\'s Fig. 10.')",
            metadata={"tags": ["hide-input", "remove-output"]},
        ),
        nbformat.v4.new_markdown_cell(
            "```{glue:figure} toy-line\n:name: fig-toy-line\n\n"
            "{glue:md}`toy-line-caption:myst`\n```\n\nSee {numref}`fig-toy-line`."
        ),
    ]
    src = tmp_path / "src.ipynb"
    nbformat.write(nb, src)
    out = tmp_path / "page.ipynb"
    pm.execute_notebook(str(src), str(out), kernel_name="vfilc", cwd=str(ROOT), progress_bar=False)
    return out


def _book_with(tmp_path: Path, chapter: Path, config_edit=None) -> Path:
    book = tmp_path / "book"
    book.mkdir(parents=True)
    (book / "_static").mkdir()
    shutil.copy(ROOT / "book" / "_static" / "favicon.svg", book / "_static")
    config = (ROOT / "book" / "_config.yml").read_text()
    (book / "_config.yml").write_text(config_edit(config) if config_edit else config)
    for f in ("references.bib", "glossary.md"):
        shutil.copy(ROOT / "book" / f, book)
    (book / "deviations.md").write_text("# Deviations\n")
    shutil.copy(chapter, book / "page.ipynb")
    (book / "_toc.yml").write_text(
        "format: jb-book\nroot: intro\nchapters:\n"
        "  - file: page\n  - file: glossary\n  - file: deviations\n"
    )
    (book / "intro.md").write_text("# Intro\n\nSee {doc}`page`.\n")
    return book


@pytest.mark.slow
def test_printed_markdown_renders_as_myst_and_figures_get_numbered_captions(tmp_path):
    import json

    from vfilc.book.checks import figure_problems

    chapter = _executed_chapter(tmp_path)
    assert figure_problems(json.loads(chapter.read_text())) == []
    book = _book_with(tmp_path / "myst", chapter)
    done = _build(book)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    html = book / "_build" / "html"
    assert reproduce.rendering_problems(html) == []
    page = (html / "page.html").read_text()
    assert "<table" in page and "stderr-marker" not in page
    assert 'class="caption-number">Fig. 1' in page and "A line of slope 2.0" in page
    assert page.count("<img") == 1  # shown once, in its numbered place
    assert 'alt="A line of slope 2.0"' in page  # the caption's first sentence, not the file
    # each script once (thebe's and togglebutton's inline ones too), no path of this machine
    assert reproduce.page_problems(html, [ROOT, tmp_path]) == []
    # the check can fail: with myst-nb's default the same page shows pipes and dollars
    plain = _book_with(
        tmp_path / "commonmark",
        chapter,
        lambda c: c.replace(
            "nb_render_markdown_format: myst", "nb_render_markdown_format: commonmark"
        ),
    )
    assert _build(plain).returncode == 0
    problems = reproduce.rendering_problems(plain / "_build" / "html")
    assert any("raw $math$" in p for p in problems)
    assert any("raw Markdown table" in p for p in problems)


def test_readme_results_come_from_the_summary_table(tmp_path):
    import pandas as pd

    from vfilc.book.reproduce import (
        _RESULTS_BEGIN,
        _RESULTS_END,
        readme_results_problems,
        results_markdown,
        write_readme_results,
    )

    head = tmp_path / "headline.csv"
    pd.DataFrame(
        [
            {"task": "wiping", "setting": "1.4 Hz", "metric": "reduction", "paper": 81.0,
             "ours": 64.2, "unit": "%", "basis": "iteration 1 to 10, 20 of 20 trials"},
            {"task": "mixing", "setting": "VFILC", "metric": "spill", "paper": 4.4,
             "ours": float("nan"), "unit": "g", "basis": "not applicable: no knock-down"},
        ]
    ).to_csv(head, index=False)  # fmt: skip
    md = results_markdown(head)
    assert (
        "| wiping | 1.4 Hz | reduction | 81 % | 64 % | iteration 1 to 10, 20 of 20 trials |" in md
    )
    assert "| 4.4 g | n/a | not applicable" in md
    readme = tmp_path / "README.md"
    readme.write_text(f"# x\n{_RESULTS_BEGIN}\nold\n{_RESULTS_END}\ntail\n")
    assert readme_results_problems(readme, head)  # stale
    assert write_readme_results(readme, head)
    assert readme_results_problems(readme, head) == []
    assert readme.read_text().endswith(f"{_RESULTS_END}\ntail\n")
    assert not write_readme_results(readme, head)  # nothing left to change


def test_the_introductions_headline_table_is_the_summarys(tmp_path, monkeypatch):
    import pandas as pd

    from vfilc.book import reproduce

    monkeypatch.setattr(reproduce, "DATA_DIR", tmp_path)
    out = tmp_path / "headline.md"
    assert "has not run" in reproduce.write_headline_include(out).read_text()
    (tmp_path / "results").mkdir()
    pd.DataFrame(
        [{"task": "shaking", "setting": "2.0 Hz", "metric": "reduction", "paper": 50.0,
          "ours": 75.1, "unit": "%", "basis": "10 of 10 trials"}]
    ).to_csv(tmp_path / "results" / "headline.csv", index=False)  # fmt: skip
    text = reproduce.write_headline_include(out).read_text()
    assert text == reproduce.results_markdown() and "| 50 % | 75 % | 10 of 10 trials |" in text
    assert "_generated/headline.md" in (reproduce.BOOK / "intro.md").read_text()


def test_results_check_on_another_training_class_compares_within_the_intervals(tmp_path):
    """The README's numbers from one training class, the run from another: each run number
    must lie in the README's interval; a number outside it (or n/a against a number) fails."""
    import pandas as pd

    from vfilc.book.reproduce import check_readme_results, write_readme_results

    def head(ours, lo, hi, cls):
        path = tmp_path / f"{cls}-{ours}.csv"
        pd.DataFrame(
            [{"task": "shaking", "setting": "2.0 Hz", "metric": "reduction", "paper": 50.0,
              "ours": ours, "ci_low": lo, "ci_high": hi, "unit": "%", "basis": "10 of 10",
              "training_class": cls}]
        ).to_csv(path, index=False)  # fmt: skip
        return path

    readme = tmp_path / "README.md"
    from vfilc.book.reproduce import _RESULTS_BEGIN, _RESULTS_END

    readme.write_text(f"{_RESULTS_BEGIN}\n{_RESULTS_END}\n")
    write_readme_results(readme, head(75.0, 60.0, 88.0, "avx512"))
    assert "75 % [60, 88]" in readme.read_text()
    # same class, same draw: exact
    assert check_readme_results(readme, head(75.0, 60.0, 88.0, "avx512"))[0] == []
    problems, how = check_readme_results(readme, head(80.0, 60.0, 90.0, "avx512"))
    assert problems and "equal" in how
    # another class: within the README's interval passes, outside fails
    problems, how = check_readme_results(readme, head(82.0, 70.0, 95.0, "avx2"))
    assert problems == [] and "interval" in how
    problems, _ = check_readme_results(readme, head(55.0, 40.0, 70.0, "avx2"))
    assert problems and "outside the interval" in problems[0]
    problems, _ = check_readme_results(readme, head(float("nan"), 0.0, 0.0, "avx2"))
    assert problems
