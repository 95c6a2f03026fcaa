"""The model's clock in autonomous runs: f_ref F / f0 to the 2 ms tick, ZOH, 25 Hz baseline."""

import numpy as np
import pytest

from vfilc.core.config import ConfigError, check_profile
from vfilc.runs.experiment import ModelLeader, model_step_ticks, sampling_hz


class Counter:
    """A stand-in model: output k at its k-th step, and remembers its inputs."""

    def __init__(self):
        self.reset()

    def reset(self):
        self.k = 0
        self.inputs = []

    def step(self, x):
        self.inputs.append(np.array(x))
        self.k += 1
        return np.full(42, float(self.k))


class Follower:
    """A stand-in controller: the follower's sensed response and the references it follows."""

    def __init__(self, q=0.0, dq=0.0, tau=0.0):
        self.follower = type("F", (), {})()
        self.follower.theta = np.full(7, q)
        self.follower.omega = np.full(7, dq)
        self.follower.tau_res = np.full(7, tau)
        self.reference = np.zeros((3, 7))


def _drive(leader, seconds, hz=500, follower=None):
    """Run the leader as the per-tick loop does: a model step at each of its ticks, the
    references held in between; returns the held leader angle of J1 at every tick."""
    ctrl = follower or Follower()
    held = []
    nxt = leader.next_tick()
    for n in range(int(seconds * hz)):
        if n == nxt:
            leader.step(ctrl, n)
            nxt = leader.next_tick()
        held.append(ctrl.reference[0][0])
    return np.array(held)


@pytest.mark.parametrize("f_ref,f0", [(1.4, 0.6), (0.6, 0.6), (2.0, 1.0), (1.0, 0.5), (0.43, 0.5)])
def test_vfilc_steps_at_f_ref_F_over_f0_to_the_tick(f_ref, f0):
    leader = ModelLeader(
        Counter(),
        "vfilc",
        f_ref,
        f0,
        f_ref,
        15.0,
    )
    _drive(leader, 15.0)
    step_hz = f_ref * 25.0 / f0
    t = leader.step_times
    k = np.arange(t.size)
    assert np.max(np.abs(t - k / step_hz)) <= 0.001 + 1e-12  # nearest 2 ms tick
    assert np.all(np.diff(leader.done_ticks) >= 1)
    assert (t[-1] - t[0]) / (t.size - 1) == pytest.approx(1 / step_hz, rel=2e-4)
    assert t.size == pytest.approx(15.0 * step_hz, abs=1.0)


def test_retime_changes_label_and_clock_from_the_last_step():
    leader = ModelLeader(Counter(), "vfilc", 0.6, 0.6, 0.6, 4.0)
    ctrl = Follower()
    assert list(leader.step_ticks[:3]) == [0, 20, 40]  # 25 Hz at f_ref = f0
    for k in (0, 20, 40):
        assert leader.next_tick() == k
        leader.step(ctrl, k)
    leader.retime(1.2, 45)  # twice as fast: every 10 ticks, counted from tick 40
    assert leader.label == 1.2 and leader.step_hz == 50.0
    assert [leader.next_tick()] == [50]
    leader.step(ctrl, 50)
    assert leader.next_tick() == 60
    labels = [x[0] for x in leader.predictor.inputs]
    assert labels == [0.6, 0.6, 0.6, 1.2]  # the steps before the change kept the old label
    assert leader.references == [(0, 0.6), (45, 1.2)]
    leader.reset()  # a new episode starts again from the first reference
    assert leader.f_ref == 0.6 and leader.next_tick() == 0 and leader.step_hz == 25.0
    with pytest.raises(ConfigError, match="VFILC"):
        ModelLeader(Counter(), "non_vfil", 0.6, 0.6, 0.6, 4.0).retime(1.0, 0)


