"""The same numbers on any x86-64 CPU with AVX2: the CPU-dependent choices pinned, in one place.

A contact-rich closed loop amplifies the last bit of a float into another trajectory, so
a result is only reproducible if every floating-point operation on its path is the same
instruction sequence wherever it runs.  The libraries below pick their kernels by the CPU
they find at run time; :data:`PINNED_ENV` fixes each choice to one that every x86-64 CPU
with AVX2 (Intel from Haswell, AMD from Zen) executes identically:

================================  ==================  ==========================================
variable                          pinned to           why
================================  ==================  ==========================================
``ATEN_CPU_CAPABILITY``           ``avx2``            torch's vectorised kernels (pointwise ops,
                                                      reductions, random normals) exist for
                                                      default / AVX2 / AVX-512; the widest one
                                                      every AVX2 CPU has
``MKL_CBWR``                      ``COMPATIBLE``      torch's matrix products go to MKL, whose
                                                      AVX2 branch is only reproducible across
                                                      *Intel* CPUs; its SSE2 branch on all x86-64
``ONEDNN_MAX_CPU_ISA``            ``AVX2``            torch trains the LSTM through oneDNN's
                                                      RNN, whose kernels are chosen by ISA
``NUMBA_CPU_NAME``,               ``x86-64-v3``, no   the compiled loop and the model step are
``NUMBA_CPU_FEATURES``            extra features      built for AVX2 (x86-64-v3), not for the
                                                      host's AVX-512; numba never contracts a
                                                      multiply and an add into an FMA, nor
                                                      reorders a sum (no ``fastmath``)
``NUMBA_DISABLE_INTEL_SVML``      ``1``               no CPU-dispatched vector maths library
``NPY_DISABLE_CPU_FEATURES``      the AVX-512 ones    numpy's SIMD loops (``sin``, ``exp``, ...)
                                                      are dispatched per CPU: AVX-512 machines
                                                      take the AVX2 ones, as AVX2 machines do
================================  ==================  ==========================================

OpenBLAS (numpy's and scipy's BLAS) picks its kernels by CPU too and its core type must not
be forced (some machines set ``OPENBLAS_CORETYPE`` so that it runs correctly); instead no
BLAS call is left on the result path: the model step's products are explicit loops in
:mod:`vfilc.learning.step`, the scenes' frame rotations MuJoCo's own ``mju_*`` or element-wise
numpy, and the frequency measure's moving average a left-to-right sum
(:func:`vfilc.ilc.frequency.measure_frequency`; ``np.convolve`` sums through the BLAS dot
product, and another kernel moved peaks by a sample).  The tests run a second process with
OpenBLAS's Nehalem kernels, which no AVX2 CPU picks by itself, and compare the bits.

Capped at AVX2, oneDNN trains the LSTM with its reference RNN, about 1.7 times slower than
with its AVX-512 kernels (``make bench``).  That is the price of weights that are the same on
every AVX2 CPU, and it is paid by default.  ``VFILC_PIN_TRAINING=0`` leaves oneDNN's kernels
to the CPU for faster training: weights, and every number resting on them, are then the same
only between CPUs of one *training class* (:func:`training_class`: AVX-512 or AVX2), and
``python -m vfilc.book.reproduce results --check`` compares exactly within a class and within
the README's intervals across classes, and says which it did.

The variables are read when each library loads, so :func:`pin` runs when :mod:`vfilc` is
first imported, before numpy, torch or numba are; every process the project starts
(papermill kernels, worker pools, local Dask clusters) inherits them.  A process that
imported a library before :mod:`vfilc` (a notebook started outside ``make``, a remote Dask
worker) is caught by :func:`check`, which every stage that produces results calls: it
names what is off and how to start the process instead.  ``VFILC_UNPINNED=1`` turns the
pinning off, for the test that shows what it prevents; results then depend on the CPU.
"""

from __future__ import annotations

import os
import sys

__all__ = [
    "PINNED_ENV",
    "TRAINING_ENV",
    "UNPIN_VAR",
    "PIN_TRAINING_VAR",
    "pin",
    "pinned",
    "pinned_env",
    "training_pinned",
    "training_class",
    "check",
    "main",
]

#: numpy's dispatch targets above AVX2 (numpy 2.4 on x86-64: X86_V4 is AVX-512 SKX)
_NUMPY_ABOVE_AVX2 = "X86_V4,AVX512_ICL,AVX512_SPR"

#: what every entry point sets before numpy, torch or numba load
PINNED_ENV: dict[str, str] = {
    "ATEN_CPU_CAPABILITY": "avx2",
    "MKL_CBWR": "COMPATIBLE",
    "ONEDNN_MAX_CPU_ISA": "AVX2",  # left out with VFILC_PIN_TRAINING=0 (TRAINING_ENV)
    "NUMBA_CPU_NAME": "x86-64-v3",
    "NUMBA_CPU_FEATURES": "",
    "NUMBA_DISABLE_INTEL_SVML": "1",
    "NPY_DISABLE_CPU_FEATURES": _NUMPY_ABOVE_AVX2,
}

#: set to 1 to leave every library's own choice (results then depend on the CPU)
UNPIN_VAR = "VFILC_UNPINNED"
#: set to 0 to leave training's oneDNN kernels to the CPU (faster; weights per training class)
PIN_TRAINING_VAR = "VFILC_PIN_TRAINING"
#: the part of :data:`PINNED_ENV` that ``VFILC_PIN_TRAINING=0`` leaves to the CPU
TRAINING_ENV: dict[str, str] = {"ONEDNN_MAX_CPU_ISA": "AVX2"}


