"""What chapter 10 shows, computed in :mod:`vfilc.book.beyond` (issue 18: out of the notebook),
and its extrapolation figure drawn as the task chapters' figures are (issue 19).

The stability predictions are checked on a stand-in plant with a known slope, against
spectral radii computed by hand: ``|1 - s Ki|`` for a pure integral law, the roots of the
characteristic polynomial of equation 1's error recursion written out from its coefficients
otherwise, and the basic gains' root -1 at ``s = 1`` (``z^3 - 0.75 z + 0.25 = (z - 0.5)^2
(z + 1)``).  The rest runs on tables small enough to count by hand.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import pytest  # noqa: E402

from vfilc.book.beyond import (  # noqa: E402
    LAWS,
    curve_caption,
    curve_note,
    cycle_error_curves,
    cycle_errors,
    d_filter_lines,
    d_filter_summary,
    d_filter_trials,
    extrapolation_curves,
    following_lines,
    per_cycle_commands,
    per_cycle_lines,
    per_cycle_summary,
    protocol_cycles,
    speed_limit_at,
    stacked,
    trial_counts,
)
from vfilc.book.stability_map import (  # noqa: E402
    operating_points,
    stability_agreement,
    stability_map_caption,
    stability_map_note,
)
from vfilc.core.config import GAIN_SETS, ConfigError, Gains  # noqa: E402
from vfilc.ilc.extrapolation import extrapolation_grid, extrapolation_summary  # noqa: E402
from vfilc.ilc.law import run_ilc  # noqa: E402

GRID = tuple(np.round(np.arange(0.5, 1.51, 0.1), 2))


def _linear_plant(slope: float, intercept: float, noise: float, seed: int):
    """``f_res = slope f_ref + intercept`` plus noise drawn afresh for every call."""

    def make_plant(method, f_cmd, trial):
        def plant(f_ref, iteration, attempt):
            key = [seed, int(round(100 * f_cmd)), trial, iteration, attempt, len(method)]
            e = np.random.default_rng(key).normal(0.0, noise) if noise else 0.0
            return slope * f_ref + intercept + e, ""

        return plant

    return make_plant


def _rho_by_hand(g: Gains, s: float, a: float | None = None) -> float:
    """The largest root of ``z^3 - a1 z^2 - a2 z - a3`` with equation 1's coefficients (those
    of the filtered D term where ``a`` is given), by numpy's polynomial roots."""
    if a is None:
        a1 = 1 - s * (g.kp + g.ki + g.kd)
        a2 = s * (g.kp + 2 * g.kd)
        a3 = -s * g.kd
    else:
        a1 = 1 + a - s * (g.kp + g.ki + (1 - a) * g.kd)
        a2 = s * (g.kp + a * (g.kp + g.ki) + 2 * (1 - a) * g.kd) - a
        a3 = -s * (a * g.kp + (1 - a) * g.kd)
    return float(np.max(np.abs(np.roots([1.0, -a1, -a2, -a3]))))


# --- the stability predictions -----------------------------------------------------------


def test_hand_computed_radii_themselves():
    """The hand formulas, on cases whose roots are known in closed form."""
    basic = GAIN_SETS["basic"]  # 0.25, 0.5, 0.25
    # s = 1: z^3 - 0.75 z + 0.25 = (z - 0.5)^2 (z + 1): the stability limit, a sign flip
    np.testing.assert_allclose(sorted(np.roots([1.0, 0.0, -0.75, 0.25]).real), [-1, 0.5, 0.5])
    assert _rho_by_hand(basic, 1.0) == pytest.approx(1.0, abs=1e-6)
    # a pure integral law: e_{i+1} = (1 - s Ki) e_i, the other two roots zero
    assert _rho_by_hand(Gains(0.0, 0.5, 0.0), 0.6) == pytest.approx(0.7, abs=1e-12)


def test_operating_points_recover_the_slope_and_their_radii_are_the_hand_computed_ones():
    s, b = 0.6, 0.1
    grid = extrapolation_grid(_linear_plant(s, b, 0.003, 1), GRID, 3, 8)
    attempts, _ = extrapolation_curves({"wiping": grid})
    integral = Gains(0.0, 0.5, 0.0)
    pts = operating_points(attempts, {"basic": GAIN_SETS["basic"], "integral": integral})
    assert set(pts.task) == {"wiping"} and len(pts) == 2 * len(GRID)
    assert np.all(np.abs(pts.slope - s) < 4 * pts.slope_se + 1e-9)
    assert pts.slope_se.max() < 0.05
    for _, r in pts[pts["gain set"] == "integral"].iterrows():
        assert r.rho == pytest.approx(abs(1 - 0.5 * r.slope), abs=1e-9)
        assert r.predicted == "converges"  # |1 - 0.3| = 0.7, far from the limit
    for _, r in pts[pts["gain set"] == "basic"].iterrows():
        assert r.rho == pytest.approx(_rho_by_hand(GAIN_SETS["basic"], r.slope), abs=1e-9)
    # only the gain set the trials ran carries what they did
    assert pts[pts["gain set"] == "integral"].observed.isna().all()
    assert pts[pts["gain set"] == "basic"].observed.notna().all()