def test_paper_sampling_frequencies():
    assert sampling_hz("vfilc", 1.4, 0.6) == pytest.approx(58.33, abs=0.01)
    assert sampling_hz("vfilc", 1.0, 0.5) == 50.0
    assert sampling_hz("vfilc", 2.0, 1.0) == 50.0
    assert sampling_hz("non_vfil", 1.4, 0.6) == 25.0


def test_non_vfil_keeps_25_hz_whatever_the_reference():
    leader = ModelLeader(
        Counter(),
        "non_vfil",
        2.0,
        1.0,
        2.0,
        4.0,
    )
    _drive(leader, 4.0, follower=Follower(dq=1.0))
    assert np.all(np.diff(leader.done_ticks) == 20)
    # no velocity scaling in the baseline
    assert np.all(leader.predictor.inputs[0][8:15] == 1.0)


def test_zero_order_hold_between_steps():
    leader = ModelLeader(
        Counter(),
        "vfilc",
        1.4,
        0.6,
        1.4,
        2.0,
    )
    held = _drive(leader, 2.0)
    ticks = leader.done_ticks
    for k, (a, b) in enumerate(zip(ticks, ticks[1:] + [len(held)], strict=True)):
        assert np.all(held[a:b] == k + 1)


def test_vfilc_scales_velocities_into_and_out_of_model_time():
    class Echo(Counter):
        def step(self, x):
            super().step(x)
            y = np.zeros(42)
            y[7:14] = x[8:15]  # predicted leader velocity = input follower velocity
            return y

    leader = ModelLeader(Echo(), "vfilc", 1.2, 0.6, 1.2, 1.0)
    ctrl = Follower(dq=3.0, tau=0.5)
    leader.step(ctrl, 0)
    assert leader.predictor.inputs[0][8] == pytest.approx(1.5)  # 3.0 * f0 / f_ref
    assert ctrl.reference[1][0] == pytest.approx(3.0)  # scaled back to real time
    assert leader.predictor.inputs[0][0] == 1.2  # label follows f_ref
    assert leader.predictor.inputs[0][15] == 0.5  # torque untouched


def test_bad_parameters_refused_before_running():
    with pytest.raises(ConfigError, match="method"):
        ModelLeader(Counter(), "vfil_fast", 1.0, 0.5, 1.0, 15.0)
    with pytest.raises(ConfigError, match="f_ref"):
        ModelLeader(Counter(), "vfilc", -1.0, 0.5, 1.0, 15.0)
    with pytest.raises(ConfigError, match="exceeds"):
        model_step_ticks(600.0, 100)
    leader = ModelLeader(Counter(), "vfilc", 1.0, 0.5, 1.0, 1.0)
    leader.step(Follower(), 5)
    with pytest.raises(ConfigError, match="does not follow"):
        leader.step(Follower(), 5)


class Replay(Counter):
    """A stand-in model that plays a J2 sinusoid at f0 in model time, whatever it sees."""

    def __init__(self, f0, amp=0.15):
        super().__init__()
        self.f0, self.amp = f0, amp

    def step(self, x):
        super().step(x)
        from vfilc.core.config import HOME_POSTURE

        phase = 2 * np.pi * self.f0 * (self.k - 1) / 25.0
        y = np.zeros(42)
        y[0:7] = HOME_POSTURE
        y[1] += self.amp * np.sin(phase)
        y[8] = self.amp * 2 * np.pi * self.f0 * np.cos(phase)  # model-time velocity
        return y


class ArmOnlyEnv:
    """The follower without task objects: enough to test the autonomous loop's timing.  Its
    per-tick check is the simulation's own fault check."""

    def __init__(self):
        from vfilc.core.config import TASKS
        from vfilc.sim.robot import load_follower_scene

        self.spec = TASKS["wiping"]  # f0 = 0.6 Hz, frequency measured on J2
        self.scene = load_follower_scene()

    def reset(self, seed):
        import mujoco

        from vfilc.sim.robot import set_posture

        mujoco.mj_resetData(self.scene.model, self.scene.data)
        set_posture(self.scene.model, self.scene.data, self.scene.follower)

    def tick(self):
        from vfilc.sim.tasks.base import simulation_fault

        return simulation_fault(self.scene.model, self.scene.data)

    def final_failure(self, t, trace, monitor):
        assert trace.shape[1] == 7 and len(t) == len(trace)
        return "speed_limit" if monitor.speed_limit else ""

    def metrics(self):
        return {}


