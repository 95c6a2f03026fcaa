"""A stand-in plant for studying the ILC of equation 1 on its own.

In the paper the plant is the whole robot: the learned model, stepped at
``f_ref F / f0``, moves the follower against the task, and the real motion
frequency ``f_res`` comes out lower than asked at extrapolated speeds (for
wiping at 1.4 Hz, plain VFIL reached about 1.27 Hz).  This module replaces
that chain with a known static map

    f_res = f_sat * tanh(f_ref / f_sat) + noise,

which is nearly the identity at slow speeds and lags more and more as the
reference rises, plus trial-to-trial noise and a speed-limit failure whose
probability grows with the reference.  Because the map is known, the ILC's
fixed point and its local slope -- which decides convergence -- can be
computed exactly and set beside what the iterations do.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from .config import GAIN_SETS, check_frequency, check_gains, check_positive_int, check_seed
from .ilc import Attempt, run_ilc

__all__ = ["SaturatingPlant", "toy_sweep", "trial_seed", "attempt_rows"]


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