def test_an_operating_point_at_the_basic_gains_limit_has_radius_one():
    """A noise-free plant of slope 1: the measured slope is exact and rho = 1 (root -1)."""
    grid = extrapolation_grid(_linear_plant(1.0, -0.05, 0.0, 2), GRID, 2, 4)
    attempts, _ = extrapolation_curves({"shaking": grid})
    pts = operating_points(attempts)
    basic = pts[pts["gain set"] == "basic"]
    np.testing.assert_allclose(basic.slope, 1.0, atol=1e-9)
    np.testing.assert_allclose(basic.rho, 1.0, atol=1e-6)
    assert list(pts["gain set"].unique()) == list(GAIN_SETS)
    with pytest.raises(ConfigError, match="observed"):
        operating_points(attempts, {"integral": Gains(0.0, 0.5, 0.0)})


def test_stability_agreement_counts_definite_predictions_that_match():
    pts = pd.DataFrame(
        {
            "gain set": ["basic"] * 5 + ["large_kp"],
            "predicted": [
                "converges",
                "converges",
                "uncertain",
                "diverges",
                "converges",
                "converges",
            ],
            "observed": ["converged", "not_settled", "converged", "diverging", np.nan, "converged"],
        }
    )
    assert stability_agreement(pts) == (
        "With the basic gains, 4 operating points have an observation; 3 of them a definite "
        "prediction, and prediction and observation agree on 2. 1 lies within two standard "
        "errors of the stability limit (predicted *uncertain*)."
    )


def test_a_measured_decay_is_the_integral_laws_radius_on_a_linear_plant():
    """A pure integral law on a noise-free linear plant: e_{i+1} = (1 - s Ki) e_i, so the
    measured decay is 1 - 0.6 * 0.5 = 0.7 at every command, the same as rho; the agreement
    paragraph says so, point by point."""
    integral = Gains(0.0, 0.5, 0.0)
    grid = extrapolation_grid(_linear_plant(0.6, 0.1, 0.0, 3), GRID, 2, 6, gains=integral)
    attempts, _ = extrapolation_curves({"wiping": grid})
    pts = operating_points(attempts, {"integral": integral}, observed="integral")
    np.testing.assert_allclose(pts.decay, 0.7, atol=1e-9)
    np.testing.assert_allclose(pts.rho, 0.7, atol=1e-9)
    np.testing.assert_allclose(pts[["decay_low", "decay_high"]], 0.7, atol=1e-9)
    text = stability_agreement(pts, "integral")
    n = len(pts)
    assert f"was measured at {n} points; at {n} of them the trials give an interval, and rho " \
        f"lies inside it at {n}." in text  # fmt: skip
    assert "wiping 0.5 Hz 0.70 [0.70, 0.70] against 0.70" in text


def test_observed_decay_by_hand():
    from vfilc.ilc.stability import observed_decay

    rows = [(t, i, a * (-0.6) ** i) for t, a in ((0, 0.4), (1, -0.2)) for i in range(1, 6)]
    errs = pd.DataFrame(rows, columns=["trial", "iteration", "error"])
    d = observed_decay(errs, 0.0)
    assert d.rate == pytest.approx(0.6) and d.n_trials == 2 and d.n_points == 10
    assert d.low == pytest.approx(0.6) and d.high == pytest.approx(0.6)
    # errors at the noise floor say nothing of the decay: left out, the rate is unchanged
    floor = pd.concat([errs, pd.DataFrame({"trial": [0, 0], "iteration": [6, 7],
                                           "error": [0.001, -0.001]})])  # fmt: skip
    assert observed_decay(floor, 0.001).rate == pytest.approx(0.6)
    assert observed_decay(floor, 0.0).rate != pytest.approx(0.6)
    # one trial: a rate, no interval; one iteration per trial: nothing to fit
    one = observed_decay(errs[errs.trial == 0], 0.0)
    assert one.rate == pytest.approx(0.6) and np.isnan(one.low)
    assert np.isnan(observed_decay(errs[errs.iteration == 1], 0.0).rate)
    with pytest.raises(ConfigError, match="n_boot"):
        observed_decay(errs, 0.0, n_boot=-1)
    with pytest.raises(ConfigError, match="columns"):
        observed_decay(errs.drop(columns="trial"), 0.0)


def test_an_interval_holds_its_ends_up_to_rounding_and_none_holds_nothing():
    from vfilc.ilc.stability import Decay, within_interval

    d = Decay(0.6, 0.5, 0.7, 10, 2)
    assert d.contains(0.5) and d.contains(0.7) and d.contains(0.7 + 1e-12)
    assert not d.contains(0.71) and not d.contains(0.49)
    assert not Decay(0.6, np.nan, np.nan, 5, 1).contains(0.6)  # one trial: no interval
    got = within_interval(np.array([0.6, 0.8, 0.6]), [0.5, 0.5, np.nan], [0.7, 0.7, np.nan])
    assert got.tolist() == [True, False, False]


# --- the extrapolation curve -------------------------------------------------------------


