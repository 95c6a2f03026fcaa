"""The wiping, mixing and shaking scenes, their operator and failure criteria (issue 4).

Tolerances and what is asserted:

kinematics
  :func:`planar_ik` followed by MuJoCo's forward kinematics puts the TCP within 1 mm and the
  hand axis within 1e-6 of the asked pose.
demonstrations (one seeded demonstration per condition × metronome frequency of the
protocol, long enough for three peaks after the amplitude ramp)
  f_res of the measuring joint (J2 wiping, J4 mixing, J7 shaking; ``measure_frequency``)
  over the periodic phase within ``DEMO_FREQ_RTOL`` = 5 % of the command; no failure; no
  speed-limit event.
  Wiping: the mean eraser-surface normal force of the wipe phase lies in
  ``PRESS_FORCE_BAND_N`` = [2, 15] N at both heights, and the eraser is held throughout it.
  Shaking: the tube is held (``grasped`` = 1) at every tick of the shake phase and is out of
  the rack (lifted more than the rack's 4 cm).
  Mixing: spilled + remaining equals the initial 30 g at every tick, exactly (``==``), and
  less than 1 g is spilled.
failure criteria
  operator frozen after the grasp (amplitude 0): wiping ``no_round_trip_15s``, mixing
  ``no_mixing_15s``, shaking ``no_shaking_15s``; wiping at 2.0 Hz: ``speed_limit`` (from the
  controller's ``LimitMonitor``); the tube moved 5 cm from where the operator grasps:
  ``grasp_failure`` per tick and at the end; non-finite angles: ``unstable``; fingers
  closed on the pestle engage the lock in the full, servo and ideal plants.
the free-standing mortar (full and ideal plant)
  a push of half the foot's friction limit moves it less than 0.5 mm in 0.5 s, one of 1.5
  times the limit slides it 4-12 cm in 0.3 s (8.8 cm sliding freely); tilted 0.03 rad
  short of ``atan(foot radius / centre-of-mass height)`` it stands, 0.03 rad past it the
  attempt fails as ``mortar_knocked_over`` per tick and at the end, and a 1 N·m torque ends
  an autonomous episode so; spillage is counted in the mortar's frame (a slid and tipped
  mortar keeps its grains, hand-counted grains outside); at 1.0 Hz with sugar grains leave
  the mortar, and only over the rim (slow).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from vfilc.core import config
from vfilc.core.config import (
    DEMO_FREQ_RTOL,
    EPISODE_S,
    HOME_POSTURE,
    LEARNED_JOINTS,
    PRESS_FORCE_BAND_N,
    TASKS,
    ConfigError,
)
from vfilc.runs import demos
from vfilc.sim import robot, tasks
from vfilc.sim.control import AutonomousController, LimitMonitor

SETTINGS = [
    (task, cond, f)
    for task, spec in TASKS.items()
    for cond in spec.demo_conditions
    for f in spec.demo_freqs
]


def _duration(f: float) -> float:
    """Prelude (< 6 s), 1 s ramp, then three peaks' worth of periods."""
    return 6.0 + 1.0 + 3.2 / f


@pytest.fixture(scope="module")
def setting_runs() -> dict[tuple[str, str, float], demos.DemoRun]:
    out = {}
    for k, (task, cond, f) in enumerate(SETTINGS):
        out[(task, cond, f)] = demos.run_demo(task, cond, f, seed=k % 3, duration_s=_duration(f))
    return out


# --- construction and validation ------------------------------------------------------------


def test_bad_arguments_are_refused_naming_the_parameter() -> None:
    with pytest.raises(ConfigError, match="task.*cooking"):
        tasks.make_task("cooking", "h10cm")
    with pytest.raises(ConfigError, match="condition.*h20cm.*h10cm"):
        tasks.make_task("wiping", "h20cm")
    with pytest.raises(ConfigError, match="condition.*water10ml"):
        tasks.make_task("mixing", "water10ml")  # a condition of another task
    with pytest.raises(ConfigError, match="mode.*teleop.*demo"):
        tasks.make_task("wiping", "h10cm", mode="teleop")
    with pytest.raises(ConfigError, match="seed"):
        tasks.make_task("wiping", "h10cm", seed=-1)
    env = tasks.make_task("shaking", "water10ml", mode="autonomous")
    with pytest.raises(ConfigError, match="frequency"):
        env.operator_trajectory(0.0)
    with pytest.raises(ConfigError, match="amplitude"):
        env.operator_trajectory(1.0, amplitude=-1.0)


