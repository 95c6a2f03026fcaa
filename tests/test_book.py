"""Figures reach the book numbered and captioned; executed chapters are checked for it."""

import re
from pathlib import Path

import nbformat
import pytest

from vfilc.book.checks import PAPER_FIGURES, _check_caption, figure_problems, stderr_outputs
from vfilc.book.reproduce import source_notebooks
from vfilc.core.config import ConfigError

ROOT = Path(__file__).resolve().parent.parent


def test_captions_must_name_the_papers_figure_or_say_there_is_none():
    assert _check_caption("a-b", "Frequency per iteration. Cf. the paper's Fig. 10.")
    assert _check_caption("a", "Loss per epoch. There is no counterpart in the paper.")
    with pytest.raises(ConfigError, match="must name the paper's figure"):
        _check_caption("a", "Frequency per iteration.")
    with pytest.raises(ConfigError, match="Figs. 1-17"):
        _check_caption("a", "Cf. the paper's Fig. 18.")
    with pytest.raises(ConfigError, match="figure name"):
        _check_caption("Fig 1", "There is no counterpart in the paper.")
    with pytest.raises(ConfigError, match="needs a caption"):
        _check_caption("a", "  ")


def test_paper_figure_numbers_follow_the_latex(paper_tex):
    tex = paper_tex.read_text(encoding="utf-8")
    captions = re.findall(r"\\begin\{figure\}.*?\\caption\{([^}]*)", tex, re.DOTALL)
    assert len(captions) == len(PAPER_FIGURES)
    assert "wiping" in captions[9] and "frequencies" in captions[9]  # Fig. 10
    assert "errors in the mixing" in captions[12]  # Fig. 13
    assert "Spilling" in captions[13] and "shaking" in captions[15]  # Figs. 14, 16


def _glued(key, tags):
    out = nbformat.v4.new_output(
        "display_data", data={"image/png": "AA=="}, metadata={"scrapbook": {"name": key}}
    )
    cap = nbformat.v4.new_output(
        "display_data",
        data={"text/markdown": "c"},
        metadata={"scrapbook": {"name": f"{key}-caption"}},
    )
    return nbformat.v4.new_code_cell("figure(...)", outputs=[out, cap], metadata={"tags": tags})


def _placed(key, name=True, caption=True):
    body = (f":name: fig-{key}\n" if name else "") + "\n"
    body += f"{{glue:md}}`{key}-caption:myst`\n" if caption else "text\n"
    return nbformat.v4.new_markdown_cell(f"```{{glue:figure}} {key}\n{body}```")


def test_figure_problems_of_an_executed_chapter():
    nb = nbformat.v4.new_notebook()
    nb.cells = [_glued("ok", ["remove-output"]), _placed("ok")]
    assert figure_problems(nb) == []
    nb.cells = [
        _glued("twice", []),  # not removed: the book would show it twice
        _placed("twice"),
        _glued("lost", ["remove-output"]),  # never placed
        _placed("ghost"),  # never glued
        _glued("bare", ["remove-output"]),
        _placed("bare", name=False, caption=False),
    ]
    problems = "\n".join(figure_problems(nb))
    assert "'twice' but is not tagged 'remove-output'" in problems
    assert "'lost' is glued but no glue:figure places it" in problems
    assert "'ghost' was never glued" in problems
    assert "'bare' lacks ':name: fig-bare'" in problems and "'bare' lacks its caption" in problems
    # a glued Markdown table is placed by {glue:md}, not by a figure, and shown where glued
    table = nbformat.v4.new_output(
        "display_data", data={"text/markdown": "| a |"}, metadata={"scrapbook": {"name": "tab"}}
    )
    nb.cells = [nbformat.v4.new_code_cell("glue(...)", outputs=[table], metadata={"tags": []})]
    assert figure_problems(nb) == []


def test_stderr_outputs_are_found():
    cell = nbformat.v4.new_code_cell(
        "x",
        outputs=[
            nbformat.v4.new_output("stream", name="stdout", text="fine"),
            nbformat.v4.new_output("stream", name="stderr", text="train: 10%|#"),
        ],
    )
    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_markdown_cell("m"), cell]
    assert stderr_outputs(nb) == [(1, "train: 10%|#")]


# --- the source notebooks -----------------------------------------------------------------

_FIGURE_CALL = re.compile(r"figure(?:_unavailable)?\(\s*(?:\w+|grid\(\"\w\"\)),\s*f?\"([^\"]+)\"")
_TERM = re.compile(r"\{term\}`(?:[^`<]*<)?([^`>]+)>?`")


def _glossary_terms():
    text = (ROOT / "book" / "glossary.md").read_text()
    blocks = re.findall(r"```\{glossary\}\n(.*?)```", text, re.DOTALL)
    return {ln.strip() for b in blocks for ln in b.splitlines() if ln and not ln[0].isspace()}


