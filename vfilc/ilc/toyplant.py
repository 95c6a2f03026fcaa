"""A stand-in plant for studying the ILC of equation 1 on its own.

In the paper the plant is the whole robot: the learned model, stepped at
``f_ref F / f0``, moves the follower against the task, and the real motion
frequency ``f_res`` comes out lower than asked at extrapolated speeds (for
wiping at 1.4 Hz the paper reports a mean absolute error of 0.13 Hz at the first
iteration, plain VFIL's; the map below is set to fall short by about as much there,
1.27 Hz).  This module replaces
that chain with a known static map

    f_res = f_sat * tanh(f_ref / f_sat) + noise,

which is nearly the identity at slow speeds and lags more and more as the
reference rises, plus trial-to-trial noise and a speed-limit failure whose
probability grows with the reference.  Because the map is known, the ILC's
fixed point and its local slope -- which decides convergence -- can be
computed exactly and set beside what the iterations do.

For the chapter "Beyond the paper" it also holds a non-VFIL stand-in
(:class:`BandLimitedPlant`: a policy that only knows the demonstrated band),
task-scaled versions of both (:func:`task_stand_ins`), and a plant that moves
cycle by cycle at 500 Hz (:class:`CycleToyPlant`) for the per-cycle ILC.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from vfilc.core.config import (
    CONTROL_HZ,
    ENCODER_COUNTS,
    EPISODE_S,
    GAIN_SETS,
    TASKS,
    ConfigError,
    check_duration,
    check_frequency,
    check_gains,
    check_positive_int,
    check_seed,
    check_task,
)
from vfilc.ilc.frequency import Cycle, OnlineCycleDetector, measure_frequency
from vfilc.ilc.law import Attempt, PerCycleILC, run_ilc

__all__ = [
    "SaturatingPlant",
    "toy_sweep",
    "trial_seed",
    "attempt_rows",
    "BandLimitedPlant",
    "task_stand_ins",
    "toy_plant_factory",
    "CycleToyPlant",
    "CycleRun",
    "per_cycle_comparison",
]


@dataclass(frozen=True)
class SaturatingPlant:
    """``f_res = f_sat tanh(f_ref / f_sat)`` with noise and speed-limit failures."""

    f_sat: float = 2.5  #: frequency the response saturates at (Hz)
    noise_hz: float = 0.012  #: std of the iteration-to-iteration noise on f_res
    fail_start_hz: float = 1.4  #: reference above which the speed limit may bite
    fail_span_hz: float = 0.3  #: width over which the failure probability ramps up
    fail_max: float = 0.3  #: failure probability at the end of the ramp

    def response(self, f_ref: float | np.ndarray) -> float | np.ndarray:
        """The noise-free response ``f_res(f_ref)``."""
        return self.f_sat * np.tanh(np.asarray(f_ref) / self.f_sat)

    def slope(self, f_ref: float) -> float:
        """``d f_res / d f_ref`` at ``f_ref``."""
        return 1.0 - math.tanh(f_ref / self.f_sat) ** 2

    def fixed_point(self, f_cmd: float) -> float:
        """The reference whose noise-free response equals ``f_cmd``."""
        f_cmd = check_frequency(f_cmd, "f_cmd")
        if f_cmd >= self.f_sat:
            raise ValueError(f"f_cmd {f_cmd} Hz is beyond the plant's reach ({self.f_sat} Hz)")
        return self.f_sat * math.atanh(f_cmd / self.f_sat)

    def failure_probability(self, f_ref: float) -> float:
        x = (f_ref - self.fail_start_hz) / self.fail_span_hz
        return self.fail_max * min(1.0, max(0.0, x))

    def run(self, f_ref: float, rng: np.random.Generator) -> tuple[float | None, str]:
        """One iteration: ``(f_res, "")`` or ``(None, "speed_limit")``."""
        if rng.random() < self.failure_probability(f_ref):
            return None, "speed_limit"
        return float(self.response(f_ref)) + float(rng.normal(0.0, self.noise_hz)), ""


def trial_seed(seed: int, f_cmd: float, trial: int) -> int:
    """The seed of one toy trial: the same for every gain set, so they meet the same noise."""
    return int(np.random.SeedSequence([seed, int(round(f_cmd * 1000)), trial]).generate_state(1)[0])


def attempt_rows(
    attempts: list[Attempt], f_cmd: float, gain_set: str, trial: int, seed: int
) -> list[dict]:
    """A toy trial's attempts as rows of the results-table schema."""
    g = check_gains(gain_set)
    return [
        {
            "task": "toy",
            "method": "vfilc",
            "condition": "toy",
            "f_cmd": f_cmd,
            "gain_set": gain_set,
            "kp": g.kp,
            "ki": g.ki,
            "kd": g.kd,
            "trial": trial,
            **at.row(),
            "seed": seed,
        }
        for at in attempts
    ]


