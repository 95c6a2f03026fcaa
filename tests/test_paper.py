"""Our side of the paper-vs-ours table, against hand-computed values."""

import math

import numpy as np
import pandas as pd
import pytest

from vfilc.book.paper import compare, paper_results


def row(
    method,
    f_cmd,
    trial,
    iteration,
    attempt,
    f_res,
    failure="",
    condition="h10cm",
    gain="basic",
    spill=None,
):
    r = {
        "task": "wiping",
        "method": method,
        "condition": condition,
        "f_cmd": f_cmd,
        "gain_set": gain if method == "vfilc" else "none",
        "trial": trial,
        "iteration": iteration,
        "attempt": attempt,
        "f_ref": f_cmd,
        "f_res": f_res if not failure else math.nan,
        "success": not failure,
        "failure": failure,
    }
    if spill is not None:
        r["spillage_g"] = spill
    return r


def wiping_table():
    return pd.DataFrame(
        [
            row("vfilc", 1.4, 0, 1, 0, 1.27),
            row("vfilc", 1.4, 0, 2, 0, 1.38),
            row("vfilc", 1.4, 1, 1, 0, 1.25),
            row("vfilc", 1.4, 1, 2, 0, None, failure="speed_limit"),
            row("vfilc", 1.4, 1, 2, 1, 1.42),
            row("vfilc", 0.6, 0, 1, 0, 0.62),
            row("vfilc", 0.6, 0, 2, 0, 0.57),
            row("non_vfil", 1.4, 0, 1, 0, 0.8),
        ]
    )


def test_every_paper_row_has_a_rule_and_is_labelled():
    out = compare({})
    assert len(out) == len(paper_results()) == 33
    assert "no rule" not in set(out["basis"])
    assert list(out.columns[:6]) == ["task", "setting", "metric", "paper", "ours", "unit"]
    # with no results every row says why it has no number
    assert out["ours"].isna().all() and out["basis"].str.startswith("not applicable").all()
    assert out["paper"].tolist() == paper_results()["value"].tolist()


def test_wiping_rows_by_hand():
    out = compare({"wiping": wiping_table()}, n_boot=0).set_index("metric")
    w = out[out.task == "wiping"]
    assert w.loc["mean abs frequency error iteration 1", "ours"] == pytest.approx(0.14)
    assert w.loc["mean abs frequency error iteration 10", "ours"] == pytest.approx(0.02)
    assert w.loc["error reduction iteration 1 to 10", "ours"] == pytest.approx(
        100 * (1 - 0.02 / 0.14)
    )
    assert w.loc["error reduction VFILC iteration 10 vs non-VFIL", "ours"] == pytest.approx(
        100 * (1 - 0.02 / 0.6)
    )
    assert w.loc["mean abs frequency error every iteration (upper bound)", "ours"] == pytest.approx(
        0.03
    )
    assert w.loc["success rate", "ours"] == pytest.approx(100 * 6 / 7)
    assert w.loc["success rate", "basis"] == "6 of 7 attempts succeeded"
    # what ours rests on: the iteration and how many trials reached it
    assert w.loc["mean abs frequency error iteration 10", "basis"].startswith(
        "iteration 2, 2 of 2 trials"
    )
    assert "paired over the 2 of 2 trials" in w.loc["error reduction iteration 1 to 10", "basis"]
    # counts "before 400 successes": not ours to give with 4 successes at 1.4 Hz
    row = w.loc["failed iterations (speed limit) before 400 successes"]
    assert math.isnan(row["ours"]) and row["basis"].startswith("not applicable")
    assert w.loc["failed iterations", "ours"] == 0
    total = out[out.task == "all"]["ours"].iloc[0]
    assert total == 6


def test_spillage_rows_by_hand():
    t = pd.DataFrame(
        [
            row("vfilc", 1.0, 0, 1, 0, 0.9, condition="salt_sugar", spill=1.0),
            row(
                "vfilc",
                1.0,
                0,
                2,
                0,
                None,
                failure="no_mixing_15s",
                condition="salt_sugar",
                spill=20.0,
            ),
            row("vfilc", 1.0, 0, 2, 1, 1.0, condition="salt_sugar", spill=2.0),
            row("vfilc", 1.0, 1, 1, 0, 1.0, condition="salt_sugar", spill=0.5),
            row("non_vfil", 1.0, 0, 1, 0, 0.6, condition="salt_sugar", spill=4.0),
        ]
    ).assign(task="mixing")
    out = compare({"mixing": t}, n_boot=0)
    m = out[out.task == "mixing"].set_index("metric")["ours"]
    # no mortar was knocked down: that row is not applicable
    assert math.isnan(m["max cumulative spillage per trial (one knock-down outlier)"])
    assert m["max spillage per trial excluding outlier"] == pytest.approx(3.0)
    assert m["max spillage per trial"] == pytest.approx(4.0)
    assert m["mean abs frequency error"] == pytest.approx(0.4)
    t.loc[1, "failure"] = "mortar_knocked_over"
    m = compare({"mixing": t}, n_boot=0)
    m = m[m.task == "mixing"].set_index("metric")["ours"]
    assert m["max cumulative spillage per trial (one knock-down outlier)"] == pytest.approx(23.0)


