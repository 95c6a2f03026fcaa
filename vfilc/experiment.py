"""Autonomous runs: the learned model in the leader's place, stepped at its own clock.

In an autonomous run the follower is driven by the model's predicted leader
response (angle, velocity, torque).  The controller still runs at 500 Hz;
the model runs slower, at

* ``f_ref F / f0`` Hz for VFIL and VFILC (F = 25 Hz), so that a model that
  has only ever seen motion at ``f0`` plays it back at ``f_ref``, and
* a fixed ``F`` = 25 Hz for the non-VFIL baseline.

Model steps are snapped to the nearest 500 Hz tick; between two steps the
model's outputs are held (zeroth-order hold), and its inputs are read at the
step's tick.  VFILC changes both the frequency label and the sampling
frequency with ``f_ref``; non-VFIL keeps the label at the command.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np

from .config import (
    CONTROL_HZ,
    EPISODE_S,
    LEARNED_JOINTS,
    MODEL_HZ,
    ConfigError,
    check_frequency,
)
from .control import AutonomousController
from .frequency import measure_frequency

__all__ = [
    "METHODS",
    "check_method",
    "sampling_hz",
    "model_step_ticks",
    "Predictor",
    "ModelLeader",
    "Iteration",
    "TRAJECTORY_COLUMNS",
    "run_iteration",
]

#: The two ways a model is run: VFILC (VFIL in its first iteration) and the baseline.
METHODS: tuple[str, ...] = ("vfilc", "non_vfil")

_N = 7  # learned joints


def check_method(value: object, name: str = "method") -> str:
    """Return ``value`` if it is one of :data:`METHODS`."""
    if not isinstance(value, str) or value not in METHODS:
        raise ConfigError(f"{name}: unknown method {value!r}; allowed: {list(METHODS)}")
    return value


def sampling_hz(method: str, f_ref: float, f0: float, model_hz: float = MODEL_HZ) -> float:
    """The model's sampling frequency: ``f_ref F / f0`` (VFIL/VFILC) or ``F`` (non-VFIL)."""
    method = check_method(method)
    f_ref = check_frequency(f_ref, "f_ref")
    f0 = check_frequency(f0, "f0")
    model_hz = check_frequency(model_hz, "model_hz")
    return f_ref * model_hz / f0 if method == "vfilc" else model_hz


def model_step_ticks(step_hz: float, n_ticks: int, hz: float = CONTROL_HZ) -> np.ndarray:
    """Control ticks at which a model sampled at ``step_hz`` steps, within ``n_ticks``.

    Step ``k`` is due at ``k / step_hz`` s and happens at the nearest tick
    ``round(k hz / step_hz)``.  A model faster than the control loop cannot be
    run (it would step twice in one tick) and is refused.
    """
    step_hz = check_frequency(step_hz, "step_hz")
    hz = check_frequency(hz, "hz")
    if step_hz > hz:
        raise ConfigError(
            f"the model's sampling frequency {step_hz:.1f} Hz exceeds the {hz:.0f} Hz control "
            "loop; lower f_ref"
        )
    if isinstance(n_ticks, bool) or not isinstance(n_ticks, (int, np.integer)) or n_ticks < 1:
        raise ConfigError(f"n_ticks must be an integer >= 1, got {n_ticks!r}")
    n_steps = int(math.floor((n_ticks - 1) * step_hz / hz + 0.5)) + 1
    ticks = np.rint(np.arange(n_steps) * (hz / step_hz)).astype(np.int64)
    return ticks[ticks < n_ticks]


class Predictor:
    """What :class:`ModelLeader` needs of a model: ``reset()`` and ``step(x[22]) -> y[42]``.

    :class:`vfilc.model.StepPredictor` is one; tests use simple stand-ins.
    """

    def reset(self) -> None:  # pragma: no cover - interface
        raise NotImplementedError

    def step(self, x: np.ndarray) -> np.ndarray:  # pragma: no cover - interface
        raise NotImplementedError


#: Reads the follower's sensed response: (angles, velocities, torques), 7 each.
FollowerReader = Callable[[], tuple[Sequence[float], Sequence[float], Sequence[float]]]


