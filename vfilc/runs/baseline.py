"""The fair baseline: the non-VFIL model trained as well as it can be (issue 11, section 4).

VFIL's training shifts each window's frequency label by a Gaussian draw of 0.25 Hz
(:class:`vfilc.learning.training.TrainingSchedule`), wider than the 0.2 Hz between the demonstrated
labels.  That helps a VFIL model, whose resampled data already carry the tempo; a non-VFIL
model has only its label to tell the demonstrated tempos apart, and the same noise blurs it.
A comparison against such a model would flatter VFILC.

So the non-VFIL model is trained once per candidate label noise of the profile
(``Profile.baseline_label_noise``), every candidate runs single autonomous iterations at the
*demonstrated* frequencies and conditions (never at the protocol's commands, and with seeds of
its own, so that the choice is not made on the trials it is then compared on), and the baseline
is the candidate that succeeds most often there and, among those that succeed equally often,
has the smallest mean |f_res − f_cmd|.  :func:`task_models` gives the experiments the VFILC
model and that baseline; :func:`baseline_effect` says how the VFILC-against-non-VFIL
reductions change against the candidate trained like VFIL.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from vfilc.core.config import DATA_DIR, ConfigError, Profile, check_profile, check_seed, check_task
from vfilc.learning.training import schedule_for, train_task_model
from vfilc.runs.experiment import TrialSpec
from vfilc.runs.protocol import protocol_specs, run_stage

__all__ = [
    "BaselineChoice",
    "baseline_effect",
    "candidate_models",
    "choose",
    "run_same_training_baseline",
    "score",
    "select_baseline",
    "selection_specs",
    "task_models",
]


def _selection_seed(seed: int, f_cmd: float, condition_index: int, trial: int) -> int:
    # five entries where the protocol's trial seeds have four: a stream of their own
    return int(
        np.random.SeedSequence(
            [seed, 1, int(round(f_cmd * 1000)), condition_index, trial]
        ).generate_state(1)[0]
    )


def candidate_models(
    task: str, profile: str | Profile, *, progress: bool = False
) -> dict[float, str]:
    """``label noise -> weights file`` of the non-VFIL candidates (trained unless cached)."""
    prof = check_profile(profile)
    return {
        float(n): str(
            train_task_model(task, "non_vfil", prof, progress=progress, label_noise=float(n))
        )
        for n in prof.baseline_label_noise
    }


def selection_specs(
    task: str, profile: str | Profile, candidates: Mapping[float, str], *, seed: int = 0
) -> dict[float, list[TrialSpec]]:
    """The selection's trials of each candidate: one non-VFIL iteration per demonstrated
    frequency, demonstrated condition and trial (``profile.baseline_trials``), retried as in
    the protocol; every candidate meets the same seeds."""
    spec = check_task(task)
    prof = check_profile(profile)
    seed = check_seed(seed)
    if not candidates:
        raise ConfigError(f"no non-VFIL candidates for {spec.name}")
    out: dict[float, list[TrialSpec]] = {}
    for noise, path in candidates.items():
        rows = []
        for f in spec.demo_freqs:
            for condition in spec.demo_conditions:
                ci = spec.conditions.index(condition)
                for trial in range(prof.baseline_trials):
                    tseed = _selection_seed(seed, f, ci, trial)
                    rows.append(TrialSpec.non_vfil(task=spec.name, condition=condition, f_cmd=f,
                                                   trial=trial, max_retries=prof.max_retries,
                                                   model_path=path, seed=tseed))  # fmt: skip
        out[float(noise)] = rows
    return out


def score(table: pd.DataFrame) -> pd.DataFrame:
    """Per candidate (``label_noise``): attempts, successes, success rate (%), and the mean
    |f_res − f_cmd| (Hz) of the successful attempts, overall and per demonstrated frequency."""
    rows = []
    for noise, g in table.groupby("label_noise", sort=True):
        ok = g[g["success"].astype(bool)]
        err = (ok["f_res"] - ok["f_cmd"]).abs()
        row = {
            "label_noise": float(noise),
            "attempts": len(g),
            "successes": len(ok),
            "success_rate": 100.0 * len(ok) / len(g) if len(g) else math.nan,
            "mean_abs_error": float(err.mean()) if len(ok) else math.nan,
        }
        for f, e in err.groupby(ok["f_cmd"]):
            row[f"error_{f:g}Hz"] = float(e.mean())
        rows.append(row)
    return pd.DataFrame(rows)


def choose(scores: pd.DataFrame) -> float:
    """The label noise of the best candidate: most successful, then least error; among exact
    ties the smaller noise.  A candidate that never succeeded cannot be chosen."""
    ok = scores[scores["successes"] > 0]
    if ok.empty:
        raise ConfigError("no non-VFIL candidate succeeded at a demonstrated frequency")
    best = ok.sort_values(
        ["success_rate", "mean_abs_error", "label_noise"], ascending=[False, True, True]
    )
    return float(best["label_noise"].iloc[0])


@dataclass(frozen=True)
class BaselineChoice:
    """The outcome of :func:`select_baseline` for one task."""

    task: str
    label_noise: float  #: the chosen candidate's label noise (Hz)
    path: str  #: its weights file
    vfil_label_noise: float  #: the label noise VFIL's model trains with
    scores: pd.DataFrame  #: :func:`score` of every candidate
    table: pd.DataFrame  #: every attempt of the selection, with ``label_noise``
    candidates: dict[float, str]  #: every candidate's weights file


def select_baseline(
    task: str,
    profile: str | Profile,
    *,
    workers: int = 1,
    address: str | None = None,
    seed: int = 0,
    out_dir: Path | None = None,
    progress: bool = True,
) -> BaselineChoice:
    """Train (or reuse) the candidates, run (or resume) their selection trials, choose.

    The trials are stored like the protocol's (:func:`vfilc.runs.protocol.run_stage`), one
    store per candidate keyed by its model; the scores are written to
    ``data/results/baseline_<task>.csv``."""
    spec = check_task(task)
    prof = check_profile(profile)
    root = out_dir if out_dir is not None else DATA_DIR / "results"
    candidates = candidate_models(spec.name, prof)
    specs = selection_specs(spec.name, prof, candidates, seed=seed)
    tables = []
    for noise, s in specs.items():
        config = {"task": spec.name, "profile": prof, "seed": seed, "what": "baseline"}
        t = run_stage(s, root / "trials", f"baseline_{spec.name}_noise{noise:g}", config,
                      workers=workers, address=address, progress=progress)  # fmt: skip
        t.insert(0, "label_noise", noise)
        tables.append(t)
    table = pd.concat(tables, ignore_index=True)
    scores = score(table)
    chosen = choose(scores)
    from vfilc.core.cache import atomic_write

    atomic_write(
        root / f"baseline_{spec.name}.csv",
        lambda fh: fh.write(scores.to_csv(index=False).encode()),
    )
    return BaselineChoice(
        spec.name, chosen, candidates[chosen], schedule_for(prof).label_noise, scores, table,
        candidates,
    )  # fmt: skip


def task_models(
    task: str,
    profile: str | Profile,
    *,
    workers: int = 1,
    address: str | None = None,
    progress: bool = False,
) -> dict[str, str]:
    """The models the experiments of ``task`` run: ``{"vfilc": ..., "non_vfil": ...}``, the
    latter the chosen baseline (:func:`select_baseline`; reused from the cache when current)."""
    prof = check_profile(profile)
    vfilc = str(train_task_model(task, "vfilc", prof, progress=progress))
    choice = select_baseline(task, prof, workers=workers, address=address, progress=progress)
    return {"vfilc": vfilc, "non_vfil": choice.path}


def run_same_training_baseline(
    task: str,
    profile: str | Profile,
    choice: BaselineChoice,
    *,
    protocol: pd.DataFrame | None = None,
    workers: int = 1,
    address: str | None = None,
    seed: int = 0,
    out_dir: Path | None = None,
    progress: bool = True,
) -> pd.DataFrame:
    """The protocol's non-VFIL trials (same commands, conditions and seeds) with the candidate
    trained like VFIL, for :func:`baseline_effect`; stored like the protocol's trials.  Where
    that candidate is the chosen baseline, they are the ``protocol`` table's own non-VFIL rows
    (when given), not run twice."""
    spec = check_task(task)
    prof = check_profile(profile)
    if protocol is not None and choice.label_noise == choice.vfil_label_noise:
        return protocol[protocol["method"] == "non_vfil"].reset_index(drop=True)
    root = out_dir if out_dir is not None else DATA_DIR / "results"
    same = choice.candidates.get(choice.vfil_label_noise)
    if same is None:
        raise ConfigError(
            f"no non-VFIL candidate has VFIL's label noise {choice.vfil_label_noise:g}; "
            f"candidates: {sorted(choice.candidates)}"
        )
    specs = [
        s
        for s in protocol_specs(spec.name, prof, {"vfilc": same, "non_vfil": same}, seed=seed)
        if s.method == "non_vfil"
    ]
    specs = [TrialSpec(**{**s.__dict__, "record_states": False}) for s in specs]
    config = {"task": spec.name, "profile": prof, "seed": seed, "what": "baseline_same"}
    return run_stage(specs, root / "trials", f"baseline_same_{spec.name}", config,
                     workers=workers, address=address, progress=progress)  # fmt: skip


def baseline_effect(
    protocol: pd.DataFrame, same_training: pd.DataFrame, choice: BaselineChoice
) -> pd.DataFrame:
    """Per command of the protocol: VFILC's error at its last iteration (basic gains), and the
    non-VFIL error and VFILC's reduction against it for the chosen baseline (the protocol's
    non-VFIL rows) and for the candidate trained like VFIL (``same_training``)."""
    from vfilc.runs.measures import against_baseline

    rows: list[dict[str, Any]] = []
    vf = protocol[(protocol["method"] == "vfilc") & (protocol["gain_set"] == "basic")]
    fair = protocol[protocol["method"] == "non_vfil"]
    for f in sorted(vf["f_cmd"].unique()):
        v = vf[np.isclose(vf["f_cmd"], f)]
        row: dict[str, Any] = {"task": choice.task, "f_cmd": float(f)}
        for name, nv, noise in (
            ("chosen", fair, choice.label_noise),
            ("as VFIL", same_training, choice.vfil_label_noise),
        ):
            n = nv[np.isclose(nv["f_cmd"], f)]
            ok = n[n["success"].astype(bool)]
            res = against_baseline(v, n)
            row[f"non-VFIL {name}: label noise"] = noise
            row[f"non-VFIL {name}: error"] = (
                float((ok["f_res"] - ok["f_cmd"]).abs().mean()) if len(ok) else math.nan
            )
            row[f"reduction vs {name} (%)"] = res.value
        rows.append(row)
    return pd.DataFrame(rows)
