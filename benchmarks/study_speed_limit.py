"""Issue 21: why the wiping model meets the speed limit where the operator does not.

``python benchmarks/study_speed_limit.py MODEL [--f 1.0,1.4,1.6,1.8] [--out FILE.csv]``;
``python benchmarks/study_speed_limit.py --demos`` prints the demonstrations' strokes.

The same commands three ways, each on its own:

* the **operator** on the full plant (a bilateral demonstration, ``run_demo`` with seed 3,
  15 s), which is what the model learned from;
* the **model** (``MODEL``: a wiping VFILC ``model.pt``, e.g. the ``full`` profile's under
  ``data/models/wiping_vfilc/``) as plain VFIL (one iteration, label = f_ref) on the **full**
  plant, two seeds;
* the same model on the **ideal** plant (no servo envelopes, bus delay or task friction).

Per run and learned joint: the leader's 5-95 % swing (the operator's hand, or the angles the
model commands at its steps), the peak sensed speed (the speed limit is the XM430's no-load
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


def demo_strokes() -> None:
    """Print the demonstrations' stroke: swing and peak speed / (pi f swing), j4 and j6."""
    from vfilc.core.config import DATA_DIR

    root = DATA_DIR / "demos" / "wiping"
    index = pd.read_parquet(root / "index.parquet")
    rows = []
    for r in index[index["success"]].itertuples():
        fr = pd.read_parquet(root / f"{r.demo_id}.parquet")
        keep = fr["t"] >= r.periodic_start_s + 1.0
        for j in ("j4", "j6"):
            q = fr.loc[keep, f"follower_{j}_q"].to_numpy()
            peak = float(np.abs(fr.loc[keep, f"follower_{j}_dq"]).max())
            lo, hi = np.percentile(q, [5.0, 95.0])
            rows.append({"condition": r.condition, "f": r.frequency_hz, "joint": j,
                         "swing": hi - lo,
                         "peak_ratio": peak / (np.pi * r.measured_hz * (hi - lo))})  # fmt: skip
    df = pd.DataFrame(rows)
    summary = df.groupby(["joint", "condition", "f"]).agg(["min", "max"]).round(2)
    print(f"{len(index[index['success']])} demonstrations under {root}")
    print(summary.to_string())


def main(argv=None) -> int:
    from vfilc.core.config import LEARNED_JOINTS
    from vfilc.learning.model import OUTPUT_NAMES
    from vfilc.learning.step import load_task_model
    from vfilc.runs.demos import run_demo
    from vfilc.runs.experiment import run_iteration
    from vfilc.sim.tasks import make_task

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("model", type=Path, nargs="?")
    p.add_argument("--f", default="1.0,1.4,1.6,1.8", help="commands (Hz), comma-separated")
    p.add_argument("--seeds", default="101,202", help="the model's iteration seeds")
    p.add_argument("--out", type=Path, default=None)
    p.add_argument(
        "--demos",
        action="store_true",
        help="only the stored wiping demonstrations (DATA_DIR/demos): per surface and frequency, "
        "the follower's j4 and j6 swing and peak speed over pi * f * swing",
    )
    a = p.parse_args(argv)
    if a.demos:
        demo_strokes()
        return 0
    if a.model is None:
        p.error("a MODEL is needed (or --demos)")
    freqs = [float(x) for x in a.f.split(",")]
    seeds = [int(x) for x in a.seeds.split(",")]
    rows = []

    def add(who, plant, cond, f, seed, f_meas, failure, peak, swing, leader_swing):
        for j, name in enumerate(LEARNED_JOINTS):
            rows.append({"who": who, "plant": plant, "condition": cond, "f_cmd": f,
                         "seed": seed, "f_meas": f_meas, "failure": failure, "joint": name,
                         "peak_speed": float(peak[j]), "swing": float(swing[j]),
                         "leader_swing": float(leader_swing[j])})  # fmt: skip
        j = int(np.argmax(peak))
        print(f"{who:8s} {plant:5s} {cond} f={f:.2f} seed={seed:3d}  f_meas={f_meas:6.3f}  "
              f"{failure or 'ok':12s} nearest the limit: {LEARNED_JOINTS[j]} "
              f"{peak[j]:.3f} rad/s, swing {swing[j]:.3f} rad (leader's {leader_swing[j]:.3f})",
              flush=True)  # fmt: skip

    def swing_of(t, q, t0):
        lo, hi = np.percentile(q[t >= t0], [5.0, 95.0], axis=0)
        return hi - lo

    for cond in ("h10cm", "h15cm"):
        for f in freqs:
            d = run_demo("wiping", cond, f, 3, 15.0)
            fr = d.frame
            q = fr[[f"follower_{j}_q" for j in LEARNED_JOINTS]].to_numpy()
            dq = fr[[f"follower_{j}_dq" for j in LEARNED_JOINTS]].to_numpy()
            t0 = d.summary["periodic_start_s"] + 1
            peak, swing = _per_joint(fr["t"].to_numpy(), q, dq, t0)
            lq = fr[[f"leader_{j}_q" for j in LEARNED_JOINTS]].to_numpy()
            lead = swing_of(fr["t"].to_numpy(), lq, t0)
            add("operator", "full", cond, f, 3, float(d.summary["measured_hz"]),
                str(d.summary["failure"]), peak, swing, lead)  # fmt: skip
    model = load_task_model(a.model)[0]
    leader_cols = [OUTPUT_NAMES.index(f"leader_{j}_q") for j in LEARNED_JOINTS]

    class Recording:
        """The model, keeping the leader angles it commands at every step."""

        def __init__(self):
            self.leader = []

        def reset(self):
            self.leader = []
            return model.reset()

        def step(self, x):
            y = model.step(x)
            self.leader.append(np.asarray(y, dtype=float)[leader_cols])
            return y

        def __getattr__(self, name):
            return getattr(model, name)

    predictor = Recording()
    for plant in ("full", "ideal"):
        for cond in ("h10cm", "h15cm"):
            env = make_task("wiping", cond, mode="autonomous", seed=11, plant=plant)
            for f in freqs:
                for seed in seeds:
                    it = run_iteration(env, predictor, "vfilc", f, f, seed=seed)
                    tr = it.trajectory
                    t0 = getattr(env, "work_start", None) or 0.0
                    peak, swing = _per_joint(tr[:, 0], tr[:, 1:8], tr[:, 8:15], t0)
                    steps = np.asarray(it.step_times)[: len(predictor.leader)]
                    lead = np.array(predictor.leader)[: len(steps)]
                    add("model", plant, cond, f, seed, float(it.f_res), it.failure, peak, swing,
                        swing_of(steps, lead, t0))  # fmt: skip
    if a.out is not None:
        pd.DataFrame(rows).to_csv(a.out, index=False)
        print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