def toy_sweep(
    plant: SaturatingPlant,
    f_cmds: tuple[float, ...],
    gain_sets: tuple[str, ...],
    n_trials: int,
    n_iterations: int,
    *,
    seed: int = 0,
    max_retries: int = 5,
) -> pd.DataFrame:
    """Run the ILC on the toy plant; one row per attempt, in the results-table schema."""
    f_cmds = tuple(check_frequency(f, "f_cmds") for f in f_cmds)
    gains = {name: check_gains(name) for name in gain_sets}
    n_trials = check_positive_int(n_trials, "n_trials")
    n_iterations = check_positive_int(n_iterations, "n_iterations")
    seed = check_seed(seed)
    rows = []
    for f_cmd in f_cmds:
        for name, g in gains.items():
            for trial in range(n_trials):
                ts = trial_seed(seed, f_cmd, trial)
                rng = np.random.default_rng(ts)

                def call(f_ref: float, i: int, a: int, rng=rng) -> tuple[float | None, str]:
                    return plant.run(f_ref, rng)

                attempts = run_ilc(call, f_cmd, g, n_iterations, max_retries=max_retries)
                rows += attempt_rows(attempts, f_cmd, name, trial, ts)
    return pd.DataFrame(rows)


#: the gain sets in the paper's order, for figures
GAIN_ORDER: tuple[str, ...] = tuple(GAIN_SETS)


# --- stand-ins for the chapter "Beyond the paper" ----------------------------------


@dataclass(frozen=True)
class BandLimitedPlant:
    """Non-VFIL stand-in: follows the command inside the demonstrated band, no further.

    A policy trained on raw demonstrations and stepped at a fixed rate can
    only reproduce speeds it has seen; told ``f_cmd`` outside its band it
    stays near the band's edge:

        f_res = f_c + h tanh((f_cmd - f_c) / h),  f_c the band's centre,

    with ``h`` = ``softness`` times the band's half-width, plus noise.  It
    never runs into the speed limit (it never gets fast).
    """

    band: tuple[float, float] = (0.4, 0.8)  #: slowest and fastest demonstration (Hz)
    softness: float = 1.5  #: h in half-widths of the band
    noise_hz: float = 0.012

    def __post_init__(self) -> None:
        lo, hi = (check_frequency(f, "band") for f in self.band)
        if not lo < hi:
            raise ConfigError(
                f"band must be (slowest, fastest) with slowest < fastest, got {self.band}"
            )
        check_frequency(self.softness, "softness")

    def response(self, f_cmd: float | np.ndarray) -> float | np.ndarray:
        lo, hi = self.band
        c, h = 0.5 * (lo + hi), self.softness * 0.5 * (hi - lo)
        return c + h * np.tanh((np.asarray(f_cmd) - c) / h)

    def run(self, f_cmd: float, rng: np.random.Generator) -> tuple[float | None, str]:
        return float(self.response(f_cmd)) + float(rng.normal(0.0, self.noise_hz)), ""


