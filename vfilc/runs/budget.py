"""The learning chapter's training-budget study (issue 21): what more epochs buy.

Every training of the learning stage keeps its model after a few budgets
(:func:`vfilc.learning.training.snapshot_epochs`, fractions ``config.BUDGET_FRACTIONS`` of
the profile's epochs).  For each task's VFIL model this module measures, at every budget:

* the **held-out loss**: the next-step loss on demonstrations that no model trains on,
  recorded by operators of their own seeds (``demo_plan(..., held_out=True)``), beside
  the same measure on the training demonstrations;
* the **extrapolation curve** of plain VFIL: one autonomous iteration with the label set to
  the command (the first iteration of a VFILC trial, before any ILC step), at every command
  of the Beyond chapter's grid (``config.EXTRAPOLATION_GRIDS``) on every condition of the
  task, one attempt each (no retry: a failure is the point's result).  Every budget meets the
  same seeds, so the budgets differ only in their model.

Both are measured for more than one training of the model (``config.BUDGET_TRAININGS``:
the profile's own and trainings with other seeds, :func:`vfilc.learning.training.train_seeds`),
at the same attempt seeds, so that what one training shows can be checked on another.

The attempts are stored per trial (:func:`vfilc.runs.protocol.run_stage`), so a rerun resumes
and an unchanged one reuses; the tables go to ``data/results/learning/``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from vfilc.core.config import (
    DATA_DIR,
    ConfigError,
    Profile,
    check_method,
    check_profile,
    check_seed,
    check_task,
)
from vfilc.ilc.extrapolation import extrapolation_commands
from vfilc.learning.model import load_model
from vfilc.learning.training import (
    load_demos,
    model_snapshots,
    sequences_from_demo,
    teacher_forced_loss,
    training_seed,
)
from vfilc.runs.demos import held_out_dir
from vfilc.runs.experiment import TrialSpec, run_trial
from vfilc.runs.protocol import run_stage, trial_seed

__all__ = [
    "budget_specs",
    "run_budget_curves",
    "run_budget_trial",
    "budget_losses",
]

#: added to the caller's seed, apart from the protocol's and the Beyond chapter's seeds
_SEED_OFFSET = 11


def _out(out_dir: Path | None) -> Path:
    return (out_dir if out_dir is not None else DATA_DIR / "results") / "learning"


def _trainings(weights: str | Path | Sequence[str | Path]) -> list[Path]:
    """``weights`` as a list of model files: one file, or one per training."""
    many = isinstance(weights, Sequence) and not isinstance(weights, (str, bytes))
    paths = [Path(w) for w in (weights if many else [weights])]  # type: ignore[union-attr]
    if not paths:
        raise ConfigError("weights must name at least one model file")
    if len(set(paths)) != len(paths):
        raise ConfigError(f"weights name one model twice: {[str(p) for p in paths]}")
    return paths


def budget_specs(task: str, profile: str | Profile,
                 weights: str | Path | Sequence[str | Path], *,
                 seed: int = 0) -> list[TrialSpec]:  # fmt: skip
    """One plain-VFIL trial (one iteration, no retry) per training (``weights``: the VFIL
    model's file, or one per training), budget, condition and command of the task's grid."""
    spec = check_task(task)
    prof = check_profile(profile)
    check_seed(seed, "seed")
    paths = _trainings(weights)
    seeds = [training_seed(w) for w in paths]
    if len(set(seeds)) != len(seeds):
        raise ConfigError(f"weights must be trainings of different seeds, got seeds {seeds}")
    snaps = [model_snapshots(w) for w in paths]
    out = []
    for ci, cond in enumerate(spec.conditions):
        for f_cmd in extrapolation_commands(spec.name, prof.name):
            # the same for every training and budget: they differ only in their model
            ts = trial_seed(seed + _SEED_OFFSET, f_cmd, ci, 0)
            for path in (p for s in snaps for p in s.values()):
                out.append(TrialSpec(task=spec.name, method="vfilc", condition=cond,
                                     f_cmd=f_cmd, gain_set="basic", trial=0, n_iterations=1,
                                     max_retries=0, model_path=str(path), seed=ts))  # fmt: skip
    return out


def run_budget_curves(
    task: str,
    profile: str | Profile,
    weights: str | Path | Sequence[str | Path],
    *,
    workers: int = 1,
    address: str | None = None,
    seed: int = 0,
    out_dir: Path | None = None,
    progress: bool = True,
) -> pd.DataFrame:
    """Run (or resume) :func:`budget_specs`: the attempts' table with ``epochs`` and
    ``training_seed`` columns (the budget and the training of the model each attempt ran),
    also written to
    ``data/results/learning/budget_curves_<task>.csv``."""
    spec = check_task(task)
    prof = check_profile(profile)
    specs = budget_specs(spec.name, prof, weights, seed=seed)
    root = _out(out_dir)
    config = {"task": spec.name, "profile": prof, "seed": seed, "what": "budget curves"}
    return run_stage(specs, root / "trials", f"budget_{spec.name}", config,
                     csv=root / f"budget_curves_{spec.name}.csv", fn=run_budget_trial,
                     code="budget", workers=workers, address=address,
                     progress=progress)  # fmt: skip


def run_budget_trial(spec: TrialSpec) -> pd.DataFrame:
    """:func:`vfilc.runs.experiment.run_trial` with the budget and the training of its model,
    ``epochs`` (the epochs the model file says it ran) and ``training_seed``; module level,
    for worker processes."""
    table = run_trial(spec)
    meta = load_model(spec.model_path)[3]
    return table.assign(epochs=int(meta["epochs_run"]), training_seed=int(meta["schedule_seed"]))


def _first_offsets(demos, task: str, method: str) -> tuple[list, list]:
    """Each demonstration's sequence at the first of its resampling offsets (the others are
    the same motion sampled a fraction of a model step later)."""
    spec = check_task(task)
    ins, outs = [], []
    for table, f, _ in demos:
        i, o = sequences_from_demo(table, f, method, spec.f0, max_s=spec.extra.get("max_demo_s"))
        ins.append(i[0])
        outs.append(o[0])
    return ins, outs


def budget_losses(
    task: str,
    method: str,
    weights: str | Path,
    *,
    demos_dir: Path | None = None,
) -> pd.DataFrame:
    """Per training (``weights``: one model file or one per training) and budget:
    ``training_seed``, ``epochs``, the ``held_out`` and the ``training``
    next-step loss (:func:`vfilc.learning.training.teacher_forced_loss`, each demonstration
    once, at its first resampling offset) on the held-out and on the training
    demonstrations of ``task`` (``demos_dir``, default ``DATA_DIR/demos``)."""
    spec = check_task(task)
    method = check_method(method)
    held = load_demos(spec.name, held_out_dir(demos_dir))
    if not held:
        raise ConfigError(f"no successful held-out demonstration of {spec.name}")
    h_in, h_out = _first_offsets(held, spec.name, method)
    t_in, t_out = _first_offsets(load_demos(spec.name, demos_dir), spec.name, method)
    rows = []
    for w in _trainings(weights):
        s = training_seed(w)
        for e, path in model_snapshots(w).items():
            rows.append({"training_seed": s, "epochs": e,
                         "held_out": teacher_forced_loss(path, h_in, h_out),
                         "training": teacher_forced_loss(path, t_in, t_out)})  # fmt: skip
    return pd.DataFrame(rows)
