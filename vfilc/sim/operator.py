"""A simulated human operator holding the leader during data collection.

The operator is an impedance: per learned joint a spring K and damper B pull the leader
toward the task trajectory θ^d(t), ``τ_h = K(θ^d − θ_l) + B(ω^d − ω_l)``, applied to the
leader's joints.  Because it is an impedance and not a position source, the operator
*feels* what the follower touches: when the follower is blocked, the four-channel
controller holds the leader back and the spring stretches.

The trajectory is timed by a metronome frequency f (the demonstrations' 0.4 to 1.2 Hz, the
trials' up to 2.0 Hz); the default is a sinusoid in joint space about the home posture, and
any ``t -> (θ^d, ω^d)`` function can be plugged in.  Person-to-person variability
(amplitude and phase jitter, arm stiffness) is drawn from a seeded generator, so a seed
names one operator and the same seed reproduces the same demonstration.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from vfilc.core.config import (
    HOME_POSTURE,
    LEARNED_JOINTS,
    ConfigError,
    check_frequency,
    check_seed,
)
from vfilc.sim.control import SIM_PARAMS, BilateralController, ControlParams
from vfilc.sim.loop import BilateralLog, run_bilateral
from vfilc.sim.robot import BilateralScene, ContactBox, load_bilateral_scene

__all__ = [
    "Trajectory",
    "DEFAULT_AMPLITUDE",
    "HAND_BANDWIDTH_HZ",
    "Variability",
    "Operator",
    "sinusoid",
    "press",
    "make_operator",
    "demonstrate",
    "SweepPoint",
    "tracking_sweep",
]

_N = len(LEARNED_JOINTS)

#: A task trajectory: time (s) -> (θ^d, ω^d) of the learned joints.
Trajectory = Callable[[float], tuple[list[float], list[float]]]

#: Joint-space amplitude (rad) of the default sinusoid, per ``LEARNED_JOINTS``.  J1 sweeps
#: ±0.4 rad, so its peak speed 2π f·0.4 passes the 4.8171 rad/s limit near 1.9 Hz.
DEFAULT_AMPLITUDE: tuple[float, ...] = (0.4, 0.15, 0.25, 0.2, 0.25, 0.3, 0.15)
#: Bandwidth of the operator's arm impedance on the inertia it feels through the four-channel
#: controller, M = 2J/Kf: K = M(2π f_h)², B = 2ζM(2π f_h), ζ = 0.7.
HAND_BANDWIDTH_HZ: float = 3.0


def _smoothstep(x: float) -> tuple[float, float]:
    """Quintic 0 -> 1 on [0, 1] and its derivative (zero velocity and acceleration ends)."""
    if x <= 0.0:
        return 0.0, 0.0
    if x >= 1.0:
        return 1.0, 0.0
    return x * x * x * (10.0 + x * (-15.0 + 6.0 * x)), 30.0 * x * x * (1.0 - x) * (1.0 - x)


def _check7(values: Sequence[float], name: str) -> list[float]:
    out = [float(v) for v in values]
    if len(out) != _N or not all(math.isfinite(v) for v in out):
        raise ConfigError(f"{name} needs {_N} finite numbers ({LEARNED_JOINTS}), got {values!r}")
    return out


def sinusoid(
    frequency: float,
    amplitude: Sequence[float] = DEFAULT_AMPLITUDE,
    center: Sequence[float] = HOME_POSTURE,
    phase: Sequence[float] | None = None,
    ramp_s: float = 1.0,
) -> Trajectory:
    """``θ^d = c + r(t)·A·sin(2π f t + φ)`` with a smooth amplitude ramp r over ``ramp_s``."""
    f = check_frequency(frequency)
    amp = _check7(amplitude, "amplitude")
    c = _check7(center, "center")
    ph = _check7(phase if phase is not None else [0.0] * _N, "phase")
    if not (math.isfinite(ramp_s) and ramp_s > 0.0):
        raise ConfigError(f"ramp_s must be > 0 s, got {ramp_s!r}")
    w = 2.0 * math.pi * f
    sin, cos = math.sin, math.cos

    def trajectory(t: float) -> tuple[list[float], list[float]]:
        r, dr = _smoothstep(t / ramp_s)
        dr /= ramp_s
        th, om = [0.0] * _N, [0.0] * _N
        for i in range(_N):
            x = w * t + ph[i]
            s = sin(x)
            th[i] = c[i] + r * amp[i] * s
            om[i] = amp[i] * (dr * s + r * w * cos(x))
        return th, om

    return trajectory


def press(
    delta: Sequence[float],
    center: Sequence[float] = HOME_POSTURE,
    ramp_s: float = 1.0,
    start_s: float = 0.0,
) -> Trajectory:
    """Move smoothly from ``center`` by ``delta`` over ``ramp_s`` after ``start_s``, then hold.

    Aimed past a surface, this makes the follower press on it statically.
    """
    dl = _check7(delta, "delta")
    c = _check7(center, "center")
    if not (math.isfinite(ramp_s) and ramp_s > 0.0):
        raise ConfigError(f"ramp_s must be > 0 s, got {ramp_s!r}")

    def trajectory(t: float) -> tuple[list[float], list[float]]:
        r, dr = _smoothstep((t - start_s) / ramp_s)
        dr /= ramp_s
        return [c[i] + r * dl[i] for i in range(_N)], [dr * dl[i] for i in range(_N)]

    return trajectory


@dataclass(frozen=True)
class Variability:
    """Spread of the seeded person-to-person draws.

    ``amplitude``: relative std of each joint's amplitude; ``phase``: std of each joint's
    phase (rad); ``stiffness``: std of the log of the operator's overall arm stiffness.
    """

    amplitude: float = 0.1
    phase: float = 0.15
    stiffness: float = 0.2


@dataclass(frozen=True)
class Operator:
    """Impedance ``τ_h = K(θ^d − θ) + B(ω^d − ω)`` on the leader's learned joints."""

    trajectory: Trajectory
    stiffness: tuple[float, ...]
    damping: tuple[float, ...]
    seed: int | None = None

    def torque(self, t: float, theta: Sequence[float], omega: Sequence[float]) -> list[float]:
        """Operator torque (N·m) on the leader at time ``t`` given its true θ and ω."""
        th, om = self.trajectory(t)
        k, b = self.stiffness, self.damping
        return [k[i] * (th[i] - theta[i]) + b[i] * (om[i] - omega[i]) for i in range(_N)]

    def targets(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """θ^d and ω^d at every time of ``times`` (``(n, 7)`` each): what the hand aims at.

        Uses the trajectory's vectorised ``sample`` when it has one (the task trajectories),
        otherwise asks it time by time."""
        t = np.asarray(times, dtype=float)
        sample = getattr(self.trajectory, "sample", None)
        if sample is not None:
            return sample(t)
        th, om = np.empty((t.size, _N)), np.empty((t.size, _N))
        for k, tk in enumerate(t):
            th[k], om[k] = self.trajectory(float(tk))
        return th, om


def make_operator(
    frequency: float = 0.6,
    seed: int = 0,
    trajectory: Trajectory | None = None,
    amplitude: Sequence[float] = DEFAULT_AMPLITUDE,
    center: Sequence[float] = HOME_POSTURE,
    variability: Variability = Variability(),
    bandwidth_hz: float = HAND_BANDWIDTH_HZ,
    params: ControlParams = SIM_PARAMS,
) -> Operator:
    """One seeded operator following the metronome at ``frequency`` Hz.

    Without ``trajectory`` the task is :func:`sinusoid` with per-joint amplitude and phase
    jittered by ``variability``; with one, only the stiffness draw applies.  ``seed=0`` with
    zero variability is the nominal operator.  The impedance is scaled to the inertia the
    operator feels through the controller of ``params``, 2J/Kf per joint.
    """
    f = check_frequency(frequency)
    s = check_seed(seed)
    fh = check_frequency(bandwidth_hz, "bandwidth_hz")
    rng = np.random.default_rng(s)
    amp_scale = 1.0 + variability.amplitude * rng.standard_normal(_N)
    phase = variability.phase * rng.standard_normal(_N)
    k_scale = math.exp(variability.stiffness * float(rng.standard_normal()))
    if trajectory is None:
        base = _check7(amplitude, "amplitude")
        amp = [a * max(float(x), 0.2) for a, x in zip(base, amp_scale, strict=True)]
        trajectory = sinusoid(f, amp, center, phase.tolist())
    wh = 2.0 * math.pi * fh
    felt = [2.0 * j / kf for j, kf in zip(params.inertia, params.kf, strict=True)]
    stiffness = tuple(k_scale * m * wh * wh for m in felt)
    damping = tuple(math.sqrt(k_scale) * 2.0 * 0.7 * m * wh for m in felt)
    return Operator(trajectory, stiffness, damping, s)


def demonstrate(
    frequency: float = 0.6,
    seed: int = 0,
    duration: float = 8.0,
    contact_box: ContactBox | None = None,
    trajectory: Trajectory | None = None,
    params: ControlParams = SIM_PARAMS,
    log_every: int = 1,
) -> tuple[BilateralScene, BilateralLog, BilateralController]:
    """One demonstration: a fresh leader-follower scene, operator ``seed`` at ``frequency``."""
    if not (math.isfinite(duration) and duration > 0.0):
        raise ConfigError(f"duration must be > 0 s, got {duration!r}")
    scene = load_bilateral_scene(contact_box=contact_box)
    op = make_operator(frequency, seed, trajectory=trajectory, params=params)
    log, ctrl = run_bilateral(scene, op, duration, params=params, log_every=log_every)
    return scene, log, ctrl


@dataclass(frozen=True)
class SweepPoint:
    """Bilateral tracking at one metronome frequency (RMS after the settling time)."""

    frequency: float
    rms_dtheta: tuple[float, ...]  #: RMS |θ_f − θ_l| per learned joint (rad)
    rms_tau_sum: tuple[float, ...]  #: RMS |τ_f + τ_l| per learned joint (N·m)
    peak_speed: float  #: largest estimated |ω| of either arm (rad/s)
    speed_limit: bool  #: the ``speed_limit`` failure was raised
    first_speed_limit: tuple | None  #: (time, arm, joint, ω) of the first violation
    saturated: bool  #: some command was clipped at the stall torque


def tracking_sweep(
    frequencies: Sequence[float],
    seed: int = 1,
    duration: float = 6.0,
    settle_s: float = 2.0,
    params: ControlParams = SIM_PARAMS,
) -> list[SweepPoint]:
    """Free-motion demonstrations over ``frequencies``: tracking, speed limit, saturation."""
    if not (0.0 <= settle_s < duration):
        raise ConfigError(f"settle_s must be in [0, duration), got {settle_s!r}")
    out = []
    for f in frequencies:
        _, log, _ = demonstrate(check_frequency(f), seed, duration, params=params)
        keep = log.t >= settle_s
        d = log.theta_f[keep] - log.theta_l[keep]
        ts = log.tau_f[keep] + log.tau_l[keep]
        peak = float(max(np.abs(log.omega_l).max(), np.abs(log.omega_f).max()))
        lim = log.limits
        out.append(
            SweepPoint(
                frequency=float(f),
                rms_dtheta=tuple(np.sqrt((d**2).mean(0)).tolist()),
                rms_tau_sum=tuple(np.sqrt((ts**2).mean(0)).tolist()),
                peak_speed=peak,
                speed_limit=bool(lim["speed_limit"]),
                first_speed_limit=lim["first_speed_limit"],  # type: ignore[arg-type]
                saturated=bool(lim["torque_saturation"]),
            )
        )
    return out
