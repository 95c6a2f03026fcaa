"""The simulated CRANE-X7 pair under four-channel bilateral control (issue 3).

Tolerances (all with ``SIM_PARAMS``, the default operator of seed 1 unless stated):

free motion, 0.6 Hz sinusoid, t in [2, 5] s
  RMS |θ_f − θ_l| <= 0.05 rad on every joint, <= 0.015 rad on J2 and J4;
  RMS |τ_f + τ_l − τ_virtual| <= 0.2 N·m, where τ_virtual = −(J/Kf)(ω̇_l + ω̇_f) is the
  nominal inertia the operator is meant to feel (the four-channel law makes
  J(θ̈_l + θ̈_f) = −Kf(τ_l + τ_f)); no speed-limit event, no saturation.
static press on a box, mean over t in [3, 4] s
  |θ_f − θ_l| <= 0.01 rad; |τ_f + τ_l| <= 0.05 N·m;
  RFOB vs true external torque (−generalized contact force): error <= 0.05 N·m + 3 % once
  the joint's Coulomb friction (MuJoCo frictionloss force, true, also a load the RFOB
  cannot tell from contact) is included, <= 0.25 N·m on contact alone.
limits
  2.0 Hz sweeps raise a ``speed_limit`` event (estimated |ω| > 4.8171 rad/s); a hard press
  saturates J4 and every command stays within the stall torque; J3 stays within 1e-3 rad.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from vfilc.core.config import LEARNED_JOINTS, TORQUE_LIMIT, VELOCITY_LIMIT, ConfigError
from vfilc.sim import control, loop, operator, robot

PRESS_BOX = robot.ContactBox(center=(0.35, 0.0, 0.06), half_size=(0.1, 0.1, 0.06))
GENTLE_PRESS = (0.0, -0.12, -0.12, 0.0, 0.0, 0.0, 0.0)
HARD_PRESS = (0.0, -0.25, -0.4, 0.0, 0.0, 0.0, 0.0)


def _rms(x: np.ndarray) -> np.ndarray:
    return np.sqrt(np.mean(x**2, axis=0))


def _lowpass(x: np.ndarray, g: np.ndarray, dt: float) -> np.ndarray:
    a = 1.0 / (1.0 + g * dt)
    y = np.zeros_like(x)
    for k in range(1, len(x)):
        y[k] = a * y[k - 1] + (1.0 - a) * x[k]
    return y


@pytest.fixture(scope="module")
def free_run() -> tuple[loop.BilateralLog, control.BilateralController]:
    scene = robot.load_bilateral_scene()
    return loop.run_bilateral(scene, operator.make_operator(0.6, seed=1), 5.0)


@pytest.fixture(scope="module")
def press_run() -> tuple[robot.BilateralScene, loop.BilateralLog, control.BilateralController]:
    scene = robot.load_bilateral_scene(contact_box=PRESS_BOX)
    op = operator.make_operator(
        0.6, seed=1, trajectory=operator.press(GENTLE_PRESS, ramp_s=1.5, start_s=0.5)
    )
    log, ctrl = loop.run_bilateral(scene, op, 4.0)
    return scene, log, ctrl


# --- model -----------------------------------------------------------------


def test_arm_model_follows_reference() -> None:
    sc = robot.load_arm_scene()
    m = sc.model
    assert sc.arm.joint_names == LEARNED_JOINTS
    assert sc.arm.torque_limit == TORQUE_LIMIT
    assert m.opt.timestep == pytest.approx(0.002)
    total = sum(m.body_mass)
    # base 0.388 + links 1.4 + fingers 0.0297 (reference masses)
    assert total == pytest.approx(
        0.388 + 0.253 + 0.136 + 0.321 + 0.222 + 0.207 + 0.14 + 0.121 + 0.0297
    )
    j2 = m.joint("j2")
    assert np.allclose(j2.axis, [0, -1, 0]) and np.allclose(j2.range, [-math.pi / 2, math.pi / 2])
    assert m.joint("j4").range[1] == 0.0
    assert m.joint("grip").frictionloss[0] == pytest.approx(0.8)
    assert m.joint("j1").frictionloss[0] == pytest.approx(0.2)


def test_gravity_model_equals_mj_rne_of_the_nominal_arm() -> None:
    """The compiled gravity kernel is the static torque ``mj_rne`` computes for the bare arm
    at the same angles (J3 at 0, finger B mirroring the gripper, its share on the gripper)."""
    g = control.GravityModel()
    m = robot.load_arm_model()
    d = mujoco.MjData(m)
    rng = np.random.default_rng(3)
    names = ("j1", "j2", "j4", "j5", "j6", "j7", "grip")
    for _ in range(20):
        theta = rng.uniform(-1.2, 1.2, 7)
        theta[6] = rng.uniform(0.0, 1.0)
        d.qpos[:] = 0.0
        for n, a in zip(names, theta, strict=True):
            d.qpos[m.joint(n).qposadr[0]] = a
        d.qpos[m.joint("grip_mimic").qposadr[0]] = theta[6]
        d.qvel[:] = 0.0
        d.qacc[:] = 0.0
        mujoco.mj_forward(m, d)
        out = np.zeros(m.nv)
        mujoco.mj_rne(m, d, 0, out)
        dof = [m.joint(n).dofadr[0] for n in names]
        want = out[dof].copy()
        want[6] += out[m.joint("grip_mimic").dofadr[0]]
        np.testing.assert_allclose(g(theta), want, atol=1e-10)


def test_bilateral_scene_prefixes_and_box() -> None:
    sc = robot.load_bilateral_scene(contact_box=PRESS_BOX)
    names = [sc.model.actuator(i).name for i in range(sc.model.nu)]
    assert names == [f"leader_{n}" for n in LEARNED_JOINTS] + [
        f"follower_{n}" for n in LEARNED_JOINTS
    ]
    assert sc.contact_geom is not None
    assert set(sc.leader.qpos).isdisjoint(sc.follower.qpos)
    with pytest.raises(ConfigError):
        robot.load_bilateral_scene(spacing=0.1)


def test_encoder_quantization() -> None:
    res = 2 * math.pi / 4096
    for x in (0.0, 0.1234, -1.5, 2.9):
        q = robot.quantize(x)
        assert abs(q - x) <= res / 2 + 1e-15
        assert abs(q / res - round(q / res)) < 1e-9


# --- free motion -----------------------------------------------------------


def test_free_motion_position_objective(free_run) -> None:
    log, _ = free_run
    s = log.t > 2.0
    err = _rms((log.theta_f - log.theta_l)[s])
    assert np.all(err <= 0.05), dict(zip(LEARNED_JOINTS, err, strict=True))
    assert err[1] <= 0.015 and err[2] <= 0.015


def test_free_motion_force_objective(free_run) -> None:
    log, ctrl = free_run
    p = ctrl.params
    acc = np.gradient(log.true_omega_l + log.true_omega_f, p.dt, axis=0)
    virtual = -(np.array(p.inertia) / np.array(p.kf)) * _lowpass(acc, np.array(p.g), p.dt)
    s = log.t > 2.0
    resid = _rms((log.tau_f + log.tau_l - virtual)[s])
    assert np.all(resid <= 0.2), dict(zip(LEARNED_JOINTS, resid, strict=True))
    assert not log.limits["speed_limit"] and not log.limits["torque_saturation"]


def test_j3_stays_locked(free_run, press_run) -> None:
    for log in (free_run[0], press_run[1]):
        assert np.max(np.abs(log.j3_l)) < 1e-3 and np.max(np.abs(log.j3_f)) < 1e-3


# --- contact ---------------------------------------------------------------


def test_contact_bilateral_objectives(press_run) -> None:
    scene, log, _ = press_run
    assert scene.data.ncon > 0
    s = (log.t >= 3.0) & (log.t <= 4.0)
    assert abs(log.ext_f[s, 1].mean()) > 0.5  # the follower really presses
    assert np.all(np.abs((log.theta_f - log.theta_l)[s].mean(0)) <= 0.01)
    assert np.all(np.abs((log.tau_f + log.tau_l)[s].mean(0)) <= 0.05)
    # the operator feels the contact: its torque balances the true contact torque
    assert np.all(np.abs((log.ext_l + log.ext_f)[s].mean(0)) <= 0.5)


def test_rfob_matches_true_external_torque(press_run) -> None:
    scene, log, _ = press_run
    m, d = scene.model, scene.data
    s = log.t >= 3.5
    est = log.tau_f[s].mean(0)
    contact = -robot.contact_torque(m, d, scene.follower)
    fric = -robot.constraint_rows_torque(
        m, d, scene.follower, (int(mujoco.mjtConstraint.mjCNSTR_FRICTION_DOF),)
    )
    total = contact + fric
    assert np.all(np.abs(est - total) <= 0.05 + 0.03 * np.abs(total)), (est, total)
    assert np.all(np.abs(est - contact) <= 0.25), (est, contact)


# --- limits ----------------------------------------------------------------


def test_speed_limit_reported() -> None:
    scene = robot.load_bilateral_scene()
    log, ctrl = loop.run_bilateral(
        scene, operator.make_operator(2.0, seed=1), 3.0, true_contact=False, log_every=10
    )
    assert ctrl.monitor.speed_limit and log.limits["speed_limit"]
    ev = ctrl.monitor.first("speed_limit")
    assert ev is not None and abs(ev.value) > VELOCITY_LIMIT and ev.joint in LEARNED_JOINTS


def test_torque_saturation_reported_and_enforced() -> None:
    scene = robot.load_bilateral_scene(contact_box=PRESS_BOX)
    op = operator.make_operator(
        0.6, seed=1, trajectory=operator.press(HARD_PRESS, ramp_s=1.0, start_s=0.2)
    )
    log, ctrl = loop.run_bilateral(scene, op, 2.5)
    assert ctrl.monitor.saturated
    assert any(k.endswith("_j4") for k in ctrl.monitor.saturation_steps)
    lim = np.array(TORQUE_LIMIT)
    assert np.all(np.abs(log.cmd_f) <= lim + 1e-12) and np.all(np.abs(log.cmd_l) <= lim + 1e-12)
    assert np.max(np.abs(log.j3_f)) < 1e-3


# --- reproducibility and autonomous mode -----------------------------------


def test_same_seed_same_trajectory() -> None:
    runs = []
    for seed in (3, 3, 4):
        scene = robot.load_bilateral_scene()
        log, _ = loop.run_bilateral(
            scene, operator.make_operator(0.8, seed=seed), 1.0, true_contact=False
        )
        runs.append(log)
    assert np.array_equal(runs[0].true_theta_f, runs[1].true_theta_f)
    assert np.array_equal(runs[0].tau_l, runs[1].tau_l)
    assert not np.array_equal(runs[0].true_theta_f, runs[2].true_theta_f)


def test_autonomous_mode_replays_the_leader(free_run) -> None:
    log, ctrl = free_run
    dt = ctrl.params.dt

    def source(t: float):
        k = min(int(round(t / dt)), len(log.t) - 1)
        return log.theta_l[k], log.omega_l[k], log.tau_l[k]

    scene = robot.load_bilateral_scene()
    t, theta_f, auto = loop.run_autonomous(scene, source, 2.0)
    n = len(t)
    assert np.sqrt(np.mean((theta_f - log.theta_f[:n]) ** 2)) < 1e-3
    assert not auto.monitor.speed_limit


def test_params_are_validated() -> None:
    with pytest.raises(ConfigError):
        control.ControlParams(inertia=(0.0,) * 7)
    with pytest.raises(ConfigError):
        control.ControlParams(kp=(1.0,) * 6)
    with pytest.raises(ConfigError):
        operator.make_operator(-1.0)
    with pytest.raises(ConfigError):
        operator.make_operator(0.6, seed=-2)