@pytest.mark.parametrize("task", sorted(TASKS))
def test_every_condition_builds_in_both_modes(task: str) -> None:
    for cond in TASKS[task].conditions:
        demo = tasks.make_task(task, cond, mode="demo")
        auto = tasks.make_task(task, cond, mode="autonomous")
        assert demo.scene.leader is not None and auto.scene.leader is None
        assert demo.task == task and demo.condition == cond and demo.spec is TASKS[task]
        # the follower starts at home (a few counts off in an autonomous run) and the
        # objects stand at the same place in both modes
        home = np.asarray(HOME_POSTURE)
        assert np.allclose(robot.true_angles(demo.data, demo.scene.follower), home, atol=1e-12)
        assert np.allclose(robot.true_angles(auto.data, auto.scene.follower), home, atol=0.02)
        names = [
            mujoco.mj_id2name(auto.model, mujoco.mjtObj.mjOBJ_BODY, b)
            for b in range(1, auto.model.nbody)
        ]
        names = [n for n in names if not n.startswith("follower")]
        assert names  # the task's objects
        hung = {"eraser", "eraser_sole", "pestle"}  # hang from the hand: they share its offset
        for name in names:
            a = auto.data.xpos[auto.model.body(name).id]
            d = demo.data.xpos[demo.model.body(name).id]
            assert np.allclose(a, d, atol=3e-3 if name in hung else 1e-12), name
        assert set(demo.metrics()) == set(tasks.METRICS[task])


def test_reset_draws_seeded_initial_state_noise() -> None:
    env = tasks.make_task("mixing", "salt", mode="autonomous", seed=3)
    a = env.data.qpos.copy()
    env.reset(3)
    assert np.array_equal(env.data.qpos, a)
    env.reset(4)
    assert not np.allclose(env.data.qpos, a)


def test_autonomous_runs_start_a_few_counts_off_home_and_demos_at_home() -> None:
    from vfilc.core.config import HOME_POSTURE, START_JITTER_RAD

    def start(env) -> np.ndarray:
        arm = env.scene.follower
        return np.array([env.data.qpos[a] for a in arm.qpos])

    auto = tasks.make_task("wiping", "h10cm", mode="autonomous", seed=0)
    starts = []
    for seed in range(6):
        auto.reset(seed)
        starts.append(start(auto))
    off = np.array(starts) - np.asarray(HOME_POSTURE)
    assert np.all(np.abs(off) <= 2.5 * START_JITTER_RAD + 1e-12)
    assert np.all(off[:, -1] == 0.0)  # the gripper always starts open
    assert np.abs(off[:, :-1]).max() > 0.2 * START_JITTER_RAD  # and the arm really varies
    auto.reset(2)
    np.testing.assert_array_equal(start(auto), starts[2])  # seeded
    demo = tasks.make_task("wiping", "h10cm", mode="demo", seed=4)
    np.testing.assert_array_equal(start(demo), np.asarray(HOME_POSTURE))


def test_planar_ik_matches_mujoco_kinematics() -> None:
    sc = robot.load_follower_scene(spacing=tasks.SPACING)
    hand = sc.model.body("follower_link7").id
    for pose in [
        (0.36, 0.0, 0.09, math.pi, 0.0, 0.3),
        (0.40, 0.0, 0.125, math.pi / 2, math.pi / 2, 0.1),
        (0.33, 0.03, 0.11, math.pi, 0.4, 0.2),
    ]:
        q = tasks.planar_ik(pose)
        robot.set_posture(sc.model, sc.data, sc.follower, q)
        tcp = robot.tcp_position(sc.data, sc.follower) - [0.0, tasks.SPACING / 2, 0.0]
        assert np.allclose(tcp, pose[:3], atol=1e-3)
        axis = sc.data.xmat[hand].reshape(3, 3)[:, 2]
        j1 = math.atan2(pose[1], pose[0])
        want = [
            math.sin(pose[3]) * math.cos(j1),
            math.sin(pose[3]) * math.sin(j1),
            math.cos(pose[3]),
        ]
        assert np.allclose(axis, want, atol=1e-6)
        assert np.allclose(tasks.planar_fk(q), pose, atol=1e-9)
    with pytest.raises(ConfigError, match="reach"):
        tasks.planar_ik((1.5, 0.0, 0.1, math.pi, 0.0, 0.3))


