"""The real motion frequency ``f_res`` of an iteration, from peak intervals.

The paper measures each iteration's frequency as the inverse of the mean
interval between successive peaks of one joint angle (J2 for wiping, J4 for
mixing, J7 for shaking).  Encoder steps, sensor noise and small ripples on
top of a stroke must not count as peaks, so the angle is first smoothed and
only peaks that stand out by a fraction of the motion's amplitude are kept.
Too few peaks give an explicit "not measurable" result instead of a number.

:class:`OnlineCycleDetector` finds the same kind of peaks one sample at a
time, for control that reacts within an iteration (the per-cycle ILC).
"""

from __future__ import annotations

import bisect
import math
from collections import deque
from dataclasses import dataclass

import numpy as np
from scipy.signal import find_peaks

from vfilc.core.config import (
    CONTROL_HZ,
    MIN_MOTION_RAD,
    ConfigError,
    check_duration,
    check_frequency,
)

__all__ = ["FrequencyMeasurement", "measure_frequency", "Cycle", "OnlineCycleDetector"]


@dataclass(frozen=True)
class FrequencyMeasurement:
    """Outcome of :func:`measure_frequency`."""

    f: float  #: mean frequency in Hz; NaN when not measurable
    peak_times: np.ndarray  #: times (s) of the accepted peaks
    measurable: bool
    reason: str  #: why not measurable; empty otherwise

    @property
    def n_peaks(self) -> int:
        return int(self.peak_times.size)


def _smooth(x: np.ndarray, width: int) -> np.ndarray:
    """Centred moving average of odd ``width`` with edge padding.

    Each output is the window's samples summed left to right, then divided by ``width``: the
    same operations, in the same order, as :class:`OnlineCycleDetector` (so its smoothed
    samples equal these bit for bit) and on every CPU.  ``np.convolve`` is not used: it sums
    through the BLAS dot product, whose kernel OpenBLAS picks per CPU, and a last-bit
    difference in a flat-topped (quantised) peak moves that peak by a sample.
    """
    if width <= 1:
        return x
    pad = width // 2
    xp = np.pad(x, pad, mode="edge")
    n = x.size
    acc = xp[:n].copy()
    for j in range(1, width):
        acc += xp[j : j + n]
    return acc / width


def measure_frequency(
    angle: np.ndarray,
    *,
    hz: float = CONTROL_HZ,
    t0: float = 0.0,
    min_peaks: int = 3,
    rel_prominence: float = 0.3,
    smooth_s: float = 0.04,
    min_interval_s: float = 0.1,
) -> FrequencyMeasurement:
    """Measure the motion frequency of a joint-angle trace sampled at ``hz``.

    A peak counts if, after a ``smooth_s`` moving average, it rises above its
    surroundings by at least ``rel_prominence`` times the trace's robust
    amplitude (5th to 95th percentile) and lies ``min_interval_s`` or more
    from the previous peak.  With fewer than ``min_peaks`` peaks (at least two
    are needed for one interval) the result is not measurable.
    """
    hz = check_frequency(hz, "hz")
    if isinstance(min_peaks, bool) or not isinstance(min_peaks, int) or min_peaks < 2:
        raise ConfigError(f"min_peaks must be an integer >= 2, got {min_peaks!r}")
    if not (0.0 < rel_prominence < 1.0):
        raise ConfigError(f"rel_prominence must lie in (0, 1), got {rel_prominence!r}")
    x = np.asarray(angle, dtype=float).ravel()
    empty = np.empty(0)
    if x.size < 3:
        return FrequencyMeasurement(math.nan, empty, False, "trace too short")
    if not np.all(np.isfinite(x)):
        return FrequencyMeasurement(math.nan, empty, False, "trace has non-finite samples")
    width = max(1, int(round(smooth_s * hz)) | 1)
    xs = _smooth(x, width)
    lo, hi = np.percentile(xs, [5.0, 95.0])
    amplitude = hi - lo
    if amplitude <= 1e-9:
        return FrequencyMeasurement(math.nan, empty, False, "no motion")
    peaks, _ = find_peaks(
        xs,
        prominence=rel_prominence * amplitude,
        distance=max(1, int(round(min_interval_s * hz))),
    )
    times = t0 + peaks / hz
    if peaks.size < min_peaks:
        return FrequencyMeasurement(
            math.nan, times, False, f"{peaks.size} peak(s), at least {min_peaks} needed"
        )
    f = 1.0 / float(np.mean(np.diff(times)))
    return FrequencyMeasurement(f, times, True, "")


# --- online --------------------------------------------------------------------


@dataclass(frozen=True)
class Cycle:
    """One motion cycle completed online: from the previous accepted peak to this one."""

    index: int  #: 1 for the cycle between the first and second peak of the run
    t_peak: float  #: time (s) of the peak that closes the cycle
    period_s: float  #: interval from the previous peak
    t_detected: float  #: time (s) of the sample at which the peak was confirmed

    @property
    def frequency(self) -> float:
        return 1.0 / self.period_s


