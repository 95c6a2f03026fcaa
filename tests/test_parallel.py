"""Sweeps through the serial executor, a process pool and a local Dask cluster."""

from __future__ import annotations

import functools
import os
import sys
from concurrent.futures import Executor, ProcessPoolExecutor
from pathlib import Path

import pandas as pd
import pytest

from vfilc.core.cache import Store
from vfilc.core.config import ConfigError
from vfilc.core.parallel import (
    LOCAL_DASK,
    SerialExecutor,
    SweepError,
    make_executor,
    run_sweep,
    trial_name,
)
from vfilc.ilc.sweeps import toy_specs, toy_trial
from vfilc.ilc.toyplant import SaturatingPlant, toy_sweep

F_CMDS = (0.6, 1.4)
GAINS = ("basic", "large_kd")
N_TRIALS = 2
N_ITER = 4


@pytest.fixture(scope="module")
def specs() -> list[dict]:
    out = toy_specs(F_CMDS, GAINS, N_TRIALS, N_ITER, seed=3)
    # the first trial is made slow (CPU work that does not change its rows), so a
    # pool finishes later specs first and the result order is really tested
    out[0]["steps_per_iteration"] = 60_000
    return out


@pytest.fixture(scope="module")
def reference() -> pd.DataFrame:
    return toy_sweep(SaturatingPlant(), F_CMDS, GAINS, N_TRIALS, N_ITER, seed=3)


def counting_trial(spec: dict, marker_dir: Path, interrupt_on: dict | None = None) -> pd.DataFrame:
    """toy_trial that leaves a marker per computed trial, and fakes a Ctrl-C on one spec."""
    if spec == interrupt_on:
        raise KeyboardInterrupt
    (marker_dir / trial_name(spec)).touch()
    return toy_trial(spec)


def bad_spec() -> dict:
    spec = toy_specs((0.6,), ("basic",), 1, 1)[0]
    spec["n_iterations"] = 0  # refused by run_ilc inside the trial
    return spec


# --- the three executors agree ----------------------------------------------


@pytest.mark.parametrize("kind", ["serial", "process", "dask"])
def test_executors_give_the_same_table(kind, specs, reference, monkeypatch):
    kw = {"serial": {}, "process": {"workers": 2}, "dask": {"workers": 2, "address": LOCAL_DASK}}
    # a worker must run one BLAS thread even if the parent asks for more
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "7")
    with make_executor(**kw[kind]) as executor:
        assert isinstance(executor, Executor)
        results = run_sweep(toy_trial, specs, executor=executor, progress=False)
        table = pd.concat(results, ignore_index=True)
        pd.testing.assert_frame_equal(table, reference)
        assert [(r["f_cmd"][0], r["gain_set"][0], r["trial"][0]) for r in results] == [
            (s["f_cmd"], s["gain_set"], s["trial"]) for s in specs
        ]

        # a trial that raises is reported with its spec and the worker's traceback
        broken = [specs[1], bad_spec(), specs[2]]
        with pytest.raises(SweepError) as info:
            run_sweep(toy_trial, broken, executor=executor, progress=False)
        (failure,) = info.value.failures
        assert failure.index == 1 and failure.spec == broken[1]
        assert failure.error.startswith("ConfigError: n_iterations")
        assert "check_positive_int" in failure.traceback
        assert info.value.results[1] is None
        pd.testing.assert_frame_equal(info.value.results[0], results[1])
        pd.testing.assert_frame_equal(info.value.results[2], results[2])

        if kind == "process":
            assert isinstance(executor, ProcessPoolExecutor)
            assert executor.submit(os.getenv, "OPENBLAS_NUM_THREADS").result() == "1"
            from threadpoolctl import threadpool_info

            pools = executor.submit(threadpool_info).result()
            assert all(p["num_threads"] == 1 for p in pools)
            with pytest.raises(ConfigError, match="module level"):
                run_sweep(lambda s: s, specs, executor=executor, progress=False)
        if kind == "dask":
            assert executor.submit(os.getenv, "OPENBLAS_NUM_THREADS").result() == "1"