def test_trajectory_starts_at_home_and_is_timed_by_the_metronome() -> None:
    env = tasks.make_task("wiping", "h10cm", mode="autonomous")
    traj = env.operator_trajectory(0.6, seed=2)
    q0, w0 = traj(0.0)
    assert np.allclose(q0, HOME_POSTURE, atol=1e-9) and np.allclose(w0, 0.0, atol=1e-5)
    assert [p.name for p in traj.phases] == ["approach", "press", "lower", "grasp", "wipe"]
    assert traj.phase(traj.periodic_start + 0.1) == "wipe"
    # over the higher surface there is nothing to lower to
    high = tasks.make_task("wiping", "h15cm", mode="autonomous").operator_trajectory(0.6, seed=2)
    assert [p.name for p in high.phases] == ["approach", "press", "grasp", "wipe"]
    # different operators differ; the same seed is the same operator
    other = env.operator_trajectory(0.6, seed=3)
    assert traj(10.0) == env.operator_trajectory(0.6, seed=2)(10.0)
    assert not np.allclose(traj(10.0)[0], other(10.0)[0])
    # velocity is the derivative of the angle
    t, h = 8.0, 1e-4
    num = (np.array(traj(t + h)[0]) - np.array(traj(t - h)[0])) / (2 * h)
    assert np.allclose(traj(t)[1], num, atol=1e-3)


def test_wiping_approach_is_the_same_over_both_surfaces_until_the_higher_one() -> None:
    """Before contact the follower cannot tell the surfaces apart, so the operator moves alike."""
    low = tasks.make_task("wiping", "h10cm").operator_trajectory(0.6, seed=4)
    high = tasks.make_task("wiping", "h15cm").operator_trajectory(0.6, seed=4)
    press_end = next(p.end for p in high.phases if p.name == "press")
    for t in np.linspace(0.0, press_end, 25):
        assert np.allclose(low(t)[0], high(t)[0], atol=1e-12)
    # then the hand goes on down over the lower surface only
    later = press_end + 0.5
    assert not np.allclose(low(later)[0], high(later)[0], atol=1e-3)


# --- demonstrations -------------------------------------------------------------------------


@pytest.mark.parametrize("setting", SETTINGS, ids=lambda s: f"{s[0]}-{s[1]}-{s[2]}")
def test_demonstration_reaches_its_commanded_frequency(setting, setting_runs) -> None:
    run = setting_runs[setting]
    f = setting[2]
    s = run.summary
    assert s["failure"] == "", s
    assert not s["speed_limit"]
    assert s["n_peaks"] >= 3
    assert abs(s["measured_hz"] - f) <= DEMO_FREQ_RTOL * f, s


@pytest.mark.parametrize("cond", TASKS["wiping"].demo_conditions)
def test_eraser_is_pressed_with_the_stated_force(cond, setting_runs) -> None:
    lo, hi = PRESS_FORCE_BAND_N
    for f in TASKS["wiping"].demo_freqs:
        fr = setting_runs[("wiping", cond, f)].frame
        wipe = fr[fr["phase"] == "wipe"]
        assert lo <= wipe["contact_force_n"].mean() <= hi
        held = wipe[wipe["t"] >= wipe["t"].iloc[0] + 1.0]
        assert held["grasped"].min() == 1.0


def test_tube_is_held_through_shaking(setting_runs) -> None:
    for f in TASKS["shaking"].demo_freqs:
        fr = setting_runs[("shaking", "water10ml", f)].frame
        shake = fr[fr["phase"] == "shake"]
        assert len(shake) > 0 and shake["grasped"].min() == 1.0
        assert shake["tube_lift_m"].min() > 0.04
        assert np.abs(shake["water_load_nm"]).max() > 0.0


