"""Shaking: grasp the plugged tube in its rack, pull it out, shake by rolling J7."""

from __future__ import annotations

import math

import mujoco
import numpy as np

from vfilc.core.config import (
    WATER_ML,
    check_frequency,
    check_seed,
)
from vfilc.sim.tasks.base import (
    _GRIP_OPEN,
    _GRIP_SQUEEZE,
    TaskEnv,
)
from vfilc.sim.tasks.kernel import WORK_ABOVE
from vfilc.sim.tasks.scene import (
    BODY,
    XBODY,
    frame_sensor,
    jitter,
    wobble,
    world,
)
from vfilc.sim.tasks.trajectory import _HOME_POSE, Pose, TaskTrajectory

_RACK_X = 0.40
_RACK_BASE = 0.03  #: top of the rack's base, where the tube stands (m)
_RACK_TOP = 0.07
_TUBE_R = 0.013
_TUBE_HALF = 0.052  #: capsule half-length: 13 cm tube with the rounded ends
_TUBE_INNER_HALF = 0.06  #: the water's column moves in ±6 cm about the tube's centre
_TUBE_INNER_AREA = math.pi * 0.011**2  #: m²
_GRASP_Z = 0.125
_SHAKE_AMPLITUDE = 0.3  #: J7 swing (rad): 2π·2 Hz·0.3 stays under the 4.8 rad/s limit
_PULL = 0.10