@pytest.mark.slow
@pytest.mark.parametrize("f_ref", [0.6, 1.2])
def test_vfilc_replay_through_the_follower_moves_at_f_ref(f_ref):
    from vfilc.runs.experiment import TRAJECTORY_COLUMNS, run_iteration

    it = run_iteration(ArmOnlyEnv(), Replay(0.6), "vfilc", f_ref, f_ref, seed=0, duration_s=6.0)
    assert it.failure == ""
    assert it.f_res == pytest.approx(f_ref, rel=0.02)
    assert it.trajectory.shape == (3000, len(TRAJECTORY_COLUMNS))
    assert np.diff(it.step_times).mean() == pytest.approx(0.6 / (25 * f_ref), rel=1e-3)


@pytest.mark.slow
def test_non_vfil_replay_stays_at_the_trained_speed():
    from vfilc.runs.experiment import run_iteration

    it = run_iteration(ArmOnlyEnv(), Replay(0.6), "non_vfil", 1.2, 1.2, seed=0, duration_s=6.0)
    assert it.f_res == pytest.approx(0.6, rel=0.02)  # 25 Hz clock: the motion is not sped up
    assert np.all(np.diff(np.rint(it.step_times * 500)) == 20)


class FlakyEnv(ArmOnlyEnv):
    """Fails the attempts whose running number is in ``fail_on`` (speed-limit style)."""

    def __init__(self, fail_on):
        super().__init__()
        self.fail_on, self.calls = set(fail_on), 0

    def reset(self, seed):
        super().reset(seed)
        self.calls += 1

    def final_failure(self, t, trace, monitor):
        return "speed_limit" if self.calls in self.fail_on else ""


@pytest.mark.slow
def test_trial_table_follows_equation_1_with_failed_attempts_skipped(tmp_path):
    import pandas as pd

    from vfilc.runs.experiment import TrialSpec, ilc_violations, run_trial

    spec = TrialSpec(
        task="wiping",
        method="vfilc",
        condition="h10cm",
        f_cmd=1.2,
        gain_set="basic",
        trial=0,
        n_iterations=3,
        max_retries=2,
        model_path="unused",
        seed=7,
        trajectory_dir=str(tmp_path),
        record_states=True,
    )
    env = FlakyEnv(fail_on={2})
    table = run_trial(spec, env=env, predictor=Replay(0.6, amp=0.1))
    assert list(zip(table.iteration, table.attempt, table.success, strict=True)) == [
        (1, 0, True),
        (2, 0, False),
        (2, 1, True),
        (3, 0, True),
    ]
    assert table.failure.tolist() == ["", "speed_limit", "", ""]
    assert ilc_violations(table) == []
    assert table.f_ref.iloc[0] == 1.2 and table.f_ref.iloc[1] == table.f_ref.iloc[2]
    assert bool(table.complete.all())
    # a tampered reference is caught
    bad = table.copy()
    bad.loc[3, "f_ref"] += 0.01
    assert len(ilc_violations(bad)) == 1
    # every attempt's trajectory and model step times are on disk
    traj = pd.read_parquet(tmp_path / f"{spec.name}.parquet")
    steps = pd.read_parquet(tmp_path / f"{spec.name}_steps.parquet")
    assert sorted(set(zip(traj.iteration, traj.attempt, strict=True))) == [
        (1, 0),
        (2, 0),
        (2, 1),
        (3, 0),
    ]
    for (i, a), s in steps.groupby(["iteration", "attempt"]):
        f_ref = table[(table.iteration == i) & (table.attempt == a)].f_ref.iloc[0]
        assert np.diff(s.t).mean() == pytest.approx(0.6 / (25 * f_ref), rel=2e-3)
    # and the states of every attempt, for the videos
    from vfilc.runs.experiment import states_path
    from vfilc.sim.rollout import load_rollout

    for i, a in [(1, 0), (2, 0), (2, 1), (3, 0)]:
        ro = load_rollout(states_path(spec, i, a), env.scene.model)
        assert ro.meta["iteration"] == i and ro.duration == pytest.approx(spec.episode_s, abs=0.05)