@pytest.mark.parametrize("path", source_notebooks(), ids=lambda p: p.stem)
def test_every_figure_is_drawn_through_the_caption_mechanism(path):
    nb = nbformat.read(path, as_version=4)
    code = [c for c in nb.cells if c.cell_type == "code"]
    placed = {
        k
        for c in nb.cells
        if c.cell_type == "markdown"
        for k in re.findall(r"```\{glue:figure\} (\S+)", c.source)
    }
    drawn = []
    for c in code:
        assert "plt.show()" not in c.source, "every figure goes through vfilc.book.checks.figure"
        keys = _FIGURE_CALL.findall(c.source)
        if keys:
            assert {"remove-output", "hide-input"} <= set(c.metadata.get("tags", []))
        drawn += keys
    assert drawn, f"{path.name} draws no figure"
    for key in drawn:  # an f-string key ("procedure-{task}") stands for its expansions
        pattern = re.compile("^" + re.sub(r"\\\{[^}]*\\\}", ".+", re.escape(key)) + "$")
        assert any(pattern.match(p) for p in placed), f"{key} is not placed by a glue:figure"
    for c in nb.cells:
        if c.cell_type == "markdown":
            for term in _TERM.findall(c.source):
                assert term in _glossary_terms(), f"{term!r} is not in book/glossary.md"


@pytest.mark.parametrize("path", source_notebooks(), ids=lambda p: p.stem)
def test_long_stages_run_without_progress_bars(path):
    src = "\n".join(c.source for c in nbformat.read(path, as_version=4).cells)
    calls = ("generate_demos(", "train_all(", "train_task_model(", "run_protocol(", "task_models(",
             "select_baseline(", "train_seeds(", "run_budget_curves(")  # fmt: skip
    for call in calls:
        for m in re.finditer(re.escape(call), src):
            depth, end = 0, m.end()
            while depth >= 0:  # the call's arguments, to its closing parenthesis
                depth += {"(": 1, ")": -1}.get(src[end], 0)
                end += 1
            assert "progress=False" in src[m.end() : end], f"{call} in {path.name}"


def test_the_glossary_defines_every_failure_the_code_can_report():
    from vfilc.core.config import TASKS
    from vfilc.sim.tasks.base import TaskEnv

    terms = _glossary_terms()
    failures = {f for spec in TASKS.values() for f in spec.failure_criteria}
    from vfilc.sim.tasks import MixingEnv, ShakingEnv, WipingEnv

    for cls in (TaskEnv, WipingEnv, MixingEnv, ShakingEnv):  # each task may add failures of its own
        failures |= set(cls.TICK_FAILURES)
    from vfilc.ilc.law import REFERENCE_FAILURE

    failures |= {"not_measurable", REFERENCE_FAILURE}  # run_iteration's and run_ilc's own
    assert failures <= terms, failures - terms  # "unstable: <why>" is listed as unstable
    assert {"attempt", "iteration", "trial", "retry cap", "vfilc", "non_vfil", "profile"} <= terms


# --- clean pages: the Sphinx extension and the shown tables --------------------------------


def test_vendored_mathjax_is_not_loaded_as_plain_scripts():
    from types import SimpleNamespace

    from vfilc.book.sphinxext import drop_vendored_mathjax

    config = SimpleNamespace(
        html_js_files=["mathjax/tex-mml-chtml.js", ("mathjax/input/tex/extensions/ams.js", {}),
                       "custom.js", ("other.js", {"defer": "defer"})]
    )  # fmt: skip
    drop_vendored_mathjax(None, config)
    assert config.html_js_files == ["custom.js", ("other.js", {"defer": "defer"})]


def test_the_theme_gets_a_default_mode_and_a_readers_setting_is_kept():
    from types import SimpleNamespace

    from vfilc.book.sphinxext import light_mode_by_default

    config = SimpleNamespace(html_context={"other": 1})
    light_mode_by_default(None, config)
    assert config.html_context == {"other": 1, "default_mode": "light"}
    config = SimpleNamespace(html_context={"default_mode": "dark"})
    light_mode_by_default(None, config)
    assert config.html_context == {"default_mode": "dark"}


def test_each_script_is_kept_once_per_page():
    from sphinx.builders.html._assets import _JavaScript

    from vfilc.book.sphinxext import unique_scripts

    thebe = 'const THEBE_JS_URL = "x"'
    # Sphinx 7.4 registers an inline script added after its builder started twice: as None and ''
    files = [_JavaScript("_static/a.js"), _JavaScript(None, body=thebe),
             _JavaScript("", body=thebe), _JavaScript("_static/a.js"),
             _JavaScript("_static/a.js", defer="defer"),
             _JavaScript(None, body="let b = 1")]  # fmt: skip
    context = {"script_files": files}
    unique_scripts(None, "page", "page.html", context, None)
    kept = [(str(js.filename or ""), js.attributes) for js in context["script_files"]]
    assert kept == [("_static/a.js", {}), ("", {"body": thebe}),
                    ("_static/a.js", {"defer": "defer"}), ("", {"body": "let b = 1"})]  # fmt: skip


