"""Training the paper's model on demonstration episodes: :func:`train` (Adam on the MSE of
standardised outputs, windows or whole episodes, checkpoints that resume bit for bit) and
the plateau rule that ends it (:class:`PlateauStop`).
"""

from __future__ import annotations

import hashlib
import math
import numbers
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from vfilc.core.config import ConfigError, check_positive_int, check_seed
from vfilc.learning.model import (
    CHECKPOINT_FORMAT,
    DEFAULT_HIDDEN,
    FILE_VERSION,
    INPUT_NAMES,
    N_INPUTS,
    N_OUTPUTS,
    OUTPUT_NAMES,
    ModelFileError,
    Normalizer,
    VFILCNet,
    atomic_torch_save,
    read_model_file,
    std_floors,
)

__all__ = [
    "LR_SCHEDULES",
    "PlateauStop",
    "TrainingSchedule",
    "TrainResult",
    "train",
]


#: How the learning rate runs over the epochs (:attr:`TrainingSchedule.lr_schedule`).
LR_SCHEDULES: tuple[str, ...] = ("constant", "cosine")


@dataclass(frozen=True)
class PlateauStop:
    """End training once the loss has levelled off, after a few epochs at a lower rate.

    After every epoch the mean loss of the last ``patience`` epochs is compared with the
    mean of the ``patience`` epochs before them; the loss has levelled off when the newer
    block is not at least ``min_improvement`` (a fraction, 0.1 for 10 %) lower, and never
    before ``min_epochs`` epochs.  Block means rather than single epochs, because an epoch's
    loss comes from random windows and noise and jitters by more than the trend near the end.

    Training then runs ``final_epochs`` more epochs at ``final_lr_factor`` times the learning
    rate and stops (with ``final_epochs=0`` it stops at once).  If the loss has not levelled
    off by ``epochs - final_epochs`` (``epochs`` being the schedule's cap), the
    lower rate starts there, so that every run ends on its low-rate epochs: at the full rate
    the last epoch's weights are one noisy draw of many, and a model's free-running behaviour
    changed from one such epoch to the next.

    The plan reads the losses alone, so a resumed run takes the same turns as an
    uninterrupted one.
    """

    patience: int
    min_improvement: float
    final_epochs: int = 0
    final_lr_factor: float = 0.1
    min_epochs: int = 0

    def __post_init__(self) -> None:
        check_positive_int(self.patience, "patience")
        for name in ("min_improvement", "final_lr_factor"):
            value = getattr(self, name)
            if (
                isinstance(value, bool)
                or not isinstance(value, numbers.Real)
                or not math.isfinite(float(value))
            ):
                raise ConfigError(f"{name} must be a finite number, got {value!r}")
        if not 0.0 <= self.min_improvement < 1.0:
            raise ConfigError(f"min_improvement must lie in [0, 1), got {self.min_improvement!r}")
        if not 0.0 < self.final_lr_factor <= 1.0:
            raise ConfigError(f"final_lr_factor must lie in (0, 1], got {self.final_lr_factor!r}")
        for name in ("final_epochs", "min_epochs"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 0:
                raise ConfigError(f"{name} must be an integer >= 0, got {value!r}")

    def levelled_off(self, losses: Sequence[float]) -> bool:
        """Whether the loss has levelled off after the epochs that gave ``losses``."""
        n, p = len(losses), self.patience
        if n < max(self.min_epochs, 2 * p):
            return False
        recent = float(np.mean(losses[n - p :]))
        before = float(np.mean(losses[n - 2 * p : n - p]))
        return recent > (1.0 - self.min_improvement) * before

    def turn(self, losses: Sequence[float], epochs: int) -> int | None:
        """The number of epochs after which the lower rate starts, if ``losses`` reach it."""
        last = epochs - self.final_epochs
        for n in range(1, min(len(losses), last) + 1):
            if n == last or self.levelled_off(losses[:n]):
                return n
        return None

    def lr_scale(self, losses: Sequence[float], epochs: int) -> float | None:
        """Learning-rate factor of the epoch after ``losses``, or None where training ends."""
        turn = self.turn(losses, epochs)
        if turn is None:
            return 1.0
        if len(losses) >= turn + self.final_epochs:
            return None
        return float(self.final_lr_factor)


@dataclass(frozen=True)
class TrainingSchedule:
    """How one model is trained (the paper: 5000 epochs of whole episodes, lr 1e-4, batch 20).

    The profile sets the epochs, the windows (or whole episodes), the layer count, the
    learning rate, the batch size, the device and whether to stop at a plateau
    (:func:`vfilc.learning.training.schedule_for`).  Two cores allow a few dozen epochs of
    windows, not thousands, and ``full`` and ``ci`` are built for that (see the deviations
    page): a learning rate ten times the paper's, because at 1e-4 the models had not left
    their first plateau after 20 epochs; batches of 5 windows, because one thread computes a
    window-step at the same cost in batches of 5 as of 20, so four times the updates come
    free; and at most ``epochs`` epochs, fewer where the loss levels off (:class:`PlateauStop`:
    ``patience``, ``min_improvement``), ending on ``final_epochs`` epochs at ``final_lr_factor``
    times the rate.  The ``paper`` profile runs the paper's stated schedule (epochs, rate,
    batch, layers, units) to its end, with the project's own label and input noise.

    It is the one description of how a model trains: :func:`train` takes it whole, and the
    model store of :mod:`vfilc.learning.training` keys on its fields.
    """

    epochs: int  #: the most epochs a model trains
    window: int | None  #: model steps per training window; None: whole episodes
    windows_per_sequence: int | None
    num_layers: int
    anchored: bool = True  #: one window per sequence starts at the beginning of the task
    input_noise: float = 0.1  #: std of the noise on the standardised follower inputs
    label_noise: float = 0.5  #: std (Hz) of the per-window shift of the frequency label
    hidden: int = DEFAULT_HIDDEN
    lr: float = 1e-3
    batch_size: int = 5
    seed: int = 0
    device: str = "cpu"  #: where it trains ("cpu" or "cuda"), resolved from the profile
    plateau_stop: bool = True  #: stop where the loss levels off (else run every epoch)
    patience: int = 3  #: epochs per block of the plateau rule
    min_improvement: float = 0.1  #: a block less than this much lower than the last: level
    final_epochs: int = 3  #: epochs at the lower rate once the loss has levelled off
    final_lr_factor: float = 0.1  #: the lower rate as a fraction of ``lr``
    #: "constant": ``lr`` every epoch (then lowered by the plateau rule where it is on);
    #: "cosine": epoch ``e`` of ``E`` runs at ``lr * (1 + cos(pi * e / E)) / 2``, from ``lr``
    #: down towards 0 at the last epoch, and every epoch runs (no plateau rule)
    lr_schedule: str = "constant"

    def __post_init__(self) -> None:
        for name in ("epochs", "num_layers", "hidden"):
            check_positive_int(getattr(self, name), name)
        for name in ("window", "windows_per_sequence"):
            if getattr(self, name) is not None:
                check_positive_int(getattr(self, name), name)
        check_positive_int(self.batch_size, "batch_size")
        check_seed(self.seed)
        for name in ("anchored", "plateau_stop"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f"{name} must be True or False, got {getattr(self, name)!r}")
        for name in ("lr", "input_noise", "label_noise"):
            value = getattr(self, name)
            if (
                isinstance(value, bool)
                or not isinstance(value, numbers.Real)
                or not math.isfinite(float(value))
                or value < 0
                or (name == "lr" and value == 0)
            ):
                allowed = "a positive finite number" if name == "lr" else "a number >= 0"
                raise ConfigError(f"{name} must be {allowed}, got {value!r}")
        if self.device not in ("cpu", "cuda"):
            raise ConfigError(f"device must be 'cpu' or 'cuda', got {self.device!r}")
        if self.lr_schedule not in LR_SCHEDULES:
            raise ConfigError(
                f"lr_schedule must be one of {list(LR_SCHEDULES)}, got {self.lr_schedule!r}"
            )
        if self.lr_schedule == "cosine" and self.plateau_stop:
            raise ConfigError(
                "lr_schedule='cosine' runs every epoch to its planned rate; it needs "
                "plateau_stop=False"
            )
        stop = self.stop  # checks patience, min_improvement, final_epochs, final_lr_factor
        if stop is not None and stop.final_epochs >= self.epochs:
            raise ConfigError(f"epochs={self.epochs} must exceed final_epochs={self.final_epochs}")

    def lr_scale(self, losses: Sequence[float]) -> float | None:
        """The learning-rate factor of the epoch after ``losses`` (None: training has ended)."""
        e = len(losses)
        if e >= self.epochs:
            return None
        if self.lr_schedule == "cosine":
            return 0.5 * (1.0 + math.cos(math.pi * e / self.epochs))
        stop = self.stop
        return 1.0 if stop is None else stop.lr_scale(losses, self.epochs)

    @property
    def stop(self) -> PlateauStop | None:
        """The plateau rule of this schedule (None: every epoch runs)."""
        if not self.plateau_stop:
            return None
        return PlateauStop(
            patience=self.patience,
            min_improvement=self.min_improvement,
            final_epochs=self.final_epochs,
            final_lr_factor=self.final_lr_factor,
        )


@dataclass
class TrainResult:
    """What :func:`train` returns: the model, its normalisers, each epoch's loss and rate."""

    net: VFILCNet
    in_norm: Normalizer
    out_norm: Normalizer
    losses: list[float] = field(default_factory=list)
    #: the learning rate of every epoch as a factor of ``lr`` (below 1 once ``stop`` turned)
    lr_scales: list[float] = field(default_factory=list)


def _check_sequences(seqs: object, dim: int, name: str) -> list[np.ndarray]:
    if isinstance(seqs, np.ndarray) or not isinstance(seqs, Sequence) or len(seqs) == 0:
        raise ConfigError(f"{name} must be a non-empty list of (T, {dim}) arrays")
    out = []
    for i, s in enumerate(seqs):
        try:
            a = np.asarray(s, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"{name}[{i}] is not numeric: {exc}") from exc
        if a.ndim != 2 or a.shape[1] != dim:
            raise ConfigError(f"{name}[{i}] must have shape (T, {dim}), got {a.shape}")
        if a.shape[0] < 2:
            raise ConfigError(f"{name}[{i}] needs T >= 2 steps (inputs[t] -> outputs[t+1])")
        if not np.all(np.isfinite(a)):
            raise ConfigError(f"{name}[{i}] has non-finite values")
        out.append(a)
    return out


def _fingerprint(xs: list[np.ndarray], ys: list[np.ndarray]) -> str:
    h = hashlib.sha256()
    for a in (*xs, *ys):
        h.update(str(a.shape).encode())
        h.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
    return h.hexdigest()


def _epoch_batches(
    lengths: list[int],
    window: int | None,
    batch_size: int,
    seed: int,
    epoch: int,
    per_sequence: int | None = None,
    anchored: bool = False,
) -> list[list[tuple[int, int, int]]]:
    """The ``(sequence, start, length)`` samples of one epoch, shuffled and batched.

    The generator is derived from ``(seed, epoch)`` alone, so a resumed run draws exactly
    the windows an uninterrupted run would have drawn.
    """
    rng = np.random.default_rng([seed, epoch])
    samples: list[tuple[int, int, int]] = []
    for k, n in enumerate(lengths):
        if window is None:
            samples.append((k, 0, n))
        else:
            # default: ceil, so that an epoch sees about as many steps as the data holds
            count = per_sequence if per_sequence is not None else -(-n // window)
            starts = rng.integers(0, n - window + 1, size=count)
            if anchored:
                starts[0] = 0  # every epoch sees each episode's beginning once
            for s in starts:
                samples.append((k, int(s), window))
    order = rng.permutation(len(samples))
    shuffled = [samples[i] for i in order]
    return [shuffled[i : i + batch_size] for i in range(0, len(shuffled), batch_size)]


def _make_batch(
    batch: list[tuple[int, int, int]], xs: list[torch.Tensor], ys: list[torch.Tensor]
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
    lens = [n for _, _, n in batch]
    if len(set(lens)) == 1:
        x = torch.stack([xs[k][s : s + n] for k, s, n in batch])
        y = torch.stack([ys[k][s : s + n] for k, s, n in batch])
        return x, y, None
    t_max = max(lens)
    x = xs[0].new_zeros((len(batch), t_max, xs[0].shape[1]))
    y = ys[0].new_zeros((len(batch), t_max, ys[0].shape[1]))
    mask = xs[0].new_zeros((len(batch), t_max, 1))
    for b, (k, s, n) in enumerate(batch):
        x[b, :n] = xs[k][s : s + n]
        y[b, :n] = ys[k][s : s + n]
        mask[b, :n] = 1.0
    return x, y, mask


def train(
    sequences_in: Sequence[np.ndarray],
    sequences_out: Sequence[np.ndarray],
    schedule: TrainingSchedule,
    *,
    checkpoint_path: str | os.PathLike[str] | None = None,
    checkpoint_every: int = 10,
    progress: bool = True,
    resume: bool = True,
    on_epoch: Callable[[int, VFILCNet, Normalizer, Normalizer], None] | None = None,
) -> TrainResult:
    """Train the paper's model on demonstration episodes as ``schedule`` says (Adam, MSE).

    ``sequences_in[k]`` is ``(T_k, 22)`` and ``sequences_out[k]`` is ``(T_k, 42)``, sampled at
    the same model steps (one resampled, offset episode each).  Teacher forcing predicts
    the next response: **inputs[t] -> outputs[t+1]**; the shift is done here, so each episode
    gives ``T_k - 1`` training pairs.  The loss is the MSE on standardised outputs; the
    normalisers are fitted on all given steps.

    ``schedule`` (a :class:`TrainingSchedule`, which checked its own values) is the whole
    description of the training: network size (``hidden``, ``num_layers``), ``lr``,
    ``batch_size``, ``seed``, ``device`` and the following.  ``window`` (model steps): if
    set, every epoch cuts ``ceil((T_k - 1) / window)`` random windows of that length from
    each episode (each starting from a zero LSTM state), or ``windows_per_sequence`` of them
    if that is given; with ``anchored`` the first window of every episode starts at its first
    step, so that the model learns to begin a task from rest with a fresh state, as it must
    in an autonomous run.  Without ``window`` each episode is used whole (unequal lengths are
    padded and masked); ``window`` may not exceed the shortest episode's ``T_k - 1`` pairs
    (:func:`vfilc.learning.training.fit` shortens it to that).  ``input_noise`` adds Gaussian
    noise of that standard deviation to the standardised follower inputs (not the label), so
    that the model cannot simply copy its input forward.  ``label_noise`` (Hz) shifts the
    label of each training window by one Gaussian draw of that standard deviation, so that
    the model's answer to the label varies smoothly and beyond the demonstrated frequencies
    stays near what it learned at the nearest ones.

    ``epochs`` is the most epochs run; with ``plateau_stop`` (the schedule's ``stop``, a
    :class:`PlateauStop`) training turns to a lower learning rate once the loss has levelled
    off and ends a few epochs later.  With ``lr_schedule="cosine"`` every epoch runs, at a
    rate that falls from ``lr`` along half a cosine (:meth:`TrainingSchedule.lr_scale`).

    Reproducibility: weights are initialised under ``torch.manual_seed(seed)`` (the caller's
    global torch RNG is left untouched) and the windows and order of epoch ``e`` come from
    ``numpy.random.default_rng([seed, e])``; with the same ``torch.set_num_threads`` the run is
    bit-for-bit repeatable.

    Checkpoints: with ``checkpoint_path``, weights, optimiser, epoch and losses are saved
    atomically every ``checkpoint_every`` epochs and after the last one.  With ``resume`` and
    an existing checkpoint of the same configuration and data, training continues from it and
    ends exactly where an uninterrupted run would, with the same epochs at the same rates
    (raising ``epochs`` extends a run that ran out of epochs, where ``stop`` allows it).  A
    checkpoint of another configuration raises :class:`ConfigError`, and so does one whose
    epochs ran at other rates than ``epochs`` and ``stop`` now plan (e.g. past where ``stop``
    ends); pass ``resume=False`` to overwrite it.

    ``on_epoch(epoch, net, in_norm, out_norm)``, if given, is called after every epoch run
    (``epoch`` counts from 1), before its checkpoint is written: the caller may copy the
    weights (:func:`vfilc.learning.training.train_task_model` keeps snapshots of the budgets
    its study evaluates); it must not change ``net``.

    ``device`` is where the network and the batches live while training (``"cpu"``,
    ``"cuda"``); the returned network is on the CPU either way, ready to save or to step.
    """
    if not isinstance(schedule, TrainingSchedule):
        raise ConfigError(f"schedule must be a TrainingSchedule, got {type(schedule).__name__}")
    # the schedule has checked its values; taken here as the plain types the checkpoint's
    # key has always held (int, float, bool), so that older checkpoints still resume
    epochs = int(schedule.epochs)
    batch_size = int(schedule.batch_size)
    lr = float(schedule.lr)
    seed = int(schedule.seed)
    num_layers = int(schedule.num_layers)
    hidden = int(schedule.hidden)
    anchored = bool(schedule.anchored)
    input_noise, label_noise = schedule.input_noise, schedule.label_noise
    stop = schedule.stop
    window = None if schedule.window is None else int(schedule.window)
    windows_per_sequence = (
        None if schedule.windows_per_sequence is None else int(schedule.windows_per_sequence)
    )
    checkpoint_every = check_positive_int(checkpoint_every, "checkpoint_every")
    xs_raw = _check_sequences(sequences_in, N_INPUTS, "sequences_in")
    ys_raw = _check_sequences(sequences_out, N_OUTPUTS, "sequences_out")
    if len(xs_raw) != len(ys_raw):
        raise ConfigError(
            f"sequences_in and sequences_out must pair up: {len(xs_raw)} vs {len(ys_raw)}"
        )
    for k, (a, b) in enumerate(zip(xs_raw, ys_raw, strict=True)):
        if a.shape[0] != b.shape[0]:
            raise ConfigError(
                f"sequences_in[{k}] and sequences_out[{k}] differ in length: "
                f"{a.shape[0]} vs {b.shape[0]}"
            )
    lengths = [a.shape[0] - 1 for a in xs_raw]
    if windows_per_sequence is not None and window is None:
        raise ConfigError("windows_per_sequence needs a window")
    if window is not None and window > min(lengths):
        raise ConfigError(
            f"window must be <= the shortest episode's {min(lengths)} training pairs "
            f"(T - 1), got {window}"
        )
    if not isinstance(progress, bool):
        raise ConfigError(f"progress must be True or False, got {progress!r}")
    if not isinstance(resume, bool):
        raise ConfigError(f"resume must be True or False, got {resume!r}")
    if on_epoch is not None and not callable(on_epoch):
        raise ConfigError(f"on_epoch must be callable or None, got {on_epoch!r}")
    device = torch.device(schedule.device)
    if device.type == "cuda" and not torch.cuda.is_available():
        raise ConfigError(f"device {str(device)!r}: torch sees no GPU")

    in_norm = Normalizer().fit(np.concatenate(xs_raw), floor=std_floors(INPUT_NAMES))
    out_norm = Normalizer().fit(np.concatenate(ys_raw), floor=std_floors(OUTPUT_NAMES))
    xs = [torch.from_numpy(in_norm.transform(a[:-1])).float().to(device) for a in xs_raw]
    ys = [torch.from_numpy(out_norm.transform(b[1:])).float().to(device) for b in ys_raw]

    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        net = VFILCNet(hidden=hidden, num_layers=num_layers)
    net.to(device)  # before the optimiser is made, so that it holds the moved parameters
    optimizer = torch.optim.Adam(net.parameters(), lr=lr)
    key = {
        "hidden": hidden,
        "num_layers": num_layers,
        "lr": lr,
        "batch_size": batch_size,
        "window": window,
        "windows_per_sequence": windows_per_sequence,
        "anchored": anchored,
        "input_noise": float(input_noise),
        "label_noise": float(label_noise),
        "seed": seed,
        "data": _fingerprint(xs_raw, ys_raw),
    }
    if schedule.lr_schedule != "constant":  # the key of a constant rate stays as it was
        key["lr_schedule"] = schedule.lr_schedule

    start = 0
    losses: list[float] = []
    scales: list[float] = []  # learning-rate factor of every epoch run
    if checkpoint_path is not None and resume and Path(checkpoint_path).exists():
        ckpt = read_model_file(checkpoint_path, CHECKPOINT_FORMAT)
        if ckpt.get("key") != key:
            raise ConfigError(
                f"checkpoint_path {str(checkpoint_path)!r} belongs to another configuration or "
                f"data set; delete it or pass resume=False"
            )
        try:
            start = int(ckpt["epoch"])
            losses = [float(v) for v in ckpt["losses"]]
            scales = [float(v) for v in ckpt.get("lr_scales", [1.0] * start)]
            if len(losses) != start or len(scales) != start:
                raise ValueError(f"{len(losses)} losses, {len(scales)} rates for {start} epochs")
            if start <= epochs:
                net.load_state_dict(ckpt["state_dict"])  # into the net the optimiser holds
                optimizer.load_state_dict(ckpt["optimizer"])
        except Exception as exc:
            raise ModelFileError(
                f"checkpoint {str(checkpoint_path)!r} holds unusable state: {exc}"
            ) from exc
        if start > epochs:
            raise ConfigError(
                f"epochs={epochs} is fewer than the {start} epochs already in checkpoint "
                f"{str(checkpoint_path)!r}"
            )
        planned = [schedule.lr_scale(losses[:e]) for e in range(start)]
        if planned != scales:
            raise ConfigError(
                f"epochs={epochs}, lr_schedule={schedule.lr_schedule!r} and stop={stop} plan "
                f"other learning rates (or an earlier end) "
                f"for the {start} epochs already in checkpoint {str(checkpoint_path)!r}"
            )

    def save_checkpoint(epoch: int) -> None:
        assert checkpoint_path is not None
        atomic_torch_save(
            {
                "format": CHECKPOINT_FORMAT,
                "version": FILE_VERSION,
                "key": key,
                "config": net.config,
                "epoch": epoch,
                "losses": list(losses),
                "lr_scales": list(scales),
                "state_dict": net.state_dict(),
                "optimizer": optimizer.state_dict(),
            },
            checkpoint_path,
        )

    net.train()
    bar = tqdm(
        range(start, epochs),
        initial=start,
        total=epochs,
        desc="train",
        unit="epoch",
        disable=not progress,
    )
    for epoch in bar:
        scale = schedule.lr_scale(losses)
        if scale is None:  # stop has ended training (also a resumed run that had ended)
            break
        for group in optimizer.param_groups:
            group["lr"] = lr * scale
        batch_losses = []
        batches = _epoch_batches(
            lengths, window, batch_size, seed, epoch, windows_per_sequence, anchored
        )
        noise_gen = torch.Generator().manual_seed(int(seed) * 1_000_003 + epoch)
        for batch in batches:
            x, y, mask = _make_batch(batch, xs, ys)
            if input_noise:
                # response noise only: the label (column 0) stays exact
                n = torch.randn(x.shape, generator=noise_gen).to(device) * input_noise
                n[..., 0] = 0.0
                x = x + n
            if label_noise:
                shift = torch.randn((x.shape[0], 1), generator=noise_gen).to(device)
                # in place: x is the batch's own tensor (_make_batch stacks anew)
                x[..., 0] += shift * float(label_noise / in_norm.std[0])
            pred, _ = net(x)
            if mask is None:
                loss = torch.mean((pred - y) ** 2)
            else:
                loss = torch.sum((pred - y) ** 2 * mask) / (mask.sum() * N_OUTPUTS)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            batch_losses.append(float(loss.item()))
        losses.append(float(np.mean(batch_losses)))
        scales.append(scale)
        bar.set_postfix(loss=f"{losses[-1]:.4g}")
        done = epoch + 1
        if on_epoch is not None:
            on_epoch(done, net, in_norm, out_norm)
        if checkpoint_path is not None and (
            done % checkpoint_every == 0 or done == epochs or schedule.lr_scale(losses) is None
        ):
            save_checkpoint(done)
    bar.close()
    net.to("cpu")
    net.eval()
    return TrainResult(net=net, in_norm=in_norm, out_norm=out_norm, losses=losses, lr_scales=scales)