def task_stand_ins(task: str) -> tuple[SaturatingPlant, BandLimitedPlant]:
    """The toy VFIL and non-VFIL plants scaled to a task's base frequency ``f0``.

    :class:`SaturatingPlant`'s defaults are set for wiping (``f0`` = 0.6 Hz);
    every frequency of it is scaled by ``f0 / 0.6`` for the other tasks, and
    the non-VFIL stand-in gets the task's demonstrated band.  Stand-ins only:
    they say nothing about how the robot's tasks differ.
    """
    spec = check_task(task)
    k = spec.f0 / TASKS["wiping"].f0
    base = SaturatingPlant()
    vfil = SaturatingPlant(
        f_sat=base.f_sat * k,
        noise_hz=base.noise_hz,
        fail_start_hz=base.fail_start_hz * k,
        fail_span_hz=base.fail_span_hz * k,
        fail_max=base.fail_max,
    )
    band = (min(spec.demo_freqs), max(spec.demo_freqs))
    return vfil, BandLimitedPlant(band=band, noise_hz=base.noise_hz)


def toy_plant_factory(task: str, seed: int = 0):
    """``make_plant(method, f_cmd, trial)`` for :mod:`vfilc.ilc.extrapolation` on a task's
    stand-ins.

    ``"vfilc"`` trials run :func:`task_stand_ins`' VFIL plant at each
    iteration's reference; ``"non_vfil"`` trials its band-limited plant at the
    command.  Each trial has its own seeded noise (the same for every gain
    set, as in :func:`toy_sweep`).
    """
    spec = check_task(task)
    seed = check_seed(seed)
    vfil, non_vfil = task_stand_ins(spec.name)

    def make(method: str, f_cmd: float, trial: int):
        stream = 0 if method == "vfilc" else 1
        rng = np.random.default_rng([trial_seed(seed, f_cmd, trial), stream])
        if method == "vfilc":
            return lambda f_ref, i, a: vfil.run(f_ref, rng)
        return lambda f_ref, i, a: non_vfil.run(f_ref, rng)

    return make


@dataclass(frozen=True)
class CycleRun:
    """One iteration of :class:`CycleToyPlant`."""

    angle: np.ndarray  #: the measuring joint's angle at 500 Hz (rad, encoder-quantised)
    cycles: list[Cycle]  #: the cycles the online detector reported, in order
    #: reference set when the previous cycle was reported, in force for most of this one
    f_refs: list[float]
    f_res: float  #: the offline measure of the whole trace (NaN when not measurable)


@dataclass(frozen=True)
class CycleToyPlant:
    """A joint swinging at the toy plant's frequency, sample by sample at 500 Hz.

    The motion's instantaneous frequency ``nu`` follows
    ``base.response(f_ref) * (1 + j)`` with a first-order lag ``tau_s``, where
    ``j`` is drawn afresh for every cycle (std ``cycle_jitter``): the speed of
    a real stroke varies from one to the next, which is what a per-cycle law
    has to live with.  The angle ``amplitude_rad sin(phase)`` gets sensor
    noise and the encoder's quantisation.  The base plant's speed-limit
    failures are not modelled here.
    """

    base: SaturatingPlant = SaturatingPlant()
    amplitude_rad: float = 0.25
    cycle_jitter: float = 0.02
    sensor_noise_rad: float = 0.003
    tau_s: float = 0.15

    def __post_init__(self) -> None:
        for name in ("amplitude_rad", "cycle_jitter", "sensor_noise_rad", "tau_s"):
            v = getattr(self, name)
            ok = not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v)
            if not ok or v < 0 or (name == "amplitude_rad" and v == 0):
                least = "> 0" if name == "amplitude_rad" else ">= 0"
                raise ConfigError(f"{name} must be a finite number {least}, got {v!r}")

    def run(
        self,
        f_ref: float | PerCycleILC,
        rng: np.random.Generator,
        duration_s: float = EPISODE_S,
    ) -> CycleRun:
        """One iteration: at a fixed ``f_ref``, or with a :class:`PerCycleILC` in the loop.

        With a per-cycle ILC each cycle the detector reports is recorded in it
        at once and its new reference holds from the next sample on.
        """
        ilc = f_ref if isinstance(f_ref, PerCycleILC) else None
        ref = ilc.reference() if ilc is not None else check_frequency(f_ref, "f_ref")
        duration_s = check_duration(duration_s, "duration_s")
        n = int(round(duration_s * CONTROL_HZ))
        dt = 1.0 / CONTROL_HZ
        q = 2.0 * math.pi / ENCODER_COUNTS
        noise = rng.normal(0.0, self.sensor_noise_rad, n)
        phase = float(rng.uniform(0.0, 2.0 * math.pi))
        jitter = float(rng.normal(0.0, self.cycle_jitter))
        nu = float(self.base.response(ref)) * (1.0 + jitter)
        follow = min(1.0, dt / self.tau_s) if self.tau_s > 0 else 1.0
        det = OnlineCycleDetector()
        angle = np.empty(n)
        refs: list[float] = []
        for i in range(n):
            target = float(self.base.response(ref)) * (1.0 + jitter)
            nu += (target - nu) * follow
            before = phase
            phase += 2.0 * math.pi * nu * dt
            if math.floor(phase / (2.0 * math.pi)) != math.floor(before / (2.0 * math.pi)):
                jitter = float(rng.normal(0.0, self.cycle_jitter))
            x = self.amplitude_rad * math.sin(phase) + noise[i]
            x = round(x / q) * q
            angle[i] = x
            c = det.push(x)
            if c is not None:
                refs.append(ref)
                if ilc is not None:
                    ref = ilc.record_cycle(c.period_s)
        meas = measure_frequency(angle)
        return CycleRun(angle, list(det.cycles), refs, meas.f)