def test_spilled_plus_remaining_is_the_initial_mass(setting_runs) -> None:
    for f in TASKS["mixing"].demo_freqs:
        fr = setting_runs[("mixing", "salt", f)].frame
        total = fr["spilled_g"] + fr["remaining_g"]
        assert (total == 30.0).all()
        assert fr["spilled_g"].iloc[-1] < 1.0  # the demonstrations spill nothing to speak of
    env = tasks.make_task("mixing", "salt_sugar", mode="autonomous")
    assert env.initial_g == 80.0 and env.metrics()["remaining_g"] == 80.0
    # knock three salt grains out of the mortar: 3 x 0.625 g spilled, exactly
    for k in range(3):
        adr = env._grain_qadr[k]
        env.data.qpos[adr : adr + 3] = [0.6, 0.3 + 0.02 * k, 0.004]
    env.data.qpos[env._grain_qadr[3]] = math.nan  # a grain blown up counts as spilled
    mujoco.mj_forward(env.model, env.data)
    env._last_tick = -1.0
    m = env.metrics()
    assert m["spilled_g"] == 4 * 0.625 and m["spilled_g"] + m["remaining_g"] == 80.0


# --- failure criteria -----------------------------------------------------------------------


def test_frozen_wiping_operator_completes_no_round_trip() -> None:
    run = demos.run_demo("wiping", "h10cm", 0.6, 1, EPISODE_S, amplitude=0.0)
    assert run.env.work_start is not None  # the eraser was held on the surface
    assert run.summary["failure"] == "no_round_trip_15s"


def test_a_wipe_counts_only_with_the_eraser_pressed_on_the_surface() -> None:
    """The same J2 motion is a wipe while the eraser presses, and no round trip in the air."""
    run = demos.run_demo("wiping", "h15cm", 0.6, 1, EPISODE_S)
    env, t = run.env, run.frame["t"].to_numpy()
    trace = run.frame[[f"follower_{j}_q" for j in LEARNED_JOINTS]].to_numpy()
    assert len(env._working) == len(trace)  # the work rule's flag of every period checked
    shares = env.working_shares(t, trace)
    assert shares.size >= 4 and shares.min() > 0.8  # the operator's strokes press throughout
    assert run.summary["failure"] == "" and env.final_failure(t, trace) == ""
    after = t >= env.work_start
    pressed = np.asarray(env._working)
    # lifted off after the work started: the same motion, no wipe
    env._working[:] = np.where(after, 0.0, pressed).tolist()
    assert env.working_shares(t, trace).max() == 0.0
    assert env.final_failure(t, trace) == "no_round_trip_15s"
    env.MOTION_WHILE_WORKING = False  # the rule, and nothing else, refuses it
    assert env.final_failure(t, trace) == ""
    del env.MOTION_WHILE_WORKING
    # pressed in a share of every period just above or below the rule's
    k = np.flatnonzero(after)
    for share, want in ((config.WORKING_SHARE_MIN + 0.1, ""),
                        (config.WORKING_SHARE_MIN - 0.1, "no_round_trip_15s")):  # fmt: skip
        w = np.where(after, 0.0, pressed)
        period = int(round(config.CONTROL_HZ / 0.6))
        w[k[(k - k[0]) % period < share * period]] = 1.0
        env._working[:] = w.tolist()
        assert env.final_failure(t, trace) == want, share


def test_an_autonomous_check_keeps_the_work_rule_of_every_period() -> None:
    env = tasks.make_task("wiping", "h10cm", mode="autonomous", seed=0)
    env.reset(0)
    check = env.period_check(AutonomousController(env.scene))
    for k in range(5):
        assert check(k * config.CONTROL_DT, 0) == ""
    assert env._working == [0.0] * 5  # at home the eraser touches nothing
    env.reset(1)
    assert env._working == []


@pytest.mark.parametrize(
    ("task", "cond", "want"),
    [("mixing", "salt", "no_mixing_15s"), ("shaking", "water10ml", "no_shaking_15s")],
)
def test_frozen_operator_fails_the_motion_criterion(task, cond, want) -> None:
    run = demos.run_demo(task, cond, 1.0, 1, EPISODE_S, amplitude=0.0)
    assert run.summary["failure"] == want


def test_too_fast_wiping_exceeds_the_speed_limit() -> None:
    run = demos.run_demo("wiping", "h10cm", 2.0, 1, 8.0)
    assert run.controller.monitor.speed_limit
    assert run.summary["failure"] == "speed_limit"
    env = run.env
    trace = run.frame[[f"follower_{j}_q" for j in LEARNED_JOINTS]].to_numpy()
    assert (
        env.final_failure(run.frame["t"].to_numpy(), trace, run.controller.monitor) == "speed_limit"
    )
    assert env.check_failure(8.0, trace[-1], run.controller.monitor) == "speed_limit"


