"""The chapter "Beyond the paper" on the robot: its trials, stored and resumable like the
protocol's (:func:`vfilc.runs.protocol.run_stage`).

1. **The extrapolation curve** (:func:`run_extrapolation`): non-VFIL and VFILC (basic gains)
   trials over a grid of commands (``config.EXTRAPOLATION_GRIDS``) on the trained condition;
   :func:`vfilc.ilc.extrapolation.extrapolation_summary` turns the attempts into the three
   curves (non-VFIL, VFIL = VFILC's first iteration, VFILC's last).
2. **Per-cycle ILC** (:func:`run_per_cycle`): VFILC trials whose reference, label and model
   clock follow :class:`vfilc.ilc.law.PerCycleILC` after every motion cycle
   (:class:`vfilc.runs.experiment.CycleFeedback`), beside the protocol's per-iteration trials of
   the same seeds; :func:`cycle_periods` reads the per-iteration trials' cycles offline from
   their saved trajectories, so that both are compared cycle by cycle.
3. **A filtered D term** (:func:`run_d_filter`): the wiping protocol's large-Kd trials again
   with the D term filtered (same seeds, so the unfiltered ones are the protocol's own).
4. **A measured stability map** (:func:`local_slopes`): the slope of VFIL's response at
   every command of the curve, from its neighbours on the grid.

How many trials and iterations each takes is ``config.BEYOND`` (per profile).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from vfilc.core.config import (
    BEYOND,
    D_FILTER_POLE,
    DATA_DIR,
    LEARNED_JOINTS,
    TASKS,
    ConfigError,
    Profile,
    check_d_filter,
    check_positive_int,
    check_profile,
    check_seed,
    check_task,
)
from vfilc.ilc.extrapolation import estimate_slope, extrapolation_commands
from vfilc.runs.experiment import TrialSpec, data_relative_key
from vfilc.runs.protocol import check_model_paths, run_stage, trial_seed

__all__ = [
    "extrapolation_specs",
    "run_extrapolation",
    "CycleTrial",
    "run_cycle_trial",
    "run_per_cycle",
    "cycle_periods",
    "d_filter_specs",
    "run_d_filter",
    "local_slopes",
]


def _beyond(profile: str | Profile) -> dict[str, int]:
    prof = check_profile(profile)
    return BEYOND[prof.name]


def _out(out_dir: Path | None) -> Path:
    return (out_dir if out_dir is not None else DATA_DIR / "results") / "beyond"


# --- 1. the extrapolation curve ------------------------------------------------------------


def extrapolation_specs(
    task: str, profile: str | Profile, model_paths: dict[str, str], *, seed: int = 0
) -> list[TrialSpec]:
    """Non-VFIL (one iteration) and VFILC (basic gains, ``BEYOND[...]["curve_iterations"]``)
    trials at every command of the task's grid, on its trained condition."""
    spec = check_task(task)
    prof = check_profile(profile)
    b = _beyond(prof)
    check_model_paths(spec.name, model_paths)
    cond = spec.conditions[0]
    out = []
    for f_cmd in extrapolation_commands(spec.name, prof.name):
        for trial in range(b["curve_trials"]):
            ts = trial_seed(seed + 7, f_cmd, 0, trial)  # apart from the protocol's seeds
            common = dict(task=spec.name, condition=cond, f_cmd=f_cmd, trial=trial,
                          max_retries=prof.max_retries, seed=ts)  # fmt: skip
            out.append(TrialSpec(**common, method="vfilc", gain_set="basic",
                                 n_iterations=b["curve_iterations"],
                                 model_path=model_paths["vfilc"]))  # fmt: skip
            out.append(TrialSpec.non_vfil(**common, model_path=model_paths["non_vfil"]))
    return out


def run_extrapolation(
    task: str,
    profile: str | Profile,
    model_paths: dict[str, str],
    *,
    workers: int = 1,
    address: str | None = None,
    seed: int = 0,
    out_dir: Path | None = None,
    progress: bool = True,
) -> pd.DataFrame:
    """Run (or resume) :func:`extrapolation_specs`; the attempts' table (the columns of
    :func:`vfilc.ilc.extrapolation.extrapolation_grid` and the protocol's), also written to
    ``data/results/beyond/extrapolation_<task>.csv``."""
    spec = check_task(task)
    prof = check_profile(profile)
    specs = extrapolation_specs(spec.name, prof, model_paths, seed=seed)
    root = _out(out_dir)
    config = {"task": spec.name, "profile": prof, "seed": seed, "what": "extrapolation",
              "beyond": _beyond(prof)}  # fmt: skip
    return run_stage(specs, root / "trials", f"extrapolation_{spec.name}", config,
                     csv=root / f"extrapolation_{spec.name}.csv", workers=workers,
                     address=address, progress=progress)  # fmt: skip


