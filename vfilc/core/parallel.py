"""Sweeps of independent trials through the standard :class:`concurrent.futures.Executor`.

The unit of parallel work is a *trial*: one call ``fn(spec)`` whose ILC
iterations run one after the other inside it.  A sweep is a list of specs.
:func:`make_executor` gives an executor -- in-process and serial, a process
pool, or a Dask cluster -- and :func:`run_sweep` runs ``fn`` over the specs on
it, keeping the results in spec order, storing each finished trial at once
when given a :class:`vfilc.core.cache.Store` (so an interrupted sweep resumes where
it stopped) and collecting the trials that raise instead of stopping at the
first one.

Process-pool workers are started with ``spawn`` (or ``forkserver``): MuJoCo
and torch are not fork-safe.  Each worker runs one BLAS/OpenMP/torch thread,
so that ``workers`` processes use ``workers`` cores.

Only the standard library is imported at import time, so that the worker
initialiser runs before numpy or torch load their thread pools.
"""

from __future__ import annotations

import contextlib
import os
import pickle
import queue
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import CancelledError, Executor, Future, ProcessPoolExecutor
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from vfilc.core.config import ConfigError, check_workers

if TYPE_CHECKING:  # pragma: no cover
    from vfilc.core.cache import Store

__all__ = [
    "SerialExecutor",
    "make_executor",
    "pin_worker_threads",
    "TrialFailure",
    "SweepError",
    "trial_name",
    "run_sweep",
    "SweepResults",
    "LOCAL_DASK",
    "check_address",
    "THREAD_ENV_VARS",
    "ROOT_PID_VAR",
    "watch_for_orphaning",
    "stop_on_signals",
]

#: ``address`` value that starts a throw-away local Dask cluster
LOCAL_DASK: str = "local-dask"

#: environment variables that cap the thread pools of BLAS, OpenMP and friends
THREAD_ENV_VARS: tuple[str, ...] = (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS",
    "NUMEXPR_NUM_THREADS",
    "BLIS_NUM_THREADS",
)
_MP_CONTEXTS = ("spawn", "forkserver")
_MAX_LISTED = 20  # failed specs spelled out in a SweepError's message
_limits: Any = None  # keeps threadpoolctl's limiter alive in a worker
#: the pid of the run that started everything (``python -m vfilc.book.reproduce``), inherited
ROOT_PID_VAR = "VFILC_ROOT_PID"
_watching = False


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # pragma: no cover - another user's pid: it exists
        return True
    return True


def watch_for_orphaning(period_s: float = 0.5) -> bool:
    """End this worker process once what started it is gone.

    A pool's or cluster's worker busy with a long task (a training) would otherwise run on
    after its kernel or ``make reproduce`` was stopped.  A daemon thread checks every
    ``period_s`` that the parent is still the one it started under and that the run's root
    process (:data:`ROOT_PID_VAR`, set by :func:`vfilc.book.reproduce.main`) is alive, and
    calls ``os._exit`` otherwise: what the worker finished is stored already (stores are
    written atomically per result), what it was doing is redone by the next run.
    Returns whether it started the watch (once per process).
    """
    global _watching
    if _watching:
        return False
    parent = os.getppid()
    root = int(os.environ.get(ROOT_PID_VAR, "0") or 0)

    def watch() -> None:
        while True:
            time.sleep(period_s)
            if os.getppid() != parent or (root and not _alive(root)):
                os._exit(1)

    threading.Thread(target=watch, name="vfilc-orphan-watch", daemon=True).start()
    _watching = True
    return True


def stop_on_signals() -> None:
    """Turn SIGTERM and SIGHUP into ``KeyboardInterrupt`` in this (main) thread, so that a
    stopped run unwinds like Ctrl-C: pools cancel their queued work, the kernel is shut
    down, a partial chapter is removed; workers then see their parent gone and end
    (:func:`watch_for_orphaning`)."""

    def handler(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt(f"stopped by {signal.Signals(signum).name}")

    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, handler)


