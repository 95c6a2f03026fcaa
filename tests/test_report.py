"""What the task chapters say about their runs (vfilc.book.report), on a stand-in with a known
slope.

A linear plant f_res = s f_ref + b (plus noise) run through equation 1 for each gain set
gives a results table like the protocol's.  The measured slope recovers s; the prediction
matches the spectral radius of the ILC chapter's recursion at s; the observation converges
where the recursion does (s = 0.7) and does not where it diverges (s = 1.2 for the basic
gains); the error table pairs the first and last iterations per trial.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from vfilc.book.report import convergence_table, error_table, failure_table, reach_table
from vfilc.ilc.law import run_ilc, spectral_radius


def _table(slope: float, gains=("basic", "large_kd"), n_iter=10, trials=3, noise=0.005):
    rows = []
    for g in gains:
        for trial in range(trials):
            rng = np.random.default_rng([trial, len(g)])
            f_cmd, b = 1.0, 1.0 - slope * 1.1  # f_res = f_cmd at f_ref = 1.1

            def plant(f_ref, i, a, rng=rng, b=b):
                return slope * f_ref + b + rng.normal(0, noise), ""

            for at in run_ilc(plant, f_cmd, g, n_iter):
                rows.append({"method": "vfilc", "condition": "c", "f_cmd": f_cmd,
                             "gain_set": g, "trial": trial, "n_iterations": n_iter,
                             **at.row()})  # fmt: skip
        rows.append({"method": "non_vfil", "condition": "c", "f_cmd": 1.0, "gain_set": "none",
                     "trial": 0, "n_iterations": 1, "attempt": 0, "iteration": 1,
                     "f_ref": 1.0, "f_res": 0.7, "success": True, "failure": ""})  # fmt: skip
    return pd.DataFrame(rows)


def test_measured_slope_and_prediction_follow_the_recursion():
    t = _table(0.7)
    c = convergence_table(t, "wiping").set_index("gain_set")
    for g in ("basic", "large_kd"):
        assert c.loc[g, "slope"] == pytest.approx(0.7, abs=4 * c.loc[g, "slope_se"] + 0.02)
        assert c.loc[g, "rho"] == pytest.approx(spectral_radius(g, c.loc[g, "slope"]))
    assert c.loc["basic", "predicted"] == "converges"
    assert c.loc["basic", "observed"] == "converged"


def test_a_slope_past_the_limit_is_predicted_and_seen_not_to_converge():
    t = _table(1.2, gains=("basic",), noise=0.002)
    c = convergence_table(t, "wiping").iloc[0]
    assert spectral_radius("basic", 1.2) > 1.0
    assert c.predicted in ("diverges", "uncertain")
    assert c.observed in ("diverging", "oscillating")
    assert c["sign flips"] > 0.5


def test_error_table_is_paired_and_failures_are_counted():
    t = _table(0.7)
    t.loc[(t.gain_set == "basic") & (t.trial == 2), "success"] = False  # trial 2 never ends
    t.loc[(t.gain_set == "basic") & (t.trial == 2), "failure"] = "speed_limit"
    e = error_table(t).set_index("gain_set")
    assert e.loc["basic", "paired trials"] == 2 and e.loc["basic", "trials"] == 3
    assert e.loc["basic", "|e| last iteration"] < e.loc["basic", "|e| iteration 1"]
    assert e.loc["basic", "|e| non-VFIL"] == pytest.approx(0.3)
    r = reach_table(t).set_index("gain_set")
    assert r.loc["basic", "reached last iteration"] == 2
    assert r.loc["basic", "stopped on a reference"] == 0
    f = failure_table(t)
    vf = f[f.method == "vfilc"].iloc[0]
    assert vf.failures == "speed_limit 10"


def test_findings_state_the_computed_numbers():
    from vfilc.book.report import findings

    t = _table(0.7)
    text = findings("wiping", t)
    e = error_table(t).set_index("gain_set").loc["basic"]
    assert f"{e['|e| iteration 1']:.3f} Hz" in text and f"{e['|e| last iteration']:.3f} Hz" in text
    assert "Every VFILC trial reached its last iteration" in text
    assert "large_kd" in text
    # each verdict says what it rests on: 3 trials of 10 iterations, windows of 3
    assert "observed (over 3 trials, the first 3 iterations against the last 3): " in text
    # basic trial 1 stops: one on retries, or unrun on a reference that is not positive
    t = t[~((t.gain_set == "basic") & (t.trial == 1) & (t.iteration > 1))].copy()
    t.loc[(t.gain_set == "basic") & (t.trial == 1), "complete"] = False
    cut = (t.gain_set == "basic") & (t.trial == 1) & (t.iteration == 1)
    retry = t.copy()
    retry.loc[cut, ["success", "failure"]] = [False, "speed_limit"]
    f = retry.f_cmd.iloc[0]
    c = retry.condition.iloc[0]
    assert f"Not every trial reached its last iteration: {f:g} Hz {c} basic: 2 of 3 " \
        "(1 ran out of retries)." in findings("wiping", retry)  # fmt: skip
    # its verdict rests on the 2 trials with a successful iteration, not on the 3 run
    line = next(x for x in findings("wiping", retry).splitlines() if f"{c}, basic: slope" in x)
    assert "observed (over 2 trials, " in line
    unrun = t.copy()
    unrun.loc[cut, ["success", "failure"]] = [False, "reference_not_positive"]
    assert "basic: 2 of 3 (1 stopped on a reference that was not positive)" in findings(
        "wiping", unrun
    )


def test_a_plant_that_slows_past_its_peak_is_seen_to_diverge():
    """Like the full plant's 1.4 Hz wipe: past its fastest motion the response breaks up,
    equation 1 winds up and the error grows and swings.  The noise that bounds "converged" is
    f_res's spread at one reference (the first iterations), not the residual of a line
    through a curve."""
    rows = []
    for trial in range(4):
        rng = np.random.default_rng(trial)

        def plant(f_ref, i, a, rng=rng):
            if f_ref < 1.5:  # up to its fastest motion the plant is a steady 1.1 Hz
                return 1.1 + rng.normal(0, 0.01), ""
            # past it the motion breaks up: a stalled stroke or a fast jitter in the air
            return (1.9 if (7 * f_ref) % 1.0 > 0.5 else 0.6) + rng.normal(0, 0.01), ""

        for at in run_ilc(plant, 1.4, "basic", 10):
            rows.append({"method": "vfilc", "condition": "c", "f_cmd": 1.4, "gain_set": "basic",
                         "trial": trial, "n_iterations": 10, **at.row()})  # fmt: skip
    c = convergence_table(pd.DataFrame(rows), "wiping").iloc[0]
    assert c.observed == "diverging", c
    assert c["late RMS error"] > 0.3


def test_departures_list_what_is_off_the_paper_and_what_explains_it():
    from vfilc.book.report import departures

    rows = []
    for trial in range(3):
        rng = np.random.default_rng(trial)

        def plant(f_ref, i, a, rng=rng):  # fastest at f_ref 1.6, slower past it
            return 1.2 - 0.8 * abs(f_ref - 1.6) + rng.normal(0, 0.005), ""

        for at in run_ilc(plant, 1.4, "basic", 8):
            rows.append({"method": "vfilc", "condition": "h10cm", "f_cmd": 1.4,
                         "gain_set": "basic", "trial": trial, **at.row()})  # fmt: skip
    table = pd.DataFrame(rows)
    cmp = pd.DataFrame(
        [
            {"task": "wiping", "setting": "s", "metric": "far", "paper": 0.1, "ours": 0.5,
             "unit": "Hz", "basis": "b1"},
            {"task": "wiping", "setting": "s", "metric": "near", "paper": 80.0, "ours": 79.0,
             "unit": "%", "basis": "b2"},
        ]
    )  # fmt: skip
    text = departures("wiping", cmp, table)
    assert "s, far: paper 0.1 Hz, ours 0.5 Hz (b1)" in text and "near" not in text
    top = table[table.success].f_res.max()
    assert f"the fastest moved at {top:.3f} Hz" in text
    assert "past its fastest motion the plant slows" in text


def _cmp(*rows):
    keys = ("setting", "metric", "paper", "ours", "unit")
    return pd.DataFrame([{"task": "wiping", **dict(zip(keys, r, strict=True)),
                          "basis": f"b{i}"} for i, r in enumerate(rows)])  # fmt: skip


def test_rates_depart_by_points_and_the_rule_is_on_the_page():
    """A success rate of 73 % against 90 % is off by 17 points (within a quarter of 90, so the
    old relative rule kept it off the list); 85 % against 90 % is not; a reduction of 9 %
    against 5 % is within 10 points though nearly twice the paper's."""
    from vfilc.book.report import RATE_POINTS, departure_rule, departures

    assert RATE_POINTS == 10.0
    cmp = _cmp(("all VFILC", "low rate", 90.0, 73.0, "%"),
               ("all VFILC", "close rate", 90.0, 85.0, "%"),
               ("1.4 Hz", "small reduction", 5.0, 9.0, "%"),
               ("1.4 Hz", "error", 0.10, 0.12, "Hz"),
               ("1.4 Hz", "far error", 0.10, 0.20, "Hz"))  # fmt: skip
    text = departures("wiping", cmp, _table(0.7).assign(f_cmd=1.4))
    assert departure_rule() in text and "more than 10 points" in text
    assert "all VFILC, low rate: paper 90 %, ours 73 %, 17.0 points below (b0)" in text
    assert "close rate" not in text and "small reduction" not in text
    assert "1.4 Hz, error:" not in text and "far error: paper 0.1 Hz, ours 0.2 Hz" in text
    assert "2 of the task's 5 rows are listed; the other 3 lie within these bounds" in text