# --- 2. per-cycle ILC ------------------------------------------------------------------------


@dataclass(frozen=True)
class CycleTrial:
    """One VFILC trial with the per-cycle law (picklable, for worker processes)."""

    task: str
    condition: str
    f_cmd: float
    trial: int
    n_iterations: int
    max_retries: int
    model_path: str
    seed: int

    def __post_init__(self) -> None:
        check_task(self.task)
        check_positive_int(self.n_iterations, "n_iterations")
        check_seed(self.seed, "seed")

    @property
    def name(self) -> str:
        return f"{self.task}_per_cycle_{self.condition}_{self.f_cmd:g}Hz_t{self.trial}"

    def store_key(self) -> dict:
        """What names the stored trial: its fields, the model file relative to the data
        folder (as :meth:`TrialSpec.store_key` has it), so a moved data folder keeps it."""
        return data_relative_key(self, ("model_path",))


def run_cycle_trial(spec: CycleTrial) -> pd.DataFrame:
    """One per-cycle trial: ``n_iterations`` successful iterations, each retried on failure
    (at most ``max_retries`` times), the law's state running on across them.  One row per
    detected cycle (``kind = "cycle"``: its time, period, the reference it produced) and one
    per attempt (``kind = "attempt"``: the offline f_res, the failure)."""
    from vfilc.ilc.law import PerCycleILC
    from vfilc.runs.experiment import CycleFeedback, _predictor, run_iteration
    from vfilc.sim.tasks import make_task

    task = TASKS[spec.task]
    env = make_task(spec.task, spec.condition, mode="autonomous", seed=spec.seed)
    predictor = _predictor(spec.model_path)
    law = PerCycleILC(spec.f_cmd)
    feedback = CycleFeedback(law, LEARNED_JOINTS.index(task.measure_joint))
    rows: list[dict] = []
    done, i = 0, 1
    while done < spec.n_iterations:
        ok = False
        for a in range(spec.max_retries + 1):
            seed = int(np.random.SeedSequence([spec.seed, i, a]).generate_state(1)[0])
            f0 = law.reference()
            it = run_iteration(env, predictor, "vfilc", f0, f0, seed=seed, feedback=feedback)
            base = {"task": spec.task, "condition": spec.condition, "f_cmd": spec.f_cmd,
                    "trial": spec.trial, "iteration": i, "attempt": a}  # fmt: skip
            for t, period, f_new in feedback.cycles:
                rows.append({**base, "kind": "cycle", "t": t, "period_s": period,
                             "f_cycle": 1.0 / period, "f_ref_after": f_new,
                             "f_res": math.nan, "success": True, "failure": ""})  # fmt: skip
            rows.append({**base, "kind": "attempt", "t": math.nan, "period_s": math.nan,
                         "f_cycle": math.nan, "f_ref_after": law.reference(), "f_res": it.f_res,
                         "success": not it.failure, "failure": it.failure,
                         "f_ref_start": f0})  # fmt: skip
            if not it.failure:
                ok = True
                break
        if not ok:
            break
        done += 1
        i += 1
    return pd.DataFrame(rows)


def run_per_cycle(
    task: str,
    profile: str | Profile,
    model_path: str,
    *,
    workers: int = 1,
    address: str | None = None,
    seed: int = 0,
    out_dir: Path | None = None,
    progress: bool = True,
) -> pd.DataFrame:
    """Per-cycle trials at the task's extrapolated command on every condition, with the
    seeds of the protocol's trials there (``BEYOND[...]["cycle_trials"]`` of them)."""
    spec = check_task(task)
    prof = check_profile(profile)
    b = _beyond(prof)
    f_cmd = max(spec.trial_freqs)
    specs = [
        CycleTrial(
            spec.name,
            cond,
            f_cmd,
            trial,
            b["cycle_iterations"],
            prof.max_retries,
            model_path,
            trial_seed(seed, f_cmd, ci, trial),
        )  # fmt: skip
        for ci, cond in enumerate(spec.conditions)
        for trial in range(b["cycle_trials"])
    ]
    root = _out(out_dir)
    config = {"task": spec.name, "profile": prof, "seed": seed, "beyond": b}
    return run_stage(specs, root / "trials", f"per_cycle_{spec.name}", config,
                     csv=root / f"per_cycle_{spec.name}.csv", fn=run_cycle_trial,
                     code="per_cycle", workers=workers, address=address,
                     progress=progress)  # fmt: skip


