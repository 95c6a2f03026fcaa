"""The paper's NN model: an LSTM with one FC layer, its normalisation, training and a fast step.

*Setup of Learning Models* (VFILC, Masuya, Tsuji, Sakaino) fixes the model shared by the
three tasks, in both the VFIL and the non-VFIL setting:

- **input, 22 dimensions** -- the one-dimensional frequency command (the label ``f_label``)
  and the follower's response angle, angular velocity and torque of the seven learned joints
  (:data:`vfilc.config.LEARNED_JOINTS`; the locked J3 is left out);
- **output, 42 dimensions** -- the leader's and the follower's angle, angular velocity and
  torque of the same joints, so that the predicted follower response can be fed back for
  autoregressive validation;
- LSTM layers of 200 units followed by one fully connected layer, trained with learning rate
  1e-4 and batch size 20.

Feature order (fixed here, used by every other module; see :data:`INPUT_NAMES` and
:data:`OUTPUT_NAMES`)::

    inputs  = [f_label,
               follower_<j>_q   for j in LEARNED_JOINTS,
               follower_<j>_dq  for j in LEARNED_JOINTS,
               follower_<j>_tau for j in LEARNED_JOINTS]                         # 1 + 21 = 22
    outputs = [leader_<j>_q, leader_<j>_dq, leader_<j>_tau    (7 joints each),
               follower_<j>_q, follower_<j>_dq, follower_<j>_tau (7 joints each)]  # 42

The model is trained as a one-step-ahead predictor with teacher forcing: **inputs[t] ->
outputs[t+1]**; the model sees the measured responses up to step ``t`` and predicts the
leader command and follower response of the next model step.  :func:`train` does this shift
itself, so callers pass input and output sequences sampled at the same instants.

:class:`StepPredictor` runs the trained model one step at a time in numpy (float64) for the
control loop, with the normalisation folded into the first and the last layer.
"""

from __future__ import annotations

import hashlib
import math
import numbers
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numba
import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from .cache import atomic_write
from .config import LEARNED_JOINTS, ConfigError, check_positive_int, check_seed

__all__ = [
    "DEFAULT_HIDDEN",
    "DEFAULT_NUM_LAYERS",
    "INPUT_NAMES",
    "OUTPUT_NAMES",
    "N_INPUTS",
    "N_OUTPUTS",
    "ModelFileError",
    "Normalizer",
    "VFILCNet",
    "save_model",
    "load_model",
    "load_task_model",
    "PlateauStop",
    "TrainResult",
    "train",
    "StepPredictor",
]

_QUANTITIES: tuple[str, ...] = ("q", "dq", "tau")

#: Input features, in order: the frequency label, then follower angle, velocity and torque of
#: every learned joint (all angles first, then all velocities, then all torques).
INPUT_NAMES: tuple[str, ...] = ("f_label",) + tuple(
    f"follower_{j}_{k}" for k in _QUANTITIES for j in LEARNED_JOINTS
)
#: Output features, in order: the leader's angles, velocities, torques, then the follower's.
OUTPUT_NAMES: tuple[str, ...] = tuple(
    f"{side}_{j}_{k}"
    for side in ("leader", "follower")
    for k in _QUANTITIES
    for j in LEARNED_JOINTS
)
#: Smallest standard deviation the normaliser assumes per quantity.  Angles (rad; one
#: encoder count is 1.5e-3) and velocities (rad/s, the pseudo-differentiated counts) get a few
#: times their sensor noise: without it a joint that does not move in a task (J1 in wiping)
#: turns its dither into the largest loss term.  Torques get 0.25 N·m, more than the
#: observers' ripple: a joint that only holds (J1 in shaking) reads torques a few tenths of a
#: N·m off the demonstrations in an autonomous run, and at a smaller scale those offsets
#: were many standard deviations and threw the model off its task.  The label is a command
#: in Hz: its scale is at least 1 Hz, so that the commands beyond the demonstrated ones
#: (2.0 Hz against 0.8-1.2 Hz in shaking) stay moderate inputs.
STD_FLOOR: dict[str, float] = {"label": 1.0, "q": 0.01, "dq": 0.1, "tau": 0.25}


