"""The trained model one step at a time, in numba: :class:`StepPredictor`.

An autonomous run steps the model at every model tick, so the step is the loop's second
cost after the physics.  The LSTM's products run as explicit loops in one fixed order
(no BLAS, whose kernels are chosen per CPU), in float64, and give the same numbers on
every x86-64 CPU with AVX2 (see :mod:`vfilc.core.determinism`).
"""

from __future__ import annotations

import math
import os
from typing import Any

import numba
import numpy as np
import torch

from vfilc.core.config import ConfigError, check_positive_int
from vfilc.learning.model import N_INPUTS, N_OUTPUTS, Normalizer, VFILCNet, check_norm, load_model

__all__ = [
    "load_task_model",
    "StepPredictor",
]


@numba.njit(cache=True)
def _lstm_step(buf, c, w0, w_rest, b, fc_w, fc_b, out, g, H, L):  # pragma: no cover - compiled
    """One step of a stacked LSTM and its FC layer for ``B`` lockstep rows.

    ``buf[:, :22]`` holds the inputs, ``buf[:, 22 + l H : 22 + (l + 1) H]`` layer ``l``'s
    hidden state, updated in place (so layer ``l`` reads ``[h_{l-1}, h_l]`` as one slice);
    ``c`` the cell states, ``g`` (B, 4H) scratch for the gates.  Weights are pre-transposed,
    gate rows reordered to [i, f, o, g] and the sigmoid rows halved:
    ``sigmoid(z) = (1 + tanh(z / 2)) / 2``.

    The products are explicit loops, not BLAS: every gate sums bias, then input by input in
    one fixed order, so the step gives the same bits on every CPU (``vfilc.core.determinism``);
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
        check_norm(in_norm, N_INPUTS, "in_norm")
        check_norm(out_norm, N_OUTPUTS, "out_norm")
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


def load_task_model(path: str | os.PathLike[str]) -> tuple[StepPredictor, dict[str, Any]]:
    """The fast single-step predictor of a model file (:func:`save_model`) and its metadata."""
    net, in_norm, out_norm, meta = load_model(path)
    return StepPredictor(net, in_norm, out_norm), meta
