"""Autonomous runs: the learned model in the leader's place, stepped at its own clock.

In an autonomous run the follower is driven by the model's predicted leader
response (angle, velocity, torque).  The controller still runs at 500 Hz;
the model runs slower, at

* ``f_ref F / f0`` Hz for VFIL and VFILC (F = 25 Hz), so that a model that
  has only ever seen motion at ``f0`` plays it back at ``f_ref``, and
* a fixed ``F`` = 25 Hz for the non-VFIL baseline.

Model steps are snapped to the nearest 500 Hz tick; between two steps the
model's outputs are held (zeroth-order hold), and its inputs are read at the
step's tick.  Under VFILC the label and the model's clock move together
with ``f_ref``; non-VFIL keeps the label at the command.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vfilc.core import determinism
from vfilc.core.config import (
    CONTROL_HZ,
    EPISODE_S,
    LEARNED_JOINTS,
    MODEL_HZ,
    VIDEO_FPS,
    WARMUP_STEPS,
    ConfigError,
    check_d_filter,
    check_duration,
    check_frequency,
    check_gains,
    check_method,
    check_plant,
    check_positive_int,
    check_seed,
    check_task,
)
from vfilc.ilc.frequency import measure_frequency
from vfilc.learning.step import load_task_model
from vfilc.sim.loop import TRAJECTORY_COLUMNS, autonomous_episode

__all__ = [
    "data_relative_key",
    "sampling_hz",
    "model_step_ticks",
    "Predictor",
    "ModelLeader",
    "CycleFeedback",
    "Iteration",
    "run_iteration",
    "TrialSpec",
    "run_trial",
    "states_path",
    "ilc_violations",
]


_N = 7  # learned joints


def sampling_hz(method: str, f_ref: float, f0: float, model_hz: float = MODEL_HZ) -> float:
    """The model's sampling frequency: ``f_ref F / f0`` (VFIL/VFILC) or ``F`` (non-VFIL)."""
    method = check_method(method)
    f_ref = check_frequency(f_ref, "f_ref")
    f0 = check_frequency(f0, "f0")
    model_hz = check_frequency(model_hz, "model_hz")
    return f_ref * model_hz / f0 if method == "vfilc" else model_hz


def model_step_ticks(step_hz: float, n_ticks: int, hz: float = CONTROL_HZ) -> np.ndarray:
    """Control ticks at which a model sampled at ``step_hz`` steps, within ``n_ticks``.

    Step ``k`` is due at ``k / step_hz`` s and happens at the nearest tick
    ``round(k hz / step_hz)``.  A model faster than the control loop cannot be
    run (it would step twice in one tick) and is refused.
    """
    step_hz = check_frequency(step_hz, "step_hz")
    hz = check_frequency(hz, "hz")
    if step_hz > hz:
        raise ConfigError(
            f"the model's sampling frequency {step_hz:.1f} Hz exceeds the {hz:.0f} Hz control "
            "loop; lower f_ref"
        )
    if isinstance(n_ticks, bool) or not isinstance(n_ticks, (int, np.integer)) or n_ticks < 1:
        raise ConfigError(f"n_ticks must be an integer >= 1, got {n_ticks!r}")
    n_steps = int(math.floor((n_ticks - 1) * step_hz / hz + 0.5)) + 1
    ticks = np.rint(np.arange(n_steps) * (hz / step_hz)).astype(np.int64)
    return ticks[ticks < n_ticks]


class Predictor:
    """What :class:`ModelLeader` needs of a model: ``reset()`` and ``step(x[22]) -> y[42]``.

    :class:`vfilc.learning.step.StepPredictor` is one; tests use simple stand-ins.
    """

    def reset(self) -> None:  # pragma: no cover - interface
        raise NotImplementedError

    def step(self, x: np.ndarray) -> np.ndarray:  # pragma: no cover - interface
        raise NotImplementedError


