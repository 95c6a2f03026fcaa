"""The per-tick loop of every simulation, in one place and in one order.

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
from vfilc.sim.robot import BilateralScene, FollowerScene, _drive, contact_torque
from vfilc.sim.tasks.kernel import task_tick

__all__ = [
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
    τ^res) and the servos (:func:`vfilc.sim.robot._drive`).  Returns the controller's limit
    onsets."""
    flags = follower_step(st, enc, adr, ref, p, gt)
    log[k, 0] = t
    for i in range(7):
        log[k, 1 + i] = st[TH, i]
        log[k, 8 + i] = st[OM, i]
        log[k, 15 + i] = st[RES, i]
    _drive(st[CMD : CMD + 1], qvel, sidx[0], sidx[1], sconst[0], sconst[1], sconst[2, 0] > 0.0,
           ctrl, hits)  # fmt: skip
    return flags


# --- bilateral control ---------------------------------------------------------------------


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
    """
    m, d = scene.model, scene.data
    if abs(m.opt.timestep - params.dt) > 1e-12:
        raise ConfigError(f"model timestep {m.opt.timestep} != control period {params.dt}")
    ctrl = controller if controller is not None else BilateralController(scene, params)
    n = int(round(duration / params.dt))
    lead, fol = scene.leader, scene.follower
    lq, ld = np.array(lead.qpos), np.array(lead.dof)
    fq, fd = list(fol.qpos), list(fol.dof)
    if operator is not None:
        thd, omd = operator_targets(operator, n)
        k_h, b_h = np.asarray(operator.stiffness), np.asarray(operator.damping)
    rows: list[tuple] = []
    zero = np.zeros(_N)
    for k in range(n):
        t = d.time
        cmd = ctrl.step(t)  # 2. controller
        scene.servos.apply(cmd)  # 3. plant: servos ...
        if operator is not None:  # ... and the operator's hand on the leader
            _hand(d.qpos, d.qvel, lq, ld, thd[k], omd[k], k_h, b_h, d.qfrc_applied)
        if k % log_every == 0:
            lo, fo = ctrl.leader, ctrl.follower
            ext_f = -contact_torque(m, d, fol) if true_contact and d.ncon else zero
            tau_h = d.qfrc_applied[ld] if operator is not None else zero
            rows.append(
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
                    d.qpos[lq],
                    d.qpos[fq],
                    d.qvel[ld],
                    d.qvel[fd],
                    -tau_h,
                    ext_f,
                    d.qpos[lead.locked_qpos],
                    d.qpos[fol.locked_qpos],
                )  # fmt: skip
            )
        mujoco.mj_step(m, d)
    cols = list(zip(*rows, strict=True)) if rows else [[] for _ in range(17)]
    arr = [np.asarray(c, dtype=float) for c in cols]
    log = BilateralLog(*arr, limits=ctrl.sync_monitor().summary())
    return log, ctrl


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
    """``n_ticks`` periods of a task under bilateral control with the operator on the leader.

    Per period: the operator's hand, the controller, the servos, ``mj_step``, the task's
    checks (the first per-tick failure is recorded, the run goes on), the task's metrics.
    ``on_tick(env, t)`` is called after each period (e.g. to render); with ``record_every``
    the whole state (``qpos``) is kept every that many ticks, before the period (videos).
    """
    scene = env.scene
    m, d = scene.model, scene.data
    ctrl = BilateralController(scene, params)
    lead = scene.leader
    lq, ld = np.array(lead.qpos), np.array(lead.dof)
    thd, omd = operator_targets(operator, n_ticks)
    k_h, b_h = np.asarray(operator.stiffness), np.asarray(operator.damping)
    times = np.empty(n_ticks)
    sig = np.empty((n_ticks, 2 * _N * 3))
    met = np.empty((n_ticks, len(metric_names)))
    failure, failure_t = "", float("nan")
    lo, fo = ctrl.leader, ctrl.follower
    states: list[np.ndarray] = []
    for k in range(n_ticks):
        t = d.time
        if record_every and k % record_every == 0:
            states.append(d.qpos.astype(np.float32))
        cmd = ctrl.step(t)  # 2. controller
        scene.servos.apply(cmd)  # 3. plant: servos and the hand on the leader
        _hand(d.qpos, d.qvel, lq, ld, thd[k], omd[k], k_h, b_h, d.qfrc_applied)
        row = sig[k]
        row[0:21:3] = lo.theta
        row[1:21:3] = lo.omega
        row[2:21:3] = lo.tau_res
        row[21:42:3] = fo.theta
        row[22:42:3] = fo.omega
        row[23:42:3] = fo.tau_res
        mujoco.mj_step(m, d)
        why = env.check_failure(t, fo.theta, ctrl.monitor)  # 4. task checks
        if why and not failure:
            failure, failure_t = why, t
        if metric_names:
            mt = env.metrics()
            met[k] = [mt[n] for n in metric_names]
        times[k] = t
        if on_tick is not None:
            on_tick(env, t)
    ctrl.sync_monitor()
    kept = np.stack(states) if states else None
    return DemoEpisode(times, sig, met, failure, failure_t, ctrl, kept)


# --- autonomous runs -----------------------------------------------------------------------


class LeaderLike(Protocol):
    """The leader's side of an autonomous run: the learned model on its own clock."""

    def next_tick(self) -> int: ...  # pragma: no cover

    def step(self, controller: AutonomousController, tick: int) -> None: ...  # pragma: no cover


