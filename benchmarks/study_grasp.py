"""Issue 21: why the second training's (seed 1) shaking model fails to grasp the tube.

``python benchmarks/study_grasp.py [--models DIR] [--f 1.0,2.0] [--seeds 101,202]
[--plants full,ideal] [--conditions water10ml,water25ml] [--sweep 12] [--out FILE.csv]``;
``--demos`` prints only the demonstrations' part.  About a minute on one core.

``DIR`` holds the shaking VFILC stores (default ``DATA_DIR/models/shaking_vfilc``, e.g. the
``full`` profile's); from it the study takes training seed 0's and seed 1's 12-epoch models
and seed 1's 9-epoch snapshot (``--which s0e12,s1e12,s1e9``, found by
:func:`vfilc.learning.training.training_seed` and
:func:`~vfilc.learning.training.model_snapshots`).  Each runs as plain VFIL (one iteration,
label = f_ref), on the ``full`` and the ``ideal`` plant (no servo envelope, bus delay or
task friction).

What "grasp failure" is: the kernel (:func:`vfilc.sim.tasks.kernel.task_tick`) ends an
iteration with ``K_MISSED`` when the tube is not held and the sensed gripper angle is below
``GRIP_CLOSED_RAD`` (the fingers closed on nothing), and the end-of-episode verdict
(:meth:`vfilc.sim.tasks.base.TaskEnv.final_failure`) calls an episode in which the lock never
engaged (both pads >= 0.5 N on the tube) a ``grasp_failure`` too.  The study tells them apart.

It prints three tables:

1. **demonstrations**: when the operator starts moving (``u_start``: model time, s, and
   ``n_start``: model steps at 25 Hz model time after the rest), when the gripper command
   closes (``leader_grip_q`` < 0.2 rad, ``t_close``) and the lock engages, and the TCP (the
   point between the pads) minus the tube's centre there (mm, base-frame axes: ``dx dy dz``,
   follower; ``cx cy cz``, the leader's angles through the kinematics).
2. **runs** (``--f`` x ``--seeds`` x conditions x plants x models): the failure; the event
   that ends the grasp attempt (``engage`` or ``miss``, time, TCP there, sensed and
   commanded gripper angle); ``n_start``: the first model step after the rest at which the
   commanded arm angles depart from their first value by > 0.05 rad (``-1``: the model
   never leaves the rest posture); ``t_close`` and the TCP there (follower ``d``, commanded
   angles ``c``); ``rmin``: the closest the TCP came to the tube's axis (mm) before the event
   (about 40-45 mm: the TCP never left the home posture's neighbourhood).  A run can leave
   the rest and fall back to it (a false start: ``n_start`` >= 0, no event).
3. **start sweep** (``--sweep`` seeds per model, plant and label 0.8/1.0/1.2/2.0, 5 s
   episodes, 10 ml), and the same with the start jitter off (``START_JITTER_RAD`` = 0 in
   :mod:`vfilc.sim.tasks.base`): how many runs leave the rest within 50 model steps (2 s model
   time; the operator leaves it after 7-12), and their median ``n_start``.

``--out FILE.csv`` writes the rows of table 2 (and ``FILE_sweep.csv`` those of table 3).
"""

from __future__ import annotations  # isort: skip_file

import vfilc  # noqa: F401  (first: pins the CPU kernels)

import argparse
import math
from pathlib import Path

import mujoco
import numpy as np
import pandas as pd

CLOSE_RAD = 0.2  #: commanded gripper angle taken as "the gripper closes" (open: 0.3 rad)
START_RAD = 0.05  #: departure of the commanded arm angles from their first value: "started"
SWEEP_LABELS = (0.8, 1.0, 1.2, 2.0)
NAN3 = np.full(3, math.nan)


