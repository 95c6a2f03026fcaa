"""A toy sweep that stores each trial as it ends and is slow enough to be killed half-way.

``python tests/sigkill_sweep.py ROOT MARKERS WORKERS`` runs the sweep of
``test_parallel.test_sweep_killed_with_sigkill_resumes`` into the store under ROOT, leaving a
marker per trial it starts computing in MARKERS.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from vfilc.core.cache import Store
from vfilc.core.parallel import make_executor, run_sweep, trial_name
from vfilc.ilc.sweeps import toy_specs, toy_trial

SPECS = toy_specs((0.6, 1.4), ("basic", "large_kd"), 2, 4, seed=3)


def store(root: Path) -> Store:
    return Store.for_config(root / "data", "toy_sweep", {"sweep": "toy"}, ["vfilc.ilc.sweeps"])


def slow_trial(spec: dict, marker_dir: str, delay: float) -> object:
    (Path(marker_dir) / trial_name(spec)).touch()
    time.sleep(delay)
    return toy_trial(spec)


def main() -> None:
    import functools

    root, markers, workers = Path(sys.argv[1]), sys.argv[2], int(sys.argv[3])
    fn = functools.partial(slow_trial, marker_dir=markers, delay=0.4)
    with make_executor(workers=workers) as ex:
        run_sweep(fn, SPECS, executor=ex, store=store(root), progress=False)


if __name__ == "__main__":
    main()
