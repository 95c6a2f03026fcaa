"""The demonstrations: the simulated operator teaching each task through bilateral control.

*Setup of the Wiping/Mixing/Shaking Task*: wiping 18 demonstrations (two heights × 0.4, 0.6,
0.8 Hz × 3), mixing 9 (0.4, 0.5, 0.6 Hz × 3, salt only), shaking 9 (0.8, 1.0, 1.2 Hz × 3,
10 mL), each timed by a metronome.  One demonstration is one run of the task scene
(:func:`vfilc.sim.tasks.make_task`, ``demo`` mode) under four-channel bilateral control, the
operator (:func:`vfilc.sim.operator.make_operator`) following the task's phase trajectory.

Each is stored at 500 Hz as ``data/demos/<task>/<demo_id>.parquet``: ``t`` (s), ``phase``,
then for each side (``leader``, ``follower``) and learned joint (``j1 j2 j4 j5 j6 j7 grip``)
``<side>_<joint>_q`` (encoder angle, rad), ``_dq`` (pseudo-differentiated velocity, rad/s)
and ``_tau`` (RFOB reaction torque, N·m), as the controller sees them, then the task's
metric columns (:data:`vfilc.sim.tasks.METRICS`).  ``index.parquet`` and ``index.csv`` list the
demonstrations (id, commanded frequency, condition, seed, measured frequency, success, ...)
and ``manifest.json`` the configuration and code hashes they were produced with.  Files
from another configuration or code are regenerated, never reused; each file is written
atomically, so an interrupted generation keeps what it finished and resumes from there.

``python -m vfilc.runs.demos --task wiping --profile ci`` generates one task from the shell.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime as dt
import hashlib
import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import mujoco
import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from vfilc.core import config, determinism
from vfilc.core.cache import atomic_write, stage_code_key
from vfilc.core.config import (
    CONTROL_HZ,
    DATA_DIR,
    DEMO_FREQ_RTOL,
    HELD_OUT_PER_SETTING,
    HELD_OUT_SEED0,
    LEARNED_JOINTS,
    MAX_SHAKING_DEMO_S,
    OPERATOR_GRIP_SCALE,
    TASKS,
    ConfigError,
    Profile,
    check_duration,
    check_frequency,
    check_profile,
    check_seed,
    check_task,
)
from vfilc.sim.control import SIM_PARAMS, BilateralController
from vfilc.sim.loop import bilateral_episode
from vfilc.sim.operator import Operator, make_operator
from vfilc.sim.tasks import METRICS, TaskEnv, TaskTrajectory, check_condition, make_task

__all__ = [
    "SIDES",
    "SIGNALS",
    "SCHEMA_VERSION",
    "DemoSpec",
    "DemoRun",
    "demo_columns",
    "signal_columns",
    "demo_plan",
    "demo_duration",
    "task_operator",
    "run_demo",
    "record_demo",
    "phase_snapshots",
    "generate_demos",
    "held_out_dir",
    "envelope_run",
    "video_demo",
    "states_file",
    "load_demo",
    "load_index",
    "config_hash",
    "code_hash",
    "main",
]

SIDES: tuple[str, ...] = ("leader", "follower")
#: angle, velocity and torque response, as the controller sees them
SIGNALS: tuple[str, ...] = ("q", "dq", "tau")
#: bump when the file layout changes (part of the configuration hash)
SCHEMA_VERSION: int = 1
_META_KEY = b"vfilc"
_N = len(LEARNED_JOINTS)


def signal_columns() -> list[str]:
    """``<side>_<joint>_<q|dq|tau>`` for both sides and the seven learned joints."""
    return [f"{s}_{j}_{k}" for s in SIDES for j in LEARNED_JOINTS for k in SIGNALS]


def demo_columns(task: str) -> list[str]:
    """Every column of a demonstration file of ``task``, in order."""
    check_task(task)
    return ["t", "phase", *signal_columns(), *METRICS[task]]


@dataclasses.dataclass(frozen=True)
class DemoSpec:
    """One planned demonstration of the protocol."""

    demo_id: str
    task: str
    condition: str
    frequency: float
    rep: int
    seed: int
    duration_s: float


def demo_duration(task: str, profile: str | Profile) -> float:
    """Length of one demonstration (s): the profile's ``demo_s``, shaking capped at 100 s."""
    check_task(task)
    prof = check_profile(profile)
    d = float(prof.demo_s)
    if not (math.isfinite(d) and d > 0.0):
        raise ConfigError(f"profile {prof.name}: demo_s must be > 0 s, got {prof.demo_s!r}")
    return min(d, MAX_SHAKING_DEMO_S) if task == "shaking" else d