class OnlineCycleDetector:
    """Peaks of a joint angle found as the samples arrive, one completed period at a time.

    Feed every sample (at ``hz``) to :meth:`push`; it returns a :class:`Cycle`
    at the sample where a peak is confirmed, ``None`` otherwise.  The peak
    definition follows :func:`measure_frequency` as far as a causal detector
    can:

    * **smoothing**: the same centred moving average of ``smooth_s``; its
      value at sample ``n`` is known once sample ``n + width//2`` has
      arrived, so the smoothed samples are those of the offline measure
      (the start is padded with the first sample, as offline), delayed by
      half the window;
    * **prominence**: a peak must stand ``rel_prominence`` times the 5-95 %
      range above the lowest point since the previous peak, and is
      confirmed once the signal has fallen as far below it (a hysteresis
      between a rising and a falling state).  The offline measure compares
      with the lowest points out to the nearest higher sample on either
      side, which for an oscillation is the same trough; it can differ for
      a peak lower than its neighbours, where offline bases reach further;
    * **range**: offline the 5-95 % range is that of the whole trace; online
      it is the range of the smoothed samples seen so far (exact running
      percentiles), so the threshold grows while the motion starts, and no
      peak is reported until that range reaches ``min_range`` (default
      :data:`vfilc.core.config.MIN_MOTION_RAD`), so that a resting arm's encoder
      dither before the motion yields no cycles.  The threshold is
      ``rel_prominence * max(range, min_range)``;
    * **distance**: a peak less than ``min_interval_s`` after the previous
      accepted one is dropped (offline keeps the higher of the two);
    * a flat top (quantised angles) is placed at its middle sample, as
      offline.

    So on a steady oscillation both find the same peaks, and the mean of
    the online periods equals the offline frequency's inverse up to peaks
    that only one of them has: the last one (not yet confirmed when the
    trace ends) and the first ones (before the range was established).  A
    peak is reported ``rel_prominence`` of a swing plus half the smoothing
    window after it happened: for a sinusoid with the default 0.3, about a
    sixth of a period later.  :meth:`reset` starts afresh (a new iteration).
    """

    def __init__(
        self,
        *,
        hz: float = CONTROL_HZ,
        t0: float = 0.0,
        rel_prominence: float = 0.3,
        smooth_s: float = 0.04,
        min_interval_s: float = 0.1,
        min_range: float = MIN_MOTION_RAD,
    ) -> None:
        self.hz = check_frequency(hz, "hz")
        if isinstance(t0, bool) or not isinstance(t0, (int, float)) or not math.isfinite(t0):
            raise ConfigError(f"t0 must be a finite time in s, got {t0!r}")
        if not isinstance(rel_prominence, (int, float)) or not (0.0 < rel_prominence < 1.0):
            raise ConfigError(f"rel_prominence must lie in (0, 1), got {rel_prominence!r}")
        self.smooth_s = check_duration(smooth_s, "smooth_s")
        self.min_interval_s = check_duration(min_interval_s, "min_interval_s")
        if (
            isinstance(min_range, bool)
            or not isinstance(min_range, (int, float))
            or not (math.isfinite(min_range) and min_range > 0)
        ):
            raise ConfigError(f"min_range must be a finite number > 0, got {min_range!r}")
        self.t0 = float(t0)
        self.rel_prominence = float(rel_prominence)
        self.min_range = float(min_range)
        self.width = max(1, int(round(self.smooth_s * self.hz)) | 1)
        self.reset()

    def reset(self) -> None:
        """Forget everything seen: the next sample is the first of a new run."""
        self._window: deque[float] = deque(maxlen=self.width)
        self._n_raw = 0  # raw samples pushed
        self._n = 0  # smoothed samples computed
        self._sorted: list[float] = []  # every smoothed sample so far, sorted
        self._rising = True
        self._lo = math.inf
        self._hi = -math.inf
        self._hi_first = self._hi_last = -1
        self._last_peak: float | None = None
        self.peak_times: list[float] = []
        self.cycles: list[Cycle] = []

    def _range(self) -> float:
        v, n = self._sorted, len(self._sorted)

        def pct(q: float) -> float:  # numpy's default (linear) percentile
            pos = q * (n - 1)
            i = int(math.floor(pos))
            j = min(i + 1, n - 1)
            return v[i] + (v[j] - v[i]) * (pos - i)

        return pct(0.95) - pct(0.05)

    def push(self, x: float) -> Cycle | None:
        """Take the next sample; return the cycle it completes, if any."""
        x = float(x)
        if not math.isfinite(x):
            raise ConfigError(f"sample {self._n_raw} must be finite, got {x!r}")
        pad = self.width // 2
        if self._n_raw == 0:
            self._window.extend([x] * (pad + 1))
        else:
            self._window.append(x)
        self._n_raw += 1
        if len(self._window) < self.width:
            return None
        return self._smoothed(sum(self._window) / self.width)

    def _smoothed(self, y: float) -> Cycle | None:
        n = self._n
        self._n += 1
        bisect.insort(self._sorted, y)
        span = self._range()
        thr = self.rel_prominence * max(span, self.min_range)
        if self._rising:
            self._lo = min(self._lo, y)
            if y >= self._lo + thr:
                self._rising = False
                self._hi, self._hi_first, self._hi_last = y, n, n
            return None
        if y > self._hi:
            self._hi, self._hi_first, self._hi_last = y, n, n
        elif y == self._hi and self._hi_last == n - 1:
            self._hi_last = n
        if y > self._hi - thr:
            return None
        # the signal has fallen a threshold below the highest point: that was a peak
        idx = (self._hi_first + self._hi_last) // 2
        self._rising, self._lo = True, y
        if span < self.min_range:
            return None
        t_peak = self.t0 + idx / self.hz
        prev = self._last_peak
        if prev is not None and t_peak - prev < self.min_interval_s:
            return None
        self._last_peak = t_peak
        self.peak_times.append(t_peak)
        if prev is None:
            return None
        t_now = self.t0 + (self._n_raw - 1) / self.hz
        cycle = Cycle(len(self.cycles) + 1, t_peak, t_peak - prev, t_now)
        self.cycles.append(cycle)
        return cycle

    def feed(self, samples: np.ndarray) -> list[Cycle]:
        """Push many samples in order; return the cycles they complete."""
        out = []
        for x in np.asarray(samples, dtype=float).ravel():
            c = self.push(x)
            if c is not None:
                out.append(c)
        return out
