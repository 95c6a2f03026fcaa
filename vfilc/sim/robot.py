"""The simulated CRANE-X7 manipulators of *Setup of Robots*.

Two arms, a leader (held by the operator) and a follower (touching the
environment), each a seven-DoF arm with J3 locked plus a one-DoF gripper.  The
model is written in ``assets/crane_x7/`` from the published numbers (see its
``README.md``); this module loads it, builds the leader-follower scene with
MjSpec, and provides

- index tables from the learned joints (``LEARNED_JOINTS``) to MuJoCo addresses,
- the Dynamixel encoder quantization the controller sees (4096 counts/rev),
- the servo bus (:class:`Encoders`): the controller reads the encoders one control period
  late, as the hardware loop does;
- the servos themselves (:class:`Servos`): a commanded torque becomes joint torque only
  within the motor's torque-speed envelope;
- *true-state* accessors (angles, velocities, external torques) that only tests
  and figures use to validate the controller; the controller itself only sees
  quantized encoder angles and its own torque commands.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numba
import numpy as np

from vfilc.core.config import (
    ENCODER_COUNTS,
    HOME_POSTURE,
    LEARNED_JOINTS,
    PLANTS,
    SERVO_NO_LOAD_SPEED,
    TORQUE_LIMIT,
    ConfigError,
    PlantSpec,
    check_plant,
)

__all__ = [
    "ASSET_DIR",
    "ARM_XML",
    "SCENE_XML",
    "ALL_JOINTS",
    "LOCKED_JOINT",
    "ENCODER_RESOLUTION",
    "ArmIndex",
    "Encoders",
    "Servos",
    "servo_envelope",
    "drive_servos",
    "ArmScene",
    "BilateralScene",
    "FollowerScene",
    "SpecEdit",
    "ContactBox",
    "quantize",
    "load_arm_model",
    "load_arm_scene",
    "load_bilateral_scene",
    "load_follower_scene",
    "set_posture",
    "true_angles",
    "true_velocities",
    "contact_torque",
    "constraint_rows_torque",
    "tcp_position",
]

ASSET_DIR: Path = Path(__file__).resolve().parents[1] / "assets" / "crane_x7"
ARM_XML: Path = ASSET_DIR / "crane_x7.xml"
SCENE_XML: Path = ASSET_DIR / "scene.xml"

#: Every joint of one arm in kinematic order; ``grip_mimic`` is finger B.
ALL_JOINTS: tuple[str, ...] = ("j1", "j2", "j3", "j4", "j5", "j6", "j7", "grip", "grip_mimic")
#: The joint the paper constrains to remove the redundant DoF.
LOCKED_JOINT: str = "j3"
#: One encoder count in radians.
ENCODER_RESOLUTION: float = 2.0 * math.pi / ENCODER_COUNTS

_CONTACT_TYPES = (
    int(mujoco.mjtConstraint.mjCNSTR_CONTACT_FRICTIONLESS),
    int(mujoco.mjtConstraint.mjCNSTR_CONTACT_PYRAMIDAL),
    int(mujoco.mjtConstraint.mjCNSTR_CONTACT_ELLIPTIC),
)


def quantize(angle: float, resolution: float = ENCODER_RESOLUTION) -> float:
    """Return ``angle`` as a Dynamixel encoder reports it: a whole number of counts."""
    return round(angle / resolution) * resolution


@dataclass(frozen=True)
class ArmIndex:
    """Where one arm's learned joints live in a compiled model.

    All tuples follow ``LEARNED_JOINTS`` (j1 j2 j4 j5 j6 j7 grip).
    """

    prefix: str
    joint_names: tuple[str, ...]
    qpos: tuple[int, ...]
    dof: tuple[int, ...]
    actuator: tuple[int, ...]
    torque_limit: tuple[float, ...]
    locked_qpos: int  #: qpos address of J3
    locked_dof: int
    mimic_qpos: int  #: qpos address of finger B
    mimic_dof: int
    all_dof: tuple[int, ...]  #: the nine DoFs of this arm, in ``ALL_JOINTS`` order
    body_ids: frozenset[int]  #: bodies of this arm (for sorting contacts)
    tcp_site: int
    encoder_adr: tuple[int, ...]  #: sensordata addresses of the encoders (``enc_<joint>``)

    @property
    def n(self) -> int:
        return len(self.qpos)


@dataclass
class ArmScene:
    """One arm on the floor (``scene.xml``)."""

    model: mujoco.MjModel
    data: mujoco.MjData
    arm: ArmIndex


# --- the servo bus and the servos: what stands between the controller and the joints ---


class Encoders:
    """The servo bus's delivery of the encoder angles: where a controller reads them.

    The hardware loop reads every servo's position over the bus, computes, and writes the
    commands back; the command acts on angles one control period old.  MuJoCo evaluates
    sensors at the start of ``mj_step``, so the ``enc_<joint>`` sensors (``jointpos``)
    read after a step hold the angles of the state the step started from: a controller that
    reads them between ``mj_step`` calls lags by exactly one period.  Without the bus delay
    (``delay=False``, the ideal plant of the ablation) the controller reads the current
    joint angles instead.  Either way it gets raw angles; quantising them to whole encoder
    counts is the controller's encoder model (:func:`quantize`).

    ``buffer`` is the array to read from, ``leader`` / ``follower`` the addresses of each
    arm's learned joints in it.
    """

    def __init__(self, data: mujoco.MjData, arms: dict[str, ArmIndex], delay: bool) -> None:
        self.delay = bool(delay)
        self.buffer: np.ndarray = data.sensordata if self.delay else data.qpos
        addr = {k: (a.encoder_adr if self.delay else a.qpos) for k, a in arms.items()}
        self.leader: tuple[int, ...] | None = addr.get("leader")
        self.follower: tuple[int, ...] = addr["follower"]

    def read(self, arm: str) -> np.ndarray:
        """The raw angles the bus delivers now for ``arm`` (a copy)."""
        adr = getattr(self, arm)
        if adr is None:
            raise ConfigError(f"this scene has no {arm} arm")
        return self.buffer[list(adr)].copy()


def servo_envelope(
    omega: np.ndarray | float,
    stall: np.ndarray | Sequence[float] | float = TORQUE_LIMIT,
    no_load: np.ndarray | Sequence[float] | float = SERVO_NO_LOAD_SPEED,
) -> tuple[np.ndarray, np.ndarray]:
    """The torque range ``(lo, hi)`` (N·m) a servo can deliver at joint speed ``omega``.

    A current-controlled DC servo follows its commanded current until the supply voltage
    runs out: ``v = R i + K ω <= V``.  With the stall torque τ_s (current at ``V`` with the
    rotor held) and the no-load speed ω_0 that is ``τ <= τ_s (1 − ω/ω_0)`` when driving in
    the direction of motion; against the motion (braking) back-EMF helps the current, and
    only the current limit binds, taken as the stall current: ``|τ| <= τ_s``.  So
    ``hi = min(τ_s, τ_s − kω)``, ``lo = max(−τ_s, −τ_s − kω)`` with ``k = τ_s / ω_0``.
    """
    w = np.asarray(omega, dtype=float)
    ts = np.asarray(stall, dtype=float)
    k = ts / np.asarray(no_load, dtype=float)
    hi = np.minimum(ts, ts - k * w)
    lo = np.maximum(-ts, -ts - k * w)
    return lo, hi


@numba.njit(cache=True)
def drive_servos(cmd, qvel, dof, act, stall, slope, limits, ctrl, hits):  # pragma: no cover
    """Commanded torques -> actuator torques within each servo's envelope (``servo_envelope``);
    ``hits[a, i]`` counts the periods joint ``i`` of arm ``a`` spent against it."""
    for a in range(cmd.shape[0]):
        for i in range(cmd.shape[1]):
            c = cmd[a, i]
            if limits:
                w = qvel[dof[a, i]]
                ts = stall[i]
                hi = ts - slope[i] * w
                if hi > ts:
                    hi = ts
                lo = -ts - slope[i] * w
                if lo < -ts:
                    lo = -ts
                if c > hi:
                    c = hi
                    hits[a, i] += 1
                elif c < lo:
                    c = lo
                    hits[a, i] += 1
            ctrl[act[a, i]] = c


class Servos:
    """The Dynamixel servos of a scene's arms (XM540-W270 on J2, XM430-W350 elsewhere).

    :meth:`apply` takes the controller's commanded torques (its commanded currents times the
    torque constant), one row per arm, and writes the torque each motor can actually deliver
    at its true speed into ``data.ctrl`` (:func:`servo_envelope`: stall torque and no-load
    speed of the ROBOTIS e-manual at 12 V).  The motor's electrical dynamics are left out: the
    servo's current loop settles far within the 2 ms control period.  ``limits=False`` (the
    ideal plant) passes the commands through unchanged.  :attr:`hits` counts, per arm and
    joint, the control periods spent against the envelope.
    """

    def __init__(self, data: mujoco.MjData, arms: Sequence[ArmIndex], limits: bool = True) -> None:
        self.data = data
        self.limits = bool(limits)
        self.arms = tuple(arms)
        self._dof = np.array([a.dof for a in self.arms], dtype=np.int64)
        self._act = np.array([a.actuator for a in self.arms], dtype=np.int64)
        self.stall = np.asarray(TORQUE_LIMIT, dtype=float)
        self.no_load = np.asarray(SERVO_NO_LOAD_SPEED, dtype=float)
        self._slope = self.stall / self.no_load
        self._qvel = data.qvel
        self._ctrl = data.ctrl
        self.hits = np.zeros((len(self.arms), len(LEARNED_JOINTS)), dtype=np.int64)
        #: the compiled loop's view of the servos: joint/actuator indices, and the stall
        #: torque, the envelope's slope and the on/off switch
        self.index = np.stack([self._dof, self._act])
        self.constants = np.stack(
            [self.stall, self._slope, np.full(len(LEARNED_JOINTS), float(self.limits))]
        )

    def apply(self, commands: np.ndarray) -> None:
        """Drive the motors with ``commands``: shape ``(n_arms, 7)``, one row per arm, or
        ``(7,)`` for the follower alone (the last arm), N·m."""
        if commands.ndim == 2:
            drive_servos(commands, self._qvel, self._dof, self._act, self.stall,
                         self._slope, self.limits, self._ctrl, self.hits)  # fmt: skip
        else:
            idx, hits = self.follower_index, self.hits[-1:]
            drive_servos(commands.reshape(1, -1), self._qvel, idx[0], idx[1], self.stall,
                         self._slope, self.limits, self._ctrl, hits)  # fmt: skip

    @property
    def follower_index(self) -> np.ndarray:
        """:attr:`index` of the follower (the last arm) alone: ``(2, 1, 7)``."""
        return np.ascontiguousarray(self.index[:, -1:])

    def reset(self) -> None:
        """Zero the envelope counters."""
        self.hits[:] = 0


@dataclass
class BilateralScene:
    """Leader and follower side by side, prefixed ``leader_`` and ``follower_``."""

    model: mujoco.MjModel
    data: mujoco.MjData
    leader: ArmIndex
    follower: ArmIndex
    contact_geom: int | None  #: id of the follower's contact surface, if one was added
    plant: PlantSpec = PLANTS["full"]
    encoders: Encoders = field(init=False)
    servos: Servos = field(init=False)

    def __post_init__(self) -> None:
        arms = {"leader": self.leader, "follower": self.follower}
        self.encoders = Encoders(self.data, arms, self.plant.bus_delay)
        self.servos = Servos(self.data, (self.leader, self.follower), self.plant.servo_limits)


@dataclass
class FollowerScene:
    """The follower alone (autonomous runs), at the same place as in :class:`BilateralScene`.

    ``leader`` is always None; the follower keeps its prefix ``follower_`` and its world
    position, so task objects placed for a bilateral scene sit in the same spot here.
    """

    model: mujoco.MjModel
    data: mujoco.MjData
    follower: ArmIndex
    contact_geom: int | None
    plant: PlantSpec = PLANTS["full"]
    leader: None = None
    encoders: Encoders = field(init=False)
    servos: Servos = field(init=False)

    def __post_init__(self) -> None:
        self.encoders = Encoders(self.data, {"follower": self.follower}, self.plant.bus_delay)
        self.servos = Servos(self.data, (self.follower,), self.plant.servo_limits)


#: A function that adds to a scene's MjSpec before it is compiled (task objects, options).
SpecEdit = Callable[[mujoco.MjSpec], None]


@dataclass(frozen=True)
class ContactBox:
    """A fixed box placed in the follower's path, in the follower's base frame (m).

    The default's top (z = 0.12 m) lies a few centimetres under the finger pads at the home
    posture: lowering j2/j4 by ~0.1 rad brings the follower onto it.
    """

    center: tuple[float, float, float] = (0.35, 0.0, 0.06)
    half_size: tuple[float, float, float] = (0.1, 0.1, 0.06)
    solref: tuple[float, float] = (0.01, 1.0)


def _arm_index(model: mujoco.MjModel, prefix: str = "") -> ArmIndex:
    def jid(name: str) -> int:
        i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, prefix + name)
        if i < 0:
            raise ConfigError(f"model has no joint {prefix + name!r}")
        return i

    qpos = tuple(int(model.jnt_qposadr[jid(n)]) for n in LEARNED_JOINTS)
    dof = tuple(int(model.jnt_dofadr[jid(n)]) for n in LEARNED_JOINTS)
    act = tuple(
        mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, prefix + n) for n in LEARNED_JOINTS
    )
    if min(act) < 0:
        raise ConfigError(f"model lacks an actuator of {LEARNED_JOINTS} with prefix {prefix!r}")
    limits = tuple(float(model.actuator_ctrlrange[a, 1]) for a in act)
    sensors = tuple(
        mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, f"{prefix}enc_{n}")
        for n in LEARNED_JOINTS
    )
    if min(sensors) < 0:
        raise ConfigError(f"model lacks the encoder sensors enc_<joint> with prefix {prefix!r}")
    base = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, prefix + "base")
    bodies = frozenset(b for b in range(model.nbody) if _has_ancestor(model, b, base))
    return ArmIndex(
        prefix=prefix,
        joint_names=tuple(prefix + n for n in LEARNED_JOINTS),
        qpos=qpos,
        dof=dof,
        actuator=act,
        torque_limit=limits,
        locked_qpos=int(model.jnt_qposadr[jid(LOCKED_JOINT)]),
        locked_dof=int(model.jnt_dofadr[jid(LOCKED_JOINT)]),
        mimic_qpos=int(model.jnt_qposadr[jid("grip_mimic")]),
        mimic_dof=int(model.jnt_dofadr[jid("grip_mimic")]),
        all_dof=tuple(int(model.jnt_dofadr[jid(n)]) for n in ALL_JOINTS),
        body_ids=bodies,
        tcp_site=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, prefix + "tcp"),
        encoder_adr=tuple(int(model.sensor_adr[i]) for i in sensors),
    )


def _has_ancestor(model: mujoco.MjModel, body: int, ancestor: int) -> bool:
    while body > 0:
        if body == ancestor:
            return True
        body = int(model.body_parentid[body])
    return ancestor == 0


def _check_limits(arm: ArmIndex) -> None:
    if tuple(round(x, 6) for x in arm.torque_limit) != TORQUE_LIMIT:
        raise ConfigError(
            f"actuator ctrlrange {arm.torque_limit} differs from config.TORQUE_LIMIT {TORQUE_LIMIT}"
        )


def set_posture(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    arm: ArmIndex,
    posture: tuple[float, ...] | list[float] = HOME_POSTURE,
) -> None:
    """Put one arm at rest in ``posture`` (learned joints); J3 at 0, finger B mirroring."""
    if len(posture) != arm.n:
        raise ConfigError(f"posture needs {arm.n} angles ({LEARNED_JOINTS}), got {len(posture)}")
    for adr, q in zip(arm.qpos, posture, strict=True):
        data.qpos[adr] = float(q)
    data.qpos[arm.locked_qpos] = 0.0
    data.qpos[arm.mimic_qpos] = float(posture[-1])
    for dof in arm.all_dof:
        data.qvel[dof] = 0.0
    mujoco.mj_forward(model, data)


def load_arm_model() -> mujoco.MjModel:
    """The bare arm (no floor): the nominal model of the gravity compensation."""
    return mujoco.MjModel.from_xml_path(str(ARM_XML))


def load_arm_scene(posture: tuple[float, ...] | list[float] = HOME_POSTURE) -> ArmScene:
    """One CRANE-X7 on the floor (``scene.xml``), at rest in ``posture``."""
    model = mujoco.MjModel.from_xml_path(str(SCENE_XML))
    data = mujoco.MjData(model)
    arm = _arm_index(model)
    _check_limits(arm)
    set_posture(model, data, arm, posture)
    return ArmScene(model, data, arm)


def _bilateral_spec(
    spacing: float,
    contact_box: ContactBox | None,
    sides: tuple[str, ...] = ("leader_", "follower_"),
) -> mujoco.MjSpec:
    arm = mujoco.MjSpec.from_file(str(ARM_XML))
    world = mujoco.MjSpec.from_file(str(SCENE_XML))
    # scene.xml includes one arm: drop it and attach two prefixed copies instead.
    world.delete(world.body("base"))
    for name in [a.name for a in world.actuators]:
        world.delete(world.actuator(name))
    for name in [e.name for e in world.equalities]:
        world.delete(world.equality(name))
    for ex in list(world.excludes):
        world.delete(ex)
    for key in list(world.keys):
        world.delete(key)
    world.modelname = "crane_x7 bilateral"
    world.stat.center = [0.15, 0.0, 0.25]
    world.stat.extent = 0.9
    for prefix, y in (("leader_", -spacing / 2), ("follower_", spacing / 2)):
        if prefix not in sides:
            continue
        frame = world.worldbody.add_frame(pos=[0.0, y, 0.0])
        world.attach(arm.copy(), prefix=prefix, frame=frame)
    if contact_box is not None:
        cx, cy, cz = contact_box.center
        world.worldbody.add_geom(
            name="follower_contact_box",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            pos=[cx, cy + spacing / 2, cz],
            size=list(contact_box.half_size),
            rgba=[0.8, 0.5, 0.2, 1.0],
            contype=1,
            conaffinity=1,
            solref=list(contact_box.solref),
        )
    return world


def _check_spacing(spacing: object) -> float:
    if not (isinstance(spacing, int | float) and math.isfinite(spacing) and spacing > 0.3):
        raise ConfigError(f"spacing must be a distance > 0.3 m between the bases, got {spacing!r}")
    return float(spacing)


def _compile(
    spacing: float, contact_box: ContactBox | None, sides: tuple[str, ...], edit: SpecEdit | None
) -> mujoco.MjModel:
    with warnings.catch_warnings():
        # MjSpec warns that the arm's <option> differs from scene.xml's: scene.xml's is kept
        warnings.simplefilter("ignore", UserWarning)
        spec = _bilateral_spec(spacing, contact_box, sides)
        if edit is not None:
            edit(spec)
        return spec.compile()


def load_bilateral_scene(
    spacing: float = 0.6,
    contact_box: ContactBox | None = None,
    posture: tuple[float, ...] | list[float] = HOME_POSTURE,
    edit: SpecEdit | None = None,
    plant: str | PlantSpec = "full",
) -> BilateralScene:
    """Leader (y = −spacing/2) and follower (y = +spacing/2) on one floor.

    ``contact_box`` adds a fixed box in the follower's path (in the follower's
    base frame); the arms never collide with each other (``contype=1,
    conaffinity=0`` on every link), only with the floor and the box.  ``edit``
    may add task objects to the MjSpec before it is compiled (the follower's
    bodies are named ``follower_<name>``, its base stands at y = +spacing/2).
    ``plant`` names the plant's speed-resisting effects (``config.PLANTS``).
    """
    spacing = _check_spacing(spacing)
    plant = check_plant(plant)
    model = _compile(spacing, contact_box, ("leader_", "follower_"), edit)
    data = mujoco.MjData(model)
    leader = _arm_index(model, "leader_")
    follower = _arm_index(model, "follower_")
    _check_limits(leader)
    _check_limits(follower)
    set_posture(model, data, leader, posture)
    set_posture(model, data, follower, posture)
    gid = None
    if contact_box is not None:
        gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "follower_contact_box")
    return BilateralScene(model, data, leader, follower, gid, plant)


def load_follower_scene(
    spacing: float = 0.6,
    contact_box: ContactBox | None = None,
    posture: tuple[float, ...] | list[float] = HOME_POSTURE,
    edit: SpecEdit | None = None,
    plant: str | PlantSpec = "full",
) -> FollowerScene:
    """The follower of :func:`load_bilateral_scene` alone, for autonomous runs (cheaper).

    Same arguments; the follower stands at y = +spacing/2 as in the bilateral scene.
    """
    spacing = _check_spacing(spacing)
    plant = check_plant(plant)
    model = _compile(spacing, contact_box, ("follower_",), edit)
    data = mujoco.MjData(model)
    follower = _arm_index(model, "follower_")
    _check_limits(follower)
    set_posture(model, data, follower, posture)
    gid = None
    if contact_box is not None:
        gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "follower_contact_box")
    return FollowerScene(model, data, follower, gid, plant)


# --- true state: for validation and figures only, never read by the controller ---


def true_angles(data: mujoco.MjData, arm: ArmIndex) -> np.ndarray:
    """True joint angles of the learned joints (rad)."""
    return data.qpos[list(arm.qpos)].copy()


def true_velocities(data: mujoco.MjData, arm: ArmIndex) -> np.ndarray:
    """True joint velocities of the learned joints (rad/s)."""
    return data.qvel[list(arm.dof)].copy()


def constraint_rows_torque(
    model: mujoco.MjModel, data: mujoco.MjData, arm: ArmIndex, types: tuple[int, ...]
) -> np.ndarray:
    """Generalized force of the constraint rows of ``types`` on the learned joints.

    Sums ``efc_J^T efc_force`` over those rows (the model uses a dense Jacobian);
    the gripper entry adds finger B's share, which the mimic equality hands to
    the actuated finger.
    """
    nefc = int(data.nefc)
    if nefc == 0:
        return np.zeros(arm.n)
    jac = np.asarray(data.efc_J).reshape(-1)[: nefc * model.nv].reshape(nefc, model.nv)
    mask = np.isin(np.asarray(data.efc_type[:nefc]), types)
    if not mask.any():
        return np.zeros(arm.n)
    rows = np.ascontiguousarray(jac[mask])
    qfrc = np.zeros(model.nv)  # rows^T f with MuJoCo's own product, not a CPU-dependent BLAS
    mujoco.mju_mulMatTVec(qfrc, rows, np.ascontiguousarray(data.efc_force[:nefc][mask]))
    out = qfrc[list(arm.dof)]
    out[-1] += qfrc[arm.mimic_dof]
    return out


def contact_torque(model: mujoco.MjModel, data: mujoco.MjData, arm: ArmIndex) -> np.ndarray:
    """True generalized contact force on the learned joints (N·m), environment on arm.

    The reaction torque an RFOB estimates is the load the environment puts on
    the motor, i.e. ``-contact_torque`` (see :mod:`vfilc.sim.control`).
    """
    return constraint_rows_torque(model, data, arm, _CONTACT_TYPES)


def tcp_position(data: mujoco.MjData, arm: ArmIndex) -> np.ndarray:
    """World position of the point between the finger pads (m)."""
    return data.site_xpos[arm.tcp_site].copy()