def per_cycle_comparison(
    plant: CycleToyPlant,
    f_cmds: tuple[float, ...],
    n_trials: int,
    n_iterations: int,
    *,
    seed: int = 0,
    duration_s: float = EPISODE_S,
    gains: object = None,
) -> pd.DataFrame:
    """Per-iteration VFILC (basic gains) beside the per-cycle ILC, cycle by cycle.

    Both run ``n_iterations`` iterations of ``duration_s`` per trial; the
    per-cycle law's state carries over from one iteration to the next.  One
    row per detected cycle: ``method`` ("vfilc" or "per_cycle"), ``trial``,
    ``iteration``, ``cycle`` (within the iteration), ``cycles_executed``
    (counted over the trial), ``f_ref`` (in force during the cycle),
    ``f_cycle = 1/period`` and ``error = f_cmd - f_cycle``; ``f_res`` is the
    iteration's offline measure.  ``gains``: the per-cycle law's gains
    (``None``: :data:`vfilc.core.config.PER_CYCLE_GAINS`).
    """
    f_cmds = tuple(check_frequency(f, "f_cmds") for f in f_cmds)
    n_trials = check_positive_int(n_trials, "n_trials")
    n_iterations = check_positive_int(n_iterations, "n_iterations")
    seed = check_seed(seed)
    duration_s = check_duration(duration_s, "duration_s")
    rows: list[dict] = []

    def add(f_cmd: float, method: str, trial: int, it: int, run: CycleRun, done: int) -> int:
        for c, r in zip(run.cycles, run.f_refs, strict=True):
            done += 1
            rows.append(
                {
                    "f_cmd": f_cmd,
                    "method": method,
                    "trial": trial,
                    "iteration": it,
                    "cycle": c.index,
                    "cycles_executed": done,
                    "t_peak": c.t_peak,
                    "f_ref": r,
                    "f_cycle": c.frequency,
                    "error": f_cmd - c.frequency,
                    "f_res": run.f_res,
                }
            )
        return done

    for f_cmd in f_cmds:
        for trial in range(n_trials):
            ts = trial_seed(seed, f_cmd, trial)
            rng = np.random.default_rng(ts)
            done = 0
            runs: dict[int, CycleRun] = {}

            def vfilc_plant(
                f_ref: float, i: int, a: int, rng=rng, runs=runs
            ) -> tuple[float | None, str]:
                runs[i] = run = plant.run(f_ref, rng, duration_s)
                return (run.f_res, "") if math.isfinite(run.f_res) else (None, "not_measurable")

            run_ilc(vfilc_plant, f_cmd, "basic", n_iterations, max_retries=0)
            for i in sorted(runs):
                done = add(f_cmd, "vfilc", trial, i, runs[i], done)
            rng = np.random.default_rng(ts)
            ilc = PerCycleILC(f_cmd) if gains is None else PerCycleILC(f_cmd, gains)
            done = 0
            for i in range(1, n_iterations + 1):
                done = add(f_cmd, "per_cycle", trial, i, plant.run(ilc, rng, duration_s), done)
    return pd.DataFrame(rows)
