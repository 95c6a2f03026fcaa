"""Where one training update's time goes, and what two threads and torch's other LSTM buy.

The models train on windows of 300 model steps, 2 LSTM layers of 200 units, batches of 5
(the ``full`` profile).  For a few batches of windows shaped like the wiping dataset this
times each part of an update -- forward, loss, backward, Adam's step -- and prints

* the split of one update (one thread, the default);
* the cost per window with two threads, and whether two threads give the *same weights*
  as one (the condition for letting the last model of a stage use both cores);
* the cost per window of torch's own LSTM (oneDNN switched off: aten's cell loop on MKL);
* the cost per window at other sizes (hidden units, window length, batches of 2 and 1), and
  what an update costs in batches of 2 and of 1 against batches of 5, for the model issue.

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
import hashlib, json, sys, time
import vfilc  # the pins first
import numpy as np, torch
from vfilc.learning.model import N_INPUTS, N_OUTPUTS, VFILCNet
a = json.loads(sys.argv[1])
torch.set_num_threads(a["threads"])
torch.backends.mkldnn.enabled = a["mkldnn"]
torch.manual_seed(0)
net = VFILCNet(hidden=a["hidden"], num_layers=2)
opt = torch.optim.Adam(net.parameters(), lr=1e-3)
g = torch.Generator().manual_seed(1)
B, T = a["batch"], a["window"]
xs = [torch.randn((B, T, N_INPUTS), generator=g) for _ in range(a["batches"] + 1)]
ys = [torch.randn((B, T, N_OUTPUTS), generator=g) for _ in range(a["batches"] + 1)]
parts = {"forward": 0.0, "loss": 0.0, "backward": 0.0, "adam": 0.0}
for k in range(a["batches"] + 1):
    t0 = time.perf_counter()
    pred, _ = net(xs[k])
    t1 = time.perf_counter()
    loss = torch.mean((pred - ys[k]) ** 2)
    t2 = time.perf_counter()
    opt.zero_grad(set_to_none=True)
    loss.backward()
    t3 = time.perf_counter()
    opt.step()
    t4 = time.perf_counter()
    if k:  # the first batch warms up
        for name, dt in zip(parts, (t1 - t0, t2 - t1, t3 - t2, t4 - t3)):
            parts[name] += dt
h = hashlib.sha256()
for v in net.state_dict().values():
    h.update(v.detach().numpy().tobytes())
print(json.dumps({"parts": parts, "windows": a["batches"] * B, "weights": h.hexdigest()[:16]}))
"""


def run(**kw) -> dict:
    args = {"threads": 1, "mkldnn": True, "hidden": 200, "window": 300, "batch": 5,
            "batches": 8, **kw}  # fmt: skip
    out = subprocess.run([sys.executable, "-c", CHILD, json.dumps(args)], env=dict(os.environ),
                         check=True, capture_output=True, text=True).stdout  # fmt: skip
    return json.loads(out.strip().splitlines()[-1])


def per_window(r: dict) -> float:
    return sum(r["parts"].values()) / r["windows"]


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batches", type=int, default=8, help="batches of 5 windows timed")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    base = run(batches=args.batches)
    total = sum(base["parts"].values())
    print(f"one update, 5 windows of 300 steps, 2 x 200 LSTM, one thread: "
          f"{per_window(base) * 1e3:.1f} ms per window")  # fmt: skip
    for name, dt in base["parts"].items():
        print(f"  {name:<9} {dt / total:6.1%}")
    rows = [("default (oneDNN, 1 thread)", base)]
    two = run(batches=args.batches, threads=2)
    rows.append(("2 threads", two))
    rows.append(("torch's own LSTM (oneDNN off)", run(batches=args.batches, mkldnn=False)))
    rows.append(("hidden 128", run(batches=args.batches, hidden=128)))
    rows.append(("window 150 (per window of 300)", run(batches=args.batches, window=150)))
    # the same windows in smaller batches: the full profile trains in batches of 2 (issue 21)
    b2 = run(batches=args.batches * 5 // 2, batch=2)
    b1 = run(batches=args.batches * 5, batch=1)
    rows.append(("batches of 2", b2))
    rows.append(("batches of 1", b1))
    print(f"{'setting':<34} {'ms/window':>10} {'vs default':>11}")
    for label, r in rows:
        w = per_window(r) * (2 if "window 150" in label else 1)
        print(f"{label:<34} {w * 1e3:>10.1f} {w / per_window(base):>10.2f}x")
    # cost of the same number of updates: a batch of B windows per update
    for label, r, b in (("2", b2, 2), ("1", b1, 1)):
        ratio = b * per_window(r) / (5 * per_window(base))
        print(f"updates in batches of {label} cost {ratio:.2f}x those in batches of 5")
    same = "the same" if two["weights"] == base["weights"] else "DIFFERENT"
    print(f"weights after {args.batches + 1} updates with 2 threads: {same} as with 1 "
          f"({two['weights']} / {base['weights']})")  # fmt: skip
    print(f"(profile_training: {time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