def test_missed_grasp_of_a_moved_tube() -> None:
    run = demos.run_demo("shaking", "water10ml", 1.0, 1, 7.0, object_offset=(0.0, 0.05, 0.0))
    assert run.summary["failure"] == "grasp_failure"
    grasp_end = [p for p in run.env.operator_trajectory(1.0, 1).phases if p.name == "grasp"][0]
    assert run.summary["failure_t"] <= grasp_end.end + 1.0
    assert not run.env.ever_grasped
    trace = run.frame[[f"follower_{j}_q" for j in LEARNED_JOINTS]].to_numpy()
    assert run.env.final_failure(7.0, trace, LimitMonitor()) == "grasp_failure"


@pytest.mark.parametrize("plant", ["full", "servo", "ideal"])
def test_fingers_closed_on_the_pestle_engage_the_grasp_in_every_plant(plant) -> None:
    """The task's checks read the scene's sensors whatever the plant: without the bus delay
    (the ideal plant) only the gripper angle comes from the joints, the pads' contacts still
    from their sensors.  Open fingers hold nothing; closed on the pestle, the lock engages."""
    env = tasks.make_task("mixing", "salt", mode="autonomous", seed=0, plant=plant)
    arm = env.scene.follower
    for grip, held in [(0.25, False), (0.05, True)]:
        env.reset(0)
        q = list(robot.true_angles(env.data, arm))
        q[-1] = grip
        robot.set_posture(env.model, env.data, arm, q)
        mujoco.mj_forward(env.model, env.data)
        assert env.tick() == ""
        assert env.grasped == held


def test_non_finite_state_is_unstable() -> None:
    env = tasks.make_task("wiping", "h15cm", mode="autonomous")
    q = list(HOME_POSTURE)
    assert env.check_failure(0.0, q) == ""
    q[2] = math.nan
    assert env.check_failure(0.0, q) == "unstable"


def test_autonomous_replay_of_a_demonstration_grasps_the_tube(setting_runs) -> None:
    """The follower alone, fed the demonstration's leader response, repeats the grasp."""
    fr = setting_runs[("shaking", "water10ml", 1.0)].frame
    cols = {k: [f"leader_{j}_{k}" for j in LEARNED_JOINTS] for k in ("q", "dq", "tau")}
    arr = {k: fr[c].to_numpy() for k, c in cols.items()}
    seed = SETTINGS.index(("shaking", "water10ml", 1.0)) % 3
    env = tasks.make_task("shaking", "water10ml", mode="autonomous", seed=seed)

    def source(t: float):
        i = min(int(round(t * 500)), len(fr) - 1)
        return arr["q"][i], arr["dq"][i], arr["tau"][i]

    ctrl = AutonomousController(env.scene)
    m, d = env.model, env.data
    for _ in range(int(8.0 * 500)):
        t = d.time
        ctrl.reference[:] = source(t)
        env.scene.servos.apply(ctrl.step(t))
        q = ctrl.follower.theta.copy()
        mujoco.mj_step(m, d)
        assert env.check_failure(d.time, q, ctrl.monitor) == ""
    assert env.grasped and env.metrics()["tube_lift_m"] > 0.04


def test_the_grasp_carries_the_weight_of_a_still_tube_not_the_squeeze() -> None:
    """With the operator frozen after the pull, the tube hangs still in the hand: the load
    the grasp carries (lock and finger contacts together) is the weight of tube, plug and
    water, although the lock alone pushes back against the fingers' squeeze."""
    from vfilc.sim.tasks.kernel import lock_load

    loads = []

    def probe(env, t, phase):
        d = env.data
        if (
            env.grasped
            and phase == "shake"
            and t > env.operator_trajectory(1.0, 1).periodic_start + 1
        ):
            loads.append(lock_load(env.tick_args[0], env._cfg, env._thr, d.xmat, d.qpos,
                                   d.qfrc_constraint))  # fmt: skip
            if len(loads) == 1:
                loads.append(env.lock_load_from_rows())

    run = demos.run_demo("shaking", "water25ml", 1.0, 1, 9.0, amplitude=0.0, on_tick=probe)
    assert run.env.grasped and len(loads) > 100
    weight = (0.012 + 0.003 + 0.025) * 9.81
    assert np.median(loads[2:]) == pytest.approx(weight, rel=0.05)
    assert loads[1] > 2 * weight  # the lock's own rows: the squeeze it holds against


