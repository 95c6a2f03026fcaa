"""The hand's kinematics and the operator's phase trajectory of a task.

:func:`planar_fk` / :func:`planar_ik` relate the follower's pitch chain (j1, j3 = j5 = 0)
to a hand pose; a :class:`TaskTrajectory` is a task's motion as :class:`Phase` s of hand
poses, played at the metronome's frequency (a :data:`vfilc.sim.operator.Trajectory`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from vfilc.core.config import (
    HOME_POSTURE,
    ConfigError,
    check_frequency,
)

__all__ = [
    "planar_fk",
    "planar_ik",
    "planar_ik_array",
    "Phase",
    "TaskTrajectory",
]


# --- kinematics of the follower's pitch chain (j1, j3 = j5 = 0) ---------------------------
# J2 at 0.105 m above the floor; J2 -> J4 0.25 m; J4 -> J6 0.25 m; J6 -> TCP 0.109 m.
_SHOULDER_Z = 0.105


_L1 = 0.25


_L2 = 0.25


_L3 = 0.109


#: A hand pose in the follower's base frame: TCP x, y, z (m), hand pitch ψ (rad, the hand
#: axis is (sin ψ cos j1, sin ψ sin j1, cos ψ): π points down, π/2 forward), J7 and gripper.
Pose = tuple[float, float, float, float, float, float]


def planar_fk(q: Sequence[float]) -> Pose:
    """Hand pose of learned-joint angles ``q`` (J3 and J5 at 0)."""
    j1, j2, j4, _, j6, j7, grip = (float(v) for v in q)
    a1 = -j2
    a2 = a1 - j4
    psi = a2 - j6
    r = _L1 * math.sin(a1) + _L2 * math.sin(a2) + _L3 * math.sin(psi)
    z = _SHOULDER_Z + _L1 * math.cos(a1) + _L2 * math.cos(a2) + _L3 * math.cos(psi)
    return (r * math.cos(j1), r * math.sin(j1), z, psi, j7, grip)


def planar_ik(pose: Sequence[float]) -> list[float]:
    """Learned-joint angles (j1 j2 j4 j5 j6 j7 grip) of a hand pose (elbow up, J5 = 0)."""
    x, y, z, psi, j7, grip = pose
    j1 = math.atan2(y, x)
    r = math.hypot(x, y)
    wr = r - _L3 * math.sin(psi)
    wz = z - _L3 * math.cos(psi) - _SHOULDER_Z
    d2 = wr * wr + wz * wz
    c = (d2 - _L1 * _L1 - _L2 * _L2) / (2.0 * _L1 * _L2)
    if not -1.0 <= c <= 1.0:
        raise ConfigError(f"hand pose {tuple(pose)} is out of the arm's reach")
    beta = math.acos(c)
    a1 = math.atan2(wr, wz) - math.atan2(_L2 * math.sin(beta), _L1 + _L2 * math.cos(beta))
    return [j1, -a1, -beta, 0.0, a1 + beta - psi, j7, grip]


def planar_ik_array(poses: np.ndarray) -> np.ndarray:
    """:func:`planar_ik` of every row of an ``(n, 6)`` array of hand poses: ``(n, 7)``."""
    p = np.asarray(poses, dtype=float)
    x, y, z, psi, j7, grip = (p[:, i] for i in range(6))
    j1 = np.arctan2(y, x)
    r = np.hypot(x, y)
    wr = r - _L3 * np.sin(psi)
    wz = z - _L3 * np.cos(psi) - _SHOULDER_Z
    c = (wr * wr + wz * wz - _L1 * _L1 - _L2 * _L2) / (2.0 * _L1 * _L2)
    if not np.all(np.abs(c) <= 1.0):
        bad = int(np.flatnonzero(np.abs(c) > 1.0)[0])
        raise ConfigError(f"hand pose {tuple(p[bad])} is out of the arm's reach")
    beta = np.arccos(c)
    a1 = np.arctan2(wr, wz) - np.arctan2(_L2 * np.sin(beta), _L1 + _L2 * np.cos(beta))
    zero = np.zeros_like(j1)
    return np.stack([j1, -a1, -beta, zero, a1 + beta - psi, j7, grip], axis=1)


_HOME_POSE: Pose = planar_fk(HOME_POSTURE)


def _smooth(x: float) -> float:
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    return x * x * x * (10.0 + x * (-15.0 + 6.0 * x))


@dataclass(frozen=True)
class Phase:
    """One phase of the operator's procedure, ``start`` to ``end`` in seconds."""

    name: str
    start: float
    end: float


