"""The summary's paper-figure map: every paper figure in it once, every book place real, and
the table built from a run's comparison without a number of its own."""

import math
from collections import Counter

import nbformat
import pandas as pd
import pytest

from vfilc.book.checks import PAPER_FIGURES
from vfilc.book.figure_map import (
    FIGURE_MAP,
    STATUSES,
    Place,
    figure_map,
    figure_map_markdown,
    glued_figures,
    latex_figures,
    map_problems,
    number_places,
    placed_figures,
)
from vfilc.book.paper import fmt_with_interval, paper_results, results_table
from vfilc.core.config import ConfigError

# --- the map against the paper and the book ----------------------------------------------


def test_every_figure_of_the_papers_latex_is_in_the_map_exactly_once(paper_tex):
    figs = latex_figures(paper_tex.read_text(encoding="utf-8"))
    assert len(figs) == len(PAPER_FIGURES) == 17
    in_map = Counter(f.label for f in FIGURE_MAP)
    for f in figs:
        assert in_map[f.label] == 1, f"Fig. {f.number} ({f.label}) is in the map {in_map[f.label]}x"
    assert set(in_map) == {f.label for f in figs}, "the map names a figure the paper lacks"
    # numbered as the paper numbers them, in its order
    assert [(f.number, f.label) for f in FIGURE_MAP] == [(f.number, f.label) for f in figs]
    captions = {f.number: f.caption for f in figs}
    assert captions[17].startswith("Mixed behaviors between pulling and shaking")
    assert captions[3].startswith("Block diagrams of four-channel bilateral control")
    assert captions[10].startswith("Real motion frequencies in the wiping task")


def test_every_place_of_the_map_is_glued_and_placed_by_the_chapter_it_names():
    assert map_problems() == []


def test_the_map_covers_block_diagrams_photographs_and_fig_17():
    by = {f.number: f for f in FIGURE_MAP}
    assert set(by) == set(PAPER_FIGURES)
    assert all(f.status in STATUSES and f.note.strip() for f in FIGURE_MAP)
    for n in (3, 5, 6, 17):  # block diagrams not drawn, photographs of the real robot
        assert by[n].status == "not reproduced"
    assert by[2].status == "drawn" and by[2].places[0] == Place("intro", "intro-diagram")
    assert by[17].places == () and "rack" in by[17].note
    assert Place("06_wiping", "wiping-frequency") in by[10].places


def test_every_number_of_the_paper_has_a_place():
    for r in paper_results().itertuples():
        assert number_places(r.task, r.metric), (r.task, r.metric)
    assert number_places("wiping", "error reduction iteration 1 to 10") == (
        Place("06_wiping", "wiping-error"), Place("09_summary", "summary-reductions")
    )  # fmt: skip
    with pytest.raises(ConfigError, match="no place"):
        number_places("wiping", "elbow angle")
    with pytest.raises(ConfigError, match="unknown task"):
        number_places("pouring", "success rate")