def test_reductions_are_paired_per_trial_at_the_protocols_last_iteration():
    rows = [
        row("vfilc", 1.4, 0, 1, 0, 1.2),
        row("vfilc", 1.4, 0, 2, 0, 1.3),
        row("vfilc", 1.4, 0, 3, 0, 1.38),  # trial 0 reached iteration 3, the last
        row("vfilc", 1.4, 1, 1, 0, 1.0),  # trial 1 stopped after iteration 1
        row("vfilc", 1.4, 1, 2, 0, None, failure="speed_limit"),
    ]
    t = pd.DataFrame(rows).assign(n_iterations=3)
    w = compare({"wiping": t}, n_boot=0).set_index("metric")
    w = w[w.task == "wiping"]
    # iteration 1 of trial 0 alone against its iteration 3: 0.2 -> 0.02
    assert w.loc["error reduction iteration 1 to 10", "ours"] == pytest.approx(90.0)
    assert "1 of 2 trials" in w.loc["error reduction iteration 1 to 10", "basis"]
    # the unpaired errors: iteration 1 over both trials, iteration 3 over the one
    assert w.loc["mean abs frequency error iteration 1", "ours"] == pytest.approx(0.3)
    assert w.loc["mean abs frequency error iteration 10", "ours"] == pytest.approx(0.02)


def _trials(errors_first, errors_last):
    """A wiping table: trial k at 1.4 Hz, basic gains, with the given |error| at it. 1 and 2."""
    rows = []
    for k, (e1, e2) in enumerate(zip(errors_first, errors_last, strict=True)):
        for it, e in ((1, e1), (2, e2)):
            rows.append(
                {
                    "method": "vfilc",
                    "condition": "h15cm",
                    "f_cmd": 1.4,
                    "gain_set": "basic",
                    "trial": k,
                    "iteration": it,
                    "attempt": 0,
                    "n_iterations": 2,
                    "f_res": 1.4 - e,
                    "success": True,
                    "failure": "",
                }  # fmt: skip
            )
    return pd.DataFrame(rows)


def test_bootstrap_interval_of_a_paired_reduction():
    """Trials that all halve their error: every draw gives 50 %, so the interval is [50, 50];
    trials that differ give an interval around the value, the same for the same seed."""
    key = "error reduction iteration 1 to 10"

    def row(table):
        out = compare({"wiping": table}, n_boot=100)
        return out[(out.task == "wiping") & (out.metric == key)].iloc[0]

    r = row(_trials([0.2, 0.4, 0.1], [0.1, 0.2, 0.05]))
    assert r["ours"] == pytest.approx(50.0)
    assert r["ci_low"] == pytest.approx(50.0) and r["ci_high"] == pytest.approx(50.0)
    table = _trials([0.2, 0.2, 0.2, 0.2], [0.02, 0.1, 0.18, 0.3])
    a, b = row(table), row(table)
    assert a["ours"] == pytest.approx(100 * (1 - 0.15 / 0.2))
    assert a["ci_low"] < a["ours"] < a["ci_high"]
    # the extremes: all four draws the best trial (90 %) or the worst (-50 %)
    assert -50.0 <= a["ci_low"] and a["ci_high"] <= 90.0
    assert (a["ci_low"], a["ci_high"]) == (b["ci_low"], b["ci_high"])


def test_bootstrap_keeps_each_trials_attempts_together():
    from vfilc.book.paper import bootstrap_tables

    table = _trials([0.2, 0.4, 0.1], [0.1, 0.2, 0.05])
    for draw in bootstrap_tables({"wiping": table}, 20):
        d = draw["wiping"]
        assert len(d) == len(table)
        per = d.groupby("trial")["iteration"].apply(sorted)
        assert all(v == [1, 2] for v in per)  # a drawn trial brings both its iterations
        # and its own pair of errors: the ratio last/first is 0.5 in every trial
        e = (d.f_cmd - d.f_res).abs()
        ratio = e[d.iteration == 2].to_numpy() / e[d.iteration == 1].to_numpy()
        assert np.allclose(ratio, 0.5)


