"""Cost of the rollout videos (vfilc.media.render): render, text, encode, file size, per GL backend.

Makes the two kinds of clip the task chapters show, from states made here without the
learned model (so it runs on a fresh clone in seconds):

- ``pair``: two autonomous wiping scenes side by side (VIDEO_PANEL_SIZE each), the
  follower moved along the simulated operator's trajectory at two speeds (forward
  kinematics, no simulation: only the pictures matter here);
- ``demo``: the bilateral scene, both arms along the same trajectory, one camera
  (VIDEO_DEMO_SIZE), leader and follower labelled;

and also records one second of the autonomous scene stepped with zero control through
:class:`~vfilc.sim.rollout.RolloutRecorder`, saved and loaded again (the path a run takes).

Each backend runs in its own process (MUJOCO_GL is read when mujoco is imported) with
llvmpipe on one thread (LP_NUM_THREADS=1) and x264 on one thread, and prints per frame
render / text / encode milliseconds, wall and CPU seconds (this process and ffmpeg), the
file sizes, and the estimate for nine clips.  Run:
``python benchmarks/bench_video.py [seconds] [backend ...]`` (default 10 s, egl osmesa).
"""

from __future__ import annotations

import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def _cpu() -> tuple[float, float]:
    """CPU seconds of this process (with llvmpipe's threads) and of its finished children
    (ffmpeg)."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime, kids.ru_utime + kids.ru_stime


def _operator_rollout(env, frequency: float, seconds: float, t0: float):
    """States of ``env`` with its arm(s) on the operator's trajectory from ``t0``."""
    import numpy as np

    from vfilc.core.config import VIDEO_FPS
    from vfilc.sim import rollout
    from vfilc.sim.robot import set_posture

    traj = env.operator_trajectory(frequency, 0)
    times = np.arange(round(seconds * VIDEO_FPS)) / VIDEO_FPS
    qpos = []
    for t in times:
        q, _ = traj(t0 + t)
        for arm in (env.scene.leader, env.scene.follower):
            if arm is not None:
                set_posture(env.model, env.data, arm, q)
        qpos.append(env.data.qpos.copy())
    return rollout.Rollout.from_model(env.model, times, np.array(qpos))


def _zero_control_rollout(env, seconds: float):
    """One run of ``env`` stepped with zero control, recorded as a run would record it."""
    import mujoco

    from vfilc.sim import rollout

    env.reset(0)
    m, d = env.model, env.data
    d.ctrl[:] = 0.0
    rec = rollout.RolloutRecorder(m)
    rec.record(d.time, d.qpos)
    for _ in range(round(seconds / m.opt.timestep)):
        mujoco.mj_step(m, d)
        rec.record(d.time, d.qpos)
    return rec.rollout(task=env.task, condition=env.condition, mode=env.mode, note="zero control")


def child(seconds: float) -> None:
    from vfilc.core.config import VIDEO_DEMO_SIZE, VIDEO_PANEL_SIZE
    from vfilc.media import mp4, render
    from vfilc.sim import rollout
    from vfilc.sim.tasks import make_task

    backend = os.environ["MUJOCO_GL"]
    out = Path(tempfile.mkdtemp(prefix="bench_video_"))
    auto = make_task("wiping", "h10cm", mode="autonomous")
    demo = make_task("wiping", "h10cm", mode="demo")
    start = auto.operator_trajectory(1.0, 0).periodic_start - 2.0
    slow = _operator_rollout(auto, 1.0, seconds, start)
    fast = _operator_rollout(auto, 1.4, seconds, start)
    both = _operator_rollout(demo, 1.0, seconds, start)
    zero = _zero_control_rollout(auto, 1.0)
    rollout.save_rollout(out / "zero.npz", zero)
    zero = rollout.load_rollout(out / "zero.npz", auto.model)

    t = time.perf_counter()
    with render.SceneRenderer(auto, VIDEO_PANEL_SIZE) as r:
        r.set_state(slow.qpos[0], slow.body_pos, slow.body_quat)
        r.render(render.task_camera(auto))
    print(f"[{backend}] renderer start + first frame: {time.perf_counter() - t:.2f} s")

    cam = render.task_camera(auto)
    clips = {
        "pair": [
            render.Panel(auto, slow, "VFIL, iteration 1", cam, note="f_res 1.00 Hz"),
            render.Panel(auto, fast, "VFILC, iteration 10", cam, note="f_res 1.40 Hz"),
        ],
        "demo": [
            render.Panel(
                demo,
                both,
                "demonstration, bilateral control",
                render.bilateral_camera(demo),
                note="metronome 1.00 Hz",
                labels=render.arm_labels(demo),
            )
        ],
        "zero": [render.Panel(auto, zero, "zero control, 1 s", cam)],
    }
    sizes = {"pair": VIDEO_PANEL_SIZE, "demo": VIDEO_DEMO_SIZE, "zero": VIDEO_PANEL_SIZE}
    cost = {}
    for name, panels in clips.items():
        wall, cpu = time.perf_counter(), _cpu()
        v = render.render_video(panels, out / f"{name}.mp4", size=sizes[name])
        wall = time.perf_counter() - wall
        own, kids = (b - a for a, b in zip(cpu, _cpu(), strict=True))
        info = mp4.mp4_info(v.path)
        cost[name] = own + kids
        print(
            f"[{backend}] {name}: {v.width}x{v.height}, {v.n_frames} frames "
            f"({v.duration:.1f} s, mp4 {info.duration_s:.2f} s, {info.video_codecs}), "
            f"{v.n_renders} renders: render {1e3 * v.render_s / v.n_renders:.1f} ms/render, "
            f"text {1e3 * v.text_s / v.n_frames:.1f} ms/frame, "
            f"encode wait {1e3 * v.encode_s / v.n_frames:.1f} ms/frame; wall {wall:.1f} s, "
            f"CPU {own:.1f} s here + {kids:.1f} s ffmpeg; {v.size_bytes / 1e3:.0f} kB, poster "
            f"{v.poster.stat().st_size / 1e3:.0f} kB"
        )
    per_s = {k: cost[k] / seconds for k in ("pair", "demo")}
    nine = 10.0 * (6 * per_s["pair"] + 3 * per_s["demo"])
    print(
        f"[{backend}] estimate, six 10 s pairs + three 10 s demos: {nine:.0f} s of CPU "
        f"({per_s['pair']:.2f} s per clip second for a pair, {per_s['demo']:.2f} for a demo)"
    )
    print(f"[{backend}] files in {out}")


def main(argv: list[str]) -> None:
    seconds = float(argv[0]) if argv else 10.0
    backends = argv[1:] or ["egl", "osmesa"]
    for backend in backends:
        env = dict(os.environ, MUJOCO_GL=backend, LP_NUM_THREADS="1")
        env.pop("PYOPENGL_PLATFORM", None)
        cmd = [sys.executable, __file__, "--child", str(seconds)]
        if subprocess.run(cmd, env=env).returncode != 0:
            print(f"[{backend}] failed (for osmesa: apt-get install libosmesa6)")


if __name__ == "__main__":
    if sys.argv[1:2] == ["--child"]:
        child(float(sys.argv[2]))
    else:
        main(sys.argv[1:])