def cycle_periods(trajectory: pd.DataFrame, table: pd.DataFrame, task: str) -> pd.DataFrame:
    """The cycles of saved attempts, found offline (the peaks of
    :func:`vfilc.ilc.frequency.measure_frequency` from the start of the work on): one row per
    cycle with its trial keys, iteration, attempt, period and ``f_cycle``.

    ``trajectory``: an attempt's saved follower trajectory table (``iteration``, ``attempt``,
    ``t`` and the sensed angles); ``table``: the trial's rows of the results table.
    """
    from vfilc.ilc.frequency import measure_frequency

    spec = check_task(task)
    col = f"follower_{spec.measure_joint}_q"
    rows = []
    for (i, a), tr in trajectory.groupby(["iteration", "attempt"]):
        r = table[(table.iteration == i) & (table.attempt == a)]
        if r.empty or not bool(r.success.iloc[0]):
            continue
        fm = measure_frequency(tr[col].to_numpy())
        t = tr.t.to_numpy()
        times = np.interp(fm.peak_times * 500.0, np.arange(len(t)), t)
        for k, period in enumerate(np.diff(times)):
            rows.append({"iteration": int(i), "attempt": int(a), "cycle": k + 1,
                         "period_s": float(period), "f_cycle": 1.0 / float(period)})  # fmt: skip
    return pd.DataFrame(rows)


# --- 3. a filtered D term ---------------------------------------------------------------------


def d_filter_specs(
    profile: str | Profile, model_path: str, *, pole: float = D_FILTER_POLE, seed: int = 0
) -> list[TrialSpec]:
    """The wiping protocol's large-Kd trials (both commands, both heights, its trials) with the
    D term filtered at ``pole``: the same seeds, so the protocol's own large-Kd trials are the
    unfiltered ones."""
    spec = TASKS["wiping"]
    prof = check_profile(profile)
    pole = check_d_filter(pole)
    if pole is None:
        raise ConfigError("d_filter_specs needs a filter pole, got None")
    return [
        TrialSpec(
            task="wiping",
            method="vfilc",
            condition=cond,
            f_cmd=f_cmd,
            gain_set="large_kd",
            trial=trial,
            n_iterations=prof.n_iterations,
            max_retries=prof.max_retries,
            model_path=model_path,
            seed=trial_seed(seed, f_cmd, ci, trial),
            d_filter=pole,
        )  # fmt: skip
        for f_cmd in spec.trial_freqs
        for ci, cond in enumerate(spec.conditions)
        for trial in range(prof.n_trials)
    ]


def run_d_filter(
    profile: str | Profile,
    model_path: str,
    *,
    pole: float = D_FILTER_POLE,
    workers: int = 1,
    address: str | None = None,
    seed: int = 0,
    out_dir: Path | None = None,
    progress: bool = True,
) -> pd.DataFrame:
    """Run (or resume) :func:`d_filter_specs`; also written to ``beyond/d_filter.csv``."""
    prof = check_profile(profile)
    specs = d_filter_specs(prof, model_path, pole=pole, seed=seed)
    root = _out(out_dir)
    config = {"profile": prof, "seed": seed, "what": "d_filter", "pole": pole}
    return run_stage(specs, root / "trials", "d_filter_wiping", config,
                     csv=root / "d_filter.csv", workers=workers, address=address,
                     progress=progress)  # fmt: skip


# --- 4. the measured slope ------------------------------------------------------------------


def local_slopes(attempts: pd.DataFrame, at: dict[float, float] | None = None) -> pd.DataFrame:
    """The slope of VFIL's response (``f_res`` of the VFILC trials' first iteration against
    their reference, the command) at every command of the grid, from the command and its
    neighbours on either side (:func:`vfilc.ilc.extrapolation.estimate_slope`: least squares with
    the slope's standard error; at the grid's ends, the command and its one neighbour).

    ``at`` maps a command to the reference at which its slope is wanted instead (e.g. where
    the ILC settled); the points are then the grid command nearest it and its neighbours.
    """
    d = attempts[(attempts.method == "vfilc") & (attempts.iteration == 1) & attempts.success]
    grid = np.sort(d.f_cmd.unique())
    rows = []
    for f_cmd in grid:
        x0 = at.get(float(f_cmd), float(f_cmd)) if at else float(f_cmd)
        j = int(np.argmin(np.abs(grid - x0)))  # the grid point nearest x0, and its neighbours
        near = grid[max(0, j - 1) : j + 2]
        if len(near) < 2:
            continue
        pts = d[d.f_cmd.isin(near)]
        if pts.f_cmd.nunique() < 2 or len(pts) < 3:  # a slope and its error need 3 points
            continue
        est = estimate_slope(pts.f_cmd.to_numpy(), pts.f_res.to_numpy())
        rows.append({"f_cmd": float(f_cmd), "f_ref_at": x0, "slope": est.slope,
                     "slope_se": est.stderr, "noise_hz": est.residual_std,
                     "points": len(pts), "span_lo": float(near.min()),
                     "span_hi": float(near.max())})  # fmt: skip
    return pd.DataFrame(rows)
