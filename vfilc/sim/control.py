"""DOB, RFOB and four-channel bilateral control of *Setup of Robots*, at 500 Hz.

Per joint of each arm (leader ``l``, follower ``f``), in the paper's symbols:

- the encoder angle θ (4096 counts/rev, read over the servo bus one control period late,
  see :mod:`vfilc.sim.robot`) gives the velocity ω by pseudo-differentiation,
  ``ω = g_v s/(s + g_v) θ``;
- the disturbance observer (DOB) estimates ``τ^dis = g/(s+g)(τ^cmd + gJω) − gJω`` with the
  nominal inertia J and cutoff g, and the command is ``τ^cmd = τ^ref + τ^dis``, so that the
  joint behaves as the nominal inertia, ``J θ̈ = τ^ref``;
- the reaction force observer (RFOB) removes the modelled parts from the same estimate,
  ``τ^res = g/(s+g)(τ^cmd + gJω − Dω − τ^g(θ)) − gJω``: viscous friction D and the
  *modelled* gravity τ^g of a nominal copy of the arm at the sensed angles (Coulomb
  friction, inertia variation, Coriolis terms and the servos' torque-speed limits stay in
  τ^res, as on hardware);
- the four-channel law realises ``θ_f − θ_l → 0`` and ``τ_f + τ_l → 0``:

  ``τ_l^ref = J/2·(Kp(θ_f − θ_l) + Kd(ω_f − ω_l)) + Kf/2·(−τ_l^res − τ_f^res)``
  ``τ_f^ref = J/2·(Kp(θ_l − θ_f) + Kd(ω_l − ω_f)) + Kf/2·(−τ_l^res − τ_f^res)``.

τ^res is the load torque the environment puts on the motor: a human pushing the leader in
+θ gives ``τ_l^res < 0``, the follower pushing an object in +θ gives ``τ_f^res > 0``.

In autonomous mode (bilateral control-based imitation learning) a reference source, e.g.
the learned model, supplies the leader's (θ, ω, τ) and only the follower is controlled.

What a controller sees is what the real one sees: the encoder counts the servo bus
delivers and its own commands.  It never reads MuJoCo's state; the servo that turns its
command into torque (and the torque-speed limit that comes with it) belongs to the plant
(:class:`vfilc.sim.robot.Servos`).  The arithmetic runs in compiled kernels (numba), one call per
control period for both arms; the velocity limit (4.8171 rad/s) is monitored on the
estimated velocity and reported as a ``speed_limit`` event, commands beyond the stall
torque are clipped and reported as ``torque_saturation``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Protocol

import mujoco
import numba
import numpy as np

from vfilc.core.config import (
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
from vfilc.sim.robot import ENCODER_RESOLUTION, BilateralScene, FollowerScene, load_arm_model

__all__ = [
    "ControlParams",
    "REFERENCE_PARAMS",
    "SIM_PARAMS",
    "SIM_OBSERVER_CUTOFF",
    "SIM_J1_INERTIA",
    "GravityModel",
    "ArmObserver",
    "LimitEvent",
    "LimitMonitor",
    "BilateralController",
    "AutonomousController",
    "LeaderSource",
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


#: The hardware values as published for this lineage of CRANE-X7 bilateral control (the
#: sources are listed in config.py and assets/crane_x7/README.md), unchanged.
REFERENCE_PARAMS: ControlParams = ControlParams()
#: DOB/RFOB cutoff the simulation uses instead of the hardware's 15-20 rad/s (rad/s).
SIM_OBSERVER_CUTOFF: float = 40.0
#: Nominal inertia of J1 in the simulation (kg·m²): the simulated arm's J1 inertia at the home
#: posture is 0.056 (links 0.051 + assumed armature 0.005), 4.5x the hardware's 0.012258.
SIM_J1_INERTIA: float = 0.05
#: What the simulation uses: the reference D, Kp, Kd, Kf and J (J1 excepted), the DOB/RFOB
#: cutoff raised to 40 rad/s on every axis and J1's nominal inertia matched to the simulated
#: arm.  The faster observer halves the tracking error that the URDF's Coulomb friction
#: (0.2 N·m) causes with g = 15-20 rad/s; with J1 = 0.012 the RFOB reads the missing inertia
#: as an external torque and the follower's J1 overshoots the leader (6 rad/s at 1 Hz).  See
#: assets/crane_x7/README.md for the numbers.
SIM_PARAMS: ControlParams = REFERENCE_PARAMS.with_(
    g=(SIM_OBSERVER_CUTOFF,) * _N, inertia=(SIM_J1_INERTIA,) + NOMINAL_INERTIA[1:]
)


# --- the nominal gravity model ----------------------------------------------------------

# Columns of the gravity table (one row per body of the nominal arm).
_G_PARENT, _G_POS, _G_IPOS, _G_MASS, _G_AXIS, _G_Q = 0, 1, 4, 7, 8, 11
#: bodies of j1 j2 j4 j5 j6 j7 grip grip_mimic in crane_x7.xml (checked by GravityModel)
_GRAV_BODIES = (3, 4, 6, 7, 8, 9, 10, 11)


@numba.njit(cache=True)
def _gravity_kernel(theta9, gt, grav, out):  # pragma: no cover - compiled
    """Gravity torque (``mj_rne`` at rest) of a serial tree of hinges at the angles ``theta9``.

    Row ``b`` of the table ``gt``: parent, offset in the parent (identity body frames),
    centre of mass, mass, joint axis, index into ``theta9`` (< 0: no joint).  ``out[b]`` gets
    the torque of body ``b``'s joint that holds the subtree against ``grav``.
    """
    nb = gt.shape[0]
    rot = np.zeros((nb, 3, 3))
    xp = np.zeros((nb, 3))
    sm = np.zeros(nb)
    smc = np.zeros((nb, 3))
    for i in range(3):
        rot[0, i, i] = 1.0
    for b in range(1, nb):
        p = int(gt[b, _G_PARENT])
        for i in range(3):
            xp[b, i] = xp[p, i]
            for j in range(3):
                xp[b, i] += rot[p, i, j] * gt[b, _G_POS + j]
        k = int(gt[b, _G_Q])
        if k >= 0:
            c, s = math.cos(theta9[k]), math.sin(theta9[k])
            ux, uy, uz = gt[b, _G_AXIS], gt[b, _G_AXIS + 1], gt[b, _G_AXIS + 2]
            r = np.empty((3, 3))
            r[0, 0] = c + ux * ux * (1 - c)
            r[0, 1] = ux * uy * (1 - c) - uz * s
            r[0, 2] = ux * uz * (1 - c) + uy * s
            r[1, 0] = uy * ux * (1 - c) + uz * s
            r[1, 1] = c + uy * uy * (1 - c)
            r[1, 2] = uy * uz * (1 - c) - ux * s
            r[2, 0] = uz * ux * (1 - c) - uy * s
            r[2, 1] = uz * uy * (1 - c) + ux * s
            r[2, 2] = c + uz * uz * (1 - c)
            for i in range(3):
                for j in range(3):
                    rot[b, i, j] = (
                        rot[p, i, 0] * r[0, j] + rot[p, i, 1] * r[1, j] + rot[p, i, 2] * r[2, j]
                    )
        else:
            rot[b] = rot[p]
        m = gt[b, _G_MASS]
        sm[b] = m
        for i in range(3):
            com = xp[b, i]
            for j in range(3):
                com += rot[b, i, j] * gt[b, _G_IPOS + j]
            smc[b, i] = m * com
    # subtree mass and first moment, accumulated from the leaves (children follow parents)
    for b in range(nb - 1, 0, -1):
        p = int(gt[b, _G_PARENT])
        sm[p] += sm[b]
        for i in range(3):
            smc[p, i] += smc[b, i]
    for b in range(nb):
        out[b] = 0.0
        if gt[b, _G_Q] < 0:
            continue
        # world axis, and the moment of the subtree's weight about the joint
        a = np.zeros(3)
        for i in range(3):
            for j in range(3):
                a[i] += rot[b, i, j] * gt[b, _G_AXIS + j]
        r0 = smc[b, 0] - sm[b] * xp[b, 0]
        r1 = smc[b, 1] - sm[b] * xp[b, 1]
        r2 = smc[b, 2] - sm[b] * xp[b, 2]
        m0 = r1 * grav[2] - r2 * grav[1]
        m1 = r2 * grav[0] - r0 * grav[2]
        m2 = r0 * grav[1] - r1 * grav[0]
        out[b] = -(a[0] * m0 + a[1] * m1 + a[2] * m2)


class GravityModel:
    """Modelled gravity torque τ^g(θ) of the learned joints from *sensed* angles.

    The nominal arm is the bare ``crane_x7.xml`` (never the simulated scene): its kinematic
    tree, masses and centres of mass are read once into a table, and the torque that holds
    it at rest at the sensed angles (what ``mj_rne`` computes with zero velocity and
    acceleration) is evaluated in a compiled kernel.  J3 is taken at its locked angle 0 and
    finger B at the gripper angle; the gripper entry includes finger B's share.
    """

    def __init__(self, model: mujoco.MjModel | None = None) -> None:
        self.model = model if model is not None else load_arm_model()
        m = self.model
        names = ("j1", "j2", "j3", "j4", "j5", "j6", "j7", "grip", "grip_mimic")
        nb = m.nbody
        parent = np.asarray(m.body_parentid)
        if np.any(parent[1:] >= np.arange(1, nb)):
            raise ConfigError("nominal arm bodies must follow their parents")
        if np.any(np.abs(m.body_quat - [1.0, 0.0, 0.0, 0.0]) > 1e-12):
            raise ConfigError("the gravity model expects identity body frames")
        gt = np.zeros((nb, 12))
        gt[:, _G_PARENT] = parent
        gt[:, _G_POS : _G_POS + 3] = m.body_pos
        gt[:, _G_IPOS : _G_IPOS + 3] = m.body_ipos  # inertial frames only turn the inertia
        gt[:, _G_MASS] = m.body_mass
        gt[:, _G_Q] = -1.0
        bodies = []
        for k, n in enumerate(names):
            j = m.joint(n).id
            if m.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE or np.any(m.jnt_pos[j] != 0.0):
                raise ConfigError("the gravity model expects hinges at the body origins")
            b = int(m.jnt_bodyid[j])
            gt[b, _G_AXIS : _G_AXIS + 3] = m.jnt_axis[j]
            gt[b, _G_Q] = k
            bodies.append(b)
        if tuple(b for b, n in zip(bodies, names, strict=True) if n != "j3") != _GRAV_BODIES:
            raise ConfigError(f"nominal arm bodies {bodies} differ from the compiled layout")
        self.table = gt
        self.gravity = np.asarray(m.opt.gravity, dtype=float).copy()
        self._theta9 = np.zeros(9)
        self._out = np.zeros(nb)

    def __call__(self, theta: Sequence[float]) -> np.ndarray:
        """Gravity torque (N·m) on j1 j2 j4 j5 j6 j7 grip at angles ``theta``."""
        t9 = self._theta9
        t9[[0, 1, 3, 4, 5, 6, 7, 8]] = [*theta[:6], theta[6], theta[6]]
        _gravity_kernel(t9, self.table, self.gravity, self._out)
        o = self._out[list(_GRAV_BODIES)]
        return np.array([*o[:6], o[6] + o[7]])


# --- limit reports ---------------------------------------------------------------------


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


# --- one arm's observers ------------------------------------------------------------------

# Rows of an arm's state array (each row one value per learned joint).
TH, OM, ZD, ZR, DIS, RES, GRAV, CMD, REF, OVER_W, OVER_T, N_W, N_T, PEAK_W = range(14)
_ROWS = 14
# Rows of the parameter array; the last row holds the scalars.
P_A, P_B, P_GJ, P_D, P_LIM, P_KP, P_KD, P_KF, P_SCALARS = range(9)
# Columns of the scalar row: velocity filter a and b, velocity limit, encoder resolution,
# gravity vector.
S_VA, S_VB, S_VLIM, S_RES, S_GRAV = 0, 1, 2, 3, 4


@numba.njit(cache=True)
def _sense(s, enc, adr, p, gt):  # pragma: no cover - compiled
    """Encoders -> θ, ω, τ^g, τ^dis, τ^res of one arm; returns the joints newly over the
    velocity limit as a bit mask (bit i: joint i)."""
    va, vb = p[P_SCALARS, S_VA], p[P_SCALARS, S_VB]
    vlim, res = p[P_SCALARS, S_VLIM], p[P_SCALARS, S_RES]
    for i in range(7):
        th = round(enc[adr[i]] / res) * res
        w = va * s[OM, i] + vb * (th - s[TH, i])
        s[TH, i] = th
        s[OM, i] = w
    g9 = np.empty(9)
    g9[0] = s[TH, 0]
    g9[1] = s[TH, 1]
    g9[2] = 0.0
    for i in range(2, 7):
        g9[i + 1] = s[TH, i]
    g9[8] = s[TH, 6]
    gout = np.empty(gt.shape[0])
    _gravity_kernel(g9, gt, p[P_SCALARS, S_GRAV : S_GRAV + 3], gout)
    for i in range(6):
        s[GRAV, i] = gout[_GRAV_BODIES[i]]
    s[GRAV, 6] = gout[_GRAV_BODIES[6]] + gout[_GRAV_BODIES[7]]
    onset = 0
    for i in range(7):
        w = s[OM, i]
        u = s[CMD, i] + p[P_GJ, i] * w
        s[ZD, i] = p[P_A, i] * s[ZD, i] + p[P_B, i] * u
        s[DIS, i] = s[ZD, i] - p[P_GJ, i] * w
        s[ZR, i] = p[P_A, i] * s[ZR, i] + p[P_B, i] * (u - p[P_D, i] * w - s[GRAV, i])
        s[RES, i] = s[ZR, i] - p[P_GJ, i] * w
        if w > vlim or w < -vlim:
            s[N_W, i] += 1.0
            if abs(w) > s[PEAK_W, i]:
                s[PEAK_W, i] = abs(w)
            if s[OVER_W, i] == 0.0:
                s[OVER_W, i] = 1.0
                onset |= 1 << i
        else:
            s[OVER_W, i] = 0.0
    return onset


@numba.njit(cache=True)
def _command(s, p):  # pragma: no cover - compiled
    """τ^cmd = τ^ref + τ^dis clipped at the stall torque; returns the joints newly saturated."""
    onset = 0
    for i in range(7):
        c = s[REF, i] + s[DIS, i]
        lim = p[P_LIM, i]
        if c > lim or c < -lim:
            s[N_T, i] += 1.0
            if s[OVER_T, i] == 0.0:
                s[OVER_T, i] = 1.0
                onset |= 1 << i
            c = lim if c > 0.0 else -lim
        else:
            s[OVER_T, i] = 0.0
        s[CMD, i] = c
    return onset


@numba.njit(cache=True)
def bilateral_step(sl, sf, enc, al, af, p, gt):  # pragma: no cover - compiled
    """One control period of both arms; returns the onset masks packed in one integer:
    bits 0-6 leader speed, 7-13 follower speed, 14-20 leader torque, 21-27 follower torque."""
    w_l = _sense(sl, enc, al, p, gt)
    w_f = _sense(sf, enc, af, p, gt)
    for i in range(7):
        pos_i = p[P_KP, i] * (sf[TH, i] - sl[TH, i]) + p[P_KD, i] * (sf[OM, i] - sl[OM, i])
        frc = -p[P_KF, i] * (sl[RES, i] + sf[RES, i])
        sl[REF, i] = pos_i + frc
        sf[REF, i] = frc - pos_i
    t_l = _command(sl, p)
    t_f = _command(sf, p)
    return w_l | (w_f << 7) | (t_l << 14) | (t_f << 21)


@numba.njit(cache=True)
def follower_step(sf, enc, af, ref, p, gt):  # pragma: no cover - compiled
    """One control period of the follower on references ``ref`` (rows θ_l, ω_l, τ_l);
    returns bits 0-6 speed onsets, 7-13 torque onsets."""
    w_f = _sense(sf, enc, af, p, gt)
    for i in range(7):
        pos_i = p[P_KP, i] * (ref[0, i] - sf[TH, i]) + p[P_KD, i] * (ref[1, i] - sf[OM, i])
        sf[REF, i] = pos_i - p[P_KF, i] * (ref[2, i] + sf[RES, i])
    t_f = _command(sf, p)
    return w_f | (t_f << 7)


def _param_array(params: ControlParams, gravity: np.ndarray) -> np.ndarray:
    dt = params.dt
    p = np.zeros((9, _N))
    g = np.asarray(params.g)
    j = np.asarray(params.inertia)
    # backward-Euler first-order low-pass: y <- a*y + b*u with a = 1/(1+g dt), b = g dt a
    p[P_A] = 1.0 / (1.0 + g * dt)
    p[P_B] = g * dt / (1.0 + g * dt)
    p[P_GJ] = g * j
    p[P_D] = params.friction
    p[P_LIM] = params.torque_limit
    p[P_KP] = j * np.asarray(params.kp) / 2.0
    p[P_KD] = j * np.asarray(params.kd) / 2.0
    p[P_KF] = np.asarray(params.kf) / 2.0
    gv = params.velocity_cutoff
    p[P_SCALARS, S_VA] = 1.0 / (1.0 + gv * dt)
    p[P_SCALARS, S_VB] = gv / (1.0 + gv * dt)
    p[P_SCALARS, S_VLIM] = params.velocity_limit
    p[P_SCALARS, S_RES] = ENCODER_RESOLUTION
    p[P_SCALARS, S_GRAV : S_GRAV + 3] = gravity
    return p


class ArmObserver:
    """Encoder, pseudo-differentiation, DOB and RFOB of one arm's learned joints (a view on
    the controller's compiled state): ``theta``, ``omega``, ``tau_dis``, ``tau_res``,
    ``tau_grav``, ``tau_cmd`` are arrays over ``LEARNED_JOINTS``."""

    def __init__(self, name: str, state: np.ndarray) -> None:
        self.name = name
        self.state = state

    theta = property(lambda self: self.state[TH])
    omega = property(lambda self: self.state[OM])
    tau_dis = property(lambda self: self.state[DIS])
    tau_res = property(lambda self: self.state[RES])
    tau_grav = property(lambda self: self.state[GRAV])
    tau_cmd = property(lambda self: self.state[CMD])

    def reset(self, encoders: np.ndarray, gravity: GravityModel) -> None:
        """At rest at the sensed angles, holding against the modelled gravity."""
        s = self.state
        s[:] = 0.0
        s[TH] = np.round(np.asarray(encoders, dtype=float) / ENCODER_RESOLUTION) * (
            ENCODER_RESOLUTION
        )
        tg = gravity(s[TH])
        s[GRAV] = tg
        s[CMD] = tg
        s[DIS] = tg
        s[ZD] = tg


class _Controller:
    """What both controllers share: parameters, the gravity model, limit bookkeeping."""

    def __init__(
        self, scene: BilateralScene | FollowerScene, params: ControlParams, gravity: GravityModel
    ) -> None:
        if abs(scene.model.opt.timestep - params.dt) > 1e-12:
            raise ConfigError(f"model timestep {scene.model.opt.timestep} != period {params.dt}")
        self.scene = scene
        self.params = params
        self.monitor = LimitMonitor()
        self.gravity = gravity
        self.p = _param_array(params, gravity.gravity)
        self.gt = gravity.table
        # the encoders as the servo bus delivers them (see vfilc.sim.robot.Encoders)
        self.enc = scene.encoders.buffer

    def report(self, arm: ArmObserver, speed: int, torque: int, t: float) -> None:
        """Turn onset bit masks into :class:`LimitEvent` records (rare: only at onsets)."""
        s, mon = arm.state, self.monitor
        for i, joint in enumerate(LEARNED_JOINTS):
            if speed >> i & 1:
                mon.events.append(LimitEvent(t, arm.name, joint, "speed_limit", float(s[OM, i])))
            if torque >> i & 1:
                value = float(s[REF, i] + s[DIS, i])
                mon.events.append(LimitEvent(t, arm.name, joint, "torque_saturation", value))

    def sync_monitor(self) -> LimitMonitor:
        """Copy the compiled step counters into :attr:`monitor` (call before reading it)."""
        mon = self.monitor
        for arm in self.arms:
            s = arm.state
            for i, joint in enumerate(LEARNED_JOINTS):
                key = f"{arm.name}_{joint}"
                if s[N_W, i]:
                    mon.speed_steps[key] = int(s[N_W, i])
                    mon.peak_speed[key] = float(s[PEAK_W, i])
                if s[N_T, i]:
                    mon.saturation_steps[key] = int(s[N_T, i])
        return mon

    arms: tuple[ArmObserver, ...] = ()


class BilateralController(_Controller):
    """Four-channel bilateral control of ``scene.leader`` and ``scene.follower`` at 500 Hz.

    Call :meth:`step` once per control period, before ``mj_step``: it reads both arms'
    encoders from the servo bus, updates DOB/RFOB, computes τ^ref with the four-channel law
    and returns the commanded torques (leader's 7, then follower's 7) for the servos.
    """

    def __init__(
        self,
        scene: BilateralScene,
        params: ControlParams = SIM_PARAMS,
        gravity: GravityModel | None = None,
    ) -> None:
        super().__init__(scene, params, gravity if gravity is not None else GravityModel())
        self.state = self._state = np.zeros((2, _ROWS, _N))
        self.leader = ArmObserver("leader", self._state[0])
        self.follower = ArmObserver("follower", self._state[1])
        self.arms = (self.leader, self.follower)
        self._al = self.adr_leader = np.asarray(scene.encoders.leader, dtype=np.int64)
        self._af = self.adr_follower = np.asarray(scene.encoders.follower, dtype=np.int64)
        self.commands = self._state[:, CMD]  # (2, 7) view: leader row, follower row
        self.reset()

    def reset(self) -> None:
        """Both observers at rest at the current encoder readings."""
        self.leader.reset(self.enc[self._al], self.gravity)
        self.follower.reset(self.enc[self._af], self.gravity)
        self.monitor = LimitMonitor()

    def step(self, t: float) -> np.ndarray:
        """One control period at time ``t``; returns the (2, 7) commands (a live view)."""
        sl, sf = self._state[0], self._state[1]
        flags = bilateral_step(sl, sf, self.enc, self._al, self._af, self.p, self.gt)
        if flags:
            self.report(self.leader, flags & 127, (flags >> 14) & 127, t)
            self.report(self.follower, (flags >> 7) & 127, (flags >> 21) & 127, t)
        return self.commands


class AutonomousController(_Controller):
    """The follower alone, its leader replaced by a reference source (e.g. the learned model).

    The four-channel follower law is used with the source's θ_l, ω_l and τ_l^res as the
    references: ``τ_f^ref = J/2·(Kp(θ̂_l − θ_f) + Kd(ω̂_l − ω_f)) − Kf/2·(τ̂_l + τ_f^res)``.
    :attr:`reference` is the (3, 7) array the source writes into (rows θ, ω, τ).
    """

    def __init__(
        self,
        scene: BilateralScene | FollowerScene,
        params: ControlParams = SIM_PARAMS,
        gravity: GravityModel | None = None,
    ) -> None:
        super().__init__(scene, params, gravity if gravity is not None else GravityModel())
        self.state = self._state = np.zeros((_ROWS, _N))
        self.follower = ArmObserver("follower", self._state)
        self.arms = (self.follower,)
        self._af = self.adr_follower = np.asarray(scene.encoders.follower, dtype=np.int64)
        self.reference = np.zeros((3, _N))
        self.commands = self._state[CMD]
        self.reset()

    def reset(self) -> None:
        """The observer at rest at the current encoder readings; references at rest there."""
        self.follower.reset(self.enc[self._af], self.gravity)
        self.reference[0] = self.follower.theta
        self.reference[1:] = 0.0
        self.monitor = LimitMonitor()

    def step(self, t: float) -> np.ndarray:
        """One control period at ``t`` on the current :attr:`reference`; returns the
        follower's 7 commands (a live view)."""
        flags = follower_step(self._state, self.enc, self._af, self.reference, self.p, self.gt)
        if flags:
            self.report(self.follower, flags & 127, (flags >> 7) & 127, t)
        return self.commands


class LeaderSource(Protocol):
    """What replaces the leader in autonomous mode: (θ_l, ω_l, τ_l^res) at time t."""

    def __call__(
        self, t: float
    ) -> tuple[Sequence[float], Sequence[float], Sequence[float]]: ...  # pragma: no cover
