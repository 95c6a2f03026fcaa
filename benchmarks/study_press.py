"""Issue 21, item 3: is a wipe a wipe on the surface?  The pressed share of every round trip.

``python benchmarks/study_press.py MODEL [--f 0.6,1.4,2.0,2.8,3.5] [--seeds 101,202]
[--demo-f 0.6,1.0,1.4,1.8] [--out FILE.csv]``

Wiping counts an attempt as done when the measuring joint (J2) makes a full period after the
work started; since this study, a period counts only if the eraser pressed the surface (the
work rule: more than 1 N normal force) in at least ``WORKING_SHARE_MIN`` of its control
periods (:meth:`vfilc.sim.tasks.base.TaskEnv.working_shares`).  For each run this prints the
pressed share of its round trips (lowest, median, highest), the verdict with the rule and the
verdict without it (``MOTION_WHILE_WORKING`` off, the criterion before):

* the **operator** on the full plant (bilateral demonstrations, seed 3, 15 s) at
  ``--demo-f``: what a wipe the model learned from looks like;
* the **model** (``MODEL``: a wiping VFILC ``model.pt``, e.g. the ``full`` profile's under
  ``data/models/wiping_vfilc/``) as plain VFIL (one iteration, label = f_ref) on the full plant
  at ``--f``, ``--seeds`` each: how far up the commands its round trips stay on the surface.
"""

from __future__ import annotations  # isort: skip_file

import vfilc  # noqa: F401  (first: pins the CPU kernels)

import argparse
from pathlib import Path

import numpy as np
import pandas as pd


def _shares(env, times, angles) -> tuple[np.ndarray, str, str]:
    """The run's pressed shares, and its verdict with and without the rule."""
    shares = env.working_shares(times, angles)
    with_rule = env.final_failure(times, angles)
    env.MOTION_WHILE_WORKING = False  # an instance attribute: the class keeps the rule
    try:
        without = env.final_failure(times, angles)
    finally:
        del env.MOTION_WHILE_WORKING
    return shares, with_rule, without


def main(argv=None) -> int:
    from vfilc.core.config import LEARNED_JOINTS
    from vfilc.learning.step import load_task_model
    from vfilc.runs.demos import run_demo
    from vfilc.runs.experiment import run_iteration
    from vfilc.sim.tasks import make_task

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("model", type=Path)
    p.add_argument("--f", default="0.6,1.4,2.0,2.8,3.5", help="the model's commands (Hz)")
    p.add_argument("--seeds", default="101,202", help="the model's iteration seeds")
    p.add_argument("--demo-f", default="0.6,1.0,1.4,1.8", help="the operator's metronome (Hz)")
    p.add_argument("--out", type=Path, default=None)
    a = p.parse_args(argv)
    rows = []

    def add(who, cond, f, seed, f_meas, ended, shares, with_rule, without):
        s = np.asarray(shares)
        row = {"who": who, "condition": cond, "f_cmd": f, "seed": seed, "f_meas": f_meas,
               "ended": ended, "round_trips": s.size,
               "share_min": s.min() if s.size else np.nan,
               "share_median": float(np.median(s)) if s.size else np.nan,
               "share_max": s.max() if s.size else np.nan,
               "verdict": with_rule or "ok", "verdict_before": without or "ok"}  # fmt: skip
        rows.append(row)
        print(f"{who:8s} {cond} f={f:.2f} seed={seed:3d} f_meas={f_meas:6.3f} "
              f"{ended or '-':12s} trips={s.size:2d} pressed share min/median/max "
              f"{row['share_min']:.2f}/{row['share_median']:.2f}/{row['share_max']:.2f}  "
              f"verdict {row['verdict']:18s} before {row['verdict_before']}",
              flush=True)  # fmt: skip

    for cond in ("h10cm", "h15cm"):
        for f in (float(x) for x in a.demo_f.split(",")):
            d = run_demo("wiping", cond, f, 3, 15.0)
            times = d.frame["t"].to_numpy()
            angles = d.frame[[f"follower_{j}_q" for j in LEARNED_JOINTS]].to_numpy()
            add("operator", cond, f, 3, float(d.summary["measured_hz"]), "",
                *_shares(d.env, times, angles))  # fmt: skip
    model = load_task_model(a.model)[0]
    for cond in ("h10cm", "h15cm"):
        env = make_task("wiping", cond, mode="autonomous", seed=0)
        for f in (float(x) for x in a.f.split(",")):
            for seed in (int(x) for x in a.seeds.split(",")):
                it = run_iteration(env, model, "vfilc", f, label=f, seed=seed)
                t, q = it.trajectory[:, 0], it.trajectory[:, 1:8]
                if it.failure and it.failure != "no_round_trip_15s":  # ended by a tick check
                    add("model", cond, f, seed, it.f_res, it.failure, [], it.failure,
                        it.failure)  # fmt: skip
                    continue
                add("model", cond, f, seed, it.f_res, "", *_shares(env, t, q))
    if a.out is not None:
        pd.DataFrame(rows).to_csv(a.out, index=False)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
