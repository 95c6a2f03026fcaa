"""The saved states of one attempt, for a video: :class:`Rollout`, its ``.npz`` file and the
500 Hz loop's :class:`RolloutRecorder`.

A run keeps its states for a video as a :class:`Rollout`: the times ``(n,)`` and the
``qpos`` ``(n, nq)`` (float32) of a scene sampled at :data:`~vfilc.core.config.VIDEO_FPS`, plus
the placement of the scene's fixed bodies (the tasks move the surface, the mortar and the
rack by the seed's initial-state noise in ``model.body_pos``, which ``qpos`` does not
hold) and a few JSON fields (task, condition, method, iteration, f_res...).  One attempt is
one ``.npz`` file (:func:`save_rollout`, :func:`load_rollout`); a 500 Hz loop fills one
with :class:`RolloutRecorder`, which keeps every ``CONTROL_HZ // VIDEO_FPS``-th tick.
Videos are drawn from these files alone (:mod:`vfilc.media.render`), so no run is repeated.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from vfilc.core.cache import atomic_write
from vfilc.core.config import (
    CONTROL_HZ,
    VIDEO_FPS,
    ConfigError,
)

__all__ = [
    "ROLLOUT_FORMAT",
    "Rollout",
    "RolloutRecorder",
    "save_rollout",
    "load_rollout",
]


#: the ``format`` field of a rollout file, and its layout version
ROLLOUT_FORMAT: str = "vfilc-rollout"


_ROLLOUT_VERSION = 1


_ROLLOUT_KEYS = ("format", "version", "fps", "times", "qpos", "body_pos", "body_quat", "meta")


def _check_fps(value: object, name: str = "fps") -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise ConfigError(f"{name} must be a number of frames per second > 0, got {value!r}")
    fps = float(value)
    if not (math.isfinite(fps) and 0.0 < fps <= CONTROL_HZ):
        raise ConfigError(f"{name} must be in (0, {CONTROL_HZ}] frames per second, got {value!r}")
    return fps


def _check_meta(meta: object) -> dict[str, Any]:
    if meta is None:
        return {}
    if not isinstance(meta, Mapping) or not all(isinstance(k, str) for k in meta):
        raise ConfigError(f"meta must be a mapping with string keys, got {meta!r}")
    try:
        text = json.dumps(dict(meta), sort_keys=True, allow_nan=False)
    except (TypeError, ValueError) as err:
        raise ConfigError(
            f"meta must hold JSON values only (str, number, bool, list): {err}"
        ) from None
    return json.loads(text)


@dataclasses.dataclass(frozen=True, eq=False)
class Rollout:
    """The states of one attempt, for a video.

    ``times`` (n,) float64 s, evenly spaced at ``1 / fps`` (they need not start at 0);
    ``qpos`` (n, nq) float32; ``body_pos`` (nbody, 3) and ``body_quat`` (nbody, 4) the
    model's body placement while it ran, or None to keep the model's own; ``meta`` JSON
    fields.  Every field is checked on construction.
    """

    times: np.ndarray
    qpos: np.ndarray
    fps: float = VIDEO_FPS
    body_pos: np.ndarray | None = None
    body_quat: np.ndarray | None = None
    meta: Mapping[str, Any] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        fps = _check_fps(self.fps)
        times = np.asarray(self.times, dtype=np.float64)
        if times.ndim != 1 or times.size == 0:
            raise ConfigError(f"times must be a non-empty 1-D array, got shape {times.shape}")
        if not np.all(np.isfinite(times)):
            raise ConfigError("times must be finite")
        qpos = np.asarray(self.qpos)
        if qpos.ndim != 2 or qpos.shape[0] != times.size or qpos.shape[1] == 0:
            raise ConfigError(
                f"qpos must have shape (n, nq) with n = len(times) = {times.size}, got {qpos.shape}"
            )
        qpos = qpos.astype(np.float32)
        if not np.all(np.isfinite(qpos)):
            bad = int(np.flatnonzero(~np.all(np.isfinite(qpos), axis=1))[0])
            raise ConfigError(
                f"qpos must be finite; row {bad} (t = {times[bad]:.3f} s) is not "
                "(keep the states before a run became unstable)"
            )
        if times.size > 1:
            step = np.diff(times)
            if np.any(np.abs(step - 1.0 / fps) > 1e-3 / fps):
                k = int(np.flatnonzero(np.abs(step - 1.0 / fps) > 1e-3 / fps)[0])
                raise ConfigError(
                    f"times must be evenly spaced at 1/fps = {1.0 / fps:.6f} s; the step after "
                    f"row {k} (t = {times[k]:.6f} s) is {step[k]:.6f} s"
                )
        body = []
        for name, width in (("body_pos", 3), ("body_quat", 4)):
            value = getattr(self, name)
            if value is not None:
                value = np.asarray(value, dtype=np.float64)
                if value.ndim != 2 or value.shape[1] != width or not np.all(np.isfinite(value)):
                    raise ConfigError(
                        f"{name} must be a finite (nbody, {width}) array, got shape {value.shape}"
                    )
            body.append(value)
        if body[0] is not None and body[1] is not None and body[0].shape[0] != body[1].shape[0]:
            raise ConfigError(
                f"body_pos and body_quat must have one row per body, got {body[0].shape[0]} "
                f"and {body[1].shape[0]}"
            )
        times.flags.writeable = False
        qpos.flags.writeable = False
        object.__setattr__(self, "fps", fps)
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "qpos", qpos)
        object.__setattr__(self, "body_pos", body[0])
        object.__setattr__(self, "body_quat", body[1])
        object.__setattr__(self, "meta", _check_meta(self.meta))

    @classmethod
    def from_model(
        cls,
        model: mujoco.MjModel,
        times: Sequence[float] | np.ndarray,
        qpos: Sequence[Sequence[float]] | np.ndarray,
        *,
        fps: float = VIDEO_FPS,
        meta: Mapping[str, Any] | None = None,
    ) -> Rollout:
        """States of ``model``: its current body placement is kept, ``nq`` is checked."""
        ro = cls(times, qpos, fps, model.body_pos.copy(), model.body_quat.copy(), meta or {})
        ro.check_model(model)
        return ro

    @property
    def n(self) -> int:
        return int(self.times.size)

    @property
    def nq(self) -> int:
        return int(self.qpos.shape[1])

    @property
    def duration(self) -> float:
        """Seconds covered, ``n / fps`` (each state shown for one frame)."""
        return self.n / self.fps

    def check_model(self, model: mujoco.MjModel) -> None:
        """Refuse a model whose ``nq`` or number of bodies is not this rollout's."""
        if model.nq != self.nq:
            raise ConfigError(
                f"the rollout has nq = {self.nq} but the model has nq = {model.nq}: it was "
                "recorded in another scene (task, condition or mode)"
            )
        for name, value in (("body_pos", self.body_pos), ("body_quat", self.body_quat)):
            if value is not None and value.shape[0] != model.nbody:
                raise ConfigError(
                    f"the rollout's {name} has {value.shape[0]} bodies but the model has "
                    f"{model.nbody}: it was recorded in another scene"
                )

    def window(self, start: float | None = None, duration: float | None = None) -> Rollout:
        """The states with ``start <= t < start + duration`` (times kept as they are)."""
        t0 = float(self.times[0]) if start is None else float(start)
        t1 = math.inf if duration is None else t0 + float(duration)
        keep = (self.times >= t0 - 0.25 / self.fps) & (self.times < t1 - 0.25 / self.fps)
        if not keep.any():
            raise ConfigError(
                f"no state in [{t0:.2f}, {t1:.2f}) s; the rollout covers "
                f"{self.times[0]:.2f} to {self.times[-1]:.2f} s"
            )
        return dataclasses.replace(self, times=self.times[keep], qpos=self.qpos[keep])