@dataclass
class ModelLeader:
    """The learned model as the follower's leader, on its own clock with zeroth-order hold.

    The per-tick loop (:func:`vfilc.sim.loop.autonomous_episode`) calls :meth:`step` at each tick
    of :attr:`step_ticks`: it reads the follower's sensed response from the controller,
    steps the model and writes the predicted leader angle, velocity and torque into the
    controller's references, which then hold until the next model tick.  Velocities cross
    between real time and the model's time with the factor ``f_ref / f0`` for VFILC (see
    :mod:`vfilc.learning.vfil`) and are left alone for non-VFIL.
    """

    predictor: Predictor
    method: str
    f_ref: float
    f0: float
    label: float
    duration_s: float
    hz: float = CONTROL_HZ
    model_hz: float = MODEL_HZ
    warmup: int = 0  #: rest steps fed to the model before its first real step
    step_ticks: np.ndarray = field(init=False)
    outputs: list[np.ndarray] = field(init=False, default_factory=list)
    done_ticks: list[int] = field(init=False, default_factory=list)

    def __post_init__(self) -> None:
        self.method = check_method(self.method)
        self.f_ref = check_frequency(self.f_ref, "f_ref")
        self.f0 = check_frequency(self.f0, "f0")
        self.label = check_frequency(self.label, "label")
        duration = check_duration(self.duration_s, "duration_s")
        self.step_hz = sampling_hz(self.method, self.f_ref, self.f0, self.model_hz)
        self._n_ticks = int(round(duration * self.hz))
        self.step_ticks = model_step_ticks(self.step_hz, self._n_ticks, self.hz)
        self._vscale = self.f_ref / self.f0 if self.method == "vfilc" else 1.0
        self._start = (self.f_ref, self.label)
        self.reset()

    def reset(self) -> None:
        """Start a new episode: model state cleared, nothing held yet, the first clock."""
        if (self.f_ref, self.label) != self._start:
            self.retime(self._start[0], -1)
        self.predictor.reset()
        self.outputs = []
        self.done_ticks = []
        self.references: list[tuple[int, float]] = [(0, self.f_ref)]
        self._plan = [int(k) for k in self.step_ticks]
        self._next = 0

    def next_tick(self) -> int:
        """The control tick of the model's next step, -1 when none is left in the episode."""
        return self._plan[self._next] if self._next < len(self._plan) else -1

    def retime(self, f_ref: float, tick: int) -> None:
        """Change the reference within the episode (VFILC only): from the control ``tick``
        on, the label is ``f_ref`` and the model steps at ``f_ref F / f0``, counted from its
        last step (per-cycle ILC, :class:`CycleFeedback`)."""
        if self.method != "vfilc":
            raise ConfigError("only a VFILC model's clock follows its reference")
        self.f_ref = check_frequency(f_ref, "f_ref")
        self.label = self.f_ref
        self.step_hz = sampling_hz(self.method, self.f_ref, self.f0, self.model_hz)
        self._vscale = self.f_ref / self.f0
        if tick < 0:  # before the episode: the regular schedule of the new clock
            self.step_ticks = model_step_ticks(self.step_hz, self._n_ticks, self.hz)
            return
        last = self.done_ticks[-1] if self.done_ticks else 0
        period = self.hz / self.step_hz
        due = last + period * np.arange(1, int(self._n_ticks / period) + 2)
        ticks = np.rint(due).astype(np.int64)
        self._plan = [int(k) for k in ticks[(ticks > tick) & (ticks < self._n_ticks)]]
        self._next = 0
        self.references.append((int(tick), self.f_ref))

    @property
    def step_times(self) -> np.ndarray:
        """Times (s) of the model steps taken so far."""
        return np.asarray(self.done_ticks, dtype=float) / self.hz

    def model_input(
        self, q: Sequence[float], dq: Sequence[float], tau: Sequence[float]
    ) -> np.ndarray:
        """The 22 inputs: label, then follower angles, velocities (model time), torques."""
        x = np.empty(1 + 3 * _N)
        x[0] = self.label
        x[1 : 1 + _N] = q
        x[1 + _N : 1 + 2 * _N] = np.asarray(dq, dtype=float) / self._vscale
        x[1 + 2 * _N :] = tau
        return x

    def step(self, controller: Any, tick: int) -> np.ndarray:
        """One model step at control ``tick``: read the follower's sensed θ, ω, τ^res from
        ``controller.follower``, write the prediction into ``controller.reference`` (rows θ,
        ω in real time, τ); returns the model's raw output (42,)."""
        if self.done_ticks and tick <= self.done_ticks[-1]:
            raise ConfigError(f"model tick {tick} does not follow tick {self.done_ticks[-1]}")
        fo = controller.follower
        x = self.model_input(fo.theta, fo.omega, fo.tau_res)
        if not self.done_ticks:
            for _ in range(self.warmup):  # the rest every training sequence begins with
                self.predictor.step(x)
        y = np.asarray(self.predictor.step(x), dtype=float)
        self.outputs.append(y)
        self.done_ticks.append(int(tick))
        while self._next < len(self._plan) and self._plan[self._next] <= tick:
            self._next += 1
        ref = controller.reference
        ref[0] = y[0:_N]
        ref[1] = y[_N : 2 * _N] * self._vscale
        ref[2] = y[2 * _N : 3 * _N]
        return y


