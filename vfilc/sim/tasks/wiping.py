"""Wiping: press the loosely held eraser onto the fixed surface, grasp it, wipe (J2)."""

from __future__ import annotations

import math

import mujoco
import numpy as np

from vfilc.core.config import (
    ERASER_FRICTION,
    WIPING_SURFACE_TOP,
    check_frequency,
    check_seed,
)
from vfilc.sim.tasks.base import (
    _GRIP_OPEN,
    _GRIP_SQUEEZE,
    TaskEnv,
)
from vfilc.sim.tasks.kernel import TS_WORK_VALUE, WORK_FORCE
from vfilc.sim.tasks.scene import (
    GEOM,
    SUBTREE,
    contact_sensor,
    jitter,
    wobble,
    world,
)
from vfilc.sim.tasks.trajectory import _HOME_POSE, Pose, TaskTrajectory

_SURF_X = 0.36  #: centre of the wiping surface and of the strokes
_ERASER_HALF = (0.012, 0.025, 0.006)  #: held part: across the fingers, along the pads, height
_ERASER_Z0 = 0.080  #: its centre in link7 at the slide's upper stop (TCP is at 0.09)
_RUBBER_K = 1500.0  #: stiffness of the eraser's rubber sole (N/m)
_ERASER_TRAVEL = 0.015
_WIPE_HALF_STROKE = 0.07  #: ±7 cm along x: one round trip = 28 cm
_PRESS_DEPTH = 0.022  #: how far below the surface the operator aims the TCP (m)


