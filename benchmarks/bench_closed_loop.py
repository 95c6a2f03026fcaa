"""The closed loop of an autonomous iteration: physics, 500 Hz control and model steps.

``python benchmarks/bench_closed_loop.py`` prints, in one run:

* per scene (follower alone, task objects), simulated seconds per wall second
  of bare ``mj_step`` and of the whole closed loop (:func:`run_iteration`
  with a model of the profile's size), and their ratio;
* the model's share: one step of the fast numpy path against
  ``torch.nn.LSTM`` at 2 and 8 layers;
* iterations per minute of a small sweep with 1 and 2 worker processes;
* the per-stage wall times of the last ``make reproduce`` (data/timings.csv).

The model here has random weights and its outputs are replaced by the home
posture, so every iteration runs its full 15 s: the cost is what is measured,
not the task.
"""

from __future__ import annotations

import os
import sys
import time

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

from vfilc.config import DATA_DIR, HOME_POSTURE, PROFILES, TASKS  # noqa: E402
from vfilc.experiment import run_iteration  # noqa: E402
from vfilc.model import Normalizer, StepPredictor, VFILCNet  # noqa: E402
from vfilc.parallel import make_executor, run_sweep  # noqa: E402
from vfilc.tasks import make_task  # noqa: E402


class CostlyHold:
    """Pays for a real model step, then holds the home posture."""

    def __init__(self, layers: int) -> None:
        torch.manual_seed(0)
        net = VFILCNet(num_layers=layers)
        self.fast = StepPredictor(
            net, Normalizer(np.zeros(22), np.ones(22)), Normalizer(np.zeros(42), np.ones(42))
        )
        self.hold = np.zeros(42)
        self.hold[0:7] = HOME_POSTURE

    def reset(self) -> None:
        self.fast.reset()

    def step(self, x: np.ndarray) -> np.ndarray:
        self.fast.step(x)
        return self.hold


def _bare(env, seconds: float) -> float:
    env.reset(0)
    n = int(seconds * 500)
    t0 = time.perf_counter()
    for _ in range(n):
        mujoco.mj_step(env.model, env.data)
    return seconds / (time.perf_counter() - t0)


def closed_loop(
    task: str, condition: str, layers: int, seconds: float = 5.0
) -> tuple[float, float]:
    env = make_task(task, condition, mode="autonomous")
    bare = _bare(env, seconds)
    f_hi = max(TASKS[task].trial_freqs)
    t0 = time.perf_counter()
    it = run_iteration(env, CostlyHold(layers), "vfilc", f_hi, f_hi, seed=0, duration_s=seconds)
    loop = (len(it.trajectory) / 500) / (time.perf_counter() - t0)
    return bare, loop


def model_step(layers: int, n: int = 300) -> tuple[float, float]:
    torch.set_num_threads(1)
    torch.manual_seed(0)
    net = VFILCNet(num_layers=layers).eval()
    fast = StepPredictor(
        net, Normalizer(np.zeros(22), np.ones(22)), Normalizer(np.zeros(42), np.ones(42))
    )
    x = np.random.default_rng(0).normal(size=22)
    fast.reset()
    t0 = time.perf_counter()
    for _ in range(n):
        fast.step(x)
    t_fast = (time.perf_counter() - t0) / n
    xt = torch.tensor(x, dtype=torch.float32).view(1, 1, 22)
    state = None
    with torch.no_grad():
        t0 = time.perf_counter()
        for _ in range(n):
            _, state = net(xt, state)
        t_torch = (time.perf_counter() - t0) / n
    return t_fast, t_torch


def bench_trial(spec: tuple[str, str, int, int]) -> int:
    task, condition, layers, iterations = spec
    env = make_task(task, condition, mode="autonomous")
    model = CostlyHold(layers)
    f = TASKS[task].trial_freqs[-1]
    for i in range(iterations):
        run_iteration(env, model, "vfilc", f, f, seed=i)
    return iterations


def iterations_per_minute(
    workers: int, layers: int, n_trials: int = 4, iterations: int = 2
) -> float:
    specs = [("wiping", "h10cm", layers, iterations)] * n_trials
    with make_executor(workers) as ex:
        if workers > 1:  # start the pool before timing
            list(ex.map(abs, range(workers)))
        t0 = time.perf_counter()
        done = run_sweep(bench_trial, specs, executor=ex, progress=False)
    return 60.0 * sum(done) / (time.perf_counter() - t0)


def main() -> None:
    layers = PROFILES["full"].num_layers
    print(f"closed loop (model of {layers} layers, steps at f_ref F/f0 of the fastest command)")
    print(
        f"{'scene':24s} {'bare mj_step':>14s} {'closed loop':>12s} {'ratio':>7s}   (sim s / wall s)"
    )
    for task, spec in TASKS.items():
        for cond in spec.conditions:
            bare, loop = closed_loop(task, cond, layers)
            print(f"{task + ' ' + cond:24s} {bare:14.1f} {loop:12.1f} {loop / bare:7.3f}")
    print("\nmodel step, one thread (us)")
    for n_layers in (2, 8):
        fast, ref = model_step(n_layers)
        print(
            f"  {n_layers} layers: fast numpy {1e6 * fast:7.0f}   torch.nn.LSTM {1e6 * ref:7.0f}"
            f"   torch / fast {ref / fast:5.2f}"
        )
    print("\nsweep of 4 wiping trials x 2 iterations (15 s each)")
    one = iterations_per_minute(1, layers)
    two = iterations_per_minute(2, layers)
    print(
        f"  1 worker : {one:6.1f} iterations/min\n  2 workers: {two:6.1f} iterations/min"
        f"   ({two / one:.2f}x)"
    )
    path = DATA_DIR / "timings.csv"
    print(f"\nlast stage times ({path})")
    if path.exists():
        import pandas as pd

        t = pd.read_csv(path).groupby(["stage", "profile"]).tail(1)
        print(t.to_string(index=False))
    else:
        print("  none yet: run `make reproduce`")


if __name__ == "__main__":
    sys.exit(main())