def test_a_place_that_is_not_in_the_book_is_found(tmp_path, monkeypatch):
    """A chapter that glues a figure under another name, or does not place it, or a section
    that is not there: each is a problem."""
    from vfilc.book import figure_map as fm

    nbs, pages = tmp_path / "notebooks", tmp_path / "book"
    nbs.mkdir()
    pages.mkdir()
    nb = nbformat.v4.new_notebook()
    nb.cells = [
        nbformat.v4.new_markdown_cell("# Wiping\n\n## Success and failure"),
        nbformat.v4.new_code_cell('figure(fig, "wiping-frequency", "cap")\n'
                                  'figure(fig, name="wiping-errors", caption="c")'),
        nbformat.v4.new_code_cell('for t in T:\n    figure_unavailable(f"proc-{t}", "r", "c")'),
        nbformat.v4.new_markdown_cell("```{glue:figure} wiping-frequency\n"
                                      ":name: fig-wiping-frequency\n\ncap\n```\n\n"
                                      "```{glue:figure} proc-wiping\n:name: fig-proc-wiping\n"
                                      "\ncap\n```"),
        nbformat.v4.new_markdown_cell("```{glue:figure} wiping-errors\n:name: errors\n```"),
    ]  # fmt: skip
    nbformat.write(nb, nbs / "06_wiping.ipynb")
    (pages / "intro.md").write_text(
        "# I\n\n```{figure} d.svg\n:name: fig-intro-diagram\n\nD\n```\n"
    )
    assert glued_figures(nbs / "06_wiping.ipynb") == [
        "wiping-frequency",
        "wiping-errors",
        "proc-{}",
    ]
    assert placed_figures(nbs / "06_wiping.ipynb") == {"wiping-frequency", "proc-wiping"}
    monkeypatch.setattr(fm, "FIGURE_MAP", (
        fm.PaperFigure(1, "fig:a", "reproduced", "n", (Place("06_wiping", "wiping-frequency"),
                                                       Place("06_wiping", "proc-wiping"),
                                                       Place("intro", "intro-diagram"))),
        fm.PaperFigure(2, "fig:b", "reproduced", "n", (Place("06_wiping", "wiping-errors"),
                                                       Place("07_mixing", "mixing-error"),
                                                       Place("06_wiping", section="Spillage"),
                                                       Place("intro", "intro-photo"))),
        fm.PaperFigure(3, "fig:c", "almost", "n"),
    ))  # fmt: skip
    paper = pd.DataFrame([{"task": "wiping", "setting": "all VFILC", "metric": "success rate"}])
    problems = map_problems(nbs, pages, paper)
    assert problems == [
        "Fig. 3: status 'almost' is not one of " + str(sorted(STATUSES)),
        "Fig. 2: 06_wiping does not place 'wiping-errors' as fig-wiping-errors",
        f"Fig. 2: no chapter '07_mixing' in {nbs} or {pages}",
        "Fig. 2: 06_wiping has no section 'Spillage'",
        "Fig. 2: intro glues no figure 'intro-photo'",
        f"wiping, all VFILC: success rate: no chapter '09_summary' in {nbs} or {pages}",
    ]  # Fig. 1 resolves: the f-string's "proc-{}" glues "proc-wiping", which is placed


def test_latex_figures_read_captions_and_labels_past_subfloats_and_comments():
    tex = r"""
    % \begin{figure} \caption{commented out} \label{fig:gone} \end{figure}
    \begin{figure}[tbp]
        \subfloat[0.6 Hz]{\includegraphics{a}\label{sub-a}}
        \subfloat[1.4 Hz]{\includegraphics{b}\label{sub-b}}
        \caption{Errors with gains $\{ K_p, K_i \} = \{ 0.25, 0.5 \}$ at 1.4~Hz.}
        \label{fig:errors}
    \end{figure}
    \begin{figure*}
        \begin{subfigure}{0.5\linewidth}\caption{inner}\label{fig:inner}\end{subfigure}
        \caption[short]{Outer
            caption.}\label{fig:outer}
    \end{figure*}
    """
    figs = latex_figures(tex)
    assert [(f.number, f.label) for f in figs] == [(1, "fig:errors"), (2, "fig:outer")]
    assert figs[0].caption == r"Errors with gains $\{ K_p, K_i \} = \{ 0.25, 0.5 \}$ at 1.4~Hz."
    assert figs[1].caption == "Outer caption."
    with pytest.raises(ConfigError, match="no label after its caption"):
        latex_figures(r"\begin{figure}\label{fig:x}\caption{x}\end{figure}")
    with pytest.raises(ConfigError, match="no caption"):
        latex_figures(r"\begin{figure}\label{fig:x}\end{figure}")


# --- the table, from a run's comparison ----------------------------------------------------


