"""The real motion frequency ``f_res`` of an iteration, from peak intervals.

The paper measures each iteration's frequency as the inverse of the mean
interval between successive peaks of one joint angle (J2 for wiping, J4 for
mixing, J7 for shaking).  Encoder steps, sensor noise and small ripples on
top of a stroke must not count as peaks, so the angle is first smoothed and
only peaks that stand out by a fraction of the motion's amplitude are kept.
Too few peaks give an explicit "not measurable" result instead of a number.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.signal import find_peaks

from .config import CONTROL_HZ, ConfigError, check_frequency

__all__ = ["FrequencyMeasurement", "measure_frequency"]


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
    """Centred moving average of odd ``width`` with edge padding."""
    if width <= 1:
        return x
    pad = width // 2
    xp = np.pad(x, pad, mode="edge")
    kernel = np.full(width, 1.0 / width)
    return np.convolve(xp, kernel, mode="valid")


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
