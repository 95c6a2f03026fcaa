"""Per-tick cost of the task scenes, demonstration and autonomous mode, against bare mj_step.

``python benchmarks/bench_tasks.py [seconds]`` runs, for every task condition, one
demonstration of ``seconds`` (default 8) through :func:`vfilc.demos.run_demo` (bilateral
control, operator, task bookkeeping and logging), then replays its leader response on the
follower alone (``autonomous`` mode: :class:`AutonomousController` plus
``TaskEnv.check_failure`` every tick), and times a bare ``mj_step`` of each scene from the
state the run ended in.  Times are wall-clock microseconds per 2 ms control tick.
"""

from __future__ import annotations

import sys
import time

import mujoco

from vfilc import demos, tasks
from vfilc.config import CONTROL_HZ, LEARNED_JOINTS, TASKS
from vfilc.control import AutonomousController


def _bare(env: tasks.TaskEnv, n: int = 500) -> float:
    m, d = env.model, env.data
    t0 = time.perf_counter()
    for _ in range(n):
        mujoco.mj_step(m, d)
    return 1e6 * (time.perf_counter() - t0) / n


def bench(task: str, condition: str, f: float, seconds: float) -> dict[str, float]:
    t0 = time.perf_counter()
    run = demos.run_demo(task, condition, f, 1, seconds)
    demo_us = 1e6 * (time.perf_counter() - t0) / len(run.frame)
    demo_bare = _bare(run.env)
    fr = run.frame
    cols = [[f"leader_{j}_{k}" for j in LEARNED_JOINTS] for k in ("q", "dq", "tau")]
    q, dq, tau = (fr[c].to_numpy() for c in cols)
    env = tasks.make_task(task, condition, mode="autonomous", seed=1)

    def source(t: float):
        i = min(int(round(t * CONTROL_HZ)), len(fr) - 1)
        return q[i], dq[i], tau[i]

    ctrl = AutonomousController(env.scene, source)
    m, d = env.model, env.data
    n = len(fr)
    t0 = time.perf_counter()
    for _ in range(n):
        ctrl.step()
        theta = list(ctrl.follower.theta)
        mujoco.mj_step(m, d)
        env.check_failure(d.time, theta, ctrl.monitor)
    auto_us = 1e6 * (time.perf_counter() - t0) / n
    return {
        "demo_tick_us": demo_us,
        "demo_bare_step_us": demo_bare,
        "auto_tick_us": auto_us,
        "auto_bare_step_us": _bare(env),
    }


def main() -> None:
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 8.0
    print(f"{seconds:.0f} s per run; microseconds per 2 ms control tick")
    head = (
        "| task | condition | demo tick | demo bare mj_step | autonomous tick | auto bare mj_step |"
    )
    print(head)
    print("|---|---|---|---|---|---|")
    for task, spec in TASKS.items():
        for cond in spec.conditions:
            r = bench(task, cond, spec.f0, seconds)
            print(
                f"| {task} | {cond} | {r['demo_tick_us']:.0f} | {r['demo_bare_step_us']:.0f} | "
                f"{r['auto_tick_us']:.0f} | {r['auto_bare_step_us']:.0f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