class CycleFeedback:
    """Per-cycle ILC within an iteration (issue 13): after every motion cycle the reference,
    and with it the model's label and clock, follows :class:`vfilc.ilc.law.PerCycleILC`.

    At each model step the loop hands over its log; the measuring joint's sensed angles since
    the last step, from the start of the task's work on, go through an
    :class:`vfilc.ilc.frequency.OnlineCycleDetector` (the peaks of the offline measure, found as
    they come); every completed cycle's period updates the law, and the leader is retimed
    (:meth:`ModelLeader.retime`) to the new reference.  The law's state runs on across the
    iterations of a trial; the detector starts afresh with each iteration.
    """

    def __init__(self, law: Any, joint: int) -> None:
        from vfilc.ilc.frequency import OnlineCycleDetector

        self.law = law
        self.column = 1 + int(joint)  # of the log: t, then the angles
        self.detector = OnlineCycleDetector()
        self.env: Any = None
        self.leader: ModelLeader | None = None
        self._k = 0
        self.cycles: list[tuple[float, float, float]] = []  #: (t_detected, period, new f_ref)

    def start(self, env: Any, leader: ModelLeader) -> None:
        """A new iteration of ``env`` with ``leader``."""
        self.env, self.leader = env, leader
        self.detector.reset()
        self._k = 0
        self.cycles = []

    def __call__(self, log: np.ndarray, tick: int) -> None:
        ws = self.env.work_start
        if ws is None:
            self._k = tick
            return
        first = max(self._k, int(round(ws * CONTROL_HZ)))
        f_new = None
        for n in range(first, tick):
            cycle = self.detector.push(log[n, self.column])
            if cycle is not None:
                f_new = self.law.record_cycle(cycle.period_s)
                self.cycles.append((cycle.t_detected + ws, cycle.period_s, f_new))
        self._k = tick
        if f_new is not None and self.leader is not None:
            self.leader.retime(f_new, tick)


@dataclass
class Iteration:
    """What one autonomous iteration left behind."""

    f_res: float  #: NaN when the iteration failed or its frequency was not measurable
    failure: str  #: empty on success
    trajectory: np.ndarray  #: (ticks, 1 + 21): t, follower q, dq, tau (sensed) per tick
    step_times: np.ndarray  #: times (s) of the model's steps
    metrics: dict[str, float] = field(default_factory=dict)
    envelope_hits: np.ndarray | None = None  #: periods each joint ran against its servo limit
    states: np.ndarray | None = None  #: (frames, nq) qpos at VIDEO_FPS, when recorded