class SerialExecutor(Executor):
    """An executor that runs each call inline, inside :meth:`submit`.

    The returned future is already done.  An ``Exception`` is stored on the
    future as a pool would; ``KeyboardInterrupt`` and ``SystemExit`` propagate
    out of :meth:`submit`, so Ctrl-C stops a serial sweep at once.  Profiles
    and tracebacks are those of a plain loop.
    """

    def __init__(self) -> None:
        self._shutdown = False

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future:
        if self._shutdown:
            raise RuntimeError("cannot schedule new futures after shutdown")
        future: Future = Future()
        future.set_running_or_notify_cancel()
        try:
            result = fn(*args, **kwargs)
        except Exception as exc:
            future.set_exception(exc)
        else:
            future.set_result(result)
        return future

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        self._shutdown = True


def pin_worker_threads() -> dict[str, Any]:
    """Cap this process at one BLAS/OpenMP/torch thread; the pool's worker initialiser.

    Sets :data:`THREAD_ENV_VARS` to 1 (read by libraries loaded afterwards),
    limits the already-loaded native pools with threadpoolctl when it is
    installed, and calls ``torch.set_num_threads(1)`` if torch is loaded
    (torch loaded later reads ``OMP_NUM_THREADS``).  Returns what it did.
    """
    from vfilc.core import determinism

    determinism.check()  # a remote worker started without the pins refuses here
    watch_for_orphaning()
    global _limits
    for var in THREAD_ENV_VARS:
        os.environ[var] = "1"
    done: dict[str, Any] = {"env": True, "threadpoolctl": False, "torch": False}
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        pass
    else:
        _limits = threadpool_limits(limits=1)
        done["threadpoolctl"] = True
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(1)
        with contextlib.suppress(RuntimeError):  # refused once inter-op work has started
            torch.set_num_interop_threads(1)
        done["torch"] = True
    return done


def check_address(value: object, name: str = "address") -> str | None:
    """Return ``value`` if it is None (local processes), ``LOCAL_DASK`` or a scheduler address
    (``"tcp://host:port"``, ``"host:port"``)."""
    if value is None or value == LOCAL_DASK:
        return value  # type: ignore[return-value]
    if not isinstance(value, str) or ":" not in value or any(c.isspace() for c in value):
        raise ConfigError(
            f"{name} must be None (local worker processes), {LOCAL_DASK!r} or a Dask "
            f"scheduler address such as 'tcp://127.0.0.1:8786'; got {value!r}"
        )
    return value


@contextlib.contextmanager
def make_executor(
    workers: int = 1,
    address: str | None = None,
    *,
    mp_context: str = "spawn",
) -> Iterator[Executor]:
    """An executor for :func:`run_sweep`, shut down when the ``with`` block ends.

    - ``workers == 1`` and no ``address``: a :class:`SerialExecutor` (in-process);
    - ``workers > 1``: a :class:`~concurrent.futures.ProcessPoolExecutor` of
      ``workers`` processes started with ``mp_context`` (``"spawn"`` or
      ``"forkserver"``), each pinned to one thread by :func:`pin_worker_threads`;
    - ``address="local-dask"``: a ``distributed.LocalCluster`` of ``workers``
      single-threaded worker processes, and the executor of a client on it;
    - any other ``address`` (``"tcp://host:8786"``): the executor of a Dask
      ``Client`` connected to that scheduler (``workers`` is then ignored).

    Dask workers get :func:`pin_worker_threads` too, so they must be able to
    import :mod:`vfilc`.
    """
    workers = check_workers(workers, "workers")
    address = check_address(address, "address")
    if mp_context not in _MP_CONTEXTS:
        raise ConfigError(f"mp_context must be one of {_MP_CONTEXTS}, got {mp_context!r}")

    if address is not None:
        with _dask_executor(workers, address) as executor:
            yield executor
        return
    if workers == 1:
        executor: Executor = SerialExecutor()
        try:
            yield executor
        finally:
            executor.shutdown()
        return

    import multiprocessing

    pool = ProcessPoolExecutor(
        max_workers=workers,
        mp_context=multiprocessing.get_context(mp_context),
        initializer=pin_worker_threads,
    )
    ok = False
    try:
        yield pool
        ok = True
    finally:
        # after an error or Ctrl-C do not start the trials still queued
        pool.shutdown(wait=True, cancel_futures=not ok)


