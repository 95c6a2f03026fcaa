"""Issue 21: do a task's protocol conclusions hold for another training of its VFIL model?

``python benchmarks/study_trainings.py [--task wiping] [--profile full] [--workers 2]``

The learning chapter measures plain VFIL's curve on every training of
``config.BUDGET_TRAININGS``; the protocol chapters run the first training alone.  This runs
the task's whole protocol (:func:`vfilc.runs.protocol.run_protocol`) once per training: the
VFILC model of that training seed (:func:`vfilc.learning.training.train_seeds`, reused from
the learning chapter where it ran), the same chosen non-VFIL baseline and the same trial
seeds.  The results go to ``data/results/trainings/`` (the trials of both runs in one store,
so the baseline's trials, the same in both, run once).  It prints per training the paper's
rows of the task (:func:`vfilc.book.paper.compare`, with their bootstrap intervals) and the
VFILC failures per setting by kind, and writes them to
``data/results/trainings/<task>_paper_rows.csv`` and ``<task>_failures.csv``.

The first training's run is chapter 06's (07's, 08's) own, at the same seeds: its rows equal
the chapter's.
"""

from __future__ import annotations  # isort: skip_file

import vfilc  # noqa: F401  (first: pins the CPU kernels)

import argparse
import time

import pandas as pd


def main(argv=None) -> int:
    from vfilc.book.paper import compare
    from vfilc.core.config import BUDGET_TRAININGS, DATA_DIR, check_profile, check_task
    from vfilc.core.config import check_workers
    from vfilc.learning.training import train_seeds
    from vfilc.runs.baseline import select_baseline
    from vfilc.runs.measures import failure_counts
    from vfilc.runs.protocol import run_protocol

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--task", default="wiping")
    p.add_argument("--profile", default="full")
    p.add_argument("--workers", type=int, default=2)
    a = p.parse_args(argv)
    task = check_task(a.task).name
    prof = check_profile(a.profile)
    workers = check_workers(a.workers)
    root = DATA_DIR / "results" / "trainings"
    t0 = time.perf_counter()
    trained = train_seeds(prof, BUDGET_TRAININGS, (task,), workers=workers, progress=True)
    baseline = select_baseline(task, prof, workers=workers, progress=True).path
    rows, fails = [], []
    for s in BUDGET_TRAININGS:
        models = {"vfilc": str(trained[(task, s)]), "non_vfil": str(baseline)}
        table = run_protocol(task, prof, models, workers=workers, out_dir=root, progress=True)
        table.to_parquet(root / f"{task}_training{s}.parquet")
        cmp = compare({task: table})
        cmp = cmp[cmp.task == task].assign(training_seed=s)
        rows.append(cmp)
        vf = table[table.method == "vfilc"]
        for (f_cmd, gain, cond), d in vf.groupby(["f_cmd", "gain_set", "condition"]):
            n, bad, _, kinds = failure_counts(d)
            last = d[d.success.astype(bool)].iteration.max()
            fails.append({"training_seed": s, "f_cmd": f_cmd, "gain_set": gain,
                          "condition": cond, "attempts": n, "failed": bad,
                          "by_kind": kinds, "trials": d.trial.nunique(),
                          "reached_last": int((d[d.success.astype(bool)]
                                               .groupby("trial").iteration.max()
                                               == d.n_iterations.max()).sum()),
                          "last_iteration": last})  # fmt: skip
        print(f"training seed {s}: {time.perf_counter() - t0:.0f} s so far", flush=True)
    out = pd.concat(rows, ignore_index=True)
    out.to_csv(root / f"{task}_paper_rows.csv", index=False)
    f = pd.DataFrame(fails)
    f.to_csv(root / f"{task}_failures.csv", index=False)
    pd.set_option("display.width", 250)
    pd.set_option("display.max_colwidth", 120)
    show = ["training_seed", "setting", "metric", "paper", "ours", "ci_low", "ci_high", "basis"]
    print(out[show].round(3).to_string(index=False))
    print(f.to_string(index=False))
    print(f"{time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