@dataclass
class ModelLeader:
    """The learned model as the follower's leader, on its own clock with zeroth-order hold.

    Call it with the control time ``t`` (as the controller does every tick);
    at a model tick it reads the follower through ``read_follower``, steps the
    model and holds the predicted leader angle, velocity and torque until the
    next model tick.  Velocities cross between real time and the model's time
    with the factor ``f_ref / f0`` for VFILC (see :mod:`vfilc.vfil`) and are
    left alone for non-VFIL.
    """

    predictor: Predictor
    method: str
    f_ref: float
    f0: float
    label: float
    duration_s: float
    read_follower: FollowerReader | None = None
    hz: float = CONTROL_HZ
    model_hz: float = MODEL_HZ
    step_ticks: np.ndarray = field(init=False)
    outputs: list[np.ndarray] = field(init=False, default_factory=list)
    done_ticks: list[int] = field(init=False, default_factory=list)

    def __post_init__(self) -> None:
        self.method = check_method(self.method)
        self.f_ref = check_frequency(self.f_ref, "f_ref")
        self.f0 = check_frequency(self.f0, "f0")
        self.label = check_frequency(self.label, "label")
        duration = check_frequency(self.duration_s, "duration_s")
        self.step_hz = sampling_hz(self.method, self.f_ref, self.f0, self.model_hz)
        n_ticks = int(round(duration * self.hz))
        self.step_ticks = model_step_ticks(self.step_hz, n_ticks, self.hz)
        self._due = set(int(k) for k in self.step_ticks)
        self._vscale = self.f_ref / self.f0 if self.method == "vfilc" else 1.0
        self.reset()

    def reset(self) -> None:
        """Start a new episode: model state cleared, nothing held yet."""
        self.predictor.reset()
        self.outputs = []
        self.done_ticks = []
        self._held: tuple[list[float], list[float], list[float]] | None = None

    @property
    def step_times(self) -> np.ndarray:
        """Times (s) of the model steps taken so far."""
        return np.asarray(self.done_ticks, dtype=float) / self.hz

    def model_input(
        self, q: Sequence[float], dq: Sequence[float], tau: Sequence[float]
    ) -> np.ndarray:
        """The 22 inputs: label, then follower angles, velocities (model time), torques."""
        x = np.empty(1 + 3 * _N)
        x[0] = self.label
        x[1 : 1 + _N] = q
        x[1 + _N : 1 + 2 * _N] = np.asarray(dq, dtype=float) / self._vscale
        x[1 + 2 * _N :] = tau
        return x

    def __call__(self, t: float) -> tuple[list[float], list[float], list[float]]:
        tick = int(round(t * self.hz))
        if tick in self._due and (not self.done_ticks or tick > self.done_ticks[-1]):
            if self.read_follower is None:
                raise ConfigError("ModelLeader.read_follower is not set")
            q, dq, tau = self.read_follower()
            y = np.asarray(self.predictor.step(self.model_input(q, dq, tau)), dtype=float)
            self.outputs.append(y)
            self.done_ticks.append(tick)
            self._held = (
                y[0:_N].tolist(),
                (y[_N : 2 * _N] * self._vscale).tolist(),
                y[2 * _N : 3 * _N].tolist(),
            )
        if self._held is None:
            raise RuntimeError(f"ModelLeader called at t={t} before its first model step")
        return self._held


# --- one iteration and one trial -------------------------------------------------


@dataclass
class Iteration:
    """What one autonomous iteration left behind."""

    f_res: float  #: NaN when the iteration failed or its frequency was not measurable
    failure: str  #: empty on success
    trajectory: np.ndarray  #: (ticks, 1 + 21): t, follower q, dq, tau (sensed) per tick
    step_times: np.ndarray  #: times (s) of the model's steps
    metrics: dict[str, float] = field(default_factory=dict)


#: Column names of :attr:`Iteration.trajectory` (the demonstrations' scheme, follower side).
TRAJECTORY_COLUMNS: tuple[str, ...] = ("t",) + tuple(
    f"follower_{j}_{k}" for k in ("q", "dq", "tau") for j in LEARNED_JOINTS
)


def run_iteration(
    env: Any,
    predictor: Predictor,
    method: str,
    f_ref: float,
    label: float,
    *,
    seed: int,
    duration_s: float = EPISODE_S,
) -> Iteration:
    """One 15 s autonomous iteration of ``env``'s task with the model at ``f_ref``.

    The scene is reset to the task's initial state (seeded noise), the model
    replaces the leader at its own clock (:class:`ModelLeader`), and the
    follower runs the four-channel follower law at 500 Hz.  The task's
    per-tick check can end the iteration early (grasp lost, instability);
    at the end the task's criteria decide success, and the real frequency
    is measured on the task's joint.
    """
    method = check_method(method)
    spec = env.spec
    env.reset(seed)
    leader = ModelLeader(predictor, method, f_ref, spec.f0, label, duration_s)
    ctrl = AutonomousController(env.scene, leader)
    fo = ctrl.follower
    leader.read_follower = lambda: (fo.theta, fo.omega, fo.tau_res)
    m, d = env.scene.model, env.scene.data
    n_ticks = int(round(duration_s * CONTROL_HZ))
    traj = np.full((n_ticks, len(TRAJECTORY_COLUMNS)), np.nan)
    failure = ""
    n = 0
    with np.errstate(all="ignore"):
        for n in range(n_ticks):
            ctrl.step()
            traj[n, 0] = d.time
            traj[n, 1:8] = fo.theta
            traj[n, 8:15] = fo.omega
            traj[n, 15:22] = fo.tau_res
            failure = env.check_failure(d.time, fo.theta)
            if failure:
                break
            mujoco.mj_step(m, d)
            if not np.isfinite(d.qpos).all() or not np.isfinite(d.qvel).all():
                failure = "unstable_simulation"
                break
    traj = traj[: n + 1]
    j = LEARNED_JOINTS.index(spec.measure_joint)
    if not failure:
        failure = env.final_failure(d.time, traj[:, 1 + j], ctrl.monitor)
    f_res = math.nan
    if not failure:
        meas = measure_frequency(traj[:, 1 + j])
        if meas.measurable:
            f_res = meas.f
        else:
            failure = "not_measurable"
    return Iteration(f_res, failure, traj, leader.step_times, dict(env.metrics()))