def _floors(names: Sequence[str]) -> np.ndarray:
    return np.array([STD_FLOOR.get(n.rsplit("_", 1)[-1], 0.0) for n in names])


N_INPUTS: int = len(INPUT_NAMES)
N_OUTPUTS: int = len(OUTPUT_NAMES)
assert N_INPUTS == 22 and N_OUTPUTS == 42

#: LSTM units per layer (paper: 200).
DEFAULT_HIDDEN: int = 200
#: LSTM layers.  The paper says "eight layers, 200 units of LSTM layers and one FC layer",
#: which can be read as eight LSTM layers plus the FC layer, or eight layers in all.  We take
#: eight LSTM layers; the deviations page of the book documents this reading.
DEFAULT_NUM_LAYERS: int = 8

_MODEL_FORMAT = "vfilc-model"
_CHECKPOINT_FORMAT = "vfilc-checkpoint"
_FILE_VERSION = 1


class ModelFileError(ValueError):
    """A model or checkpoint file exists but cannot be read as one (corrupt or foreign)."""


# ----------------------------------------------------------------------------- normalisation


class Normalizer:
    """Per-feature standardisation ``(x - mean) / std`` of the model's inputs or outputs.

    The paper's joint angles (rad), velocities (rad/s) and torques (Nm) differ in scale by
    orders of magnitude; the LSTM is trained on standardised values.  A feature whose
    standard deviation is below ``min_std`` (a constant feature, e.g. one frequency label)
    gets ``std = 1`` so that it is only centred.
    """

    def __init__(self, mean: Any = None, std: Any = None, *, min_std: float = 1e-6) -> None:
        self.min_std = float(min_std)
        self.mean: np.ndarray | None = None
        self.std: np.ndarray | None = None
        if mean is not None or std is not None:
            if mean is None or std is None:
                raise ConfigError("Normalizer needs both mean and std, or neither")
            m = np.asarray(mean, dtype=np.float64).reshape(-1)
            s = np.asarray(std, dtype=np.float64).reshape(-1)
            if m.shape != s.shape:
                raise ConfigError(f"Normalizer mean {m.shape} and std {s.shape} differ in size")
            if not (np.all(np.isfinite(m)) and np.all(np.isfinite(s)) and np.all(s > 0)):
                raise ConfigError("Normalizer mean must be finite and std finite and > 0")
            self.mean, self.std = m, s

    @property
    def dim(self) -> int:
        """Number of features (``D``)."""
        return int(self._fitted()[0].shape[0])

    def _fitted(self) -> tuple[np.ndarray, np.ndarray]:
        if self.mean is None or self.std is None:
            raise RuntimeError("Normalizer is not fitted; call fit() or from_state_dict() first")
        return self.mean, self.std

    def fit(self, data: np.ndarray, floor: Any = None) -> Normalizer:
        """Set mean and std from ``data[..., D]`` (all leading axes pooled); returns ``self``.

        ``floor`` (one value per feature) raises a small std to that value before the
        ``min_std`` rule, so that a joint that barely moves (encoder dither of a few counts)
        is not blown up into a unit-variance target of pure noise.
        """
        a = np.asarray(data, dtype=np.float64)
        if a.ndim < 1 or a.shape[-1] == 0:
            raise ConfigError(f"Normalizer.fit needs data of shape (..., D), got {a.shape}")
        flat = a.reshape(-1, a.shape[-1])
        if flat.shape[0] == 0:
            raise ConfigError("Normalizer.fit got no samples")
        if not np.all(np.isfinite(flat)):
            raise ConfigError("Normalizer.fit got non-finite values")
        self.mean = flat.mean(axis=0)
        std = flat.std(axis=0)
        if floor is not None:
            f = np.asarray(floor, dtype=np.float64).reshape(-1)
            if f.shape != std.shape or not np.all(np.isfinite(f)) or np.any(f < 0):
                raise ConfigError(f"Normalizer floor must be {std.shape[0]} values >= 0")
            std = np.maximum(std, f)
        self.std = np.where(std < self.min_std, 1.0, std)
        return self

    def _check(self, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        mean, std = self._fitted()
        if a.shape[-1:] != mean.shape:
            raise ConfigError(f"Normalizer expects (..., {mean.shape[0]}) values, got {a.shape}")
        return mean, std

    def transform(self, data: np.ndarray) -> np.ndarray:
        """Physical values ``[..., D]`` -> standardised values (float64)."""
        a = np.asarray(data, dtype=np.float64)
        mean, std = self._check(a)
        return (a - mean) / std

    def inverse(self, data: np.ndarray) -> np.ndarray:
        """Standardised values ``[..., D]`` -> physical values (float64)."""
        a = np.asarray(data, dtype=np.float64)
        mean, std = self._check(a)
        return a * std + mean

    def state_dict(self) -> dict[str, Any]:
        """Plain-Python description (lists of floats) for saving next to the weights."""
        mean, std = self._fitted()
        return {"mean": mean.tolist(), "std": std.tolist(), "min_std": self.min_std}

    @classmethod
    def from_state_dict(cls, state: Mapping[str, Any]) -> Normalizer:
        """Rebuild a normaliser from :meth:`state_dict` (lists or numpy arrays)."""
        try:
            return cls(state["mean"], state["std"], min_std=float(state.get("min_std", 1e-6)))
        except (KeyError, TypeError) as exc:
            raise ConfigError(f"not a Normalizer state: {exc!r}") from exc

    def __repr__(self) -> str:
        if self.mean is None:
            return "Normalizer(unfitted)"
        return f"Normalizer(dim={self.dim})"


# ----------------------------------------------------------------------------- the network


class VFILCNet(nn.Module):
    """The paper's model: stacked LSTM (``hidden`` units, ``num_layers``) and one FC layer.

    Maps standardised inputs ``(B, T, 22)`` to standardised outputs ``(B, T, 42)`` (see the
    module docstring for the feature order).  The default depth, :data:`DEFAULT_NUM_LAYERS`
    = 8 LSTM layers, is our reading of the paper; the deviations page documents it.
    """

    def __init__(self, hidden: int = DEFAULT_HIDDEN, num_layers: int = DEFAULT_NUM_LAYERS) -> None:
        super().__init__()
        self.hidden = check_positive_int(hidden, "hidden")
        self.num_layers = check_positive_int(num_layers, "num_layers")
        self.lstm = nn.LSTM(N_INPUTS, self.hidden, num_layers=self.num_layers, batch_first=True)
        self.fc = nn.Linear(self.hidden, N_OUTPUTS)

    @property
    def config(self) -> dict[str, int]:
        """The constructor arguments, as saved with the weights."""
        return {"hidden": self.hidden, "num_layers": self.num_layers}

    def forward(
        self, x: torch.Tensor, state: tuple[torch.Tensor, torch.Tensor] | None = None
    ) -> tuple[torch.Tensor, tuple[torch.Tensor, torch.Tensor]]:
        """Run standardised inputs ``(B, T, 22)``; return outputs ``(B, T, 42)`` and ``(h, c)``."""
        y, new_state = self.lstm(x, state)
        return self.fc(y), new_state


# ----------------------------------------------------------------------------- files


def _plain(value: Any, where: str) -> Any:
    """Turn ``value`` into plain Python (numpy scalars/arrays converted) or refuse it."""
    if isinstance(value, np.generic):  # before float: np.float64 is a float subclass
        return value.item()
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Mapping):
        out = {}
        for k, v in value.items():
            if not isinstance(k, str):
                raise ConfigError(f"{where} keys must be strings, got {k!r}")
            out[k] = _plain(v, f"{where}[{k!r}]")
        return out
    if isinstance(value, (list, tuple)):
        return [_plain(v, f"{where}[{i}]") for i, v in enumerate(value)]
    raise ConfigError(
        f"{where} must hold only str, numbers, bools, None, lists and dicts; "
        f"got {type(value).__name__}"
    )