# --- the free-standing mortar ---------------------------------------------------------------


def _hold_arm(env) -> AutonomousController:
    """The follower held where it starts (its controller on a constant reference)."""
    return AutonomousController(env.scene)


def _step(env, ctrl: AutonomousController, n: int) -> None:
    for _ in range(n):
        env.scene.servos.apply(ctrl.step(env.data.time))
        mujoco.mj_step(env.model, env.data)


def _tilted(angle: float) -> list[float]:
    """The quaternion of a tilt by ``angle`` about the world's y axis."""
    return [math.cos(angle / 2.0), 0.0, math.sin(angle / 2.0), 0.0]


@pytest.mark.parametrize("plant", ["full", "ideal"])
def test_mortar_stands_on_the_table_with_the_foots_friction(plant) -> None:
    """A push below the foot's friction limit leaves the mortar where it is; one 1.5 times
    the limit slides it at (F - μ M g) / M.  The ideal plant switches the task's friction
    off, but the foot's table contact keeps its own, so the mortar still stands."""
    from vfilc.sim.tasks import mixing

    env = tasks.make_task("mixing", "salt", mode="autonomous", seed=2, plant=plant)
    assert 0.3 <= env.mortar_mass <= 1.0  # a small porcelain mortar, kg
    ctrl = _hold_arm(env)
    _step(env, ctrl, 250)  # the grains settle in the bowl
    b = env.model.body("mortar").id
    weight = (env.mortar_mass + env.initial_g / 1000.0) * 9.81
    x0 = env.data.xpos[b].copy()
    env.data.xfrc_applied[b, 0] = 0.5 * mixing._TABLE_MU * weight
    _step(env, ctrl, 250)
    assert np.hypot(*(env.data.xpos[b, :2] - x0[:2])) < 5e-4
    env.data.xfrc_applied[b, 0] = 1.5 * mixing._TABLE_MU * weight
    _step(env, ctrl, 150)  # 0.3 s: 0.5 μ g t²/2 = 8.8 cm if it slid freely all along
    moved = env.data.xpos[b, 0] - x0[0]
    assert 0.04 < moved < 0.12
    assert env.mortar_tilt() < math.radians(2.0) and not env.knocked_over
    assert env.check_failure(env.data.time, ctrl.follower.theta) == ""


@pytest.mark.parametrize("plant", ["full", "ideal"])
def test_mortar_is_knocked_over_past_its_tipping_angle(plant) -> None:
    """Knocked over: the axis tilted past atan(foot radius / height of the centre of mass),
    where the weight stops righting it; read from the ``upright`` sensor per tick."""
    env = tasks.make_task("mixing", "salt", mode="autonomous", seed=0, plant=plant)
    m, d = env.model, env.data
    b = m.body("mortar").id
    com_z = float(m.body_ipos[b][2])
    assert env.topple_angle == pytest.approx(math.atan2(0.045, com_z))
    assert math.radians(60.0) < env.topple_angle < math.radians(75.0)
    q = env._mortar_qadr
    home = list(HOME_POSTURE)
    for off, want in [(-0.03, ""), (0.03, "mortar_knocked_over")]:
        d.qpos[q + 3 : q + 7] = _tilted(env.topple_angle + off)
        mujoco.mj_forward(m, d)
        assert env.check_failure(d.time, home) == want
    assert env.knocked_over and env.knocked_over_t == pytest.approx(d.time)
    trace = np.tile(home, (10, 1))
    assert env.final_failure(0.1, trace) == "mortar_knocked_over"
    env.reset(0)
    assert not env.knocked_over and env.check_failure(d.time, home) == ""


