"""VFIL resampling (Setup of Learning Models) and the non-VFIL baseline.

VFIL trains one model at a single base motion frequency ``f0``.  A
demonstration of motion frequency ``f`` recorded at 500 Hz is first
resampled by linear interpolation to ``500 f / f0`` Hz and then cut into
every 20th sample at 20 temporal offsets.  Stepped at ``F = 25`` Hz, each of
these sequences plays the motion at ``f0``: one motion period always spans
``F / f0`` model steps.  In real time the kept samples lie ``f0 / (F f)`` s
apart, i.e. the demonstration is sampled at ``F f / f0`` Hz.  Angular
velocities are scaled by ``f0 / f`` so that they remain the time derivative of
the angles in the model's time.  Torques are left alone.

The non-VFIL baseline keeps real time: 500 Hz to 25 Hz at 20 offsets, no
velocity scaling.  Both keep the demonstration's frequency label.

At run time the same relation is used the other way round: a model asked for
``f_ref`` is stepped at ``f_ref F / f0`` Hz and its velocities are scaled by
``f_ref / f0`` back into real time (:func:`model_step_hz`,
:func:`velocity_to_model`, :func:`velocity_from_model`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from vfilc.core.config import CONTROL_HZ, MODEL_HZ, N_OFFSETS, ConfigError, check_frequency

__all__ = [
    "ResampledEpisode",
    "resample_linear",
    "vfil_resample",
    "non_vfil_resample",
    "model_step_hz",
    "velocity_to_model",
    "velocity_from_model",
]


@dataclass(frozen=True)
class ResampledEpisode:
    """One training sequence cut from a demonstration."""

    data: np.ndarray  #: (T, D) samples, one per model step
    label: float  #: the demonstration's motion frequency (Hz)
    offset: int  #: which of the temporal offsets (0 .. n_offsets-1)
    real_hz: float  #: rate of the samples in the demonstration's real time
    model_hz: float  #: rate at which the model is stepped through them (F)


def _as_2d(x: np.ndarray) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.ndim == 1:
        a = a[:, None]
    if a.ndim != 2 or a.shape[0] < 2:
        raise ConfigError(f"episode must be a (T, D) array with T >= 2, got shape {a.shape}")
    return a


def resample_linear(x: np.ndarray, src_hz: float, dst_hz: float) -> np.ndarray:
    """Resample a (T, D) series from ``src_hz`` to ``dst_hz`` by linear interpolation.

    Sample ``n`` of the result lies at time ``n / dst_hz``; samples past the
    last source time are not extrapolated.
    """
    src_hz = check_frequency(src_hz, "src_hz")
    dst_hz = check_frequency(dst_hz, "dst_hz")
    a = _as_2d(x)
    t_src = np.arange(a.shape[0]) / src_hz
    n_dst = int(np.floor(t_src[-1] * dst_hz + 1e-9)) + 1
    t_dst = np.arange(n_dst) / dst_hz
    out = np.empty((n_dst, a.shape[1]))
    for j in range(a.shape[1]):
        out[:, j] = np.interp(t_dst, t_src, a[:, j])
    return out


def _check_columns(cols: Sequence[int], width: int) -> list[int]:
    out = [int(c) for c in cols]
    bad = [c for c in out if not (-width <= c < width)]
    if bad:
        raise ConfigError(f"velocity_cols {bad} out of range for {width} columns")
    return out


def _offsets(a: np.ndarray, step: int, n_offsets: int) -> list[np.ndarray]:
    if n_offsets < 1 or n_offsets > step:
        raise ConfigError(f"n_offsets must be between 1 and {step}, got {n_offsets}")
    return [a[k::step] for k in range(n_offsets)]


def _step(hz: float, model_hz: float) -> int:
    ratio = hz / model_hz
    step = int(round(ratio))
    if step < 1 or abs(ratio - step) > 1e-9:
        raise ConfigError(f"hz / model_hz must be an integer, got {hz} / {model_hz}")
    return step


def vfil_resample(
    x: np.ndarray,
    f: float,
    f0: float,
    *,
    velocity_cols: Sequence[int] = (),
    hz: float = CONTROL_HZ,
    model_hz: float = MODEL_HZ,
    n_offsets: int = N_OFFSETS,
) -> list[ResampledEpisode]:
    """VFIL: normalise an episode of motion frequency ``f`` to the base frequency ``f0``.

    ``x`` is (T, D) at ``hz``; ``velocity_cols`` are the columns that hold
    angular velocities and get scaled by ``f0 / f``.
    """
    f = check_frequency(f, "f")
    f0 = check_frequency(f0, "f0")
    hz = check_frequency(hz, "hz")
    model_hz = check_frequency(model_hz, "model_hz")
    a = _as_2d(x)
    cols = _check_columns(velocity_cols, a.shape[1])
    step = _step(hz, model_hz)
    r = resample_linear(a, hz, hz * f / f0)
    if cols:
        r[:, cols] *= f0 / f
    real_hz = model_hz * f / f0
    return [
        ResampledEpisode(seq, f, k, real_hz, model_hz)
        for k, seq in enumerate(_offsets(r, step, n_offsets))
    ]


def non_vfil_resample(
    x: np.ndarray,
    f: float,
    *,
    hz: float = CONTROL_HZ,
    model_hz: float = MODEL_HZ,
    n_offsets: int = N_OFFSETS,
) -> list[ResampledEpisode]:
    """The non-VFIL baseline: real time, ``hz`` down to ``model_hz`` at ``n_offsets`` offsets."""
    f = check_frequency(f, "f")
    hz = check_frequency(hz, "hz")
    model_hz = check_frequency(model_hz, "model_hz")
    a = _as_2d(x)
    step = _step(hz, model_hz)
    return [
        ResampledEpisode(seq.copy(), f, k, model_hz, model_hz)
        for k, seq in enumerate(_offsets(a, step, n_offsets))
    ]


def model_step_hz(f_ref: float, f0: float, model_hz: float = MODEL_HZ) -> float:
    """The model's sampling frequency ``f_ref F / f0`` for a reference ``f_ref``."""
    return (
        check_frequency(f_ref, "f_ref")
        * check_frequency(model_hz, "model_hz")
        / (check_frequency(f0, "f0"))
    )


def velocity_to_model(dq: np.ndarray, f: float, f0: float) -> np.ndarray:
    """Real-time angular velocity at motion frequency ``f`` -> the model's time (x f0/f)."""
    return np.asarray(dq, dtype=float) * (check_frequency(f0, "f0") / check_frequency(f, "f"))


def velocity_from_model(dq: np.ndarray, f: float, f0: float) -> np.ndarray:
    """The model's angular velocity -> real time at motion frequency ``f`` (x f/f0)."""
    return np.asarray(dq, dtype=float) * (check_frequency(f, "f") / check_frequency(f0, "f0"))
