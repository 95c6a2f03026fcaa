"""DOB, RFOB and four-channel bilateral control of *Setup of Robots*, at 500 Hz.

Per joint of each arm (leader ``l``, follower ``f``), in the paper's symbols:

- the encoder angle θ (4096 counts/rev) gives the velocity ω by pseudo-differentiation,
  ``ω = g_v s/(s + g_v) θ``;
- the disturbance observer (DOB) estimates ``τ^dis = g/(s+g)(τ^cmd + gJω) − gJω`` with the
  nominal inertia J and cutoff g, and the command is ``τ^cmd = τ^ref + τ^dis``, so that the
  joint behaves as the nominal inertia, ``J θ̈ = τ^ref``;
- the reaction force observer (RFOB) removes the modelled parts from the same estimate,
  ``τ^res = g/(s+g)(τ^cmd + gJω − Dω − τ^g(θ)) − gJω``: viscous friction D and the
  *modelled* gravity τ^g, computed with ``mj_rne`` on the nominal arm from the sensed angles
  only (Coulomb friction, inertia variation and Coriolis terms stay in τ^res, as on hardware);
- the four-channel law realises ``θ_f − θ_l → 0`` and ``τ_f + τ_l → 0``:

  ``τ_l^ref = J/2·(Kp(θ_f − θ_l) + Kd(ω_f − ω_l)) + Kf/2·(−τ_l^res − τ_f^res)``
  ``τ_f^ref = J/2·(Kp(θ_l − θ_f) + Kd(ω_l − ω_f)) + Kf/2·(−τ_l^res − τ_f^res)``.

τ^res is the load torque the environment puts on the motor: a human pushing the leader in
+θ gives ``τ_l^res < 0``, the follower pushing an object in +θ gives ``τ_f^res > 0``.  In
MuJoCo terms ``τ^res`` estimates ``−qfrc`` of the external forces (contact or operator).

In autonomous mode (bilateral control-based imitation learning) a reference source, e.g.
the learned model, supplies the leader's (θ, ω, τ) and only the follower is controlled.

Everything runs on plain Python floats: on 7 joints this is ~3x cheaper than numpy.  The
velocity limit (4.8171 rad/s) is monitored on the estimated velocity and reported as a
``speed_limit`` event; commands beyond the stall torque are clipped and reported as
``torque_saturation``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Protocol

import mujoco
import numpy as np

from vfilc.config import (
    BILATERAL_KD,
    BILATERAL_KF,
    BILATERAL_KP,
    CONTROL_DT,
    LEARNED_JOINTS,
    NOMINAL_INERTIA,
    OBSERVER_CUTOFF,
    TORQUE_LIMIT,
    VELOCITY_CUTOFF,
    VELOCITY_LIMIT,
    VISCOUS_FRICTION,
    ConfigError,
)
from vfilc.robot import (
    ArmIndex,
    BilateralScene,
    contact_torque,
    load_arm_model,
    quantize,
)

__all__ = [
    "ControlParams",
    "REFERENCE_PARAMS",
    "SIM_PARAMS",
    "SIM_OBSERVER_CUTOFF",
    "SIM_J1_INERTIA",
    "GravityModel",
    "JointObserver",
    "LimitEvent",
    "LimitMonitor",
    "BilateralController",
    "AutonomousController",
    "LeaderSource",
    "OperatorLike",
    "BilateralLog",
    "run_bilateral",
    "run_autonomous",
]

_N = len(LEARNED_JOINTS)


def _tuple7(value: object, name: str) -> tuple[float, ...]:
    items = tuple(float(v) for v in value)  # type: ignore[union-attr]
    if len(items) != _N or not all(math.isfinite(v) for v in items):
        raise ConfigError(f"{name} needs {_N} finite numbers ({LEARNED_JOINTS}), got {value!r}")
    return items


@dataclass(frozen=True)
class ControlParams:
    """Per-joint controller parameters, ordered as ``LEARNED_JOINTS``.

    ``inertia`` J, ``friction`` D, ``kp``, ``kd``, ``kf``, observer cutoff ``g`` (rad/s),
    ``velocity_cutoff`` g_v of the pseudo-differentiation (rad/s), ``torque_limit`` (N·m),
    ``velocity_limit`` (rad/s) and the control period ``dt`` (s).
    """

    inertia: tuple[float, ...] = NOMINAL_INERTIA
    friction: tuple[float, ...] = VISCOUS_FRICTION
    kp: tuple[float, ...] = BILATERAL_KP
    kd: tuple[float, ...] = BILATERAL_KD
    kf: tuple[float, ...] = BILATERAL_KF
    g: tuple[float, ...] = OBSERVER_CUTOFF
    velocity_cutoff: float = VELOCITY_CUTOFF
    torque_limit: tuple[float, ...] = TORQUE_LIMIT
    velocity_limit: float = VELOCITY_LIMIT
    dt: float = CONTROL_DT

    def __post_init__(self) -> None:
        for key in ("inertia", "friction", "kp", "kd", "kf", "g", "torque_limit"):
            values = _tuple7(getattr(self, key), key)
            strict = key in ("inertia", "g", "torque_limit")
            if min(values) < 0.0 or (strict and min(values) <= 0.0):
                bound = "> 0" if strict else ">= 0"
                raise ConfigError(f"{key} must be {bound} on every joint, got {values}")
            object.__setattr__(self, key, values)
        for key in ("velocity_cutoff", "velocity_limit", "dt"):
            v = getattr(self, key)
            if not isinstance(v, int | float) or not math.isfinite(v) or v <= 0.0:
                raise ConfigError(f"{key} must be a finite number > 0, got {v!r}")
            object.__setattr__(self, key, float(v))

    def with_(self, **changes: object) -> ControlParams:
        """A copy with some fields replaced (validated again)."""
        return replace(self, **changes)  # type: ignore[arg-type]


#: The hardware values of the reference sheet (Saigusa et al.'s lineage), unchanged.
REFERENCE_PARAMS: ControlParams = ControlParams()
#: DOB/RFOB cutoff the simulation uses instead of the hardware's 15-20 rad/s (rad/s).
SIM_OBSERVER_CUTOFF: float = 40.0
#: Nominal inertia of J1 in the simulation (kg·m²): the simulated arm's J1 inertia at the home
#: posture is 0.056 (links 0.051 + assumed armature 0.005), 4.5x the hardware's 0.012258.
SIM_J1_INERTIA: float = 0.05
#: What the simulation uses: the reference D, Kp, Kd, Kf and J (J1 excepted), the DOB/RFOB
#: cutoff raised to 40 rad/s on every axis and J1's nominal inertia matched to the simulated
#: arm.  The simulated servo has no current-loop or bus delay (what bounds g on hardware); the
#: faster observer halves the tracking error that the URDF's Coulomb friction (0.2 N·m)
#: causes with g = 15-20 rad/s; with J1 = 0.012 the RFOB reads the missing inertia as an
#: external torque and the follower's J1 overshoots the leader (6 rad/s at 1 Hz).  See
#: assets/crane_x7/README.md for the numbers.
SIM_PARAMS: ControlParams = REFERENCE_PARAMS.with_(
    g=(SIM_OBSERVER_CUTOFF,) * _N, inertia=(SIM_J1_INERTIA,) + NOMINAL_INERTIA[1:]
)


class GravityModel:
    """Modelled gravity torque τ^g(θ) of the learned joints from *sensed* angles.

    Runs ``mj_rne`` (zero velocity, zero acceleration) on a separate nominal copy of the bare
    arm; it never reads the simulated arm's true state.  J3 is taken at its locked angle 0 and
    finger B at the gripper angle; the gripper entry includes finger B's share.
    """

    def __init__(self, model: mujoco.MjModel | None = None) -> None:
        self.model = model if model is not None else load_arm_model()
        self.data = mujoco.MjData(self.model)
        names = ("j1", "j2", "j3", "j4", "j5", "j6", "j7", "grip", "grip_mimic")
        adr = [
            int(self.model.jnt_dofadr[mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, n)])
            for n in names
        ]
        if adr != list(range(9)) or self.model.nq != 9:
            raise ConfigError("nominal arm must have the nine joints of crane_x7.xml in order")
        self._out = np.zeros(self.model.nv)
        self._q = [0.0] * 9

    def __call__(self, theta: Sequence[float]) -> list[float]:
        """Gravity torque (N·m) on j1 j2 j4 j5 j6 j7 grip at angles ``theta``."""
        q = self._q
        q[0], q[1], q[3], q[4], q[5], q[6], q[7], q[8] = (
            theta[0],
            theta[1],
            theta[2],
            theta[3],
            theta[4],
            theta[5],
            theta[6],
            theta[6],
        )
        m, d = self.model, self.data
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_rne(m, d, 0, self._out)
        o = self._out.tolist()
        return [o[0], o[1], o[3], o[4], o[5], o[6], o[7] + o[8]]


@dataclass(frozen=True)
class LimitEvent:
    """One onset of a limit: ``kind`` is ``speed_limit`` or ``torque_saturation``."""

    time: float
    arm: str
    joint: str
    kind: str
    value: float


@dataclass
class LimitMonitor:
    """Records limit onsets and counts the control steps spent at each limit."""

    events: list[LimitEvent] = field(default_factory=list)
    speed_steps: dict[str, int] = field(default_factory=dict)
    saturation_steps: dict[str, int] = field(default_factory=dict)
    peak_speed: dict[str, float] = field(default_factory=dict)

    @property
    def speed_limit(self) -> bool:
        """True once any joint exceeded the velocity limit: the task's ``speed_limit`` failure."""
        return any(e.kind == "speed_limit" for e in self.events)

    @property
    def saturated(self) -> bool:
        """True once any command was clipped at the stall torque."""
        return any(e.kind == "torque_saturation" for e in self.events)

    def first(self, kind: str) -> LimitEvent | None:
        """The earliest event of ``kind``, or None."""
        for e in self.events:
            if e.kind == kind:
                return e
        return None

    def summary(self) -> dict[str, object]:
        """Flags, first onsets and step counts, for reports."""
        fs, ft = self.first("speed_limit"), self.first("torque_saturation")
        return {
            "speed_limit": self.speed_limit,
            "first_speed_limit": None if fs is None else (fs.time, fs.arm, fs.joint, fs.value),
            "torque_saturation": self.saturated,
            "first_saturation": None if ft is None else (ft.time, ft.arm, ft.joint, ft.value),
            "speed_steps": dict(self.speed_steps),
            "saturation_steps": dict(self.saturation_steps),
            "peak_speed": dict(self.peak_speed),
        }