def run_iteration(
    env: Any,
    predictor: Predictor,
    method: str,
    f_ref: float,
    label: float,
    *,
    seed: int,
    duration_s: float = EPISODE_S,
    warmup: int = WARMUP_STEPS,
    feedback: CycleFeedback | None = None,
    record_states: bool = False,
) -> Iteration:
    """One 15 s autonomous iteration of ``env``'s task with the model at ``f_ref``.

    The scene is reset to the task's initial state (seeded noise), the model
    replaces the leader at its own clock (:class:`ModelLeader`), and the
    follower runs the four-channel follower law at 500 Hz
    (:func:`vfilc.sim.loop.autonomous_episode`).  The task's per-tick checks can end the
    iteration early (grasp lost, speed limit, instability); at the end the
    task's criteria decide success (``env.final_failure(times, angles,
    monitor)``), and the real frequency is measured on the task's joint from
    the start of the task's work (``env.work_start``) on.  With ``feedback`` the
    reference changes after every motion cycle (:class:`CycleFeedback`); with
    ``record_states`` the scene's state is kept at the videos' frame rate.
    """
    determinism.check()
    method = check_method(method)
    spec = env.spec
    env.reset(seed)
    leader = ModelLeader(predictor, method, f_ref, spec.f0, label, duration_s, warmup=warmup)
    n_ticks = int(round(duration_s * CONTROL_HZ))
    if feedback is not None:
        feedback.start(env, leader)
    every = CONTROL_HZ // VIDEO_FPS if record_states else 0
    ep = autonomous_episode(env, leader, n_ticks, on_model_step=feedback, record_every=every)
    traj = ep.trajectory
    angles = traj[:, 1:8]
    failure = ep.failure
    if not failure:
        failure = env.final_failure(traj[:, 0], angles, ep.controller.monitor)
    f_res = math.nan
    if not failure:
        t0 = getattr(env, "work_start", None) or 0.0
        j = LEARNED_JOINTS.index(spec.measure_joint)
        meas = measure_frequency(angles[traj[:, 0] >= t0, j])
        if meas.measurable:
            f_res = meas.f
        else:
            failure = "not_measurable"
    hits = env.scene.servos.hits[-1].copy()
    metrics = dict(env.metrics())
    return Iteration(f_res, failure, traj, leader.step_times, metrics, hits, ep.states)


def data_relative_key(spec: Any, path_fields: Sequence[str]) -> dict[str, Any]:
    """A trial spec's fields as its stored result's name (``store_key``), the paths among
    ``path_fields`` relative to the data folder where they lie in it (``<data>/...``), so that
    a data folder moved or copied elsewhere (``VFILC_DATA``) keeps its trials; a path outside
    it stays as it is."""
    from dataclasses import asdict

    from vfilc.core import config

    root = Path(config.DATA_DIR).resolve()
    out = asdict(spec)
    for name in path_fields:
        if out[name] is not None:
            try:
                out[name] = "<data>/" + Path(out[name]).resolve().relative_to(root).as_posix()
            except ValueError:  # outside the data folder: the path itself
                pass
    return out


@dataclass(frozen=True, kw_only=True)
class TrialSpec:
    """Everything one trial needs; picklable, so trials can run in worker processes.  Built by
    name only: ten fields in a row are too easy to put out of order."""

    task: str
    method: str
    condition: str
    f_cmd: float
    gain_set: str
    trial: int
    n_iterations: int
    max_retries: int
    model_path: str
    seed: int
    trajectory_dir: str | None = None
    episode_s: float = EPISODE_S  #: length of one iteration (the paper's 15 s)
    record_states: bool = False  #: keep every attempt's states for the videos
    plant: str = "full"  #: which of the plant's effects are simulated (config.PLANTS)
    d_filter: float | None = None  #: pole of the ILC's D-term filter (None: equation 1)

    def __post_init__(self) -> None:
        spec = check_task(self.task)
        check_duration(self.episode_s, "episode_s")
        check_plant(self.plant)
        check_d_filter(self.d_filter)
        check_method(self.method)
        if self.condition not in spec.conditions:
            raise ConfigError(
                f"condition: {self.condition!r} is not a condition of {self.task}; "
                f"allowed: {list(spec.conditions)}"
            )
        check_frequency(self.f_cmd, "f_cmd")
        check_gains(self.gain_set, "gain_set")
        check_positive_int(self.n_iterations, "n_iterations")
        check_seed(self.trial, "trial")
        check_seed(self.seed, "seed")

    def store_key(self) -> dict[str, Any]:
        """What names the trial's stored result (:func:`vfilc.core.parallel.trial_name`): every
        field, with the model file and the trajectory folder relative to the data folder where
        they lie in it, so that a data folder moved or copied elsewhere (``VFILC_DATA``) keeps
        its trials.  The store's own key holds the model files' contents."""
        return data_relative_key(self, ("model_path", "trajectory_dir"))

    @classmethod
    def non_vfil(cls, **fields: Any) -> TrialSpec:
        """The non-VFIL baseline's trial: one iteration at the command, no ILC gains."""
        return cls(method="non_vfil", gain_set="basic", n_iterations=1, **fields)

    @property
    def name(self) -> str:
        g = self.gain_set if self.method == "vfilc" else "none"
        extra = "" if self.plant == "full" else f"_plant-{self.plant}"
        if self.d_filter is not None:
            extra += f"_dfilter{self.d_filter:g}"
        return (
            f"{self.task}_{self.method}_{self.condition}_{self.f_cmd:g}Hz_{g}_t{self.trial}{extra}"
        )