@pytest.mark.slow
def test_non_vfil_trial_is_one_iteration_at_the_command(tmp_path):
    from vfilc.runs.experiment import TrialSpec, run_trial

    spec = TrialSpec(
        task="wiping",
        method="non_vfil",
        condition="h15cm",
        f_cmd=1.4,
        gain_set="basic",
        trial=1,
        n_iterations=10,
        max_retries=2,
        model_path="unused",
        seed=3,
    )
    table = run_trial(spec, env=ArmOnlyEnv(), predictor=Replay(0.6, amp=0.1))
    assert len(table) == 1 and table.iteration.iloc[0] == 1
    assert table.f_ref.iloc[0] == 1.4 and np.isnan(table.kp.iloc[0])
    assert table.f_res.iloc[0] == pytest.approx(0.6, rel=0.03)


GOOD_SPEC = dict(task="wiping", method="vfilc", condition="h10cm", f_cmd=1.0, gain_set="basic",
                 trial=0, n_iterations=3, max_retries=2, model_path="m", seed=0)  # fmt: skip


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"condition": "salt"}, "condition"),
        ({"task": "cooking", "condition": "salt"}, "task"),
        ({"gain_set": "huge"}, "gain"),
        ({"f_cmd": -1.0}, "f_cmd"),
        ({"episode_s": 0.0}, "episode_s"),
        ({"episode_s": -3.0}, "episode_s"),
        ({"episode_s": float("nan")}, "episode_s"),
        ({"episode_s": "15"}, "episode_s"),
    ],
)
def test_trial_spec_refuses_bad_input(change, match):
    from vfilc.runs.experiment import TrialSpec

    TrialSpec(**GOOD_SPEC)  # the unchanged spec is fine
    with pytest.raises(ConfigError, match=match):
        TrialSpec(**{**GOOD_SPEC, **change})


def test_trial_spec_is_built_by_name_only():
    from vfilc.runs.experiment import TrialSpec

    with pytest.raises(TypeError):
        TrialSpec(*GOOD_SPEC.values())


def test_protocol_follows_the_paper_counts():
    from vfilc.runs.protocol import protocol_specs

    models = {"vfilc": "a.pt", "non_vfil": "b.pt"}
    wiping = protocol_specs("wiping", "full", models)
    vf = [s for s in wiping if s.method == "vfilc"]
    nv = [s for s in wiping if s.method == "non_vfil"]
    # 2 frequencies x 2 heights x 5 trials x 4 gain sets, 10 iterations each: 800 iterations
    assert len(vf) == 80 and sum(s.n_iterations for s in vf) == 800
    assert {s.gain_set for s in vf} == {"basic", "large_kp", "large_ki", "large_kd"}
    assert len(nv) == 20 and {s.model_path for s in nv} == {"b.pt"}
    for task in ("mixing", "shaking"):
        specs = protocol_specs(task, "full", models)
        assert sum(s.method == "vfilc" for s in specs) == 20  # 2 x 2 x 5, basic gains
        assert {s.gain_set for s in specs if s.method == "vfilc"} == {"basic"}
    # the same trial meets the same seed under every gain set and method
    seeds = {}
    for s in wiping:
        seeds.setdefault((s.f_cmd, s.condition, s.trial), set()).add(s.seed)
    assert all(len(v) == 1 for v in seeds.values()) and len(seeds) == 20
    assert len({next(iter(v)) for v in seeds.values()}) == 20
    ci = protocol_specs("shaking", "ci", models)
    assert len(ci) == 2 * 2 * 2 * 2 and {s.n_iterations for s in ci if s.method == "vfilc"} == {4}
    with pytest.raises(ConfigError, match="non_vfil"):
        protocol_specs("shaking", "ci", {"vfilc": "a.pt"})