def demo_plan(task: str, profile: str | Profile, *, held_out: bool = False) -> list[DemoSpec]:
    """The paper's protocol for ``task``: conditions × metronome frequencies × repetitions.

    Demonstration k (in this order) is given operator seed k.  With ``held_out``, the
    demonstrations no model trains on, for the learning chapter's held-out loss:
    ``config.HELD_OUT_PER_SETTING`` per setting, ids ``..._h<rep>``, operator seeds from
    ``config.HELD_OUT_SEED0`` on (past every planned one).
    """
    if not isinstance(held_out, bool):
        raise ConfigError(f"held_out must be True or False, got {held_out!r}")
    spec = check_task(task)
    duration = demo_duration(task, profile)
    if held_out:
        reps, tag, k = HELD_OUT_PER_SETTING, "h", HELD_OUT_SEED0
    else:
        reps, tag, k = spec.demos_per_setting, "r", 0
    out = []
    for cond in spec.demo_conditions:
        for f in spec.demo_freqs:
            for rep in range(reps):
                demo_id = f"{task}_{cond}_f{f:.2f}_{tag}{rep}"
                out.append(DemoSpec(demo_id, task, cond, float(f), rep, k, duration))
                k += 1
    return out


@dataclasses.dataclass
class DemoRun:
    """What one demonstration produced, before it is written."""

    frame: pd.DataFrame
    summary: dict[str, object]
    env: TaskEnv
    controller: BilateralController
    states: object = None  #: a vfilc.sim.rollout.Rollout when the states were recorded


def task_operator(frequency: float, seed: int, trajectory: TaskTrajectory) -> Operator:
    """The seeded operator of :func:`vfilc.sim.operator.make_operator` on a task trajectory, with
    the gripper squeezed ``OPERATOR_GRIP_SCALE`` times stiffer (damping by its root)."""
    op = make_operator(frequency, seed, trajectory=trajectory, params=SIM_PARAMS)
    k, b = list(op.stiffness), list(op.damping)
    k[-1] *= OPERATOR_GRIP_SCALE
    b[-1] *= math.sqrt(OPERATOR_GRIP_SCALE)
    return dataclasses.replace(op, stiffness=tuple(k), damping=tuple(b))


def run_demo(
    task: str,
    condition: str,
    frequency: float,
    seed: int,
    duration_s: float,
    *,
    amplitude: float = 1.0,
    object_offset: Sequence[float] = (0.0, 0.0, 0.0),
    on_tick: Callable[[TaskEnv, float, str], None] | None = None,
    record_states: bool = False,
) -> DemoRun:
    """Run one demonstration and return its table and summary (nothing is written).

    The operator of ``seed`` follows the task's phase trajectory at metronome
    ``frequency``; ``amplitude`` scales its periodic motion and ``object_offset`` moves the
    task objects (both for failure tests).  ``on_tick(env, t, phase)`` is called after
    every control tick (e.g. to render); ``record_states`` keeps the scene's states at the
    videos' frame rate (``DemoRun.states``).  Every argument is checked before the run.
    """
    determinism.check()
    check_task(task)
    check_condition(task, condition)
    f = check_frequency(frequency)
    seed = check_seed(seed)
    duration = check_duration(duration_s)
    env = make_task(task, condition, mode="demo", seed=seed)
    env.reset(seed, object_offset=object_offset)
    traj = env.operator_trajectory(f, seed, amplitude=amplitude)
    op = task_operator(f, seed, traj)
    n_steps = int(round(duration * CONTROL_HZ))
    names = METRICS[task]
    tick = None
    if on_tick is not None:

        def tick(env_: TaskEnv, t: float) -> None:
            on_tick(env_, t, traj.phase(t))

    every = CONTROL_HZ // config.VIDEO_FPS if record_states else 0
    ep = bilateral_episode(
        env, op, n_steps, SIM_PARAMS, metric_names=names, on_tick=tick, record_every=every
    )
    ctrl, times, sig, met = ep.controller, ep.times, ep.signals, ep.metrics
    failure, failure_t = ep.failure, ep.failure_t
    phases = _phase_names(traj, times)
    frame = pd.DataFrame(sig, columns=signal_columns())
    frame.insert(0, "phase", pd.Series(phases, dtype=object))
    frame.insert(0, "t", times)
    for i, n in enumerate(names):
        frame[n] = met[:, i]
    theta_f_trace = sig[:, 21:42:3]
    verdict = env.final_failure(times, theta_f_trace, ctrl.monitor)
    # f_res over the periodic phase, once the amplitude ramp is over
    fm = env.measure(times, theta_f_trace, traj.periodic_start + 1.0)
    summary: dict[str, object] = {
        "task": task,
        "condition": condition,
        "frequency_hz": f,
        "seed": seed,
        "duration_s": duration,
        "periodic_start_s": traj.periodic_start,
        "measured_hz": fm.f,
        "n_peaks": fm.n_peaks,
        "failure": failure or verdict,
        "failure_t": failure_t,
        "speed_limit": ctrl.monitor.speed_limit,
        "peak_speed": float(np.abs(sig[:, 1::3]).max()),
    }
    summary.update(_task_summary(task, frame, traj.phases[-1].name))
    states = None
    if ep.states is not None:
        from vfilc.sim.rollout import Rollout

        times = np.arange(len(ep.states)) / config.VIDEO_FPS
        measured = float(fm.f) if math.isfinite(fm.f) else None
        meta = {"task": task, "condition": condition, "frequency_hz": f, "seed": seed,
                "measured_hz": measured}  # fmt: skip
        states = Rollout.from_model(env.model, times, ep.states, fps=config.VIDEO_FPS, meta=meta)
    return DemoRun(frame, summary, env, ctrl, states)