class RolloutRecorder:
    """Keep the states of a run at ``fps`` for a video: call :meth:`record` every tick.

    ``record(t, data.qpos)`` stores a copy when ``t`` is on the ``1/fps`` grid (to half a
    control tick) and returns whether it did; with ``fps`` dividing ``CONTROL_HZ`` that is
    every ``CONTROL_HZ // fps``-th tick.  The model's body placement is taken at the first
    stored state, so make the recorder after ``env.reset()`` and before the first step.
    """

    def __init__(self, model: mujoco.MjModel, *, fps: float = VIDEO_FPS) -> None:
        self.fps = _check_fps(fps)
        if abs(CONTROL_HZ / self.fps - round(CONTROL_HZ / self.fps)) > 1e-9:
            raise ConfigError(
                f"fps must divide the control rate {CONTROL_HZ} Hz (e.g. 25, 20, 10), got {fps!r}"
            )
        self.model = model
        self._times: list[float] = []
        self._qpos: list[np.ndarray] = []
        self._last_k: int | None = None
        self._body: tuple[np.ndarray, np.ndarray] | None = None

    def __len__(self) -> int:
        return len(self._times)

    def record(self, t: float, qpos: np.ndarray) -> bool:
        """Store ``qpos`` if ``t`` is a frame time; refuse a frame skipped or out of order."""
        k = round(t * self.fps)
        if abs(t - k / self.fps) > 0.5 / CONTROL_HZ or k == self._last_k:
            return False
        if self._last_k is not None and k != self._last_k + 1:
            raise ConfigError(
                f"record() went from frame {self._last_k} to frame {k} (t = {t:.4f} s): call it "
                "once per control tick, in order, through one run"
            )
        q = np.array(qpos, dtype=np.float32)
        if q.shape != (self.model.nq,):
            raise ConfigError(f"qpos must have shape ({self.model.nq},), got {q.shape}")
        if self._body is None:
            self._body = (self.model.body_pos.copy(), self.model.body_quat.copy())
        self._last_k = k
        self._times.append(k / self.fps)
        self._qpos.append(q)
        return True

    def rollout(self, **meta: Any) -> Rollout:
        """What was recorded, with ``meta`` (JSON values)."""
        if not self._times:
            raise ConfigError("nothing recorded: record() never met a frame time")
        assert self._body is not None
        return Rollout(
            np.array(self._times),
            np.stack(self._qpos),
            self.fps,
            self._body[0],
            self._body[1],
            meta,
        )