@contextlib.contextmanager
def _dask_executor(workers: int, address: str) -> Iterator[Executor]:
    try:
        from distributed import Client, LocalCluster
    except ImportError as exc:  # pragma: no cover - distributed is in requirements
        raise ConfigError(
            f"address={address!r} needs Dask: pip install dask distributed ({exc})"
        ) from exc
    with contextlib.ExitStack() as stack:
        if address == LOCAL_DASK:
            cluster = stack.enter_context(
                LocalCluster(
                    n_workers=workers,
                    threads_per_worker=1,
                    processes=True,
                    dashboard_address=None,
                )
            )
            client = stack.enter_context(Client(cluster))
        else:
            client = stack.enter_context(Client(address))
        try:
            client.run(pin_worker_threads)
        except Exception as exc:
            raise RuntimeError(
                f"the Dask workers at {address!r} could not run "
                f"vfilc.core.parallel.pin_worker_threads "
                f"({type(exc).__name__}: {exc}); install the project on every worker"
            ) from exc
        # pure=False: a spec retried after a failure is a new task, not a cached error
        executor = client.get_executor(pure=False)
        ok = False
        try:
            yield executor
            ok = True
        finally:
            executor.shutdown(wait=ok)


# --- sweeps ------------------------------------------------------------------


@dataclass(frozen=True)
class TrialFailure:
    """A trial that raised: where it was in the sweep, its spec, what it raised."""

    index: int
    spec: Any
    error: str  #: ``"ExceptionType: message"``
    traceback: str  #: the formatted traceback (the worker's, for a process pool or Dask)


class SweepError(RuntimeError):
    """Some trials of a sweep raised; the others finished (and were stored).

    ``failures`` lists the failed trials; ``results`` is the sweep's result
    list with ``None`` in their places.
    """

    def __init__(self, failures: Sequence[TrialFailure], results: list, store: Store | None):
        self.failures = list(failures)
        self.results = results
        self.store = store
        n, total = len(self.failures), len(results)
        lines = [f"{n} of {total} trials failed:"]
        lines += [f"  [{f.index}] {f.spec!r}: {f.error}" for f in self.failures[:_MAX_LISTED]]
        if n > _MAX_LISTED:
            lines.append(f"  ... and {n - _MAX_LISTED} more (see .failures)")
        if store is not None:
            lines.append(
                f"the {total - n} other trials are stored in {store.path}; "
                "run the sweep again to retry only the failed ones"
            )
        lines.append(f"first failure's traceback:\n{self.failures[0].traceback}")
        super().__init__("\n".join(lines))


def trial_name(spec: Any) -> str:
    """The store name of a trial's result: ``trial-`` and the config key of the spec, or of
    its ``store_key()`` where it has one (a spec that names machine paths keys them by what
    they are, not where they lie: :meth:`vfilc.runs.experiment.TrialSpec.store_key`)."""
    from vfilc.core.cache import config_key

    key = spec.store_key() if callable(getattr(spec, "store_key", None)) else spec
    return f"trial-{config_key(key)}"


def _format_traceback(exc: BaseException) -> str:
    # a process pool chains the worker's traceback as __cause__; Dask rebuilds
    # the worker's frames with tblib; the serial executor keeps the real ones
    return "".join(traceback.format_exception(exc))


