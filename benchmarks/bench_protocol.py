"""How the protocol's cost grows with the work and with workers, and what the last full run took.

``python benchmarks/bench_protocol.py`` prints, in one run:

* wall time of a sweep of benchmark trials (:mod:`vfilc.runs.scaling`: real closed loop, a model
  of the profile's size) at 1x, 2x and 4x the work on one worker, and the 4x sweep on two
  local worker processes and on a local Dask cluster of two: simulated seconds per wall
  second and the speed-up over one worker;
* the stage times of the last ``make reproduce`` of each profile (``data/timings.csv``), with
  the targets of issue 12: the protocol's simulation (stages 06-08) under 6 min, the six
  trainings under 8 min, the whole full run under 20 min.

It writes the scaling table to ``data/bench/scaling.csv`` and, for the Reproducibility page,
the table, its plot and where it was measured to ``book/_static/bench/`` (committed: the page
shows the last ``make bench`` of the repository, with its commit and date).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import pandas as pd  # noqa: E402

from vfilc.core.config import DATA_DIR  # noqa: E402
from vfilc.runs.scaling import measure_scaling  # noqa: E402

TARGETS = (  # (label, stages, limit in s)
    ("protocol simulation, stages 06-08", ("06_wiping", "07_mixing", "08_shaking"), 360.0),
    ("six trainings, stage 05", ("05_learning",), 480.0),
)


def stage_report(path) -> None:
    if not path.exists():
        print("  none yet: run `make reproduce`")
        return
    t = pd.read_csv(path)
    ok = t[t.ok == 1]
    last = ok.groupby(["stage", "profile"]).tail(1)
    print("last run of each stage (a rerun from cache is fast):")
    print(last[["stage", "profile", "seconds", "finished_utc"]].to_string(index=False))
    # a stage that reused its outputs says nothing about its cost: judge the targets on the
    # longest finished run of each stage on record, the one that did the work
    longest = ok.loc[ok.groupby(["stage", "profile"]).seconds.idxmax()]
    print("longest finished run of each stage on record (the targets are judged on these):")
    print(longest[["stage", "profile", "seconds", "finished_utc"]].to_string(index=False))
    full = longest[longest.profile == "full"].set_index("stage").seconds
    for label, stages, limit in TARGETS:
        if all(s in full for s in stages):
            s = float(sum(full[s] for s in stages))
            verdict = "met" if s <= limit else f"missed by {s - limit:.0f} s"
            print(f"  {label}: {s:.0f} s against {limit:.0f} s ({verdict})")
    if len(full):
        total = float(full.sum())
        print(f"  all full-profile stages: {total / 60:.1f} min against 20 min")


def page_table(table: pd.DataFrame) -> pd.DataFrame:
    """The scaling table as the Reproducibility page shows it: each number column written
    to a fixed number of decimals (``2.70``, not ``2.698101706999296`` or ``2.7``)."""
    digits = {"simulated_s": 1, "wall_s": 2, "sim_per_wall": 1, "speedup": 2}
    out = table.copy()
    for col, d in digits.items():
        if col in out.columns:
            out[col] = [f"{float(v):.{d}f}" for v in out[col]]
    return out


def publish(table: pd.DataFrame) -> None:
    """The scaling table, its plot and where it was measured, for the Reproducibility page."""
    import datetime
    import subprocess

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from vfilc.book.plots import plot_scaling

    root = Path(__file__).resolve().parents[1]
    dest = root / "book" / "_static" / "bench"
    dest.mkdir(parents=True, exist_ok=True)
    # the page shows what a reader can compare: times to 0.01 s, rates to 0.1, speed-ups to 0.01
    # (data/bench/scaling.csv keeps every digit)
    page_table(table).to_csv(dest / "scaling.csv", index=False)
    fig, ax = plt.subplots(figsize=(6.5, 3.4), constrained_layout=True)
    plot_scaling(ax, table)
    fig.savefig(dest / "scaling.png", dpi=120)
    plt.close(fig)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root,
                            capture_output=True, text=True).stdout.strip() or "unknown"  # fmt: skip
    when = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    (dest / "scaling.txt").write_text(
        f"commit {commit}, {when}, {os.cpu_count()} CPUs\n", encoding="utf-8"
    )
    print(f"published to {dest}")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=4, help="benchmark trials at 1x")
    ap.add_argument("--seconds", type=float, default=6.0, help="length of one iteration (s)")
    ap.add_argument("--no-dask", action="store_true", help="skip the Dask cluster")
    args = ap.parse_args(argv)
    table = measure_scaling(args.trials, seconds=args.seconds, dask=not args.no_dask)
    print("protocol cost against work and workers (benchmark trials, 2 iterations each)")
    print(table.round(3).to_string(index=False))
    out = DATA_DIR / "bench"
    out.mkdir(parents=True, exist_ok=True)
    table.to_csv(out / "scaling.csv", index=False)
    publish(table)
    print(f"\nlast stage times ({DATA_DIR / 'timings.csv'})")
    stage_report(DATA_DIR / "timings.csv")


if __name__ == "__main__":
    main()
