"""Bare ``mj_step`` of the mixing scene in autonomous mode, µs per 2 ms step.

``python benchmarks/bench_mixing.py`` prints, for salt and for salt and sugar:

- *rest*: the follower held where it starts by its controller for 1 s (the grains settle),
  then its last servo commands frozen and 1000 bare ``mj_step`` calls timed; the best of
  five blocks;
- *stir*: the follower alone on the simulated operator's 0.5 Hz trajectory (its θ and ω as
  the reference, τ = 0), so that the pestle is grasped, placed and stirred; every
  ``mj_step`` of t = 6-10 s is timed on its own (mean and median), with the mean number of
  contacts.

Only ``mj_step`` is timed, never the controller or the task's checks.
"""

from __future__ import annotations

import time

import mujoco
import numpy as np

from vfilc.sim import tasks
from vfilc.sim.control import AutonomousController


def bench(condition: str) -> dict[str, float]:
    env = tasks.make_task("mixing", condition, mode="autonomous", seed=1)
    m, d = env.model, env.data
    ctrl = AutonomousController(env.scene)
    for _ in range(500):
        env.scene.servos.apply(ctrl.step(d.time))
        mujoco.mj_step(m, d)
    rest = np.inf
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(1000):
            mujoco.mj_step(m, d)
        rest = min(rest, (time.perf_counter() - t0) / 1000)
    env.reset(1)
    ctrl = AutonomousController(env.scene)
    n = 5000
    theta, omega = env.operator_trajectory(0.5, 1).sample(np.arange(n) * 0.002)
    steps, contacts = [], []
    for k in range(n):
        ctrl.reference[0], ctrl.reference[1], ctrl.reference[2] = theta[k], omega[k], 0.0
        env.scene.servos.apply(ctrl.step(d.time))
        t0 = time.perf_counter()
        mujoco.mj_step(m, d)
        dt = time.perf_counter() - t0
        if k >= 3000:
            steps.append(dt)
            contacts.append(d.ncon)
        env.check_failure(d.time, ctrl.follower.theta)
    us = 1e6 * np.asarray(steps)
    return {
        "rest_us": 1e6 * rest,
        "stir_mean_us": float(us.mean()),
        "stir_median_us": float(np.median(us)),
        "stir_contacts": float(np.mean(contacts)),
    }


def main() -> None:
    print("| condition | rest (µs) | stirring: mean (µs) | median (µs) | contacts |")
    print("|---|---|---|---|---|")
    for cond in ("salt", "salt_sugar"):
        r = bench(cond)
        print(
            f"| {cond} | {r['rest_us']:.0f} | {r['stir_mean_us']:.0f} | "
            f"{r['stir_median_us']:.0f} | {r['stir_contacts']:.0f} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