def test_a_count_before_400_successes_gives_our_failures_by_kind_and_rates():
    """We did not run 400 successes: the count is not applicable, but its basis counts our
    failures by kind and both sides get a rate of their attempts."""
    t = wiping_table()
    extra = [row("vfilc", 1.4, 2, 1, k, None, failure=f) for k, f in
             enumerate(["grasp_lost", "grasp_lost", "reference_not_positive"])]  # fmt: skip
    t = pd.concat([t, pd.DataFrame(extra)], ignore_index=True)
    w = compare({"wiping": t}, n_boot=0).set_index("metric")
    r = w.loc["failed iterations (speed limit) before 400 successes"]
    assert math.isnan(r["ours"]) and r["basis"].startswith("not applicable")
    # 1.4 Hz: 8 attempts, 4 successful, 1 speed_limit, 2 grasp_lost, 1 reference_not_positive
    assert (
        "1 speed_limit and 3 other failures (grasp_lost 2, reference_not_positive 1) "
        "in 8 attempts (12 % and 38 %)" in r["basis"]
    )
    assert r["ours_rate"] == pytest.approx(100 / 8)
    assert r["paper_rate"] == pytest.approx(100 * 89 / 489)
    zero = w.loc["failed iterations before 400 successes"]  # 0.6 Hz: none failed
    assert zero["ours_rate"] == 0 and zero["paper_rate"] == 0
    assert "0 failures in 2 attempts (0 %)" in zero["basis"]
    other = w[w.task == "wiping"].loc["failed iterations"]  # non-VFIL: a count, by kind
    assert other["ours"] == 0 and "failed: none" in other["basis"]
    assert w.loc["success rate", "paper_rate"].isna().all()  # a rate is compared as it is


def test_a_reduction_paired_over_fewer_trials_gives_the_all_trial_figure_beside_it():
    rows = [
        row("vfilc", 1.4, 0, 1, 0, 1.2),
        row("vfilc", 1.4, 0, 2, 0, 1.3),
        row("vfilc", 1.4, 0, 3, 0, 1.38),
        row("vfilc", 1.4, 1, 1, 0, 1.0),
        row("vfilc", 1.4, 1, 2, 0, None, failure="speed_limit"),
    ]
    t = pd.DataFrame(rows).assign(n_iterations=3)
    w = compare({"wiping": t}, n_boot=0).set_index("metric")
    basis = w[w.task == "wiping"].loc["error reduction iteration 1 to 10", "basis"]
    # paired: 0.2 -> 0.02 (90 %); all: 0.3 (2 trials) -> 0.02 (1 trial), 93 %
    assert "paired over the 1 of 2 trials" in basis
    assert "over all trials that succeeded at each (iteration 1: 2, iteration 3: 1) 93 %" in basis


def test_a_settings_interval_does_not_depend_on_the_other_tasks_in_the_tables():
    """Each setting draws from its own generator: the wiping rows get the same intervals
    whether the tables hold wiping alone (its chapter) or every task (the summary)."""
    from vfilc.book.paper import bootstrap_tables

    wiping = _trials([0.2, 0.2, 0.2, 0.2], [0.02, 0.1, 0.18, 0.3])
    other = _trials([0.3, 0.1, 0.2], [0.1, 0.05, 0.1]).assign(f_cmd=2.0)
    alone = bootstrap_tables({"wiping": wiping}, 30)
    together = bootstrap_tables({"mixing": other, "wiping": wiping, "shaking": other}, 30)
    for a, b in zip(alone, together, strict=True):
        pd.testing.assert_frame_equal(a["wiping"], b["wiping"])
    # and the draws do resample: not every draw is the table itself
    assert any(not d["wiping"].equals(alone[0]["wiping"]) for d in alone[1:])


def test_a_rate_no_draw_can_vary_gets_the_exact_interval_and_a_design_count_none():
    """All 7 VFILC attempts of a table failing none: the bootstrap over trials would say
    [100, 100]; the exact binomial bound for 7 of 7 is 0.025 ** (1 / 7).  With a failure the
    bootstrap's interval stands.  The total of successful iterations carries no interval."""
    ok = wiping_table()
    ok = ok[ok.failure == ""]
    out = compare({"wiping": ok}, n_boot=50).set_index(["task", "setting", "metric"])
    r = out.loc[("wiping", "all VFILC", "success rate")]
    n = int((ok.method == "vfilc").sum())
    assert r.ours == 100.0 and r.ci_high == 100.0
    assert r.ci_low == pytest.approx(100 * 0.025 ** (1 / n))
    assert f"{n} of {n} attempts succeeded; interval: Clopper-Pearson" in r.basis
    total = out.loc[("all", "VFILC", "successful iterations in total")]
    assert total.ours == n and math.isnan(total.ci_low) and math.isnan(total.ci_high)
    # a count every draw gives alike (no non-VFIL attempt failed): no "0 [0, 0]"
    none = out.loc[("wiping", "non-VFIL", "failed iterations")]
    assert none.ours == 0 and math.isnan(none.ci_low) and math.isnan(none.ci_high)
    mixed = compare({"wiping": wiping_table()}, n_boot=50).set_index(["task", "setting", "metric"])
    m = mixed.loc[("wiping", "all VFILC", "success rate")]
    assert m.ours == pytest.approx(100 * 6 / 7) and "Clopper" not in m.basis
    assert m.ci_low < m.ours <= m.ci_high  # the bootstrap's, from the draws
