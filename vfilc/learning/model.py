"""The paper's NN model: an LSTM with one FC layer, its normalisation, training and a fast step.

*Setup of Learning Models* (VFILC, Masuya, Tsuji, Sakaino) fixes the model shared by the
three tasks, in both the VFIL and the non-VFIL setting:

- **input, 22 dimensions** -- the one-dimensional frequency command (the label ``f_label``)
  and the follower's response angle, angular velocity and torque of the seven learned joints
  (:data:`vfilc.core.config.LEARNED_JOINTS`; the locked J3 is left out);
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

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from vfilc.core.cache import atomic_write
from vfilc.core.config import LEARNED_JOINTS, ConfigError, check_positive_int

__all__ = [
    "INPUT_NAMES",
    "OUTPUT_NAMES",
    "STD_FLOOR",
    "N_INPUTS",
    "N_OUTPUTS",
    "DEFAULT_HIDDEN",
    "DEFAULT_NUM_LAYERS",
    "ModelFileError",
    "Normalizer",
    "VFILCNet",
    "save_model",
    "load_model",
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


def std_floors(names: Sequence[str]) -> np.ndarray:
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


MODEL_FORMAT = "vfilc-model"


CHECKPOINT_FORMAT = "vfilc-checkpoint"


FILE_VERSION = 1


class ModelFileError(ValueError):
    """A model or checkpoint file exists but cannot be read as one (corrupt or foreign)."""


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


def atomic_torch_save(obj: Any, path: str | os.PathLike[str]) -> Path:
    """``torch.save`` to ``path`` atomically (:func:`vfilc.core.cache.atomic_write`)."""
    return atomic_write(Path(path), lambda fh: torch.save(obj, fh))


def read_model_file(path: str | os.PathLike[str], fmt: str) -> dict[str, Any]:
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
    if obj.get("version") != FILE_VERSION:
        raise ModelFileError(
            f"{str(p)!r} has {fmt} version {obj.get('version')!r}; this code reads {FILE_VERSION}"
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
    check_norm(in_norm, N_INPUTS, "in_norm")
    check_norm(out_norm, N_OUTPUTS, "out_norm")
    obj = {
        "format": MODEL_FORMAT,
        "version": FILE_VERSION,
        "config": net.config,
        "state_dict": {k: v.detach().cpu().clone() for k, v in net.state_dict().items()},
        "in_norm": in_norm.state_dict(),
        "out_norm": out_norm.state_dict(),
        "input_names": list(INPUT_NAMES),
        "output_names": list(OUTPUT_NAMES),
        "meta": _plain(dict(meta or {}), "meta"),
    }
    return atomic_torch_save(obj, path)


def load_model(
    path: str | os.PathLike[str],
) -> tuple[VFILCNet, Normalizer, Normalizer, dict[str, Any]]:
    """Load a file written by :func:`save_model`: ``(net, in_norm, out_norm, meta)``.

    The network is returned in eval mode.  A missing file raises :class:`FileNotFoundError`,
    an unreadable or foreign one :class:`ModelFileError`; both messages name the file.
    """
    obj = read_model_file(path, MODEL_FORMAT)
    if list(obj.get("input_names", [])) != list(INPUT_NAMES) or list(
        obj.get("output_names", [])
    ) != list(OUTPUT_NAMES):
        raise ModelFileError(f"{str(path)!r} uses a different feature order than this code")
    net = _build_net(obj, path)
    try:
        in_norm = Normalizer.from_state_dict(obj["in_norm"])
        out_norm = Normalizer.from_state_dict(obj["out_norm"])
        check_norm(in_norm, N_INPUTS, "in_norm")
        check_norm(out_norm, N_OUTPUTS, "out_norm")
    except (ConfigError, KeyError) as exc:
        raise ModelFileError(f"{str(path)!r} holds unusable normalisers: {exc}") from exc
    net.eval()
    return net, in_norm, out_norm, dict(obj.get("meta", {}))


def check_norm(norm: object, dim: int, name: str) -> None:
    if not isinstance(norm, Normalizer):
        raise ConfigError(f"{name} must be a Normalizer, got {type(norm).__name__}")
    if norm.mean is None:
        raise ConfigError(f"{name} is not fitted")
    if norm.dim != dim:
        raise ConfigError(f"{name} must have {dim} features, has {norm.dim}")