#: Called at each model step with (the episode's log, the tick): e.g. per-cycle feedback.
StepHook = Callable[[np.ndarray, int], None]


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
    """``n_ticks`` periods of the follower on ``leader``'s references, or until a failure.

    ``env`` is a task scene in autonomous mode (reset); the leader steps at the ticks its
    ``next_tick()`` names and its references are held in between (zeroth-order hold).  A
    task check that fails (simulation fault, lost or missed grasp) or, for the tasks whose
    criteria have it, a joint past the velocity limit ends the episode.
    ``on_model_step(log, tick)`` runs before each model step (it may retime the leader);
    with ``record_every`` the whole state (``qpos``) is kept every that many ticks (videos).
    """
    scene: FollowerScene = env.scene
    m, d = scene.model, scene.data
    ctrl = AutonomousController(scene, params)
    sv = scene.servos
    speed_fails = "speed_limit" in env.spec.failure_criteria
    log = np.full((n_ticks, len(TRAJECTORY_COLUMNS)), np.nan)
    nxt = leader.next_tick()
    # what the compiled steps read and write, bound once (the arrays are views on MuJoCo's)
    st, enc, adr, ref, p, gt = (
        ctrl.state,
        ctrl.enc,
        ctrl.adr_follower,
        ctrl.reference,
        ctrl.p,
        ctrl.gt,
    )
    qvel, sidx, sconst, act_ctrl = d.qvel, sv.follower_index, sv.constants, d.ctrl
    hits = sv.hits[-1:]  # the follower's row
    compiled = hasattr(env, "tick_args")  # a task scene; stand-ins check in Python (tick)
    if compiled:
        ts, (a1, a2, a3, a4, a5, a6, a7, a8, a9) = env._ts, env.tick_args
    step, dt = mujoco.mj_step, params.dt
    failure, k = "", 0
    states: list[np.ndarray] = []
    qpos = d.qpos
    with np.errstate(all="ignore"):
        for k in range(n_ticks):
            t = k * dt
            if record_every and k % record_every == 0:
                states.append(qpos.astype(np.float32))
            if k == nxt:  # 1. references: the model's step
                if on_model_step is not None:
                    on_model_step(log, k)
                leader.step(ctrl, k)
                nxt = leader.next_tick()
            # 2. controller and 3. servos
            flags = _autonomous_tick(st, enc, adr, ref, p, gt, log, k, t, qvel, sidx, sconst,
                                     act_ctrl, hits)  # fmt: skip
            step(m, d)  # 3. physics
            if flags:
                ctrl.report(ctrl.follower, flags & 127, (flags >> 7) & 127, t)
                if speed_fails and flags & 127:
                    failure = "speed_limit"
                    break
            if compiled:  # 4. task checks
                code = task_tick(ts, a1, a2, a3, a4, a5, a6, a7, a8, a9, t + dt)
                if code:
                    failure = env.handle(code)
                    if failure:
                        break
            else:
                failure = env.tick()
                if failure:
                    break
    ctrl.sync_monitor()
    kept = np.stack(states) if states else None
    return AutonomousEpisode(log[: k + 1], failure, ctrl, kept)


def run_autonomous(
    scene: BilateralScene | FollowerScene,
    source: Callable[[float], tuple[Sequence[float], Sequence[float], Sequence[float]]],
    duration: float,
    params: ControlParams = SIM_PARAMS,
) -> tuple[np.ndarray, np.ndarray, AutonomousController]:
    """The follower alone on ``source(t) -> (θ_l, ω_l, τ_l)``, queried every period (no task,
    no model clock); returns (t, θ_f, controller)."""
    m, d = scene.model, scene.data
    ctrl = AutonomousController(scene, params)
    n = int(round(duration / params.dt))
    ts, th = np.empty(n), np.empty((n, _N))
    for k in range(n):
        t = d.time
        ctrl.reference[:] = source(t)
        cmd = ctrl.step(t)
        scene.servos.apply(cmd)
        ts[k] = t
        th[k] = ctrl.follower.theta
        mujoco.mj_step(m, d)
    ctrl.sync_monitor()
    return ts, th, ctrl
