"""The closed loop of an autonomous iteration against the bare physics of the same motion.

``python benchmarks/bench_closed_loop.py`` prints, in one run:

* per scene (every task and condition, follower alone with its objects): simulated seconds
  per wall second of the whole closed loop (:func:`vfilc.runs.experiment.run_iteration`: model
  steps at f_ref F/f0 of the task's fastest command, controller, servos, task checks,
  logging) and of bare ``mj_step`` replaying the very same actuator commands from the same
  initial state (so both simulate the same motion and contacts), and their ratio;
* the model's step: the float32 numpy path against ``torch.nn.LSTM``, at 2 and 8 layers.

The model is :class:`vfilc.runs.scaling.SwingModel`: a real LSTM step of the profile's size whose
output is replaced by a swing of the measuring joint, so every iteration runs its full length.
Each figure is the best of ``--repeat`` runs: other load on the machine only slows a run.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

from vfilc.core.config import PROFILES, TASKS  # noqa: E402
from vfilc.learning.model import Normalizer, VFILCNet  # noqa: E402
from vfilc.learning.step import StepPredictor  # noqa: E402
from vfilc.runs.experiment import run_iteration  # noqa: E402
from vfilc.runs.scaling import SwingModel  # noqa: E402
from vfilc.sim.tasks import make_task  # noqa: E402

#: issue 17's target: the closed loop at no less than this fraction of bare mj_step
LOOP_TARGET = 0.6


def closed_loop(task: str, condition: str, layers: int, seconds: float) -> tuple[float, float]:
    """(closed loop, bare mj_step) in simulated seconds per wall second, same motion."""
    env = make_task(task, condition, mode="autonomous", seed=0)
    model = SwingModel(task, layers)
    f = max(TASKS[task].trial_freqs)
    run_iteration(env, model, "vfilc", f, f, seed=0, duration_s=0.2)  # load compiled kernels
    t0 = time.perf_counter()
    it = run_iteration(env, model, "vfilc", f, f, seed=0, duration_s=seconds)
    loop_wall = time.perf_counter() - t0
    n = len(it.trajectory)
    # the same motion again, recording the commands, then the physics alone on them
    m, d = env.model, env.data
    ctrls = np.empty((n, m.nu))
    eq = np.empty((n, m.neq), dtype=np.uint8)
    real_step = mujoco.mj_step
    k = [0]

    def recording_step(m_, d_):
        ctrls[k[0]] = d_.ctrl
        eq[k[0]] = d_.eq_active
        k[0] += 1
        real_step(m_, d_)

    mujoco.mj_step = recording_step
    try:
        run_iteration(env, model, "vfilc", f, f, seed=0, duration_s=seconds)
    finally:
        mujoco.mj_step = real_step
    env.reset(0)
    t0 = time.perf_counter()
    for i in range(k[0]):
        d.ctrl[:] = ctrls[i]
        d.eq_active[:] = eq[i]
        mujoco.mj_step(m, d)
    bare_wall = time.perf_counter() - t0
    # copying the commands in costs a little; take it out of the bare time
    t0 = time.perf_counter()
    for i in range(k[0]):
        d.ctrl[:] = ctrls[i]
        d.eq_active[:] = eq[i]
    bare_wall -= time.perf_counter() - t0
    sim = n / 500.0
    return sim / loop_wall, k[0] / 500.0 / bare_wall


def model_step(layers: int, n: int = 300) -> tuple[float, float]:
    """Seconds per step: the numpy (float32) path and torch.nn.LSTM, batch 1, one thread."""
    torch.set_num_threads(1)
    torch.manual_seed(0)
    net = VFILCNet(num_layers=layers).eval()
    fast = StepPredictor(
        net, Normalizer(np.zeros(22), np.ones(22)), Normalizer(np.zeros(42), np.ones(42))
    )
    x = np.random.default_rng(0).normal(size=22)
    fast.reset()
    for _ in range(20):
        fast.step(x)
    t0 = time.perf_counter()
    for _ in range(n):
        fast.step(x)
    t_fast = (time.perf_counter() - t0) / n
    xt = torch.tensor(x, dtype=torch.float32).view(1, 1, 22)
    state = None
    with torch.no_grad():
        for _ in range(20):
            _, state = net(xt, state)
        t0 = time.perf_counter()
        for _ in range(n):
            _, state = net(xt, state)
        t_torch = (time.perf_counter() - t0) / n
    return t_fast, t_torch


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=6.0, help="simulated seconds per run")
    ap.add_argument("--repeat", type=int, default=2, help="runs per figure (best kept)")
    args = ap.parse_args(argv)
    layers = PROFILES["full"].num_layers
    print(f"closed loop against bare mj_step of the same motion (model of {layers} layers,")
    print("stepping at f_ref F/f0 of the task's fastest command)")
    print(f"{'scene':24s} {'closed loop':>12s} {'bare mj_step':>13s} {'ratio':>7s}  "
          f"(sim s/wall s; issue 17's target: ratio >= {LOOP_TARGET})")  # fmt: skip
    for task, spec in TASKS.items():
        for cond in spec.conditions:
            runs = [closed_loop(task, cond, layers, args.seconds) for _ in range(args.repeat)]
            loop = max(r[0] for r in runs)
            bare = max(r[1] for r in runs)
            verdict = "met" if loop / bare >= LOOP_TARGET else "missed"
            ratio = loop / bare
            print(f"{task + ' ' + cond:24s} {loop:12.1f} {bare:13.1f} {ratio:7.3f}  {verdict}")
    print("\nmodel step, batch 1, one thread (us)")
    for n_layers in (2, 8):
        fast, ref = min((model_step(n_layers) for _ in range(args.repeat)), key=lambda r: r[0])
        print(
            f"  {n_layers} layers: numpy float32 {1e6 * fast:7.0f}   torch.nn.LSTM {1e6 * ref:7.0f}"
            f"   torch / numpy {ref / fast:5.2f}"
        )


if __name__ == "__main__":
    sys.exit(main())
