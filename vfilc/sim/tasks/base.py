"""Common part of the task scenes: hand kinematics, the operator's phase trajectory and
:class:`TaskEnv` (grasp lock, failure criteria).  See :mod:`vfilc.sim.tasks`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import mujoco
import numpy as np

from vfilc.core.config import (
    CONTROL_HZ,
    ENCODER_COUNTS,
    GRASP_MIN_FORCE_N,
    GRASP_SLIP_N,
    GRIP_CLOSED_RAD,
    HOME_POSTURE,
    LEARNED_JOINTS,
    MIN_MOTION_RAD,
    START_JITTER_RAD,
    TASKS,
    WORKING_SHARE_MIN,
    ConfigError,
    PlantSpec,
    TaskSpec,
    check_plant,
    check_seed,
    check_task,
)
from vfilc.ilc.frequency import FrequencyMeasurement, measure_frequency
from vfilc.sim.control import LimitMonitor
from vfilc.sim.robot import (
    BilateralScene,
    FollowerScene,
    load_bilateral_scene,
    load_follower_scene,
    set_posture,
)
from vfilc.sim.tasks.kernel import (
    C_BODY,
    C_CONTACT,
    C_DOF,
    C_FINGER_A,
    C_FINGER_B,
    C_GRIP,
    C_GRIP_QPOS,
    C_HAND,
    C_KIND,
    C_LIMIT,
    C_PAD_A,
    C_PAD_B,
    C_QADR,
    C_RULE,
    C_UPRIGHT,
    C_WARN,
    C_WORK,
    K_ENGAGE,
    K_MISSED,
    K_RELEASE,
    K_TOPPLED,
    LOCK_SLIDE,
    LOCK_WELD,
    T_ENC,
    T_GRASP,
    T_GRIP_CLOSED,
    T_MID,
    T_RADIUS,
    T_RELEASE,
    T_SLIP,
    T_TOPPLE,
    T_WORK_A,
    T_WORK_B,
    TS_EVER,
    TS_GRASPED,
    TS_LOST,
    TS_RELEASE_T,
    TS_TOPPLE_T,
    TS_WORK_T,
    TS_WORKING,
    WORK_FORCE,
    task_tick,
)
from vfilc.sim.tasks.scene import GEOM, SPACING, SUBTREE, XBODY, contact_sensor, jitter, world
from vfilc.sim.tasks.trajectory import TaskTrajectory

__all__ = [
    "MODES",
    "SPACING",
    "METRICS",
    "check_mode",
    "check_condition",
    "FATAL_WARNINGS",
    "SCENE_RADIUS_M",
    "TaskEnv",
    "simulation_fault",
]


#: ``demo``: leader and follower under bilateral control; ``autonomous``: the follower alone.
MODES: tuple[str, ...] = ("demo", "autonomous")


_N = len(LEARNED_JOINTS)


_DT = 1.0 / CONTROL_HZ


_EQUALITY = int(mujoco.mjtConstraint.mjCNSTR_EQUALITY)


_ENC_RES = 2.0 * math.pi / ENCODER_COUNTS


#: The task metrics :meth:`TaskEnv.metrics` returns, in order (also demo columns).
METRICS: dict[str, tuple[str, ...]] = {
    "wiping": ("contact_force_n", "grasped"),
    "mixing": ("spilled_g", "remaining_g", "grain_force_n", "grasped"),
    "shaking": ("water_load_nm", "tube_lift_m", "grasped"),
}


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


#: MuJoCo's warnings that mean the simulation can no longer be trusted.
FATAL_WARNINGS: tuple[tuple[str, int], ...] = (
    ("bad_qacc", int(mujoco.mjtWarning.mjWARN_BADQACC)),
    ("bad_qpos", int(mujoco.mjtWarning.mjWARN_BADQPOS)),
    ("bad_qvel", int(mujoco.mjtWarning.mjWARN_BADQVEL)),
    ("contact_full", int(mujoco.mjtWarning.mjWARN_CONTACTFULL)),
    ("constraint_full", int(mujoco.mjtWarning.mjWARN_CNSTRFULL)),
)


#: A body farther than this from the origin (m) has been flung out of the scene.
SCENE_RADIUS_M: float = 3.0


class TaskEnv:
    """One task scene and what the experiments need of it.

    Attributes: ``task``, ``condition``, ``mode``, ``spec`` (:class:`TaskSpec`), ``scene``
    (model, data, ``follower`` and, in ``demo`` mode, ``leader``; its ``encoders`` and
    ``servos``), ``plant`` and ``seed``.  Call :meth:`reset` before a run; the
    episode loop calls :meth:`period_check`'s check after every ``mj_step`` (and stops at a
    failure where :attr:`ends_on_failure`); :meth:`final_failure` judges the end of an
    episode.

    What the task watches per tick comes from MuJoCo sensors added to the scene: a contact
    sensor between each finger pad and the held object (the grasp rule) and the task's
    work sensor (:attr:`WORK_RULE`), evaluated in a compiled kernel (:func:`task_tick`).
    The task's checks never change the physics except through the grasp lock.
    """

    task: str = ""
    #: geom of the held object the pads must press (the grasp rule), and its body
    HOLD_GEOM: str = ""
    HOLD_BODY: str = ""
    #: the held object's slide joint (a slide lock), or '' (welded to the hand)
    HOLD_SLIDE: str = ""
    #: which work rule (WORK_FORCE / WORK_INSIDE / WORK_ABOVE) and its two thresholds
    WORK_RULE: tuple[int, float, float] = (WORK_FORCE, 0.0, 0.0)
    #: geoms whose friction the ideal plant switches off (where the task works without it)
    FRICTIONLESS_GEOMS: tuple[str, ...] = ()
    #: the failure names :meth:`check_failure` may return besides the paper's
    TICK_FAILURES: tuple[str, ...] = ("unstable", "speed_limit", "grasp_failure", "grasp_lost")
    #: a free body standing on the table that the robot can knock over ('' if none), and the
    #: failure that ends the attempt when its axis tilts past :attr:`topple_angle`
    TOPPLE_BODY: str = ""
    TOPPLE_FAILURE: str = ""
    #: whether a period of the motion counts only if the work rule held during it (wiping: a
    #: round trip is a wipe only with the eraser pressed on the surface; ``final_failure``)
    MOTION_WHILE_WORKING: bool = False

    def __init__(
        self, condition: str, mode: str, seed: int, plant: str | PlantSpec = "full"
    ) -> None:
        self.condition = condition
        self.mode = mode
        self.seed = seed
        self.plant = check_plant(plant)
        self.spec: TaskSpec = TASKS[self.task]
        load = load_bilateral_scene if mode == "demo" else load_follower_scene
        self.scene: BilateralScene | FollowerScene = load(
            spacing=SPACING, edit=self._edit_scene, plant=self.plant
        )
        m = self.scene.model
        self._gid = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n)
        self._bid = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n)
        self._sid = lambda n: int(m.sensor_adr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, n)])
        self._measure_idx = LEARNED_JOINTS.index(self.spec.measure_joint)
        self._lock = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_EQUALITY, "grasp_lock")
        rule, lo, hi = self.WORK_RULE
        d = self.scene.data
        slide = self.HOLD_SLIDE
        if slide:
            jid = m.joint(slide).id
            kind, limit = LOCK_SLIDE, self._sid("hold_limit")
            mid = float(m.jnt_range[jid].mean())
        else:
            jid = int(m.body_jntadr[self._bid(self.HOLD_BODY)])
            kind, limit, mid = LOCK_WELD, -1, 0.0
        # the kernel's integer settings, by slot (vfilc.sim.tasks.kernel.C_*)
        cfg = {
            C_PAD_A: self._sid("grasp_pad_a"),
            C_PAD_B: self._sid("grasp_pad_b"),
            C_FINGER_A: self._bid("follower_finger_a"),
            C_FINGER_B: self._bid("follower_finger_b"),
            C_RULE: rule,
            C_WORK: self._sid("work"),
            C_GRIP: self.scene.encoders.follower[-1] if self.scene.encoders.delay else -1,
            C_KIND: kind,
            C_DOF: int(m.jnt_dofadr[jid]),
            C_QADR: int(m.jnt_qposadr[jid]),
            C_BODY: self._bid(self.HOLD_BODY),
            C_CONTACT: self._sid("hold_contact"),
            C_LIMIT: limit,
            C_HAND: self._sid("hold_hand"),
            C_UPRIGHT: self._sid("upright") if self.TOPPLE_BODY else -1,
            C_GRIP_QPOS: 0 if self.scene.encoders.delay else 1,
        }
        assert sorted(cfg) == list(range(C_WARN))
        self._cfg = np.array(
            [cfg[i] for i in range(C_WARN)] + [i for _, i in FATAL_WARNINGS], dtype=np.int64
        )
        if not self.scene.encoders.delay:  # the gripper's angle read from qpos directly
            self._cfg[C_GRIP] = self.scene.encoders.follower[-1]
        # the kernel's float thresholds, by slot (vfilc.sim.tasks.kernel.T_*)
        thr = {
            T_GRASP: GRASP_MIN_FORCE_N,
            T_RELEASE: 0.1,
            T_GRIP_CLOSED: GRIP_CLOSED_RAD,
            T_WORK_A: lo,
            T_WORK_B: hi,
            T_RADIUS: SCENE_RADIUS_M,
            T_ENC: _ENC_RES,
            T_SLIP: GRASP_SLIP_N,
            T_MID: mid,
            T_TOPPLE: -2.0,
        }
        self._thr = np.array([thr[i] for i in range(len(thr))], dtype=float)
        #: tilt (rad) of TOPPLE_BODY's axis beyond which it has been knocked over (the task's
        #: _setup sets it; the cosine goes to the kernel)
        self.topple_angle = math.pi
        self._ts = np.zeros(TS_WORKING + 1)
        self._working: list[float] = []  # TS_WORKING of every period checked since reset
        self._lock_row = -1
        #: the task kernel's arguments after its state (see :meth:`tick`); the sensors are read
        #: from ``sensordata`` with or without the bus delay (only the gripper angle moves)
        self.tick_args = (d.sensordata, self._cfg, self._thr, d.xmat, d.qpos,
                          d.qvel, d.qfrc_constraint, d.xpos, d.warning.number)  # fmt: skip
        self._setup()
        self._thr[T_TOPPLE] = math.cos(self.topple_angle) if self.TOPPLE_BODY else -2.0
        self.reset(seed)

    # --- to be provided by each task ---
    def _edit(self, spec: mujoco.MjSpec) -> None:  # pragma: no cover - abstract
        """Add the task's objects to the scene, and its ``work`` sensor."""
        raise NotImplementedError

    def _setup(self) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def _place(self, rng: np.random.Generator, offset: np.ndarray) -> None:  # pragma: no cover
        raise NotImplementedError

    def _engage(self) -> None:  # pragma: no cover - abstract
        """Set the lock's equality data to the object's current pose in the hand."""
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
    def _edit_scene(self, spec: mujoco.MjSpec) -> None:
        self._edit(spec)
        for pad in ("a", "b"):
            contact_sensor(
                spec, f"grasp_pad_{pad}", (GEOM, f"follower_pad_{pad}"), (GEOM, self.HOLD_GEOM)
            )
        # what the lock's load is computed from (lock_load): every contact on the object ...
        contact_sensor(spec, "hold_contact", (SUBTREE, self.HOLD_BODY), None)
        # ... and those with the hand, whose sum with the lock is what the grasp carries
        contact_sensor(spec, "hold_hand", (SUBTREE, self.HOLD_BODY), (SUBTREE, "follower_link7"))
        if self.HOLD_SLIDE:  # ... and the slide's travel limit
            spec.add_sensor(
                name="hold_limit",
                type=mujoco.mjtSensor.mjSENS_JOINTLIMITFRC,
                objtype=mujoco.mjtObj.mjOBJ_JOINT,
                objname=self.HOLD_SLIDE,
            )
        if self.TOPPLE_BODY:  # the standing object's axis in the world frame
            spec.add_sensor(
                name="upright",
                type=mujoco.mjtSensor.mjSENS_FRAMEZAXIS,
                objtype=XBODY,
                objname=self.TOPPLE_BODY,
            )
        if not self.plant.task_friction:
            # frictionless: no tangential rows at all (condim 1) where both geoms are; against
            # a geom with friction MuJoCo takes the larger condim and friction of the two
            for name in self.FRICTIONLESS_GEOMS:
                geom = spec.geom(name)
                geom.friction = [0.0, 0.0, 0.0]
                geom.condim = 1

    @property
    def model(self) -> mujoco.MjModel:
        return self.scene.model

    @property
    def data(self) -> mujoco.MjData:
        return self.scene.data

    @property
    def grasped(self) -> bool:
        """The object is held (the grasp lock is engaged)."""
        return self._ts[TS_GRASPED] > 0.0

    @property
    def ever_grasped(self) -> bool:
        return self._ts[TS_EVER] > 0.0

    @property
    def grasp_lost(self) -> bool:
        """A held object was let go (fingers opened for 0.1 s)."""
        return self._ts[TS_LOST] > 0.0

    @property
    def knocked_over(self) -> bool:
        """The standing object (:attr:`TOPPLE_BODY`) was knocked over in this episode."""
        return self._ts[TS_TOPPLE_T] >= 0.0

    @property
    def knocked_over_t(self) -> float | None:
        """When the standing object's tilt first passed :attr:`topple_angle`, or None."""
        w = float(self._ts[TS_TOPPLE_T])
        return None if w < 0.0 else w

    @property
    def work_start(self) -> float | None:
        """When the task's work began (eraser held on the surface, pestle in the mortar, tube
        out of the rack), or None."""
        w = float(self._ts[TS_WORK_T])
        return None if w < 0.0 else w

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
            start = np.asarray(HOME_POSTURE) + jitter(prng, START_JITTER_RAD, len(HOME_POSTURE))
            start[-1] = HOME_POSTURE[-1]  # the gripper starts open, as always
            set_posture(m, d, self.scene.follower, tuple(start))
        rng = np.random.default_rng([self.seed, 4])
        self._place(rng, off)
        d.eq_active[self._lock] = 0
        mujoco.mj_forward(m, d)
        self._ts[:] = 0.0
        self._ts[TS_RELEASE_T] = -1.0
        self._ts[TS_WORK_T] = -1.0
        self._ts[TS_TOPPLE_T] = -1.0
        self._working.clear()
        self.scene.servos.reset()
        self._fault = ""

    @property
    def ends_on_failure(self) -> bool:
        """Whether the first per-period failure ends the episode: in an autonomous run it does
        (the paper stops a failed iteration); in a demonstration the operator goes on and the
        first failure is kept (:func:`vfilc.sim.loop.run_episode`)."""
        return self.mode != "demo"

    def period_check(self, controller) -> Callable[[float, int], str]:
        """The task's checks after each control period, as the episode loop calls them:
        ``check(t, speed_onsets) -> failure`` (``''`` if none), ``t`` the period's time and
        ``speed_onsets`` the follower's speed-limit onsets in it (a bit mask).

        In a demonstration, :meth:`check_failure` on the follower's sensed angles and the
        controller's monitor.  In an autonomous run, the speed limit first (for the tasks
        whose criteria have it: the episode ends before the task's bookkeeping of that
        period), then the compiled bookkeeping (:func:`task_tick` at the period's end,
        ``t + dt``) and what its code means (:meth:`handle`).
        """
        if self.mode == "demo":
            fo, monitor, check = controller.follower, controller.monitor, self.check_failure
            return lambda t, onsets: check(t, fo.theta, monitor)
        speed = "speed_limit" in self.spec.failure_criteria
        ts, (a1, a2, a3, a4, a5, a6, a7, a8, a9) = self._ts, self.tick_args
        dt, handle, working = controller.params.dt, self.handle, self._working.append

        def check(t: float, onsets: int) -> str:
            if speed and onsets:
                return "speed_limit"
            code = task_tick(ts, a1, a2, a3, a4, a5, a6, a7, a8, a9, t + dt)
            working(ts[TS_WORKING])
            return handle(code) if code else ""

        return check

    def tick(self) -> str:
        """The task's bookkeeping for the control period just simulated; returns a failure
        that ends the iteration now (``''`` if none): a simulation fault, a lost grasp or
        fingers closed on nothing.  Engages and releases the grasp lock."""
        code = task_tick(self._ts, *self.tick_args, self.data.time)
        self._working.append(self._ts[TS_WORKING])
        return self.handle(code) if code else ""

    def handle(self, code: int) -> str:
        """Act on a task kernel's code (engage or release the lock); returns the failure it
        means, ``''`` if none."""
        d = self.data
        if code == K_ENGAGE:
            self._engage()
            d.eq_active[self._lock] = 1
            return ""
        if code == K_RELEASE:
            d.eq_active[self._lock] = 0
            return "grasp_lost"
        if code == K_MISSED:
            return "grasp_failure"
        if code == K_TOPPLED:
            return self.TOPPLE_FAILURE
        self._fault = simulation_fault(self.model, d)
        return self._fault or "unstable"

    def check_failure(
        self,
        t: float,
        follower_angles: Sequence[float],
        monitor: LimitMonitor | None = None,
    ) -> str:
        """A failure that ends the iteration now, or ``''``; call after every ``mj_step``.

        ``unstable`` (non-finite state, a fatal MuJoCo warning, a body flung away),
        ``speed_limit`` (only with ``monitor``, for the tasks whose criteria have it),
        ``grasp_lost`` (a held object was let go), ``grasp_failure`` (the fingers closed on
        nothing: sensed gripper angle below ``GRIP_CLOSED_RAD`` without a hold), and the
        task's :attr:`TOPPLE_FAILURE` (mixing: ``mortar_knocked_over``) once its standing
        object's axis has tilted past :attr:`topple_angle`.
        """
        q = np.asarray(follower_angles, dtype=float)
        if not np.all(np.isfinite(q)):
            return "unstable"
        why = self.tick()
        if why.startswith("unstable"):
            return why
        if (
            monitor is not None
            and "speed_limit" in self.spec.failure_criteria
            and monitor.speed_limit
        ):
            return "speed_limit"
        if self.grasp_lost:
            return "grasp_lost"
        return why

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
        ``grasp_failure`` or ``no_shaking_15s``; besides the paper's, the task's
        :attr:`TOPPLE_FAILURE` if its standing object was knocked over during the episode
        (after a speed-limit event, before the rest).  The motion "happened" if the measuring joint
        shows at least one full period (two peaks, :func:`measure_frequency`) of at least
        ``MIN_MOTION_RAD`` after the work started (eraser held on the surface, pestle in the
        mortar, tube out of the rack).
        """
        crit = self.spec.failure_criteria
        no_motion = next(c for c in crit if c.startswith("no_"))
        if "speed_limit" in crit and monitor is not None and monitor.speed_limit:
            return "speed_limit"
        if self.TOPPLE_FAILURE and self.knocked_over:
            return self.TOPPLE_FAILURE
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
        if not fm.measurable or hi - lo < MIN_MOTION_RAD:
            return no_motion
        if self.MOTION_WHILE_WORKING:
            shares = self._shares_between(times >= self.work_start, fm.peak_times)
            if not np.any(shares >= WORKING_SHARE_MIN):
                return no_motion
        return ""

    def working_shares(self, times: np.ndarray, angles_trace: np.ndarray) -> np.ndarray:
        """For each full period of the measuring joint after the work started (from one peak
        of :func:`measure_frequency` to the next), the share of its control periods in which
        the task's work rule held (wiping: the eraser pressed the surface with more than the
        rule's force).  Rows of ``angles_trace`` and ``times`` are the episode's control
        periods since :meth:`reset`, as the episode loop checked them."""
        x = np.asarray(angles_trace, dtype=float)
        times = np.asarray(times, dtype=float)
        if self.work_start is None:
            return np.empty(0)
        after = times >= self.work_start
        fm = measure_frequency(x[after, self._measure_idx], min_peaks=2)
        if not fm.measurable:
            return np.empty(0)
        return self._shares_between(after, fm.peak_times)

    def _shares_between(self, after: np.ndarray, peak_times: np.ndarray) -> np.ndarray:
        """The work rule's share of the periods between successive ``peak_times`` (seconds
        from the first row where ``after`` holds), from the flags kept per control period."""
        working = np.zeros(after.shape[0])
        kept = np.asarray(self._working[: after.shape[0]], dtype=float)
        working[: kept.size] = kept
        w = working[after]
        k = np.rint(np.asarray(peak_times) * CONTROL_HZ).astype(int)
        return np.array([w[a:b].mean() for a, b in zip(k[:-1], k[1:], strict=True)])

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
        cam.lookat[:] = world(0.30, 0.0, 0.14)
        cam.distance, cam.azimuth, cam.elevation = 0.85, 120.0, -18.0
        return cam

    def lock_load_from_rows(self) -> float:
        """Load on the grasp lock (N) from its own constraint rows (``efc_force``): what
        :func:`lock_load` computes without them, kept to check it."""
        d = self.data
        r = self._lock_row
        ne = d.ne  # equality rows come first, and the lock's stay where they are while held
        if r < 0 or r >= ne or d.efc_id[r] != self._lock or d.efc_type[r] != _EQUALITY:
            rows = np.flatnonzero((d.efc_type[:ne] == _EQUALITY) & (d.efc_id[:ne] == self._lock))
            if not rows.size:
                return 0.0
            r = self._lock_row = int(rows[0])
        f = d.efc_force
        if r + 1 < ne and d.efc_id[r + 1] == self._lock:  # a weld: three translational rows
            return math.sqrt(f[r] * f[r] + f[r + 1] * f[r + 1] + f[r + 2] * f[r + 2])
        return abs(float(f[r]))

    # --- helpers for the tasks ---
    def _pairs(self, geoms_a: frozenset[int], geoms_b: frozenset[int]) -> np.ndarray:
        """Indices of the contacts between a geom of ``geoms_a`` and one of ``geoms_b``
        (metrics only; the per-tick checks use sensors)."""
        d = self.data
        if d.ncon == 0:
            return np.empty(0, dtype=int)
        geom = d.contact.geom
        la = np.zeros(self.model.ngeom, dtype=bool)
        lb = np.zeros(self.model.ngeom, dtype=bool)
        la[list(geoms_a)] = True
        lb[list(geoms_b)] = True
        g0, g1 = geom[:, 0], geom[:, 1]
        return np.flatnonzero((la[g0] & lb[g1]) | (la[g1] & lb[g0]))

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
        spec.add_equality(
            name="grasp_lock",
            type=mujoco.mjtEq.mjEQ_JOINT,
            objtype=mujoco.mjtObj.mjOBJ_JOINT,
            name1=f"{name}_slide",
            active=False,
            solref=[0.01, 1.0],
        )
        return body

    def _engage_slide(self) -> None:
        m = self.model
        m.eq_data[self._lock, :] = 0.0
        m.eq_data[self._lock, 0] = self.data.qpos[self._slide_q]


def simulation_fault(m: mujoco.MjModel, d: mujoco.MjData) -> str:
    """Why the simulation became untrustworthy, or ``''``: NaN, a MuJoCo warning, a body
    flung out of the scene.  An iteration that faults ends as a failure with this reason."""
    if not np.isfinite(d.qpos).all() or not np.isfinite(d.qvel).all():
        return "unstable: non-finite state"
    for name, idx in FATAL_WARNINGS:
        if d.warning[idx].number > 0:
            return f"unstable: mujoco warning {name}"
    if m.nbody > 1 and float(np.max(np.abs(d.xpos[1:]))) > SCENE_RADIUS_M:
        return "unstable: body flung out of the scene"
    return ""


#: gripper angle of the open hand (rad)
_GRIP_OPEN = 0.3


#: the operator closes towards this (rad); an object stops the fingers earlier
_GRIP_SQUEEZE = -0.15
