"""Issue 21: does the wiping model's collapse past its demonstrated speeds come from its
frequency label, or from being played faster?

``python benchmarks/study_label.py NAME=MODEL [NAME=MODEL ...] [--f-refs ...] [--seeds ...]
[--out FILE.csv]``

VFIL plays a model faster by shortening its sampling period (``1 / (25 f_ref / f0)``); the
model also reads the frequency label as its first input, and a label above the demonstrated
band (0.4-0.8 Hz for wiping) is an input the network never saw. Each model (a wiping VFILC
``model.pt``) runs plain VFIL (one iteration) on the full plant at every f_ref of
``--f-refs`` and seed of ``--seeds``, twice:

* ``label = f_ref``, as the protocol runs it;
* ``label = f_ref`` clipped to the demonstrated band, so that the sampling period alone
  carries the command (the label stays where the model was trained).

If the clipped curve rises where the other one falls, the collapse is the label's; if both
fall, it is the motion played faster. One row per run goes to ``--out`` (CSV, appended, runs
already there are skipped); a table of f_res per condition and f_ref is printed.
"""

from __future__ import annotations  # isort: skip_file

import vfilc  # noqa: F401  (first: pins the CPU kernels)

import argparse
import math
import time
from pathlib import Path

import pandas as pd

SHORT = {"no_round_trip_15s": "NRT", "speed_limit": "SPD", "not_measurable": "NM"}


def table(df: pd.DataFrame) -> str:
    """One line per model, label mode and condition: f_ref -> f_res per seed."""
    lines = []
    for (name, mode, cond), g in df.groupby(["model", "label_mode", "condition"], sort=False):
        cells = []
        for f_ref, h in g.groupby("f_ref"):
            vals = [
                f"{r.f_res:.2f}" if not isinstance(r.failure, str) or not r.failure
                else SHORT.get(r.failure, r.failure)
                for r in h.sort_values("seed").itertuples()
            ]  # fmt: skip
            cells.append(f"{f_ref:g}->" + "/".join(vals))
        lines.append(f"{name:>12} {mode:>7} {cond}: " + "  ".join(cells))
    return "\n".join(lines)


def main(argv=None) -> int:
    from vfilc.core.config import DATA_DIR, check_task
    from vfilc.learning.step import load_task_model
    from vfilc.runs.experiment import run_iteration
    from vfilc.sim.tasks import make_task

    p = argparse.ArgumentParser()
    p.add_argument("models", nargs="+", help="NAME=PATH of a wiping VFILC model.pt")
    p.add_argument("--f-refs", default="0.6,1.0,1.4,1.8,2.2")
    p.add_argument("--seeds", default="1000,1001,1002")
    p.add_argument("--out", type=Path, default=DATA_DIR / "study" / "label.csv")
    args = p.parse_args(argv)
    spec = check_task("wiping")
    lo, hi = min(spec.demo_freqs), max(spec.demo_freqs)
    f_refs = [float(v) for v in args.f_refs.split(",")]
    seeds = [int(v) for v in args.seeds.split(",")]
    models = []
    for item in args.models:
        name, sep, path = item.partition("=")
        if not sep or not Path(path).is_file():
            p.error(f"expected NAME=PATH of an existing model file, got {item!r}")
        models.append((name, Path(path)))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    done = pd.read_csv(args.out) if args.out.exists() else pd.DataFrame()
    seen = (
        set(zip(done.model, done.label_mode, done.condition, done.f_ref, done.seed, strict=True))
        if len(done)
        else set()
    )
    envs = {c: make_task("wiping", c, mode="autonomous", seed=seeds[0], plant="full")
            for c in spec.conditions}  # fmt: skip
    for name, path in models:
        predictor, _ = load_task_model(path)
        for mode in ("f_ref", "clipped"):
            for cond in spec.conditions:
                for f_ref in f_refs:
                    label = f_ref if mode == "f_ref" else min(max(f_ref, lo), hi)
                    for seed in seeds:
                        if (name, mode, cond, f_ref, seed) in seen:
                            continue
                        t0 = time.perf_counter()
                        it = run_iteration(envs[cond], predictor, "vfilc", f_ref, label, seed=seed)
                        ok = math.isfinite(it.f_res)
                        row = {"model": name, "label_mode": mode, "condition": cond,
                               "f_ref": f_ref, "label": label, "seed": seed,
                               "f_res": it.f_res if ok else float("nan"),
                               "failure": it.failure or "",
                               "wall_s": round(time.perf_counter() - t0, 2),
                               "path": str(path)}  # fmt: skip
                        done = pd.concat([done, pd.DataFrame([row])], ignore_index=True)
                        done.to_csv(args.out, index=False)
    print(table(done[done.model.isin([n for n, _ in models])]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