def test_a_count_before_n_successes_is_judged_as_a_rate_of_attempts():
    from vfilc.book.report import departures

    cmp = _cmp(("1.4 Hz VFILC", "speed limit before 400", 89.0, np.nan, "count"),
               ("0.6 Hz VFILC", "failed before 400", 0.0, np.nan, "count"))  # fmt: skip
    cmp["paper_rate"] = [100 * 89 / 489, 0.0]
    cmp["ours_rate"] = [0.0, 5.0]  # 0 speed-limit failures; 5 % failed at 0.6 Hz
    text = departures("wiping", cmp, _table(0.7).assign(f_cmd=1.4))
    assert (
        "1.4 Hz VFILC, speed limit before 400: paper 89, 18 % of its attempts; ours 0 % of our "
        "attempts, 18.2 points below (b0)" in text
    )
    assert "failed before 400" not in text  # 5 points: within the rule


def test_findings_show_the_all_trial_errors_beside_the_paired_ones():
    """Trial 2 never gets past iteration 1: the all-trial iteration-1 error is over 3 trials,
    the paired one over the 2 that reached the last iteration; both are printed, with n."""
    from vfilc.book.report import findings

    t = _table(0.7, gains=("basic",))
    drop = (t.gain_set == "basic") & (t.trial == 2) & (t.iteration > 1)
    t.loc[drop, "success"] = False
    t.loc[drop, "failure"] = "speed_limit"
    e = error_table(t).iloc[0]
    assert e["trials at iteration 1"] == 3 and e["trials at last iteration"] == 2
    assert e["paired trials"] == 2
    vf = t[(t.method == "vfilc") & t.success & (t.iteration == 1)]
    all1 = float((vf.f_cmd - vf.f_res).abs().mean())
    assert e["|e| iteration 1, all"] == pytest.approx(all1)
    assert e["|e| iteration 1"] != pytest.approx(all1)  # the paired figure differs
    text = findings("wiping", t)
    assert f"errs by {all1:.3f} Hz over 3 of 3 trials" in text
    assert f"paired over the 2 trials that reached both, {e['|e| iteration 1']:.3f} Hz" in text


