"""The plant between the controller and the joints (issue 11): servos and the servo bus.

servos (ROBOTIS e-manual at 12 V: XM430-W350 4.1 N·m stall, 46 rev/min no load; XM540-W270
10.6 N·m, 30 rev/min)
  a joint driven open loop at full command saturates at its no-load speed (friction, damping,
  gravity, contacts and the joint limit switched off in the test model so nothing else slows
  it);
  at rest a command above stall delivers exactly the stall torque; the envelope is the
  torque-speed line in the driving quadrant and the current limit when braking.
servo bus
  the controller's angle at tick k is the true angle of tick k-1 (one control period old),
  on both arms; without the bus delay (the ideal plant) it is the angle of tick k.
controller
  never reads the true state: overwriting MuJoCo's qpos and qvel before every controller step
  (and restoring them for the physics) leaves every command unchanged.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from vfilc.core.config import HOME_POSTURE, LEARNED_JOINTS, SERVO_NO_LOAD_SPEED, TORQUE_LIMIT
from vfilc.sim import robot
from vfilc.sim.control import AutonomousController, BilateralController

XM430_NO_LOAD = 46 * 2 * math.pi / 60
XM540_NO_LOAD = 30 * 2 * math.pi / 60


def test_servo_numbers_are_the_e_manuals() -> None:
    assert TORQUE_LIMIT[1] == 10.6 and all(t == 4.1 for i, t in enumerate(TORQUE_LIMIT) if i != 1)
    assert SERVO_NO_LOAD_SPEED[1] == pytest.approx(XM540_NO_LOAD)
    assert all(
        w == pytest.approx(XM430_NO_LOAD) for i, w in enumerate(SERVO_NO_LOAD_SPEED) if i != 1
    )


def test_envelope_is_the_torque_speed_line_and_the_current_limit() -> None:
    lo, hi = robot.servo_envelope(np.array([0.0, XM430_NO_LOAD / 2, XM430_NO_LOAD, -1.0]), 4.1,
                                  XM430_NO_LOAD)  # fmt: skip
    # driving forward: 4.1 at rest, half at half speed, nothing at no-load speed
    assert hi == pytest.approx([4.1, 2.05, 0.0, 4.1])
    # braking (torque against the motion) is bounded by the current limit only
    assert lo == pytest.approx([-4.1, -4.1, -4.1, -4.1 + 4.1 / XM430_NO_LOAD])


def _free_spinning_scene(joint: str) -> robot.FollowerScene:
    """The follower with every other joint locked where it stands, and nothing but the servo
    acting on ``joint``: no gravity, contacts, friction, damping or joint limit."""

    def lock_others(spec: mujoco.MjSpec) -> None:
        for name, q in zip(LEARNED_JOINTS, HOME_POSTURE, strict=True):
            if name != joint:
                spec.add_equality(
                    type=mujoco.mjtEq.mjEQ_JOINT,
                    objtype=mujoco.mjtObj.mjOBJ_JOINT,
                    name1=f"follower_{name}",
                    data=[q, 0, 0, 0, 0] + [0.0] * 7,
                )

    scene = robot.load_follower_scene(edit=lock_others)
    m = scene.model
    j = m.joint(f"follower_{joint}").id
    m.opt.gravity[:] = 0.0
    m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT  # it may spin through the floor
    m.dof_frictionloss[:] = 0.0
    m.dof_damping[:] = 0.0
    m.jnt_limited[j] = 0
    return scene


@pytest.mark.parametrize(("joint", "no_load"), [("j1", XM430_NO_LOAD), ("j2", XM540_NO_LOAD)])
def test_joint_driven_open_loop_saturates_at_its_no_load_speed(joint, no_load) -> None:
    scene = _free_spinning_scene(joint)
    m, d = scene.model, scene.data
    i = ("j1", "j2").index(joint)
    cmd = np.zeros(7)
    cmd[i] = 50.0  # far past stall: the envelope decides
    for _ in range(1500):  # 3 s
        scene.servos.apply(cmd)
        mujoco.mj_step(m, d)
    w = d.qvel[scene.follower.dof[i]]
    assert w == pytest.approx(no_load, abs=1e-3)
    assert d.actuator_force[scene.follower.actuator[i]] == pytest.approx(0.0, abs=1e-3)
    # and the other way round
    for _ in range(3000):
        scene.servos.apply(-cmd)
        mujoco.mj_step(m, d)
    assert d.qvel[scene.follower.dof[i]] == pytest.approx(-no_load, abs=1e-3)


@pytest.mark.parametrize(("i", "stall"), [(0, 4.1), (1, 10.6), (2, 4.1), (6, 4.1)])
def test_torque_at_stall_is_the_stall_torque(i, stall) -> None:
    scene = robot.load_follower_scene()
    d = scene.data
    d.qvel[:] = 0.0
    for sign in (1.0, -1.0):
        cmd = np.zeros(7)
        cmd[i] = sign * 3 * stall
        scene.servos.apply(cmd)
        assert d.ctrl[scene.follower.actuator[i]] == sign * stall
        cmd[i] = sign * 0.5 * stall  # within the envelope: passed through
        scene.servos.apply(cmd)
        assert d.ctrl[scene.follower.actuator[i]] == sign * 0.5 * stall
    assert scene.servos.hits[-1, i] == 2


def test_ideal_plant_passes_commands_through() -> None:
    scene = robot.load_follower_scene(plant="ideal")
    scene.data.qvel[scene.follower.dof[0]] = 4.0
    scene.servos.apply(np.full(7, 3.0))
    assert np.all(scene.data.ctrl[list(scene.follower.actuator)] == 3.0)


def _run_with_truth(scene, ctrl, ticks: int, overwrite=False, seed=0):
    """Step the follower on a swinging reference; returns (the controller's angles per tick,
    the true angles before each tick, the commands)."""
    m, d = scene.model, scene.data
    rng = np.random.default_rng(seed)
    seen, true, cmds = [], [], []
    for _ in range(ticks):
        t = d.time
        if isinstance(ctrl, AutonomousController):
            ctrl.reference[0] = ctrl.reference[0] * 0 + np.asarray(HOME_POSTURE)
            ctrl.reference[0][1] += 0.3 * math.sin(2 * math.pi * 1.5 * t)
        true.append(d.qpos.copy())
        if overwrite:  # what the controller must not look at
            keep = d.qpos.copy(), d.qvel.copy()
            d.qpos[:] = rng.normal(size=m.nq)
            d.qvel[:] = rng.normal(size=m.nv)
        cmd = ctrl.step(t).copy()
        if overwrite:
            d.qpos[:], d.qvel[:] = keep
        scene.servos.apply(cmd)
        cmds.append(cmd)
        if isinstance(ctrl, AutonomousController):
            seen.append(ctrl.follower.theta.copy())
        else:
            seen.append(np.concatenate([ctrl.leader.theta, ctrl.follower.theta]))
        mujoco.mj_step(m, d)
    return np.array(seen), np.array(true), np.array(cmds)


@pytest.mark.parametrize(("plant", "lag"), [("full", 1), ("ideal", 0)])
def test_controller_acts_on_angles_one_period_old(plant, lag) -> None:
    scene = robot.load_follower_scene(plant=plant)
    ctrl = AutonomousController(scene)
    seen, true, _ = _run_with_truth(scene, ctrl, 400)
    q = true[:, list(scene.follower.qpos)]
    assert np.ptp(q[:, 1]) > 0.05  # the joint really moves
    expect = np.round(q / robot.ENCODER_RESOLUTION) * robot.ENCODER_RESOLUTION
    if lag:
        np.testing.assert_array_equal(seen[1:], expect[:-1])
        assert not np.array_equal(seen[1:], expect[1:])
    else:
        np.testing.assert_array_equal(seen, expect)


def test_both_arms_read_over_the_bus() -> None:
    scene = robot.load_bilateral_scene()
    ctrl = BilateralController(scene)
    d = scene.data
    d.qfrc_applied[list(scene.leader.dof)] = 0.5  # push the leader so that both arms move
    seen, true, _ = _run_with_truth(scene, ctrl, 200)
    q = true[:, list(scene.leader.qpos) + list(scene.follower.qpos)]
    assert np.ptp(q[:, 0]) > 0.01 and np.ptp(q[:, 7]) > 0.01
    expect = np.round(q / robot.ENCODER_RESOLUTION) * robot.ENCODER_RESOLUTION
    np.testing.assert_array_equal(seen[1:], expect[:-1])


@pytest.mark.parametrize("bilateral", [False, True])
def test_controller_never_reads_the_true_state(bilateral) -> None:
    runs = []
    for overwrite in (False, True):
        if bilateral:
            scene = robot.load_bilateral_scene()
            ctrl = BilateralController(scene)
            scene.data.qfrc_applied[list(scene.leader.dof)] = 0.3
        else:
            scene = robot.load_follower_scene()
            ctrl = AutonomousController(scene)
        runs.append(_run_with_truth(scene, ctrl, 300, overwrite=overwrite))
    np.testing.assert_array_equal(runs[0][2], runs[1][2])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])