class JointObserver:
    """Encoder, pseudo-differentiation, DOB and RFOB of one arm's learned joints.

    After :meth:`sense`, ``theta``, ``omega``, ``tau_dis`` and ``tau_res`` hold the sensed
    angle, velocity, disturbance and reaction torque; :meth:`command` clips ``τ^ref + τ^dis``
    at the stall torque and remembers it for the next DOB update.
    """

    def __init__(
        self,
        name: str,
        arm: ArmIndex,
        params: ControlParams,
        gravity: GravityModel,
        monitor: LimitMonitor,
    ) -> None:
        self.name = name
        self.arm = arm
        self.params = params
        self.gravity = gravity
        self.monitor = monitor
        p = params
        dt = p.dt
        self._J = list(p.inertia)
        self._D = list(p.friction)
        self._gJ = [g * j for g, j in zip(p.g, p.inertia, strict=True)]
        # backward-Euler first-order low-pass: y <- a*y + b*u with a = 1/(1+g dt), b = g dt a
        self._a = [1.0 / (1.0 + g * dt) for g in p.g]
        self._b = [g * dt / (1.0 + g * dt) for g in p.g]
        gv = p.velocity_cutoff
        self._va = 1.0 / (1.0 + gv * dt)
        self._vb = gv / (1.0 + gv * dt)
        self._lim = list(p.torque_limit)
        self._vlim = p.velocity_limit
        self._qadr = list(arm.qpos)
        self._names = list(LEARNED_JOINTS)
        self._over_speed = [False] * _N
        self._over_torque = [False] * _N
        self.theta = [0.0] * _N
        self.omega = [0.0] * _N
        self.tau_dis = [0.0] * _N
        self.tau_res = [0.0] * _N
        self.tau_grav = [0.0] * _N
        self.tau_cmd = [0.0] * _N
        self._zd = [0.0] * _N
        self._zr = [0.0] * _N

    def reset(self, qpos: Sequence[float]) -> None:
        """Start at rest at the sensed angles of ``qpos``, holding against modelled gravity."""
        self.theta = [quantize(qpos[a]) for a in self._qadr]
        self.omega = [0.0] * _N
        self.tau_grav = self.gravity(self.theta)
        self.tau_cmd = list(self.tau_grav)
        self.tau_dis = list(self.tau_grav)
        self._zd = list(self.tau_grav)
        self.tau_res = [0.0] * _N
        self._zr = [0.0] * _N
        self._over_speed = [False] * _N
        self._over_torque = [False] * _N

    def sense(self, qpos: Sequence[float], t: float) -> None:
        """Read the encoders (from the full ``qpos`` list) and update ω, τ^dis, τ^res."""
        va, vb = self._va, self._vb
        theta_old, omega = self.theta, self.omega
        theta = [quantize(qpos[a]) for a in self._qadr]
        tg = self.gravity(theta)
        a, b, gJ, D = self._a, self._b, self._gJ, self._D
        zd, zr, cmd = self._zd, self._zr, self.tau_cmd
        dis, res = self.tau_dis, self.tau_res
        vlim = self._vlim
        for i in range(_N):
            w = va * omega[i] + vb * (theta[i] - theta_old[i])
            omega[i] = w
            u = cmd[i] + gJ[i] * w
            zd[i] = a[i] * zd[i] + b[i] * u
            dis[i] = zd[i] - gJ[i] * w
            zr[i] = a[i] * zr[i] + b[i] * (u - D[i] * w - tg[i])
            res[i] = zr[i] - gJ[i] * w
            over = w > vlim or w < -vlim
            if over:
                self._speed(i, w, t)
            elif self._over_speed[i]:
                self._over_speed[i] = False
        self.theta = theta
        self.tau_grav = tg

    def _speed(self, i: int, w: float, t: float) -> None:
        mon, name = self.monitor, self._names[i]
        key = f"{self.name}_{name}"
        mon.speed_steps[key] = mon.speed_steps.get(key, 0) + 1
        if abs(w) > mon.peak_speed.get(key, 0.0):
            mon.peak_speed[key] = abs(w)
        if not self._over_speed[i]:
            self._over_speed[i] = True
            mon.events.append(LimitEvent(t, self.name, name, "speed_limit", w))

    def command(self, tau_ref: Sequence[float], t: float) -> list[float]:
        """τ^cmd = τ^ref + τ^dis, clipped at the stall torque; returns the applied command."""
        dis, lim, cmd = self.tau_dis, self._lim, self.tau_cmd
        for i in range(_N):
            c = tau_ref[i] + dis[i]
            m = lim[i]
            if c > m or c < -m:
                c = m if c > 0.0 else -m
                self._saturate(i, tau_ref[i] + dis[i], t)
            elif self._over_torque[i]:
                self._over_torque[i] = False
            cmd[i] = c
        return cmd

    def _saturate(self, i: int, c: float, t: float) -> None:
        mon, name = self.monitor, self._names[i]
        key = f"{self.name}_{name}"
        mon.saturation_steps[key] = mon.saturation_steps.get(key, 0) + 1
        if not self._over_torque[i]:
            self._over_torque[i] = True
            mon.events.append(LimitEvent(t, self.name, name, "torque_saturation", c))


