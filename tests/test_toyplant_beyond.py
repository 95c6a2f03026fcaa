"""The stand-ins of the chapter "Beyond the paper": non-VFIL, task scaling, the cycle plant."""

import math

import numpy as np
import pytest

from vfilc.core.config import ConfigError
from vfilc.ilc.law import PerCycleILC, ilc_references
from vfilc.ilc.toyplant import (
    BandLimitedPlant,
    CycleToyPlant,
    SaturatingPlant,
    per_cycle_comparison,
    task_stand_ins,
)


def test_band_limited_plant_follows_inside_the_band_only():
    p = BandLimitedPlant(band=(0.4, 0.8), softness=1.5, noise_hz=0.0)
    assert p.response(0.6) == pytest.approx(0.6)
    # h = 1.5 * 0.2 = 0.3: at the band's edge 0.6 + 0.3 tanh(2/3)
    assert p.response(0.8) == pytest.approx(0.6 + 0.3 * math.tanh(2 / 3))
    assert p.response(2.0) < 0.9 and p.response(0.1) > 0.3
    f = np.linspace(0.1, 3.0, 50)
    assert np.all(np.diff(p.response(f)) > 0)
    with pytest.raises(ConfigError, match="band"):
        BandLimitedPlant(band=(0.8, 0.4))


def test_task_stand_ins_scale_with_f0():
    base = SaturatingPlant()
    vfil, non = task_stand_ins("shaking")  # f0 = 1.0 Hz against wiping's 0.6
    k = 1.0 / 0.6
    assert vfil.response(1.4 * k) == pytest.approx(k * base.response(1.4))
    assert vfil.failure_probability(1.6 * k) == pytest.approx(base.failure_probability(1.6))
    assert non.band == (0.8, 1.2)
    with pytest.raises(ConfigError, match="task"):
        task_stand_ins("juggling")


def test_cycle_plant_at_a_fixed_reference():
    quiet = CycleToyPlant(cycle_jitter=0.0, sensor_noise_rad=0.0, tau_s=0.0)
    run = quiet.run(1.2, np.random.default_rng(0), 15.0)
    want = float(quiet.base.response(1.2))
    assert run.f_res == pytest.approx(want, rel=2e-3)
    assert all(c.frequency == pytest.approx(want, rel=0.01) for c in run.cycles)
    assert run.f_refs == [1.2] * len(run.cycles) and run.angle.size == 7500


def test_per_cycle_ilc_in_the_loop_reaches_the_command_within_an_iteration():
    quiet = CycleToyPlant(cycle_jitter=0.0, sensor_noise_rad=0.0)
    ilc = PerCycleILC(1.4)
    run = quiet.run(ilc, np.random.default_rng(1), 15.0)
    errors = np.array([1.4 - c.frequency for c in run.cycles])
    assert errors[0] > 0.1  # the first cycle runs at the command, like VFIL: 1.27 Hz
    assert np.all(np.abs(errors[10:]) < 0.01)
    # the ILC recorded exactly the reported cycles, and each reference came from them
    assert ilc.periods == [c.period_s for c in run.cycles]
    assert run.f_refs[0] == 1.4 and run.f_refs[1] == pytest.approx(1.4 + 0.5 * errors[0])


def test_per_cycle_comparison_table():
    plant = CycleToyPlant()
    t = per_cycle_comparison(plant, (1.4,), 2, 3, seed=0, duration_s=6.0)
    assert set(t["method"]) == {"vfilc", "per_cycle"}
    assert set(t["trial"]) == {0, 1} and set(t["iteration"]) == {1, 2, 3}
    for _, d in t.groupby(["method", "trial"]):
        assert list(d["cycles_executed"]) == list(range(1, len(d) + 1))
    # per-iteration VFILC: one reference per iteration, from equation 1 on the iterations' f_res
    for _, d in t[t.method == "vfilc"].groupby("trial"):
        per_it = d.groupby("iteration").agg(f_ref=("f_ref", "unique"), f_res=("f_res", "first"))
        assert all(len(r) == 1 for r in per_it["f_ref"])
        refs = ilc_references(1.4, per_it["f_res"].tolist(), "basic")[:-1]
        assert [r[0] for r in per_it["f_ref"]] == pytest.approx(refs)
    np.testing.assert_allclose(t["error"], 1.4 - t["f_cycle"])
    with pytest.raises(ConfigError, match="n_iterations"):
        per_cycle_comparison(plant, (1.4,), 1, 0)
    with pytest.raises(ConfigError, match="tau_s"):
        CycleToyPlant(tau_s=-1.0)
