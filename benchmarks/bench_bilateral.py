"""The 500 Hz leader-follower loop of the demonstrations against bare ``mj_step``.

Prints simulated seconds per wall second of

- ``loop``: a demonstration of each task (:func:`vfilc.runs.demos.run_demo`: the operator's hand,
  both arms' controllers, the servos, the task's checks and metrics, logging);
- ``bare``: ``mj_step`` alone replaying the same actuator commands and operator torques from
  the same initial state (the same motion and contacts);
- their ratio; and one controller step of both arms (the compiled kernel, with its call).

Best of ``--repeat`` runs.  Usage: ``python benchmarks/bench_bilateral.py [--seconds 8]``
"""

from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np

from vfilc.core.config import TASKS
from vfilc.runs import demos
from vfilc.sim import control, robot


def demo_loop(task: str, seconds: float) -> tuple[float, float]:
    """(demonstration loop, bare mj_step) in simulated s per wall s, same motion."""
    spec = TASKS[task]
    cond, f = spec.demo_conditions[0], spec.f0
    demos.run_demo(task, cond, f, 0, 0.2)  # load the compiled kernels
    t0 = time.perf_counter()
    demos.run_demo(task, cond, f, 0, seconds)
    loop = seconds / (time.perf_counter() - t0)
    rec: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    real_step = mujoco.mj_step

    def recording_step(m_, d_):
        rec.append((d_.ctrl.copy(), d_.qfrc_applied.copy(), d_.eq_active.copy()))
        real_step(m_, d_)

    mujoco.mj_step = recording_step
    try:
        run = demos.run_demo(task, cond, f, 0, seconds)
    finally:
        mujoco.mj_step = real_step
    env = run.env
    env.reset(0)
    m, d = env.model, env.data
    t0 = time.perf_counter()
    for ctrl, qfrc, eq in rec:
        d.ctrl[:] = ctrl
        d.qfrc_applied[:] = qfrc
        d.eq_active[:] = eq
        mujoco.mj_step(m, d)
    wall = time.perf_counter() - t0
    t0 = time.perf_counter()
    for ctrl, qfrc, eq in rec:
        d.ctrl[:] = ctrl
        d.qfrc_applied[:] = qfrc
        d.eq_active[:] = eq
    wall -= time.perf_counter() - t0
    return loop, len(rec) / 500.0 / wall


def controller_step(steps: int = 5000) -> float:
    """Wall microseconds of one ``BilateralController.step`` (both arms)."""
    scene = robot.load_bilateral_scene()
    ctrl = control.BilateralController(scene)
    ctrl.step(0.0)
    t0 = time.perf_counter()
    for k in range(steps):
        ctrl.step(k * 0.002)
    return (time.perf_counter() - t0) / steps * 1e6


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=8.0, help="simulated seconds per run")
    ap.add_argument("--repeat", type=int, default=2, help="runs per figure (best kept)")
    args = ap.parse_args(argv)
    print("demonstrations under bilateral control, against bare mj_step of the same motion")
    print(f"{'task':10s} {'demo loop':>10s} {'bare mj_step':>13s} {'ratio':>7s}  (sim s / wall s)")
    for task in TASKS:
        runs = [demo_loop(task, args.seconds) for _ in range(args.repeat)]
        loop, bare = max(r[0] for r in runs), max(r[1] for r in runs)
        print(f"{task:10s} {loop:10.1f} {bare:13.1f} {loop / bare:7.3f}")
    us = min(controller_step() for _ in range(args.repeat))
    print(f"controller step, both arms (compiled, with the Python call): {us:.1f} us")


if __name__ == "__main__":
    main()
