"""The extrapolation grid and the slope estimate, on stand-in plants with a known slope."""

import math

import numpy as np
import pandas as pd
import pytest

from vfilc.core.config import ConfigError
from vfilc.ilc.extrapolation import (
    estimate_slope,
    extrapolation_grid,
    extrapolation_summary,
    probe_slope,
)
from vfilc.ilc.law import ilc_references

S, B = 0.7, 0.3  # the stand-in's slope and intercept: f_res = S f_ref + B


def _factory(calls, noise=0.0, seed=0):
    """Linear plants with failures at known places.

    non-VFIL: trial 0 fails once ("grasp_failure") at its only iteration.
    VFILC: above 1.0 Hz the first attempt at iteration 3 hits the speed limit.
    """

    def make(method, f_cmd, trial):
        calls.append((method, f_cmd, trial))
        rng = np.random.default_rng([seed, int(f_cmd * 1000), trial])

        def plant(f_ref, i, a):
            if method == "non_vfil" and trial == 0 and a == 0:
                return None, "grasp_failure"
            if method == "vfilc" and f_cmd > 1.0 and i == 3 and a == 0:
                return None, "speed_limit"
            return S * f_ref + B + float(rng.normal(0.0, noise)), ""

        return plant

    return make


def test_grid_shape_success_rates_and_values():
    calls = []
    f_cmds, n_trials, n_it = (0.6, 1.0, 1.4), 3, 3
    att = extrapolation_grid(_factory(calls), f_cmds, n_trials, n_it)
    # one plant per (method, command, trial), in order
    assert calls == [(m, f, t) for f in f_cmds for m in ("non_vfil", "vfilc") for t in range(3)]
    # attempts: non-VFIL 3 + 1 failed; VFILC 3 x 3 iterations (+ 3 failed above 1 Hz)
    for f in f_cmds:
        d = att[att.f_cmd == f]
        assert (d.method == "non_vfil").sum() == 4
        assert (d.method == "vfilc").sum() == 9 + (3 if f > 1.0 else 0)
    summ = extrapolation_summary(att)
    assert len(summ) == 3 * len(f_cmds)
    assert list(summ.columns[:2]) == ["f_cmd", "stage"]
    for f in f_cmds:
        row = {r.stage: r for r in summ[summ.f_cmd == f].itertuples()}
        assert row["non_vfil"].success_rate == pytest.approx(3 / 4)
        assert row["non_vfil"].failures == "grasp_failure:1"
        assert row["vfil"].success_rate == 1.0 and row["vfil"].failures == ""
        assert row["vfilc"].success_rate == (0.5 if f > 1.0 else 1.0)
        assert row["vfilc"].failures == ("speed_limit:3" if f > 1.0 else "")
        assert row["vfilc"].trials_reached == 3 and row["vfilc"].n_trials == 3
        # noise-free: non-VFIL and VFIL at the command; VFILC at equation 1's third reference
        assert row["non_vfil"].f_res_mean == pytest.approx(S * f + B)
        assert row["vfil"].f_res_mean == pytest.approx(S * f + B)
        r1 = S * f + B
        r2 = S * ilc_references(f, [r1], "basic")[1] + B
        r3 = S * ilc_references(f, [r1, r2], "basic")[2] + B
        assert row["vfilc"].f_res_mean == pytest.approx(r3, abs=1e-12)
        assert row["vfilc"].f_res_std == pytest.approx(0.0, abs=1e-12)
        assert row["vfilc"].error_mean == pytest.approx(f - r3, abs=1e-12)


def test_trials_that_run_out_of_retries_never_reach_the_last_iteration():
    def make(method, f_cmd, trial):
        def plant(f_ref, i, a):
            if method == "vfilc" and i == 2 and trial == 1:
                return None, "speed_limit"
            return S * f_ref + B, ""

        return plant

    att = extrapolation_grid(make, (1.2,), 2, 4, max_retries=1)
    summ = extrapolation_summary(att).set_index("stage")
    assert summ.loc["vfilc", "n_trials"] == 2 and summ.loc["vfilc", "trials_reached"] == 1
    assert summ.loc["vfilc", "attempts"] == 1 and summ.loc["vfilc", "success_rate"] == 1.0
    assert summ.loc["vfil", "trials_reached"] == 2