class BilateralController:
    """Four-channel bilateral control of ``scene.leader`` and ``scene.follower`` at 500 Hz.

    Call :meth:`step` once per control period, before ``mj_step``: it senses both arms,
    updates DOB/RFOB, computes τ^ref with the four-channel law and writes ``data.ctrl``.
    """

    def __init__(
        self,
        scene: BilateralScene,
        params: ControlParams = SIM_PARAMS,
        gravity: GravityModel | None = None,
    ) -> None:
        self.scene = scene
        self.params = params
        self.monitor = LimitMonitor()
        grav = gravity if gravity is not None else GravityModel()
        self.leader = JointObserver("leader", scene.leader, params, grav, self.monitor)
        self.follower = JointObserver("follower", scene.follower, params, grav, self.monitor)
        self._hJKp = [j * k / 2.0 for j, k in zip(params.inertia, params.kp, strict=True)]
        self._hJKd = [j * k / 2.0 for j, k in zip(params.inertia, params.kd, strict=True)]
        self._hKf = [k / 2.0 for k in params.kf]
        self._act_l = list(scene.leader.actuator)
        self._act_f = list(scene.follower.actuator)
        self._contiguous = self._act_l + self._act_f == list(range(2 * _N)) and scene.model.nu == (
            2 * _N
        )
        self.reset()

    def reset(self) -> None:
        """Initialise both observers at rest from the current encoder readings."""
        q = self.scene.data.qpos.tolist()
        self.leader.reset(q)
        self.follower.reset(q)
        self._write()

    def step(self) -> None:
        """One control period: sense, observe, four-channel law, command."""
        d = self.scene.data
        t = d.time
        q = d.qpos.tolist()
        lo, fo = self.leader, self.follower
        lo.sense(q, t)
        fo.sense(q, t)
        tl, tf, wl, wf = lo.theta, fo.theta, lo.omega, fo.omega
        rl, rf = lo.tau_res, fo.tau_res
        kp, kd, kf = self._hJKp, self._hJKd, self._hKf
        ref_l = [0.0] * _N
        ref_f = [0.0] * _N
        for i in range(_N):
            pos = kp[i] * (tf[i] - tl[i]) + kd[i] * (wf[i] - wl[i])
            frc = -kf[i] * (rl[i] + rf[i])
            ref_l[i] = pos + frc
            ref_f[i] = frc - pos
        lo.command(ref_l, t)
        fo.command(ref_f, t)
        self._write()

    def _write(self) -> None:
        d = self.scene.data
        if self._contiguous:
            d.ctrl[:] = self.leader.tau_cmd + self.follower.tau_cmd
        else:
            for a, c in zip(self._act_l, self.leader.tau_cmd, strict=True):
                d.ctrl[a] = c
            for a, c in zip(self._act_f, self.follower.tau_cmd, strict=True):
                d.ctrl[a] = c


