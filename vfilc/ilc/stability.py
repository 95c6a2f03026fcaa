"""Where the ILC converges: a map of the spectral radius, predictions and what was observed.

Linearised at its fixed point, the ILC's error obeys the recursion of
:func:`vfilc.ilc.law.error_recursion_matrix`, which depends on the gains and on
the plant's slope ``s = d f_res / d f_ref`` only.  :func:`stability_map`
tabulates its spectral radius over a gain scale ``c`` (gains ``c`` times a
base set) and ``s``; :func:`predict_convergence` says what the linear theory
expects at one operating point, allowing for the slope's standard error;
:func:`classify_convergence` says what a table of per-iteration errors from
real trials did, by a rule that does not use the theory, and :func:`observed_decay` measures
the one number the theory predicts, the error's decay per iteration, with an interval.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from vfilc.core.config import ConfigError, Gains, check_d_filter, check_gains
from vfilc.ilc.law import error_recursion_matrix, spectral_radius

__all__ = [
    "scaled_gains",
    "stability_map",
    "stability_limit",
    "Prediction",
    "predict_convergence",
    "Observation",
    "OBSERVED",
    "classify_convergence",
    "Decay",
    "observed_decay",
    "within_interval",
]


def _finite(value: object, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ConfigError(f"{name} must be a finite number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ConfigError(f"{name} must be a finite number, got {value!r}")
    return v


def scaled_gains(scale: float, base: Gains | str = "basic") -> Gains:
    """``scale`` times every gain of ``base``."""
    c = _finite(scale, "scale")
    if c < 0:
        raise ConfigError(f"scale must be >= 0, got {scale!r}")
    g = check_gains(base, "base")
    return Gains(c * g.kp, c * g.ki, c * g.kd)


def stability_map(
    scales: Sequence[float],
    slopes: Sequence[float],
    *,
    base: Gains | str = "basic",
    d_filter: float | None = None,
) -> pd.DataFrame:
    """Spectral radius for every (gain scale, slope): columns ``scale, slope, rho``.

    For ``c`` times a base set every coefficient of the recursion is a
    product ``c s K``, so the map depends on ``c s`` alone: a hyperbola
    ``c s = const`` is a level line.
    """
    a = check_d_filter(d_filter)
    cs = [_finite(c, "scales") for c in scales]
    ss = [_finite(s, "slopes") for s in slopes]
    if not cs or not ss:
        raise ConfigError("scales and slopes must each hold at least one value")
    rows = [
        {"scale": c, "slope": s, "rho": spectral_radius(scaled_gains(c, base), s, d_filter=a)}
        for c in cs
        for s in ss
    ]
    return pd.DataFrame(rows)


def stability_limit(
    gains: Gains | str, *, d_filter: float | None = None, s_max: float = 10.0
) -> float:
    """The smallest slope ``s > 0`` at which the spectral radius reaches 1 (inf if none to s_max).

    For ``s`` just above zero the integral term's root sits just inside the
    unit circle; the limit is where the first root leaves it, found on a grid
    of 0.005 (an unstable window narrower than that can be missed) and refined
    by bisection to 1e-9.
    """
    g = check_gains(gains)
    a = check_d_filter(d_filter)
    s_max = _finite(s_max, "s_max")
    if s_max <= 0:
        raise ConfigError(f"s_max must be > 0, got {s_max!r}")
    grid = np.arange(5e-3, s_max + 5e-3, 5e-3)
    mats = np.stack([error_recursion_matrix(g, s, d_filter=a) for s in grid])
    rho = np.max(np.abs(np.linalg.eigvals(mats)), axis=1)
    above = np.nonzero(rho >= 1.0)[0]
    if above.size == 0:
        return math.inf
    hi = float(grid[above[0]])
    lo = float(grid[above[0] - 1]) if above[0] > 0 else 0.0
    while hi - lo > 1e-9:
        mid = 0.5 * (lo + hi)
        if spectral_radius(g, mid, d_filter=a) >= 1.0:
            hi = mid
        else:
            lo = mid
    return hi


@dataclass(frozen=True)
class Prediction:
    """What the linear recursion expects at one operating point."""

    slope: float
    slope_se: float
    rho: float  #: spectral radius at the slope
    rho_min: float  #: smallest over slope +- n_se standard errors
    rho_max: float  #: largest over that interval
    verdict: str  #: "converges", "diverges" or "uncertain" (the interval straddles rho = 1)
    alternating: bool  #: the dominant root has a negative real part: errors flip sign


def predict_convergence(
    slope: float,
    gains: Gains | str,
    *,
    slope_se: float = 0.0,
    n_se: float = 2.0,
    d_filter: float | None = None,
) -> Prediction:
    """Predicted convergence of the ILC at slope ``slope`` (with standard error ``slope_se``).

    ``converges`` when the spectral radius stays below 1 over
    ``slope +- n_se slope_se`` (checked on 101 points of it), ``diverges``
    when it stays at or above 1, ``uncertain`` otherwise.  With
    ``slope_se = 0`` it is the sign of ``rho - 1`` at the slope.
    """
    s = _finite(slope, "slope")
    se = _finite(slope_se, "slope_se")
    k = _finite(n_se, "n_se")
    if se < 0 or k < 0:
        raise ConfigError(f"slope_se and n_se must be >= 0, got {slope_se!r}, {n_se!r}")
    g = check_gains(gains)
    a = check_d_filter(d_filter)
    eig = np.linalg.eigvals(error_recursion_matrix(g, s, d_filter=a))
    dom = eig[int(np.argmax(np.abs(eig)))]
    rho = float(np.abs(dom))
    pts = np.linspace(s - k * se, s + k * se, 101) if se * k > 0 else np.array([s])
    rhos = np.array([spectral_radius(g, x, d_filter=a) for x in pts])
    lo, hi = float(rhos.min()), float(rhos.max())
    verdict = "converges" if hi < 1.0 else "diverges" if lo >= 1.0 else "uncertain"
    return Prediction(s, se, rho, lo, hi, verdict, bool(dom.real < 0))


#: the classes :func:`classify_convergence` reports
OBSERVED: tuple[str, ...] = ("converged", "oscillating", "not_settled", "diverging")


@dataclass(frozen=True)
class Observation:
    """What a set of trials did, by :func:`classify_convergence`'s rule."""

    verdict: str  #: one of :data:`OBSERVED`
    rms_early: float  #: RMS error over the first k iterations, all trials
    rms_late: float  #: RMS error over the last k iterations, all trials
    flip_fraction: float  #: sign flips between successive iterations of the second half
    tolerance: float  #: k_noise times the noise of f_res
    k: int  #: iterations in each of the early and late windows
    n_trials: int