def test_grid_refuses_bad_input_before_running_anything():
    calls = []
    make = _factory(calls)
    with pytest.raises(ConfigError, match="f_cmds"):
        extrapolation_grid(make, (0.6, -1.0), 2, 3)
    with pytest.raises(ConfigError, match="f_cmds"):
        extrapolation_grid(make, (), 2, 3)
    with pytest.raises(ConfigError, match="n_trials"):
        extrapolation_grid(make, (0.6,), 0, 3)
    with pytest.raises(ConfigError, match="d_filter"):
        extrapolation_grid(make, (0.6,), 1, 3, d_filter=2.0)
    with pytest.raises(ConfigError, match="max_retries"):
        extrapolation_grid(make, (0.6,), 1, 3, max_retries=-1)
    with pytest.raises(ConfigError, match="gain"):
        extrapolation_grid(make, (0.6,), 1, 3, gains="huge")
    assert calls == []
    with pytest.raises(ConfigError, match="columns"):
        extrapolation_summary(extrapolation_grid(make, (0.6,), 1, 1).drop(columns="failure"))


# --- the slope ------------------------------------------------------------------------


def test_noise_free_slope_is_exact():
    x = [1.0, 1.1, 1.2, 1.0, 1.2]
    est = estimate_slope(x, [S * v + B for v in x])
    assert est.slope == pytest.approx(S, abs=1e-12) and est.intercept == pytest.approx(B)
    assert est.stderr == pytest.approx(0.0, abs=1e-9) and est.n == 5


def test_slope_by_hand():
    # x = 0, 1, 2; y = 0, 2, 1: xm = 1, ym = 1, Sxx = 2, Sxy = (-1)(-1) + 0 + (1)(0) = 1
    # slope 0.5, intercept 0.5, residuals -0.5, 1, -0.5: RSS 1.5, var 1.5, se sqrt(1.5/2)
    est = estimate_slope([0.0, 1.0, 2.0], [0.0, 2.0, 1.0])
    assert (est.slope, est.intercept) == pytest.approx((0.5, 0.5))
    assert est.stderr == pytest.approx(math.sqrt(0.75)) and est.residual_std == pytest.approx(
        1.5**0.5
    )


def test_slope_estimate_recovers_s_within_its_standard_error():
    # noisy linear plant at three references around 1.2 Hz, two repeats each
    sigma, n_seeds = 0.012, 400
    x = np.repeat(1.2 * np.array([0.9, 1.0, 1.1]), 2)
    slopes, inside = [], 0
    ses = []
    for seed in range(n_seeds):
        rng = np.random.default_rng(seed)
        est = estimate_slope(x, S * x + B + rng.normal(0.0, sigma, x.size))
        lo, hi = est.interval(0.95)
        inside += lo <= S <= hi
        slopes.append(est.slope)
        ses.append(est.stderr)
    # the 95 % interval holds s in 95 % of fits: 380 of 400, binomial sd 4.4
    assert 366 <= inside <= 394
    # the standard error is the spread of the estimate: sigma / sqrt(Sxx)
    true_se = sigma / math.sqrt(np.sum((x - x.mean()) ** 2))
    assert np.std(slopes) == pytest.approx(true_se, rel=0.1)
    assert np.sqrt(np.mean(np.square(ses))) == pytest.approx(true_se, rel=0.1)
    assert np.mean(slopes) == pytest.approx(S, abs=3 * true_se / math.sqrt(n_seeds))


def test_probe_slope_runs_vfil_iterations_around_the_command():
    calls = []

    def plant(f_ref, i, a):
        calls.append((round(f_ref, 6), i, a))
        if a == 2:
            return None, "speed_limit"
        return S * f_ref + B + 0.01 * math.sin(7 * a), ""

    est, probes = probe_slope(plant, 1.0, rel_offsets=(-0.1, 0.0, 0.1), n_repeats=2)
    assert [c[1] for c in calls] == [1] * 7  # iteration 1: VFIL
    assert [c[2] for c in calls] == list(range(7))  # every call its own attempt number
    assert [c[0] for c in calls] == [0.9, 0.9, 1.0, 1.0, 1.0, 1.1, 1.1]  # the failure retried
    assert probes["success"].sum() == 6 and est.n == 6
    lo, hi = est.interval(0.99)
    assert lo <= S <= hi


