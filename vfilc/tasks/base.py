"""Common part of the task scenes: hand kinematics, the operator's phase trajectory and
:class:`TaskEnv` (grasp lock, failure criteria).  See :mod:`vfilc.tasks`."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from vfilc.config import (
    CONTROL_HZ,
    GRASP_MIN_FORCE_N,
    GRASP_SLIP_N,
    GRIP_CLOSED_RAD,
    HOME_POSTURE,
    LEARNED_JOINTS,
    MIN_MOTION_RAD,
    START_JITTER_RAD,
    TASKS,
    ConfigError,
    TaskSpec,
    check_frequency,
    check_seed,
    check_task,
)
from vfilc.control import LimitMonitor
from vfilc.frequency import FrequencyMeasurement, measure_frequency
from vfilc.robot import (
    BilateralScene,
    FollowerScene,
    load_bilateral_scene,
    load_follower_scene,
    set_posture,
)

#: ``demo``: leader and follower under bilateral control; ``autonomous``: the follower alone.
MODES: tuple[str, ...] = ("demo", "autonomous")
#: Distance between the two bases (m); the follower stands at y = +SPACING/2.
SPACING: float = 0.6
_BASE_Y = SPACING / 2.0
_N = len(LEARNED_JOINTS)
_DT = 1.0 / CONTROL_HZ
_EQUALITY = int(mujoco.mjtConstraint.mjCNSTR_EQUALITY)

#: The task metrics :meth:`TaskEnv.metrics` returns, in order (also demo columns).
METRICS: dict[str, tuple[str, ...]] = {
    "wiping": ("contact_force_n", "grasped"),
    "mixing": ("spilled_g", "remaining_g", "grain_force_n", "grasped"),
    "shaking": ("water_load_nm", "tube_lift_m", "grasped"),
}

# --- kinematics of the follower's pitch chain (j1, j3 = j5 = 0) ---------------------------
# J2 at 0.105 m above the floor; J2 -> J4 0.25 m; J4 -> J6 0.25 m; J6 -> TCP 0.109 m.
_SHOULDER_Z = 0.105
_L1 = 0.25
_L2 = 0.25
_L3 = 0.109

#: A hand pose in the follower's base frame: TCP x, y, z (m), hand pitch ψ (rad, the hand
#: axis is (sin ψ cos j1, sin ψ sin j1, cos ψ): π points down, π/2 forward), J7 and gripper.
Pose = tuple[float, float, float, float, float, float]


def planar_fk(q: Sequence[float]) -> Pose:
    """Hand pose of learned-joint angles ``q`` (J3 and J5 at 0)."""
    j1, j2, j4, _, j6, j7, grip = (float(v) for v in q)
    a1 = -j2
    a2 = a1 - j4
    psi = a2 - j6
    r = _L1 * math.sin(a1) + _L2 * math.sin(a2) + _L3 * math.sin(psi)
    z = _SHOULDER_Z + _L1 * math.cos(a1) + _L2 * math.cos(a2) + _L3 * math.cos(psi)
    return (r * math.cos(j1), r * math.sin(j1), z, psi, j7, grip)


def planar_ik(pose: Sequence[float]) -> list[float]:
    """Learned-joint angles (j1 j2 j4 j5 j6 j7 grip) of a hand pose (elbow up, J5 = 0)."""
    x, y, z, psi, j7, grip = pose
    j1 = math.atan2(y, x)
    r = math.hypot(x, y)
    wr = r - _L3 * math.sin(psi)
    wz = z - _L3 * math.cos(psi) - _SHOULDER_Z
    d2 = wr * wr + wz * wz
    c = (d2 - _L1 * _L1 - _L2 * _L2) / (2.0 * _L1 * _L2)
    if not -1.0 <= c <= 1.0:
        raise ConfigError(f"hand pose {tuple(pose)} is out of the arm's reach")
    beta = math.acos(c)
    a1 = math.atan2(wr, wz) - math.atan2(_L2 * math.sin(beta), _L1 + _L2 * math.cos(beta))
    return [j1, -a1, -beta, 0.0, a1 + beta - psi, j7, grip]


_HOME_POSE: Pose = planar_fk(HOME_POSTURE)


def _smooth(x: float) -> float:
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    return x * x * x * (10.0 + x * (-15.0 + 6.0 * x))


@dataclass(frozen=True)
class Phase:
    """One phase of the operator's procedure, ``start`` to ``end`` in seconds."""

    name: str
    start: float
    end: float


