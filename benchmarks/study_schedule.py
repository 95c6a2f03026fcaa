"""Issue 21: how the wiping VFILC model's held-out loss and plain-VFIL extrapolation change
with the training budget.

``python benchmarks/study_schedule.py [--budgets 10,20,40,60] [--out DIR] [--skip-eval]``

* demonstrations: the ``full`` profile's wiping demos under ``DATA_DIR/demos`` (generate them
  first with ``python -m vfilc.runs.demos --task wiping --profile full``);
* held out: the last repetition (``r<last>``) of every (surface, frequency) setting; the model
  trains on the rest;
* schedule: ``schedule_for("full")`` (2 LSTM layers, hidden 200, 12 s windows, 2 per
  sequence, batch 5, lr 1e-3, its seed) with ``plateau_stop=False`` (constant lr), one run
  extended by resuming its checkpoint to each budget in turn; the model of each budget is
  copied to ``OUT/model_e<E>.pt``;
* per budget: the last epoch's training loss (with the schedule's input/label noise), the
  teacher-forced MSE on standardised outputs (inputs[t] -> outputs[t+1], the training
  normalisers, whole sequences from a zero state, no noise) of the held-out and of the
  training sequences, and the wall seconds of the training segment;
* then plain VFIL (one iteration, label = f_ref, method "vfilc") on the full plant at each
  f_ref of ``--f-refs`` on both surfaces with seed ``--seed``: f_res or the failure.

Rows go to ``OUT/budgets.csv`` and ``OUT/extrapolation.csv`` as soon as they exist.
Run on one core from the checkout's root, with the checkout first on the path:
``PYTHONPATH=. OMP_NUM_THREADS=1 taskset -c 1 python benchmarks/study_schedule.py``; it
refuses a ``vfilc`` imported from elsewhere.
"""

from __future__ import annotations  # isort: skip_file

import vfilc  # noqa: F401  (first: pins the CPU kernels)

import argparse
import dataclasses
import math
import shutil
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from vfilc.core.config import DATA_DIR, check_task
from vfilc.runs.experiment import run_iteration
from vfilc.learning.training import build_dataset, fit, load_demos, schedule_for
from vfilc.learning.model import save_model
from vfilc.learning.step import load_task_model
from vfilc.learning.train import _epoch_batches
from vfilc.sim.tasks import make_task

assert Path(vfilc.__file__).resolve().is_relative_to(Path(__file__).resolve().parent.parent), (
    f"vfilc imported from {vfilc.__file__}; run with PYTHONPATH=<this checkout>"
)

TASK = "wiping"


def append_row(path: Path, row: dict) -> None:
    """Add one row to a CSV, keeping every column either the file or the row has."""
    df = pd.DataFrame([row])
    if path.exists():
        df = pd.concat([pd.read_csv(path), df], ignore_index=True)
    df.to_csv(path, index=False)


def split_demos(demos):
    reps = [int(d[2].rsplit("_r", 1)[1]) for d in demos]
    last = max(reps)
    train = [(t, f) for (t, f, i), r in zip(demos, reps, strict=True) if r != last]
    held = [(t, f) for (t, f, i), r in zip(demos, reps, strict=True) if r == last]
    ids = {
        "train": [i for (_, _, i), r in zip(demos, reps, strict=True) if r != last],
        "held": [i for (_, _, i), r in zip(demos, reps, strict=True) if r == last],
    }
    return train, held, ids


@torch.no_grad()
def teacher_forced_mse(net, in_norm, out_norm, ins, outs, first: int | None = None) -> float:
    """MSE on standardised outputs, inputs[t] -> outputs[t+1], each sequence from a zero
    state (sequences of one length are run as one batch); ``first`` keeps the first steps."""
    net.eval()
    total, count = 0.0, 0
    by_len: dict[int, list[int]] = {}
    for k, a in enumerate(ins):
        by_len.setdefault(len(a), []).append(k)
    for _, ks in sorted(by_len.items()):
        x = np.stack([in_norm.transform(ins[k][:-1]) for k in ks])
        y = np.stack([out_norm.transform(outs[k][1:]) for k in ks])
        if first is not None:
            x, y = x[:, :first], y[:, :first]
        pred, _ = net(torch.from_numpy(x).float())
        err = (pred.double().numpy() - y) ** 2
        total += float(err.sum())
        count += err.size
    net.train()
    return total / count


