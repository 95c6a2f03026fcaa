"""Throughput of the 500 Hz leader-follower loop, against bare ``mj_step`` on the same model.

Prints simulated seconds per wall second for

- ``bare``: ``mj_step`` alone on the bilateral scene, both arms held by constant
  gravity-compensation torques (so the contact load is the same as in the loop);
- ``loop``: the full four-channel loop (sense both arms, DOB/RFOB, gravity model,
  four-channel law, operator impedance, ``mj_step``), no logging;
- the ratio loop/bare, and the controller's share per period;
- one arm's DOB/RFOB/command on plain floats against the same arithmetic in numpy (why the
  controller is written on floats).

Best of ``--repeat`` runs, to be robust to other load on the machine.

Usage: ``python benchmarks/bench_bilateral.py [--seconds 10] [--repeat 3]``
"""

from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np

from vfilc import control, operator, robot
from vfilc.config import CONTROL_DT, ENCODER_COUNTS


def bench_bare(seconds: float) -> float:
    """Simulated seconds per wall second of bare ``mj_step`` (gravity-holding torques)."""
    scene = robot.load_bilateral_scene()
    ctrl = control.BilateralController(scene)  # reset() writes the gravity-hold command
    del ctrl
    m, d = scene.model, scene.data
    n = int(round(seconds / CONTROL_DT))
    t0 = time.perf_counter()
    for _ in range(n):
        mujoco.mj_step(m, d)
    return seconds / (time.perf_counter() - t0)


def bench_loop(seconds: float) -> float:
    """Simulated seconds per wall second of the full bilateral loop with an operator."""
    scene = robot.load_bilateral_scene()
    op = operator.make_operator(0.6, seed=1)
    t0 = time.perf_counter()
    control.run_bilateral(scene, op, seconds, log_every=10**9, true_contact=False)
    return seconds / (time.perf_counter() - t0)


def bench_controller(steps: int = 5000) -> float:
    """Wall microseconds of one ``BilateralController.step`` (both arms)."""
    scene = robot.load_bilateral_scene()
    ctrl = control.BilateralController(scene)
    t0 = time.perf_counter()
    for _ in range(steps):
        ctrl.step()
    return (time.perf_counter() - t0) / steps * 1e6


def bench_observer_floats(steps: int = 20000) -> float:
    """Wall microseconds of one arm's observer + command on plain floats (gravity excluded)."""
    scene = robot.load_bilateral_scene()
    ctrl = control.BilateralController(scene)
    obs = ctrl.follower
    obs.gravity = lambda theta: [0.0] * 7  # time the observer, not mj_rne
    q = scene.data.qpos.tolist()
    ref = [0.0] * 7
    t0 = time.perf_counter()
    for k in range(steps):
        obs.sense(q, k * CONTROL_DT)
        obs.command(ref, k * CONTROL_DT)
    return (time.perf_counter() - t0) / steps * 1e6


def bench_observer_numpy(steps: int = 20000) -> float:
    """The same arithmetic vectorised over the 7 joints with numpy, for comparison."""
    p = control.SIM_PARAMS
    res = 2.0 * np.pi / ENCODER_COUNTS
    g, jn, d = np.array(p.g), np.array(p.inertia), np.array(p.friction)
    a, b, gj = 1.0 / (1.0 + g * p.dt), g * p.dt / (1.0 + g * p.dt), g * np.array(p.inertia)
    va, vb = (
        1.0 / (1.0 + p.velocity_cutoff * p.dt),
        p.velocity_cutoff / (1.0 + p.velocity_cutoff * p.dt),
    )
    lim = np.array(p.torque_limit)
    adr = np.array([0, 1, 3, 4, 5, 6, 7])
    q = np.zeros(18)
    th, om, zd, zr, cmd, tg, ref = (np.zeros(7) for _ in range(7))
    flags = np.zeros(7, dtype=bool)
    t0 = time.perf_counter()
    for _ in range(steps):
        new = np.round(q[adr] / res) * res
        om = va * om + vb * (new - th)
        th = new
        u = cmd + gj * om
        zd = a * zd + b * u
        dis = zd - gj * om
        zr = a * zr + b * (u - d * om - tg)
        _res = zr - gj * om
        flags |= np.abs(om) > p.velocity_limit
        c = ref + dis
        cmd = np.clip(c, -lim, lim)
        flags |= cmd != c
    del jn, _res
    return (time.perf_counter() - t0) / steps * 1e6


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="simulated seconds per run")
    ap.add_argument("--repeat", type=int, default=3, help="runs per measurement (best kept)")
    args = ap.parse_args(argv)
    bare = max(bench_bare(args.seconds) for _ in range(args.repeat))
    loop = max(bench_loop(args.seconds) for _ in range(args.repeat))
    ctrl_us = min(bench_controller() for _ in range(args.repeat))
    obs_f = min(bench_observer_floats() for _ in range(args.repeat))
    obs_np = min(bench_observer_numpy() for _ in range(args.repeat))
    period_us = CONTROL_DT * 1e6
    print(f"model: CRANE-X7 leader + follower, {1 / CONTROL_DT:.0f} Hz, one mj_step per period")
    print(f"bare mj_step     : {bare:8.1f} sim s / wall s  ({period_us / bare:6.1f} us/step)")
    print(f"bilateral loop   : {loop:8.1f} sim s / wall s  ({period_us / loop:6.1f} us/period)")
    print(f"ratio loop/bare  : {loop / bare:8.3f}  (loop is {bare / loop:.1f}x slower)")
    print(f"controller step  : {ctrl_us:8.1f} us (both arms, incl. 2 gravity-model mj_rne)")
    print(f"one arm's observer, floats : {obs_f:6.1f} us;  numpy over 7 joints : {obs_np:6.1f} us")


if __name__ == "__main__":
    main()
