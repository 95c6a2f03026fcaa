"""The paper's protocol as trials: which trials a profile runs, and running them once.

:func:`protocol_specs` lists every trial of a task's protocol (methods, conditions,
commands, gain sets, trials), :func:`ablation_specs` the same VFILC trials on three plants,
and :func:`run_trials` runs a list of trials on a worker pool or a Dask cluster, storing
each finished trial at once under a key of its configuration, its model files and the
code that decides an attempt (:func:`vfilc.core.cache.stage_code_key`), so an interrupted
sweep loses nothing and a changed one is never reused.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from vfilc.core.config import (
    DATA_DIR,
    METHODS,
    ConfigError,
    Profile,
    check_plant,
    check_profile,
    check_seed,
    check_task,
)
from vfilc.runs.experiment import TrialSpec, _run_fields, atomic_parquet, run_trial

__all__ = [
    "protocol_specs",
    "run_protocol",
    "run_protocol_training",
    "check_model_paths",
    "ABLATION_PLANTS",
    "ablation_specs",
    "run_ablation",
    "first_iteration",
    "protocol_first_iterations",
    "run_trials",
    "trials_store",
    "file_digest",
]


def protocol_specs(
    task: str,
    profile: str | Profile,
    model_paths: dict[str, str],
    *,
    seed: int = 0,
    trajectory_dir: str | None = None,
) -> list[TrialSpec]:
    """Every trial of the paper's protocol for ``task`` (counts from the profile).

    VFILC: each command frequency x condition x gain set x trial, ``n_iterations``
    each; non-VFIL: each command x condition x trial, one iteration.  Trial
    seeds differ by trial only, so the same trial number meets the same
    initial-state noise under every gain set and method.
    """
    spec = check_task(task)
    prof = check_profile(profile)
    seed = check_seed(seed)
    check_model_paths(spec.name, model_paths)
    out = []
    f_video, cond_video = max(spec.trial_freqs), spec.conditions[0]
    for f_cmd in spec.trial_freqs:
        for condition in spec.conditions:
            for trial in range(prof.n_trials):
                # the attempts shown in the chapter's videos
                record = (f_cmd, condition, trial) == (f_video, cond_video, 0)
                tseed = trial_seed(seed, f_cmd, spec.conditions.index(condition), trial)
                common = dict(task=spec.name, condition=condition, f_cmd=f_cmd, trial=trial,
                              max_retries=prof.max_retries, seed=tseed,
                              trajectory_dir=trajectory_dir)  # fmt: skip
                for gain_set in spec.gain_sets:
                    out.append(TrialSpec(**common, method="vfilc", gain_set=gain_set,
                                         n_iterations=prof.n_iterations,
                                         model_path=model_paths["vfilc"],
                                         record_states=record and gain_set == "basic"))  # fmt: skip
                out.append(TrialSpec.non_vfil(**common, model_path=model_paths["non_vfil"],
                                              record_states=record))  # fmt: skip
    return out


def check_model_paths(task: str, model_paths: Mapping[str, str]) -> None:
    """Refuse ``model_paths`` unless it names a model file for every method of the protocol."""
    for method in METHODS:
        if method not in model_paths:
            raise ConfigError(f"model_paths lacks the {method!r} model of {task}")


def run_protocol(
    task: str,
    profile: str | Profile,
    model_paths: dict[str, str],
    *,
    workers: int = 1,
    address: str | None = None,
    seed: int = 0,
    out_dir: Path | None = None,
    progress: bool = True,
) -> Any:
    """Run (or resume) the whole protocol of ``task``; returns the tidy results table.

    Trials go through :func:`vfilc.core.parallel.run_sweep` on local worker
    processes or a Dask cluster (``address``); each finished trial is stored at
    once, keyed by its spec, the model files and the code, so an interrupted
    run resumes without losing a trial.  The table is written to
    ``data/results/<task>.parquet`` and ``.csv``.
    """
    return _run_protocol(task, profile, model_paths, another_training=False,
                         workers=workers, address=address, seed=seed, out_dir=out_dir,
                         progress=progress)  # fmt: skip


def run_protocol_training(
    task: str,
    profile: str | Profile,
    model_paths: dict[str, str],
    *,
    workers: int = 1,
    address: str | None = None,
    seed: int = 0,
    out_dir: Path | None = None,
    progress: bool = True,
) -> Any:
    """:func:`run_protocol` with another training of the VFILC model (``model_paths["vfilc"]``,
    one of :func:`vfilc.learning.training.train_seeds`' models): the same trial seeds and the
    same store, so that the trials it shares with the chapter's run (the baseline's, and every
    one for the chapter's own model) are reused, not run again.  Its table, with a
    ``training_seed`` column, goes to ``<results>/trainings/<task>_training<S>.parquet``
    (and ``.csv``) and leaves the chapter's own table alone."""
    return _run_protocol(task, profile, model_paths, another_training=True,
                         workers=workers, address=address, seed=seed, out_dir=out_dir,
                         progress=progress)  # fmt: skip


def _run_protocol(
    task: str,
    profile: str | Profile,
    model_paths: dict[str, str],
    *,
    another_training: bool,
    workers: int,
    address: str | None,
    seed: int,
    out_dir: Path | None,
    progress: bool,
) -> Any:
    spec = check_task(task)
    prof = check_profile(profile)
    check_model_paths(spec.name, model_paths)
    root = out_dir if out_dir is not None else DATA_DIR / "results"
    out, columns, traj = root / spec.name, None, None
    if another_training:
        from vfilc.learning.training import training_seed

        tseed = training_seed(model_paths["vfilc"])
        name = f"{spec.name}_training{tseed}"
        out, columns = root / "trainings" / name, {"training_seed": tseed}
        # its trials have the protocol's names: in the protocol's folder their trajectories
        # and states would overwrite those the chapters' figures and videos read
        traj = root / "trajectories" / "trainings" / name
    specs, config = _protocol_stage(spec.name, prof, model_paths, seed, root, traj_dir=traj)
    return run_stage(specs, root / "trials", spec.name, config,
                     parquet=out.with_suffix(".parquet"), csv=out.with_suffix(".csv"),
                     columns=columns, workers=workers, address=address,
                     progress=progress)  # fmt: skip


def _protocol_stage(
    task: str,
    prof: Profile,
    model_paths: dict[str, str],
    seed: int,
    root: Path,
    *,
    traj_dir: Path | None = None,
) -> tuple[list[TrialSpec], dict[str, Any]]:
    """The specs and the store configuration of :func:`run_protocol` (stored under
    ``root / "trials" / task``), for it and for the stages that read its trials; the
    trajectories go to ``traj_dir`` (default ``root / "trajectories" / task``)."""
    traj_dir = traj_dir if traj_dir is not None else root / "trajectories" / task
    specs = protocol_specs(task, prof, model_paths, seed=seed, trajectory_dir=str(traj_dir))
    return specs, {"task": task, "profile": prof, "seed": seed}


def first_iteration(table: Any) -> Any:
    """The table a one-iteration VFILC trial gives, from the table of the same trial run for
    more iterations: its first iteration's attempts, with ``n_iterations`` 1 and ``complete``
    recomputed.  An attempt depends on nothing after it, so the two are the same run
    (``tests/test_experiment.py`` checks them bit for bit)."""
    out = table[table["iteration"] == 1].reset_index(drop=True)
    out["n_iterations"] = 1
    out["complete"] = int(out["success"].sum()) == 1
    return out


def protocol_first_iterations(
    specs: Sequence[TrialSpec],
    task: str,
    profile: str | Profile,
    model_paths: dict[str, str],
    *,
    seed: int = 0,
    out_dir: Path | None = None,
) -> dict[int, Any]:
    """The one-iteration VFILC trials among ``specs`` that the protocol of ``task`` has already
    run and stored, as :func:`first_iteration` tables keyed by their index in ``specs``.

    A spec is matched only by a protocol trial that is the same run: every field but
    :data:`vfilc.runs.experiment._OUTCOME_FREE` equal (model file, seed, command, condition,
    gains, plant, retries), read from the protocol's own store, whose key holds the model
    files' contents and the code.  Trials the protocol has not stored are left out (the caller
    runs them).  Only a lookup: the store is opened read-only, so nothing is created on disk."""
    from vfilc.core.parallel import trial_name

    spec = check_task(task)
    prof = check_profile(profile)
    root = out_dir if out_dir is not None else DATA_DIR / "results"
    pspecs, config = _protocol_stage(spec.name, prof, model_paths, seed, root)
    store = trials_store(pspecs, root / "trials", spec.name, config, readonly=True)
    index = {_run_fields(p): p for p in pspecs if p.method == "vfilc"}
    found: dict[int, Any] = {}
    for i, s in enumerate(specs):
        match = index.get(_run_fields(s)) if s.n_iterations == 1 else None
        if match is not None and store.has(trial_name(match)):
            found[i] = first_iteration(store.load(trial_name(match)))
    return found


#: The plants of the ablation, from none of the speed-resisting effects to all of them.
ABLATION_PLANTS: tuple[str, ...] = ("ideal", "servo", "full")


def trial_seed(seed: int, f_cmd: float, condition_index: int, trial: int) -> int:
    return int(
        np.random.SeedSequence(
            [seed, int(round(f_cmd * 1000)), condition_index, trial]
        ).generate_state(1)[0]
    )


def ablation_specs(
    task: str,
    profile: str | Profile,
    model_path: str,
    *,
    plants: Sequence[str] = ABLATION_PLANTS,
    seed: int = 0,
) -> list[TrialSpec]:
    """Plain VFIL (VFILC's first iteration) with the trained VFILC model at every trial
    command and condition of ``task``, ``n_trials`` each, on every plant of ``plants``
    (``config.PLANTS``): the same model and the same trial seeds as the protocol, so the
    plants differ in nothing else."""
    spec = check_task(task)
    prof = check_profile(profile)
    plants = [check_plant(p).name for p in plants]
    out = []
    for plant in plants:
        for f_cmd in spec.trial_freqs:
            for ci, condition in enumerate(spec.conditions):
                for trial in range(prof.n_trials):
                    out.append(TrialSpec(task=spec.name, method="vfilc", condition=condition,
                                         f_cmd=f_cmd, gain_set="basic", trial=trial,
                                         n_iterations=1, max_retries=prof.max_retries,
                                         model_path=model_path,
                                         seed=trial_seed(seed, f_cmd, ci, trial),
                                         plant=plant))  # fmt: skip
    return out


def run_ablation(
    task: str,
    profile: str | Profile,
    model_path: str,
    *,
    plants: Sequence[str] = ABLATION_PLANTS,
    protocol_models: dict[str, str] | None = None,
    workers: int = 1,
    address: str | None = None,
    seed: int = 0,
    out_dir: Path | None = None,
    progress: bool = True,
    fn: Callable[[Any], Any] = run_trial,
) -> Any:
    """Run (or resume) :func:`ablation_specs`; returns the attempts' table (with ``plant``),
    also written to ``data/results/ablation_<task>.csv``.

    With ``protocol_models`` (the protocol's ``model_paths``), the full-plant trials the
    protocol has already run are read from its store (:func:`protocol_first_iterations`)
    instead of being run again; they count as reused."""

    spec = check_task(task)
    prof = check_profile(profile)
    root = out_dir if out_dir is not None else DATA_DIR / "results"
    specs = ablation_specs(spec.name, prof, model_path, plants=plants, seed=seed)
    given = {}
    if protocol_models is not None:
        given = protocol_first_iterations(specs, spec.name, prof, protocol_models, seed=seed,
                                          out_dir=root)  # fmt: skip
    config = {"task": spec.name, "profile": prof, "seed": seed, "what": "ablation"}
    return run_stage(specs, root / "trials", f"ablation_{spec.name}", config,
                     csv=root / f"ablation_{spec.name}.csv", workers=workers, address=address,
                     progress=progress, fn=fn, given=given)  # fmt: skip


def run_trials(
    specs: Sequence[Any],
    folder: Path,
    name: str,
    config: dict[str, Any],
    *,
    fn: Callable[[Any], Any] = run_trial,
    code: str = "trials",
    workers: int = 1,
    address: str | None = None,
    progress: bool = True,
) -> Any:
    """Run (or resume) ``specs`` with ``fn`` (:func:`run_trial`) on ``workers`` local processes
    or a Dask cluster; each finished trial is stored at once in ``folder/name/<key>/``, keyed
    by ``config``, the model files the specs use (their ``model_path``) and the code and
    assets that decide an attempt (:func:`vfilc.core.cache.stage_code_key` of stage ``code``),
    so an interrupted sweep loses no finished trial and a changed one is never reused.
    Returns the trials' tables in spec order (with ``.ran`` and ``.reused`` counts)."""
    from vfilc.core.parallel import make_executor, run_sweep

    store = trials_store(specs, folder, name, config, code=code)
    with make_executor(workers, address) as ex:
        return run_sweep(fn, list(specs), executor=ex, store=store, progress=progress)


def trials_store(
    specs: Sequence[Any],
    folder: Path,
    name: str,
    config: dict[str, Any],
    *,
    code: str = "trials",
    readonly: bool = False,
) -> Any:
    """The store :func:`run_trials` keeps ``specs``' results in: ``folder/name/<key>/``, the key
    hashing ``config``, the contents of the model files the specs use and the code of stage
    ``code``; ``readonly`` to only look in it (:class:`vfilc.core.cache.Store`)."""
    from vfilc.core.cache import Store, stage_code_key

    paths = sorted({s.model_path for s in specs})
    models = {p: file_digest(Path(p)) for p in paths}
    return Store.for_config(
        folder,
        name,
        {**config, "models": sorted(models.values())},
        # everything that decides an attempt: the plant, the controller, the model's step (its
        # arithmetic, not only its weights), the ILC, the frequency measure, the scenes, assets
        code=stage_code_key(code),
        regenerate=f"make reproduce (or delete {folder / name})",
        readonly=readonly,
    )


def run_stage(
    specs: Sequence[Any],
    folder: Path,
    name: str,
    config: dict[str, Any],
    *,
    csv: Path | None = None,
    parquet: Path | None = None,
    fn: Callable[[Any], Any] = run_trial,
    code: str = "trials",
    workers: int = 1,
    address: str | None = None,
    progress: bool = True,
    given: Mapping[int, Any] | None = None,
    columns: Mapping[str, Any] | None = None,
) -> Any:
    """One stage of trials, the one way every stage runs them: :func:`run_trials` (stored
    per trial, resumable), the tables concatenated in spec order with ``trials_run`` and
    ``trials_reused`` in ``attrs`` (cache hits say so), ``columns`` (name: value) appended to
    every row, written atomically to ``csv`` and ``parquet`` where given.  ``given`` maps spec
    indices to tables another stage has already produced for the same run
    (:func:`protocol_first_iterations`): those are not run and count as reused."""
    import pandas as pd

    from vfilc.core.cache import atomic_write
    from vfilc.core.parallel import SweepResults

    given = dict(given or {})
    if not set(given) <= set(range(len(specs))):
        raise ConfigError(f"given: indices {sorted(set(given) - set(range(len(specs))))} "
                          f"are not specs of this stage")  # fmt: skip
    todo = [s for i, s in enumerate(specs) if i not in given]
    ran = SweepResults([], 0)
    if todo:
        ran = run_trials(todo, folder, name, config, fn=fn, code=code, workers=workers,
                         address=address, progress=progress)  # fmt: skip
    it = iter(ran)
    tables = [given[i] if i in given else next(it) for i in range(len(specs))]
    table = pd.concat(tables, ignore_index=True)
    if columns:
        table = table.assign(**columns)
    table.attrs.update(trials_run=ran.ran, trials_reused=ran.reused + len(given))
    if parquet is not None:
        atomic_parquet(table, parquet)
    if csv is not None:
        atomic_write(csv, lambda fh: fh.write(table.to_csv(index=False).encode()))
    return table


def file_digest(path: Path) -> str:
    import hashlib

    if not path.is_file():
        raise ConfigError(f"model file {path} does not exist; train it with `make reproduce`")
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16]