def _tcp_rel(env, posture=None) -> np.ndarray:
    """TCP minus the tube's centre (m, world = base-frame axes); with ``posture`` the arm is put
    there on a scratch copy of the state (kinematics only)."""
    from vfilc.sim.robot import set_posture

    m, d = env.model, env.data
    fo = env.scene.follower
    if posture is not None:
        d2 = mujoco.MjData(m)
        d2.qpos[:] = d.qpos
        set_posture(m, d2, fo, tuple(float(x) for x in posture))
        d = d2
    return d.site_xpos[fo.tcp_site] - d.xpos[env._tube_body]


def _first(mask: np.ndarray) -> int:
    return int(np.argmax(mask)) if mask.any() else -1


def demo_grasps(demos_dir: Path) -> pd.DataFrame:
    """Table 1: the demonstrations' start and grasp."""
    from vfilc.core.config import LEARNED_JOINTS, MODEL_HZ, TASKS
    from vfilc.sim.robot import set_posture
    from vfilc.sim.tasks import make_task

    f0 = TASKS["shaking"].f0
    index = pd.read_parquet(demos_dir / "index.parquet")
    env = make_task("shaking", "water10ml", mode="autonomous", seed=0)
    fo = env.scene.follower
    rows = []
    for r in index.itertuples():
        fr = pd.read_parquet(demos_dir / r.file)
        env.reset(int(r.seed))  # the demonstration's rack placement
        t = fr["t"].to_numpy()
        q = fr[[f"follower_{j}_q" for j in LEARNED_JOINTS]].to_numpy()
        lq = fr[[f"leader_{j}_q" for j in LEARNED_JOINTS]].to_numpy()
        ks = _first(np.abs(lq[:, :-1] - lq[0, :-1]).max(axis=1) > START_RAD)
        k = _first(lq[:, -1] < CLOSE_RAD)
        kg = _first(fr["grasped"].to_numpy() > 0)
        rel = []
        for qq in (q[k], lq[k], q[kg]):
            set_posture(env.model, env.data, fo, tuple(qq))
            rel.append(_tcp_rel(env) * 1000)
        u = t[ks] * r.frequency_hz / f0
        rows.append({"f": r.frequency_hz, "seed": int(r.seed), "u_start": u,
                     "n_start": int(round(u * MODEL_HZ)), "t_close": t[k], "t_grasp": t[kg],
                     "dx": rel[0][0], "dy": rel[0][1], "dz": rel[0][2],
                     "cx": rel[1][0], "cy": rel[1][1], "cz": rel[1][2],
                     "ex": rel[2][0], "ey": rel[2][1], "ez": rel[2][2],
                     "grip": fr["follower_grip_q"].iloc[kg],
                     "cmd_grip": fr["leader_grip_q"].iloc[kg]})  # fmt: skip
    return pd.DataFrame(rows)


class Recording:
    """A model as the leader, keeping the leader angles it commands at every step (the
    warm-up steps included: :func:`run` drops them)."""

    def __init__(self, model, columns):
        self.model, self.columns, self.cmd = model, columns, []

    def reset(self):
        self.cmd = []
        return self.model.reset()

    def step(self, x):
        y = self.model.step(x)
        self.cmd.append(np.asarray(y, dtype=float)[self.columns])
        return y


def watch(env, rec: Recording) -> list:
    """Hook ``env.handle`` (the task kernel's codes; the episode binds it when it starts) to
    keep the end of the grasp attempt: (code, time, TCP - tube, tube position, sensed and
    commanded gripper angle)."""
    from vfilc.sim.tasks.kernel import K_ENGAGE, K_MISSED

    events: list = []
    handle = env.handle

    def hooked(code):
        if code in (K_ENGAGE, K_MISSED) and not events:
            d = env.data
            events.append((code, float(d.time), _tcp_rel(env), d.xpos[env._tube_body].copy(),
                           float(d.qpos[env.scene.follower.qpos[-1]]),
                           float(rec.cmd[-1][-1]) if rec.cmd else math.nan))  # fmt: skip
        return handle(code)

    env.handle = hooked
    return events


