"""A reduced end-to-end run; prints the hashes of what it produced, as one JSON line.

Run by tests/test_determinism.py in fresh processes, under different hash seeds and
different CPU-dispatch settings: for each task, two demonstrations, a model trained on
them for a few epochs, and a trial of two iterations with that model.  Whatever the
process's environment asked of torch, MKL, oneDNN, numba and numpy, the hashes must be the
same (``vfilc.core.determinism`` pins them); ``--train-only`` stops after the first training.

``vfilc`` is imported first, as every entry point of the project does, so that its pins
are in force before numpy, torch or numba load.
"""

import vfilc  # noqa: F401, I001 - first: pins the CPU-dependent library choices

import dataclasses
import hashlib
import json
import os
import sys
from pathlib import Path

import numpy as np
import pandas as pd

#: per task: a condition, the two demonstrated frequencies and the extrapolated command
CASES = {
    "wiping": ("h15cm", (0.4, 0.8), 1.4),
    "mixing": ("salt", (0.4, 0.6), 1.0),
    "shaking": ("water10ml", (0.8, 1.2), 2.0),
}


def digest_frame(df: pd.DataFrame) -> str:
    return hashlib.sha256(
        pd.util.hash_pandas_object(df, index=True).to_numpy().tobytes()
    ).hexdigest()


def main(root: str, train_only: bool) -> None:
    os.environ["VFILC_DATA"] = root
    import torch

    from vfilc.core.config import PROFILES
    from vfilc.learning import training as learning
    from vfilc.learning.model import load_model
    from vfilc.runs.demos import record_demo
    from vfilc.runs.experiment import TrialSpec, run_trial

    out: dict[str, object] = {"torch_capability": torch.backends.cpu.get_cpu_capability()}
    learning.DATA_DIR = Path(root)
    tiny = dataclasses.replace(PROFILES["ci"], epochs=4, window_s=2.0, num_layers=1)
    for task, (condition, freqs, f_cmd) in CASES.items():
        demos = Path(root) / "demos" / task
        demos.mkdir(parents=True, exist_ok=True)
        rows = []
        for i, f in enumerate(freqs):
            demo = record_demo(task, condition, f, i, 4.0)
            demo.to_parquet(demos / f"d{i}.parquet")
            rows.append({"demo_id": f"d{i}", "frequency_hz": f, "success": True})
            out[f"{task}_demo{i}"] = digest_frame(demo)
        pd.DataFrame(rows).to_parquet(demos / "index.parquet")
        weights = learning.train_task_model(task, "vfilc", tiny, progress=False)
        net = load_model(weights)[0]
        h = hashlib.sha256()
        for k, v in net.state_dict().items():
            h.update(k.encode())
            h.update(v.numpy().tobytes())
        out[f"{task}_weights"] = h.hexdigest()
        if train_only:
            break
        spec = TrialSpec(
            task=task,
            method="vfilc",
            condition=condition,
            f_cmd=f_cmd,
            gain_set="basic",
            trial=0,
            n_iterations=2,
            max_retries=1,
            model_path=str(weights),
            seed=5,
            episode_s=6.0,
        )
        table = run_trial(spec)
        out[f"{task}_table"] = digest_frame(table)
        out[f"{task}_f_res"] = [None if np.isnan(x) else float(x) for x in table.f_res]
    print(json.dumps(out))


if __name__ == "__main__":
    main(sys.argv[1], "--train-only" in sys.argv[2:])
