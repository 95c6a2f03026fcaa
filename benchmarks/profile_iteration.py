"""Where the time of one autonomous iteration goes.

``python benchmarks/profile_iteration.py [task]`` runs one 15 s iteration of ``task``
(default wiping) at its fastest command with the newest trained VFILC model under
``data/models`` (without one, with :class:`vfilc.runs.scaling.SwingModel`, which costs the same)
inside cProfile, and prints the share of the wall time of the physics, the controller and
servos, the task's checks, the model's steps and the loop itself.
"""

from __future__ import annotations

import cProfile
import os
import pstats
import sys
from pathlib import Path

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

from vfilc.core.config import DATA_DIR, PROFILES, check_task  # noqa: E402
from vfilc.runs.experiment import run_iteration  # noqa: E402
from vfilc.runs.scaling import SwingModel  # noqa: E402
from vfilc.sim.tasks import make_task  # noqa: E402

#: (label, file suffix, function names, own time only) of the parts reported; the others by
#: cumulative time
PARTS = (
    ("mj_step (physics)", "", ("mj_step",), False),
    ("controller + servos (compiled)", "loop.py", ("_autonomous_tick",), False),
    ("task checks (compiled kernel)", "tasks/base.py", ("check",), False),
    ("model steps", "experiment.py", ("step",), False),
    ("the loop itself", "loop.py", ("run_episode", "act", "clock"), True),
)


def main(task: str = "wiping") -> None:
    spec = check_task(task)
    models = sorted((DATA_DIR / "models" / f"{spec.name}_vfilc").glob("*/model.pt"))
    if models:
        from vfilc.learning.training import load_task_model

        path = max(models, key=lambda p: p.stat().st_mtime)
        predictor, _ = load_task_model(Path(path))
        what = f"model {path}"
    else:
        predictor = SwingModel(spec.name, PROFILES["full"].num_layers)
        what = "no trained model yet: a random LSTM of the profile's size"
    f = max(spec.trial_freqs)
    env = make_task(spec.name, spec.conditions[0], mode="autonomous", seed=0)
    run_iteration(env, predictor, "vfilc", f, f, seed=1, duration_s=1.0)  # warm up
    prof = cProfile.Profile()
    prof.enable()
    it = run_iteration(env, predictor, "vfilc", f, f, seed=1)
    prof.disable()
    stats = pstats.Stats(prof).stats  # type: ignore[attr-defined]
    total = sum(tt for (_, _, _), (_, _, tt, _, _) in stats.items())
    print(f"{task} at {f} Hz: {it.failure or f'f_res {it.f_res:.3f} Hz'}; {what}")
    print(f"profiled wall time {total:.2f} s for {it.trajectory[-1, 0]:.1f} s simulated")
    for label, suffix, names, own in PARTS:
        val = sum(
            (tt if own else ct)
            for (file, _, func), (_, _, tt, ct, _) in stats.items()
            if (names[0] in func if not suffix else func in names and file.endswith(suffix))
        )
        print(f"  {label:<32} {val:6.2f} s  {100 * val / total:5.1f} %")


if __name__ == "__main__":
    main(*sys.argv[1:2])
