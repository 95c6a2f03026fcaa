"""Issue 21: why the wiping model meets the speed limit where the operator does not.

``python benchmarks/study_speed_limit.py MODEL [--f 1.0,1.4,1.6,1.8] [--out FILE.csv]``

The same commands three ways, each on its own:

* the **operator** on the full plant (a bilateral demonstration, ``run_demo`` with seed 3,
  15 s), which is what the model learned from;
* the **model** (``MODEL``: a wiping VFILC ``model.pt``, e.g. the ``full`` profile's under
  ``data/models/wiping_vfilc/``) as plain VFIL (one iteration, label = f_ref) on the **full**
  plant, two seeds;
* the same model on the **ideal** plant (no servo envelopes, bus delay or task friction).

Per run and learned joint: the peak sensed speed (the speed limit is the XM430's no-load
speed, ``vfilc.core.config.VELOCITY_LIMIT``, 4.8171 rad/s) and the 5-95 % swing of the angle
over the periodic part (from 1 s after the operator's ramp, or from the model's start of
work), with the measured frequency and the failure.  One row per run and joint goes to
``--out`` (CSV); a summary of the joint nearest the limit is printed.
"""

from __future__ import annotations  # isort: skip_file

import vfilc  # noqa: F401  (first: pins the CPU kernels)

import argparse
from pathlib import Path

import numpy as np
import pandas as pd


def _per_joint(t, q, dq, t0):
    keep = t >= t0
    lo, hi = np.percentile(q[keep], [5.0, 95.0], axis=0)
    return np.abs(dq[keep]).max(axis=0), hi - lo


def main(argv=None) -> int:
    from vfilc.core.config import LEARNED_JOINTS
    from vfilc.learning.step import load_task_model
    from vfilc.runs.demos import run_demo
    from vfilc.runs.experiment import run_iteration
    from vfilc.sim.tasks import make_task

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("model", type=Path)
    p.add_argument("--f", default="1.0,1.4,1.6,1.8", help="commands (Hz), comma-separated")
    p.add_argument("--seeds", default="101,202", help="the model's iteration seeds")
    p.add_argument("--out", type=Path, default=None)
    a = p.parse_args(argv)
    freqs = [float(x) for x in a.f.split(",")]
    seeds = [int(x) for x in a.seeds.split(",")]
    rows = []

    def add(who, plant, cond, f, seed, f_meas, failure, peak, swing):
        for j, name in enumerate(LEARNED_JOINTS):
            rows.append({"who": who, "plant": plant, "condition": cond, "f_cmd": f,
                         "seed": seed, "f_meas": f_meas, "failure": failure, "joint": name,
                         "peak_speed": float(peak[j]), "swing": float(swing[j])})  # fmt: skip
        j = int(np.argmax(peak))
        print(f"{who:8s} {plant:5s} {cond} f={f:.2f} seed={seed:3d}  f_meas={f_meas:6.3f}  "
              f"{failure or 'ok':12s} nearest the limit: {LEARNED_JOINTS[j]} "
              f"{peak[j]:.3f} rad/s, swing {swing[j]:.3f} rad", flush=True)  # fmt: skip

    for cond in ("h10cm", "h15cm"):
        for f in freqs:
            d = run_demo("wiping", cond, f, 3, 15.0)
            fr = d.frame
            q = fr[[f"follower_{j}_q" for j in LEARNED_JOINTS]].to_numpy()
            dq = fr[[f"follower_{j}_dq" for j in LEARNED_JOINTS]].to_numpy()
            peak, swing = _per_joint(fr["t"].to_numpy(), q, dq, d.summary["periodic_start_s"] + 1)
            add("operator", "full", cond, f, 3, float(d.summary["measured_hz"]),
                str(d.summary["failure"]), peak, swing)  # fmt: skip
    predictor = load_task_model(a.model)[0]
    for plant in ("full", "ideal"):
        for cond in ("h10cm", "h15cm"):
            env = make_task("wiping", cond, mode="autonomous", seed=11, plant=plant)
            for f in freqs:
                for seed in seeds:
                    it = run_iteration(env, predictor, "vfilc", f, f, seed=seed)
                    tr = it.trajectory
                    t0 = getattr(env, "work_start", None) or 0.0
                    peak, swing = _per_joint(tr[:, 0], tr[:, 1:8], tr[:, 8:15], t0)
                    add("model", plant, cond, f, seed, float(it.f_res), it.failure, peak, swing)
    if a.out is not None:
        pd.DataFrame(rows).to_csv(a.out, index=False)
        print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