# --- executors ---------------------------------------------------------------


def test_serial_executor_runs_inline():
    calls = []
    ex = SerialExecutor()
    fut = ex.submit(calls.append, 1)
    assert fut.done() and calls == [1] and fut.result() is None
    fut = ex.submit(int, "x")
    assert isinstance(fut.exception(), ValueError)
    with pytest.raises(KeyboardInterrupt):
        ex.submit(counting_trial, {"trial": 0}, Path("."), interrupt_on={"trial": 0})
    ex.shutdown()
    with pytest.raises(RuntimeError, match="shutdown"):
        ex.submit(int, "1")


def test_make_executor_serial_by_default():
    with make_executor() as ex:
        assert isinstance(ex, SerialExecutor)


@pytest.mark.parametrize("workers", [0, -1, 1.5, True, "2", None])
def test_workers_refused(workers):
    with pytest.raises(ConfigError, match="workers"):
        with make_executor(workers):
            pass


@pytest.mark.parametrize("address", [8786, "", "  ", b"tcp://x", "tcp://a b:1", "nowhere"])
def test_address_refused(address):
    with pytest.raises(ConfigError, match="address"):
        with make_executor(2, address):
            pass


def test_mp_context_refused():
    with pytest.raises(ConfigError, match="mp_context"):
        with make_executor(2, mp_context="fork"):
            pass


def test_run_sweep_refuses_bad_arguments(specs):
    with pytest.raises(ConfigError, match="executor"):
        run_sweep(toy_trial, specs, executor=None, progress=False)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="callable"):
        run_sweep(None, specs, executor=SerialExecutor(), progress=False)  # type: ignore[arg-type]


def test_progress_bar_counts_trials(specs, capsys):
    run_sweep(toy_trial, specs[1:4], executor=SerialExecutor(), progress=True)
    err = capsys.readouterr().err
    assert "3/3" in err and "trial" in err


# --- stores: resume, interruption, failures ------------------------------------


def _store(tmp_path: Path) -> Store:
    return Store.for_config(tmp_path / "data", "toy_sweep", {"sweep": "toy"}, ["vfilc.ilc.sweeps"])


def _markers(path: Path) -> set[str]:
    return {p.name for p in path.iterdir()}


def test_interrupted_sweep_resumes(tmp_path, specs, reference):
    specs = [dict(s, steps_per_iteration=0) for s in specs]
    store = _store(tmp_path)
    first, second = tmp_path / "first", tmp_path / "second"
    first.mkdir()
    second.mkdir()
    names = [trial_name(s) for s in specs]

    # Ctrl-C during the third trial: the two finished ones are already stored
    interrupted = functools.partial(counting_trial, marker_dir=first, interrupt_on=specs[2])
    with pytest.raises(KeyboardInterrupt):
        run_sweep(interrupted, specs, executor=SerialExecutor(), store=store, progress=False)
    assert _markers(first) == set(names[:2])
    assert store.names() == sorted(names[:2])

    # the resumed sweep computes only what is missing and gives the same table
    resumed = functools.partial(counting_trial, marker_dir=second)
    with make_executor() as ex:
        results = run_sweep(resumed, specs, executor=ex, store=store, progress=False)
    assert _markers(second) == set(names) - _markers(first)
    pd.testing.assert_frame_equal(pd.concat(results, ignore_index=True), reference)
    assert store.names() == sorted(names)

    # a third run computes nothing
    third = tmp_path / "third"
    third.mkdir()
    again = run_sweep(
        functools.partial(counting_trial, marker_dir=third),
        specs,
        executor=SerialExecutor(),
        store=store,
        progress=False,
    )
    assert _markers(third) == set()
    pd.testing.assert_frame_equal(pd.concat(again, ignore_index=True), reference)