def envelope_run(
    task: str, condition: str, frequency: float, seed: int = 0, duration_s: float = 15.0
) -> tuple[pd.DataFrame, dict[str, object]]:
    """Where the follower's servos run against their torque-speed envelope in a
    demonstration of ``task`` at metronome ``frequency``: one row per control tick and
    learned joint (``t``, ``phase``, ``joint``, true speed ``omega``, delivered torque
    ``tau``, the envelope's ``lo``/``hi`` at that speed and ``at_envelope``: the servo
    delivered its bound, less than commanded); and the demonstration's summary."""
    from vfilc.sim.robot import servo_envelope

    rows: list[tuple] = []

    def probe(env: TaskEnv, t: float, phase: str) -> None:
        fol = env.scene.follower
        d = env.data
        w = d.qvel[list(fol.dof)]
        tau = d.ctrl[list(fol.actuator)]
        rows.append((t, phase, w.copy(), tau.copy()))

    run = run_demo(task, condition, frequency, seed, duration_s, on_tick=probe)
    n = len(rows)
    t = np.repeat([r[0] for r in rows], _N)
    phase = np.repeat([r[1] for r in rows], _N)
    w = np.concatenate([r[2] for r in rows])
    tau = np.concatenate([r[3] for r in rows])
    joint = np.tile(np.array(LEARNED_JOINTS), n)
    lo, hi = servo_envelope(w.reshape(n, _N))
    lo, hi = lo.ravel(), hi.ravel()
    frame = pd.DataFrame(
        {"t": t, "phase": phase, "joint": joint, "omega": w, "tau": tau, "lo": lo, "hi": hi}
    )
    tol = 1e-9
    frame["at_envelope"] = (tau >= hi - tol) | (tau <= lo + tol)
    return frame, run.summary


def _phase_names(traj: TaskTrajectory, times: np.ndarray) -> list[str]:
    """The operator's phase at every time of ``times``."""
    ends = np.array([p.end for p in traj.phases])
    names = [p.name for p in traj.phases]
    idx = np.minimum(np.searchsorted(ends, times, side="right"), len(names) - 1)
    return [names[i] for i in idx]


def _task_summary(task: str, frame: pd.DataFrame, work_phase: str) -> dict[str, float]:
    work = frame[frame["phase"] == work_phase]
    if task == "wiping":
        return {"mean_contact_force_n": float(work["contact_force_n"].mean())}
    if task == "mixing":
        return {
            "spilled_g": float(frame["spilled_g"].iloc[-1]),
            "remaining_g": float(frame["remaining_g"].iloc[-1]),
            "mean_grain_force_n": float(work["grain_force_n"].mean()),
        }
    return {
        "held_through_shaking": float(work["grasped"].min()) if len(work) else 0.0,
        "rms_water_load_nm": float(np.sqrt(np.mean(work["water_load_nm"] ** 2))),
    }