class ShakingEnv(TaskEnv):
    """Shaking: grasp the plugged tube in its rack, pull it out, shake by rolling J7."""

    task = "shaking"
    HOLD_GEOM = "tube"
    HOLD_BODY = "tube"
    #: the work starts once the held tube's centre is 5 mm above where it leaves the rack
    WORK_RULE = (WORK_ABOVE, _TUBE_HALF + _TUBE_R + _RACK_TOP + 0.005, 0.0)
    FRICTIONLESS_GEOMS = ("tube", "rack_base", *(f"rack_wall_{k}" for k in range(4)))

    def _edit(self, spec: mujoco.MjSpec) -> None:
        rack = spec.worldbody.add_body(name="rack", pos=world(_RACK_X, 0.0, 0.0))
        wood = [0.7, 0.55, 0.35, 1.0]
        rack.add_geom(
            name="rack_base",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[0.045, 0.045, _RACK_BASE / 2.0],
            pos=[0.0, 0.0, _RACK_BASE / 2.0],
            rgba=wood,
        )
        gap = _TUBE_R + 0.0015
        hz = (_RACK_TOP - _RACK_BASE) / 2.0
        for k, (dx, dy) in enumerate(((1, 0), (-1, 0), (0, 1), (0, -1))):
            rack.add_geom(
                name=f"rack_wall_{k}",
                type=mujoco.mjtGeom.mjGEOM_BOX,
                size=[0.004 if dx else gap + 0.008, 0.004 if dy else gap + 0.008, hz],
                pos=[dx * (gap + 0.004), dy * (gap + 0.004), _RACK_BASE + hz],
                rgba=wood,
            )
        tube = spec.worldbody.add_body(
            name="tube", pos=world(_RACK_X, 0.0, _RACK_BASE + _TUBE_HALF + _TUBE_R)
        )
        tube.add_freejoint()
        tube.add_geom(
            name="tube",
            type=mujoco.mjtGeom.mjGEOM_CAPSULE,
            size=[_TUBE_R, _TUBE_HALF, 0.0],
            mass=0.012,
            rgba=[0.85, 0.9, 0.95, 0.45],
            friction=[0.8, 0.005, 0.0001],
            contype=1,
            conaffinity=1,
        )
        tube.add_geom(
            name="plug",
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[0.0115, 0.008, 0.0],
            pos=[0.0, 0.0, _TUBE_HALF + _TUBE_R - 0.004],
            mass=0.003,
            rgba=[0.8, 0.15, 0.15, 1.0],
            contype=0,
            conaffinity=0,
        )
        ml = WATER_ML[self.condition]
        half_col = ml * 1e-6 / _TUBE_INNER_AREA / 2.0
        water = tube.add_body(name="water")
        water.add_joint(
            name="water_slide",
            type=mujoco.mjtJoint.mjJNT_SLIDE,
            axis=[0.0, 0.0, 1.0],
            range=[-_TUBE_INNER_HALF + half_col, _TUBE_INNER_HALF - half_col],
            damping=[0.02 * ml, 0.0, 0.0],
            solref_limit=[0.02, 1.0],
        )
        water.add_geom(
            name="water",
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[0.0105, half_col, 0.0],
            mass=ml / 1000.0,
            rgba=[0.2, 0.45, 0.95, 0.7],
            contype=0,
            conaffinity=0,
        )
        frame_sensor(spec, "work", (XBODY, "tube"), (XBODY, "rack"))
        spec.add_sensor(
            name="water_acc",
            type=mujoco.mjtSensor.mjSENS_FRAMELINACC,
            objtype=BODY,
            objname="water",
        )
        spec.add_equality(
            name="grasp_lock",
            type=mujoco.mjtEq.mjEQ_WELD,
            objtype=mujoco.mjtObj.mjOBJ_BODY,
            name1="tube",
            name2="follower_link7",
            active=False,
            solref=[0.01, 1.0],
        )

    def _setup(self) -> None:
        m = self.model
        self._tube_body = self._bid("tube")
        self._hand_body = self._bid("follower_link7")
        self._water_body = self._bid("water")
        self._rack_body = self._bid("rack")
        self._rack_pos0 = m.body_pos[self._rack_body].copy()
        self._tube_q = int(m.jnt_qposadr[m.body_jntadr[self._tube_body]])
        wj = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "water_slide")
        self._water_q = int(m.jnt_qposadr[wj])
        self._water_low = float(m.jnt_range[wj, 0])
        self._water_kg = WATER_ML[self.condition] / 1000.0
        self._j7 = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "follower_j7")
        self._acc_adr = self._sid("water_acc")

    def _place(self, rng: np.random.Generator, offset: np.ndarray) -> None:
        m, d = self.model, self.data
        noise = np.array([*jitter(rng, 0.002, 2), 0.0])
        m.body_pos[self._rack_body] = self._rack_pos0 + noise + offset
        q = self._tube_q
        d.qpos[q : q + 3] = m.body_pos[self._rack_body] + (0, 0, _RACK_BASE + _TUBE_HALF + _TUBE_R)
        d.qpos[q + 3 : q + 7] = (1.0, 0.0, 0.0, 0.0)
        d.qpos[self._water_q] = self._water_low

    def _engage(self) -> None:
        """Weld the tube to the hand at their current relative pose."""
        m, d = self.model, self.data
        t1, t2 = self._tube_body, self._hand_body
        m.eq_data[self._lock, 0:3] = 0.0
        rel = np.empty(3)  # r1^T (p2 - p1), MuJoCo's own product (a BLAS one depends on the CPU)
        mujoco.mju_mulMatTVec3(rel, d.xmat[t1], d.xpos[t2] - d.xpos[t1])
        m.eq_data[self._lock, 3:6] = rel
        q1 = np.empty(4)
        mujoco.mju_negQuat(q1, d.xquat[t1])
        rel = np.empty(4)
        mujoco.mju_mulQuat(rel, q1, d.xquat[t2])
        m.eq_data[self._lock, 6:10] = rel
        m.eq_data[self._lock, 10] = 1.0

    def _lift(self) -> float:
        z0 = self.model.body_pos[self._rack_body][2] + _RACK_BASE + _TUBE_HALF + _TUBE_R
        return float(self.data.xpos[self._tube_body][2] - z0)

    def water_load(self) -> float:
        """Torque of the water about the J7 axis (N·m): r × m(g − a) of the lumped mass, with
        its acceleration a from an accelerometer-like sensor (``framelinacc``, world frame)."""
        d = self.data
        if not self.grasped:
            return 0.0
        a = d.sensordata[self._acc_adr : self._acc_adr + 3]
        rx, ry, rz = (d.xpos[self._water_body] - d.xanchor[self._j7]).tolist()
        fx, fy, fz = (self._water_kg * (self.model.opt.gravity - a)).tolist()
        ax, ay, az = d.xaxis[self._j7].tolist()
        return ax * (ry * fz - rz * fy) + ay * (rz * fx - rx * fz) + az * (rx * fy - ry * fx)

    def metrics(self) -> dict[str, float]:
        return {
            "water_load_nm": self.water_load(),
            "tube_lift_m": self._lift(),
            "grasped": float(self.grasped),
        }

    def operator_trajectory(
        self, frequency: float, seed: int = 0, *, amplitude: float = 1.0
    ) -> TaskTrajectory:
        """Turn the hand forward (J7 by 90° so the fingers close sideways), reach the tube,
        grasp, pull it out of the rack, then shake by rolling J7 ±0.3 rad (±10 %)."""
        f = check_frequency(frequency)
        rng = np.random.default_rng([check_seed(seed), 3])
        dur = 1.0 + jitter(rng, 0.1, 4)
        # the operator aims at where the tube stands in the nominal set-up: a rack moved by
        # ``object_offset`` makes the grasp miss
        xt, yt = float(_RACK_X), 0.0
        z = _GRASP_Z + float(jitter(rng, 0.003))
        roll = math.pi / 2.0
        swing = _SHAKE_AMPLITUDE * (1.0 + float(jitter(rng, 0.1)))
        pre: Pose = (xt - 0.07, yt, z, math.pi / 2.0, roll, _GRIP_OPEN)
        at: Pose = (xt, yt, z, math.pi / 2.0, roll, _GRIP_OPEN)
        held: Pose = (xt, yt, z, math.pi / 2.0, roll, _GRIP_SQUEEZE)
        out: Pose = (xt - 0.03, yt, z + _PULL, math.pi / 2.0, roll, _GRIP_SQUEEZE)
        keys = [
            ("approach", 1.8 * dur[0], pre),
            ("reach", 1.0 * dur[1], at),
            ("grasp", 1.2 * dur[2], held),
            ("pull", 1.4 * dur[3], out),
        ]
        wander = wobble(rng)
        return TaskTrajectory(
            f,
            _HOME_POSE,
            keys,
            "shake",
            lambda phi: (0.0, 0.0, 0.0, 0.0, swing * np.sin(phi), 0.0),
            amplitude=amplitude,
            ramp_s=0.5,
            wobble=wander,
        )

    def camera(self) -> mujoco.MjvCamera:
        cam = super().camera()
        cam.lookat[:] = world(0.36, 0.0, 0.16)
        cam.distance = 0.7
        return cam