def test_subset_then_full_sweep(tmp_path, specs, reference):
    specs = [dict(s, steps_per_iteration=0) for s in specs]
    store = _store(tmp_path)
    marks = tmp_path / "m"
    marks.mkdir()
    fn = functools.partial(counting_trial, marker_dir=marks)
    first = run_sweep(fn, specs[:3], executor=SerialExecutor(), store=store, progress=False)
    assert len(_markers(marks)) == 3
    assert (first.ran, first.reused) == (3, 0)
    results = run_sweep(fn, specs, executor=SerialExecutor(), store=store, progress=False)
    assert len(_markers(marks)) == len(specs)  # each trial computed exactly once
    assert (results.ran, results.reused) == (len(specs) - 3, 3)  # the cache hits are counted
    pd.testing.assert_frame_equal(pd.concat(results, ignore_index=True), reference)


def test_failed_trial_reported_and_others_stored(tmp_path, specs):
    specs = [dict(s, steps_per_iteration=0) for s in specs[:3]]
    store = _store(tmp_path)
    sweep = [specs[0], bad_spec(), specs[1], specs[2]]
    with pytest.raises(SweepError) as info:
        run_sweep(toy_trial, sweep, executor=SerialExecutor(), store=store, progress=False)
    err = info.value
    assert [f.index for f in err.failures] == [1]
    assert "1 of 4 trials failed" in str(err) and repr(sweep[1]) in str(err)
    assert str(store.path) in str(err)
    assert store.names() == sorted(trial_name(s) for s in specs)
    assert not store.has(trial_name(sweep[1]))

    # fixing the spec and rerunning computes only that trial
    marks = tmp_path / "m"
    marks.mkdir()
    fixed = dict(sweep[1], n_iterations=2)
    sweep[1] = fixed
    fn = functools.partial(counting_trial, marker_dir=marks)
    run_sweep(fn, sweep, executor=SerialExecutor(), store=store, progress=False)
    assert _markers(marks) == {trial_name(fixed)}


def test_json_results_are_stored(tmp_path):
    store = _store(tmp_path)
    specs = [{"x": 1}, {"x": 2}]
    out = run_sweep(_double, specs, executor=SerialExecutor(), store=store, progress=False)
    assert out == [{"y": 2}, {"y": 4}]
    again = run_sweep(_boom, specs, executor=SerialExecutor(), store=store, progress=False)
    assert again == out


def _double(spec: dict) -> dict:
    return {"y": 2 * spec["x"]}


def _boom(spec: dict) -> dict:
    raise AssertionError("must not be called: the results are stored")


def test_pin_worker_threads_without_threadpoolctl(monkeypatch):
    import types

    import vfilc.core.parallel as par

    calls = []
    fake_torch = types.SimpleNamespace(
        set_num_threads=lambda n: calls.append(("intra", n)),
        set_num_interop_threads=lambda n: calls.append(("inter", n)),
    )
    for var in par.THREAD_ENV_VARS:
        monkeypatch.setenv(var, "8")
    monkeypatch.setitem(sys.modules, "threadpoolctl", None)  # import fails
    monkeypatch.setitem(sys.modules, "torch", fake_torch)
    monkeypatch.setattr(par, "_limits", None)
    # the stand-in torch is not one the pin check can read (that check has tests of its own)
    from vfilc.core import determinism

    monkeypatch.setattr(determinism, "check", lambda: None)
    done = par.pin_worker_threads()
    assert done == {"env": True, "threadpoolctl": False, "torch": True}
    assert all(os.environ[v] == "1" for v in par.THREAD_ENV_VARS)
    assert calls == [("intra", 1), ("inter", 1)]


# --- real trials: the same table and trajectories on every executor ----------


@pytest.fixture(scope="module")
def tiny_model(tmp_path_factory) -> str:
    """A small untrained LSTM saved as a model file: it drives the real follower somewhere
    deterministic, which is all the executors must agree on."""
    import numpy as np
    import torch

    from vfilc.learning.model import N_INPUTS, N_OUTPUTS, Normalizer, VFILCNet, save_model

    torch.manual_seed(5)
    net = VFILCNet(hidden=16, num_layers=1)
    in_norm = Normalizer(np.zeros(N_INPUTS), np.ones(N_INPUTS))
    out_norm = Normalizer(np.zeros(N_OUTPUTS), np.full(N_OUTPUTS, 0.2))
    path = tmp_path_factory.mktemp("model") / "tiny.pt"
    save_model(path, net, in_norm, out_norm, {"task": "mixing"})
    return str(path)