def evaluate(E, out, spec, f_refs, seeds, envs, tag=""):
    """Plain VFIL (one iteration, label f_ref) of budget E's model at every f_ref, surface and
    seed; rows to ``extrapolation{tag}.csv``."""
    epath = out / f"extrapolation{tag}.csv"
    seen = set()
    if epath.exists():
        d = pd.read_csv(epath)
        seen = {(int(r.epochs), r.condition, float(r.f_ref), int(r.seed)) for r in d.itertuples()}
    predictor, _ = load_task_model(out / f"model{tag}_e{E}.pt")
    for seed in seeds:
        for cond in spec.conditions:
            if cond not in envs:
                envs[cond] = make_task(TASK, cond, mode="autonomous", seed=seeds[0], plant="full")
            for f_ref in f_refs:
                if (E, cond, f_ref, seed) in seen:
                    continue
                t0 = time.perf_counter()
                it = run_iteration(envs[cond], predictor, "vfilc", f_ref, f_ref, seed=seed)
                ok = math.isfinite(it.f_res)
                row = {"epochs": E, "condition": cond, "f_ref": f_ref,
                       "f_res": it.f_res if ok else float("nan"),
                       "ratio": it.f_res / f_ref if ok else float("nan"),
                       "failure": it.failure or "", "t_end": float(it.trajectory[-1, 0]),
                       "seed": seed, "wall_s": round(time.perf_counter() - t0, 1)}  # fmt: skip
                print(row, flush=True)
                append_row(epath, row)


def summary(out: Path) -> None:
    """Print one line per (schedule, budget): losses, then per surface and f_ref the f_res of
    every seed ('x:<failure>' for a failed run)."""
    short = {"no_round_trip_15s": "NRT", "speed_limit": "SPD", "not_measurable": "NM"}
    names = {"": "constant lr, 12 demos", "_plateau": "full profile as is (plateau), 12 demos",
             "_all18": "the package's full model, all 18 demos (no held-out)",
             "_all18c": "constant lr, all 18 demos (no held-out)"}  # fmt: skip
    for b in sorted(out.glob("budgets*.csv")):
        tag = b.stem[len("budgets") :]
        e = out / f"extrapolation{tag}.csv"
        bud = pd.read_csv(b).sort_values("epochs")
        ex = pd.read_csv(e) if e.exists() else pd.DataFrame(columns=["epochs"])
        base, _, variant = tag.partition("_h")
        label = names.get(base, base)
        print(f"== {label}" + (f", hidden/seed variant _h{variant}" if variant else ""))
        for r in bud.itertuples():
            print(
                f"E={r.epochs:3d} (run {getattr(r, 'epochs_run', r.epochs)}) wall {r.wall_s:6.1f} s"
                f" ({r.s_per_epoch:.1f} s/epoch)  train(last) {r.train_loss_last_epoch:.4f}"
                f"  train(clean) {r.train_mse_clean:.4f}  held-out {r.heldout_mse:.4f}"
            )
            sub = ex[ex["epochs"] == r.epochs]
            for cond, g in sub.groupby("condition"):
                cells = []
                for f_ref, h in g.groupby("f_ref"):
                    vals = [
                        f"{v.f_res:.2f}"
                        if isinstance(v.failure, float) or not v.failure
                        else short.get(v.failure, v.failure)
                        for v in h.sort_values("seed").itertuples()
                    ]
                    cells.append(f"{f_ref:g}->" + "/".join(vals))
                print(f"    {cond}: " + "  ".join(cells))


