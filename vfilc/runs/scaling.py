"""How the cost of a protocol grows: with the work, and with workers or a cluster.

A *benchmark trial* here is a few autonomous iterations of a task scene with the real
closed loop and a model of the profile's size whose step costs what a trained one does
(random weights; its outputs are replaced by a swing of the measuring joint, so every
iteration runs its full length whatever the weights are).  :func:`measure_scaling` runs a
sweep of such trials at 1x, 2x, 4x the work on one worker, and the largest on two local
workers and on a local Dask cluster of two, and returns the wall times: what ``make bench``
prints and the Reproducibility page plots.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import pandas as pd

from vfilc.core.config import (
    HOME_POSTURE,
    LEARNED_JOINTS,
    MODEL_HZ,
    PROFILES,
    TASKS,
    check_positive_int,
)
from vfilc.core.parallel import LOCAL_DASK

__all__ = ["SwingModel", "BenchTrial", "bench_trial", "measure_scaling"]


class SwingModel:
    """Pays for a real LSTM step (random weights, ``layers`` deep) and answers with a swing
    of the task's measuring joint about home at the base frequency, in model time."""

    def __init__(self, task: str, layers: int) -> None:
        import torch

        from vfilc.learning.model import Normalizer, VFILCNet
        from vfilc.learning.step import StepPredictor

        torch.manual_seed(0)
        net = VFILCNet(num_layers=layers)
        self.lstm = StepPredictor(
            net, Normalizer(np.zeros(22), np.ones(22)), Normalizer(np.zeros(42), np.ones(42))
        )
        spec = TASKS[task]
        self.f0 = spec.f0
        self.j = LEARNED_JOINTS.index(spec.measure_joint)
        self.reset()

    def reset(self) -> None:
        self.lstm.reset()
        self.k = 0

    def step(self, x: np.ndarray) -> np.ndarray:
        self.lstm.step(x)
        phase = 2.0 * math.pi * self.f0 * self.k / MODEL_HZ
        self.k += 1
        y = np.zeros(42)
        y[0:7] = HOME_POSTURE
        y[self.j] += 0.12 * math.sin(phase)
        y[7 + self.j] = 0.12 * 2.0 * math.pi * self.f0 * math.cos(phase)
        return y


@dataclass(frozen=True)
class BenchTrial:
    """One benchmark trial: ``iterations`` of ``seconds`` each of ``task`` at its fastest
    command (picklable, for worker processes)."""

    task: str = "wiping"
    iterations: int = 2
    seconds: float = 6.0
    layers: int = PROFILES["full"].num_layers
    trial: int = 0

    @property
    def name(self) -> str:
        return f"bench_{self.task}_t{self.trial}"


def bench_trial(spec: BenchTrial) -> float:
    """Run one benchmark trial; returns the simulated seconds."""
    from vfilc.runs.experiment import run_iteration
    from vfilc.sim.tasks import make_task

    task = TASKS[spec.task]
    env = make_task(spec.task, task.conditions[0], mode="autonomous", seed=spec.trial)
    model = SwingModel(spec.task, spec.layers)
    f = max(task.trial_freqs)
    sim = 0.0
    for i in range(spec.iterations):
        it = run_iteration(env, model, "vfilc", f, f, seed=spec.trial * 100 + i,
                           duration_s=spec.seconds)  # fmt: skip
        sim += len(it.trajectory) / 500.0
    return sim


def _timed_sweep(specs: list[BenchTrial], workers: int, address: str | None) -> tuple[float, float]:
    from vfilc.core.parallel import make_executor, run_sweep

    with make_executor(workers, address) as ex:
        # start the workers and import the modules there before the clock starts
        run_sweep(bench_trial, [BenchTrial(iterations=1, seconds=0.2, trial=i) for i in
                                range(workers)], executor=ex, progress=False)  # fmt: skip
        t0 = time.perf_counter()
        sims = run_sweep(bench_trial, specs, executor=ex, progress=False)
        return time.perf_counter() - t0, float(sum(sims))


def measure_scaling(
    base_trials: int = 2,
    factors: tuple[int, ...] = (1, 2, 4),
    *,
    iterations: int = 2,
    seconds: float = 6.0,
    dask: bool = True,
) -> pd.DataFrame:
    """Wall time of benchmark sweeps: ``base_trials x factor`` trials on one worker for each
    factor, and the largest sweep on two workers and (``dask``) on a local Dask cluster of two.

    Returns one row per run: ``executor``, ``workers``, ``trials``, ``simulated_s``, ``wall_s``,
    ``sim_per_wall`` and ``speedup`` (against one worker at the same work).
    """
    base_trials = check_positive_int(base_trials, "base_trials")
    rows = []

    def specs(n: int) -> list[BenchTrial]:
        return [BenchTrial(iterations=iterations, seconds=seconds, trial=i) for i in range(n)]

    for f in factors:
        n = base_trials * check_positive_int(f, "factor")
        wall, sim = _timed_sweep(specs(n), 1, None)
        rows.append(("1 worker", 1, n, sim, wall))
    n = base_trials * max(factors)
    wall, sim = _timed_sweep(specs(n), 2, None)
    rows.append(("2 workers", 2, n, sim, wall))
    if dask:
        wall, sim = _timed_sweep(specs(n), 2, LOCAL_DASK)
        rows.append(("Dask cluster, 2 workers", 2, n, sim, wall))
    out = pd.DataFrame(rows, columns=["executor", "workers", "trials", "simulated_s", "wall_s"])
    out["sim_per_wall"] = out.simulated_s / out.wall_s
    one = out[out.executor == "1 worker"].set_index("trials").wall_s
    out["speedup"] = [one.get(t, math.nan) / w for t, w in zip(out.trials, out.wall_s, strict=True)]
    return out