def record_demo(
    task: str, condition: str, frequency: float, seed: int, duration_s: float
) -> pd.DataFrame:
    """One demonstration as a table at 500 Hz (columns: :func:`demo_columns`).

    ``frame.attrs`` holds the summary: measured frequency, failure, task figures.
    """
    run = run_demo(task, condition, frequency, seed, duration_s)
    run.frame.attrs.update(run.summary)
    return run.frame


def phase_snapshots(
    task: str,
    condition: str,
    frequency: float,
    seed: int = 0,
    *,
    width: int = 320,
    height: int = 320,
    periodic_s: float = 1.5,
) -> list[tuple[str, float, np.ndarray]]:
    """Pictures of one demonstration's phases, like the paper's procedure figures.

    Renders (offscreen; set ``MUJOCO_GL=egl`` before importing mujoco on a machine without
    a display) the initial state, the end of every prelude phase and ``periodic_s`` into
    the periodic motion, with the task's camera.  Returns ``(phase, time, RGB image)``.
    """
    check_task(task)
    check_condition(task, condition)
    f = check_frequency(frequency)
    probe = make_task(task, condition, mode="autonomous", seed=check_seed(seed))
    traj = probe.operator_trajectory(f, seed)
    ticks = {0: "initial state"}
    for p in traj.phases[:-1]:
        ticks[int(round(p.end * CONTROL_HZ)) - 1] = p.name
    ticks[int(round((traj.periodic_start + periodic_s) * CONTROL_HZ))] = traj.phases[-1].name
    last = max(ticks)
    renderer: list[mujoco.Renderer] = []
    shots: list[tuple[str, float, np.ndarray]] = []

    def grab(env: TaskEnv, t: float, phase: str) -> None:
        k = int(round(t * CONTROL_HZ))
        if k in ticks:
            if not renderer:
                renderer.append(mujoco.Renderer(env.model, height, width))
            renderer[0].update_scene(env.data, env.camera())
            shots.append((ticks[k], t, renderer[0].render().copy()))

    try:
        run_demo(task, condition, f, seed, (last + 2) / CONTROL_HZ, on_tick=grab)
    finally:
        if renderer:
            renderer[0].close()
    return shots


# --- storage ------------------------------------------------------------------------------


def _sha(parts: Sequence[bytes]) -> str:
    h = hashlib.sha256()
    for p in parts:
        h.update(len(p).to_bytes(8, "little"))
        h.update(p)
    return h.hexdigest()


def code_hash() -> str:
    """The key of the sources a demonstration depends on: the core, ILC-measure and
    simulation layers, this module and the assets (:func:`vfilc.core.cache.stage_code_key`)."""
    return stage_code_key("demos")


def _jsonable(v: object) -> object:
    if dataclasses.is_dataclass(v) and not isinstance(v, type):
        return {k: _jsonable(x) for k, x in dataclasses.asdict(v).items()}
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_jsonable(x) for x in v]
    if isinstance(v, float | int | str | bool) or v is None:
        return v
    return repr(v)


def config_hash(task: str, profile: str | Profile) -> str:
    """SHA-256 of the configuration of ``task``'s demonstrations: the protocol (with the
    demonstration length), every constant of :mod:`vfilc.core.config` but the profiles (task
    specs, robot, tasks), the control parameters and the file layout's version."""
    check_task(task)
    consts = {
        k: _jsonable(v)
        for k, v in sorted(vars(config).items())
        if k.isupper() and k not in ("ROOT", "DATA_DIR", "PROFILES")  # plan has the length
    }
    blob = {
        "schema": SCHEMA_VERSION,
        "plan": [_jsonable(s) for s in demo_plan(task, profile)],
        "config": consts,
        "control": _jsonable(SIM_PARAMS),
    }
    return _sha([json.dumps(blob, sort_keys=True).encode()])


def _atomic_write_bytes(path: Path, payload: bytes) -> None:
    atomic_write(path, lambda fh: fh.write(payload))


def _write_parquet(path: Path, frame: pd.DataFrame, meta: dict[str, object]) -> None:
    table = pa.Table.from_pandas(frame, preserve_index=False)
    schema_meta = dict(table.schema.metadata or {})
    schema_meta[_META_KEY] = json.dumps(_jsonable(meta), sort_keys=True).encode()
    table = table.replace_schema_metadata(schema_meta)
    atomic_write(path, lambda fh: pq.write_table(table, fh))


def _read_meta(path: Path) -> dict[str, object] | None:
    try:
        meta = pq.read_schema(path).metadata or {}
        return json.loads(meta[_META_KEY]) if _META_KEY in meta else None
    except (OSError, ValueError, pa.ArrowInvalid):
        return None