def test_findings_say_when_no_trial_reached_the_last_iteration():
    """Every trial stops after iteration 1: the line says so, with no 'n/a' and no pairing
    over zero trials (the full run's 1.4 Hz h10cm, issue 19)."""
    from vfilc.book.report import findings

    t = _table(0.7, gains=("basic",))
    drop = (t.gain_set == "basic") & (t.iteration > 1)
    t.loc[drop, "success"] = False
    t.loc[drop, "failure"] = "speed_limit"
    text = findings("wiping", t)
    line = next(x for x in text.splitlines() if x.startswith("* **"))
    assert "no trial reached VFILC's iteration" in line
    assert "n/a" not in line and "paired over the 0" not in line


def test_grasp_failures_are_set_beside_the_successes_of_their_own_command():
    from vfilc.book.report import findings

    t = _table(0.7, gains=("basic",))
    fail = (t.method == "vfilc") & (t.f_cmd == t.f_cmd.max()) & (t.iteration == 2)
    t.loc[fail, "success"] = False
    t.loc[fail, "failure"] = "grasp_lost"
    f_cmd = float(t.f_cmd.max())
    ok = t[(t.method == "vfilc") & (t.f_cmd == f_cmd) & t.success.astype(bool)]
    text = findings("shaking", t)
    line = text.split("grasp-related failures, by command: ", 1)[1].split("\n")[0]
    assert line.startswith(f"at {f_cmd:g} Hz, {int(fail.sum())} (grasp_lost {int(fail.sum())})")
    assert f"the successful attempts there at {ok.f_ref.mean():.2f} Hz" in line
    assert "because" not in line and "speeds up" not in line


