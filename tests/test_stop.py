"""A stopped run leaves nothing running and keeps what it finished.

Real chapter runs (``python -m vfilc.book.reproduce notebook``, ``ci`` profile, two worker
processes) are stopped half-way: the run, its kernel and the kernel's worker pool must all
end, the partial chapter must be removed, and what finished before the signal must stay
stored.  The demonstrations' tasks are short, so a pool worker would also end soon by
itself; the trainings' tasks last minutes, and there only the workers' watch on their
parent (``vfilc.core.parallel.watch_for_orphaning``) ends them at once.
"""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

from vfilc.book.reproduce import CHAPTERS
from vfilc.core.config import ROOT

pytestmark = pytest.mark.slow


def _tree(proc: psutil.Process) -> list[psutil.Process]:
    try:
        return [proc, *proc.children(recursive=True)]
    except psutil.NoSuchProcess:
        return []


def _start(notebook: str, env: dict[str, str]) -> subprocess.Popen:
    """``python -m vfilc.book.reproduce notebook`` of one chapter, ci profile, two workers."""
    return subprocess.Popen(
        [
            sys.executable,
            "-m",
            "vfilc.book.reproduce",
            "notebook",
            f"notebooks/{notebook}.ipynb",
            "--profile",
            "ci",
            "--workers",
            "2",
        ],  # fmt: skip
        cwd=ROOT,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )


def _still_running(seen: dict[int, psutil.Process], within_s: float) -> list[psutil.Process]:
    """The processes of ``seen`` still alive after waiting up to ``within_s`` for them."""
    end = time.monotonic() + within_s
    alive = [p for p in seen.values() if p.is_running() and p.status() != "zombie"]
    while alive and time.monotonic() < end:
        time.sleep(0.5)
        alive = [p for p in alive if p.is_running() and p.status() != "zombie"]
    return alive


def _kill(run: subprocess.Popen, seen: dict[int, psutil.Process]) -> None:
    for p in seen.values():
        if p.is_running():
            p.kill()
    if run.poll() is None:
        os.killpg(run.pid, signal.SIGKILL)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP])
def test_a_signalled_run_ends_every_process_and_keeps_what_finished(tmp_path, sig):
    data = tmp_path / "data"
    env = {**os.environ, "VFILC_DATA": str(data)}
    env.pop("VFILC_ROOT_PID", None)
    run = _start("03_demonstrations", env)
    root = psutil.Process(run.pid)
    stored: list[Path] = []
    seen: dict[int, psutil.Process] = {}
    deadline = time.monotonic() + 240
    try:
        # wait until the kernel's pool works and at least one demonstration is stored
        while time.monotonic() < deadline and run.poll() is None:
            for p in _tree(root):
                seen.setdefault(p.pid, p)
            stored = list((data / "demos").glob("*/*.parquet"))
            if len(seen) >= 4 and any(p.name != "index.parquet" for p in stored):
                break
            time.sleep(0.5)
        assert run.poll() is None, "the run ended before it could be stopped"
        assert len(seen) >= 4, f"expected run, kernel and two workers, saw {len(seen)}"
        before = {p.name for p in stored}
        run.send_signal(sig)
        run.wait(timeout=60)
        alive = _still_running(seen, within_s=20)
        assert not alive, f"left running: {[(p.pid, p.name()) for p in alive]}"
        assert run.returncode != 0
        assert not (CHAPTERS / ".03_demonstrations.partial.ipynb").exists()
        after = {p.name for p in (data / "demos").glob("*/*.parquet")}
        assert before <= after, "a demonstration finished before the signal was lost"
    finally:
        _kill(run, seen)


def test_a_killed_run_leaves_no_trainer_running(tmp_path):
    """SIGKILL to the run while two workers train (no handler can run: the kernel notices
    its parent gone and exits by itself, as under ``timeout``'s second signal or an OOM
    kill): every trainer still ends within seconds, not when its training would have
    finished, and the demonstrations are kept for the rerun."""
    data = tmp_path / "data"
    env = {**os.environ, "VFILC_DATA": str(data)}
    env.pop("VFILC_ROOT_PID", None)
    subprocess.run(
        [sys.executable, "-m", "vfilc.runs.demos", "--task", "all", "--profile", "ci",
         "--workers", "2"],  # fmt: skip
        cwd=ROOT, env=env, check=True, capture_output=True, timeout=600,
    )  # fmt: skip
    run = _start("05_learning", env)
    root = psutil.Process(run.pid)
    seen: dict[int, psutil.Process] = {}
    busy = 0
    try:
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and run.poll() is None and busy < 6:
            tree = _tree(root)
            for p in tree:
                seen.setdefault(p.pid, p)
            # two pool workers (grandchildren) at work: the trainings have started
            workers = [seen[p.pid] for p in tree[1:] if p.ppid() != run.pid]
            working = [p for p in workers if p.cpu_percent(interval=None) > 20]
            busy = busy + 1 if len(working) >= 2 else 0
            time.sleep(0.5)
        assert run.poll() is None and busy >= 6, "the trainings never got under way"
        run.send_signal(signal.SIGKILL)
        run.wait(timeout=60)
        alive = _still_running(seen, within_s=15)
        assert not alive, f"left running: {[(p.pid, p.name()) for p in alive]}"
        assert len(list((data / "demos").glob("*/*.parquet"))) > 3  # kept for the rerun
    finally:
        _kill(run, seen)
