"""Per-step cost of the numpy StepPredictor against a torch single LSTM step.

The control loop runs at 500 Hz (2 ms per tick); the model is stepped inside it.  This
prints, for the paper's model size (hidden 200, DEFAULT_NUM_LAYERS LSTM layers, one FC):

- ``StepPredictor.step``: physical input -> physical prediction, numpy float64;
- torch, network only: ``net.lstm`` + ``net.fc`` on a (1, 1, 22) tensor with carried state;
- torch, end to end: the same plus numpy standardisation and conversions, i.e. what a
  control loop would have to do with the torch model;

and the ratios.  Run: ``python benchmarks/bench_model_step.py [steps]``.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
import torch  # noqa: E402

from vfilc.model import (  # noqa: E402
    DEFAULT_HIDDEN,
    DEFAULT_NUM_LAYERS,
    N_INPUTS,
    N_OUTPUTS,
    Normalizer,
    StepPredictor,
    VFILCNet,
)


def main(steps: int = 500, warmup: int = 50) -> None:
    torch.set_num_threads(1)
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    net = VFILCNet(hidden=DEFAULT_HIDDEN, num_layers=DEFAULT_NUM_LAYERS).eval()
    xs = rng.normal(size=(steps + warmup, N_INPUTS))
    in_norm = Normalizer().fit(xs)
    out_norm = Normalizer().fit(rng.normal(size=(100, N_OUTPUTS)))
    pred = StepPredictor(net, in_norm, out_norm)

    # numpy StepPredictor
    pred.reset()
    for x in xs[:warmup]:
        pred.step(x)
    t0 = time.perf_counter()
    for x in xs[warmup:]:
        pred.step(x)
    t_np = (time.perf_counter() - t0) / steps

    with torch.no_grad():
        # torch, network only
        xt = torch.from_numpy(in_norm.transform(xs)).float()
        state = None
        for k in range(warmup):
            y, state = net.lstm(xt[k].view(1, 1, N_INPUTS), state)
            net.fc(y)
        state = None
        t0 = time.perf_counter()
        for k in range(warmup, warmup + steps):
            y, state = net.lstm(xt[k].view(1, 1, N_INPUTS), state)
            net.fc(y)
        t_torch = (time.perf_counter() - t0) / steps

        # torch, end to end (numpy in, numpy out)
        state = None
        t0 = time.perf_counter()
        for x in xs[warmup:]:
            xin = torch.from_numpy(in_norm.transform(x)).float().view(1, 1, N_INPUTS)
            y, state = net.lstm(xin, state)
            out_norm.inverse(net.fc(y).view(N_OUTPUTS).double().numpy())
        t_torch_e2e = (time.perf_counter() - t0) / steps

    print(
        f"model: hidden={DEFAULT_HIDDEN}, num_layers={DEFAULT_NUM_LAYERS}, steps={steps}, "
        f"torch threads={torch.get_num_threads()}"
    )
    print(f"StepPredictor.step (numpy float64): {t_np * 1e6:9.1f} us/step")
    print(f"torch nn.LSTM+fc step (float32):     {t_torch * 1e6:9.1f} us/step")
    print(f"torch end to end (float32):          {t_torch_e2e * 1e6:9.1f} us/step")
    print(f"ratio torch / StepPredictor:         {t_torch / t_np:9.2f}x (network only)")
    print(f"ratio torch e2e / StepPredictor:     {t_torch_e2e / t_np:9.2f}x (end to end)")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 500)