class SweepResults(list):
    """The results of :func:`run_sweep` in spec order; ``reused`` of them were loaded from the
    store instead of run, ``ran`` were run now."""

    def __init__(self, results: list, reused: int) -> None:
        super().__init__(results)
        self.reused = int(reused)
        self.ran = len(results) - self.reused


def run_sweep(
    fn: Callable[[Any], Any],
    specs: Sequence[Any],
    *,
    executor: Executor,
    store: Store | None = None,
    progress: bool = True,
) -> SweepResults:
    """Run ``fn(spec)`` for every spec on ``executor``; results in spec order.

    With a ``store``, a spec whose result is already stored (under
    :func:`trial_name`) is loaded instead of run, and every trial is written
    to the store the moment it finishes, so an interrupted sweep loses no
    finished trial.  Results must then be DataFrames (stored as Parquet) or
    JSON data.

    A trial that raises an ``Exception`` is recorded with its spec and
    traceback and the sweep goes on; at the end a :class:`SweepError` lists
    them (finished trials stay stored).  ``KeyboardInterrupt`` cancels the
    trials not yet started and propagates.  ``progress`` shows a tqdm bar over
    trials with an ETA.  For a process pool ``fn`` must be importable
    (defined at module level).  The returned list's ``reused`` counts the results
    loaded from the store, ``ran`` those computed now.
    """
    if not callable(fn):
        raise ConfigError(f"fn must be callable, got {fn!r}")
    if not isinstance(executor, Executor):
        raise ConfigError(f"executor must be a concurrent.futures.Executor, got {executor!r}")
    specs = list(specs)
    if isinstance(executor, ProcessPoolExecutor):
        try:
            pickle.dumps(fn)
        except Exception as exc:
            raise ConfigError(
                f"fn {fn!r} cannot be sent to a process pool ({exc}); define it at module level "
                "in an importable module"
            ) from exc

    results: list = [None] * len(specs)
    names = [trial_name(s) for s in specs] if store is not None else []
    todo = []
    for i in range(len(specs)):
        if store is not None and store.has(names[i]):
            results[i] = store.load(names[i])
        else:
            todo.append(i)

    from tqdm import tqdm

    bar = tqdm(
        total=len(specs),
        initial=len(specs) - len(todo),
        unit="trial",
        desc=getattr(fn, "__name__", "sweep"),
        disable=not progress,
        dynamic_ncols=True,
        mininterval=10.0,  # a few lines, not hundreds, when the bar lands in a notebook
    )
    failures: list[TrialFailure] = []
    done_q: queue.SimpleQueue = queue.SimpleQueue()
    pending: dict[Future, int] = {}

    def finish(fut: Future) -> None:
        i = pending.pop(fut)
        exc = CancelledError("the trial was cancelled") if fut.cancelled() else fut.exception()
        if exc is not None:
            if not isinstance(exc, Exception):  # KeyboardInterrupt, SystemExit in a worker
                raise exc
            failures.append(
                TrialFailure(i, specs[i], f"{type(exc).__name__}: {exc}", _format_traceback(exc))
            )
            bar.set_postfix(failed=len(failures), refresh=False)
        else:
            result = fut.result()
            if store is not None:
                store.save(names[i], result)
            results[i] = result
        bar.update(1)

    def drain(block: bool) -> None:
        while pending:
            try:
                fut = done_q.get(timeout=0.2) if block else done_q.get_nowait()
            except queue.Empty:
                if block:
                    continue
                return
            finish(fut)

    try:
        for i in todo:
            fut = executor.submit(fn, specs[i])
            pending[fut] = i
            fut.add_done_callback(done_q.put)  # runs at once if the future is done
            drain(block=False)  # a serial executor stores each trial as it ends
        drain(block=True)
    except BaseException:
        for fut in pending:
            fut.cancel()
        raise
    finally:
        bar.close()

    if failures:
        failures.sort(key=lambda f: f.index)
        raise SweepError(failures, results, store)
    return SweepResults(results, len(specs) - len(todo))
