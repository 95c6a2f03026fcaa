"""Cost of training, per window: what the issue's levers would buy, measured in one run.

The models train on windows of the VFIL sequences (the ``full`` profile: 300 model steps,
2 layers of 200 units, batches of 5).  This times a few batches of the real training loop
(:func:`vfilc.learning.train.train`) on sequences shaped like the wiping dataset and prints
seconds per window for:

* the batch size (5, the profiles', against 20, the paper's): the same windows in fewer,
  larger updates;
* oneDNN pinned to AVX2 (the default, the same weights on every AVX2 CPU) against oneDNN
  left to the CPU (``VFILC_PIN_TRAINING=0``, another training class on AVX-512 machines).

Each setting runs in a fresh process, since the pins are set when ``vfilc`` is imported.
Ratios are within one run; the machine is noisy (about 20 %).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

CHILD = r"""
import json, sys, time
import vfilc  # the pins first
import numpy as np, torch
from vfilc.learning.model import N_INPUTS, N_OUTPUTS
from vfilc.learning.train import TrainingSchedule, train
torch.set_num_threads(1)
a = json.loads(sys.argv[1])
rng = np.random.default_rng(0)
n_seq, T = a["sequences"], a["length"]
t = np.arange(T)[:, None] / 25.0
xs = [np.sin(2 * np.pi * 0.5 * t + rng.uniform(0, 6, N_INPUTS)) for _ in range(n_seq)]
ys = [np.cos(2 * np.pi * 0.5 * t + rng.uniform(0, 6, N_OUTPUTS)) for _ in range(n_seq)]
# train's former defaults (no noise, no anchoring, no plateau rule) and the full profile's net
kw = dict(epochs=1, lr=1e-3, window=a["window"], num_layers=2, hidden=200, anchored=False,
          input_noise=0.0, label_noise=0.0, plateau_stop=False)
warm = TrainingSchedule(batch_size=2, windows_per_sequence=1, **kw)
train(xs[:2], ys[:2], warm, progress=False)  # warm-up
timed = TrainingSchedule(batch_size=a["batch"], windows_per_sequence=a["per_sequence"], **kw)
t0 = time.perf_counter()
res = train(xs, ys, timed, progress=False)
dt = time.perf_counter() - t0
print(json.dumps({"seconds": dt, "windows": n_seq * a["per_sequence"],
                  "capability": torch.backends.cpu.get_cpu_capability()}))
"""


def run(batch: int, windows: int, pinned_training: bool, window: int) -> dict:
    env = dict(os.environ)
    env["VFILC_PIN_TRAINING"] = "1" if pinned_training else "0"
    args = {"sequences": windows, "per_sequence": 1, "length": window + 1, "batch": batch,
            "window": window}  # fmt: skip
    out = subprocess.run([sys.executable, "-c", CHILD, json.dumps(args)], env=env, check=True,
                         capture_output=True, text=True).stdout  # fmt: skip
    return json.loads(out.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--windows", type=int, default=40, help="windows timed per setting")
    ap.add_argument("--window", type=int, default=300, help="model steps per window")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    rows = []
    for label, batch, pinned in (
        ("batch 5, oneDNN pinned (default)", 5, True),
        ("batch 20, oneDNN pinned", 20, True),
        ("batch 5, oneDNN left to the CPU", 5, False),
        ("batch 20, oneDNN left to the CPU", 20, False),
    ):
        r = run(batch, args.windows, pinned, args.window)
        rows.append((label, r["seconds"] / r["windows"]))
    base = rows[0][1]
    print(f"training cost per window ({args.windows} windows of {args.window} steps, "
          f"2 x 200 LSTM, one thread)")  # fmt: skip
    print(f"{'setting':<36} {'s/window':>9} {'vs default':>11}")
    for label, s in rows:
        print(f"{label:<36} {s:>9.3f} {s / base:>10.2f}x")
    print(f"(bench_training: {time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