def load_demo(path: str | Path) -> pd.DataFrame:
    """A stored demonstration; its summary is in ``attrs``."""
    path = Path(path)
    frame = pd.read_parquet(path)
    frame.attrs = dict(_read_meta(path) or {})
    return frame


def load_index(task: str, out_dir: str | Path | None = None) -> pd.DataFrame:
    """The index table of ``task``'s stored demonstrations."""
    check_task(task)
    base = Path(out_dir) if out_dir is not None else DATA_DIR / "demos"
    return pd.read_parquet(base / task / "index.parquet")


_INDEX_COLUMNS = (
    "demo_id",
    "task",
    "condition",
    "frequency_hz",
    "rep",
    "seed",
    "duration_s",
    "measured_hz",
    "freq_error_hz",
    "freq_ok",
    "n_peaks",
    "success",
    "failure",
    "file",
)


def _index_row(spec: DemoSpec, summary: dict[str, object]) -> dict[str, object]:
    measured = float(summary["measured_hz"])  # type: ignore[arg-type]
    err = measured - spec.frequency
    ok = bool(math.isfinite(err) and abs(err) <= DEMO_FREQ_RTOL * spec.frequency)
    row: dict[str, object] = {
        "demo_id": spec.demo_id,
        "task": spec.task,
        "condition": spec.condition,
        "frequency_hz": spec.frequency,
        "rep": spec.rep,
        "seed": spec.seed,
        "duration_s": spec.duration_s,
        "measured_hz": measured,
        "freq_error_hz": err,
        "freq_ok": ok,
        "n_peaks": int(summary["n_peaks"]),  # type: ignore[call-overload]
        "success": bool(summary["failure"] == "" and math.isfinite(measured)),
        "failure": str(summary["failure"]),
        "file": f"{spec.demo_id}.parquet",
    }
    for k, v in summary.items():
        if k not in row and k not in ("task", "condition", "frequency_hz", "seed"):
            row[k] = v
    return row


def video_demo(task: str, profile: str | Profile) -> DemoSpec:
    """The demonstration whose states are kept for the chapter's video: the first one at
    the base frequency (first condition, first repetition)."""
    spec = check_task(task)
    return next(ds for ds in demo_plan(task, profile) if ds.frequency == spec.f0)


def states_file(folder: Path, ds: DemoSpec) -> Path:
    """Where a demonstration's states for a video are kept."""
    return Path(folder) / f"{ds.demo_id}_states.npz"


def _states_fresh(path: Path, key: dict[str, str]) -> bool:
    k = path.with_suffix(".key")
    try:
        return path.exists() and json.loads(k.read_text()) == key
    except (OSError, ValueError):
        return False


@dataclasses.dataclass(frozen=True)
class _DemoJob:
    """One demonstration to make, for a worker: where it goes and under which key."""

    demo: DemoSpec
    folder: str
    key: tuple[tuple[str, str], ...]
    states: bool

    @property
    def name(self) -> str:
        return self.demo.demo_id


def _make_demo(job: _DemoJob) -> dict[str, object]:
    """Run one demonstration and write its files (a worker's job); returns its summary."""
    ds, folder, key = job.demo, Path(job.folder), dict(job.key)
    run = run_demo(ds.task, ds.condition, ds.frequency, ds.seed, ds.duration_s,
                   record_states=job.states)  # fmt: skip
    meta = {"key": key, "summary": run.summary, "demo": dataclasses.asdict(ds)}
    _write_parquet(folder / f"{ds.demo_id}.parquet", run.frame, meta)
    if job.states:
        from vfilc.sim.rollout import save_rollout

        path = states_file(folder, ds)
        save_rollout(path, run.states)
        _atomic_write_bytes(path.with_suffix(".key"), json.dumps(key).encode())
    return json.loads(json.dumps(_jsonable(run.summary)))


def held_out_dir(out_dir: str | Path | None = None) -> Path:
    """Where the held-out demonstrations lie: ``held_out/`` in the demonstrations' folder
    (``out_dir``, default ``DATA_DIR/demos``)."""
    return (Path(out_dir) if out_dir is not None else DATA_DIR / "demos") / "held_out"