def test_warmup_feeds_the_rest_before_the_first_step():
    leader = ModelLeader(Counter(), "vfilc", 1.0, 0.5, 1.0, 1.0, warmup=3)
    ctrl = Follower(q=0.1)
    leader.step(ctrl, 0)
    # three rest steps, then the real one
    assert leader.predictor.k == 4 and ctrl.reference[0][0] == 4.0
    assert all(np.array_equal(x, leader.predictor.inputs[0]) for x in leader.predictor.inputs)
    leader.step(ctrl, 20)
    assert leader.predictor.k == 5  # no warm-up after the first step
    leader.reset()
    leader.step(ctrl, 0)
    assert leader.predictor.k == 4


def test_simulation_faults_are_named():
    import mujoco

    from vfilc.sim.tasks.base import simulation_fault

    env = ArmOnlyEnv()
    env.reset(0)
    m, d = env.scene.model, env.scene.data
    assert simulation_fault(m, d) == ""
    d.qvel[0] = np.nan
    assert simulation_fault(m, d) == "unstable: non-finite state"
    env.reset(0)
    d.warning[int(mujoco.mjtWarning.mjWARN_BADQACC)].number = 1
    assert simulation_fault(m, d) == "unstable: mujoco warning bad_qacc"
    env.reset(0)
    d.xpos[3, 2] = 10.0
    assert simulation_fault(m, d) == "unstable: body flung out of the scene"


@pytest.mark.slow
def test_an_unstable_iteration_is_a_failure_and_the_trial_goes_on():
    from vfilc.runs.experiment import TrialSpec, run_trial

    env = ArmOnlyEnv()

    class Exploding(Replay):
        def step(self, x):
            y = super().step(x)
            if self.k == 60 and self.explode:  # the physics blows up mid-iteration
                env.scene.data.qacc_warmstart[:] = np.nan
                env.scene.data.qvel[0] = 1e30
            return y

    model = Exploding(0.6, amp=0.1)
    model.explode = True
    first = {"done": False}
    real_reset = env.reset

    def reset(seed):
        real_reset(seed)
        if first["done"]:
            model.explode = False
        first["done"] = True

    env.reset = reset
    spec = TrialSpec(
        task="wiping",
        method="vfilc",
        condition="h10cm",
        f_cmd=0.6,
        gain_set="basic",
        trial=0,
        n_iterations=2,
        max_retries=2,
        model_path="unused",
        seed=1,
    )
    table = run_trial(spec, env=env, predictor=model)
    assert table.failure.iloc[0].startswith("unstable")
    assert table.success.tolist() == [False, True, True]


def test_ablation_runs_the_same_trials_on_each_plant():
    from vfilc.runs.protocol import ABLATION_PLANTS, ablation_specs, protocol_specs

    specs = ablation_specs("wiping", "ci", "m.pt")
    by_plant = {p: [s for s in specs if s.plant == p] for p in ABLATION_PLANTS}
    assert [len(v) for v in by_plant.values()] == [2 * 2 * 2] * 3  # commands x heights x trials
    strip = [(s.f_cmd, s.condition, s.trial, s.seed, s.model_path) for s in by_plant["full"]]
    for p in ("ideal", "servo"):
        assert [(s.f_cmd, s.condition, s.trial, s.seed, s.model_path) for s in by_plant[p]] == strip
    assert all(s.n_iterations == 1 and s.method == "vfilc" for s in specs)
    assert len({s.name for s in specs}) == len(specs)
    # the same seeds as the protocol's trials
    proto = {(s.f_cmd, s.condition, s.trial): s.seed for s in protocol_specs(
        "wiping", "ci", {"vfilc": "m.pt", "non_vfil": "n.pt"})}  # fmt: skip
    assert all(proto[(s.f_cmd, s.condition, s.trial)] == s.seed for s in specs)
    with pytest.raises(ConfigError, match="plant"):
        ablation_specs("wiping", "ci", "m.pt", plants=("frictionless",))