def _hand_attempts() -> pd.DataFrame:
    """Two commands, two trials each.  At 1.0 Hz: non-VFIL 0.70 and 0.75; VFILC's first
    iterations 0.80 and 0.90, its second (last) 0.96 on trial 0 only (trial 1 hit the speed
    limit).  At 1.2 Hz non-VFIL and VFIL succeed once and VFILC's last never."""
    rows = [
        # f_cmd, method, trial, iteration, f_res, failure
        (1.0, "non_vfil", 0, 1, 0.70, ""),
        (1.0, "non_vfil", 1, 1, 0.75, ""),
        (1.0, "vfilc", 0, 1, 0.80, ""),
        (1.0, "vfilc", 0, 2, 0.96, ""),
        (1.0, "vfilc", 1, 1, 0.90, ""),
        (1.0, "vfilc", 1, 2, np.nan, "speed_limit"),
        (1.2, "non_vfil", 0, 1, 0.85, ""),
        (1.2, "non_vfil", 1, 1, np.nan, "grasp_lost"),
        (1.2, "vfilc", 0, 1, 0.88, ""),
        (1.2, "vfilc", 0, 2, np.nan, "not_measurable"),
        (1.2, "vfilc", 1, 1, np.nan, "not_measurable"),
    ]
    return pd.DataFrame(
        [
            {
                "f_cmd": f,
                "method": m,
                "trial": t,
                "iteration": i,
                "attempt": 0,
                "n_iterations": 1 if m == "non_vfil" else 2,
                "f_ref": f,
                "f_res": r,
                "success": not fail,
                "failure": fail,
            }
            for f, m, t, i, r, fail in rows
        ]
    )


def test_the_curve_is_the_summary_with_the_lowest_and_highest_trial():
    att = _hand_attempts()
    attempts, curve = extrapolation_curves({"wiping": att})
    assert attempts.task.eq("wiping").all() and len(attempts) == len(att)
    summary = extrapolation_summary(att)
    pd.testing.assert_frame_equal(curve[summary.columns], summary)
    c = curve.set_index(["f_cmd", "stage"])
    assert c.loc[(1.0, "non_vfil"), ["f_res_min", "f_res_max"]].tolist() == [0.70, 0.75]
    assert c.loc[(1.0, "vfil"), ["f_res_min", "f_res_max"]].tolist() == [0.80, 0.90]
    assert c.loc[(1.0, "vfilc"), ["f_res_min", "f_res_max", "successes"]].tolist() == [
        0.96,
        0.96,
        1,
    ]
    assert np.isnan(c.loc[(1.2, "vfilc"), "f_res_min"]) and c.loc[(1.2, "vfilc"), "successes"] == 0
    ok = curve[curve.successes > 0]
    assert (ok.f_res_min <= ok.f_res_mean + 1e-12).all()
    assert (ok.f_res_mean <= ok.f_res_max + 1e-12).all()


def test_the_curve_on_a_grid_keeps_its_means_inside_its_bars():
    grid = extrapolation_grid(_linear_plant(0.8, 0.05, 0.02, 4), GRID, 3, 3)
    _, curve = extrapolation_curves({"mixing": grid, "shaking": grid})
    assert list(dict.fromkeys(curve.task)) == ["mixing", "shaking"]
    assert (curve.f_res_min <= curve.f_res_mean + 1e-12).all()
    assert (curve.f_res_mean <= curve.f_res_max + 1e-12).all()
    assert (curve.f_res_max - curve.f_res_min > 0).all()  # three noisy trials each


def test_the_curve_figure_draws_lowest_to_highest_hollow_singles_and_n():
    from vfilc.book.plots import plot_extrapolation_curve

    attempts, curve = extrapolation_curves({"wiping": _hand_attempts()})
    fig, ax = plt.subplots()
    plot_extrapolation_curve(ax, curve, band=(0.6, 0.9), speed_limit=speed_limit_at(attempts))
    from matplotlib.collections import LineCollection

    lines = [c for c in ax.collections if isinstance(c, LineCollection)]
    bars = [seg for c in lines for seg in c.get_segments() if seg.ndim == 2]  # none at n = 0
    spans = sorted((round(float(s[:, 1].min()), 6), round(float(s[:, 1].max()), 6)) for s in bars)
    # non-VFIL 0.70-0.75 and 0.85; VFIL 0.80-0.90 and 0.88; VFILC 0.96 (one trial)
    assert spans == [(0.7, 0.75), (0.8, 0.9), (0.85, 0.85), (0.88, 0.88), (0.96, 0.96)]
    hollow = [ln for ln in ax.get_lines() if ln.get_markerfacecolor() == "white"]
    assert sorted(len(ln.get_xdata()) for ln in hollow) == [1, 1, 1]  # 0.85, 0.88, 0.96
    assert [t.get_text() for t in ax.texts] == ["1", "1", "1"]
    red = [ln for ln in ax.get_lines() if ln.get_color() == "red"]
    assert len(red) == 1 and list(red[0].get_xdata()) == [1.0, 1.0]
    plt.close(fig)
    with pytest.raises(ValueError, match="f_res_min"):
        plot_extrapolation_curve(plt.subplots()[1], extrapolation_summary(_hand_attempts()))
    plt.close("all")


