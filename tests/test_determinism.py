"""Same configuration, same seeds: the same demonstration, weights and results, bit for bit.

Each run is a fresh Python process with its own hash seed, so nothing may
depend on process state. Thread settings: training pins torch to one
thread (vfilc.learning); simulations are single-threaded MuJoCo.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent


def _run(root: Path, hash_seed: str) -> dict:
    env = {**os.environ, "PYTHONHASHSEED": hash_seed}
    done = subprocess.run(
        [sys.executable, str(HERE / "determinism_run.py"), str(root)],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_two_runs_hash_the_same(tmp_path):
    a = _run(tmp_path / "a", "1")
    b = _run(tmp_path / "b", "2")
    assert a == b
    assert set(a) == {"demo0", "demo1", "weights", "table", "f_res"}