def main(argv=None) -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--budgets", default="10,20,40,60")
    p.add_argument("--f-refs", default="0.6,1.0,1.4,1.8,2.2")
    p.add_argument("--seeds", default="1000", help="eval seeds (the demos use 0..17)")
    p.add_argument(
        "--plateau",
        action="store_true",
        help="reference: the full profile's own schedule (plateau stop) on the same split; "
        "files get the suffix _plateau, its one budget is the schedule's epochs",
    )
    p.add_argument(
        "--all-demos",
        action="store_true",
        help="train on every demonstration (nothing held out), constant lr as the main run: "
        "the issue's data at the study's budgets; files get the suffix _all18c",
    )
    p.add_argument(
        "--package-order",
        action="store_true",
        help="with --all-demos: the demonstrations in the order the package trains on them "
        "(load_demos), not held-out last; the windows then are the package's model's "
        "(files get 'p' after the tag)",
    )
    p.add_argument("--out", type=Path, default=DATA_DIR / "study")
    p.add_argument("--hidden", type=int, default=None, help="LSTM units (default: the profile's)")
    p.add_argument(
        "--train-seed", type=int, default=None, help="training seed (default: the profile's)"
    )
    p.add_argument(
        "--lr-schedule",
        choices=("constant", "cosine"),
        default="constant",
        help="cosine: every budget is a run of its own (its rates depend on its length), "
        "files get 'cos' after the tag",
    )
    p.add_argument(
        "--eval-model",
        type=Path,
        default=None,
        help="only evaluate this model file (e.g. a profile run's model.pt), as budget "
        "--budgets of tag --eval-tag",
    )
    p.add_argument("--eval-tag", default="_given")
    p.add_argument(
        "--batch-size", type=int, default=None, help="windows per update (default: the profile's)"
    )
    p.add_argument("--skip-eval", action="store_true")
    p.add_argument("--summary", action="store_true", help="print the table of OUT's CSVs")
    p.add_argument(
        "--issue-model",
        action="store_true",
        help="the issue's model: the package's own full-profile wiping model on all demos "
        "(vfilc.learning.training.train_task_model, plateau stop), evaluated like the others "
        "(_all18)",
    )
    args = p.parse_args(argv)
    if args.summary:
        summary(args.out)
        return 0
    budgets = [int(b) for b in args.budgets.split(",")]
    f_refs = [float(f) for f in args.f_refs.split(",")]
    seeds = [int(v) for v in args.seeds.split(",")]
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(1)
    print(f"vfilc from {vfilc.__file__}, DATA_DIR {DATA_DIR}, out {out}", flush=True)

    spec = check_task(TASK)
    if args.eval_model is not None:
        E = budgets[0]
        shutil.copy(args.eval_model, out / f"model{args.eval_tag}_e{E}.pt")
        evaluate(E, out, spec, f_refs, seeds, {}, args.eval_tag)
        return 0
    if args.issue_model:
        from vfilc.learning.training import train_task_model
        from vfilc.learning.model import load_model

        t0 = time.perf_counter()
        weights = train_task_model(TASK, "vfilc", "full", progress=False)
        wall = time.perf_counter() - t0
        _, _, _, meta = load_model(weights)
        E = int(meta["epochs_run"])
        shutil.copy(weights, out / f"model_all18_e{E}.pt")
        losses = pd.read_parquet(weights.parent / "losses.parquet")
        row = {"epochs": E, "epochs_run": E, "wall_s": round(wall, 1),
               "s_per_epoch": round(wall / E, 2), "n_sequences": meta["n_sequences"],
               "train_loss_last_epoch": float(losses["loss"].iloc[-1]),
               "train_mse_clean": float("nan"), "heldout_mse": float("nan"),
               "weights": str(weights)}  # fmt: skip
        print(row, flush=True)
        append_row(out / "budgets_all18.csv", row)
        evaluate(E, out, spec, f_refs, seeds, {}, "_all18")
        return 0
    demos = load_demos(TASK)
    train_demos, held_demos, ids = split_demos(demos)
    if args.all_demos:
        train_demos = train_demos + held_demos
        ids["train"] += ids["held"]
        if args.package_order:
            train_demos = [(t, f) for t, f, _ in demos]
            ids["train"] = [i for _, _, i in demos]
    print(f"{len(demos)} demos: train {ids['train']}\nheld out {ids['held']}", flush=True)
    ins, outs = build_dataset(train_demos, TASK, "vfilc")
    h_ins, h_outs = build_dataset(held_demos, TASK, "vfilc")
    base = dataclasses.replace(
        schedule_for("full"), plateau_stop=args.plateau, lr_schedule=args.lr_schedule
    )
    tag = "_plateau" if args.plateau else ("_all18c" if args.all_demos else "")
    if args.package_order:
        if not args.all_demos:
            p.error("--package-order needs --all-demos")
        tag += "p"
    if args.lr_schedule == "cosine":
        tag += "cos"
    if args.batch_size is not None:
        base = dataclasses.replace(base, batch_size=args.batch_size)
        tag += f"b{args.batch_size}"
    if args.hidden is not None or args.train_seed is not None:
        base = dataclasses.replace(
            base,
            hidden=args.hidden or base.hidden,
            seed=base.seed if args.train_seed is None else args.train_seed,
        )
        tag += f"_h{base.hidden}s{base.seed}"  # e.g. _all18c_h128s0
    if args.plateau:
        budgets = [base.epochs]
    window = min(base.window, min(len(a) for a in ins) - 1)
    lengths = [len(a) - 1 for a in ins]
    batches = _epoch_batches(
        lengths, window, base.batch_size, base.seed, 0, base.windows_per_sequence, base.anchored
    )
    n_windows = sum(len(b) for b in batches)
    info = {
        "n_demos_train": len(train_demos),
        "n_demos_held": len(held_demos),
        "n_seq_train": len(ins),
        "n_seq_held": len(h_ins),
        "seq_len_min": min(len(a) for a in ins),
        "seq_len_max": max(len(a) for a in ins),
        "window": window,
        "windows_per_epoch": n_windows,
        "updates_per_epoch": len(batches),
        "schedule": str(base),
    }
    print(info, flush=True)
    pd.Series(info).to_csv(out / "dataset.csv", header=["value"])

    ckpt = out / f"checkpoint{tag}.pt"
    done_budgets = set()
    bpath = out / f"budgets{tag}.csv"
    if bpath.exists():
        done_budgets = set(pd.read_csv(bpath)["epochs"].astype(int))
    envs: dict = {}
    for E in budgets:
        model_path = out / f"model{tag}_e{E}.pt"
        if E in done_budgets and model_path.exists():
            print(f"budget {E}: done already", flush=True)
        else:
            # resume from the largest budget saved below E (one run, extended: a budget
            # between two saved ones branches off the lower one, as exact as a fresh run)
            saved = [
                k for k in done_budgets if k < E and (out / f"checkpoint{tag}_e{k}.pt").exists()
            ]
            if base.lr_schedule == "cosine":
                saved = []  # a cosine run's rates depend on its length: each budget from 0
            prev = max(saved, default=0)
            if prev:
                shutil.copy(out / f"checkpoint{tag}_e{prev}.pt", ckpt)
            elif ckpt.exists():
                ckpt.unlink()
            sched = dataclasses.replace(base, epochs=E)
            t0 = time.perf_counter()
            res = fit(ins, outs, sched, checkpoint_path=ckpt, progress=False)
            wall = time.perf_counter() - t0
            shutil.copy(ckpt, out / f"checkpoint{tag}_e{E}.pt")
            meta = {"task": TASK, "method": "vfilc", "f0": spec.f0, "window": window,
                    "n_sequences": len(ins), "epochs_run": len(res.losses)}  # fmt: skip
            save_model(model_path, res.net, res.in_norm, res.out_norm, meta)
            t1 = time.perf_counter()
            held = teacher_forced_mse(res.net, res.in_norm, res.out_norm, h_ins, h_outs)
            held_w = teacher_forced_mse(res.net, res.in_norm, res.out_norm, h_ins, h_outs, window)
            tr = teacher_forced_mse(res.net, res.in_norm, res.out_norm, ins, outs)
            eval_s = time.perf_counter() - t1
            n_run = len(res.losses) - prev
            row = {"epochs": E, "epochs_run": len(res.losses), "epochs_in_segment": n_run,
                   "wall_s": round(wall, 1), "s_per_epoch": round(wall / max(1, n_run), 2),
                   "train_loss_last_epoch": res.losses[-1], "train_mse_clean": tr,
                   "heldout_mse": held, "heldout_mse_first_window": held_w,
                   "loss_eval_s": round(eval_s, 1)}  # fmt: skip
            print(row, flush=True)
            append_row(bpath, row)
            done_budgets.add(E)
            pd.DataFrame(
                {
                    "epoch": np.arange(1, len(res.losses) + 1),
                    "loss": res.losses,
                    "lr_scale": res.lr_scales,
                }  # fmt: skip
            ).to_csv(out / f"losses{tag}_e{E}.csv", index=False)
        if not args.skip_eval:
            evaluate(E, out, spec, f_refs, seeds, envs, tag)
    return 0


if __name__ == "__main__":
    sys.exit(main())