_ERROR_COLUMNS = ("trial", "iteration", "error")


def _check_errors(errors: object) -> None:
    """Refuse anything but a DataFrame of per-iteration errors (one row per iteration)."""
    if not isinstance(errors, pd.DataFrame) or set(_ERROR_COLUMNS) - set(errors.columns):
        raise ConfigError(f"errors must be a DataFrame with the columns {sorted(_ERROR_COLUMNS)}")


def classify_convergence(
    errors: pd.DataFrame, noise_hz: float, *, k_noise: float = 3.0
) -> Observation:
    """Classify the observed convergence of trials from their per-iteration errors.

    ``errors`` has one row per successful iteration with columns ``trial``,
    ``iteration`` and ``error`` (``f_cmd - f_res``); ``noise_hz`` is the
    standard deviation of ``f_res`` at a fixed reference (e.g. the residual
    std of :func:`vfilc.ilc.extrapolation.estimate_slope`).  With ``n`` the
    number of iterations and ``k = max(1, n // 3)``, the rule, in order:

    1. **diverging** if the RMS error of the last ``k`` iterations exceeds
       that of the first ``k`` by more than the tolerance ``k_noise * noise_hz``:
       it grew, by more than noise explains (an oscillation of constant size
       is not diverging: it falls to rule 3);
    2. **converged** if the late RMS error is within the tolerance;
    3. **oscillating** if at least half of the successive pairs of errors in
       the second half of the iterations change sign: still away from the
       command, and swinging about it;
    4. **not_settled** otherwise: still away from the command on one side.

    Noise alone gives a late RMS error near ``noise_hz`` (a little more
    where the loop amplifies it), so three of it is a conservative bound.
    """
    _check_errors(errors)
    noise = _finite(noise_hz, "noise_hz")
    kn = _finite(k_noise, "k_noise")
    if noise < 0 or kn <= 0:
        raise ConfigError(f"noise_hz must be >= 0 and k_noise > 0, got {noise_hz!r}, {k_noise!r}")
    d = errors[np.isfinite(errors["error"].to_numpy(dtype=float))]
    if d.empty:
        raise ConfigError("errors holds no finite error")
    its = np.sort(d["iteration"].unique())
    n = its.size
    k = max(1, n // 3)
    early, late = its[:k], its[-k:]
    second = its[n // 2 :] if n > 1 else its
    e = d["error"].astype(float)
    rms_early = float(np.sqrt(np.mean(e[d["iteration"].isin(early)] ** 2)))
    rms_late = float(np.sqrt(np.mean(e[d["iteration"].isin(late)] ** 2)))
    flips, pairs = 0, 0
    for _, tr in d[d["iteration"].isin(second)].groupby("trial"):
        x = tr.sort_values("iteration")["error"].to_numpy(dtype=float)
        pairs += max(0, x.size - 1)
        flips += int(np.sum(x[1:] * x[:-1] < 0))
    flip = flips / pairs if pairs else math.nan
    tol = kn * noise
    if rms_late > rms_early + tol:
        verdict = "diverging"
    elif rms_late <= tol:
        verdict = "converged"
    elif pairs and flip >= 0.5:
        verdict = "oscillating"
    else:
        verdict = "not_settled"
    return Observation(verdict, rms_early, rms_late, flip, tol, k, int(d["trial"].nunique()))


@dataclass(frozen=True)
class Decay:
    """The error's observed decay per iteration (:func:`observed_decay`)."""

    rate: float  #: |e| shrinks by this factor per iteration (NaN: not measurable)
    low: float  #: 95 % bootstrap interval over trials (NaN where no draw could fit)
    high: float
    n_points: int  #: iterations the fit used, over all trials
    n_trials: int  #: trials with at least two of them

    def contains(self, rho: float) -> bool:
        """Whether ``rho`` lies in the interval (False where there is none)."""
        return bool(within_interval(rho, self.low, self.high))


#: rounding: an exact decay and the rho it equals differ in their last bits
_INTERVAL_EPS = 1e-9


def within_interval(value: Any, low: Any, high: Any) -> Any:
    """``low <= value <= high`` up to rounding (:data:`_INTERVAL_EPS`), elementwise for
    arrays; False where the interval is NaN."""
    v, lo, hi = (np.asarray(a, dtype=float) for a in (value, low, high))
    return (v >= lo - _INTERVAL_EPS) & (v <= hi + _INTERVAL_EPS)


def observed_decay(
    errors: pd.DataFrame,
    noise_hz: float,
    *,
    k_noise: float = 2.0,
    n_boot: int = 400,
    seed: int = 0,
) -> Decay:
    """The per-iteration factor by which trials' errors shrank, to set beside the predicted
    spectral radius: ``log|e|`` against the iteration, one least-squares line per trial with
    a slope common to all (each trial its own level), and ``rate = exp(slope)``.

    Only errors above ``k_noise * noise_hz`` enter: below it the decay cannot be read, the
    error having reached the plant's noise.  A trial needs two such iterations.  The interval
    draws the trials with replacement (``n_boot`` draws, ``seed``).  Near a linear plant the
    error goes as ``rho ** i``, so a rate whose interval excludes ``rho`` departs from the
    prediction; ``errors`` as :func:`classify_convergence` reads them.
    """
    _check_errors(errors)
    floor = _finite(k_noise, "k_noise") * _finite(noise_hz, "noise_hz")
    if floor < 0:
        raise ConfigError(f"noise_hz and k_noise must be >= 0, got {noise_hz!r}, {k_noise!r}")
    if isinstance(n_boot, bool) or not isinstance(n_boot, int) or n_boot < 0:
        raise ConfigError(f"n_boot must be an integer >= 0, got {n_boot!r}")
    e = errors["error"].to_numpy(dtype=float)
    d = errors[np.isfinite(e) & (np.abs(e) > floor)]
    trials = []
    for _, tr in d.groupby("trial", sort=True):
        if tr["iteration"].nunique() >= 2:
            x = tr["iteration"].to_numpy(dtype=float)
            trials.append((x - x.mean(), np.log(np.abs(tr["error"].to_numpy(dtype=float)))))
    if not trials:
        return Decay(math.nan, math.nan, math.nan, 0, 0)

    def slope(group: Sequence[tuple[np.ndarray, np.ndarray]]) -> float:
        sxx = sum(float(x @ x) for x, _ in group)
        return sum(float(x @ (y - y.mean())) for x, y in group) / sxx if sxx > 0 else math.nan

    rate = math.exp(slope(trials))
    lo = hi = math.nan
    if n_boot and len(trials) > 1:
        rng = np.random.default_rng(seed)
        draws = [slope([trials[i] for i in rng.integers(0, len(trials), len(trials))])
                 for _ in range(n_boot)]  # fmt: skip
        v = np.exp([b for b in draws if math.isfinite(b)])
        if v.size:
            lo, hi = (float(q) for q in np.percentile(v, [2.5, 97.5]))
    return Decay(rate, lo, hi, sum(x.size for x, _ in trials), len(trials))
