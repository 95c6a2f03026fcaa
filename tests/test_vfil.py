"""VFIL resampling of a known sinusoid, and the non-VFIL baseline."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vfilc.core.config import ConfigError
from vfilc.ilc.frequency import measure_frequency
from vfilc.learning.vfil import (
    model_step_hz,
    non_vfil_resample,
    resample_linear,
    velocity_from_model,
    velocity_to_model,
    vfil_resample,
)


def _episode(f, seconds=40.0, hz=500):
    t = np.arange(int(seconds * hz)) / hz
    w = 2 * np.pi * f
    q = 0.3 * np.sin(w * t)
    dq = 0.3 * w * np.cos(w * t)
    tau = 0.1 * np.sin(w * t + 1.0)
    return np.column_stack([q, dq, tau])


@pytest.mark.parametrize("f", [0.4, 0.6, 0.8])
def test_vfil_normalises_every_motion_to_f0(f):
    f0 = 0.6
    seqs = vfil_resample(_episode(f), f, f0, velocity_cols=[1])
    assert len(seqs) == 20
    for s in seqs:
        assert s.label == f and s.model_hz == 25.0
        assert s.real_hz == pytest.approx(25.0 * f / f0)
        # stepped at F = 25 Hz, the angle moves at f0
        m = measure_frequency(s.data[:, 0], hz=25.0, smooth_s=0.0, min_interval_s=0.5)
        assert m.f == pytest.approx(f0, rel=5e-3)


@pytest.mark.parametrize("f", [0.4, 0.8, 1.2])
def test_vfil_velocities_are_the_derivative_in_model_time(f):
    f0 = 1.0
    (s, *_) = vfil_resample(_episode(f), f, f0, velocity_cols=[1])
    q, dq = s.data[:, 0], s.data[:, 1]
    dq_num = np.gradient(q, 1.0 / 25.0)
    inner = slice(2, -2)
    err = np.max(np.abs(dq_num[inner] - dq[inner])) / np.max(np.abs(dq))
    assert err < 0.03  # central differences at 25/f0 samples per period
    # torque is not scaled
    assert np.max(np.abs(s.data[:, 2])) == pytest.approx(0.1, rel=0.01)


def test_vfil_sample_count_follows_the_paper():
    # 0.4 Hz at f0 = 0.6 Hz is kept at 25 f/f0 = 16.7 Hz of real time
    x = _episode(0.4, seconds=30.0)
    seqs = vfil_resample(x, 0.4, 0.6)
    assert sum(len(s.data) for s in seqs) == pytest.approx(30.0 * 500 * 0.4 / 0.6, abs=20)
    assert seqs[0].real_hz == pytest.approx(16.6667, rel=1e-4)


def test_non_vfil_keeps_real_time_and_velocities():
    x = _episode(0.8)
    seqs = non_vfil_resample(x, 0.8)
    assert len(seqs) == 20
    for k, s in enumerate(seqs):
        np.testing.assert_array_equal(s.data, x[k::20])
        assert s.label == 0.8 and s.real_hz == 25.0
    m = measure_frequency(seqs[3].data[:, 0], hz=25.0, smooth_s=0.0)
    assert m.f == pytest.approx(0.8, rel=5e-3)


def test_offsets_interleave_the_resampled_series():
    x = np.arange(1000.0)[:, None]
    seqs = vfil_resample(x, 0.5, 0.5)  # f = f0: a pure cut into 20 offsets
    merged = np.sort(np.concatenate([s.data[:, 0] for s in seqs]))
    np.testing.assert_allclose(merged, x[:, 0])


def test_run_time_relations():
    assert model_step_hz(1.4, 0.6) == pytest.approx(58.333, rel=1e-4)
    assert model_step_hz(2.0, 1.0) == 50.0
    dq = np.array([1.0, -2.0])
    np.testing.assert_allclose(velocity_from_model(velocity_to_model(dq, 1.4, 0.6), 1.4, 0.6), dq)


def test_bad_input():
    with pytest.raises(ConfigError, match="f0"):
        vfil_resample(_episode(0.6), 0.6, 0.0)
    with pytest.raises(ConfigError, match="f"):
        vfil_resample(_episode(0.6), -0.6, 0.6)
    with pytest.raises(ConfigError, match="velocity_cols"):
        vfil_resample(_episode(0.6), 0.6, 0.6, velocity_cols=[5])
    with pytest.raises(ConfigError, match="integer"):
        non_vfil_resample(_episode(0.6), 0.6, model_hz=30.0)


@settings(max_examples=40, deadline=None)
@given(
    st.floats(0.2, 3.0),
    st.floats(10.0, 2000.0),
    st.integers(3, 400),
)
def test_linear_resampling_preserves_linear_signals(ratio_hz, src_hz, n):
    # a straight line is reproduced exactly by linear interpolation, at any rate
    x = 0.5 + 0.01 * np.arange(n)[:, None]
    dst_hz = src_hz * ratio_hz
    y = resample_linear(x, src_hz, dst_hz)
    t = np.arange(len(y)) / dst_hz
    np.testing.assert_allclose(y[:, 0], 0.5 + 0.01 * t * src_hz, atol=1e-9)
    assert t[-1] <= (n - 1) / src_hz + 1e-9