class LeaderSource(Protocol):
    """What replaces the leader in autonomous mode: (θ_l, ω_l, τ_l^res) at time t."""

    def __call__(
        self, t: float
    ) -> tuple[Sequence[float], Sequence[float], Sequence[float]]: ...  # pragma: no cover


class AutonomousController:
    """The follower alone, its leader replaced by a reference source (e.g. the learned model).

    The four-channel follower law is used with the source's θ_l, ω_l and τ_l^res as the
    references: ``τ_f^ref = J/2·(Kp(θ̂_l − θ_f) + Kd(ω̂_l − ω_f)) − Kf/2·(τ̂_l + τ_f^res)``.
    The leader arm of the scene, if present, is left unactuated.
    """

    def __init__(
        self,
        scene: BilateralScene,
        source: LeaderSource,
        params: ControlParams = SIM_PARAMS,
        gravity: GravityModel | None = None,
    ) -> None:
        self.scene = scene
        self.source = source
        self.params = params
        self.monitor = LimitMonitor()
        grav = gravity if gravity is not None else GravityModel()
        self.follower = JointObserver("follower", scene.follower, params, grav, self.monitor)
        self._hJKp = [j * k / 2.0 for j, k in zip(params.inertia, params.kp, strict=True)]
        self._hJKd = [j * k / 2.0 for j, k in zip(params.inertia, params.kd, strict=True)]
        self._hKf = [k / 2.0 for k in params.kf]
        self.reset()

    def reset(self) -> None:
        """Initialise the follower's observer at rest from its encoders."""
        self.follower.reset(self.scene.data.qpos.tolist())
        self._write()

    def step(self) -> None:
        """One control period with the source's references at the current time."""
        d = self.scene.data
        t = d.time
        fo = self.follower
        fo.sense(d.qpos.tolist(), t)
        th, om, tr = self.source(t)
        tf, wf, rf = fo.theta, fo.omega, fo.tau_res
        kp, kd, kf = self._hJKp, self._hJKd, self._hKf
        ref = [0.0] * _N
        for i in range(_N):
            ref[i] = kp[i] * (th[i] - tf[i]) + kd[i] * (om[i] - wf[i]) - kf[i] * (tr[i] + rf[i])
        fo.command(ref, t)
        self._write()

    def _write(self) -> None:
        d = self.scene.data
        for a, c in zip(self.scene.follower.actuator, self.follower.tau_cmd, strict=True):
            d.ctrl[a] = c