class TaskTrajectory:
    """The operator's task-phase trajectory θ^d(t), ω^d(t) for the leader.

    A sequence of hand poses reached one after the other (each phase a quintic blend in
    the hand's pose), then the periodic motion at the metronome frequency, whose amplitude
    ramps in over ``ramp_s``.  The hand pose is turned into joint angles by
    :func:`planar_ik`; ω^d is its central difference.  Callable as a
    :data:`vfilc.operator.Trajectory`.
    """

    def __init__(
        self,
        frequency: float,
        start: Pose,
        keyframes: Sequence[tuple[str, float, Pose]],
        periodic_name: str,
        periodic: Callable[[float], Sequence[float]],
        *,
        amplitude: float = 1.0,
        ramp_s: float = 1.0,
        wobble: Sequence[tuple[float, float, float]] = (),
    ) -> None:
        self.frequency = check_frequency(frequency)
        if not (math.isfinite(amplitude) and amplitude >= 0.0):
            raise ConfigError(f"amplitude must be a finite scale >= 0, got {amplitude!r}")
        self.amplitude = float(amplitude)
        self._poses: list[Pose] = [tuple(float(v) for v in start)]  # type: ignore[list-item]
        self._times = [0.0]
        phases = []
        t = 0.0
        for name, duration, pose in keyframes:
            phases.append(Phase(name, t, t + duration))
            t += duration
            self._poses.append(tuple(float(v) for v in pose))  # type: ignore[arg-type]
            self._times.append(t)
        self.periodic_start = t
        phases.append(Phase(periodic_name, t, math.inf))
        self.phases: tuple[Phase, ...] = tuple(phases)
        self._periodic = periodic
        self._ramp = ramp_s
        self._wobble = tuple(wobble)
        self._w = 2.0 * math.pi * self.frequency

    def phase(self, t: float) -> str:
        """Name of the phase at time ``t``."""
        for p in self.phases:
            if t < p.end:
                return p.name
        return self.phases[-1].name

    def pose(self, t: float) -> Pose:
        """The hand pose the operator aims at, at time ``t``."""
        times, poses = self._times, self._poses
        if t < self.periodic_start:
            k = 1
            while times[k] <= t:
                k += 1
            s = _smooth((t - times[k - 1]) / (times[k] - times[k - 1]))
            a, b = poses[k - 1], poses[k]
            return tuple(a[i] + s * (b[i] - a[i]) for i in range(6))  # type: ignore[return-value]
        tp = t - self.periodic_start
        phi = self._w * tp
        for amp, f, c in self._wobble:
            phi += amp * math.sin(2.0 * math.pi * f * t + c)
        r = self.amplitude * _smooth(tp / self._ramp)
        off = self._periodic(phi)
        base = poses[-1]
        return tuple(base[i] + r * off[i] for i in range(6))  # type: ignore[return-value]

    def __call__(self, t: float) -> tuple[list[float], list[float]]:
        h = 1e-3
        q = planar_ik(self.pose(t))
        qp = planar_ik(self.pose(t + h))
        qm = planar_ik(self.pose(max(t - h, 0.0)))
        span = h + min(h, t) if t > 0.0 else h
        return q, [(a - b) / span for a, b in zip(qp, qm, strict=True)]


def check_mode(value: object, name: str = "mode") -> str:
    """Return ``value`` if it is one of :data:`MODES`."""
    if not isinstance(value, str) or value not in MODES:
        raise ConfigError(f"{name}: unknown mode {value!r}; allowed: {list(MODES)}")
    return value


def check_condition(task: str, value: object, name: str = "condition") -> str:
    """Return ``value`` if it is one of ``TASKS[task].conditions``."""
    spec = check_task(task)
    if not isinstance(value, str) or value not in spec.conditions:
        raise ConfigError(
            f"{name}: unknown condition {value!r} for task {task!r}; allowed: "
            f"{list(spec.conditions)}"
        )
    return value


def _jitter(rng: np.random.Generator, scale: float, n: int | None = None) -> np.ndarray:
    return scale * np.clip(rng.standard_normal(n), -2.5, 2.5)


def _wobble(rng: np.random.Generator) -> list[tuple[float, float, float]]:
    """A person's slow wander about the metronome: two phase sinusoids (rad, Hz, phase)."""
    return [
        (0.05, 0.11, float(rng.uniform(0, 2 * math.pi))),
        (0.04, 0.07, float(rng.uniform(0, 2 * math.pi))),
    ]