class TaskTrajectory:
    """The operator's task-phase trajectory θ^d(t), ω^d(t) for the leader.

    A sequence of hand poses reached one after the other (each phase a quintic blend in
    the hand's pose), then the periodic motion at the metronome frequency, whose amplitude
    ramps in over ``ramp_s``.  The hand pose is turned into joint angles by
    :func:`planar_ik`; ω^d is its central difference.  Callable as a
    :data:`vfilc.sim.operator.Trajectory`.
    """

    def __init__(
        self,
        frequency: float,
        start: Pose,
        keyframes: Sequence[tuple[str, float, Pose]],
        periodic_name: str,
        periodic: Callable[[float], Sequence[float]],
        *,
        amplitude: float = 1.0,
        ramp_s: float = 1.0,
        wobble: Sequence[tuple[float, float, float]] = (),
    ) -> None:
        self.frequency = check_frequency(frequency)
        if not (math.isfinite(amplitude) and amplitude >= 0.0):
            raise ConfigError(f"amplitude must be a finite scale >= 0, got {amplitude!r}")
        self.amplitude = float(amplitude)
        self._poses: list[Pose] = [tuple(float(v) for v in start)]  # type: ignore[list-item]
        self._times = [0.0]
        phases = []
        t = 0.0
        for name, duration, pose in keyframes:
            phases.append(Phase(name, t, t + duration))
            t += duration
            self._poses.append(tuple(float(v) for v in pose))  # type: ignore[arg-type]
            self._times.append(t)
        self.periodic_start = t
        phases.append(Phase(periodic_name, t, math.inf))
        self.phases: tuple[Phase, ...] = tuple(phases)
        self._periodic = periodic
        self._ramp = ramp_s
        self._wobble = tuple(wobble)
        self._w = 2.0 * math.pi * self.frequency

    def phase(self, t: float) -> str:
        """Name of the phase at time ``t``."""
        for p in self.phases:
            if t < p.end:
                return p.name
        return self.phases[-1].name

    def pose(self, t: float) -> Pose:
        """The hand pose the operator aims at, at time ``t``."""
        times, poses = self._times, self._poses
        if t < self.periodic_start:
            k = 1
            while times[k] <= t:
                k += 1
            s = _smooth((t - times[k - 1]) / (times[k] - times[k - 1]))
            a, b = poses[k - 1], poses[k]
            return tuple(a[i] + s * (b[i] - a[i]) for i in range(6))  # type: ignore[return-value]
        tp = t - self.periodic_start
        phi = self._w * tp
        for amp, f, c in self._wobble:
            phi += amp * math.sin(2.0 * math.pi * f * t + c)
        r = self.amplitude * _smooth(tp / self._ramp)
        off = self._periodic(phi)
        base = poses[-1]
        return tuple(base[i] + r * off[i] for i in range(6))  # type: ignore[return-value]

    def __call__(self, t: float) -> tuple[list[float], list[float]]:
        h = 1e-3
        q = planar_ik(self.pose(t))
        qp = planar_ik(self.pose(t + h))
        qm = planar_ik(self.pose(max(t - h, 0.0)))
        span = h + min(h, t) if t > 0.0 else h
        return q, [(a - b) / span for a, b in zip(qp, qm, strict=True)]

    def poses(self, times: np.ndarray) -> np.ndarray:
        """:meth:`pose` at every time of ``times`` at once: an ``(n, 6)`` array."""
        t = np.asarray(times, dtype=float)
        out = np.empty((t.size, 6))
        times_k = np.asarray(self._times)
        poses = np.asarray(self._poses)
        pre = t < self.periodic_start
        if pre.any():
            tp = t[pre]
            k = np.searchsorted(times_k, tp, side="right")
            x = (tp - times_k[k - 1]) / (times_k[k] - times_k[k - 1])
            x = np.clip(x, 0.0, 1.0)
            s = x * x * x * (10.0 + x * (-15.0 + 6.0 * x))
            out[pre] = poses[k - 1] + s[:, None] * (poses[k] - poses[k - 1])
        per = ~pre
        if per.any():
            tt = t[per]
            tp = tt - self.periodic_start
            phi = self._w * tp
            for amp, f, c in self._wobble:
                phi = phi + amp * np.sin(2.0 * math.pi * f * tt + c)
            x = np.clip(tp / self._ramp, 0.0, 1.0)
            r = self.amplitude * x * x * x * (10.0 + x * (-15.0 + 6.0 * x))
            off = self._periodic(phi)
            for i in range(6):
                out[per, i] = poses[-1][i] + r * off[i]
        return out

    def sample(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """θ^d and ω^d at every time of ``times`` (``(n, 7)`` arrays), as ``__call__`` gives
        them one at a time (the same poses, IK and central difference, vectorised)."""
        t = np.asarray(times, dtype=float)
        h = 1e-3
        q = planar_ik_array(self.poses(t))
        qp = planar_ik_array(self.poses(t + h))
        qm = planar_ik_array(self.poses(np.maximum(t - h, 0.0)))
        span = np.where(t > 0.0, h + np.minimum(h, t), h)
        return q, (qp - qm) / span[:, None]