def generate_demos(
    task: str,
    profile: str | Profile,
    out_dir: str | Path | None = None,
    *,
    progress: bool = True,
    workers: int = 1,
    address: str | None = None,
    held_out: bool = False,
) -> pd.DataFrame:
    """Make sure ``task``'s demonstrations of ``profile`` exist; return the index.

    With ``held_out``, the held-out ones of :func:`demo_plan` instead, under
    ``held_out_dir(out_dir)/<task>/`` (load them with
    ``vfilc.learning.training.load_demos(task, held_out_dir())``).

    Files under ``out_dir/<task>/`` (default ``DATA_DIR/demos``) whose stored configuration
    and code hashes match the current ones are reused; missing or stale ones are generated,
    each written atomically as soon as it is done (on ``workers`` local processes or the Dask
    cluster at ``address``); files of demonstrations no longer planned are removed.  The
    index (``index.parquet``, ``index.csv``) and ``manifest.json`` are written last.
    ``index.attrs`` tells how many were ``generated`` and ``reused``.
    """
    from vfilc.core.parallel import make_executor, run_sweep

    spec = check_task(task)
    prof = check_profile(profile)
    plan = demo_plan(task, prof, held_out=held_out)
    base = Path(out_dir) if out_dir is not None else DATA_DIR / "demos"
    folder = (held_out_dir(base) if held_out else base) / spec.name
    folder.mkdir(parents=True, exist_ok=True)
    key = {"config_hash": config_hash(task, prof), "code_hash": code_hash()}
    t0 = time.perf_counter()
    shown = video_demo(task, prof)
    summaries: dict[str, dict] = {}
    jobs = []
    for ds in plan:
        path = folder / f"{ds.demo_id}.parquet"
        meta = _read_meta(path) if path.exists() else None
        states = states_file(folder, ds) if ds.demo_id == shown.demo_id else None
        fresh = meta is not None and meta.get("key") == key and "summary" in meta
        if fresh and (states is None or _states_fresh(states, key)):
            summaries[ds.demo_id] = meta["summary"]  # type: ignore[index]
        else:
            jobs.append(_DemoJob(ds, str(folder), tuple(sorted(key.items())), states is not None))
    reused, generated = len(summaries), len(jobs)
    if jobs:
        with make_executor(workers, address) as ex:
            done = run_sweep(_make_demo, jobs, executor=ex, progress=progress)
        summaries.update({j.demo.demo_id: s for j, s in zip(jobs, done, strict=True)})
    rows = [_index_row(ds, summaries[ds.demo_id]) for ds in plan]  # type: ignore[arg-type]
    planned = {f"{ds.demo_id}.parquet" for ds in plan}
    for stray in folder.glob(f"{task}_*.parquet"):
        if stray.name not in planned:
            stray.unlink()
    index = pd.DataFrame(rows)
    index = index[[*_INDEX_COLUMNS, *sorted(c for c in index.columns if c not in _INDEX_COLUMNS)]]
    _write_parquet(folder / "index.parquet", index, {"key": key, "profile": prof.name})
    _atomic_write_bytes(folder / "index.csv", index.to_csv(index=False).encode())
    manifest = {
        "task": task,
        "profile": prof.name,
        **key,
        "demos": [ds.demo_id for ds in plan],
        "generated": generated,
        "reused": reused,
        "seconds": round(time.perf_counter() - t0, 2),
        "written_utc": dt.datetime.now(dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
    }
    _atomic_write_bytes(folder / "manifest.json", json.dumps(manifest, indent=2).encode())
    index.attrs.update({"generated": generated, "reused": reused})
    return index


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m vfilc.runs.demos --task wiping --profile ci [--out DIR]``."""
    parser = argparse.ArgumentParser(prog="python -m vfilc.runs.demos", description=__doc__)
    parser.add_argument("--task", required=True, help=f"one of {sorted(TASKS)} or 'all'")
    parser.add_argument("--profile", default="full")
    parser.add_argument("--out", type=Path, default=None, help="default: DATA_DIR/demos")
    parser.add_argument("--workers", default="1", help="worker processes (default 1)")
    args = parser.parse_args(argv)
    try:
        tasks = sorted(TASKS) if args.task == "all" else [check_task(args.task).name]
        check_profile(args.profile, "profile")  # refuse before any work starts
        try:
            workers = config.check_positive_int(int(args.workers), "workers")
        except ValueError:
            raise ConfigError(f"workers must be an integer >= 1, got {args.workers!r}") from None
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    for task in tasks:
        index = generate_demos(task, args.profile, args.out, workers=workers)
        ok = int(index["success"].sum())
        print(
            f"{task}: {len(index)} demonstrations ({index.attrs['generated']} generated, "
            f"{index.attrs['reused']} reused), {ok} successful"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