def test_the_curve_caption_says_what_is_drawn_and_counts_it():
    attempts, curve = extrapolation_curves({"wiping": _hand_attempts()})
    cap = curve_caption(curve, attempts, 2)
    assert "VFILC's iteration 2" in cap and "(wiping 2 commands)" in cap
    assert "bars from the lowest to the highest trial" in cap
    assert (
        "each point the mean over the trials that succeeded at its command and stage, of the 2 "
        "trials its setting ran; 3 of the 5 points rest on fewer, their number beside them, "
        "and 3 on a single trial, drawn hollow and without a bar"
    ) in cap
    assert (
        "no point is drawn where no trial succeeded at a stage and command (1 of the 6: 1 where "
        "every attempt failed, a success rate of 0 below)"
    ) in cap
    assert (
        "a red dashed line marks the lowest command at which an attempt, at any iteration, hit "
        in cap
    )
    assert "(wiping 1 Hz)" in cap
    assert "trial(s)" not in cap and "std" not in cap
    assert "no counterpart in the paper" in cap
    # a stage no trial reached has no success rate either, and the caption says so
    att = _hand_attempts()
    att = att[~((att.f_cmd == 1.2) & (att.method == "vfilc") & (att.iteration == 2))]
    assert (
        "(1 of the 6: 1 that no trial reached, every trial having stopped at an earlier "
        "iteration, with no success rate either)"
    ) in curve_caption(*extrapolation_curves({"wiping": att})[::-1], 2)
    # no speed-limit failure: no red line is promised
    att = _hand_attempts().replace({"failure": {"speed_limit": "not_measurable"}})
    cap = curve_caption(*extrapolation_curves({"wiping": att})[::-1], 2)
    assert "red" not in cap and "no attempt hit the speed limit" in cap


def test_the_curve_figure_writes_the_counts_its_caption_states():
    from vfilc.book.checks import caption_number_problems
    from vfilc.book.plots import note, plot_extrapolation_curve, plot_success_rate

    attempts, curve = extrapolation_curves({"wiping": _hand_attempts()})
    assert curve_note(curve) == (
        "5 points; 3 on fewer trials than their setting's 2 (n beside them); 3 on a single "
        "trial (hollow); none at 1 of the 6 stages and commands (1 all failed, 0 not reached)"
    )
    fig, (top, bottom) = plt.subplots(2, 1)
    limit = speed_limit_at(attempts)
    plot_extrapolation_curve(top, curve, band=(0.6, 0.9), speed_limit=limit)
    plot_success_rate(bottom, curve)
    caption = curve_caption(curve, attempts, 2)
    assert "6 is not shown by the figure" in caption_number_problems(fig, caption)
    note(fig, curve_note(curve))
    assert caption_number_problems(fig, caption) == []
    plt.close(fig)


def test_the_stability_map_note_counts_each_tasks_points_as_its_caption():
    points = pd.DataFrame(
        {"task": ["wiping", "wiping", "wiping", "mixing"], "slope": [0.5, np.nan, 1.9, 0.3],
         "f_cmd": [1.0, 2.0, 3.0, 1.0]}
    )  # fmt: skip
    curve = pd.DataFrame({"task": ["wiping"] * 4 + ["mixing"] * 3, "f_cmd": [1, 2, 3, 4, 1, 2, 3]})
    cap = stability_map_caption(points, (0.02, 1.6), curve, "basic")
    assert "(wiping 2 of its 4 commands; mixing 1 of its 3 commands)" in cap
    assert "Outside the slope axis (0.02 to 1.6), drawn as an arrow head at its edge: " \
        "wiping 3 Hz at s = 1.90." in cap  # fmt: skip
    note = stability_map_note(points, (0.02, 1.6), curve)
    assert note == "commands with a slope: wiping 2 of 4, mixing 1 of 3; 1 off the slope axis"
    inside = points[points.slope < 1.6]
    assert stability_map_note(inside, (0.02, 1.6), curve) == (
        "commands with a slope: wiping 1 of 4, mixing 1 of 3"
    )


def test_the_speed_limit_line_counts_every_attempt_not_only_the_drawn_iterations():
    """A VFILC trial that hits the speed limit in a middle iteration, neither its first nor its
    last, shows in no curve's failures, yet the limit was hit at that command."""
    rows = [
        # f_cmd, method, trial, iteration, attempt, failure
        (1.0, "vfilc", 0, 1, 0, ""),
        (1.0, "vfilc", 0, 2, 0, ""),
        (1.0, "vfilc", 0, 3, 0, ""),
        (1.2, "vfilc", 0, 1, 0, ""),
        (1.2, "vfilc", 0, 2, 0, "speed_limit"),
        (1.2, "vfilc", 0, 2, 1, ""),
        (1.2, "vfilc", 0, 3, 0, ""),
        (1.4, "non_vfil", 0, 1, 0, "speed_limit"),
    ]
    att = pd.DataFrame(
        [
            {
                "f_cmd": f,
                "method": m,
                "trial": t,
                "iteration": i,
                "attempt": a,
                "n_iterations": 3 if m == "vfilc" else 1,
                "f_ref": f,
                "f_res": 0.9 * f,
                "success": not fail,
                "failure": fail,
            }
            for f, m, t, i, a, fail in rows
        ]
    )
    attempts, curve = extrapolation_curves({"mixing": att})
    drawn = curve[curve.f_cmd == 1.2]
    assert not drawn.failures.str.contains("speed_limit").any()  # in no curve's failures
    assert speed_limit_at(attempts) == 1.2
    assert speed_limit_at(attempts[attempts.f_cmd == 1.0]) == np.inf
    assert "(mixing 1.2 Hz)" in curve_caption(curve, attempts, 3)


