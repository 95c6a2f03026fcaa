"""Issue 17's time targets beside what the last run measured.

``python benchmarks/targets.py [TIMINGS_CSV] [--ci-seconds S]`` reads the stage times that
``make reproduce`` appends to ``data/timings.csv`` (the newest row of every stage) and
prints, for each target of the speed issue, the measured figure, the target and whether it
is met:

* training (chapter 05, all models) within 15 min;
* the protocol chapters 06-08 within 12 min together, mixing (07) alone within 7;
* the whole ``make reproduce`` (every chapter and the book) within 35 min;
* ``.ci/run`` within 45 min, if its wall time is given (``--ci-seconds``, from the CI log).

The targets are set for the ``full`` profile; timings of another profile are printed
against them all the same, with the profile named, since they say how far off a profile
is.  The closed-loop target (at least 0.6 of bare ``mj_step``) is printed beside each
scene's ratio by ``benchmarks/bench_closed_loop.py``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pandas as pd

#: (what, the stages it sums, target seconds)
TARGETS: tuple[tuple[str, tuple[str, ...], float], ...] = (
    ("training, all models (05)", ("05_learning",), 15 * 60),
    ("protocol chapters 06-08", ("06_wiping", "07_mixing", "08_shaking"), 12 * 60),
    ("mixing protocol (07)", ("07_mixing",), 7 * 60),
    ("make reproduce, every stage", (), 35 * 60),  # () = all stages
)
CI_TARGET_S = 45 * 60


def newest_run(timings: pd.DataFrame) -> pd.DataFrame:
    """The newest row of every stage (a rerun appends; an earlier stage keeps its last)."""
    t = timings.sort_values("finished_utc", kind="stable")
    return t.groupby("stage", sort=True).tail(1).set_index("stage")


def report(timings: pd.DataFrame, ci_seconds: float | None = None) -> list[str]:
    run = newest_run(timings)
    profiles = sorted({str(p) for p in run["profile"] if str(p) != "-"})
    lines = [f"targets of issue 17 (set for the full profile); timings of: {', '.join(profiles)}"]
    lines.append(f"{'what':<32} {'measured':>10} {'target':>8}  verdict")
    rows = [(w, float(run["seconds"].sum() if not s else run.reindex(list(s))["seconds"].sum()),
             t, all(x in run.index for x in s)) for w, s, t in TARGETS]  # fmt: skip
    if ci_seconds is not None:
        rows.append((".ci/run", float(ci_seconds), CI_TARGET_S, True))
    for what, measured, target, complete in rows:
        if not complete:
            lines.append(f"{what:<32} {'-':>10} {target / 60:>6.0f} m  not in these timings")
            continue
        verdict = "met" if measured <= target else f"missed by {measured / target:.2f}x"
        lines.append(f"{what:<32} {measured / 60:>8.1f} m {target / 60:>6.0f} m  {verdict}")
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("timings", nargs="?", type=Path, default=None,
                    help="a timings.csv (default: the data folder's)")  # fmt: skip
    ap.add_argument("--ci-seconds", type=float, default=None, help=".ci/run's wall seconds")
    args = ap.parse_args(argv)
    path = args.timings
    if path is None:
        from vfilc.core.config import DATA_DIR

        path = DATA_DIR / "timings.csv"
    if not path.is_file():
        print(f"targets: no timings at {path} yet (`make reproduce` writes them)")
        return 0
    print("\n".join(report(pd.read_csv(path), args.ci_seconds)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
