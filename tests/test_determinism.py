"""Same configuration, same seeds: the same demonstrations, weights and results, bit for bit,
in any process and on any x86-64 CPU with AVX2.

Each run is a fresh Python process with its own hash seed, so nothing may depend on process
state.  Two machines are played on one: the second process asks every library for other
kernels than the first (torch's default kernels instead of the machine's best, MKL's AVX2
branch instead of its own choice, numba compiling for the generic or the host CPU, numpy
with or without its AVX-512 loops, OpenBLAS's Nehalem kernels instead of the CPU's own),
as another CPU would have them pick.
``vfilc.core.determinism`` pins every one of these choices, so the two must agree; with the pins
off (``VFILC_UNPINNED=1``) the same two settings give other weights, which shows that the
test can tell.  oneDNN's training kernels are pinned too (by default); with
``VFILC_PIN_TRAINING=0`` they are left to the CPU, and the same two machines then train
other weights where one has oneDNN's AVX-512 kernels.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from vfilc.core.determinism import PIN_TRAINING_VAR, PINNED_ENV, TRAINING_ENV, UNPIN_VAR

HERE = Path(__file__).resolve().parent


def _has_avx512() -> bool:
    with open("/proc/cpuinfo") as fh:
        flags = next(line for line in fh if line.startswith("flags")).split()
    return {"avx512f", "avx512bw", "avx512dq", "avx512vl", "avx512cd"} <= set(flags)


#: what this machine picks by itself (here forced, for the host's best: torch's AVX-512
#: kernels where the CPU has them, else its AVX2 ones; asking for AVX-512 on a CPU without it
#: ends the process on an illegal instruction once the pins are off)
MACHINE_A = {
    "ATEN_CPU_CAPABILITY": "avx512" if _has_avx512() else "avx2",
    "MKL_CBWR": "AUTO",
    "ONEDNN_MAX_CPU_ISA": "ALL",
    "NUMBA_CPU_NAME": "host",
    "NPY_DISABLE_CPU_FEATURES": "",
}
#: what an older or other CPU would pick: torch's portable kernels, MKL's AVX2 branch,
#: oneDNN's AVX2 kernels, numba's generic target, numpy without its AVX-512 loops, and
#: OpenBLAS's Nehalem kernels (numpy's BLAS; no AVX2 CPU picks them by itself)
MACHINE_B = {
    "ATEN_CPU_CAPABILITY": "default",
    "MKL_CBWR": "AVX2",
    "ONEDNN_MAX_CPU_ISA": "AVX2",
    "NUMBA_CPU_NAME": "generic",
    "NPY_DISABLE_CPU_FEATURES": "X86_V4,AVX512_ICL,AVX512_SPR",
    "OPENBLAS_CORETYPE": "Nehalem",
}


_OURS = {*PINNED_ENV, *TRAINING_ENV, UNPIN_VAR, PIN_TRAINING_VAR}


def _run(root: Path, hash_seed: str, machine: dict[str, str], *args: str, pinned=True) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in _OURS}
    env.update(machine, PYTHONHASHSEED=hash_seed)
    if machine["NUMBA_CPU_NAME"] == "host":
        del env["NUMBA_CPU_NAME"]  # numba's own default: compile for the host
    if not pinned:
        env[UNPIN_VAR] = "1"
    # numba's on-disk cache is keyed by target, so each setting compiles its own
    done = subprocess.run(
        [sys.executable, str(HERE / "determinism_run.py"), str(root), *args],
        capture_output=True,
        text=True,
        env=env,
        timeout=900,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_two_machines_give_the_same_bits(tmp_path):
    a = _run(tmp_path / "a", "1", MACHINE_A)
    b = _run(tmp_path / "b", "2", MACHINE_B)
    assert a.pop("torch_capability") == b.pop("torch_capability") == "AVX2"
    assert a == b
    for task in ("wiping", "mixing", "shaking"):
        assert {f"{task}_demo0", f"{task}_weights", f"{task}_table"} <= set(a)


@pytest.mark.slow
def test_with_training_left_to_the_cpu_its_onednn_kernels_show(tmp_path):
    """``VFILC_PIN_TRAINING=0``: everything else pinned, oneDNN's AVX-512 kernels against its
    AVX2 ones train other weights (on a machine that has AVX-512; elsewhere both are AVX2)."""
    loose = {PIN_TRAINING_VAR: "0"}
    a = _run(tmp_path / "a", "1", {**MACHINE_A, **loose}, "--train-only")
    b = _run(tmp_path / "b", "1", {**MACHINE_B, **loose}, "--train-only")
    assert a["torch_capability"] == b["torch_capability"] == "AVX2"
    assert (a["wiping_weights"] != b["wiping_weights"]) == _has_avx512()


@pytest.mark.slow
def test_without_the_pins_the_two_machines_train_other_weights(tmp_path):
    a = _run(tmp_path / "a", "1", MACHINE_A, "--train-only", pinned=False)
    b = _run(tmp_path / "b", "1", MACHINE_B, "--train-only", pinned=False)
    assert a["torch_capability"] != b["torch_capability"]
    assert a["wiping_weights"] != b["wiping_weights"]


def test_a_process_that_loaded_numpy_first_refuses_to_produce_results():
    """A library loaded before vfilc keeps the host's kernels: the first stage says so."""
    env = {k: v for k, v in os.environ.items() if k not in _OURS}
    code = (
        "import numpy, numba\n"
        "import vfilc\n"
        "from vfilc.runs.demos import run_demo\n"
        "run_demo('shaking', 'water10ml', 1.0, 0, 1.0)\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300
    )
    assert done.returncode != 0
    assert "CPU-dependent results" in done.stderr
    assert "numba compiles for" in done.stderr