def test_the_curve_is_every_tasks_summary_with_its_task():
    att = _hand_attempts()
    attempts, curve = extrapolation_curves({"wiping": att, "mixing": att})
    assert attempts.task.tolist() == ["wiping"] * len(att) + ["mixing"] * len(att)
    summary = extrapolation_summary(att)
    for task in ("wiping", "mixing"):
        got = curve[curve.task == task][summary.columns].reset_index(drop=True)
        pd.testing.assert_frame_equal(got, summary)
    with pytest.raises(ConfigError):
        extrapolation_curves({})


def test_following_lines_name_the_range_and_the_failures():
    _, curve = extrapolation_curves({"wiping": _hand_attempts()})
    lines = following_lines(curve).splitlines()
    assert len(lines) == 3
    # VFILC's 0.96 at 1.0 Hz is within 5 %: the only command it follows
    assert lines[2] == (
        "* **wiping, VFILC** follows the command within 5 % at 1 Hz (its longest run of "
        "neighbouring commands), at 1 of 2 commands in all; failed attempts at this stage: "
        "{term}`speed_limit` 1, {term}`not_measurable` 1."
    )  # each kind links to the glossary
    assert lines[0].startswith("* **wiping, non-VFIL** follows the command within 5 % at no")


def test_following_lines_say_where_no_trial_reached_the_stage():
    """At 1.2 Hz both VFILC trials stop in iteration 1: the last stage has no attempt there,
    and the line says so instead of counting no failure."""
    att = _hand_attempts()
    att = att[~((att.f_cmd == 1.2) & (att.method == "vfilc") & (att.iteration == 2))]
    att.loc[(att.f_cmd == 1.2) & (att.method == "vfilc"), ["f_res", "success", "failure"]] = [
        np.nan, False, "not_measurable"
    ]  # fmt: skip
    attempts, curve = extrapolation_curves({"wiping": att})
    last = following_lines(curve).splitlines()[2]
    assert last.endswith(
        "failed attempts at this stage: {term}`speed_limit` 1; at 1.2 Hz no trial reached this "
        "stage (each stopped at an earlier iteration)."
    ), last
    # with the attempts, the failures that stopped the trials there are named
    last = following_lines(curve, attempts).splitlines()[2]
    assert last.endswith(
        "at 1.2 Hz no trial reached this stage; the failures that stopped them at earlier "
        "iterations: 1.2 Hz: {term}`not_measurable` 2."
    ), last


def test_stacked_tables_and_their_trial_counts():
    a = pd.DataFrame({"x": [1, 2]})
    a.attrs.update(trials_run=2, trials_reused=3)
    b = pd.DataFrame({"x": [3]})
    b.attrs.update(trials_run=0, trials_reused=4)
    assert stacked({"wiping": a, "shaking": b}).x.tolist() == [1, 2, 3]
    assert trial_counts({"wiping": a, "shaking": b}) == (2, 7)
    with pytest.raises(ConfigError):
        stacked({})


# --- per-cycle ILC -----------------------------------------------------------------------


def test_per_cycle_runs_at_each_tasks_extrapolated_command():
    assert per_cycle_commands() == {"wiping": 1.4, "shaking": 2.0}


def _cycles(law_rows):
    return pd.DataFrame(
        [
            {
                "task": "wiping",
                "condition": "h10cm",
                "trial": t,
                "iteration": 1,
                "attempt": 0,
                "cycle": k,
                "t": 0.5 * k,
                "f_cmd": 1.4,
                "f_cycle": f,
                "kind": "cycle",
            }
            for t, k, f in law_rows
        ]
    )


def test_cycle_errors_number_the_cycles_of_each_trial():
    d = cycle_errors(_cycles([(1, 2, 1.3), (0, 1, 1.0), (1, 1, 1.2), (0, 2, 1.1)]), ["cycle"])
    got = d.sort_values(["trial", "n"])[["trial", "n", "abs_error"]].round(6).values.tolist()
    assert got == [[0, 1, 0.4], [0, 2, 0.3], [1, 1, 0.2], [1, 2, 0.1]]


def test_cycle_error_curves_keep_cycles_that_half_the_trials_reached():
    # four trials of two cycles; trial 0 runs a third: n = 3 rests on 1 of 4, dropped
    rows = [(t, k, 1.4 - 0.1 * (t + 1) / k) for t in range(4) for k in (1, 2)] + [(0, 3, 1.4)]
    per_it = _cycles(rows)
    per_cycle = _cycles([(0, 1, 1.2), (0, 2, 1.3)])
    curves = cycle_error_curves(per_cycle, per_it, ["wiping", "shaking"])
    st = curves["wiping"][LAWS[0]]
    assert st.index.tolist() == [1, 2] and st["count"].tolist() == [4, 4]
    np.testing.assert_allclose(st["mean"], [0.25, 0.125])  # mean of 0.1..0.4, then halves
    np.testing.assert_allclose(curves["wiping"][LAWS[1]]["mean"], [0.2, 0.1])
    assert curves["shaking"][LAWS[0]].empty and curves["shaking"][LAWS[1]].empty


