"""The wiping, mixing and shaking tasks of *Setup of the Wiping/Mixing/Shaking Task*.

Each task is a scene built on the CRANE-X7 model (:mod:`vfilc.sim.robot`): the task objects are
added to the follower's workspace with MjSpec.  In ``demo`` mode the scene holds leader and
follower (the leader in free space, moved by the simulated operator); in ``autonomous`` mode
the follower alone, at the same place, for the runs of the learned model.

- **Wiping**: a fixed surface whose top is at 10 cm (``h10cm``) or 15 cm (``h15cm``); an
  eraser loosely held under the open gripper (a spring-loaded slide along the hand axis).
  The robot presses the eraser onto the surface, which pushes it up between the fingers,
  grasps it and wipes back and forth; eraser–surface friction resists each stroke.
- **Mixing**: a shallow porcelain mortar standing free on the table (a free body on its
  foot, with the foot's friction), holding 30 g of salt as 48 spheres (``salt``) or salt
  plus 50 g of sugar as 32 larger, stickier spheres (``salt_sugar``); a pestle loosely held
  in the open gripper.  The robot grasps the pestle, places it in the mortar and mixes in
  circles against the sides.  Grain mass outside the mortar (in its current frame) is the
  spillage; a mortar tipped past its tipping angle ends the attempt as
  ``mortar_knocked_over``.
- **Shaking**: a plugged test tube standing in a rack.  The robot grasps it, pulls it out and
  shakes it by rolling the wrist (J7).  The water (10 or 25 mL) is a lumped mass on a damped
  slide along the tube's axis; it loads the wrist.

:func:`make_task` returns a :class:`TaskEnv`: the scene, the seeded initial state, the
operator's task-phase trajectory for a metronome frequency, the task metrics and the paper's
failure criteria, with the frequency measured on the task's joint (wiping J2, mixing J4,
shaking J7) by :func:`vfilc.ilc.frequency.measure_frequency`.

The per-tick loop (:mod:`vfilc.sim.loop`) calls the controller, the servos, ``mujoco.mj_step``
and then :meth:`TaskEnv.tick` / :meth:`TaskEnv.check_failure`: the task's bookkeeping (grasp
lock, start of the work) from the scene's sensors, in a compiled kernel.
"""

from __future__ import annotations

from vfilc.core.config import check_plant, check_seed, check_task
from vfilc.sim.tasks.base import METRICS, MODES, SPACING, TaskEnv, check_condition, check_mode
from vfilc.sim.tasks.mixing import MixingEnv
from vfilc.sim.tasks.shaking import ShakingEnv
from vfilc.sim.tasks.trajectory import Phase, Pose, TaskTrajectory, planar_fk, planar_ik
from vfilc.sim.tasks.wiping import WipingEnv

__all__ = [
    "MODES",
    "SPACING",
    "METRICS",
    "Pose",
    "Phase",
    "TaskTrajectory",
    "TaskEnv",
    "WipingEnv",
    "MixingEnv",
    "ShakingEnv",
    "check_mode",
    "check_condition",
    "make_task",
    "planar_ik",
    "planar_fk",
]

_ENVS: dict[str, type[TaskEnv]] = {"wiping": WipingEnv, "mixing": MixingEnv, "shaking": ShakingEnv}


def make_task(
    task: str, condition: str, *, mode: str = "demo", seed: int = 0, plant: str = "full"
) -> TaskEnv:
    """The scene of ``task`` under ``condition`` (``TASKS[task].conditions``).

    ``mode="demo"``: leader and follower (bilateral demonstrations); ``"autonomous"``: the
    follower alone.  ``seed`` draws the initial-state noise; ``plant`` which of the plant's
    speed-resisting effects are simulated (``config.PLANTS``).  Every argument is checked
    before anything is built.
    """
    check_task(task)
    check_condition(task, condition)
    check_mode(mode)
    seed = check_seed(seed)
    plant_spec = check_plant(plant)
    return _ENVS[task](condition, mode, seed, plant_spec)