def _world(x: float, y: float, z: float) -> list[float]:
    """Follower base frame -> world."""
    return [x, y + _BASE_Y, z]


class TaskEnv:
    """One task scene and what the experiments need of it.

    Attributes: ``task``, ``condition``, ``mode``, ``spec`` (:class:`TaskSpec`), ``scene``
    (model, data, ``follower`` and, in ``demo`` mode, ``leader``), ``seed``.  Call
    :meth:`reset` before a run, :meth:`check_failure` after every ``mj_step``, and
    :meth:`final_failure` at the end of an episode.
    """

    task: str = ""
    #: the failure names :meth:`check_failure` may return besides the paper's
    TICK_FAILURES: tuple[str, ...] = ("unstable", "speed_limit", "grasp_failure", "grasp_lost")

    def __init__(self, condition: str, mode: str, seed: int) -> None:
        self.condition = condition
        self.mode = mode
        self.seed = seed
        self.spec: TaskSpec = TASKS[self.task]
        load = load_bilateral_scene if mode == "demo" else load_follower_scene
        self.scene: BilateralScene | FollowerScene = load(spacing=SPACING, edit=self._edit)
        m = self.scene.model
        self._gid = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n)
        self._bid = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n)
        self._pads = (self._gid("follower_pad_a"), self._gid("follower_pad_b"))
        self._pad_set = frozenset(self._pads)
        self._luts: dict[frozenset[int], np.ndarray] = {}
        self._measure_idx = LEARNED_JOINTS.index(self.spec.measure_joint)
        self._lock = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_EQUALITY, "grasp_lock")
        self._hold_geoms: frozenset[int] = frozenset()
        self._f6 = np.zeros(6)
        self._setup()
        self.reset(seed)

    # --- to be provided by each task ---
    def _edit(self, spec: mujoco.MjSpec) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def _setup(self) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def _place(self, rng: np.random.Generator, offset: np.ndarray) -> None:  # pragma: no cover
        raise NotImplementedError

    def _working(self) -> bool:  # pragma: no cover - abstract
        raise NotImplementedError

    def operator_trajectory(
        self, frequency: float, seed: int = 0, *, amplitude: float = 1.0
    ) -> TaskTrajectory:  # pragma: no cover - abstract
        """The simulated operator's task-phase trajectory at metronome ``frequency``."""
        raise NotImplementedError

    def metrics(self) -> dict[str, float]:  # pragma: no cover - abstract
        """The task quantities now (names: :data:`METRICS` of the task)."""
        raise NotImplementedError

    # --- common ---
    @property
    def model(self) -> mujoco.MjModel:
        return self.scene.model

    @property
    def data(self) -> mujoco.MjData:
        return self.scene.data

    def reset(self, seed: int | None = None, object_offset: Sequence[float] = (0, 0, 0)) -> None:
        """Initial state: arms at home, objects placed with seeded initial-state noise.

        ``object_offset`` (m, follower base frame) moves the task's objects on top of the
        noise (e.g. to make a grasp miss).  Build the controller after this.
        """
        if seed is not None:
            self.seed = check_seed(seed)
        off = np.asarray(object_offset, dtype=float)
        if off.shape != (3,) or not np.all(np.isfinite(off)):
            raise ConfigError(f"object_offset must be three finite numbers, got {object_offset!r}")
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        for arm in (self.scene.leader, self.scene.follower):
            if arm is not None:
                set_posture(m, d, arm, HOME_POSTURE)
        if self.mode == "autonomous":
            # the arm never starts exactly where it did before: a few encoder counts off
            prng = np.random.default_rng([self.seed, 5])
            start = np.asarray(HOME_POSTURE) + _jitter(prng, START_JITTER_RAD, len(HOME_POSTURE))
            start[-1] = HOME_POSTURE[-1]  # the gripper starts open, as always
            set_posture(m, d, self.scene.follower, tuple(start))
        rng = np.random.default_rng([self.seed, 4])
        self._place(rng, off)
        mujoco.mj_forward(m, d)
        self.grasped = False
        self.ever_grasped = False
        self.grasp_lost = False
        self.work_start: float | None = None
        d.eq_active[self._lock] = 0
        self._last_tick = -1.0
        self._release_t: float | None = None

    def _lut(self, geoms: frozenset[int]) -> np.ndarray:
        """Boolean table over geom ids (cached) for fast contact sorting."""
        lut = self._luts.get(geoms)
        if lut is None:
            lut = np.zeros(self.model.ngeom, dtype=bool)
            lut[list(geoms)] = True
            self._luts[geoms] = lut
        return lut

    def _pairs(self, geoms_a: frozenset[int], geoms_b: frozenset[int]) -> np.ndarray:
        """Indices of the contacts between a geom of ``geoms_a`` and one of ``geoms_b``."""
        d = self.data
        if d.ncon == 0:
            return np.empty(0, dtype=int)
        geom = d.contact.geom
        la, lb = self._lut(geoms_a), self._lut(geoms_b)
        g0, g1 = geom[:, 0], geom[:, 1]
        return np.flatnonzero((la[g0] & lb[g1]) | (la[g1] & lb[g0]))

    def _pad_forces(self) -> tuple[float, float]:
        """Normal force of each finger pad on the held object (N)."""
        m, d = self.model, self.data
        pa, pb = self._pads
        fa = fb = 0.0
        geom = d.contact.geom
        for i in self._pairs(self._hold_geoms, self._pad_set):
            mujoco.mj_contactForce(m, d, int(i), self._f6)
            if pa in (int(geom[i, 0]), int(geom[i, 1])):
                fa += self._f6[0]
            else:
                fb += self._f6[0]
        return fa, fb

    def _contact_normal(self, geoms_a: frozenset[int], geoms_b: frozenset[int]) -> float:
        """Sum of the normal forces between two sets of geoms (N)."""
        m, d = self.model, self.data
        total = 0.0
        for i in self._pairs(geoms_a, geoms_b):
            mujoco.mj_contactForce(m, d, int(i), self._f6)
            total += self._f6[0]
        return total

    def _update_grasp(self) -> None:
        """The firm grasp of the paper's cross-structured hand.

        When both pads press the object with ``GRASP_MIN_FORCE_N`` or more, the object's
        loose DoF locks to the hand where it is (:meth:`_engage`).  The lock lets go when a
        pad has left the object for 0.1 s (fingers opened) or its load exceeds
        ``GRASP_SLIP_N`` (slip); either after a hold is a lost grasp.
        """
        fa, fb = self._pad_forces()
        t = self.data.time
        if not self.grasped:
            if fa >= GRASP_MIN_FORCE_N and fb >= GRASP_MIN_FORCE_N:
                self._engage()
                self.data.eq_active[self._lock] = 1
                self.grasped = self.ever_grasped = True
                self._release_t = None
            return
        if fa > 0.0 and fb > 0.0:
            self._release_t = None
        elif self._release_t is None:
            self._release_t = t
        opened = self._release_t is not None and t - self._release_t > 0.1
        if opened or self._lock_force() > GRASP_SLIP_N:
            self.data.eq_active[self._lock] = 0
            self.grasped = False
            self.grasp_lost = True

    def _engage(self) -> None:  # pragma: no cover - abstract
        """Set the lock's equality data to the object's current pose in the hand."""
        raise NotImplementedError

    def _lock_force(self) -> float:
        """Load on the grasp lock (N): the norm of its translational constraint force."""
        d = self.data
        n = int(d.ne)  # equality rows come first
        if n == 0:
            return 0.0
        rows = np.flatnonzero((d.efc_type[:n] == _EQUALITY) & (d.efc_id[:n] == self._lock))
        return float(np.linalg.norm(d.efc_force[rows[:3]])) if rows.size else 0.0

    def _hang_on_slide(
        self, spec: mujoco.MjSpec, name: str, z0: float, travel: float
    ) -> mujoco.MjsBody:
        """A loosely held object: a body on a spring-loaded slide along the hand's axis,
        ``travel`` long, with the grasp lock on that slide.  Returns the body for its geoms."""
        hand = spec.body("follower_link7")
        body = hand.add_body(name=name, pos=[0.0, 0.0, z0])
        body.add_joint(
            name=f"{name}_slide",
            type=mujoco.mjtJoint.mjJNT_SLIDE,
            axis=[0.0, 0.0, 1.0],
            range=[0.0, travel],
            stiffness=[10.0, 0.0, 0.0],
            springref=travel,
            damping=[1.0, 0.0, 0.0],
            armature=0.002,
        )
        self._add_slide_lock(spec, f"{name}_slide")
        return body

    def _add_slide_lock(self, spec: mujoco.MjSpec, joint: str) -> None:
        spec.add_equality(
            name="grasp_lock",
            type=mujoco.mjtEq.mjEQ_JOINT,
            objtype=mujoco.mjtObj.mjOBJ_JOINT,
            name1=joint,
            active=False,
            solref=[0.01, 1.0],
        )

    def _engage_slide(self) -> None:
        m = self.model
        m.eq_data[self._lock, :] = 0.0
        m.eq_data[self._lock, 0] = self.data.qpos[self._slide_q]

    def tick(self) -> None:
        """Per-tick bookkeeping (grasp state, start of the work); idempotent within a tick."""
        d = self.data
        if d.time == self._last_tick:
            return
        self._last_tick = d.time
        self._update_grasp()
        if self.work_start is None and self._working():
            self.work_start = float(d.time)

    def check_failure(
        self,
        t: float,
        follower_angles: Sequence[float],
        monitor: LimitMonitor | None = None,
    ) -> str:
        """A failure that ends the iteration now, or ``''``; call after every ``mj_step``.

        ``unstable`` (non-finite state), ``speed_limit`` (only with ``monitor``, for the
        tasks whose criteria have it), ``grasp_failure`` (the fingers closed on nothing:
        sensed gripper angle below ``GRIP_CLOSED_RAD`` without a hold), ``grasp_lost`` (a
        held object slipped or dropped).
        """
        self.tick()
        q = np.asarray(follower_angles, dtype=float)
        if not np.all(np.isfinite(q)) or not np.all(np.isfinite(self.data.qpos)):
            return "unstable"
        if (
            monitor is not None
            and "speed_limit" in self.spec.failure_criteria
            and monitor.speed_limit
        ):
            return "speed_limit"
        if self.grasp_lost:
            return "grasp_lost"
        if not self.grasped and q[-1] < GRIP_CLOSED_RAD:
            return "grasp_failure"
        return ""

    def final_failure(
        self,
        t: float | Sequence[float] | np.ndarray,
        angles_trace: np.ndarray,
        monitor: LimitMonitor | None = None,
    ) -> str:
        """The paper's verdict on an episode, ``''`` if it succeeded.

        ``angles_trace``: the follower's sensed learned-joint angles, one row per control
        tick; ``t``: their times, or the time of the last row.  Wiping: ``speed_limit`` or
        ``no_round_trip_15s``; mixing: ``speed_limit`` or ``no_mixing_15s``; shaking:
        ``grasp_failure`` or ``no_shaking_15s``.  The motion "happened" if the measuring joint
        shows at least one full period (two peaks, :func:`measure_frequency`) of at least
        ``MIN_MOTION_RAD`` after the work started (eraser held on the surface, pestle in the
        mortar, tube out of the rack).
        """
        crit = self.spec.failure_criteria
        no_motion = next(c for c in crit if c.startswith("no_"))
        if "speed_limit" in crit and monitor is not None and monitor.speed_limit:
            return "speed_limit"
        if "grasp_failure" in crit and (not self.ever_grasped or self.grasp_lost):
            return "grasp_failure"
        x = np.asarray(angles_trace, dtype=float)
        if x.ndim != 2 or x.shape[1] != _N:
            raise ConfigError(f"angles_trace must have shape (n, {_N}), got {x.shape}")
        times = np.asarray(t, dtype=float)
        if times.ndim == 0:
            times = float(times) - _DT * np.arange(x.shape[0] - 1, -1, -1)
        if times.shape != (x.shape[0],):
            raise ConfigError("t must be the end time or one time per row of angles_trace")
        if self.work_start is None:
            return no_motion
        window = x[times >= self.work_start, self._measure_idx]
        if window.size < 3:
            return no_motion
        lo, hi = np.percentile(window, [5.0, 95.0])
        fm = measure_frequency(window, min_peaks=2)
        return "" if fm.measurable and hi - lo >= MIN_MOTION_RAD else no_motion

    def measure(
        self, t: np.ndarray, angles_trace: np.ndarray, t0: float = 0.0
    ) -> FrequencyMeasurement:
        """f_res of the measuring joint (:func:`measure_frequency`) over the rows with
        ``t >= t0``."""
        keep = np.asarray(t) >= t0
        return measure_frequency(np.asarray(angles_trace)[keep, self._measure_idx])

    def camera(self) -> mujoco.MjvCamera:
        """A free camera looking at the task from the side (for the procedure figures)."""
        cam = mujoco.MjvCamera()
        cam.lookat[:] = _world(0.30, 0.0, 0.14)
        cam.distance, cam.azimuth, cam.elevation = 0.85, 120.0, -18.0
        return cam


#: gripper angle of the open hand (rad)
_GRIP_OPEN = 0.3
#: the operator closes towards this (rad); an object stops the fingers earlier
_GRIP_SQUEEZE = -0.15