@pytest.mark.slow
def test_real_trials_agree_on_every_executor(tmp_path, tiny_model):
    from vfilc.runs.experiment import TrialSpec, run_trial

    def specs(kind: str) -> list:
        out_dir = tmp_path / kind
        return [
            TrialSpec(
                task="mixing",
                method=method,
                condition="salt",
                f_cmd=f,
                gain_set="basic",
                trial=trial,
                n_iterations=2,
                max_retries=1,
                model_path=tiny_model,
                seed=11 + trial,
                trajectory_dir=str(out_dir),
                episode_s=0.6,
            )
            for method, f, trial in (("vfilc", 0.5, 0), ("vfilc", 1.0, 1), ("non_vfil", 1.0, 0))
        ]

    kw = {"serial": {}, "process": {"workers": 2}, "dask": {"workers": 2, "address": LOCAL_DASK}}
    tables, trajectories = {}, {}
    for kind, options in kw.items():
        with make_executor(**options) as executor:
            tables[kind] = pd.concat(
                run_sweep(run_trial, specs(kind), executor=executor, progress=False),
                ignore_index=True,
            )
        trajectories[kind] = {
            p.name: pd.read_parquet(p) for p in sorted((tmp_path / kind).glob("*.parquet"))
        }
    reference = tables["serial"]
    assert len(reference) >= 3 and reference.seed.nunique() >= 3
    assert len(trajectories["serial"]) == 6  # a trajectory and a step-time file per trial
    moved = trajectories["serial"][specs("serial")[0].name + ".parquet"]
    assert moved.filter(like="follower_j2_q").std().iloc[0] > 1e-4  # the arm really moved
    for kind in ("process", "dask"):
        pd.testing.assert_frame_equal(tables[kind], reference)
        assert trajectories[kind].keys() == trajectories["serial"].keys()
        for name, frame in trajectories[kind].items():
            pd.testing.assert_frame_equal(frame, trajectories["serial"][name])


@pytest.mark.parametrize("workers", [1, 2])
def test_sweep_killed_with_sigkill_resumes(tmp_path, reference, workers):
    """kill -9 half-way through a sweep, rerun it: the table equals the uninterrupted one, the
    finished trials are not run again, none is missing and none is there twice."""
    import signal
    import subprocess
    import time

    sys.path.insert(0, str(Path(__file__).parent))
    import sigkill_sweep as sk

    first, second = tmp_path / "first", tmp_path / "second"
    first.mkdir()
    second.mkdir()
    store = sk.store(tmp_path)
    script = Path(__file__).with_name("sigkill_sweep.py")
    proc = subprocess.Popen(
        [sys.executable, str(script), str(tmp_path), str(first), str(workers)],
        start_new_session=True,
    )
    deadline = time.monotonic() + 120
    while len(store.names()) < len(sk.SPECS) // 2 and time.monotonic() < deadline:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)  # the sweep and its worker processes, no clean-up
    proc.wait(timeout=30)
    done = set(store.names())
    names = [trial_name(s) for s in sk.SPECS]
    assert len(sk.SPECS) // 2 <= len(done) < len(names), "not killed half-way"

    fn = functools.partial(sk.slow_trial, marker_dir=str(second), delay=0.0)
    with make_executor(workers=workers) as ex:
        results = run_sweep(fn, sk.SPECS, executor=ex, store=store, progress=False)
    assert _markers(second) == set(names) - done  # only what was not stored ran again
    assert store.names() == sorted(names)  # every trial once
    table = pd.concat(results, ignore_index=True)
    assert not table.duplicated().any()
    pd.testing.assert_frame_equal(table, reference)
