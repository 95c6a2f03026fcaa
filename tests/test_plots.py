"""Figures keep what they draw inside their axes."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402

from vfilc.book.plots import plot_baseline  # noqa: E402


def test_the_baseline_band_stays_inside_an_error_axis_fixed_at_zero():
    fig, ax = plt.subplots()
    ax.plot([1, 2, 3], [0.05, 0.03, 0.02])
    ax.set_ylim(bottom=0.0)  # as plot_abs_error_per_iteration does: autoscale is off now
    base = pd.DataFrame({"success": [True, True], "f_cmd": [1.4, 1.4], "f_res": [0.9, 1.0]})
    plot_baseline(ax, base, "abs_error")  # errors 0.5 and 0.4: mean 0.45, std 0.05
    lo, hi = ax.get_ylim()
    assert lo == 0.0 and hi > 0.5
    plt.close(fig)


def test_a_baseline_inside_the_axis_leaves_it_alone():
    fig, ax = plt.subplots()
    ax.plot([1, 2], [0.0, 2.0])
    before = ax.get_ylim()
    base = pd.DataFrame({"success": [True], "f_cmd": [1.0], "f_res": [1.0]})
    plot_baseline(ax, base, "f_res")
    assert ax.get_ylim() == before
    plt.close(fig)


def test_the_scaling_plot_draws_the_linear_cost_through_the_one_worker_points():
    from vfilc.book.plots import plot_scaling

    table = pd.DataFrame(
        {
            "executor": ["1 worker"] * 3 + ["2 workers", "Dask cluster, 2 workers"],
            "workers": [1, 1, 1, 2, 2],
            "trials": [2, 4, 8, 8, 8],
            "wall_s": [10.0, 20.0, 40.0, 24.0, 26.0],
            "speedup": [1.0, 1.0, 1.0, 40 / 24, 40 / 26],
        }
    )
    fig, ax = plt.subplots()
    plot_scaling(ax, table)
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels[0] == "linear: 5.0 s per trial"
    assert "2 workers: 1.67x" in labels and "Dask cluster, 2 workers: 1.54x" in labels
    line = ax.get_lines()[0]
    assert list(line.get_ydata()) == [0.0, 40.0]  # 5 s per trial up to 8 trials
    plt.close(fig)


def test_per_iteration_bars_span_the_trials_and_name_a_smaller_n():
    """Bars run from the lowest to the highest trial (an error's never below zero, as a
    standard deviation's can), and a point resting on fewer trials than ran says how many."""
    from vfilc.book.plots import plot_abs_error_per_iteration

    rows = [(0, 1, 1.30, True), (1, 1, 1.38, True), (2, 1, 1.10, True),
            (0, 2, 1.39, True), (1, 2, 1.41, True), (2, 2, 0.0, False)]  # fmt: skip
    df = pd.DataFrame(
        [
            {
                "condition": "h15cm",
                "trial": t,
                "iteration": i,
                "f_cmd": 1.4,
                "f_res": f,
                "success": ok,
            }
            for t, i, f, ok in rows
        ]  # fmt: skip
    )
    fig, ax = plt.subplots()
    plot_abs_error_per_iteration(ax, df)
    bars = [seg for coll in ax.collections for seg in coll.get_segments()]
    spans = sorted((round(float(s[:, 1].min()), 6), round(float(s[:, 1].max()), 6)) for s in bars)
    assert spans == [(0.01, 0.01), (0.02, 0.3)]  # iteration 2: 0.01 and 0.01; 1: 0.02..0.3
    assert all(lo >= 0 for lo, _ in spans)
    assert [a.get_text() for a in ax.texts] == ["2"]  # iteration 2 rests on 2 of 3 trials
    plt.close(fig)


def test_single_trial_points_are_hollow_and_the_caption_counts_them():
    from vfilc.book.plots import counts_caption, plot_abs_error_per_iteration, point_counts

    rows = [(0, 1, 1.30, True), (1, 1, 1.38, True), (0, 2, 1.39, True), (1, 2, 0.0, False)]
    df = pd.DataFrame([{"condition": "c", "f_cmd": 1.4, "trial": t, "iteration": i,
                        "f_res": f, "success": ok} for t, i, f, ok in rows])  # fmt: skip
    pc = point_counts(df)
    assert pc[["iteration", "n", "ran"]].values.tolist() == [[1, 2, 2], [2, 1, 2]]
    assert counts_caption(df) == (
        "each point the mean over the trials that succeeded at its iteration, of the 2 trials "
        "its setting ran; 1 of the 2 points rest on fewer, their number beside them, and 1 on "
        "a single trial, drawn hollow and without a bar"
    )
    fig, ax = plt.subplots()
    plot_abs_error_per_iteration(ax, df)
    hollow = [ln for ln in ax.get_lines() if ln.get_markerfacecolor() == "white"]
    assert len(hollow) == 1 and list(hollow[0].get_xdata()) == [2]
    assert [a.get_text() for a in ax.texts] == ["1"]
    plt.close(fig)


def test_the_counts_note_writes_the_captions_counts_under_the_panels():
    from vfilc.book.plots import counts_note, note

    pc = pd.DataFrame({"n": [2, 1, 2, 0], "ran": [2, 2, 2, 2]})
    assert counts_note(pc) == (
        "4 points; 2 on fewer trials than their setting's 2 (n beside them); 1 on a single "
        "trial (hollow)"
    )
    assert counts_note(pd.DataFrame({"n": [3, 2], "ran": [3, 2]})) == (
        "2 points, each on all 2 to 3 trials of its setting"
    )
    assert counts_note(pd.DataFrame(columns=["n", "ran"])) == "no point drawn"
    fig, ax = plt.subplots()
    note(fig, "12 points")
    assert fig.get_supxlabel() == "12 points"
    plt.close(fig)


def test_counts_are_described_in_words_that_fit_them():
    import pandas as pd

    from vfilc.book.plots import describe_counts

    # every setting ran one trial: no mean, no bar, and no "of the 1 trial"
    one = describe_counts(pd.DataFrame({"n": [1, 1, 1], "ran": [1, 1, 1]}))
    assert one == (
        "each point the single trial its setting ran, at its iteration where it succeeded; "
        "all 3 drawn hollow and without a bar"
    )
    two = describe_counts(pd.DataFrame({"n": [2, 1], "ran": [2, 2]}))
    assert two.startswith(
        "each point the mean over the trials that succeeded at its iteration, of the 2 trials "
        "its setting ran; 1 of the 2 points rest on fewer"
    )
    assert two.endswith(", and 1 on a single trial, drawn hollow and without a bar")
    assert describe_counts(pd.DataFrame({"n": [], "ran": []})) == (
        "no point has a successful attempt behind it"
    )