@pytest.mark.slow
def test_a_one_iteration_trial_is_the_first_iteration_of_a_longer_one(tmp_path):
    """What lets the ablation read the protocol's full-plant trials: on the follower's own
    physics, the attempts of a trial's first iteration do not depend on how many iterations
    follow, nor on what the trial writes to disk."""
    import pandas as pd

    from vfilc.runs.experiment import TrialSpec, run_trial
    from vfilc.runs.protocol import first_iteration

    common = dict(task="wiping", method="vfilc", condition="h10cm", f_cmd=1.0,
                  gain_set="basic", trial=0, max_retries=1, model_path="unused", seed=11,
                  episode_s=6.0)  # fmt: skip

    def run(**kw):
        spec = TrialSpec(**common, **kw)
        return run_trial(spec, env=ArmOnlyEnv(), predictor=Replay(0.6, amp=0.1))

    longer = run(n_iterations=3, trajectory_dir=str(tmp_path), record_states=True)
    alone = run(n_iterations=1)
    assert longer.iteration.max() > 1 and (longer.iteration == 1).sum() == len(alone)
    pd.testing.assert_frame_equal(first_iteration(longer), alone, check_exact=True)


def test_run_ablation_reads_the_protocols_full_plant_trials_instead_of_running_them(tmp_path):
    import pandas as pd

    from vfilc.core.parallel import trial_name
    from vfilc.runs.protocol import (
        _protocol_stage,
        ablation_specs,
        first_iteration,
        run_ablation,
        trials_store,
    )

    models = {}
    for method in ("vfilc", "non_vfil"):
        path = tmp_path / f"{method}.pt"
        path.write_bytes(method.encode())
        models[method] = str(path)
    # the protocol has stored every VFILC trial but one, each with a failed first attempt
    pspecs, config = _protocol_stage("wiping", check_profile("ci"), models, 0, tmp_path)
    store = trials_store(pspecs, tmp_path / "trials", "wiping", config)
    stored = {}
    vfilc_basic = [p for p in pspecs if p.method == "vfilc" and p.gain_set == "basic"]
    for k, p in enumerate(vfilc_basic[1:]):
        t = pd.DataFrame({"plant": "full", "f_cmd": p.f_cmd, "condition": p.condition,
                          "trial": p.trial, "n_iterations": 4, "iteration": [1, 1, 2],
                          "attempt": [0, 1, 0], "success": [False, True, True],
                          "f_res": [np.nan, 0.5 + k, 0.6 + k], "complete": False})  # fmt: skip
        store.save(trial_name(p), t)
        stored[(p.f_cmd, p.condition, p.trial)] = t
    ran = []

    def fake(spec):
        ran.append(spec)
        return pd.DataFrame({"plant": [spec.plant], "f_cmd": spec.f_cmd,
                             "condition": spec.condition, "trial": spec.trial,
                             "n_iterations": 1, "iteration": 1, "attempt": 0, "success": True,
                             "f_res": -1.0, "complete": True})  # fmt: skip

    table = run_ablation("wiping", "ci", models["vfilc"], protocol_models=models,
                         out_dir=tmp_path, progress=False, fn=fake)  # fmt: skip
    specs = ablation_specs("wiping", "ci", models["vfilc"])
    full = [s for s in specs if s.plant == "full"]
    # only the one full-plant trial the protocol lacks ran, with the other plants' trials
    assert [s for s in ran if s.plant == "full"] == [full[0]]
    assert len(ran) == len(specs) - len(stored)
    assert table.attrs["trials_reused"] == len(stored)
    for key, t in stored.items():
        rows = table[(table.plant == "full") & (table.f_cmd == key[0])
                     & (table.condition == key[1]) & (table.trial == key[2])]  # fmt: skip
        expected = first_iteration(t)
        np.testing.assert_array_equal(rows.f_res.to_numpy(), expected.f_res.to_numpy())
        assert rows.attempt.tolist() == [0, 1] and rows.n_iterations.tolist() == [1, 1]
        assert rows.complete.all()
    # without the protocol's models every trial runs
    ran.clear()
    run_ablation("wiping", "ci", models["vfilc"], out_dir=tmp_path / "alone", progress=False,
                 fn=fake)  # fmt: skip
    assert len(ran) == len(specs)