def _atomic_torch_save(obj: Any, path: str | os.PathLike[str]) -> Path:
    """``torch.save`` to ``path`` atomically (:func:`vfilc.cache.atomic_write`)."""
    return atomic_write(Path(path), lambda fh: torch.save(obj, fh))


def _read(path: str | os.PathLike[str], fmt: str) -> dict[str, Any]:
    """Load one of our files, turning every failure into an error that names the file."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"file {str(p)!r} does not exist")
    try:
        obj = torch.load(p, map_location="cpu", weights_only=True)
    except Exception as exc:
        raise ModelFileError(f"cannot read {str(p)!r} as a {fmt} file: {exc}") from exc
    if not isinstance(obj, dict) or obj.get("format") != fmt:
        raise ModelFileError(f"{str(p)!r} is not a {fmt} file")
    if obj.get("version") != _FILE_VERSION:
        raise ModelFileError(
            f"{str(p)!r} has {fmt} version {obj.get('version')!r}; this code reads {_FILE_VERSION}"
        )
    return obj


def _build_net(obj: Mapping[str, Any], path: str | os.PathLike[str]) -> VFILCNet:
    try:
        net = VFILCNet(**obj["config"])
        net.load_state_dict(obj["state_dict"])
    except Exception as exc:
        raise ModelFileError(f"{str(path)!r} holds unusable weights: {exc}") from exc
    return net


def save_model(
    path: str | os.PathLike[str],
    net: VFILCNet,
    in_norm: Normalizer,
    out_norm: Normalizer,
    meta: Mapping[str, Any] | None = None,
) -> Path:
    """Save a trained model (one per task and setting) with its normalisers and ``meta``.

    ``meta`` records where the model came from (task, VFIL or not, profile, seed, ...); it
    must hold plain values (numpy scalars and arrays are converted to Python).  The file is
    written atomically, so a reader never sees a half-written model.  Returns the path.
    """
    if not isinstance(net, VFILCNet):
        raise ConfigError(f"net must be a VFILCNet, got {type(net).__name__}")
    _check_norm(in_norm, N_INPUTS, "in_norm")
    _check_norm(out_norm, N_OUTPUTS, "out_norm")
    obj = {
        "format": _MODEL_FORMAT,
        "version": _FILE_VERSION,
        "config": net.config,
        "state_dict": {k: v.detach().cpu().clone() for k, v in net.state_dict().items()},
        "in_norm": in_norm.state_dict(),
        "out_norm": out_norm.state_dict(),
        "input_names": list(INPUT_NAMES),
        "output_names": list(OUTPUT_NAMES),
        "meta": _plain(dict(meta or {}), "meta"),
    }
    return _atomic_torch_save(obj, path)


def load_model(
    path: str | os.PathLike[str],
) -> tuple[VFILCNet, Normalizer, Normalizer, dict[str, Any]]:
    """Load a file written by :func:`save_model`: ``(net, in_norm, out_norm, meta)``.

    The network is returned in eval mode.  A missing file raises :class:`FileNotFoundError`,
    an unreadable or foreign one :class:`ModelFileError`; both messages name the file.
    """
    obj = _read(path, _MODEL_FORMAT)
    if list(obj.get("input_names", [])) != list(INPUT_NAMES) or list(
        obj.get("output_names", [])
    ) != list(OUTPUT_NAMES):
        raise ModelFileError(f"{str(path)!r} uses a different feature order than this code")
    net = _build_net(obj, path)
    try:
        in_norm = Normalizer.from_state_dict(obj["in_norm"])
        out_norm = Normalizer.from_state_dict(obj["out_norm"])
        _check_norm(in_norm, N_INPUTS, "in_norm")
        _check_norm(out_norm, N_OUTPUTS, "out_norm")
    except (ConfigError, KeyError) as exc:
        raise ModelFileError(f"{str(path)!r} holds unusable normalisers: {exc}") from exc
    net.eval()
    return net, in_norm, out_norm, dict(obj.get("meta", {}))


def load_task_model(path: str | os.PathLike[str]) -> tuple[StepPredictor, dict[str, Any]]:
    """The fast single-step predictor of a model file (:func:`save_model`) and its metadata."""
    net, in_norm, out_norm, meta = load_model(path)
    return StepPredictor(net, in_norm, out_norm), meta


def _check_norm(norm: object, dim: int, name: str) -> None:
    if not isinstance(norm, Normalizer):
        raise ConfigError(f"{name} must be a Normalizer, got {type(norm).__name__}")
    if norm.mean is None:
        raise ConfigError(f"{name} is not fitted")
    if norm.dim != dim:
        raise ConfigError(f"{name} must have {dim} features, has {norm.dim}")


# ----------------------------------------------------------------------------- training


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
    off by ``epochs - final_epochs`` (``epochs`` being the cap passed to :func:`train`), the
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


def _check_lr(value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ConfigError(f"lr must be a positive finite number, got {value!r}")
    lr = float(value)
    if not math.isfinite(lr) or lr <= 0.0:
        raise ConfigError(f"lr must be a positive finite number, got {value!r}")
    return lr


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
    *,
    epochs: int,
    lr: float = 1e-4,
    batch_size: int = 20,
    window: int | None = None,
    windows_per_sequence: int | None = None,
    anchored: bool = False,
    input_noise: float = 0.0,
    label_noise: float = 0.0,
    stop: PlateauStop | None = None,
    seed: int = 0,
    num_layers: int = DEFAULT_NUM_LAYERS,
    hidden: int = DEFAULT_HIDDEN,
    checkpoint_path: str | os.PathLike[str] | None = None,
    checkpoint_every: int = 10,
    progress: bool = True,
    resume: bool = True,
    device: str | torch.device = "cpu",
) -> TrainResult:
    """Train the paper's model on demonstration episodes (Adam, MSE, lr 1e-4, batch 20).

    ``sequences_in[k]`` is ``(T_k, 22)`` and ``sequences_out[k]`` is ``(T_k, 42)``, sampled at
    the same model steps (one resampled, offset episode each).  Teacher forcing predicts
    the next response: **inputs[t] -> outputs[t+1]**; the shift is done here, so each episode
    gives ``T_k - 1`` training pairs.  The loss is the MSE on standardised outputs; the
    normalisers are fitted on all given steps.

    ``window`` (model steps): if set, every epoch cuts ``ceil((T_k - 1) / window)`` random
    windows of that length from each episode (each starting from a zero LSTM state), or
    ``windows_per_sequence`` of them if that is given; with ``anchored`` the first window of
    every episode starts at its first step, so that the model learns to begin a task from
    rest with a fresh state, as it must in an autonomous run.  Without ``window`` each
    episode is used whole (unequal lengths are padded and masked).  ``input_noise`` adds
    Gaussian noise of that standard deviation to the standardised follower inputs (not the
    label), so that the model cannot simply copy its input forward.  ``label_noise`` (Hz)
    shifts the label of each training window by one Gaussian draw of that standard
    deviation, so that the model's answer to the label varies smoothly and beyond the
    demonstrated frequencies stays near what it learned at the nearest ones.

    ``epochs`` is the most epochs run; with ``stop`` (a :class:`PlateauStop`) training turns
    to a lower learning rate once the loss has levelled off and ends a few epochs later.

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

    ``device`` is where the network and the batches live while training (``"cpu"``,
    ``"cuda"``); the returned network is on the CPU either way, ready to save or to step.
    """
    epochs = check_positive_int(epochs, "epochs")
    batch_size = check_positive_int(batch_size, "batch_size")
    lr = _check_lr(lr)
    seed = check_seed(seed)
    num_layers = check_positive_int(num_layers, "num_layers")
    hidden = check_positive_int(hidden, "hidden")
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
    if windows_per_sequence is not None:
        windows_per_sequence = check_positive_int(windows_per_sequence, "windows_per_sequence")
        if window is None:
            raise ConfigError("windows_per_sequence needs a window")
    if window is not None:
        window = check_positive_int(window, "window")
        if window > min(lengths):
            raise ConfigError(
                f"window must be <= the shortest episode's {min(lengths)} training pairs "
                f"(T - 1), got {window}"
            )
    if not isinstance(progress, bool):
        raise ConfigError(f"progress must be True or False, got {progress!r}")
    if not isinstance(resume, bool):
        raise ConfigError(f"resume must be True or False, got {resume!r}")
    if not isinstance(anchored, bool):
        raise ConfigError(f"anchored must be True or False, got {anchored!r}")
    try:
        device = torch.device(device)
    except (RuntimeError, TypeError) as exc:
        raise ConfigError(f"device must be a torch device such as 'cpu' or 'cuda': {exc}") from exc
    if device.type == "cuda" and not torch.cuda.is_available():
        raise ConfigError(f"device {str(device)!r}: torch sees no GPU")
    if stop is not None and not isinstance(stop, PlateauStop):
        raise ConfigError(f"stop must be a PlateauStop or None, got {type(stop).__name__}")
    if stop is not None and stop.final_epochs >= epochs:
        raise ConfigError(
            f"epochs={epochs} must exceed stop.final_epochs={stop.final_epochs} (the epochs at "
            f"the lower rate)"
        )

    def lr_scale(history: list[float]) -> float | None:
        return 1.0 if stop is None else stop.lr_scale(history, epochs)

    for name, value in (("input_noise", input_noise), ("label_noise", label_noise)):
        if (
            isinstance(value, bool)
            or not isinstance(value, numbers.Real)
            or not math.isfinite(float(value))
            or value < 0
        ):
            raise ConfigError(f"{name} must be a number >= 0, got {value!r}")

    in_norm = Normalizer().fit(np.concatenate(xs_raw), floor=_floors(INPUT_NAMES))
    out_norm = Normalizer().fit(np.concatenate(ys_raw), floor=_floors(OUTPUT_NAMES))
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
        "anchored": bool(anchored),
        "input_noise": float(input_noise),
        "label_noise": float(label_noise),
        "seed": seed,
        "data": _fingerprint(xs_raw, ys_raw),
    }

    start = 0
    losses: list[float] = []
    scales: list[float] = []  # learning-rate factor of every epoch run
    if checkpoint_path is not None and resume and Path(checkpoint_path).exists():
        ckpt = _read(checkpoint_path, _CHECKPOINT_FORMAT)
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
        planned = [lr_scale(losses[:e]) for e in range(start)]
        if planned != scales:
            raise ConfigError(
                f"epochs={epochs} and stop={stop} plan other learning rates (or an earlier end) "
                f"for the {start} epochs already in checkpoint {str(checkpoint_path)!r}"
            )

    def save_checkpoint(epoch: int) -> None:
        assert checkpoint_path is not None
        _atomic_torch_save(
            {
                "format": _CHECKPOINT_FORMAT,
                "version": _FILE_VERSION,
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
        scale = lr_scale(losses)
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
        if checkpoint_path is not None and (
            done % checkpoint_every == 0 or done == epochs or lr_scale(losses) is None
        ):
            save_checkpoint(done)
    bar.close()
    net.to("cpu")
    net.eval()
    return TrainResult(net=net, in_norm=in_norm, out_norm=out_norm, losses=losses, lr_scales=scales)


# ----------------------------------------------------------------------------- fast step


@numba.njit(cache=True)
def _lstm_step(buf, c, w0, w_rest, b, fc_w, fc_b, out, g, H, L):  # pragma: no cover - compiled
    """One step of a stacked LSTM and its FC layer for ``B`` lockstep rows.

    ``buf[:, :22]`` holds the inputs, ``buf[:, 22 + l H : 22 + (l + 1) H]`` layer ``l``'s
    hidden state, updated in place (so layer ``l`` reads ``[h_{l-1}, h_l]`` as one slice);
    ``c`` the cell states, ``g`` (B, 4H) scratch for the gates.  Weights are pre-transposed,
    gate rows reordered to [i, f, o, g] and the sigmoid rows halved:
    ``sigmoid(z) = (1 + tanh(z / 2)) / 2``.

    The products are explicit loops, not BLAS: every gate sums bias, then input by input in
    one fixed order, so the step gives the same bits on every CPU (``vfilc.determinism``);
    the inner loop runs over the gates, which the compiler vectorises without reordering.
    """
    n_in = buf.shape[1] - L * H
    rows = buf.shape[0]
    G = 4 * H
    for layer in range(L):
        lo = 0 if layer == 0 else n_in + (layer - 1) * H
        hi = n_in + (layer + 1) * H
        w = w0 if layer == 0 else w_rest[layer - 1]
        for r in range(rows):
            for j in range(G):
                g[r, j] = b[layer, j]
            for k in range(hi - lo):
                xk = buf[r, lo + k]
                for j in range(G):
                    g[r, j] += xk * w[k, j]
        h0 = n_in + layer * H
        for r in range(rows):
            for j in range(H):
                i_g = 0.5 + 0.5 * math.tanh(g[r, j])
                f_g = 0.5 + 0.5 * math.tanh(g[r, H + j])
                o_g = 0.5 + 0.5 * math.tanh(g[r, 2 * H + j])
                c_new = f_g * c[layer, r, j] + i_g * math.tanh(g[r, 3 * H + j])
                c[layer, r, j] = c_new
                buf[r, h0 + j] = o_g * math.tanh(c_new)
    top = n_in + (L - 1) * H
    n_out = fc_w.shape[1]
    for r in range(rows):
        for k in range(n_out):
            out[r, k] = fc_b[k]
        for i in range(H):
            hi_ = buf[r, top + i]
            for k in range(n_out):
                out[r, k] += hi_ * fc_w[i, k]


class StepPredictor:
    """One model step at a time in numpy, for the robot's 500 Hz control loop.

    Built from a trained ``(net, in_norm, out_norm)``, it takes physical inputs (22,) and
    returns physical outputs (42,), carrying the LSTM state between calls, exactly like
    running ``out_norm.inverse(net(in_norm.transform(x)))`` on the sequence so far.

    The arithmetic is PyTorch's LSTM (gate order i, f, g, o; ``b_ih + b_hh``), compiled
    (:func:`_lstm_step`: explicit loops in one fixed order, no BLAS, the gates in one pass),
    in ``dtype``
    (float32 by default, the precision the model was trained in: the weight matrices then fit
    the cache and a step of the 2-layer model costs a fifth of the float64 one), with
    precomputation for speed: the input standardisation is folded into the first layer's
    weights, the output de-standardisation into the FC layer, each layer is one matmul of
    ``[W_ih | W_hh]`` with ``[x; h]`` and the three sigmoids and the tanh of the gates are
    one ``tanh`` call (``sigmoid(z) = (1 + tanh(z / 2)) / 2``).  The states of all layers sit
    in one buffer ``[x, h_0, ..., h_{L-1}]`` so that layer ``l`` reads ``[h_{l-1}, h_l]`` in
    place and no copies are made.

    :meth:`step_batch` advances ``B`` lockstep trials at once after ``reset(batch=B)``.
    """

    def __init__(
        self,
        net: VFILCNet,
        in_norm: Normalizer,
        out_norm: Normalizer,
        dtype: type[np.floating] = np.float32,
    ) -> None:
        if dtype not in (np.float32, np.float64):
            raise ConfigError(f"dtype must be numpy.float32 or numpy.float64, got {dtype!r}")
        self.dtype = dtype
        if not isinstance(net, VFILCNet):
            raise ConfigError(f"net must be a VFILCNet, got {type(net).__name__}")
        _check_norm(in_norm, N_INPUTS, "in_norm")
        _check_norm(out_norm, N_OUTPUTS, "out_norm")
        lstm = net.lstm
        if lstm.bidirectional or lstm.proj_size or not lstm.bias:
            raise ConfigError("StepPredictor supports a plain unidirectional LSTM with biases")
        self.hidden = H = net.hidden
        self.num_layers = L = net.num_layers

        def arr(t: torch.Tensor) -> np.ndarray:
            return t.detach().cpu().to(torch.float64).numpy().copy()

        # PyTorch row blocks are [i, f, g, o]; reorder to [i, f, o, g] so the sigmoid gates
        # are contiguous, and halve their rows for sigmoid(z) = 0.5 + 0.5 * tanh(z / 2).
        perm = np.concatenate(
            [np.arange(0, 2 * H), np.arange(3 * H, 4 * H), np.arange(2 * H, 3 * H)]
        )
        scale = np.ones(4 * H)
        scale[: 3 * H] = 0.5
        in_mean, in_std = in_norm.mean, in_norm.std
        assert in_mean is not None and in_std is not None
        self._wt: list[np.ndarray] = []
        self._b: list[np.ndarray] = []
        for layer in range(L):
            w_ih = arr(getattr(lstm, f"weight_ih_l{layer}"))
            w_hh = arr(getattr(lstm, f"weight_hh_l{layer}"))
            b = arr(getattr(lstm, f"bias_ih_l{layer}")) + arr(getattr(lstm, f"bias_hh_l{layer}"))
            if layer == 0:  # W (x - m) / s = (W / s) x - (W / s) m
                w_ih = w_ih / in_std
                # exactly rounded sums, not BLAS: the same bits on every CPU
                b = b - np.array([math.fsum(row * in_mean) for row in w_ih])
            w = np.concatenate([w_ih, w_hh], axis=1)[perm] * scale[:, None]
            self._wt.append(np.ascontiguousarray(w.T, dtype=dtype))  # (n_in + H, 4H): xh @ wt
            self._b.append((b[perm] * scale).astype(dtype))
        out_mean, out_std = out_norm.mean, out_norm.std
        assert out_mean is not None and out_std is not None
        fc = (arr(net.fc.weight) * out_std[:, None]).T  # (H, 42)
        self._fc_wt = np.ascontiguousarray(fc, dtype=dtype)
        self._fc_b = (arr(net.fc.bias) * out_std + out_mean).astype(dtype)
        # the compiled step's layout: layer 0's weights, the others stacked, all biases
        rest = self._wt[1:] or [np.zeros((2 * H, 4 * H), dtype=dtype)]
        self._w_rest = np.ascontiguousarray(np.stack(rest))
        self._b_all = np.ascontiguousarray(np.stack(self._b))
        self.batch: int | None = None
        self.reset()

    def reset(self, batch: int | None = None) -> None:
        """Zero the LSTM state: a new trial (``batch=None``) or ``batch`` lockstep trials."""
        if batch is not None:
            batch = check_positive_int(batch, "batch")
        self.batch = batch
        B, H, L, dt = batch or 1, self.hidden, self.num_layers, self.dtype
        self._buf = np.zeros((B, N_INPUTS + L * H), dtype=dt)  # [x, h_0, ..., h_{L-1}]
        self._x = self._buf[:, :N_INPUTS]
        self._c = np.zeros((L, B, H), dtype=dt)
        self._out = np.empty((B, N_OUTPUTS), dtype=dt)
        self._g = np.empty((B, 4 * H), dtype=dt)

    def _advance(self) -> np.ndarray:
        _lstm_step(self._buf, self._c, self._wt[0], self._w_rest, self._b_all, self._fc_wt,
                   self._fc_b, self._out, self._g, self.hidden, self.num_layers)  # fmt: skip
        return self._out

    def step(self, x: np.ndarray) -> np.ndarray:
        """Advance one model step: physical input (22,) -> physical prediction (42,).

        The prediction is the model's estimate for the *next* step (leader command and
        follower response), see :func:`train`.  Use after ``reset()`` (single trial).
        """
        if self.batch is not None:
            raise ConfigError(f"step() needs reset() for one trial; state is batch={self.batch}")
        x = np.asarray(x)
        if x.shape != (N_INPUTS,):
            raise ConfigError(f"step() input must have shape ({N_INPUTS},), got {x.shape}")
        self._x[0] = x
        return self._advance()[0].astype(np.float64)

    def step_batch(self, x: np.ndarray) -> np.ndarray:
        """Advance ``B`` lockstep trials: inputs (B, 22) -> predictions (B, 42).

        Use after ``reset(batch=B)``; row ``b`` behaves exactly like its own :meth:`step`.
        """
        x = np.asarray(x)
        if self.batch is None or x.shape != (self.batch, N_INPUTS):
            raise ConfigError(
                f"step_batch() input must have shape (batch, {N_INPUTS}) after reset(batch=...); "
                f"got {x.shape} with batch={self.batch}"
            )
        self._x[...] = x
        return self._advance().astype(np.float64)