#: Fields of a :class:`TrialSpec` that do not change what its attempts do: how many iterations
#: follow (an attempt depends only on the attempts before it) and what is written to disk.
_OUTCOME_FREE = ("n_iterations", "trajectory_dir", "record_states")


def _run_fields(spec: TrialSpec) -> tuple[Any, ...]:
    """The fields of ``spec`` that decide its attempts, all but :data:`_OUTCOME_FREE`, in name
    order: two specs alike in these make the same attempts as far as the shorter one runs
    (:func:`vfilc.runs.protocol.protocol_first_iterations` matches trials by them)."""
    return tuple(v for k, v in sorted(vars(spec).items()) if k not in _OUTCOME_FREE)


_PREDICTORS: dict[str, Predictor] = {}


def _predictor(path: str) -> Predictor:
    """One predictor per model file and process (loading weights costs more than a step)."""
    if path not in _PREDICTORS:
        _PREDICTORS[path] = load_task_model(Path(path))[0]
    return _PREDICTORS[path]


def atomic_parquet(df: Any, path: Path) -> None:
    from vfilc.core.cache import atomic_write

    atomic_write(path, lambda fh: df.to_parquet(fh, index=False))


def run_trial(spec: TrialSpec, env: Any = None, predictor: Predictor | None = None) -> Any:
    """One trial: VFILC over ``n_iterations`` iterations, or one non-VFIL iteration.

    Returns the trial's rows of the results table (one per attempt).  With a
    ``trajectory_dir`` the follower trajectory and the model's step times of
    every attempt are written there, so that f_res and the sampling can be
    checked by anyone.
    """
    import pandas as pd

    from vfilc.ilc.law import run_ilc

    task_spec = check_task(spec.task)
    if env is None:
        from vfilc.sim.tasks import make_task

        env = make_task(
            spec.task, spec.condition, mode="autonomous", seed=spec.seed, plant=spec.plant
        )
    if predictor is None:
        predictor = _predictor(spec.model_path)
    gains = check_gains(spec.gain_set)
    n_iter = spec.n_iterations if spec.method == "vfilc" else 1
    trajs: list[Any] = []
    steps: list[Any] = []
    metrics: dict[tuple[int, int], dict[str, float]] = {}

    def plant(f_ref: float, i: int, a: int) -> tuple[float | None, str]:
        seed = int(np.random.SeedSequence([spec.seed, i, a]).generate_state(1)[0])
        label = f_ref if spec.method == "vfilc" else spec.f_cmd
        it = run_iteration(
            env,
            predictor,
            spec.method,
            f_ref,
            label,
            seed=seed,
            duration_s=spec.episode_s,
            record_states=spec.record_states and spec.trajectory_dir is not None,
        )
        metrics[(i, a)] = {**it.metrics, "seed": seed}
        if it.states is not None:
            from vfilc.sim.rollout import Rollout, save_rollout

            f_res = float(it.f_res) if math.isfinite(it.f_res) else None
            meta = {"trial": spec.name, "iteration": i, "attempt": a, "f_ref": f_ref,
                    "f_res": f_res, "failure": it.failure}  # fmt: skip
            times = np.arange(len(it.states)) / VIDEO_FPS
            ro = Rollout.from_model(env.scene.model, times, it.states, fps=VIDEO_FPS, meta=meta)
            save_rollout(states_path(spec, i, a), ro)
        if spec.trajectory_dir is not None:
            t = pd.DataFrame(it.trajectory.astype(np.float32), columns=list(TRAJECTORY_COLUMNS))
            t.insert(0, "attempt", a)
            t.insert(0, "iteration", i)
            trajs.append(t)
            steps.append(pd.DataFrame({"iteration": i, "attempt": a, "t": it.step_times}))
        return (it.f_res, "") if not it.failure else (None, it.failure)

    attempts = run_ilc(
        plant, spec.f_cmd, gains, n_iter, max_retries=spec.max_retries, d_filter=spec.d_filter
    )
    rows = []
    for at in attempts:
        m = metrics.get((at.iteration, at.attempt), {})  # an unrun attempt has none
        if not m:
            m = {"seed": np.random.SeedSequence([spec.seed, at.iteration, at.attempt])
                 .generate_state(1)[0]}  # fmt: skip
        row = {
            "task": spec.task,
            "method": spec.method,
            "condition": spec.condition,
            "f_cmd": spec.f_cmd,
            "gain_set": spec.gain_set if spec.method == "vfilc" else "none",
            "kp": gains.kp if spec.method == "vfilc" else math.nan,
            "ki": gains.ki if spec.method == "vfilc" else math.nan,
            "kd": gains.kd if spec.method == "vfilc" else math.nan,
            "trial": spec.trial,
            "plant": spec.plant,
            "d_filter": spec.d_filter if spec.d_filter is not None else math.nan,
            "n_iterations": n_iter,
            **at.row(),
            "seed": int(m["seed"]),
            "complete": False,
        }
        if task_spec.name == "mixing":
            row["spillage_g"] = float(m.get("spilled_g", math.nan))
        rows.append(row)
    table = pd.DataFrame(rows)
    done = int(table["success"].sum()) if len(table) else 0
    table["complete"] = done == n_iter
    if spec.trajectory_dir is not None and trajs:
        root = Path(spec.trajectory_dir)
        atomic_parquet(pd.concat(trajs, ignore_index=True), root / f"{spec.name}.parquet")
        atomic_parquet(pd.concat(steps, ignore_index=True), root / f"{spec.name}_steps.parquet")
    return table


