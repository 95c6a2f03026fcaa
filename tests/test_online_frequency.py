"""The online cycle detector against the offline measure, on signals of known frequency."""

import math

import numpy as np
import pytest

from vfilc.core.config import ConfigError
from vfilc.ilc.frequency import OnlineCycleDetector, measure_frequency

HZ = 500
ENC = 2 * np.pi / 4096


def _noisy(phase, rng, amplitude=0.25):
    """A stroke with an 11 Hz ripple, sensor noise and a 12-bit encoder (as test_frequency)."""
    t = np.arange(phase.size) / HZ
    x = amplitude * np.sin(phase)
    x += 0.02 * np.sin(2 * np.pi * 11.0 * t)
    x += rng.normal(0.0, 0.01, t.size)
    return np.round(x / ENC) * ENC


def _online(x, **kw):
    det = OnlineCycleDetector(**kw)
    cycles = det.feed(x)
    return det, cycles


# The two see the same smoothed samples, so on a steady oscillation they accept the same peaks;
# they may differ in where a flat or near-flat top is placed (a few samples, under 10 ms
# measured on these signals) and in the peaks at the ends.  One end peak moved by 10 ms changes
# the mean interval of a trace that spans 12 s or more by under 0.1 %; 0.2 % leaves a factor two.
MEAN_PERIOD_RTOL = 2e-3


@pytest.mark.parametrize("seed", range(6))
def test_same_mean_period_as_offline_on_noisy_quantised_sinusoids(seed):
    rng = np.random.default_rng(seed)
    f = rng.uniform(0.4, 2.0)
    t = np.arange(15 * HZ) / HZ
    x = _noisy(2 * np.pi * f * t + rng.uniform(0, 2 * np.pi), rng)
    off = measure_frequency(x)
    det, cycles = _online(x)
    on_f = 1.0 / np.mean([c.period_s for c in cycles])
    assert abs(len(det.peak_times) - off.n_peaks) <= 1
    assert on_f == pytest.approx(off.f, rel=MEAN_PERIOD_RTOL)
    assert on_f == pytest.approx(f, rel=0.01)
    # every period is reported after its peak, within a third of a period
    lat = np.array([c.t_detected - c.t_peak for c in cycles])
    assert np.all(lat > 0) and np.all(lat < 0.34 / f)
    assert [c.index for c in cycles] == list(range(1, len(cycles) + 1))


def test_frequency_step_mid_signal():
    rng = np.random.default_rng(7)
    f1, f2, t_step = 0.8, 1.4, 7.5
    t = np.arange(15 * HZ) / HZ
    # phase-continuous step of frequency at 7.5 s
    phase = np.where(t < t_step, 2 * np.pi * f1 * t, 2 * np.pi * (f1 * t_step + f2 * (t - t_step)))
    x = _noisy(phase + 0.3, rng)
    det, cycles = _online(x)
    before = [c for c in cycles if c.t_peak <= t_step]
    after = [c for c in cycles if c.t_peak - c.period_s >= t_step]
    off1 = measure_frequency(x[t < t_step])
    off2 = measure_frequency(x[t >= t_step], t0=t_step)
    on1 = 1.0 / np.mean([c.period_s for c in before])
    on2 = 1.0 / np.mean([c.period_s for c in after])
    # half the trace each: about 6 s of peaks, one end peak off by 10 ms is 0.2 %; allow 0.4 %
    assert on1 == pytest.approx(off1.f, rel=4e-3) and on1 == pytest.approx(f1, rel=0.01)
    assert on2 == pytest.approx(off2.f, rel=4e-3) and on2 == pytest.approx(f2, rel=0.01)
    # cycle by cycle each period is its segment's, up to what the 11 Hz ripple does to one peak
    # (it moves a peak by up to 50 ms at 0.8 Hz: single periods are noisy, means are not), and
    # the new speed is seen within two periods of the step
    assert all(abs(c.frequency - f1) < 0.1 * f1 for c in before)
    assert all(abs(c.frequency - f2) < 0.1 * f2 for c in after)
    assert after[0].t_detected - t_step < 2.0 / f2


def test_no_cycles_while_the_arm_rests_then_the_offline_frequency():
    rng = np.random.default_rng(3)
    t = np.arange(15 * HZ) / HZ
    moving = t >= 5.0
    x = np.where(moving, 0.2 * np.sin(2 * np.pi * 0.9 * (t - 5.0)), 0.0)
    x = np.round((x + rng.normal(0.0, 0.002, t.size)) / ENC) * ENC  # encoder dither at rest
    det, cycles = _online(x)
    assert cycles and min(det.peak_times) > 5.0
    on_f = 1.0 / np.mean([c.period_s for c in cycles])
    assert on_f == pytest.approx(measure_frequency(x).f, rel=MEAN_PERIOD_RTOL)
    # a resting arm alone: nothing at all
    assert _online(x[~moving])[1] == []


def test_wiping_like_stroke_with_dwell():
    f = 1.1
    t = np.arange(15 * HZ) / HZ
    x = np.tanh(3.0 * np.sin(2 * np.pi * f * t))
    det, cycles = _online(x)
    assert 1.0 / np.mean([c.period_s for c in cycles]) == pytest.approx(f, rel=5e-3)
    np.testing.assert_allclose(
        det.peak_times, measure_frequency(x).peak_times[: len(det.peak_times)]
    )


def test_reset_starts_a_new_run_and_t0_shifts_times():
    t = np.arange(10 * HZ) / HZ
    x = np.sin(2 * np.pi * 1.0 * t)
    det = OnlineCycleDetector()
    first = det.feed(x)
    det.reset()
    assert det.feed(x) == first
    shifted = OnlineCycleDetector(t0=2.0).feed(x)
    np.testing.assert_allclose([c.t_peak for c in shifted], [c.t_peak + 2.0 for c in first])


def test_bad_inputs_are_refused():
    with pytest.raises(ConfigError, match="hz"):
        OnlineCycleDetector(hz=0)
    with pytest.raises(ConfigError, match="rel_prominence"):
        OnlineCycleDetector(rel_prominence=1.0)
    with pytest.raises(ConfigError, match="min_range"):
        OnlineCycleDetector(min_range=-1.0)
    with pytest.raises(ConfigError, match="smooth_s"):
        OnlineCycleDetector(smooth_s=0)
    with pytest.raises(ConfigError, match="sample"):
        OnlineCycleDetector().push(math.nan)