def _comparison() -> pd.DataFrame:
    """A headline.csv-like table (the columns chapter 09 writes): a computed reduction with
    its interval, a count before N successes (n/a, with rates), a spill with no interval."""
    rows = [
        {"task": "wiping", "setting": "1.4 Hz VFILC basic gains",
         "metric": "error reduction iteration 1 to 10", "paper": 81.0, "ours": 64.24,
         "unit": "%", "where_in_paper": "Results/Wiping", "ci_low": 51.6, "ci_high": 73.9,
         "basis": "iteration 1 to 10, 20 of 20 trials", "paper_rate": math.nan,
         "ours_rate": math.nan},
        {"task": "wiping", "setting": "1.4 Hz VFILC",
         "metric": "failed iterations (speed limit) before 400 successes", "paper": 89.0,
         "ours": math.nan, "unit": "count", "where_in_paper": "Results/Wiping",
         "ci_low": math.nan, "ci_high": math.nan,
         "basis": "not applicable: 262 successes, not 400; speed_limit 0, no_round_trip 9",
         "paper_rate": 18.2, "ours_rate": 3.3},
        {"task": "mixing", "setting": "salt and sugar VFILC",
         "metric": "max spillage per trial excluding outlier", "paper": 4.4, "ours": 0.73,
         "unit": "g", "where_in_paper": "Results/Mixing", "ci_low": math.nan,
         "ci_high": math.nan, "basis": "max over 5 trials | one mortar", "paper_rate": math.nan,
         "ours_rate": math.nan},
        {"task": "all", "setting": "VFILC", "metric": "successful iterations in total",
         "paper": 1200.0, "ours": 1013.0, "unit": "count", "where_in_paper": "Discussions",
         "ci_low": 990.0, "ci_high": 1030.0, "basis": "over the 3 tasks' VFILC trials we ran",
         "paper_rate": math.nan, "ours_rate": math.nan},
    ]  # fmt: skip
    head = pd.DataFrame(rows)
    head["training_class"] = "avx2"
    head["profile"] = "ci"
    return head


def test_the_map_sets_ours_beside_the_papers_from_the_comparison_alone():
    head = _comparison()
    m = figure_map(head)
    assert len(m) == len(FIGURE_MAP) + len(head)
    figs, nums = m.iloc[: len(FIGURE_MAP)], m.iloc[len(FIGURE_MAP) :].reset_index(drop=True)
    assert figs["in the paper"].tolist() == [f"Fig. {n}: {PAPER_FIGURES[n]}" for n in range(1, 18)]
    assert (figs["the paper's number"] == "").all() and (figs["ours [95 % interval]"] == "").all()
    assert figs["in the book"].iloc[16] == "none"  # Fig. 17
    assert figs["in the book"].iloc[9].startswith("06_wiping: wiping-frequency; 01_ilc: ")
    # each number: the paper's labelled as the paper's, ours with its interval as the
    # headline table writes it, status from whether ours could be computed
    assert nums["in the paper"].tolist() == [
        "wiping, 1.4 Hz VFILC basic gains: error reduction iteration 1 to 10 (Results/Wiping)",
        "wiping, 1.4 Hz VFILC: failed iterations (speed limit) before 400 successes "
        "(Results/Wiping)",
        "mixing, salt and sugar VFILC: max spillage per trial excluding outlier (Results/Mixing)",
        "all, VFILC: successful iterations in total (Discussions)",
    ]
    assert nums["the paper's number"].tolist() == ["81 %", "89", "4.4 g", "1200"]
    assert nums["ours [95 % interval]"].tolist() == ["64 % [52, 74]", "n/a", "0.73 g",
                                                     "1013 [990, 1030]"]  # fmt: skip
    assert nums["ours [95 % interval]"][0] == fmt_with_interval(64.24, 51.6, 73.9, "%")
    assert "| 81 % | 64 % [52, 74] |" in results_table(head.iloc[:1])  # the headline's own
    assert nums["status"].tolist() == ["computed", "not reproduced", "computed", "computed"]
    assert nums["how, or why not"][1] == (
        "not applicable: 262 successes, not 400; speed_limit 0, no_round_trip 9; as a share "
        "of the attempts: the paper's 18 %, ours 3 %"
    )
    assert nums["in the book"].tolist() == [
        "06_wiping: wiping-error; 09_summary: summary-reductions",
        "06_wiping: section 'Success and failure'",
        "07_mixing: mixing-spillage",
        "09_summary: section 'Side by side' (the table at its top)",
    ]
    text = m.to_string()
    assert "nan" not in text.lower() and "None" not in text


