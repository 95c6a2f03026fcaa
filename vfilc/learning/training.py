"""From demonstrations to trained models: the VFIL and non-VFIL datasets and their training.

For every task the paper trains two models on the same demonstrations:

* **VFIL** -- each demonstration of motion frequency ``f`` is normalised to the
  task's base frequency ``f0`` (:func:`vfilc.learning.vfil.vfil_resample`: linear
  interpolation to ``500 f / f0`` Hz, every 20th sample at 20 offsets,
  velocities scaled by ``f0 / f``);
* **non-VFIL** -- the same demonstrations simply taken down to 25 Hz at 20
  offsets (:func:`vfilc.learning.vfil.non_vfil_resample`).

Both carry the demonstration's metronome frequency as the label.  A model's
inputs are the label and the follower's response; its outputs are the leader's
and the follower's response of the next model step (:mod:`vfilc.learning.model`).

Training results are kept in a content-keyed folder
``data/models/<task>_<method>/<key>/`` (:class:`vfilc.core.cache.Store`): the key
hashes the demonstrations, the schedule and the code, so a changed parameter
retrains and an unchanged one reuses; the checkpoint inside lets an
interrupted training resume where it stopped.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import math
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from vfilc.core import determinism
from vfilc.core.cache import Store, describe_reuse, stage_code_key
from vfilc.core.config import (
    BUDGET_FRACTIONS,
    DATA_DIR,
    MODEL_HZ,
    WARMUP_STEPS,
    ConfigError,
    Profile,
    check_method,
    check_profile,
    check_seed,
    check_task,
    resolve_device,
)
from vfilc.learning import vfil as vfil_mod
from vfilc.learning.model import INPUT_NAMES, OUTPUT_NAMES, save_model
from vfilc.learning.step import load_task_model
from vfilc.learning.train import TrainingSchedule, TrainResult, train

__all__ = [
    "VELOCITY_COLUMNS",
    "demo_matrix",
    "sequences_from_demo",
    "build_dataset",
    "TrainingSchedule",
    "schedule_for",
    "fit",
    "load_demos",
    "SNAPSHOTS",
    "snapshot_epochs",
    "model_snapshots",
    "teacher_forced_loss",
    "training_seed",
    "train_task_model",
    "is_trained",
    "load_task_model",
    "train_job",
    "TrainedModels",
    "epoch_seconds",
    "estimate_training",
    "train_all",
    "train_seeds",
]

#: Positions of the angular velocities within :data:`vfilc.learning.model.OUTPUT_NAMES`.
VELOCITY_COLUMNS: tuple[int, ...] = tuple(
    i for i, n in enumerate(OUTPUT_NAMES) if n.endswith("_dq")
)
_FOLLOWER_COLUMNS: tuple[int, ...] = tuple(OUTPUT_NAMES.index(n) for n in INPUT_NAMES[1:])


def demo_matrix(demo: pd.DataFrame) -> np.ndarray:
    """The 42 response columns of a demonstration, in :data:`OUTPUT_NAMES` order."""
    missing = [c for c in OUTPUT_NAMES if c not in demo.columns]
    if missing:
        raise ConfigError(
            f"demonstration lacks columns {missing[:4]}{'...' if len(missing) > 4 else ''}"
        )
    return demo[list(OUTPUT_NAMES)].to_numpy(dtype=float)


def sequences_from_demo(
    demo: pd.DataFrame,
    frequency: float,
    method: str,
    f0: float,
    *,
    max_s: float | None = None,
    warmup: int = WARMUP_STEPS,
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Cut one demonstration into model input and output sequences (one per offset).

    ``frequency`` is the demonstration's motion frequency (its label);
    ``max_s`` drops the part after that many seconds (the paper keeps the
    first 100 s of each shaking demonstration).  Each sequence starts with
    ``warmup`` copies of its first sample (the arm at rest): an autonomous run
    feeds the model the same rest before it starts (:class:`ModelLeader`), so
    that the recurrent state is already settled when the task begins.
    """
    method = check_method(method)
    x = demo_matrix(demo)
    if max_s is not None:
        x = x[: int(round(max_s * 500))]
    if method == "vfilc":
        eps = vfil_mod.vfil_resample(x, frequency, f0, velocity_cols=VELOCITY_COLUMNS)
    else:
        eps = vfil_mod.non_vfil_resample(x, frequency)
    ins, outs = [], []
    for e in eps:
        data = np.vstack([np.repeat(e.data[:1], warmup, axis=0), e.data]) if warmup else e.data
        label = np.full((len(data), 1), e.label)
        ins.append(np.hstack([label, data[:, _FOLLOWER_COLUMNS]]))
        outs.append(data)
    return ins, outs


