"""Issue 21: do a task's protocol conclusions hold for another training of its VFIL model?

``python benchmarks/study_trainings.py [--task wiping] [--profile full] [--workers 2]``

The learning chapter measures plain VFIL's curve on every training of
``config.BUDGET_TRAININGS``; the protocol chapters run the first training alone.  This runs
the task's whole protocol (:func:`vfilc.runs.protocol.run_protocol`) once per training: the
VFILC model of that training seed (:func:`vfilc.learning.training.train_seeds`, reused from
the learning chapter where it ran), the same chosen non-VFIL baseline and the same trial
seeds (:func:`vfilc.runs.protocol.run_protocol_training`, the task chapters' store, so the
trials a chapter has run are reused).  It prints per training the paper's rows of the task
(:func:`vfilc.book.task_chapter.trainings_against_the_paper`, with their bootstrap
intervals) and the VFILC failures per command by kind (``trainings_failures``), and writes
them to ``data/results/trainings/<task>_paper_rows.csv`` and ``<task>_failures.csv``.

The first training's run is chapter 06's (07's, 08's) own, at the same seeds: its rows equal
the chapter's.  Chapters 06 and 08 show the same tables; this runs them for mixing too,
whose protocol costs the most.
"""

from __future__ import annotations  # isort: skip_file

import vfilc  # noqa: F401  (first: pins the CPU kernels)

import argparse
import time

import pandas as pd


def main(argv=None) -> int:
    from vfilc.book.task_chapter import trainings_against_the_paper, trainings_failures
    from vfilc.core.config import BUDGET_TRAININGS, DATA_DIR, check_profile, check_task
    from vfilc.core.config import check_workers
    from vfilc.learning.training import train_seeds
    from vfilc.runs.baseline import task_models
    from vfilc.runs.protocol import run_protocol_training

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--task", default="wiping")
    p.add_argument("--profile", default="full")
    p.add_argument("--workers", type=int, default=2)
    a = p.parse_args(argv)
    task = check_task(a.task).name
    prof = check_profile(a.profile)
    workers = check_workers(a.workers)
    t0 = time.perf_counter()
    trained = train_seeds(prof, BUDGET_TRAININGS, (task,), workers=workers, progress=True)
    models = task_models(task, prof, workers=workers, progress=True)
    tables = {}
    for s in BUDGET_TRAININGS:
        tables[s] = run_protocol_training(task, prof, {**models, "vfilc": str(trained[(task, s)])},
                                          workers=workers, progress=True)  # fmt: skip
        print(f"training seed {s}: {time.perf_counter() - t0:.0f} s so far", flush=True)
    root = DATA_DIR / "results" / "trainings"
    cmp = trainings_against_the_paper(task, tables)
    cmp.to_csv(root / f"{task}_paper_rows.csv", index=False)
    fails = trainings_failures(tables)
    fails.to_csv(root / f"{task}_failures.csv", index=False)
    pd.set_option("display.width", 250)
    pd.set_option("display.max_colwidth", 120)
    print(cmp.to_string(index=False))
    print(fails.to_string(index=False))
    print(f"{time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