def run(env, rec: Recording, events: list, f: float, seed: int, duration: float,
        detail: bool = True) -> dict:  # fmt: skip
    """One plain-VFIL iteration and its start and grasp quantities (table 2's row)."""
    from vfilc.core.config import VIDEO_FPS
    from vfilc.runs.experiment import run_iteration
    from vfilc.sim.tasks.kernel import K_ENGAGE

    events.clear()
    env.reset(seed)
    tube0 = env.data.xpos[env._tube_body].copy()
    it = run_iteration(env, rec, "vfilc", f, f, seed=seed, duration_s=duration,
                       record_states=detail)  # fmt: skip
    st = np.asarray(it.step_times)
    cmd = np.array(rec.cmd)[len(rec.cmd) - len(st) :]  # the warm-up off
    ks = _first(np.abs(cmd[:, :-1] - cmd[0, :-1]).max(axis=1) > START_RAD)
    row = {"failure": it.failure or "ok", "t_end": float(it.trajectory[-1, 0]),
           "n_start": ks, "t_start": float(st[ks]) if ks >= 0 else math.nan}  # fmt: skip
    if not detail:
        return row
    ev = events[0] if events else None
    k = _first(cmd[:, -1] < CLOSE_RAD)
    states = it.states

    def at(tt):
        env.data.qpos[:] = states[min(int(round(tt * VIDEO_FPS)), len(states) - 1)]
        mujoco.mj_forward(env.model, env.data)

    rel = crel = NAN3
    if k >= 0:
        at(float(st[k]))
        rel, crel = _tcp_rel(env) * 1000, _tcp_rel(env, cmd[k]) * 1000
    last = ev[1] if ev else len(states) / VIDEO_FPS
    radial = []
    for fi in range(min(len(states), int(last * VIDEO_FPS) + 1)):
        at(fi / VIDEO_FPS)
        radial.append(float(np.hypot(*_tcp_rel(env)[:2])) * 1000)
    erel = ev[2] * 1000 if ev else NAN3
    row.update({"event": ("engage" if ev[0] == K_ENGAGE else "miss") if ev else "none",
                "t_event": ev[1] if ev else math.nan,
                "ex": erel[0], "ey": erel[1], "ez": erel[2],
                "grip": ev[4] if ev else math.nan, "cmd_grip": ev[5] if ev else math.nan,
                "tube_moved_mm": float(np.linalg.norm(ev[3] - tube0)) * 1000 if ev else math.nan,
                "t_close": float(st[k]) if k >= 0 else math.nan,
                "dx": rel[0], "dy": rel[1], "dz": rel[2],
                "cx": crel[0], "cy": crel[1], "cz": crel[2],
                "rmin": min(radial) if radial else math.nan,
                "cmd_grip_min": float(cmd[:, -1].min())})  # fmt: skip
    return row


def _models(folder: Path, which: str):
    from vfilc.learning.training import model_snapshots, training_seed

    files = {}
    for store in sorted(folder.iterdir()):
        pt = store / "model.pt"
        if pt.is_file():
            for ep, path in model_snapshots(pt).items():
                files[f"s{training_seed(pt)}e{ep}"] = path
    return [(tag, files[tag]) for tag in which.split(",")]


