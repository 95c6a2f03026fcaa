"""The fair baseline (vfilc.runs.baseline): how the non-VFIL candidates are tried and chosen."""

from __future__ import annotations

import math

import pandas as pd
import pytest

from vfilc.core.config import PROFILES, TASKS, ConfigError
from vfilc.runs import baseline
from vfilc.runs.protocol import protocol_specs


def _attempt(noise, f, success, f_res=math.nan):
    return {"label_noise": noise, "f_cmd": f, "success": success, "f_res": f_res}


def test_score_counts_attempts_and_averages_the_successes_errors():
    table = pd.DataFrame(
        [
            _attempt(0.0, 0.4, True, 0.42),
            _attempt(0.0, 0.6, True, 0.55),
            _attempt(0.0, 0.6, False),
            _attempt(0.25, 0.4, True, 0.50),
            _attempt(0.25, 0.6, True, 0.70),
        ]
    )
    s = baseline.score(table).set_index("label_noise")
    assert s.loc[0.0, "attempts"] == 3 and s.loc[0.0, "successes"] == 2
    assert s.loc[0.0, "success_rate"] == pytest.approx(200 / 3)
    assert s.loc[0.0, "mean_abs_error"] == pytest.approx((0.02 + 0.05) / 2)
    assert s.loc[0.0, "error_0.6Hz"] == pytest.approx(0.05)
    assert s.loc[0.25, "mean_abs_error"] == pytest.approx(0.1)
    assert s.loc[0.25, "success_rate"] == 100.0


def _scores(*rows):
    cols = ["label_noise", "successes", "success_rate", "mean_abs_error"]
    return pd.DataFrame(rows, columns=cols)


def test_the_most_successful_candidate_wins_then_the_most_accurate():
    # success first: 0.25 never fails, 0.0 is more accurate but fails a third of the time
    assert baseline.choose(_scores((0.0, 4, 66.7, 0.01), (0.25, 6, 100.0, 0.2))) == 0.25
    # equally successful: the smaller error
    assert baseline.choose(_scores((0.0, 6, 100.0, 0.05), (0.1, 6, 100.0, 0.03))) == 0.1
    # an exact tie: the smaller noise
    assert baseline.choose(_scores((0.25, 6, 100.0, 0.03), (0.1, 6, 100.0, 0.03))) == 0.1


def test_a_baseline_that_never_succeeded_is_refused():
    with pytest.raises(ConfigError, match="no non-VFIL candidate succeeded"):
        baseline.choose(_scores((0.0, 0, 0.0, math.nan), (0.25, 0, 0.0, math.nan)))


def test_selection_runs_at_the_demonstrations_with_seeds_of_its_own():
    spec, prof = TASKS["wiping"], PROFILES["full"]
    cands = {0.0: "a.pt", 0.1: "b.pt", 0.25: "c.pt"}
    specs = baseline.selection_specs("wiping", "full", cands)
    assert set(specs) == set(cands)
    for noise, rows in specs.items():
        assert {r.model_path for r in rows} == {cands[noise]}
        assert {r.method for r in rows} == {"non_vfil"}
        assert {(r.f_cmd, r.condition) for r in rows} == {
            (f, c) for f in spec.demo_freqs for c in spec.demo_conditions
        }
        assert len(rows) == len(spec.demo_freqs) * len(spec.demo_conditions) * prof.baseline_trials
    # every candidate meets the same initial states ...
    seeds = [[r.seed for r in rows] for rows in specs.values()]
    assert seeds[0] == seeds[1] == seeds[2]
    # ... and none of the protocol's, also where a demonstrated frequency is a command (0.6 Hz)
    proto = protocol_specs("wiping", "full", {"vfilc": "v.pt", "non_vfil": "n.pt"})
    assert not {r.seed for r in specs[0.0]} & {s.seed for s in proto}
    with pytest.raises(ConfigError, match="no non-VFIL candidates"):
        baseline.selection_specs("wiping", "full", {})


def test_profiles_try_the_label_noise_vfil_trains_with():
    from vfilc.learning.training import schedule_for

    for name, prof in PROFILES.items():
        assert schedule_for(prof).label_noise in prof.baseline_label_noise, name
        assert 0.0 in prof.baseline_label_noise, name
