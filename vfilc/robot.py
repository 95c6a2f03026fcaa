"""The simulated CRANE-X7 manipulators of *Setup of Robots*.

Two arms, a leader (held by the operator) and a follower (touching the
environment), each a seven-DoF arm with J3 locked plus a one-DoF gripper.  The
model is written in ``assets/crane_x7/`` from the published numbers (see its
``README.md``); this module loads it, builds the leader-follower scene with
MjSpec, and provides

- index tables from the learned joints (``LEARNED_JOINTS``) to MuJoCo addresses,
- the Dynamixel encoder quantization the controller sees (4096 counts/rev),
- *true-state* accessors (angles, velocities, external torques) that only tests
  and figures use to validate the controller; the controller itself only sees
  quantized encoder angles and its own torque commands.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from vfilc.config import ENCODER_COUNTS, HOME_POSTURE, LEARNED_JOINTS, TORQUE_LIMIT, ConfigError

__all__ = [
    "ASSET_DIR",
    "ARM_XML",
    "SCENE_XML",
    "ALL_JOINTS",
    "LOCKED_JOINT",
    "ENCODER_RESOLUTION",
    "ArmIndex",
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

ASSET_DIR: Path = Path(__file__).resolve().parent / "assets" / "crane_x7"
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

    @property
    def n(self) -> int:
        return len(self.qpos)


@dataclass
class ArmScene:
    """One arm on the floor (``scene.xml``)."""

    model: mujoco.MjModel
    data: mujoco.MjData
    arm: ArmIndex


@dataclass
class BilateralScene:
    """Leader and follower side by side, prefixed ``leader_`` and ``follower_``."""

    model: mujoco.MjModel
    data: mujoco.MjData
    leader: ArmIndex
    follower: ArmIndex
    contact_geom: int | None  #: id of the follower's contact surface, if one was added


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
    leader: None = None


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
) -> BilateralScene:
    """Leader (y = −spacing/2) and follower (y = +spacing/2) on one floor.

    ``contact_box`` adds a fixed box in the follower's path (in the follower's
    base frame); the arms never collide with each other (``contype=1,
    conaffinity=0`` on every link), only with the floor and the box.  ``edit``
    may add task objects to the MjSpec before it is compiled (the follower's
    bodies are named ``follower_<name>``, its base stands at y = +spacing/2).
    """
    spacing = _check_spacing(spacing)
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
    return BilateralScene(model, data, leader, follower, gid)


def load_follower_scene(
    spacing: float = 0.6,
    contact_box: ContactBox | None = None,
    posture: tuple[float, ...] | list[float] = HOME_POSTURE,
    edit: SpecEdit | None = None,
) -> FollowerScene:
    """The follower of :func:`load_bilateral_scene` alone, for autonomous runs (cheaper).

    Same arguments; the follower stands at y = +spacing/2 as in the bilateral scene.
    """
    spacing = _check_spacing(spacing)
    model = _compile(spacing, contact_box, ("follower_",), edit)
    data = mujoco.MjData(model)
    follower = _arm_index(model, "follower_")
    _check_limits(follower)
    set_posture(model, data, follower, posture)
    gid = None
    if contact_box is not None:
        gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "follower_contact_box")
    return FollowerScene(model, data, follower, gid)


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
    qfrc = jac[mask].T @ np.asarray(data.efc_force[:nefc])[mask]
    out = qfrc[list(arm.dof)]
    out[-1] += qfrc[arm.mimic_dof]
    return out


def contact_torque(model: mujoco.MjModel, data: mujoco.MjData, arm: ArmIndex) -> np.ndarray:
    """True generalized contact force on the learned joints (N·m), environment on arm.

    The reaction torque an RFOB estimates is the load the environment puts on
    the motor, i.e. ``-contact_torque`` (see :mod:`vfilc.control`).
    """
    return constraint_rows_torque(model, data, arm, _CONTACT_TYPES)


def tcp_position(data: mujoco.MjData, arm: ArmIndex) -> np.ndarray:
    """World position of the point between the finger pads (m)."""
    return data.site_xpos[arm.tcp_site].copy()