def test_an_upper_bound_of_the_paper_departs_only_when_ours_lies_above_it():
    """The paper's 0.05 Hz 'below' bound: ours at 0.008 Hz meets it and is not listed, ours
    at 0.07 Hz lies above it by more than the rule's share and is."""
    from vfilc.book.report import departures

    cmp = _cmp(("0.6 Hz", "mean abs frequency error (upper bound)", 0.05, 0.008, "Hz"),
               ("1.0 Hz", "mean abs frequency error (upper bound)", 0.05, 0.07, "Hz"),
               ("1.4 Hz", "error", 0.05, 0.008, "Hz"))  # fmt: skip
    text = departures("wiping", cmp, _table(0.7).assign(f_cmd=1.4))
    assert "0.6 Hz, mean abs" not in text
    assert "1.0 Hz, mean abs frequency error (upper bound): paper 0.05 Hz, ours 0.07 Hz" in text
    assert "1.4 Hz, error: paper 0.05 Hz, ours 0.008 Hz" in text  # not a bound: both ways


def test_pairing_over_one_trial_is_singular_and_small_errors_keep_a_digit():
    """Issue 19's template leaks: "paired over the 1 trials", "slope 0.27 ± 0.00"."""
    from vfilc.book.report import _plus_minus, findings

    t = _table(0.7, gains=("basic",))
    drop = (t.gain_set == "basic") & (t.trial > 0) & (t.iteration > 1)
    t.loc[drop, "success"] = False
    t.loc[drop, "failure"] = "speed_limit"
    text = findings("wiping", t)
    assert "paired over the 1 trial that reached both" in text
    assert "1 trials" not in text
    assert _plus_minus(0.27, 0.004) == "0.270 ± 0.004"
    assert _plus_minus(0.2712, 0.0004) == "0.2712 ± 0.0004"
    assert _plus_minus(0.27, 0.00001) == "0.2700 ± 0.0000"  # at most four decimals
    assert _plus_minus(0.7, 0.05) == "0.70 ± 0.05"
    assert _plus_minus(0.7, float("nan")) == "0.70 ± nan"


def test_departures_list_wiping_failures_of_other_kinds_the_paper_did_not_see():
    """The paper saw no failure of another kind than the speed limit in wiping; ours at the
    extrapolated command are listed, counted by kind, and the listed-row count stays that
    of the comparison table."""
    from vfilc.book.report import departures

    t = _table(0.7).assign(f_cmd=1.4)
    vf = t.index[t.method == "vfilc"]
    t.loc[vf[:3], ["success", "failure"]] = [False, "grasp_lost"]
    t.loc[vf[3:4], ["success", "failure"]] = [False, "speed_limit"]
    t.loc[vf[4:5], ["success", "failure"]] = [False, "no_round_trip_15s"]
    cmp = _cmp(("all VFILC", "low rate", 90.0, 73.0, "%"))
    text = departures("wiping", cmp, t)
    n = int((t.method == "vfilc").sum())
    assert (
        "failures other than {term}`speed_limit` ones, which the comparison table has no row "
        f"for: the paper observed none; ours 4 of {n} attempts, {100 * 4 / n:.0f} % (by kind: "
        "{term}`grasp_lost` 3, {term}`no_round_trip_15s` 1)." in text
    )
    assert "1 of the task's 1 rows are listed; one more line, last, compares a count" in text
    assert "VFILC's failed attempts at 1.4 Hz:" not in text  # counted once, in the list
    assert "failures other than" not in departures("wiping", cmp, _table(0.7).assign(f_cmd=1.4))
    assert "failures other than" not in departures("shaking", cmp.assign(task="shaking"), t)


def test_findings_place_the_trained_commands_failures_by_gain_set_and_reference():
    from vfilc.book.report import findings

    t = _table(0.7).assign(f_cmd=0.6)
    kd = t.index[(t.method == "vfilc") & (t.gain_set == "large_kd")]
    t.loc[kd[:2], ["success", "failure"]] = [False, "no_round_trip_15s"]
    t.loc[kd[:2], "f_ref"] = [0.2, 0.45]
    n_basic = int(((t.method == "vfilc") & (t.gain_set == "basic")).sum())
    text = findings("wiping", t)
    assert (
        f"VFILC's 2 failed attempts at the trained 0.6 Hz, per gain set (failed of "
        f"attempted): basic 0 of {n_basic}; large_kd 2 of {len(kd)}. Their references ran "
        "from 0.20 to 0.45 Hz; 1 of the 2 that ran a reference lay below the slowest "
        "demonstration (0.4 Hz)." in text
    )
    assert "at the trained" not in findings("wiping", _table(0.7).assign(f_cmd=0.6))