def test_protocol_cycles_read_the_counterparts_saved_trajectories(tmp_path):
    t = np.arange(0, 12.0, 0.002)
    q = 0.2 * np.sin(2 * np.pi * 1.25 * t)
    folder = tmp_path / "trajectories" / "shaking"
    folder.mkdir(parents=True)
    rows = []
    for gain_set, trial in (("basic", 0), ("basic", 1), ("large_kp", 0), ("basic", 2)):
        rows.append(
            {
                "method": "vfilc",
                "gain_set": gain_set,
                "f_cmd": 2.0,
                "trial": trial,
                "condition": "water10ml",
                "iteration": 1,
                "attempt": 0,
                "success": True,
            }
        )
    for trial in (0, 1):  # only the basic trials below n_trials have (and need) a file
        name = f"shaking_vfilc_water10ml_2Hz_basic_t{trial}"
        pd.DataFrame({"iteration": 1, "attempt": 0, "t": t, "follower_j7_q": q}).to_parquet(
            folder / f"{name}.parquet"
        )
    got = protocol_cycles({"shaking": pd.DataFrame(rows)}, {"shaking": 2.0}, 2, root=tmp_path)
    assert sorted(got.trial.unique()) == [0, 1]
    assert set(got.task) == {"shaking"} and set(got.condition) == {"water10ml"}
    np.testing.assert_allclose(got.f_cycle, 1.25, atol=0.01)
    with pytest.raises(ConfigError, match="no saved trajectory"):
        protocol_cycles({"shaking": pd.DataFrame(rows)}, {"shaking": 1.0}, 2, root=tmp_path)


def test_per_cycle_summary_sets_the_two_laws_side_by_side():
    proto = pd.DataFrame(
        [
            {
                "method": "vfilc",
                "gain_set": g,
                "f_cmd": 1.4,
                "trial": t,
                "iteration": i,
                "condition": "h10cm",
                "f_res": f,
                "success": ok,
                "failure": "" if ok else "grasp_lost",
            }
            for g, t, i, f, ok in [
                ("basic", 0, 1, 1.0, True),
                ("basic", 0, 2, 1.2, True),
                ("basic", 0, 3, 1.3, True),
                ("basic", 1, 1, 1.2, True),
                ("basic", 1, 2, 0.0, False),
                ("basic", 5, 1, 1.4, True),
                ("large_kd", 0, 1, 1.4, True),
            ]
        ]
    )
    att = pd.DataFrame(
        [
            {
                "task": "wiping",
                "kind": "attempt",
                "condition": "h10cm",
                "f_cmd": 1.4,
                "trial": t,
                "iteration": i,
                "f_res": f,
                "success": ok,
                "failure": "" if ok else "speed_limit",
            }
            for t, i, f, ok in [(0, 1, 1.3, True), (0, 2, 1.35, True), (1, 1, 0.0, False)]
        ]
    )
    s = per_cycle_summary(att, {"wiping": proto}, {"wiping": 1.4}, 2, 2)
    assert s.law.tolist() == list(LAWS) and s.attempts.tolist() == [4, 3]
    r = s.set_index("law")
    assert r.loc[LAWS[0], "success rate (%)"] == 75.0
    assert r.loc[LAWS[0], "|f_cmd - f_res| iteration 1"] == pytest.approx(0.3)  # 0.4, 0.2
    assert r.loc[LAWS[0], "|f_cmd - f_res| iteration 2"] == pytest.approx(0.2)
    assert r.loc[LAWS[1], "|f_cmd - f_res| iteration 1"] == pytest.approx(0.1)
    assert r.loc[LAWS[0], "failures"] == "grasp_lost 1"
    assert r.loc[LAWS[1], "failures"] == "speed_limit 1"
    assert r.loc[LAWS[1], "|f_cmd - f_res| iteration 2"] == pytest.approx(0.05)
    assert r["successes at iteration 2"].tolist() == [1, 1]
    assert per_cycle_lines(s) == (
        "* **wiping, h10cm**: in iteration 1 the per-cycle law's real frequency erred by 0.100 Hz "
        "against 0.300 Hz for equation 1's (means over 1 and 2 successful attempts, of trials "
        "that need not be the same); in iteration 2 by 0.050 Hz against 0.200 Hz (over 1 and "
        "1). Success rates 67 % per cycle and 75 % per iteration; failures: per-cycle "
        "{term}`speed_limit` 1, per-iteration {term}`grasp_lost` 1."
    )
    assert r["successes at iteration 1"].tolist() == [2, 1]
    # a law whose first iteration never succeeded has no error: said so, never "nan Hz"
    failed = att.assign(success=False, failure="speed_limit")
    s = per_cycle_summary(failed, {"wiping": proto}, {"wiping": 1.4}, 2, 2)
    assert per_cycle_lines(s) == (
        "* **wiping, h10cm**: in iteration 1 no per-cycle attempt succeeded, and equation 1 "
        "erred by 0.300 Hz; in iteration 2 no per-cycle attempt succeeded, and equation 1 "
        "erred by 0.200 Hz. Success rates 0 % per cycle and 75 % per iteration; "
        "failures: per-cycle {term}`speed_limit` 3, per-iteration {term}`grasp_lost` 1."
    )


