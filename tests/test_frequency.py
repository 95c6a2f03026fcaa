"""Frequency from peak intervals, on synthetic signals of known frequency."""

import math

import numpy as np
import pytest

from vfilc.ilc.frequency import measure_frequency


def _t(seconds, hz=500):
    return np.arange(int(seconds * hz)) / hz


@pytest.mark.parametrize("f", [0.4, 0.6, 1.0, 1.4, 2.0])
def test_clean_sinusoid(f):
    t = _t(15)
    m = measure_frequency(0.3 * np.sin(2 * np.pi * f * t + 0.4))
    assert m.measurable
    assert m.f == pytest.approx(f, rel=2e-3)


@pytest.mark.parametrize("seed", range(5))
def test_noise_and_ripple_and_quantisation(seed):
    rng = np.random.default_rng(seed)
    f = rng.uniform(0.4, 2.0)
    t = _t(15)
    x = 0.25 * np.sin(2 * np.pi * f * t)
    x += 0.02 * np.sin(2 * np.pi * 11.0 * t)  # ripple at 11 Hz
    x += rng.normal(0.0, 0.01, t.size)  # sensor noise
    x = np.round(x / (2 * np.pi / 4096)) * (2 * np.pi / 4096)  # 12-bit encoder
    m = measure_frequency(x)
    assert m.measurable
    assert m.f == pytest.approx(f, rel=0.01)


def test_non_sinusoidal_stroke_with_dwell():
    # a wiping-like stroke: fast sweeps with dwell at the ends
    f = 1.1
    t = _t(15)
    x = np.tanh(3.0 * np.sin(2 * np.pi * f * t))
    assert measure_frequency(x).f == pytest.approx(f, rel=5e-3)


def test_start_phase_is_ignored():
    # the first seconds of an iteration are approach and grasp: no peaks there
    t = _t(15)
    x = np.where(t < 5, 0.0, 0.2 * np.sin(2 * np.pi * 0.8 * (t - 5)))
    assert measure_frequency(x).f == pytest.approx(0.8, rel=3e-3)


def test_too_few_peaks_is_not_measurable():
    t = _t(15)
    m = measure_frequency(np.sin(2 * np.pi * 0.1 * t))  # 1.5 cycles: 2 peaks
    assert not m.measurable and math.isnan(m.f) and "peak" in m.reason


def test_still_arm_is_not_measurable():
    m = measure_frequency(np.full(7500, 0.3))
    assert not m.measurable and m.reason == "no motion"


def test_t0_shifts_peak_times():
    t = _t(10)
    x = np.sin(2 * np.pi * t)
    a, b = measure_frequency(x), measure_frequency(x, t0=2.0)
    np.testing.assert_allclose(b.peak_times, a.peak_times + 2.0)


def _quantised_trace(seed, seconds=15):
    rng = np.random.default_rng(seed)
    t = _t(seconds)
    x = 0.25 * np.sin(2 * np.pi * rng.uniform(0.4, 2.0) * t) + rng.normal(0.0, 0.01, t.size)
    return np.round(x / (2 * np.pi / 4096)) * (2 * np.pi / 4096)


@pytest.mark.parametrize("seed", range(3))
def test_smoothing_is_the_online_detectors_bit_for_bit(seed):
    """The offline moving average sums each window left to right, as the online detector
    does: the smoothed samples are equal, not only close."""
    from vfilc.ilc.frequency import OnlineCycleDetector, _smooth

    x = _quantised_trace(seed, seconds=3)
    det = OnlineCycleDetector()
    seen = []
    det._smoothed = lambda y: seen.append(y)  # record what the detector computes
    det.feed(x)
    offline = _smooth(x, det.width)
    pad = det.width // 2
    assert np.array_equal(np.array(seen), offline[: x.size - pad])


_KERNELS_CODE = """
import vfilc, json, sys, numpy as np
from vfilc.ilc.frequency import measure_frequency
out = []
for seed in range(6):
    rng = np.random.default_rng(seed)
    t = np.arange(7500) / 500
    x = 0.25 * np.sin(2 * np.pi * rng.uniform(0.4, 2.0) * t) + rng.normal(0.0, 0.01, t.size)
    x = np.round(x / (2 * np.pi / 4096)) * (2 * np.pi / 4096)
    out.append(measure_frequency(x).peak_times.tolist())
print(json.dumps(out))
"""


@pytest.mark.slow
def test_peaks_do_not_depend_on_openblas_kernels():
    """Two OpenBLAS kernels (as two CPUs pick them) find the same peaks: no BLAS call is on
    the measuring path.  ``np.convolve`` was, through the BLAS dot product, and Nehalem's
    kernel moved peaks of the project's own demonstrations by a sample against Haswell's."""
    import os
    import subprocess
    import sys

    def run(core):
        env = dict(os.environ, OPENBLAS_CORETYPE=core)
        done = subprocess.run(
            [sys.executable, "-c", _KERNELS_CODE], capture_output=True, text=True, env=env
        )
        assert done.returncode == 0, done.stderr[-2000:]
        return done.stdout.strip().splitlines()[-1]

    assert run("Haswell") == run("Nehalem")
