"""What the task scenes share when they build and place their objects: where the follower
stands, MuJoCo sensors between objects, the object kinds those sensors name, and the seeded
noise of an initial state or an operator's motion (:mod:`vfilc.sim.tasks.base` and each task).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

__all__ = [
    "SPACING",
    "BASE_Y",
    "world",
    "jitter",
    "wobble",
    "contact_sensor",
    "frame_sensor",
    "GEOM",
    "BODY",
    "XBODY",
    "SUBTREE",
    "SITE",
]

#: Distance between the two bases (m); the follower stands at y = +SPACING/2.
SPACING: float = 0.6


#: y of the follower's base in the world (m)
BASE_Y = SPACING / 2.0


def jitter(rng: np.random.Generator, scale: float, n: int | None = None) -> np.ndarray:
    """Seeded noise of size ``scale``: standard normal draws clipped at 2.5 sigma."""
    return scale * np.clip(rng.standard_normal(n), -2.5, 2.5)


def wobble(rng: np.random.Generator) -> list[tuple[float, float, float]]:
    """A person's slow wander about the metronome: two phase sinusoids (rad, Hz, phase)."""
    return [
        (0.05, 0.11, float(rng.uniform(0, 2 * math.pi))),
        (0.04, 0.07, float(rng.uniform(0, 2 * math.pi))),
    ]


def world(x: float, y: float, z: float) -> list[float]:
    """Follower base frame -> world."""
    return [x, y + BASE_Y, z]


def contact_sensor(spec: mujoco.MjSpec, name: str, obj: tuple, ref: tuple | None) -> None:
    """A MuJoCo contact sensor: number of contacts and their net force (world frame), between
    ``obj`` and ``ref`` (None: anything)."""
    extra = {} if ref is None else {"reftype": ref[0], "refname": ref[1]}
    spec.add_sensor(
        name=name,
        type=mujoco.mjtSensor.mjSENS_CONTACT,
        objtype=obj[0],
        objname=obj[1],
        intprm=[3, 3, 1],  # data = found | force, reduce = netforce
        **extra,
    )


def frame_sensor(spec: mujoco.MjSpec, name: str, obj: tuple, ref: tuple) -> None:
    """Position of ``obj`` in the frame of ``ref`` (framepos)."""
    spec.add_sensor(
        name=name,
        type=mujoco.mjtSensor.mjSENS_FRAMEPOS,
        objtype=obj[0],
        objname=obj[1],
        reftype=ref[0],
        refname=ref[1],
    )


# Object kinds of the sensors: a geom, a body's inertial frame (its centre of mass), a body's
# own frame, a body's subtree (contact sensors), a site.
GEOM = mujoco.mjtObj.mjOBJ_GEOM


BODY = mujoco.mjtObj.mjOBJ_BODY


XBODY = mujoco.mjtObj.mjOBJ_XBODY


SUBTREE = mujoco.mjtObj.mjOBJ_XBODY


SITE = mujoco.mjtObj.mjOBJ_SITE