# --- the D filter ------------------------------------------------------------------------


def _protocol_rows(s: float, b: float, gain_sets, d_filter=None) -> list[dict]:
    make = _linear_plant(s, b, 0.002, 7)
    rows = []
    for g in gain_sets:
        for trial in range(3):
            plant = make(g, 1.0, trial)
            for at in run_ilc(plant, 1.0, GAIN_SETS[g], 8, d_filter=d_filter):
                rows.append(
                    {
                        "method": "vfilc",
                        "gain_set": g,
                        "f_cmd": 1.0,
                        "condition": "h10cm",
                        "trial": trial,
                        **at.row(),
                    }
                )
    return rows


def test_d_filter_summary_predicts_with_and_without_the_filter_by_hand():
    s, b, a = 0.8, 0.1, 0.6
    wiping = pd.DataFrame(_protocol_rows(s, b, GAIN_SETS))
    filtered = pd.DataFrame(_protocol_rows(s, b, ["large_kd"], d_filter=a))
    trials = d_filter_trials(wiping, filtered, a)
    assert trials.groupby("filter").size().to_dict() == {"a = 0.6": 24, "off": 24}
    summary = d_filter_summary(trials, wiping, a).set_index("D filter")
    assert summary.index.tolist() == ["off", "a = 0.6"]
    slope = summary.slope.iloc[0]
    assert (summary.slope == slope).all() and abs(slope - s) < 0.05
    kd = GAIN_SETS["large_kd"]
    assert summary.loc["off", "rho"] == pytest.approx(_rho_by_hand(kd, slope), abs=1e-9)
    assert summary.loc["a = 0.6", "rho"] == pytest.approx(_rho_by_hand(kd, slope, a), abs=1e-9)
    assert summary.loc["a = 0.6", "rho"] < summary.loc["off", "rho"]
    assert (summary["success rate (%)"] == 100).all()
    assert set(summary.predicted) <= {"converges", "uncertain", "diverges"}


def test_the_d_filter_lines_say_what_the_filter_changed_setting_by_setting():
    cols = ["f_cmd", "condition", "D filter", "slope", "rho", "predicted", "observed",
            "sign flips (%)", "late spread (Hz)", "success rate (%)"]  # fmt: skip
    summary = pd.DataFrame(
        [
            (0.6, "h10cm", "off", 0.99, 1.387, "diverges", "diverging", 100.0, 0.003, 55.0),
            (1.4, "h10cm", "off", 0.12, 0.941, "converges", "not_settled", 0.0, np.nan, 40.0),
            (0.6, "h10cm", "a = 0.6", 0.99, 0.712, "converges", "converged", 50.0, 0.002, 100.0),
            (1.4, "h10cm", "a = 0.6", 0.12, 0.941, "converges", "diverging", np.nan, 0.3, 40.0),
        ],
        columns=cols,
    )
    text = d_filter_lines(summary)
    assert "- 0.6 Hz, h10cm: rho 1.39 → 0.71 (predicted diverges → converges); observed " \
        "diverging → converged; sign flips 100 → 50 %; success 55 → 100 %." in text  # fmt: skip
    assert "- 1.4 Hz, h10cm: rho 0.94 → 0.94 (predicted converges → converges); observed " \
        "not settled → diverging; sign flips 0 → n/a %; success 40 → 40 %." in text  # fmt: skip
    assert "at 1 of the 1 settings predicted to diverge without it" in text
    assert "to *converged* at 1 of the 1 settings observed so." in text
    assert "(a = 0.6)" in text
    only_off = summary[summary["D filter"] == "off"]
    assert d_filter_lines(only_off).startswith("The filtered trials and the protocol's share no")


def test_the_stability_maps_caption_counts_what_it_draws():
    """Two wiping commands, one without a slope and one off the axis; one shaking command:
    the caption says how many of each task's commands are drawn, and which lie off the axis
    and where."""
    from vfilc.book.stability_map import stability_map_caption

    pts = pd.DataFrame({"task": ["wiping", "wiping", "wiping", "shaking"],
                        "f_cmd": [0.6, 1.0, 1.4, 2.0],
                        "slope": [0.5, np.nan, -0.3, 0.8]})  # fmt: skip
    curve = pd.DataFrame({"task": ["wiping"] * 8 + ["shaking"],
                          "f_cmd": [0.3, 0.3, 0.6, 0.6, 1.0, 1.0, 1.4, 1.4, 2.0]})  # fmt: skip
    text = stability_map_caption(pts, (0.02, 1.6), curve, "basic")
    assert "(wiping 2 of its 4 commands; shaking 1 of its 1 command)" in text
    assert "drawn at their true coordinates, c = 1 and that slope" in text
    assert "Outside the slope axis (0.02 to 1.6), drawn as an arrow head at its edge: " \
        "wiping 1.4 Hz at s = -0.30." in text  # fmt: skip
    assert "On the basic panel" in text


