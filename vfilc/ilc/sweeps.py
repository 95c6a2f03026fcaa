"""Trial functions and spec builders for :func:`vfilc.core.parallel.run_sweep`.

A trial function takes one spec (a plain dict, so it hashes with
:func:`vfilc.core.cache.config_key` and pickles to any worker) and returns that
trial's rows of the results table.  They live here, at module level in an
importable module, because process pools started with ``spawn`` and Dask
workers look functions up by name.

:func:`toy_trial` runs one VFILC trial on the toy plant of
:mod:`vfilc.ilc.toyplant`; concatenating it over :func:`toy_specs` gives exactly
the table of :func:`vfilc.ilc.toyplant.toy_sweep`.  Its ``steps_per_iteration``
adds a pure-Python integration per iteration standing in for the 500 Hz
simulation of a real 15 s iteration, to measure sweep throughput.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict
from typing import Any

import numpy as np
import pandas as pd

from vfilc.core.config import (
    CONTROL_DT,
    ConfigError,
    check_frequency,
    check_gains,
    check_positive_int,
    check_seed,
)
from vfilc.ilc.law import run_ilc
from vfilc.ilc.toyplant import SaturatingPlant, attempt_rows, trial_seed

__all__ = ["toy_specs", "toy_trial", "trial_seed", "busy_oscillator"]

_SPEC_KEYS = {
    "f_cmd",
    "gain_set",
    "trial",
    "n_iterations",
    "seed",
    "max_retries",
    "plant",
    "steps_per_iteration",
}


def busy_oscillator(steps: int, f_hz: float) -> float:
    """Integrate a damped oscillator at the control rate for ``steps`` steps (pure Python).

    CPU work standing in for simulating one iteration; returns the final angle.
    """
    w = 2.0 * math.pi * f_hz
    q, v = 1.0, 0.0
    for _ in range(steps):
        a = -w * w * q - 0.5 * v
        v += a * CONTROL_DT
        q += v * CONTROL_DT
    return q


def toy_specs(
    f_cmds: Sequence[float],
    gain_sets: Sequence[str],
    n_trials: int,
    n_iterations: int,
    *,
    seed: int = 0,
    max_retries: int = 5,
    plant: SaturatingPlant | None = None,
    steps_per_iteration: int = 0,
) -> list[dict[str, Any]]:
    """The trial specs of a toy sweep, in :func:`~vfilc.ilc.toyplant.toy_sweep`'s order."""
    f_cmds = [check_frequency(f, "f_cmds") for f in f_cmds]
    gain_sets = list(gain_sets)
    for name in gain_sets:
        check_gains(name, "gain_sets")
    n_trials = check_positive_int(n_trials, "n_trials")
    n_iterations = check_positive_int(n_iterations, "n_iterations")
    seed = check_seed(seed)
    plant_fields = asdict(plant if plant is not None else SaturatingPlant())
    steps = steps_per_iteration
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 0:
        raise ConfigError(f"steps_per_iteration must be an integer >= 0, got {steps!r}")
    return [
        {
            "f_cmd": f_cmd,
            "gain_set": name,
            "trial": trial,
            "n_iterations": n_iterations,
            "seed": seed,
            "max_retries": max_retries,
            "plant": dict(plant_fields),
            "steps_per_iteration": steps_per_iteration,
        }
        for f_cmd in f_cmds
        for name in gain_sets
        for trial in range(n_trials)
    ]


def toy_trial(spec: Mapping[str, Any]) -> pd.DataFrame:
    """One VFILC trial on the toy plant: its attempts in the results-table schema."""
    if not isinstance(spec, Mapping):
        raise ConfigError(f"spec must be a mapping, got {spec!r}")
    unknown = set(spec) - _SPEC_KEYS
    missing = {"f_cmd", "gain_set", "trial", "n_iterations"} - set(spec)
    if unknown or missing:
        raise ConfigError(
            f"spec: unknown keys {sorted(unknown)}, missing keys {sorted(missing)}; "
            f"allowed: {sorted(_SPEC_KEYS)}"
        )
    f_cmd = check_frequency(spec["f_cmd"], "f_cmd")
    name = spec["gain_set"]
    g = check_gains(name, "gain_set")
    trial = check_seed(spec["trial"], "trial")
    seed = check_seed(spec.get("seed", 0))
    plant = SaturatingPlant(**spec.get("plant", {}))
    steps = spec.get("steps_per_iteration", 0)
    ts = trial_seed(seed, f_cmd, trial)
    rng = np.random.default_rng(ts)

    def call(f_ref: float, i: int, a: int) -> tuple[float | None, str]:
        if steps:
            busy_oscillator(steps, f_ref)
        return plant.run(f_ref, rng)

    attempts = run_ilc(call, f_cmd, g, spec["n_iterations"], max_retries=spec.get("max_retries", 5))
    rows = attempt_rows(attempts, f_cmd, name, trial, ts)
    return pd.DataFrame(rows)