class WipingEnv(TaskEnv):
    """Wiping: press the loosely held eraser onto the fixed surface, grasp it, wipe (J2)."""

    task = "wiping"
    HOLD_GEOM = "eraser"
    HOLD_BODY = "eraser"
    HOLD_SLIDE = "eraser_slide"
    #: the work starts once the held eraser presses the surface with more than 1 N
    WORK_RULE = (WORK_FORCE, 1.0, 0.0)
    #: a round trip counts only while the eraser presses the surface (``WORKING_SHARE_MIN``)
    MOTION_WHILE_WORKING = True
    FRICTIONLESS_GEOMS = ("wipe_surface", "eraser", "eraser_sole")

    def _edit(self, spec: mujoco.MjSpec) -> None:
        top = WIPING_SURFACE_TOP[self.condition]
        surf = spec.worldbody.add_body(name="wipe_surface", pos=world(_SURF_X, 0.0, 0.0))
        surf.add_geom(
            name="wipe_surface",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[0.15, 0.15, top / 2.0],
            pos=[0.0, 0.0, top / 2.0],
            rgba=[0.55, 0.42, 0.3, 1.0],
            friction=[ERASER_FRICTION, 0.005, 0.0001],
        )
        er = self._hang_on_slide(spec, "eraser", _ERASER_Z0, _ERASER_TRAVEL)
        blue = [0.25, 0.45, 0.85, 1.0]
        er.add_geom(
            name="eraser",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=list(_ERASER_HALF),
            mass=0.012,
            rgba=blue,
            friction=[ERASER_FRICTION, 0.005, 0.0001],
            contype=1,
            conaffinity=1,
        )
        # the rubber sole: a stiff spring under the held part, so the press force follows
        # the hand's height smoothly instead of through a rigid stack of contacts
        sole = er.add_body(name="eraser_sole", pos=[0.0, 0.0, _ERASER_HALF[2] + 0.003])
        sole.add_joint(
            name="eraser_rubber",
            type=mujoco.mjtJoint.mjJNT_SLIDE,
            axis=[0.0, 0.0, 1.0],
            range=[-0.012, 0.004],
            stiffness=[_RUBBER_K, 0.0, 0.0],
            damping=[8.0, 0.0, 0.0],
            armature=0.01,
        )
        sole.add_geom(  # a rounded sole along the eraser: box-on-box contacts chatter
            name="eraser_sole",
            type=mujoco.mjtGeom.mjGEOM_CAPSULE,
            size=[0.003, _ERASER_HALF[1] - 0.003, 0.0],
            quat=[math.sqrt(0.5), math.sqrt(0.5), 0.0, 0.0],
            mass=0.008,
            rgba=[0.9, 0.9, 0.92, 1.0],
            friction=[ERASER_FRICTION, 0.005, 0.0001],
            contype=1,
            conaffinity=1,
        )
        # the press: normal force between the eraser (with its sole) and the surface
        contact_sensor(spec, "work", (SUBTREE, "eraser"), (GEOM, "wipe_surface"))

    def _setup(self) -> None:
        m = self.model
        self._surf_body = self._bid("wipe_surface")
        self._surf_pos0 = m.body_pos[self._surf_body].copy()
        j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "eraser_slide")
        self._slide_q = int(m.jnt_qposadr[j])

    def _place(self, rng: np.random.Generator, offset: np.ndarray) -> None:
        noise = np.array([*jitter(rng, 0.003, 2), 0.0])
        self.model.body_pos[self._surf_body] = self._surf_pos0 + noise + offset
        self.data.qpos[self._slide_q] = _ERASER_TRAVEL

    def _engage(self) -> None:
        self._engage_slide()

    def camera(self) -> mujoco.MjvCamera:
        cam = super().camera()
        cam.lookat[:] = world(_SURF_X - 0.03, 0.0, WIPING_SURFACE_TOP[self.condition] + 0.06)
        cam.distance = 0.7
        return cam

    def metrics(self) -> dict[str, float]:
        """``contact_force_n``: the eraser's normal force on the surface in the last period."""
        return {"contact_force_n": float(self._ts[TS_WORK_VALUE]), "grasped": float(self.grasped)}

    def operator_trajectory(
        self, frequency: float, seed: int = 0, *, amplitude: float = 1.0
    ) -> TaskTrajectory:
        """Approach, press (eraser pushed up into the hand), grasp, then wipe along x; above
        the lower surface the press goes on down to it (``lower``).

        Person-to-person variability from ``seed``: phase durations (±10 %), stroke (±10 %),
        stroke centre (±5 mm), press depth (±2 mm), a slow wander of the metronome phase.
        ``amplitude`` scales the stroke (0: the operator freezes after grasping).
        """
        f = check_frequency(frequency)
        rng = np.random.default_rng([check_seed(seed), 1])
        dur = 1.0 + jitter(rng, 0.1, 3)
        top = WIPING_SURFACE_TOP[self.condition]
        xc = _SURF_X + float(jitter(rng, 0.005))
        depth = _PRESS_DEPTH + float(jitter(rng, 0.002))
        stroke = _WIPE_HALF_STROKE * (1.0 + float(jitter(rng, 0.1)))
        # Up to where the highest surface would stop the eraser the operator moves the same in
        # every condition: the follower's proprioception cannot tell the surfaces apart before
        # contact, so demonstrations that differed there would teach the model the mean of the
        # two approaches.  Above a lower surface the hand then goes on down to it.
        highest = max(WIPING_SURFACE_TOP.values())
        above: Pose = (xc, 0.0, highest + 0.035, math.pi, 0.0, _GRIP_OPEN)
        first: Pose = (xc, 0.0, highest - depth, math.pi, 0.0, _GRIP_OPEN)
        down: Pose = (xc, 0.0, top - depth, math.pi, 0.0, _GRIP_OPEN)
        held: Pose = (xc, 0.0, top - depth, math.pi, 0.0, _GRIP_SQUEEZE)
        keys = [("approach", 1.6 * dur[0], above), ("press", 1.2 * dur[1], first)]
        if top < highest:
            keys.append(("lower", 1.2 * dur[1] * (highest - top) / (0.035 + depth), down))
        keys.append(("grasp", 1.2 * dur[2], held))
        wander = wobble(rng)
        return TaskTrajectory(
            f,
            _HOME_POSE,
            keys,
            "wipe",
            lambda phi: (stroke * np.sin(phi), 0.0, 0.0, 0.0, 0.0, 0.0),
            amplitude=amplitude,
            wobble=wander,
        )