def states_path(spec: TrialSpec, iteration: int, attempt: int) -> Path:
    """Where :func:`run_trial` keeps an attempt's states (``record_states``), for videos."""
    if spec.trajectory_dir is None:
        raise ConfigError(f"trial {spec.name} has no trajectory_dir to keep states in")
    return Path(spec.trajectory_dir) / "states" / f"{spec.name}_i{iteration}_a{attempt}.npz"


def ilc_violations(table: Any, atol: float = 1e-9) -> list[str]:
    """Where a results table's ``f_ref`` departs from equation 1; empty when it follows it.

    For each VFILC trial the references are recomputed from the recorded
    ``f_res`` of the successful attempts alone (failed attempts are skipped by
    the ILC and must repeat the reference of their iteration).
    """
    from vfilc.ilc.law import ilc_references

    problems = []
    vf = table[table["method"] == "vfilc"]
    for key, tr in vf.groupby(["task", "condition", "f_cmd", "gain_set", "trial"], sort=False):
        tr = tr.sort_values(["iteration", "attempt"])
        ok = tr[tr["success"]]
        gains = (float(tr["kp"].iloc[0]), float(tr["ki"].iloc[0]), float(tr["kd"].iloc[0]))
        refs = ilc_references(float(key[2]), ok["f_res"].tolist(), gains)
        for row in tr.itertuples():
            want = refs[int(row.iteration) - 1]
            if abs(float(row.f_ref) - want) > atol:
                problems.append(
                    f"{key} iteration {row.iteration} attempt {row.attempt}: "
                    f"f_ref {row.f_ref} != {want} from equation 1"
                )
    return problems