def main(argv=None) -> int:
    from vfilc.core.config import DATA_DIR, LEARNED_JOINTS
    from vfilc.learning.model import OUTPUT_NAMES
    from vfilc.learning.step import load_task_model
    from vfilc.sim.tasks import base, make_task

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--models", type=Path, default=DATA_DIR / "models" / "shaking_vfilc")
    p.add_argument("--demos-dir", type=Path, default=DATA_DIR / "demos" / "shaking")
    p.add_argument("--f", default="1.0,2.0", help="commands (Hz) of table 2, comma-separated")
    p.add_argument("--seeds", default="101,202", help="iteration seeds of table 2")
    p.add_argument("--plants", default="full,ideal")
    p.add_argument("--conditions", default="water10ml,water25ml")
    p.add_argument("--which", default="s0e12,s1e12,s1e9", help="models: s<seed>e<epochs>")
    p.add_argument("--episode-s", type=float, default=15.0, help="table 2's iteration length")
    p.add_argument("--sweep", type=int, default=12, help="seeds per cell of table 3 (0: none)")
    p.add_argument("--out", type=Path, default=None)
    p.add_argument("--demos", action="store_true", help="only the demonstrations' table")
    a = p.parse_args(argv)
    pd.set_option("display.width", 250)

    demos = demo_grasps(a.demos_dir)
    print("1. demonstrations (TCP - tube centre, mm; at the operator's close and at engage):")
    print(demos.round(3).to_string(index=False), flush=True)
    if a.demos:
        return 0
    lead = [OUTPUT_NAMES.index(f"leader_{j}_q") for j in LEARNED_JOINTS]
    models = [(tag, Recording(load_task_model(path)[0], lead))
              for tag, path in _models(a.models, a.which)]  # fmt: skip
    envs = {}
    for plant in a.plants.split(","):
        for cond in a.conditions.split(","):
            env = make_task("shaking", cond, mode="autonomous", seed=11, plant=plant)
            envs[(plant, cond)] = env

    print("\n2. runs (plain VFIL; n_start -1: never left the rest posture)", flush=True)
    rows = []
    for tag, rec in models:
        for (plant, cond), env in envs.items():
            events = watch(env, rec)
            for f in (float(x) for x in a.f.split(",")):
                for seed in (int(x) for x in a.seeds.split(",")):
                    r = {"model": tag, "plant": plant, "condition": cond, "f": f, "seed": seed,
                         **run(env, rec, events, f, seed, a.episode_s)}  # fmt: skip
                    rows.append(r)
                    print(f"{tag:5s} {plant:5s} {cond:9s} f={f:.1f} seed={seed:3d} "
                          f"{r['failure']:14s} n_start={r['n_start']:3d} "
                          f"{r['event']:6s}@{r['t_event']:5.2f} "
                          f"tcp=({r['ex']:5.1f},{r['ey']:5.1f},{r['ez']:5.1f}) "
                          f"grip={r['grip']:+.3f} cmd={r['cmd_grip']:+.3f} | "
                          f"t_close={r['t_close']:5.2f} "
                          f"d=({r['dx']:5.1f},{r['dy']:5.1f},{r['dz']:5.1f}) "
                          f"c=({r['cx']:5.1f},{r['cy']:5.1f},{r['cz']:5.1f}) "
                          f"rmin={r['rmin']:5.1f}", flush=True)  # fmt: skip
            del env.handle  # the class's own again
    if a.out is not None:
        pd.DataFrame(rows).to_csv(a.out, index=False)
        print(f"wrote {a.out}")
    if a.sweep <= 0:
        return 0

    print(f"\n3. start sweep: runs (of {a.sweep}, seeds 0..) that leave the rest within 50 model "
          "steps; median n_start of those", flush=True)  # fmt: skip
    sweep = []
    jitter = base.START_JITTER_RAD
    for tag, rec in models:
        for plant in a.plants.split(","):
            env = envs[(plant, "water10ml")]
            for jit in (jitter, 0.0):
                base.START_JITTER_RAD = jit
                cells = []
                for f in SWEEP_LABELS:
                    n = []
                    for seed in range(a.sweep if jit else 1):
                        r = run(env, rec, [], f, seed, 5.0, detail=False)
                        n.append(r["n_start"])
                        sweep.append({"model": tag, "plant": plant, "jitter": jit, "f": f,
                                      "seed": seed, **r})  # fmt: skip
                    ok = [x for x in n if 0 <= x <= 50]
                    cells.append(f"{f:.1f} Hz {len(ok):2d}/{len(n):2d} "
                                 f"({np.median(ok) if ok else math.nan:4.0f})")  # fmt: skip
                print(f"{tag:5s} {plant:5s} jitter={jit:.3f}  " + "  ".join(cells), flush=True)
    base.START_JITTER_RAD = jitter
    if a.out is not None:
        path = a.out.with_name(a.out.stem + "_sweep.csv")
        pd.DataFrame(sweep).to_csv(path, index=False)
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