def test_a_mortar_tipped_over_ends_the_autonomous_episode() -> None:
    """A torque that tips the mortar (1 N·m against the 0.38 N·m its weight resists with
    about the foot's edge) ends the per-tick loop as ``mortar_knocked_over``."""
    from vfilc.sim.loop import autonomous_episode

    class Still:  # a leader that never steps: the follower holds its start
        def next_tick(self) -> int:
            return -1  # no model step in this episode

        def step(self, controller, tick) -> None:  # pragma: no cover - never due
            raise AssertionError

    env = tasks.make_task("mixing", "salt_sugar", mode="autonomous", seed=1)
    b = env.model.body("mortar").id
    env.data.xfrc_applied[b, 4] = 1.0
    ep = autonomous_episode(env, Still(), 1000)
    assert ep.failure == "mortar_knocked_over"
    assert len(ep.trajectory) < 1000
    assert env.mortar_tilt() > env.topple_angle
    assert ep.failure in env.TICK_FAILURES
    assert ep.failure not in TASKS["mixing"].failure_criteria  # the paper's stay the paper's


def test_spill_is_measured_in_the_mortars_current_frame() -> None:
    """Slide the mortar 10 cm and tip it onto its side, grains and all: nothing is spilled.
    Two salt grains left where they were are 2 x 0.625 g spilled; a sugar grain on the rim
    is in the mortar, one 3 cm above the rim (in the mortar's frame) is not."""
    from vfilc.sim.tasks import mixing

    env = tasks.make_task("mixing", "salt_sugar", mode="autonomous", seed=3)
    m, d = env.model, env.data
    q = env._mortar_qadr
    c = d.qpos[q : q + 3].copy()
    old = [d.qpos[a : a + 3].copy() for a in env._grain_qadr]
    rot = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # 90° about x
    shift = np.array([0.10, 0.0, mixing._R_OUT])
    d.qpos[q : q + 3] = c + shift
    d.qpos[q + 3 : q + 7] = [math.sqrt(0.5), math.sqrt(0.5), 0.0, 0.0]
    for a, p in zip(env._grain_qadr, old, strict=True):
        d.qpos[a : a + 3] = c + shift + rot @ (p - c)
    mujoco.mj_forward(m, d)
    assert env.metrics()["spilled_g"] == 0.0 and env.metrics()["remaining_g"] == 80.0
    for k in (0, 1):  # two salt grains stay behind
        d.qpos[env._grain_qadr[k] : env._grain_qadr[k] + 3] = old[k]
    sugar = env._grain_qadr[-1]
    local_rim = np.array([0.06, 0.0, mixing._RIM + 0.005])  # resting on the rim's top
    d.qpos[sugar : sugar + 3] = c + shift + rot @ local_rim
    mujoco.mj_forward(m, d)
    mt = env.metrics()
    assert mt["spilled_g"] == 2 * 0.625 and mt["remaining_g"] == 80.0 - 2 * 0.625
    d.qpos[sugar : sugar + 3] = c + shift + rot @ np.array([0.0, 0.0, mixing._RIM + 0.03])
    mujoco.mj_forward(m, d)
    assert env.metrics()["spilled_g"] == 2 * 0.625 + 1.5625


@pytest.mark.slow
def test_grains_leave_over_the_rim_when_stirred_fast() -> None:
    """The operator at 1.0 Hz with salt and sugar drives grains up the bowl above the rim and
    spills some (seed 2: 6.9 g in 15 s on the development machine), and every grain that
    ended outside went over the rim (its centre above it first), none through the wall."""
    from vfilc.sim.tasks import mixing

    peak: dict[int, float] = {}
    left: dict[int, float] = {}

    def on_tick(env, t, phase) -> None:
        p = env.grains_in_mortar_frame()
        out = env._spilled_mask()
        for i in range(len(p)):
            if i not in left:
                peak[i] = max(peak.get(i, -1.0), float(p[i, 2]))
                if out[i]:
                    left[i] = peak[i]

    run = demos.run_demo("mixing", "salt_sugar", 1.0, seed=2, duration_s=15.0, on_tick=on_tick)
    s = run.summary
    assert s["failure"] == "" and abs(s["measured_hz"] - 1.0) <= DEMO_FREQ_RTOL
    assert max(peak.values()) > mixing._RIM
    final = np.flatnonzero(run.env._spilled_mask())  # the grains outside at the end
    assert s["spilled_g"] > 0.0 and len(final) > 0
    assert all(left[i] > mixing._RIM for i in final)
    assert not run.env.knocked_over
