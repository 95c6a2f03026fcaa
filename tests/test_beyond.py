"""The robot side of the chapter "Beyond the paper" (issue 13): its trials and measures.

- the extrapolation grid's trials: every command of the grid, VFILC and non-VFIL, on the
  trained condition, seeds apart from the protocol's;
- the D-filter rerun: the protocol's large-Kd trials with the same seeds, filter on;
- the local slope on a stand-in with a known slope (f_res = 0.8 f_ref + 0.1 with noise);
- the offline cycles of a saved trajectory of a known sinusoid;
- a per-cycle trial end to end on a tiny model: the reference changes after cycles and the
  model's clock with it.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from vfilc.core.config import BEYOND, D_FILTER_POLE, ConfigError
from vfilc.ilc.extrapolation import extrapolation_commands
from vfilc.runs.beyond import (
    CycleTrial,
    cycle_periods,
    d_filter_specs,
    extrapolation_specs,
    local_slopes,
    run_cycle_trial,
)
from vfilc.runs.protocol import protocol_specs

MODELS = {"vfilc": "v.pt", "non_vfil": "n.pt"}


def test_extrapolation_trials_cover_the_grid():
    specs = extrapolation_specs("shaking", "ci", MODELS)
    cmds = extrapolation_commands("shaking", "ci")
    n = BEYOND["ci"]["curve_trials"]
    assert len(specs) == 2 * n * len(cmds)
    assert {s.f_cmd for s in specs} == set(cmds)
    assert {s.condition for s in specs} == {"water10ml"}
    vf = [s for s in specs if s.method == "vfilc"]
    assert {s.n_iterations for s in vf} == {BEYOND["ci"]["curve_iterations"]}
    assert {s.gain_set for s in vf} == {"basic"}
    assert len({s.name for s in specs}) == len(specs)
    proto = {s.seed for s in protocol_specs("shaking", "ci", MODELS)}
    assert not proto & {s.seed for s in specs}
    with pytest.raises(ConfigError, match="non_vfil"):
        extrapolation_specs("shaking", "ci", {"vfilc": "v.pt"})


def test_d_filter_reruns_the_protocols_large_kd_trials():
    specs = d_filter_specs("ci", "v.pt")
    proto = [s for s in protocol_specs("wiping", "ci", MODELS) if s.gain_set == "large_kd"]
    key = lambda s: (s.f_cmd, s.condition, s.trial, s.seed, s.n_iterations)  # noqa: E731
    assert sorted(map(key, specs)) == sorted(map(key, proto))
    assert {s.d_filter for s in specs} == {D_FILTER_POLE}
    assert not {s.name for s in specs} & {s.name for s in proto}
    with pytest.raises(ConfigError):
        d_filter_specs("ci", "v.pt", pole=1.5)


def test_local_slope_recovers_a_known_slope():
    rng = np.random.default_rng(3)
    rows = []
    for f in np.round(np.arange(0.3, 2.01, 0.1), 2):
        for trial in range(3):
            f_res = 0.8 * f + 0.1 + rng.normal(0.0, 0.01)
            rows.append({"f_cmd": f, "method": "vfilc", "iteration": 1, "success": True,
                         "f_res": f_res, "trial": trial})  # fmt: skip
    slopes = local_slopes(pd.DataFrame(rows))
    assert len(slopes) == 18
    assert np.all(np.abs(slopes.slope - 0.8) < 4 * slopes.slope_se + 1e-9)
    assert slopes.slope_se.iloc[1:-1].max() < 0.1  # three commands inside, two at the ends
    # at a reference other than the command: the neighbours around that reference
    at = local_slopes(pd.DataFrame(rows), at={1.0: 1.45})
    row = at[at.f_cmd == 1.0].iloc[0]
    assert row.f_ref_at == 1.45 and row.span_lo <= 1.45 <= row.span_hi


def test_offline_cycles_of_a_saved_trajectory():
    t = np.arange(0, 12.0, 0.002)
    q = 0.2 * np.sin(2 * np.pi * 1.25 * t)
    traj = pd.DataFrame({"iteration": 1, "attempt": 0, "t": t, "follower_j7_q": q})
    table = pd.DataFrame({"iteration": [1], "attempt": [0], "success": [True]})
    cyc = cycle_periods(traj, table, "shaking")
    assert len(cyc) >= 12
    np.testing.assert_allclose(cyc.period_s, 0.8, atol=0.003)


@pytest.fixture(scope="module")
def tiny_model(tmp_path_factory) -> str:
    import torch

    from vfilc.learning.model import N_INPUTS, N_OUTPUTS, Normalizer, VFILCNet, save_model

    torch.manual_seed(5)
    net = VFILCNet(hidden=16, num_layers=1)
    mean = np.zeros(N_OUTPUTS)
    mean[:7] = (0.0, -0.3, -1.5, 0.0, -1.0, 0.0, 0.3)  # the home posture, leader side
    out_norm = Normalizer(mean, np.full(N_OUTPUTS, 1e-3))
    path = tmp_path_factory.mktemp("model") / "tiny.pt"
    save_model(path, net, Normalizer(np.zeros(N_INPUTS), np.ones(N_INPUTS)), out_norm, {})
    return str(path)


@pytest.mark.slow
def test_per_cycle_trial_runs_and_reports_its_attempts(tiny_model):
    spec = CycleTrial("wiping", "h10cm", 1.4, 0, 1, 1, tiny_model, 3)
    table = run_cycle_trial(spec)
    att = table[table.kind == "attempt"]
    assert len(att) >= 1 and set(att.columns) >= {"f_res", "failure", "f_ref_start"}
    assert att.f_ref_start.iloc[0] == 1.4  # the first attempt starts at the command
