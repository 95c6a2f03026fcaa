"""What the CPU pins of vfilc.core.determinism cost: the same work pinned and unpinned, in one run.

Each measurement runs in a fresh process, alternately pinned (the project's default) and
with ``VFILC_UNPINNED=1`` (every library picks its own kernels for this CPU), ``--repeat``
times each; printed are the medians and the ratio pinned / unpinned.  Measured:

* training: a 2-layer, 200-unit LSTM on six synthetic sequences, 3 epochs (torch, oneDNN, MKL);
* the model step: 2 000 steps of :class:`vfilc.learning.step.StepPredictor` (numba) on 2 and
  8 layers;
* training with and without oneDNN's pin (``VFILC_PIN_TRAINING=0``), everything else pinned;
* the 500 Hz loop: a 10 s wiping demonstration under bilateral control (MuJoCo, the compiled
  controller, servos and task checks).

Ratios, not absolute times, are the figure: these machines are noisy (+-20 %).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys

CHILD = r"""
import vfilc, json, sys, time
import numpy as np, torch
torch.set_num_threads(1)
from vfilc.learning import model
from vfilc.learning import step
from vfilc.learning import train
kind = sys.argv[1]
rng = np.random.default_rng(0)
if kind == "train":
    ins = [rng.standard_normal((1000, 22)).cumsum(0) * 0.01 for _ in range(6)]
    outs = [rng.standard_normal((1000, 42)).cumsum(0) * 0.01 for _ in range(6)]
    t = time.perf_counter()
    schedule = train.TrainingSchedule(epochs=3, lr=1e-3, batch_size=5, window=300,
                                      windows_per_sequence=None, num_layers=2, anchored=False,
                                      input_noise=0.0, label_noise=0.0, plateau_stop=False)
    train.train(ins, outs, schedule, progress=False)
    print(json.dumps({"s": time.perf_counter() - t}))
elif kind.startswith("step"):
    layers = int(kind[4:])
    torch.manual_seed(0)
    net = model.VFILCNet(hidden=200, num_layers=layers)
    norm_in = model.Normalizer(np.zeros(22), np.ones(22))
    norm_out = model.Normalizer(np.zeros(42), np.ones(42))
    p = step.StepPredictor(net, norm_in, norm_out)
    x = rng.standard_normal((2000, 22))
    p.step(x[0])
    t = time.perf_counter()
    for row in x:
        p.step(row)
    print(json.dumps({"s": (time.perf_counter() - t) / len(x)}))
elif kind == "loop":
    from vfilc.runs.demos import run_demo
    run_demo("wiping", "h15cm", 0.6, 0, 1.0)  # compiles the kernels
    t = time.perf_counter()
    run_demo("wiping", "h15cm", 0.6, 1, 10.0)
    print(json.dumps({"s": time.perf_counter() - t}))
"""


def _once(kind: str, pinned: bool, training: bool = True) -> float:
    env = dict(os.environ)
    env.pop("VFILC_UNPINNED", None)
    env["VFILC_PIN_TRAINING"] = "1" if training else "0"
    if not pinned:
        env["VFILC_UNPINNED"] = "1"
        for key in ("ATEN_CPU_CAPABILITY", "MKL_CBWR", "ONEDNN_MAX_CPU_ISA", "NUMBA_CPU_NAME",
                    "NUMBA_CPU_FEATURES", "NPY_DISABLE_CPU_FEATURES"):  # fmt: skip
            env.pop(key, None)
    out = subprocess.run(
        [sys.executable, "-c", CHILD, kind], capture_output=True, text=True, env=env, check=True
    )
    return float(json.loads(out.stdout.strip().splitlines()[-1])["s"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    print(
        "cost of the CPU pins (vfilc.core.determinism): pinned / unpinned, medians of", args.repeat
    )
    print(f"{'measurement':<34} {'pinned':>10} {'unpinned':>10} {'ratio':>7}")
    for kind, label, _unit, scale in (
        ("train", "training, 3 epochs (s)", "s", 1.0),
        ("step2", "model step, 2 layers (us)", "us", 1e6),
        ("step8", "model step, 8 layers (us)", "us", 1e6),
        ("loop", "10 s wiping demonstration (s)", "s", 1.0),
    ):
        a, b = [], []
        for _ in range(args.repeat):  # alternate, so that drift hits both alike
            a.append(_once(kind, True))
            b.append(_once(kind, False))
        pa, pb = statistics.median(a) * scale, statistics.median(b) * scale
        print(f"{label:<34} {pa:>10.3g} {pb:>10.3g} {pa / pb:>7.2f}")
    # the one pin that costs: everything pinned but oneDNN (VFILC_PIN_TRAINING=0) against all
    a, b = [], []
    for _ in range(args.repeat):
        a.append(_once("train", True))
        b.append(_once("train", True, training=False))
    pa, pb = statistics.median(a), statistics.median(b)
    print(f"{'training, oneDNN pinned / not (s)':<34} {pa:>10.3g} {pb:>10.3g} {pa / pb:>7.2f}")


if __name__ == "__main__":
    main()