def test_operating_points_are_drawn_at_c_1_and_off_axis_ones_at_the_edge():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from vfilc.book.plots import plot_operating_points

    pts = pd.DataFrame({"task": ["wiping", "wiping", "mixing"], "slope": [0.5, -0.3, 0.9],
                        "slope_se": [0.05, 0.1, 0.02],
                        "observed": ["converged", "not_settled", "diverging"]})  # fmt: skip
    fig, (a, b) = plt.subplots(1, 2)
    plot_operating_points(a, pts, s_range=(0.02, 1.6))
    plot_operating_points(b, pts, observed=False, s_range=(0.02, 1.6))
    for ax in (a, b):
        marks = [ln for ln in ax.lines if len(ln.get_xdata()) and ln.get_linestyle() == "None"]
        ys = {float(y) for ln in marks for y in ln.get_ydata()}
        assert ys == {1.0}  # every point at its true c
        xs = sorted(float(x) for ln in marks for x in ln.get_xdata())
        assert xs == [0.02, 0.5, 0.9]  # the off-axis slope at the axis' edge
        assert any(t.get_text() == "wiping s = -0.30" for t in ax.texts)
    faces = {ln.get_marker(): ln.get_markerfacecolor() for ln in a.lines if ln.get_marker() in "os"}
    assert faces["o"] != "none" and faces["s"] == "none"  # converged filled, diverging open
    assert {ln.get_marker() for ln in b.lines if ln.get_linestyle() == "None"} >= {"x", "<"}
    plt.close(fig)


# --- the two slopes ------------------------------------------------------------------------


def _slope_case(protocol_res):
    """A curve on h10cm whose VFIL response is 0.5 f + 0.2 (two trials per grid command, the
    trials at 1.0 Hz settling at 1.2 Hz), and a protocol at 1.0 Hz with references 1.0 to
    1.3 Hz answered by ``protocol_res``."""
    grid = [0.8, 1.0, 1.2, 1.4]
    rows = []
    for f in grid:
        for trial in (0, 1):
            rows.append((f, trial, 1, f, 0.5 * f + 0.2))
            rows.append((f, trial, 2, 1.2 if f == 1.0 else f, 0.5 * f + 0.2))
    curve = pd.DataFrame(rows, columns=["f_cmd", "trial", "iteration", "f_ref", "f_res"])
    curve = curve.assign(task="wiping", method="vfilc", condition="h10cm", success=True)
    prot = pd.DataFrame({"f_ref": [1.0, 1.1, 1.2, 1.3], "f_res": protocol_res})
    prot = prot.assign(f_cmd=1.0, method="vfilc", condition="h10cm", success=True)
    other = prot.assign(condition="h15cm")  # not the curve's condition: left out
    return curve, {"wiping": pd.concat([prot, other], ignore_index=True)}


def test_the_two_slopes_side_by_side_by_hand():
    from vfilc.book.stability_map import slope_comparison, slope_lines

    curve, protocol = _slope_case([0.70, 0.76, 0.80, 0.86])
    (r,) = slope_comparison(curve, protocol).itertuples()
    # protocol: Sxy = 0.026, Sxx = 0.05 -> 0.52; residuals -.002, .006, -.006, .002 -> se
    # sqrt(80e-6 / 2 / 0.05) = 0.0283.  Curve: exactly 0.5 over 1.0-1.4 (nearest 1.2).
    assert (r.task, r.f_cmd, r.condition, r.n_protocol) == ("wiping", 1.0, "h10cm", 4)
    assert r.slope_protocol == pytest.approx(0.52) and r.se_protocol == pytest.approx(
        0.02828, abs=1e-5
    )
    assert (r.ref_lo, r.ref_hi) == (1.0, 1.3)
    assert r.slope_curve == pytest.approx(0.5) and r.se_curve == pytest.approx(0.0, abs=1e-12)
    assert (r.cmd_lo, r.cmd_hi) == (1.0, 1.4)
    # the curve over the protocol's span 1.0-1.3: the commands 1.0 and 1.2, two trials each
    assert r.slope_curve_span == pytest.approx(0.5)
    assert r.agree is True and r.no_curve_slope == ""
    text = slope_lines(slope_comparison(curve, protocol))
    assert "task chapter 0.520 ± 0.028 over references 1.00–1.30 Hz (4 attempts)" in text
    assert "this chapter 0.50 (the points on a line) over commands 1–1.4 Hz" in text
    assert "(within two standard errors of their difference)" in text
    assert "Where both exist (1 of 1 commands), they agree within two standard errors at 1." in text

    # a protocol whose response has twice the curve's slope, exactly: apart
    curve, protocol = _slope_case([0.70, 0.80, 0.90, 1.00])
    (r,) = slope_comparison(curve, protocol).itertuples()
    assert r.slope_protocol == pytest.approx(1.0) and r.agree is False
    assert "apart by more than two standard errors" in slope_lines(
        slope_comparison(curve, protocol)
    )


def test_a_command_whose_first_iteration_failed_says_why_it_has_no_curve_slope():
    from vfilc.book.stability_map import slope_comparison, slope_lines

    curve, protocol = _slope_case([0.70, 0.76, 0.80, 0.86])
    curve.loc[curve.f_cmd == 1.0, "success"] = False
    (r,) = slope_comparison(curve, protocol).itertuples()
    assert np.isnan(r.slope_curve) and not isinstance(r.agree, bool)
    assert r.no_curve_slope == "VFIL's first iteration on the curve failed there"
    assert "At no command do both exist." in slope_lines(slope_comparison(curve, protocol))