class OperatorLike(Protocol):
    """Anything that returns the operator's joint torques on the leader at time t."""

    def torque(
        self, t: float, theta: Sequence[float], omega: Sequence[float]
    ) -> list[float]: ...  # pragma: no cover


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
    n_steps = int(round(duration / params.dt))
    lq, ld = list(scene.leader.qpos), list(scene.leader.dof)
    fq, fd = list(scene.follower.qpos), list(scene.follower.dof)
    rows: list[tuple] = []
    zero = [0.0] * _N
    tau_h = zero
    for k in range(n_steps):
        ctrl.step()
        if operator is not None:
            qp = d.qpos.tolist()
            qv = d.qvel.tolist()
            tau_h = operator.torque(d.time, [qp[a] for a in lq], [qv[a] for a in ld])
            for a, v in zip(ld, tau_h, strict=True):
                d.qfrc_applied[a] = v
        if k % log_every == 0:
            lo, fo = ctrl.leader, ctrl.follower
            qp = d.qpos.tolist()
            qv = d.qvel.tolist()
            ext_f = (
                (-contact_torque(m, d, scene.follower)).tolist()
                if true_contact and d.ncon
                else zero
            )
            rows.append(
                (
                    d.time,
                    lo.theta,
                    fo.theta,
                    list(lo.omega),
                    list(fo.omega),
                    list(lo.tau_res),
                    list(fo.tau_res),
                    list(lo.tau_cmd),
                    list(fo.tau_cmd),
                    [qp[a] for a in lq],
                    [qp[a] for a in fq],
                    [qv[a] for a in ld],
                    [qv[a] for a in fd],
                    [-v for v in tau_h],
                    ext_f,
                    qp[scene.leader.locked_qpos],
                    qp[scene.follower.locked_qpos],
                )
            )
        mujoco.mj_step(m, d)
    cols = list(zip(*rows, strict=True)) if rows else [[] for _ in range(17)]
    arr = [np.asarray(c, dtype=float) for c in cols]
    log = BilateralLog(*arr, limits=ctrl.monitor.summary())
    return log, ctrl


def run_autonomous(
    scene: BilateralScene,
    source: LeaderSource,
    duration: float,
    params: ControlParams = SIM_PARAMS,
) -> tuple[np.ndarray, np.ndarray, AutonomousController]:
    """Run the follower alone on ``source``'s references; returns (t, θ_f, controller)."""
    m, d = scene.model, scene.data
    ctrl = AutonomousController(scene, source, params)
    n_steps = int(round(duration / params.dt))
    ts, th = [], []
    for _ in range(n_steps):
        ctrl.step()
        ts.append(d.time)
        th.append(list(ctrl.follower.theta))
        mujoco.mj_step(m, d)
    return np.asarray(ts), np.asarray(th), ctrl