def test_alt_text_is_the_captions_first_sentence():
    from docutils import nodes

    from vfilc.book.sphinxext import caption_alt, figure_alt_text

    assert caption_alt("The stand-in plant. Left: its response") == "The stand-in plant"
    assert caption_alt("Errors (cf. the paper's Fig. 11) per\n iteration; mean.") == (
        "Errors (cf. the paper's Fig. 11) per iteration"
    )
    assert caption_alt("Frequency at 0.6 Hz and 1.4 Hz") == "Frequency at 0.6 Hz and 1.4 Hz"
    assert caption_alt("The envelope (grey; stall torque) and ticks. Right: x") == (
        "The envelope (grey; stall torque) and ticks"
    )
    assert len(caption_alt("word " * 100)) <= 200
    doc = nodes.section()
    cap = nodes.caption("", "Loss per epoch. No counterpart in the paper.")
    glued = nodes.figure("", nodes.image(uri="_images/abc.png"), cap)
    given = nodes.figure("", nodes.image(uri="b.png", alt="The diagram"), nodes.caption("", "Fig"))
    bare = nodes.figure("", nodes.image(uri="c.png"))
    doc += [glued, given, bare]
    figure_alt_text(None, doc, "page")
    assert [im.get("alt") for im in doc.findall(nodes.image)] == [
        "Loss per epoch", "The diagram", None
    ]  # fmt: skip


def test_shown_tables_have_no_row_numbers_nan_or_truncation():
    import numpy as np
    import pandas as pd

    from vfilc.book.tables import fmt_value, show_table, table_frame

    assert [fmt_value(v) for v in (np.nan, None, -118.956, 1.401, 0.34567, 2.0, np.int64(7),
                                   True, "h10cm", 0.000123, 123456.7)] == [
        "n/a", "n/a", "-119", "1.401", "0.3457", "2", "7", "True", "h10cm", "0.000123", "123457"
    ]  # fmt: skip
    assert fmt_value(1.23456, digits=3) == "1.23"
    df = pd.DataFrame({"f_cmd": [0.6, 1.4], "error": [np.nan, 0.31]}, index=[9, 21])
    assert list(table_frame(df).columns) == ["f_cmd", "error"]  # row numbers dropped
    html = show_table(df)._repr_html_()
    assert ">9<" not in html and ">21<" not in html and "NaN" not in html and ">n/a<" in html
    grouped = pd.DataFrame({"task": ["a", "a", "b"], "n": [1, 2, 3]}).groupby("task").n.sum()
    assert list(table_frame(grouped).columns) == ["task", "n"]  # a groupby's keys are kept
    labelled = pd.DataFrame({"ours": [10, 2]}, index=["epochs", "layers"])
    assert table_frame(labelled).iloc[:, 0].tolist() == ["epochs", "layers"]
    long = pd.DataFrame({"x": np.arange(108.0) / 7})
    html = show_table(long, fold=30)._repr_html_()
    assert html.count("<tr>") == 109 and "108 rows, 1 columns" in html and "<details>" in html
    assert "rows ×" not in html and "…" not in html
    assert "n/a" in repr(show_table(df))


def test_a_chapter_names_the_files_it_writes_without_the_machines_paths(tmp_path, monkeypatch):
    from vfilc.book.tables import shown_path
    from vfilc.core import config

    assert shown_path(config.ROOT / "data" / "results" / "ilc_toy.csv") == (
        "data/results/ilc_toy.csv"
    )
    monkeypatch.setattr(config, "DATA_DIR", tmp_path / "data")
    assert shown_path(tmp_path / "data" / "results" / "a.csv") == "$VFILC_DATA/results/a.csv"
    assert shown_path(tmp_path / "elsewhere" / "b.csv") == "b.csv"


def test_the_deviations_page_counts_the_trainings_the_code_runs():
    """The page says a full `make reproduce` trains 15 models (and the paper profile the
    same): chapter 05's train_all jobs and the second training of each VFIL model."""
    from vfilc.core.config import BUDGET_TRAININGS, TASKS
    from vfilc.learning.training import training_jobs

    text = (Path(__file__).resolve().parents[1] / "book" / "deviations.md").read_text()
    second = (len(BUDGET_TRAININGS) - 1) * len(TASKS)
    for profile in ("full", "paper"):
        assert len(training_jobs(profile)) + second == 15, profile
    assert "the 15 trainings of a full `make reproduce`" in text
    assert "`PROFILE=paper` trains its 15 models" in text
    assert "six trainings" not in text and "six models" not in text