def pinned_env() -> dict[str, str]:
    """What :func:`pin` sets in this configuration: :data:`PINNED_ENV`, less
    :data:`TRAINING_ENV` where training is left to the CPU."""
    if training_pinned():
        return dict(PINNED_ENV)
    return {k: v for k, v in PINNED_ENV.items() if k not in TRAINING_ENV}


def training_pinned() -> bool:
    """Whether training's oneDNN kernels are pinned too (the default; ``VFILC_PIN_TRAINING=0``
    leaves them to the CPU)."""
    return os.environ.get(PIN_TRAINING_VAR, "1") not in ("0", "false", "no")


def training_class() -> str:
    """Which oneDNN kernels train the models here: ``"avx2"`` when pinned (the default) or on
    a CPU without AVX-512, ``"avx512"`` on one with it (F, CD, BW, DQ, VL: oneDNN's
    ``avx512_core``).  Weights are bit-identical between machines of one class."""
    if pinned() and training_pinned():
        return "avx2"
    flags: set[str] = set()
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("flags"):
                    flags = set(line.split(":", 1)[1].split())
                    break
    except OSError:  # pragma: no cover - not Linux
        return "unknown"
    core = {"avx512f", "avx512cd", "avx512bw", "avx512dq", "avx512vl"}
    return "avx512" if core <= flags else "avx2"


def pinned() -> bool:
    """Whether this process pins (``VFILC_UNPINNED`` is not set to 1)."""
    return os.environ.get(UNPIN_VAR, "") not in ("1", "true", "yes")


def pin() -> None:
    """Write :data:`PINNED_ENV` into ``os.environ`` (overriding), unless unpinned."""
    if not pinned():
        return
    os.environ.update(pinned_env())


_checked = False
_MKL_CBWR_COMPATIBLE = 3  # mkl_cbwr_get(MKL_CBWR_BRANCH) of MKL_CBWR=COMPATIBLE


def _mkl_branch(torch) -> int | None:  # noqa: ANN001
    """The CNR branch MKL (linked into libtorch_cpu) runs, or None where it cannot be read."""
    import ctypes
    from pathlib import Path

    try:
        lib = ctypes.CDLL(str(Path(torch.__file__).parent / "lib" / "libtorch_cpu.so"))
        get = lib.mkl_serv_cbwr_get
    except (OSError, AttributeError):
        return None
    get.restype, get.argtypes = ctypes.c_int, [ctypes.c_int]
    return int(get(1))  # 1: MKL_CBWR_BRANCH


def _problems() -> list[str]:
    out: list[str] = []
    np_mod = sys.modules.get("numpy")
    if np_mod is not None:
        from numpy._core._multiarray_umath import __cpu_features__

        if __cpu_features__.get("X86_V4"):
            out.append("numpy dispatches AVX-512 loops (was it imported before vfilc?)")
    torch = sys.modules.get("torch")
    if torch is not None:
        cap = torch.backends.cpu.get_cpu_capability()
        if training_pinned() and os.environ.get("ONEDNN_MAX_CPU_ISA") != "AVX2":
            out.append("oneDNN is not capped at AVX2 (ONEDNN_MAX_CPU_ISA)")
        if cap not in ("AVX2", "NO AVX"):  # NO AVX: a machine below the supported kind
            out.append(f"torch runs its {cap} kernels, not AVX2 (was it imported before vfilc?)")
        branch = _mkl_branch(torch)
        if branch is not None and branch != _MKL_CBWR_COMPATIBLE:
            out.append(f"MKL runs its CNR branch {branch}, not COMPATIBLE ({_MKL_CBWR_COMPATIBLE})")
    numba = sys.modules.get("numba")
    if numba is not None and numba.config.CPU_NAME != PINNED_ENV["NUMBA_CPU_NAME"]:
        out.append(
            f"numba compiles for {numba.config.CPU_NAME or 'the host CPU'}, not "
            + PINNED_ENV["NUMBA_CPU_NAME"]
        )
    return out


def check() -> None:
    """Refuse to produce results in a process whose libraries were not pinned.

    Called by every stage that produces results (demonstrations, training, trials).
    """
    global _checked
    if _checked or not pinned():
        return
    problems = _problems()
    if problems:
        env = " ".join(f"{k}={v!r}" for k, v in pinned_env().items())
        raise RuntimeError(
            "this process would give CPU-dependent results: "
            + "; ".join(problems)
            + ". Import vfilc first (before numpy, torch and numba), run through `make` or "
            "`python -m vfilc.book.reproduce`, or start the process with these variables: " + env
        )
    _checked = True


def main(argv: list[str] | None = None) -> int:
    """``--env`` prints ``KEY=VALUE ...`` for a shell's ``env`` (a Dask worker, a Jupyter
    server started by hand); ``--kernel-spec DIR`` writes the pins into a Jupyter kernel's
    ``kernel.json``, so that a notebook that imports numpy first is pinned too.

    Call it as ``python -c "from vfilc.core.determinism import main; main(['--env'])"``
    (``python -m`` would import the package, and so this module, twice)."""
    import json
    from pathlib import Path

    args = sys.argv[1:] if argv is None else argv
    if args == ["--env"]:
        print(" ".join(f"{k}={v}" for k, v in pinned_env().items()))
    elif len(args) == 2 and args[0] == "--kernel-spec":
        path = Path(args[1]) / "kernel.json"
        spec = json.loads(path.read_text())
        spec["env"] = {**spec.get("env", {}), **pinned_env()}
        path.write_text(json.dumps(spec, indent=1) + "\n")
    else:
        print("usage: main(['--env']) | main(['--kernel-spec', DIR])", file=sys.stderr)
        return 2
    return 0