def _check_npz_path(path: Path | str, name: str = "path") -> Path:
    p = Path(path)
    if p.suffix != ".npz":
        raise ConfigError(f"{name} must name a .npz file, got {str(path)!r}")
    return p


def save_rollout(path: Path | str, rollout: Rollout) -> Path:
    """Write ``rollout`` to ``path`` (``.npz``, compressed, atomically); return the path."""
    p = _check_npz_path(path)
    if not isinstance(rollout, Rollout):
        raise ConfigError(f"rollout must be a Rollout, got {type(rollout).__name__}")
    arrays: dict[str, np.ndarray] = {
        "format": np.array(ROLLOUT_FORMAT),
        "version": np.array(_ROLLOUT_VERSION),
        "fps": np.array(rollout.fps),
        "times": rollout.times,
        "qpos": rollout.qpos,
        "body_pos": np.zeros((0, 3)) if rollout.body_pos is None else rollout.body_pos,
        "body_quat": np.zeros((0, 4)) if rollout.body_quat is None else rollout.body_quat,
        "meta": np.array(json.dumps(rollout.meta, sort_keys=True)),
    }
    return atomic_write(p, lambda fh: np.savez_compressed(fh, **arrays))


def load_rollout(path: Path | str, model: mujoco.MjModel | None = None) -> Rollout:
    """Read a rollout written by :func:`save_rollout`; check it against ``model`` if given."""
    p = _check_npz_path(path)
    if not p.is_file():
        raise ConfigError(f"rollout file {p} does not exist")
    try:
        with np.load(p, allow_pickle=False) as z:
            missing = [k for k in _ROLLOUT_KEYS if k not in z.files]
            if missing:
                raise ConfigError(f"{p} is not a rollout file: it lacks {missing}")
            fields = {k: z[k] for k in _ROLLOUT_KEYS}
    except (OSError, ValueError) as err:
        if isinstance(err, ConfigError):
            raise
        raise ConfigError(f"{p} is not a readable .npz file: {err}") from None
    if str(fields["format"]) != ROLLOUT_FORMAT:
        raise ConfigError(f"{p} is not a rollout file (format {str(fields['format'])!r})")
    if int(fields["version"]) != _ROLLOUT_VERSION:
        raise ConfigError(
            f"{p} has rollout layout version {int(fields['version'])}; this code reads "
            f"version {_ROLLOUT_VERSION}: record the run again"
        )
    try:
        ro = Rollout(
            fields["times"],
            fields["qpos"],
            float(fields["fps"]),
            fields["body_pos"] if fields["body_pos"].shape[0] else None,
            fields["body_quat"] if fields["body_quat"].shape[0] else None,
            json.loads(str(fields["meta"])),
        )
    except ConfigError as err:
        raise ConfigError(f"{p}: {err}") from None
    if model is not None:
        try:
            ro.check_model(model)
        except ConfigError as err:
            raise ConfigError(f"{p}: {err}") from None
    return ro