def test_a_failure_kind_in_prose_links_to_its_glossary_entry():
    from vfilc.book.report import failure_term, fmt_failures

    assert failure_term("speed_limit") == "{term}`speed_limit`"
    assert failure_term("unstable: bad qacc") == "{term}`unstable`: bad qacc"
    assert failure_term("") == "" and failure_term("n/a") == "n/a"
    kinds = ["grasp_lost", "speed_limit", "grasp_lost", ""]
    assert fmt_failures(kinds) == "grasp_lost 2, speed_limit 1"  # tables keep the codes
    assert fmt_failures(kinds, terms=True) == "{term}`grasp_lost` 2, {term}`speed_limit` 1"
    assert fmt_failures([], terms=True) == "none"


def test_an_attempt_far_above_the_command_is_said_to_have_pressed_in_wiping_only():
    """An attempt measured above twice the extrapolated command is explained by the criterion
    that passed it: in wiping, a round trip with the eraser pressed on the surface."""
    from vfilc.book.report import departures

    t = _table(0.7).assign(f_cmd=1.4)
    k = t.index[(t.method == "vfilc") & t.success.astype(bool)][0]
    t.loc[k, "f_res"] = 3.1
    cmp = _cmp(("all VFILC", "low rate", 90.0, 20.0, "%"))
    text = departures("wiping", cmp, t)
    assert "1 successful attempt was measured above 2.8 Hz (up to 3.10 Hz" in text
    assert (
        "periodic motion, with the eraser pressing the surface in at least 50 % of a round "
        "trip, and it is kept as measured; it came before its trial's last iteration" in text
    )
    text = departures("shaking", cmp.assign(task="shaking"), t.assign(f_cmd=2.0).replace(
        {"f_res": {3.1: 4.5}}))  # fmt: skip
    assert "measured above 4 Hz" in text and "eraser" not in text


def test_the_references_range_is_said_once():
    """When every reference at the command lies in [f, 2f], the line on the attempts there
    already gives their range; a reference past 2f makes the whole range a line of its own."""
    from vfilc.book.report import departures

    def table(refs):
        rows = [{"method": "vfilc", "condition": "c", "f_cmd": 1.4, "gain_set": "basic",
                 "trial": 0, "n_iterations": len(refs), "attempt": 0, "iteration": i + 1,
                 "f_ref": r, "f_res": 1.0 + 0.01 * i, "success": True, "failure": "",
                 "complete": True} for i, r in enumerate(refs)]  # fmt: skip
        return pd.DataFrame(rows)

    cmp = _cmp(("all VFILC", "low rate", 90.0, 73.0, "%"))
    text = departures("wiping", cmp, table([1.4, 1.8, 2.2]))
    assert "**What else the run shows there:**" in text
    assert "the 3 such attempts had references from 1.400 to 2.200 Hz" in text
    assert "ranged from" not in text
    text = departures("wiping", cmp, table([1.4, 1.8, 3.5]))
    assert "the 2 such attempts had references from 1.400 to 1.800 Hz" in text
    assert "The references the ILC asked for there ranged from 1.400 to 3.500 Hz." in text


def test_a_change_from_an_error_within_the_noise_is_given_in_hz():
    """0.001 to 0.007 Hz is '562 % larger' as a percentage; within three times a 0.004 Hz
    spread of f_res, the line gives the change in Hz instead."""
    from vfilc.book.report import _error_line

    r = pd.Series({"f_cmd": 1.0, "condition": "water10ml", "reduction (%)": -600.0,
                   "trials at iteration 1": 2, "trials at last iteration": 2, "trials": 2,
                   "last iteration": 4, "paired trials": 2, "|e| iteration 1": 0.001,
                   "|e| last iteration": 0.007, "|e| iteration 1, all": 0.001,
                   "|e| last iteration, all": 0.007, "non-VFIL trials": 2,
                   "|e| non-VFIL": 0.2})  # fmt: skip
    assert "the error 600 % larger" in _error_line(r)
    text = _error_line(r, noise=0.004)
    assert "a change of +0.006 Hz (plain VFIL's error is within three times the 0.004 Hz" in text
    assert "%" not in text.split("non-VFIL")[0].replace("within three times", "")
    assert "the error 600 % larger" in _error_line(r, noise=0.0001)  # far above the noise