def test_the_chapters_markdown_links_each_place_and_says_what_a_status_means():
    head = _comparison()
    md = figure_map_markdown(head)
    lines = md.splitlines()
    table = [ln for ln in lines if ln.startswith("|")]
    assert len(table) == 2 + len(FIGURE_MAP) + len(head)
    assert all(ln.count(" | ") == 5 for ln in table[2:])  # a '|' in a basis is escaped
    assert "max over 5 trials \\| one mortar" in md
    assert (
        "{doc}`06_wiping`, {numref}`fig-wiping-error`; "
        "{doc}`09_summary`, {numref}`fig-summary-reductions`" in md
    )
    assert "{doc}`../intro`, {numref}`fig-intro-diagram`" in md  # a page, one folder up
    assert "{doc}`06_wiping`, section *Success and failure*" in md
    assert (
        "| Fig. 17: mixed behaviours between pulling and shaking |  |  | not reproduced | none |"
        in md
    )
    assert all(f"*{s}*" in lines[-1] for s in STATUSES)
    assert "nan" not in md.lower()


def test_the_rows_of_a_computed_comparison_are_shown_as_computed():
    """compare() on a small wiping table: each number's row is that row of the comparison,
    formatted, nothing computed again."""
    from vfilc.book.paper import compare, fmt_number

    def attempt(method, f_cmd, trial, iteration, f_res, failure=""):
        return {"task": "wiping", "method": method, "condition": "h10cm", "f_cmd": f_cmd,
                "gain_set": "basic" if method == "vfilc" else "none", "trial": trial,
                "iteration": iteration, "attempt": 0, "n_iterations": 2, "f_ref": f_cmd,
                "f_res": math.nan if failure else f_res, "success": not failure,
                "failure": failure}  # fmt: skip

    table = pd.DataFrame(
        [attempt("vfilc", 1.4, k, i, f) for k, (a, b) in enumerate([(1.27, 1.38), (1.25, 1.42),
                                                                    (1.22, 1.35)])
         for i, f in ((1, a), (2, b))]
        + [attempt("vfilc", 1.4, 3, 1, 1.3), attempt("vfilc", 1.4, 3, 2, 0, "speed_limit"),
           attempt("vfilc", 0.6, 0, 1, 0.62), attempt("vfilc", 0.6, 0, 2, 0.57),
           attempt("non_vfil", 1.4, 0, 1, 0.8), attempt("non_vfil", 1.4, 1, 1, 0.85)]
    )  # fmt: skip
    cmp = compare({"wiping": table}, n_boot=40)
    nums = figure_map(cmp).iloc[len(FIGURE_MAP) :].reset_index(drop=True)
    assert len(nums) == len(cmp) == len(paper_results())
    for shown, r in zip(nums.to_dict("records"), cmp.itertuples(), strict=True):
        assert shown["the paper's number"] == fmt_number(r.paper, r.unit)
        assert shown["ours [95 % interval]"] == fmt_with_interval(
            r.ours, r.ci_low, r.ci_high, r.unit
        )
        assert shown["how, or why not"].startswith(r.basis)
        assert shown["status"] == ("computed" if math.isfinite(r.ours) else "not reproduced")
    wiping_red = (cmp.task == "wiping") & (cmp.metric == "error reduction iteration 1 to 10")
    k = int(wiping_red.to_numpy().nonzero()[0][0])
    assert math.isfinite(cmp.ci_low.iloc[k]) and "[" in nums["ours [95 % interval]"][k]
    assert (nums.status[(cmp.task == "mixing").to_numpy()] == "not reproduced").all()  # no table