def build_dataset(
    demos: Sequence[tuple[pd.DataFrame, float]], task: str, method: str
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """All training sequences of a task for one method, from ``(demo, frequency)`` pairs."""
    spec = check_task(task)
    max_s = spec.extra.get("max_demo_s")
    ins: list[np.ndarray] = []
    outs: list[np.ndarray] = []
    for demo, f in demos:
        i, o = sequences_from_demo(demo, f, method, spec.f0, max_s=max_s)
        ins += i
        outs += o
    if not ins:
        raise ConfigError(f"no demonstrations to build the {task} {method} dataset from")
    return ins, outs


def schedule_for(
    profile: str | Profile, label_noise: float | None = None, seed: int | None = None
) -> TrainingSchedule:
    """The training schedule of a profile (see the deviations page for why ``full`` is short).

    A profile with ``device="auto"`` (``paper``) trains on CUDA when torch sees a GPU.
    ``label_noise`` replaces the schedule's label noise (the non-VFIL candidates of
    :mod:`vfilc.runs.baseline`), ``seed`` its training seed (the budget study's second
    trainings, ``config.BUDGET_TRAININGS``); None keeps the profile's.
    """
    prof = check_profile(profile)
    whole = prof.window_s is None
    extra: dict = {} if label_noise is None else {"label_noise": label_noise}
    if seed is not None:
        extra["seed"] = check_seed(seed, "training seed")
    return TrainingSchedule(
        **extra,
        epochs=prof.epochs,
        window=None if whole else int(round(prof.window_s * MODEL_HZ)),  # type: ignore[operator]
        windows_per_sequence=None if whole else 2,
        num_layers=prof.num_layers,
        lr=prof.lr,
        batch_size=prof.batch_size,
        device=resolve_device(prof.device, f"the {prof.name} profile's device"),
        plateau_stop=prof.plateau_stop,
        lr_schedule=prof.lr_schedule,
    )


def fit(
    ins: Sequence[np.ndarray],
    outs: Sequence[np.ndarray],
    schedule: TrainingSchedule,
    *,
    checkpoint_path: Path | None = None,
    progress: bool = True,
    on_epoch=None,
) -> TrainResult:
    """Train one model on ``(ins, outs)`` with ``schedule`` (:func:`vfilc.learning.train.train`)
    as the stages do: windows longer than the shortest sequence are shortened to it; on the
    CPU torch runs on one thread, so the weights are bit-for-bit the same wherever it runs."""
    determinism.check()
    if not isinstance(schedule, TrainingSchedule):
        raise ConfigError(f"schedule must be a TrainingSchedule, got {type(schedule).__name__}")
    if schedule.window is not None:
        # at least 1: a sequence too short for any window is train's to refuse, by name
        window = max(1, min(schedule.window, min(len(a) for a in ins) - 1))
        schedule = dataclasses.replace(schedule, window=window)
    threads = torch.get_num_threads()
    if schedule.device == "cpu":
        torch.set_num_threads(1)
    try:
        return train(ins, outs, schedule, checkpoint_path=checkpoint_path, progress=progress,
                     on_epoch=on_epoch)  # fmt: skip
    finally:
        torch.set_num_threads(threads)


#: Folder of a model's store that holds its snapshots, ``e<epoch>.pt``.
SNAPSHOTS = "snapshots"


def snapshot_epochs(schedule: TrainingSchedule) -> tuple[int, ...]:
    """The epochs after which a training keeps its model for the budget study:
    ``ceil(fraction * epochs)`` for every fraction of ``config.BUDGET_FRACTIONS``."""
    if not isinstance(schedule, TrainingSchedule):
        raise ConfigError(f"schedule must be a TrainingSchedule, got {type(schedule).__name__}")
    return tuple(sorted({max(1, math.ceil(f * schedule.epochs)) for f in BUDGET_FRACTIONS}))


def model_snapshots(weights: str | Path) -> dict[int, Path]:
    """``epoch -> model file`` of the snapshots a training kept beside its ``model.pt``
    (:func:`snapshot_epochs`), the model itself under its own epochs: the budgets of the
    learning chapter's study.  A model without its snapshots (written by another tool)
    raises :class:`FileNotFoundError` naming the folder."""
    from vfilc.learning.model import load_model

    weights = Path(weights)
    epochs_run = int(load_model(weights)[3]["epochs_run"])
    folder = weights.parent / SNAPSHOTS
    if not folder.is_dir():
        raise FileNotFoundError(
            f"{folder} is missing: {weights} was not trained by train_task_model; delete its "
            f"folder and rerun the learning stage to keep the snapshots"
        )
    found = {int(p.stem[1:]): p for p in folder.glob("e*.pt") if p.stem[1:].isdigit()}
    return dict(sorted({**{e: p for e, p in found.items() if e <= epochs_run},
                        epochs_run: weights}.items()))  # fmt: skip


def training_seed(weights: str | Path) -> int:
    """The training seed a model file of :func:`train_task_model` records (``schedule_seed``);
    a file that records none is refused by name."""
    from vfilc.learning.model import load_model

    meta = load_model(weights)[3]
    if "schedule_seed" not in meta:
        raise ConfigError(f"{weights} records no training seed (schedule_seed): it was not "
                          "trained by train_task_model")  # fmt: skip
    return int(meta["schedule_seed"])


@torch.no_grad()
def teacher_forced_loss(weights: str | Path, ins: Sequence[np.ndarray],
                        outs: Sequence[np.ndarray]) -> float:  # fmt: skip
    """The training's loss measure without its noise, on any sequences: the MSE of the
    standardised outputs predicted one step ahead (inputs[t] -> outputs[t+1]), every sequence
    whole from a zero state (training cuts windows), with the model's own normalisers.  On
    demonstrations the model never saw, its held-out loss."""
    from vfilc.learning.model import load_model

    if len(ins) == 0 or len(ins) != len(outs):
        raise ConfigError(f"ins and outs must hold the same number (>= 1) of sequences, "
                          f"got {len(ins)} and {len(outs)}")  # fmt: skip
    net, in_norm, out_norm, _ = load_model(weights)
    total, count = 0.0, 0
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # as training runs: the same sums on every machine
    try:
        by_length: dict[int, list[int]] = {}
        for k, a in enumerate(ins):
            by_length.setdefault(len(a), []).append(k)
        for _, ks in sorted(by_length.items()):  # sequences of one length run as one batch
            x = torch.from_numpy(np.stack([in_norm.transform(ins[k][:-1]) for k in ks])).float()
            y = np.stack([out_norm.transform(outs[k][1:]) for k in ks])
            pred, _ = net(x)
            err = (pred.double().numpy() - y) ** 2
            total += float(err.sum())
            count += err.size
    finally:
        torch.set_num_threads(threads)
    return total / count


def load_demos(task: str, demos_dir: Path | None = None) -> list[tuple[pd.DataFrame, float, str]]:
    """The successful demonstrations of a task: ``(table, commanded frequency, demo id)``."""
    check_task(task)
    root = (demos_dir or DATA_DIR / "demos") / task
    index_path = root / "index.parquet"
    if not index_path.exists():
        raise FileNotFoundError(
            f"{index_path} is missing; generate the demonstrations with "
            f"`python -m vfilc.runs.demos --task {task}` (or `make reproduce`)"
        )
    index = pd.read_parquet(index_path)
    out = []
    for row in index.itertuples():
        if not bool(row.success):
            continue
        path = root / f"{row.demo_id}.parquet"
        try:
            table = pd.read_parquet(path)
        except Exception as exc:  # pyarrow raises several kinds
            raise FileNotFoundError(
                f"{path} is missing or corrupt ({exc}); regenerate with "
                f"`python -m vfilc.runs.demos --task {task}`"
            ) from exc
        out.append((table, float(row.frequency_hz), str(row.demo_id)))
    return out


def _demos_fingerprint(demos: Sequence[tuple[pd.DataFrame, float, str]]) -> str:
    h = hashlib.sha256()
    for table, f, demo_id in demos:
        h.update(f"{demo_id}:{f!r}:".encode())
        h.update(np.ascontiguousarray(demo_matrix(table)).tobytes())
    return h.hexdigest()[:16]


def _store(
    task: str, method: str, schedule: TrainingSchedule, fingerprint: str, readonly: bool = False
) -> Store:
    config = {"task": task, "method": method, "schedule": asdict(schedule), "demos": fingerprint}
    return Store.for_config(
        DATA_DIR / "models",
        f"{task}_{method}",
        config,
        code=stage_code_key("models"),
        regenerate=f"make reproduce (or delete data/models/{task}_{method})",
        readonly=readonly,
    )


def _model_store(
    task: str,
    method: str,
    profile: str | Profile,
    demos_dir: Path | None,
    label_noise: float | None = None,
    readonly: bool = False,
    seed: int | None = None,
):
    spec = check_task(task)
    method = check_method(method)
    schedule = schedule_for(profile, label_noise, seed)
    demos = load_demos(spec.name, demos_dir)
    return (
        spec,
        method,
        schedule,
        demos,
        _store(spec.name, method, schedule, _demos_fingerprint(demos), readonly),
    )


def _train_or_reuse(
    task: str,
    method: str,
    profile: str | Profile,
    demos_dir: Path | None = None,
    progress: bool = True,
    label_noise: float | None = None,
    seed: int | None = None,
) -> tuple[Path, bool]:
    """``(weights, reused)``: the model of ``task`` for ``method``, trained unless cached."""
    spec, method, schedule, demos, store = _model_store(
        task, method, profile, demos_dir, label_noise, seed=seed
    )
    weights = store.path / "model.pt"
    if weights.exists():
        return weights, True
    ins, outs = build_dataset([(d, f) for d, f, _ in demos], spec.name, method)
    window = schedule.window
    meta = {
        "task": spec.name,
        "method": method,
        "f0": spec.f0,
        "window": None if window is None else min(window, min(len(a) for a in ins) - 1),
        "n_sequences": len(ins),
        **{f"schedule_{k}": v for k, v in asdict(schedule).items()},
    }
    keep = set(snapshot_epochs(schedule))

    def snapshot(epoch: int, net, in_norm, out_norm) -> None:
        if epoch in keep:
            kept = copy.deepcopy(net).to("cpu").eval()  # net itself trains on, untouched
            save_model(store.path / SNAPSHOTS / f"e{epoch}.pt", kept, in_norm, out_norm,
                       {**meta, "epochs_run": epoch})  # fmt: skip

    (store.path / SNAPSHOTS).mkdir(exist_ok=True)
    result = fit(
        ins,
        outs,
        schedule,
        checkpoint_path=store.path / "checkpoint.pt",
        progress=progress,
        on_epoch=snapshot,
    )
    store.save_table(
        "losses",
        pd.DataFrame(
            {
                "epoch": np.arange(1, len(result.losses) + 1),
                "loss": result.losses,
                "lr": [schedule.lr * k for k in result.lr_scales],
            }
        ),
    )
    meta["epochs_run"] = len(result.losses)
    save_model(weights, result.net, result.in_norm, result.out_norm, meta)
    return weights, False


def train_task_model(
    task: str,
    method: str,
    profile: str | Profile = "full",
    *,
    demos_dir: Path | None = None,
    progress: bool = True,
    label_noise: float | None = None,
    seed: int | None = None,
) -> Path:
    """Train (or reuse) the model of ``task`` for ``method``; returns its weights file.

    ``label_noise`` (Hz) overrides the schedule's: the non-VFIL candidates of
    :mod:`vfilc.runs.baseline` (use :func:`vfilc.runs.baseline.task_models` for the models the
    experiments run, the chosen baseline among them).  ``seed`` overrides its training seed
    (the budget study's other trainings); the profile's own seed gives the profile's model."""
    return _train_or_reuse(task, method, profile, demos_dir, progress, label_noise, seed)[0]


def is_trained(
    task: str,
    method: str,
    profile: str | Profile,
    *,
    demos_dir: Path | None = None,
    label_noise: float | None = None,
    seed: int | None = None,
) -> bool:
    """Whether the model of ``task`` for ``method`` and ``profile`` is in the cache (only a
    look: the store is opened read-only, so nothing is created on disk)."""
    *_, store = _model_store(task, method, profile, demos_dir, label_noise, readonly=True,
                             seed=seed)  # fmt: skip
    return (store.path / "model.pt").exists()


def training_jobs(
    profile: str | Profile, tasks: Sequence[str] = ("wiping", "mixing", "shaking")
) -> list[tuple[str, str, str, float]]:
    """Every model a profile trains: ``(task, method, profile, label noise)``, the VFILC model
    of each task and one non-VFIL model per label noise of ``profile.baseline_label_noise``."""
    prof = check_profile(profile)
    out = []
    for t in tasks:
        name = check_task(t).name
        out.append((name, "vfilc", prof.name, schedule_for(prof).label_noise))
        out += [(name, "non_vfil", prof.name, float(n)) for n in prof.baseline_label_noise]
    return out


def train_job(job: tuple) -> list:
    """``(task, method, profile, label noise)`` or ``(..., label noise, training seed)`` ->
    ``[weights path, reused]``; module level, for worker pools."""
    task, method, profile, noise, *seed = job
    path, reused = _train_or_reuse(task, method, profile, progress=False, label_noise=noise,
                                   seed=seed[0] if seed else None)  # fmt: skip
    return [str(path), reused]


class TrainedModels(dict):
    """``(task, method, label noise) -> weights path`` of :func:`train_all`; ``reused`` holds
    the keys whose model came from the cache, ``trained`` the others, ``seconds`` the wall time
    it took."""

    def __init__(self, paths: dict, reused: set, seconds: float) -> None:
        super().__init__(paths)
        self.reused = frozenset(reused)
        self.trained = frozenset(k for k in paths if k not in self.reused)
        self.seconds = float(seconds)

    def summary(self) -> str:
        """``"all 6 models reused from cache"``, ``"2 models trained in 61 s, 4 reused ..."``."""
        return describe_reuse(
            len(self.trained), len(self.reused), "models", "trained", self.seconds
        )


def _count(n: int, what: str) -> str:
    return f"{n} {what}" + ("" if n == 1 else "s")


def _duration(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 2 * 3600:
        return f"{seconds / 60:.0f} min"
    if seconds < 2 * 86400:
        return f"{seconds / 3600:.1f} h"
    return f"{seconds / 86400:.1f} days"


def epoch_seconds(
    ins: Sequence[np.ndarray], outs: Sequence[np.ndarray], schedule: TrainingSchedule
) -> float:
    """Estimated wall time of one epoch of ``schedule`` on ``(ins, outs)``, from timing one batch.

    One batch of the schedule's size is trained twice (the first pass pays for start-up, on a
    GPU for CUDA's), the second is timed, and the time is scaled by the epoch's batches.
    """
    import time

    n = len(ins)
    per_seq = 1 if schedule.window is None else (schedule.windows_per_sequence or 1)
    batches = -(-(n * per_seq) // schedule.batch_size)
    k = max(1, -(-schedule.batch_size // per_seq))  # sequences that fill one batch
    pick = np.linspace(0, n - 1, min(k, n)).round().astype(int)
    sub_in, sub_out = [ins[i] for i in pick], [outs[i] for i in pick]
    one = dataclasses.replace(schedule, epochs=1, plateau_stop=False)
    seconds = 0.0
    for _ in range(2):
        t0 = time.perf_counter()
        fit(sub_in, sub_out, one, progress=False)
        seconds = time.perf_counter() - t0
    return seconds * batches


def estimate_training(
    profile: str | Profile, todo: Sequence[tuple[str, str]], workers: int = 1
) -> str:
    """What training the models ``todo`` (``(task, method, ...)`` tuples) will cost, in one
    line (an epoch's cost does not depend on the label noise)."""
    prof = check_profile(profile)
    schedule = schedule_for(prof)
    per_task: dict[str, float] = {}
    for task, method, *_ in todo:
        if task not in per_task:
            demos = load_demos(task)
            ins, outs = build_dataset([(d, f) for d, f, _ in demos], task, method)
            per_task[task] = epoch_seconds(ins, outs, schedule)
    total = sum(per_task[t] for t, *_ in todo) * schedule.epochs / max(1, min(workers, len(todo)))
    epochs = ", ".join(f"{t} {s:.2g} s" for t, s in per_task.items())
    return (
        f"{prof.name} profile: {_count(len(todo), 'model')} of {schedule.epochs} epochs "
        f"({_count(schedule.num_layers, 'LSTM layer')}, lr {schedule.lr:g}, "
        f"batch {schedule.batch_size}) "
        f"on {schedule.device}, {min(workers, len(todo))} at a time: about {_duration(total)} "
        f"(one epoch, estimated from one timed batch: {epochs})"
    )


def train_all(
    profile: str | Profile,
    tasks: Sequence[str] = ("wiping", "mixing", "shaking"),
    *,
    workers: int = 1,
    address: str | None = None,
    progress: bool = True,
) -> TrainedModels:
    """Train (or reuse) every model of every task, side by side: the VFIL model and the
    non-VFIL candidates (:func:`training_jobs`).

    The trainings are independent, so they run as one sweep on ``workers``
    local processes (one BLAS thread each) or a Dask cluster at ``address``.
    Before any model is trained, the cost of those not in the cache is estimated and
    printed (:func:`estimate_training`).  ``progress`` shows a bar over the trainings.
    """
    import time

    from vfilc.core.parallel import make_executor, run_sweep

    prof = check_profile(profile)
    jobs = training_jobs(prof, tasks)
    t0 = time.perf_counter()
    todo = [(t, m, n) for t, m, _, n in jobs if not is_trained(t, m, prof, label_noise=n)]
    if todo:
        print(estimate_training(prof, todo, workers), flush=True)
    with make_executor(workers, address) as ex:
        done = run_sweep(train_job, jobs, executor=ex, progress=progress)
    paths = {(t, m, n): Path(p) for (t, m, _, n), (p, _) in zip(jobs, done, strict=True)}
    reused = {(t, m, n) for (t, m, _, n), (_, r) in zip(jobs, done, strict=True) if r}
    return TrainedModels(paths, reused, time.perf_counter() - t0)


def train_seeds(
    profile: str | Profile,
    seeds: Sequence[int],
    tasks: Sequence[str] = ("wiping", "mixing", "shaking"),
    *,
    workers: int = 1,
    address: str | None = None,
    progress: bool = True,
) -> TrainedModels:
    """Train (or reuse) each task's VFIL model once per training seed of ``seeds``, as one
    sweep like :func:`train_all`: ``(task, seed) -> weights``.  The profile's own seed gives
    the profile's model (the cache's, where :func:`train_all` made it); the learning
    chapter's study trains ``config.BUDGET_TRAININGS``."""
    import time

    from vfilc.core.parallel import make_executor, run_sweep

    prof = check_profile(profile)
    if isinstance(seeds, (str, bytes)) or not isinstance(seeds, Sequence) or not seeds:
        raise ConfigError(f"seeds must be a non-empty sequence of training seeds, got {seeds!r}")
    seeds = [check_seed(s, "training seed") for s in seeds]
    if len(set(seeds)) != len(seeds):
        raise ConfigError(f"seeds must differ, got {seeds}")
    noise = schedule_for(prof).label_noise
    jobs = [(check_task(t).name, "vfilc", prof.name, noise, s) for t in tasks for s in seeds]
    t0 = time.perf_counter()
    todo = [j for j in jobs if not is_trained(j[0], "vfilc", prof, seed=j[4])]
    if todo:
        print(estimate_training(prof, todo, workers), flush=True)
    with make_executor(workers, address) as ex:
        done = run_sweep(train_job, jobs, executor=ex, progress=progress)
    paths = {(t, s): Path(p) for (t, _, _, _, s), (p, _) in zip(jobs, done, strict=True)}
    reused = {(t, s) for (t, _, _, _, s), (_, r) in zip(jobs, done, strict=True) if r}
    return TrainedModels(paths, reused, time.perf_counter() - t0)