def test_slope_bad_input():
    with pytest.raises(ConfigError, match="at least 3"):
        estimate_slope([1.0, 1.1], [1.0, 1.1])
    with pytest.raises(ConfigError, match="distinct"):
        estimate_slope([1.0, 1.0, 1.0], [1.0, 1.1, 1.2])
    with pytest.raises(ConfigError, match="as long"):
        estimate_slope([1.0, 1.1, 1.2], [1.0, 1.1])
    with pytest.raises(ConfigError, match="rel_offsets"):
        probe_slope(lambda f, i, a: (f, ""), 1.0, rel_offsets=(0.1, 0.1))
    with pytest.raises(ConfigError, match="f_center"):
        probe_slope(lambda f, i, a: (f, ""), 0.0)


def test_commands_per_task_and_profile():
    from vfilc.core.config import TASKS
    from vfilc.ilc.extrapolation import extrapolation_commands

    ranges = {"wiping": (0.3, 2.0), "mixing": (0.3, 1.4), "shaking": (0.5, 2.6)}  # issue 13
    for task, (lo, hi) in ranges.items():
        for profile in ("full", "ci"):
            f = extrapolation_commands(task, profile)
            assert f[0] == lo and f[-1] == hi and np.all(np.diff(f) > 0)
            assert set(TASKS[task].trial_freqs) <= set(f)  # the paper's commands are on it
            assert f[0] < min(TASKS[task].demo_freqs)
        assert len(extrapolation_commands(task, "full")) >= 8
    with pytest.raises(ConfigError, match="profile"):
        extrapolation_commands("wiping", "enormous")
    with pytest.raises(ConfigError, match="task"):
        extrapolation_commands("juggling", "ci")


def test_vfilc_alone_and_bad_methods():
    att = extrapolation_grid(_factory([]), (0.6,), 2, 2, methods=("vfilc",), d_filter=0.5)
    assert set(att["method"]) == {"vfilc"} and set(att["d_filter"]) == {0.5}
    with pytest.raises(ConfigError, match="methods"):
        extrapolation_grid(_factory([]), (0.6,), 2, 2, methods=("vfil",))


def test_following_range_by_hand():
    from vfilc.ilc.extrapolation import following_range

    # vfil follows at 0.5, 0.6 and 1.0 (5 %); the longest neighbouring run is 0.5-0.6
    rows = []
    for f, r in ((0.4, 0.35), (0.5, 0.49), (0.6, 0.59), (0.8, 0.7), (1.0, 0.99)):
        rows.append({"f_cmd": f, "stage": "vfil", "f_res_mean": r, "successes": 1})
    summ = pd.DataFrame(rows)
    fr = following_range(summ).set_index("stage")
    assert fr.loc["vfil", "followed"] == 3
    assert (fr.loc["vfil", "lowest"], fr.loc["vfil", "highest"]) == (0.5, 0.6)
    assert fr.loc["vfilc", "followed"] == 0 and math.isnan(fr.loc["vfilc", "lowest"])


def test_toy_factory_plugs_into_the_grid():
    from vfilc.ilc.toyplant import task_stand_ins, toy_plant_factory

    att = extrapolation_grid(toy_plant_factory("wiping", seed=3), (0.6, 1.8), 3, 4)
    again = extrapolation_grid(toy_plant_factory("wiping", seed=3), (0.6, 1.8), 3, 4)
    pd.testing.assert_frame_equal(att, again)  # seeded
    summ = extrapolation_summary(att).set_index(["f_cmd", "stage"])
    vfil, non = task_stand_ins("wiping")
    # 1.8 Hz: VFIL lags (1.8 -> about 1.54), VFILC is pushed up, non-VFIL stays near the band
    assert summ.loc[(1.8, "vfil"), "f_res_mean"] == pytest.approx(vfil.response(1.8), abs=0.03)
    assert summ.loc[(1.8, "non_vfil"), "f_res_mean"] == pytest.approx(non.response(1.8), abs=0.03)
    assert summ.loc[(1.8, "vfilc"), "f_res_mean"] > summ.loc[(1.8, "vfil"), "f_res_mean"] + 0.1