def test_looking_up_the_protocols_trials_in_an_empty_data_folder_creates_nothing(tmp_path):
    from vfilc.runs.protocol import ablation_specs, protocol_first_iterations

    models = {}
    for method in ("vfilc", "non_vfil"):
        path = tmp_path / "models" / f"{method}.pt"
        path.parent.mkdir(exist_ok=True)
        path.write_bytes(method.encode())
        models[method] = str(path)
    specs = ablation_specs("wiping", "ci", models["vfilc"])
    root = tmp_path / "results"
    assert protocol_first_iterations(specs, "wiping", "ci", models, out_dir=root) == {}
    assert not root.exists()


def test_a_trials_stored_name_survives_moving_the_data_folder(tmp_path, monkeypatch):
    """A copied or moved data folder (VFILC_DATA=...) keeps its stored trials: the model file
    and the trajectory folder key a trial by where they lie inside the data folder."""
    from vfilc.core import config
    from vfilc.core.parallel import trial_name
    from vfilc.runs.experiment import TrialSpec

    def spec(root, model="m.pt", traj="wiping"):
        paths = {"model_path": str(root / "models" / model),
                 "trajectory_dir": str(root / "results" / "trajectories" / traj)}  # fmt: skip
        return TrialSpec(**{**GOOD_SPEC, **paths})

    a, b = tmp_path / "a", tmp_path / "b"
    monkeypatch.setattr(config, "DATA_DIR", a)
    in_a = trial_name(spec(a))
    monkeypatch.setattr(config, "DATA_DIR", b)
    assert trial_name(spec(b)) == in_a
    # another model file, another trajectory folder or no trajectories: another trial
    no_traj = TrialSpec(**{**GOOD_SPEC, "model_path": str(b / "models" / "m.pt")})
    others = {trial_name(spec(b, model="n.pt")), trial_name(spec(b, traj="other")),
              trial_name(no_traj)}  # fmt: skip
    assert in_a not in others and len(others) == 3
    # a path outside the data folder keys by itself
    assert trial_name(spec(a)) != in_a


def test_a_per_cycle_trials_stored_name_survives_moving_the_data_folder(tmp_path, monkeypatch):
    """The per-cycle trials (chapter 10) are keyed like the protocol's: by where their model
    file lies inside the data folder, not by the folder's absolute path."""
    from vfilc.core import config
    from vfilc.core.parallel import trial_name
    from vfilc.runs.beyond import CycleTrial

    def spec(root, model="m.pt"):
        return CycleTrial("wiping", "h10cm", 1.4, 0, 4, 5, str(root / "models" / model), 7)

    a, b = tmp_path / "a", tmp_path / "b"
    monkeypatch.setattr(config, "DATA_DIR", a)
    in_a = trial_name(spec(a))
    monkeypatch.setattr(config, "DATA_DIR", b)
    assert trial_name(spec(b)) == in_a
    assert trial_name(spec(b, model="n.pt")) != in_a
    assert trial_name(spec(a)) != in_a  # outside the data folder: keyed by the path itself
