"""The per-tick loop of every simulation: one function, :func:`run_episode`, in one order.

A control period (2 ms, one ``mj_step``) always runs the same steps:

1. **references** -- the leader's side: the operator's hand on the leader arm (a
   demonstration under bilateral control) or the learned model on its own clock (an
   autonomous run, :class:`vfilc.runs.experiment.ModelLeader`);
2. **controller** -- encoder angles from the servo bus to commanded torques
   (:mod:`vfilc.sim.control`), recording what it saw;
3. **plant** -- the servos deliver what their torque-speed envelope allows
   (:class:`vfilc.sim.robot.Servos`) and MuJoCo steps the world;
4. **task checks** -- the task's grasp rule, the start of its work and the simulation's own
   faults, from the scene's sensors (:meth:`vfilc.sim.tasks.TaskEnv.tick`), apart from the physics
   as dm_control keeps a Task apart from its Physics.

What differs between a demonstration and an autonomous run is the leader's side alone (steps
1-3a): :class:`OperatorHand` (the operator's hand on the leader arm, four-channel bilateral
control) or :class:`ModelDrive` (the follower alone on a leader's references, e.g. the learned
model at its own clock).  What ends an episode is the task's (step 4,
:meth:`vfilc.sim.tasks.base.TaskEnv.period_check`, the speed limit included): a demonstration
keeps its first failure and goes on, as an operator would; an autonomous run stops there.
The scene-only runs of the robot chapter and the tests (:func:`run_bilateral`,
:func:`run_autonomous`) use the same loop with no task.

The arithmetic of steps 2-4 runs in compiled kernels (numba); what is left in Python per
period is this loop itself, and the model's steps at its own, slower, clock.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

import mujoco
import numba
import numpy as np

from vfilc.core.config import CONTROL_DT, LEARNED_JOINTS, ConfigError
from vfilc.sim.control import (
    CMD,
    OM,
    RES,
    SIM_PARAMS,
    TH,
    AutonomousController,
    BilateralController,
    ControlParams,
    follower_step,
)
from vfilc.sim.robot import BilateralScene, FollowerScene, contact_torque, drive_servos

__all__ = [
    "run_episode",
    "Episode",
    "Leader",
    "OperatorHand",
    "ModelDrive",
    "SourceDrive",
    "OperatorLike",
    "BilateralLog",
    "operator_targets",
    "run_bilateral",
    "bilateral_episode",
    "DemoEpisode",
    "autonomous_episode",
    "AutonomousEpisode",
    "run_autonomous",
    "TRAJECTORY_COLUMNS",
]

_N = len(LEARNED_JOINTS)

#: Columns of an autonomous episode's log (the demonstrations' scheme, follower side).
TRAJECTORY_COLUMNS: tuple[str, ...] = ("t",) + tuple(
    f"follower_{j}_{k}" for k in ("q", "dq", "tau") for j in LEARNED_JOINTS
)


class OperatorLike(Protocol):
    """The operator's hand: an impedance toward a target trajectory (vfilc.sim.operator)."""

    stiffness: tuple[float, ...]
    damping: tuple[float, ...]

    def targets(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...  # pragma: no cover


def operator_targets(operator: OperatorLike, n_ticks: int) -> tuple[np.ndarray, np.ndarray]:
    """The operator's target θ^d, ω^d at every control tick of an episode: ``(n, 7)`` each."""
    return operator.targets(np.arange(n_ticks) * CONTROL_DT)


@numba.njit(cache=True)
def _hand(qpos, qvel, lq, ld, thd, omd, k_h, b_h, qfrc):  # pragma: no cover - compiled
    """The operator's torque on the leader's joints, from the leader's *true* state (the
    hand holds the arm): ``τ_h = K(θ^d − θ) + B(ω^d − ω)``; returns nothing."""
    for i in range(thd.shape[0]):
        qfrc[ld[i]] = k_h[i] * (thd[i] - qpos[lq[i]]) + b_h[i] * (omd[i] - qvel[ld[i]])


@numba.njit(cache=True)
def _autonomous_tick(
    st, enc, adr, ref, p, gt, log, k, t, qvel, sidx, sconst, ctrl, hits
):  # pragma: no cover - compiled  # noqa: E501
    """Steps 2 and 3a of a period: the follower's controller (logging what it saw: t, θ, ω,
    τ^res) and the servos (:func:`vfilc.sim.robot.drive_servos`).  Returns the controller's limit
    onsets."""
    flags = follower_step(st, enc, adr, ref, p, gt)
    log[k, 0] = t
    for i in range(7):
        log[k, 1 + i] = st[TH, i]
        log[k, 8 + i] = st[OM, i]
        log[k, 15 + i] = st[RES, i]
    drive_servos(st[CMD : CMD + 1], qvel, sidx[0], sidx[1], sconst[0], sconst[1],
                 sconst[2, 0] > 0.0, ctrl, hits)  # fmt: skip
    return flags


# --- the episode loop ----------------------------------------------------------------------


class Leader(Protocol):
    """The leader's side of an episode: steps 1 to 3a of every period.

    :meth:`start` builds the controller (:attr:`controller`) on the scene of the episode;
    :meth:`clock` gives the time of a period; :meth:`act` runs the references, the controller
    and the servos (and whatever the side logs before the physics steps) and returns the
    follower's speed-limit onsets of that period (a bit mask; 0 where the controller's own
    monitor keeps them); :attr:`after`, if not ``None``, runs after the task's checks.
    """

    controller: BilateralController | AutonomousController
    after: Callable[[int, float], None] | None

    def start(self, env, n_ticks: int) -> None: ...  # pragma: no cover

    def clock(self, k: int) -> float: ...  # pragma: no cover

    def act(self, k: int, t: float) -> int: ...  # pragma: no cover


#: The task's checks after a period: ``check(t, speed_onsets) -> failure`` ('' if none).
PeriodCheck = Callable[[float, int], str]


@dataclass
class Episode:
    """What :func:`run_episode` produced; the leader keeps what it logged."""

    ticks: int  #: periods run
    failure: str  #: the first per-period failure, '' if none
    failure_t: float  #: its period's time (NaN if none)
    controller: BilateralController | AutonomousController
    states: np.ndarray | None = None  #: (frames, nq) float32 qpos every ``record_every`` ticks


class _SceneOnly:
    """A scene without a task: nothing is checked, nothing ends the episode early."""

    ends_on_failure = False

    def __init__(self, scene: BilateralScene | FollowerScene) -> None:
        self.scene = scene

    def period_check(self, controller) -> PeriodCheck | None:
        return None


def _period_check(env, controller) -> PeriodCheck | None:
    """The task's own :meth:`~vfilc.sim.tasks.base.TaskEnv.period_check`; for a stand-in task
    that has only ``tick()`` (the tests'), its speed limit (if its criteria have it) and then
    ``tick()``."""
    own = getattr(env, "period_check", None)
    if own is not None:
        return own(controller)
    speed = "speed_limit" in env.spec.failure_criteria
    tick = env.tick

    def check(t: float, onsets: int) -> str:
        if speed and onsets:
            return "speed_limit"
        return tick()

    return check


def run_episode(env, leader: Leader, n_ticks: int, *, record_every: int = 0) -> Episode:
    """``n_ticks`` control periods of ``env``'s scene with ``leader`` on the leader's side.

    Per period: the time (:meth:`Leader.clock`); the state kept every ``record_every`` ticks
    (videos); steps 1-3a (:meth:`Leader.act`); ``mj_step``; the task's checks (step 4,
    ``env.period_check(controller)``); the leader's :attr:`~Leader.after`.  The first failure
    is kept; the episode ends there when ``env.ends_on_failure`` (an autonomous run), and
    goes on otherwise (a demonstration: the operator keeps moving).
    """
    scene = env.scene
    m, d = scene.model, scene.data
    leader.start(env, n_ticks)
    ctrl = leader.controller
    check = _period_check(env, ctrl)
    ends = getattr(env, "ends_on_failure", True)
    clock, act, after = leader.clock, leader.act, leader.after
    step = mujoco.mj_step
    failure, failure_t, k = "", float("nan"), -1
    states: list[np.ndarray] = []
    qpos = d.qpos
    with np.errstate(all="ignore"):
        for k in range(n_ticks):
            t = clock(k)
            if record_every and k % record_every == 0:
                states.append(qpos.astype(np.float32))
            onsets = act(k, t)  # 1. references, 2. controller, 3a. servos
            step(m, d)  # 3b. physics
            if check is not None:  # 4. task checks
                why = check(t, onsets)
                if why and not failure:
                    failure, failure_t = why, t
                    if ends:
                        break
            if after is not None:
                after(k, t)
    ctrl.sync_monitor()
    kept = np.stack(states) if states else None
    return Episode(k + 1, failure, failure_t, ctrl, kept)


# --- the operator's side: bilateral control ------------------------------------------------


class OperatorHand:
    """The operator's hand on the leader arm under four-channel bilateral control.

    The hand is an impedance toward the operator's target trajectory, acting on the leader's
    learned joints through ``qfrc_applied`` from the leader's *true* state (it holds the
    arm); ``operator=None`` leaves the leader alone.  The period's time is MuJoCo's clock.
    Subclasses log: :meth:`record` runs after the hand, before ``mj_step``.
    """

    after: Callable[[int, float], None] | None = None

    def __init__(
        self,
        operator: OperatorLike | None,
        params: ControlParams = SIM_PARAMS,
        controller: BilateralController | None = None,
    ) -> None:
        self.operator = operator
        self.params = params
        self._given = controller  #: runs on instead of a new one (its state carries over)

    def start(self, env, n_ticks: int) -> None:
        scene = env.scene
        self.scene, self._d = scene, scene.data
        given = self._given
        self.controller = given if given is not None else BilateralController(scene, self.params)
        self._servos = scene.servos
        lead = scene.leader
        self._lq, self._ld = np.array(lead.qpos), np.array(lead.dof)
        if self.operator is not None:
            self._thd, self._omd = operator_targets(self.operator, n_ticks)
            self._k_h = np.asarray(self.operator.stiffness)
            self._b_h = np.asarray(self.operator.damping)

    def clock(self, k: int) -> float:
        return self._d.time

    def act(self, k: int, t: float) -> int:
        d = self._d
        cmd = self.controller.step(t)  # 2. controller (its monitor keeps the limit onsets)
        self._servos.apply(cmd)  # 3a. servos ...
        if self.operator is not None:  # ... and the operator's hand on the leader
            _hand(d.qpos, d.qvel, self._lq, self._ld, self._thd[k], self._omd[k], self._k_h,
                  self._b_h, d.qfrc_applied)  # fmt: skip
        self.record(k, t)
        return 0

    def record(self, k: int, t: float) -> None:
        """What the side logs of period ``k`` before ``mj_step`` (nothing here)."""


class _DemoHand(OperatorHand):
    """A demonstration's log: per side and joint θ, ω, τ^res as the controller saw them, the
    task's metrics after each period and ``on_tick(env, t)``."""

    def __init__(self, operator, params, metric_names, on_tick) -> None:
        super().__init__(operator, params)
        self.metric_names = tuple(metric_names)
        self.on_tick = on_tick

    def start(self, env, n_ticks: int) -> None:
        super().start(env, n_ticks)
        self.env = env
        self.times = np.empty(n_ticks)
        self.signals = np.empty((n_ticks, 2 * _N * 3))
        self.metrics = np.empty((n_ticks, len(self.metric_names)))
        self.after = self._after

    def record(self, k: int, t: float) -> None:
        lo, fo = self.controller.leader, self.controller.follower
        row = self.signals[k]
        row[0:21:3] = lo.theta
        row[1:21:3] = lo.omega
        row[2:21:3] = lo.tau_res
        row[21:42:3] = fo.theta
        row[22:42:3] = fo.omega
        row[23:42:3] = fo.tau_res

    def _after(self, k: int, t: float) -> None:
        if self.metric_names:
            mt = self.env.metrics()
            self.metrics[k] = [mt[n] for n in self.metric_names]
        self.times[k] = t
        if self.on_tick is not None:
            self.on_tick(self.env, t)


class _BilateralRecorder(OperatorHand):
    """The robot chapter's log (:class:`BilateralLog`): every ``log_every``-th period, the
    sensed and the true signals of both arms."""

    def __init__(self, operator, params, log_every: int, true_contact: bool, controller) -> None:
        super().__init__(operator, params, controller)
        self.log_every = log_every
        self.true_contact = true_contact
        self.rows: list[tuple] = []

    def start(self, env, n_ticks: int) -> None:
        super().start(env, n_ticks)
        fol = self.scene.follower
        self._fq, self._fd = np.array(fol.qpos), np.array(fol.dof)
        self._zero = np.zeros(_N)

    def record(self, k: int, t: float) -> None:
        if k % self.log_every:
            return
        m, d, ctrl = self.scene.model, self._d, self.controller
        lead, fol = self.scene.leader, self.scene.follower
        lo, fo = ctrl.leader, ctrl.follower
        zero = self._zero  # one array, shared by the rows that keep it and never written
        ext_f = -contact_torque(m, d, fol) if self.true_contact and d.ncon else zero
        tau_h = d.qfrc_applied[self._ld] if self.operator is not None else zero
        self.rows.append(
            (
                t,
                lo.theta.copy(),
                fo.theta.copy(),
                lo.omega.copy(),
                fo.omega.copy(),
                lo.tau_res.copy(),
                fo.tau_res.copy(),
                lo.tau_cmd.copy(),
                fo.tau_cmd.copy(),
                d.qpos[self._lq],
                d.qpos[self._fq],
                d.qvel[self._ld],
                d.qvel[self._fd],
                -tau_h,
                ext_f,
                d.qpos[lead.locked_qpos],
                d.qpos[fol.locked_qpos],
            )  # fmt: skip
        )


@dataclass
class BilateralLog:
    """Sampled signals of one run (rows = samples, columns = ``LEARNED_JOINTS``).

    Sensed/estimated: ``theta_*``, ``omega_*``, ``tau_*`` (RFOB τ^res), ``cmd_*``.
    True (validation only): ``true_theta_*``, ``ext_*`` = −(true external generalized force):
    the operator's torque on the leader, the contact torque on the follower, sign-matched to
    τ^res; ``j3_*`` the locked joint's true angle.
    """

    t: np.ndarray
    theta_l: np.ndarray
    theta_f: np.ndarray
    omega_l: np.ndarray
    omega_f: np.ndarray
    tau_l: np.ndarray
    tau_f: np.ndarray
    cmd_l: np.ndarray
    cmd_f: np.ndarray
    true_theta_l: np.ndarray
    true_theta_f: np.ndarray
    true_omega_l: np.ndarray
    true_omega_f: np.ndarray
    ext_l: np.ndarray
    ext_f: np.ndarray
    j3_l: np.ndarray
    j3_f: np.ndarray
    limits: dict[str, object]


def run_bilateral(
    scene: BilateralScene,
    operator: OperatorLike | None,
    duration: float,
    params: ControlParams = SIM_PARAMS,
    log_every: int = 1,
    controller: BilateralController | None = None,
    true_contact: bool = True,
) -> tuple[BilateralLog, BilateralController]:
    """Run ``duration`` seconds of four-channel bilateral control, one ``mj_step`` per period.

    The operator, if any, acts on the leader's learned joints through ``qfrc_applied``; it
    reads the leader's true state (it holds the arm).  Every ``log_every``-th period is
    logged; ``true_contact=False`` skips the (costly) true contact torque of the follower.
    ``controller`` runs on instead of a new one (its state carries over).
    """
    m = scene.model
    if abs(m.opt.timestep - params.dt) > 1e-12:
        raise ConfigError(f"model timestep {m.opt.timestep} != control period {params.dt}")
    hand = _BilateralRecorder(operator, params, log_every, true_contact, controller)
    n = int(round(duration / params.dt))
    ep = run_episode(_SceneOnly(scene), hand, n)
    rows = hand.rows
    cols = list(zip(*rows, strict=True)) if rows else [[] for _ in range(17)]
    arr = [np.asarray(c, dtype=float) for c in cols]
    log = BilateralLog(*arr, limits=ep.controller.sync_monitor().summary())
    return log, ep.controller


@dataclass
class DemoEpisode:
    """What one demonstration's loop produced (the rest is :func:`vfilc.runs.demos.run_demo`'s)."""

    times: np.ndarray  #: (n,) s
    signals: np.ndarray  #: (n, 42): per side and joint q, dq, tau as the controller saw them
    metrics: np.ndarray  #: (n, len(metric_names)) the task's metrics after each period
    failure: str  #: the first per-tick failure, '' if none
    failure_t: float
    controller: BilateralController
    states: np.ndarray | None = None  #: (frames, nq) float32 qpos every ``record_every`` ticks


def bilateral_episode(
    env,
    operator: OperatorLike,
    n_ticks: int,
    params: ControlParams = SIM_PARAMS,
    *,
    metric_names: Sequence[str] = (),
    on_tick: Callable[[object, float], None] | None = None,
    record_every: int = 0,
) -> DemoEpisode:
    """``n_ticks`` periods of a task under bilateral control with the operator on the leader
    (:func:`run_episode` with :class:`OperatorHand`).

    Per period: the controller, the servos, the operator's hand, ``mj_step``, the task's
    checks (the first per-tick failure is recorded, the run goes on), the task's metrics.
    ``on_tick(env, t)`` is called after each period (e.g. to render); with ``record_every``
    the whole state (``qpos``) is kept every that many ticks, before the period (videos).
    """
    hand = _DemoHand(operator, params, metric_names, on_tick)
    ep = run_episode(env, hand, n_ticks, record_every=record_every)
    return DemoEpisode(hand.times, hand.signals, hand.metrics, ep.failure, ep.failure_t,
                       ep.controller, ep.states)  # fmt: skip


# --- the follower alone: autonomous runs ---------------------------------------------------


class LeaderLike(Protocol):
    """The leader's side of an autonomous run: the learned model on its own clock."""

    def next_tick(self) -> int: ...  # pragma: no cover

    def step(self, controller: AutonomousController, tick: int) -> None: ...  # pragma: no cover


#: Called at each model step with (the episode's log, the tick): e.g. per-cycle feedback.
StepHook = Callable[[np.ndarray, int], None]


class ModelDrive:
    """The follower alone on ``leader``'s references (e.g. the learned model).

    The leader steps at the ticks its ``next_tick()`` names, and its references are held in
    between (zeroth-order hold); ``on_model_step(log, tick)`` runs before each of its steps
    (it may retime the leader).  The controller and the servos run in one compiled call; the
    log (:data:`TRAJECTORY_COLUMNS`) is what the controller sensed.  A period's time is
    ``k · dt``.
    """

    after: Callable[[int, float], None] | None = None

    def __init__(
        self,
        leader: LeaderLike,
        params: ControlParams = SIM_PARAMS,
        on_model_step: StepHook | None = None,
    ) -> None:
        self.leader = leader
        self.params = params
        self.on_model_step = on_model_step
        self._dt = params.dt

    def start(self, env, n_ticks: int) -> None:
        scene: FollowerScene = env.scene
        d, sv = scene.data, scene.servos
        ctrl = self.controller = AutonomousController(scene, self.params)
        self.log = np.full((n_ticks, len(TRAJECTORY_COLUMNS)), np.nan)
        self._next = self.leader.next_tick()
        # what the compiled step reads and writes, bound once (the arrays are views on MuJoCo's)
        self._args = (ctrl.state, ctrl.enc, ctrl.adr_follower, ctrl.reference, ctrl.p, ctrl.gt)
        self._servo_args = (d.qvel, sv.follower_index, sv.constants, d.ctrl, sv.hits[-1:])

    def clock(self, k: int) -> float:
        return k * self._dt

    def act(self, k: int, t: float) -> int:
        ctrl = self.controller
        if k == self._next:  # 1. references: the model's step
            if self.on_model_step is not None:
                self.on_model_step(self.log, k)
            self.leader.step(ctrl, k)
            self._next = self.leader.next_tick()
        st, enc, adr, ref, p, gt = self._args
        qvel, sidx, sconst, act_ctrl, hits = self._servo_args
        # 2. controller and 3a. servos
        flags = _autonomous_tick(st, enc, adr, ref, p, gt, self.log, k, t, qvel, sidx, sconst,
                                 act_ctrl, hits)  # fmt: skip
        if flags:
            ctrl.report(ctrl.follower, flags & 127, (flags >> 7) & 127, t)
        return flags & 127


@dataclass
class AutonomousEpisode:
    """What one autonomous episode's loop produced."""

    trajectory: np.ndarray  #: (ticks run, 22): t, follower q, dq, tau as sensed
    failure: str  #: the per-tick failure that ended it, '' if it ran its length
    controller: AutonomousController
    states: np.ndarray | None = None  #: (frames, nq) float32 qpos every ``record_every`` ticks


def autonomous_episode(
    env,
    leader: LeaderLike,
    n_ticks: int,
    params: ControlParams = SIM_PARAMS,
    on_model_step: StepHook | None = None,
    record_every: int = 0,
) -> AutonomousEpisode:
    """``n_ticks`` periods of the follower on ``leader``'s references, or until a failure
    (:func:`run_episode` with :class:`ModelDrive`).

    ``env`` is a task scene in autonomous mode (reset).  A task check that fails (simulation
    fault, lost or missed grasp) or, for the tasks whose criteria have it, a joint past the
    velocity limit ends the episode.  ``on_model_step(log, tick)`` runs before each model
    step (it may retime the leader); with ``record_every`` the whole state (``qpos``) is kept
    every that many ticks (videos).
    """
    drive = ModelDrive(leader, params, on_model_step)
    ep = run_episode(env, drive, n_ticks, record_every=record_every)
    return AutonomousEpisode(drive.log[: ep.ticks], ep.failure, ep.controller, ep.states)


class SourceDrive:
    """The follower alone on ``source(t) -> (θ_l, ω_l, τ_l)``, queried every period (no
    model clock); logs the time and the sensed follower angles.  A period's time is MuJoCo's
    clock."""

    after: Callable[[int, float], None] | None = None

    def __init__(self, source, params: ControlParams = SIM_PARAMS) -> None:
        self.source = source
        self.params = params

    def start(self, env, n_ticks: int) -> None:
        self._d, self._servos = env.scene.data, env.scene.servos
        self.controller = AutonomousController(env.scene, self.params)
        self.times, self.theta = np.empty(n_ticks), np.empty((n_ticks, _N))

    def clock(self, k: int) -> float:
        return self._d.time

    def act(self, k: int, t: float) -> int:
        ctrl = self.controller
        ctrl.reference[:] = self.source(t)
        self._servos.apply(ctrl.step(t))
        self.times[k] = t
        self.theta[k] = ctrl.follower.theta
        return 0


def run_autonomous(
    scene: BilateralScene | FollowerScene,
    source: Callable[[float], tuple[Sequence[float], Sequence[float], Sequence[float]]],
    duration: float,
    params: ControlParams = SIM_PARAMS,
) -> tuple[np.ndarray, np.ndarray, AutonomousController]:
    """The follower alone on ``source(t) -> (θ_l, ω_l, τ_l)``, queried every period (no task,
    no model clock); returns (t, θ_f, controller)."""
    drive = SourceDrive(source, params)
    n = int(round(duration / params.dt))
    ep = run_episode(_SceneOnly(scene), drive, n)
    return drive.times, drive.theta, ep.controller
