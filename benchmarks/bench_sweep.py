"""Throughput of a sweep of CPU-bound toy trials: serial, and process pools of 1 and 2 workers.

Each trial is :func:`vfilc.sweeps.toy_trial` with ``steps_per_iteration`` steps of a
pure-Python oscillator per iteration, standing in for simulating one 15 s iteration.
Prints iterations per minute (every attempted iteration counts, failed ones included),
the speed-up over the in-process serial executor, and each executor's start-up time
(worker spawn and imports, excluded from the rate).

``make_executor(1)`` is the in-process serial executor, so the 1-worker process pool is
built here the way :func:`vfilc.parallel.make_executor` builds larger ones.

Run: ``python benchmarks/bench_sweep.py [n_trials] [steps_per_iteration] [n_iterations]``.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import sys
import time
from collections.abc import Callable
from concurrent.futures import Executor, ProcessPoolExecutor

from vfilc.parallel import make_executor, pin_worker_threads, run_sweep
from vfilc.sweeps import toy_specs, toy_trial


@contextlib.contextmanager
def pool_of_one():
    """A 1-process spawn pool, pinned like make_executor's pools."""
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(1, mp_context=ctx, initializer=pin_worker_threads) as pool:
        yield pool


def measure(
    specs: list[dict], make: Callable[[], contextlib.AbstractContextManager[Executor]], workers: int
) -> tuple[float, float, int]:
    """(start-up s, sweep s, attempted iterations) of ``specs`` on ``make()``'s executor."""
    t0 = time.perf_counter()
    with make() as executor:
        # start every worker and import the trial's modules there before timing
        warm = toy_specs((0.6,), ("basic",), 2 * workers, 1)
        run_sweep(toy_trial, warm, executor=executor, progress=False)
        t1 = time.perf_counter()
        results = run_sweep(toy_trial, specs, executor=executor, progress=False)
        t2 = time.perf_counter()
    return t1 - t0, t2 - t1, sum(len(r) for r in results)


def main(n_trials: int = 12, steps: int = 200_000, n_iterations: int = 10) -> None:
    specs = toy_specs(
        (0.6, 1.4),
        ("basic", "large_kp"),
        max(1, n_trials // 4),
        n_iterations,
        steps_per_iteration=steps,
    )
    print(
        f"{len(specs)} trials x {n_iterations} iterations, {steps} oscillator steps per "
        f"iteration; python {sys.version.split()[0]}, {multiprocessing.cpu_count()} CPUs"
    )
    print(f"{'executor':<22}{'start-up s':>11}{'sweep s':>9}{'iter/min':>11}{'speed-up':>10}")
    runs = (
        ("serial (in-process)", lambda: make_executor(1), 1),
        ("process pool, 1", pool_of_one, 1),
        ("process pool, 2", lambda: make_executor(2), 2),
    )
    base = None
    for label, make, workers in runs:
        startup, sweep, n = measure(specs, make, workers)
        rate = n / sweep * 60.0
        base = base or rate
        print(f"{label:<22}{startup:>11.2f}{sweep:>9.2f}{rate:>11.0f}{rate / base:>9.2f}x")


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:]))
