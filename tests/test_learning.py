"""Datasets from demonstrations and the cached training stage."""

import dataclasses

import numpy as np
import pandas as pd
import pytest

from vfilc.core.config import LEARNED_JOINTS, PROFILES, WARMUP_STEPS, ConfigError
from vfilc.ilc.frequency import measure_frequency
from vfilc.learning import training as learning
from vfilc.learning.model import INPUT_NAMES, OUTPUT_NAMES
from vfilc.learning.step import load_task_model
from vfilc.runs import replay


def fake_demo(f, seconds=12.0, hz=500):
    """A demonstration-shaped table: every joint a sinusoid at f, follower lagging."""
    t = np.arange(int(seconds * hz)) / hz
    cols = {"t": t, "phase": np.where(t < 1.0, "approach", "periodic")}
    for side, lag in (("leader", 0.0), ("follower", 0.02)):
        for k, j in enumerate(LEARNED_JOINTS):
            w = 2 * np.pi * f
            a = 0.1 + 0.02 * k
            cols[f"{side}_{j}_q"] = a * np.sin(w * (t - lag))
            cols[f"{side}_{j}_dq"] = a * w * np.cos(w * (t - lag))
            cols[f"{side}_{j}_tau"] = (
                0.05 * np.sin(w * (t - lag) + 0.3) * (-1 if side == "leader" else 1)
            )
    return pd.DataFrame(cols)


def write_demos(root, task, freqs):
    d = root / "demos" / task
    d.mkdir(parents=True)
    rows = []
    for i, f in enumerate(freqs):
        demo_id = f"{task}_{i:02d}"
        fake_demo(f).to_parquet(d / f"{demo_id}.parquet")
        rows.append(
            {
                "demo_id": demo_id,
                "frequency_hz": f,
                "condition": "c",
                "seed": i,
                "measured_frequency": f,
                "success": True,
            }
        )
    pd.DataFrame(rows).to_parquet(d / "index.parquet")


def test_vfil_dataset_moves_every_demo_at_f0_with_scaled_velocities():
    ins, outs = learning.build_dataset(
        [(fake_demo(0.4), 0.4), (fake_demo(0.8), 0.8)], "wiping", "vfilc"
    )
    assert len(ins) == 40 and ins[0].shape[1] == len(INPUT_NAMES) == 22
    assert outs[0].shape[1] == len(OUTPUT_NAMES) == 42
    assert set(np.unique(ins[0][:, 0])) == {0.4} and set(np.unique(ins[-1][:, 0])) == {0.8}
    for x in (ins[0], ins[-1]):
        m = measure_frequency(x[:, 1], hz=25.0, smooth_s=0.0, min_interval_s=0.5)
        assert m.f == pytest.approx(0.6, rel=0.01)  # f0 of wiping
    # follower velocity input of the 0.8 Hz demo scaled by f0/f = 0.75
    j1_dq = INPUT_NAMES.index("follower_j1_dq")
    assert np.max(np.abs(ins[-1][:, j1_dq])) == pytest.approx(
        0.1 * 2 * np.pi * 0.8 * 0.75, rel=0.01
    )
    # the follower part of the inputs is the follower part of the outputs
    fol = [OUTPUT_NAMES.index(n) for n in INPUT_NAMES[1:]]
    np.testing.assert_array_equal(ins[3][:, 1:], outs[3][:, fol])


def test_non_vfil_dataset_keeps_real_time():
    ins, _ = learning.build_dataset([(fake_demo(0.8), 0.8)], "wiping", "non_vfil")
    assert len(ins) == 20
    m = measure_frequency(ins[0][:, 1], hz=25.0, smooth_s=0.0, min_interval_s=0.5)
    assert m.f == pytest.approx(0.8, rel=0.01)
    j1_dq = INPUT_NAMES.index("follower_j1_dq")
    assert np.max(np.abs(ins[0][:, j1_dq])) == pytest.approx(0.1 * 2 * np.pi * 0.8, rel=0.01)


def test_shaking_demos_are_cut_at_100_s():
    long = fake_demo(1.0, seconds=104.0)
    ins, _ = learning.build_dataset([(long, 1.0)], "shaking", "non_vfil")
    assert max(len(x) for x in ins) == 100 * 25 + WARMUP_STEPS


def test_missing_columns_and_missing_index_are_named(tmp_path, monkeypatch):
    with pytest.raises(ConfigError, match="lacks columns"):
        learning.demo_matrix(pd.DataFrame({"t": [0.0]}))
    monkeypatch.setattr(learning, "DATA_DIR", tmp_path)
    with pytest.raises(FileNotFoundError, match=r"index.parquet.*vfilc.runs.demos --task mixing"):
        learning.load_demos("mixing")


@pytest.mark.slow
def test_training_stage_is_cached_and_keyed(tmp_path, monkeypatch):
    monkeypatch.setattr(learning, "DATA_DIR", tmp_path)
    write_demos(tmp_path, "shaking", [0.8, 1.2])
    tiny = dataclasses.replace(PROFILES["ci"], epochs=4, window_s=2.0, num_layers=1)
    path = learning.train_task_model("shaking", "vfilc", tiny, progress=False)
    predictor, meta = load_task_model(path)
    assert meta["task"] == "shaking" and meta["f0"] == 1.0 and meta["schedule_num_layers"] == 1
    assert predictor.step(np.zeros(22)).shape == (42,)
    losses = pd.read_parquet(path.parent / "losses.parquet")
    # too few epochs to level off: the cap turns to the lower rate for the last three
    assert list(losses["epoch"]) == [1, 2, 3, 4] and meta["epochs_run"] == 4
    assert list(losses["lr"]) == pytest.approx([1e-3, 1e-4, 1e-4, 1e-4])

    def no_training(*a, **k):
        raise AssertionError("a current model must be reused, not retrained")

    monkeypatch.setattr(learning, "train", no_training)
    assert learning.train_task_model("shaking", "vfilc", tiny, progress=False) == path
    longer = dataclasses.replace(tiny, epochs=5)
    with pytest.raises(AssertionError, match="reused"):
        learning.train_task_model("shaking", "vfilc", longer, progress=False)


def test_every_sequence_begins_with_the_same_rest():
    ins, outs = learning.build_dataset([(fake_demo(0.8), 0.8)], "wiping", "vfilc")
    for x, y in zip(ins, outs, strict=True):
        assert np.all(x[:WARMUP_STEPS] == x[WARMUP_STEPS])
        assert np.all(y[:WARMUP_STEPS] == y[WARMUP_STEPS])


def test_sequence_replay_returns_the_recorded_next_samples():
    outs = np.arange(5 * 42, dtype=float).reshape(5, 42)
    rep = replay.SequenceReplay(outs)
    got = [rep.step(np.zeros(22))[0] for _ in range(6)]
    assert got == [42.0, 84.0, 126.0, 168.0, 168.0, 168.0]  # then holds the last sample
    rep.reset()
    assert rep.step(np.zeros(22))[0] == 42.0
    with pytest.raises(ConfigError, match="SequenceReplay"):
        replay.SequenceReplay(np.zeros((1, 42)))


def test_replay_picks_the_base_frequency_demo_and_refuses_what_is_missing(tmp_path, monkeypatch):
    monkeypatch.setattr(learning, "DATA_DIR", tmp_path)
    d = tmp_path / "demos" / "mixing"
    d.mkdir(parents=True)
    rows = []
    for f in (0.4, 0.5):
        demo_id = f"mixing_salt_f{f:.2f}_r0"
        fake_demo(f).to_parquet(d / f"{demo_id}.parquet")
        rows.append({"demo_id": demo_id, "frequency_hz": f, "success": True})
    pd.DataFrame(rows).to_parquet(d / "index.parquet")
    seen = {}

    def fake_run(env, predictor, method, f_ref, label, *, seed):
        seen.update(condition=env.condition, first=predictor.outputs[WARMUP_STEPS + 1].copy())
        seen.update(method=method, f_ref=f_ref, label=label)
        return "ran"

    monkeypatch.setattr(replay, "run_iteration", fake_run)
    assert replay.replay_demonstration("mixing", "salt_sugar", 1.0) == "ran"
    _, outs = learning.sequences_from_demo(fake_demo(0.5), 0.5, "vfilc", 0.5)
    np.testing.assert_array_equal(seen["first"], outs[0][WARMUP_STEPS + 1])
    assert seen["condition"] == "salt_sugar" and seen["label"] == 1.0 and seen["f_ref"] == 1.0
    with pytest.raises(ConfigError, match="at 0.6 Hz"):
        replay.replay_demonstration("mixing", "salt", 1.0, f_demo=0.6)
    with pytest.raises(ConfigError, match="condition"):
        replay.replay_demonstration("mixing", "h10cm", 1.0)


# --- the paper's own schedule ------------------------------------------------------------


def test_paper_profile_carries_the_papers_schedule(monkeypatch):
    import torch

    paper = PROFILES["paper"]
    assert (paper.n_trials, paper.n_iterations) == (5, 10)
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    s = learning.schedule_for("paper")
    assert (s.epochs, s.num_layers, s.hidden, s.lr, s.batch_size) == (5000, 8, 200, 1e-4, 20)
    assert s.window is None and s.windows_per_sequence is None  # whole episodes
    assert s.device == "cpu"
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    assert learning.schedule_for("paper").device == "cuda"
    assert learning.schedule_for("full").device == "cpu"  # full and ci stay on the CPU
    full = learning.schedule_for("full")
    assert (full.lr, full.batch_size, full.window) == (1e-3, 2, 300)
    # full runs its 12 epochs at a constant rate (the model issue's study), ci stops at a plateau
    assert full.stop is None and learning.schedule_for("paper").stop is None
    assert learning.schedule_for("ci").stop is not None


def _tiny_sequences(n=3, steps=30, seed=0):
    rng = np.random.default_rng(seed)
    ins = [rng.normal(size=(steps + 5 * k, 22)) for k in range(n)]
    outs = [rng.normal(size=(steps + 5 * k, 42)) for k in range(n)]
    return ins, outs


def test_one_epoch_of_the_paper_schedule_trains_on_the_cpu(tmp_path, monkeypatch):
    import torch

    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    schedule = dataclasses.replace(learning.schedule_for("paper"), epochs=1)
    ins, outs = _tiny_sequences()
    ckpt = tmp_path / "checkpoint.pt"
    result = learning.fit(ins, outs, schedule, checkpoint_path=ckpt, progress=False)
    assert len(result.losses) == 1 and np.isfinite(result.losses[0])
    assert result.net.config["num_layers"] == 8 and result.net.config["hidden"] == 200
    assert next(result.net.parameters()).device.type == "cpu"
    key = torch.load(ckpt, weights_only=True)["key"]
    assert (key["lr"], key["batch_size"], key["window"]) == (1e-4, 20, None)


def test_training_on_a_missing_gpu_is_refused():
    from vfilc.learning.train import train

    ins, outs = _tiny_sequences(n=1)
    one = {
        "epochs": 1,
        "window": None,
        "windows_per_sequence": None,
        "num_layers": 1,
        "plateau_stop": False,
    }
    if not __import__("torch").cuda.is_available():
        with pytest.raises(ConfigError, match="no GPU"):
            train(ins, outs, learning.TrainingSchedule(**one, device="cuda"), progress=False)
    with pytest.raises(ConfigError, match="device"):
        learning.TrainingSchedule(**one, device="abacus")


def test_epoch_cost_is_estimated_from_one_batch():
    ins, outs = _tiny_sequences(n=5)
    schedule = dataclasses.replace(
        learning.schedule_for("ci"),
        epochs=1,
        num_layers=1,
        batch_size=2,
        window=10,
        plateau_stop=False,
    )
    seconds = learning.epoch_seconds(ins, outs, schedule)
    assert 0 < seconds < 60


def test_durations_read_in_the_right_unit():
    assert [learning._duration(s) for s in (42, 600, 3 * 3600, 5 * 86400)] == [
        "42 s",
        "10 min",
        "3.0 h",
        "5.0 days",
    ]


@pytest.mark.slow
def test_train_all_estimates_then_says_what_it_reused(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(learning, "DATA_DIR", tmp_path)
    write_demos(tmp_path, "shaking", [0.8, 1.2])
    tiny = dataclasses.replace(
        PROFILES["ci"], name="tiny", epochs=2, window_s=2.0, num_layers=1, plateau_stop=False
    )
    monkeypatch.setitem(PROFILES, "tiny", tiny)
    first = learning.train_all("tiny", tasks=("shaking",), progress=False)
    out = capsys.readouterr().out
    # the VFILC model and one non-VFIL model per candidate label noise of the profile (0, 0.5)
    assert "tiny profile: 3 models of 2 epochs (1 LSTM layer" in out and "about" in out
    assert first.trained == {
        ("shaking", "vfilc", 0.5),
        ("shaking", "non_vfil", 0.0),
        ("shaking", "non_vfil", 0.5),
    }
    assert not first.reused
    assert first.summary().startswith("3 models trained in ")
    # the non-VFIL candidates differ in their label noise alone, and it reached the training
    from vfilc.learning.model import load_model

    meta = {k[2]: load_model(p)[3] for k, p in first.items() if k[1] == "non_vfil"}
    assert {n: m["schedule_label_noise"] for n, m in meta.items()} == {0.0: 0.0, 0.5: 0.5}
    again = learning.train_all("tiny", tasks=("shaking",), progress=False)
    assert capsys.readouterr().out == ""  # nothing to train, nothing estimated
    assert again.reused == first.trained and dict(again) == dict(first)
    assert again.summary() == "all 3 models reused from cache"


@pytest.mark.slow
def test_train_seeds_trains_other_seeds_beside_the_profiles_own_model(tmp_path, monkeypatch):
    monkeypatch.setattr(learning, "DATA_DIR", tmp_path)
    write_demos(tmp_path, "shaking", [0.8, 1.2])
    tiny = dataclasses.replace(
        PROFILES["ci"], name="tiny", epochs=2, window_s=2.0, num_layers=1, plateau_stop=False
    )
    monkeypatch.setitem(PROFILES, "tiny", tiny)
    own = learning.train_all("tiny", tasks=("shaking",), progress=False)
    both = learning.train_seeds("tiny", (0, 1), tasks=("shaking",), progress=False)
    # seed 0 is the profile's own seed: its model is the one train_all made, reused
    assert both[("shaking", 0)] == own[("shaking", "vfilc", 0.5)]
    assert both.reused == {("shaking", 0)} and both.trained == {("shaking", 1)}
    from vfilc.learning.model import load_model

    m0, m1 = (load_model(both[("shaking", s)]) for s in (0, 1))
    assert (m0[3]["schedule_seed"], m1[3]["schedule_seed"]) == (0, 1)
    # the same schedule otherwise, and other weights
    drop = {"schedule_seed"}
    assert {k: v for k, v in m0[3].items() if k not in drop} == {
        k: v for k, v in m1[3].items() if k not in drop
    }
    w0, w1 = (m[0].state_dict() for m in (m0, m1))
    assert any(not np.array_equal(w0[k].numpy(), w1[k].numpy()) for k in w0)
    # its snapshots are kept too, for the budget study
    assert len(learning.model_snapshots(both[("shaking", 1)])) == 2
    assert learning.schedule_for("tiny", seed=1) == dataclasses.replace(
        learning.schedule_for("tiny"), seed=1
    )


@pytest.mark.parametrize(
    ("seeds", "match"),
    [((), "non-empty"), ("01", "non-empty"), ((1, 1), "differ"), ((0, -1), "training seed"),
     ((0, 1.5), "training seed")],
)  # fmt: skip
def test_train_seeds_refuses_bad_seeds_before_training(seeds, match, tmp_path, monkeypatch):
    monkeypatch.setattr(learning, "DATA_DIR", tmp_path)
    with pytest.raises(ConfigError, match=match):
        learning.train_seeds("ci", seeds, tasks=("shaking",), progress=False)
    assert not (tmp_path / "models").exists()
    with pytest.raises(ConfigError, match="training seed"):
        learning.schedule_for("ci", seed=-2)


def test_schedule_of_the_full_profile():
    sched = learning.schedule_for("full")
    assert (sched.epochs, sched.window, sched.num_layers) == (PROFILES["full"].epochs, 300, 2)
    assert (sched.batch_size, sched.lr, sched.hidden) == (2, 1e-3, 200)
    # every epoch at the full rate, to the end: the budget the study chose, not a plateau's
    assert sched.epochs == 12 and not sched.plateau_stop and sched.stop is None
    assert sched.lr_schedule == "constant"
    # the ci profile checks the pipeline on its own, older schedule
    assert learning.schedule_for("ci").batch_size == 5
    stop = learning.schedule_for("ci").stop
    assert (stop.patience, stop.min_improvement, stop.final_epochs) == (3, 0.1, 3)
    assert stop.final_lr_factor == 0.1


@pytest.mark.parametrize(
    ("change", "name"),
    [
        ({"epochs": 0}, "epochs"),
        ({"epochs": 3}, "epochs"),  # no room for the three final epochs
        ({"window": -5}, "window"),
        ({"windows_per_sequence": 1.5}, "windows_per_sequence"),
        ({"num_layers": 0}, "num_layers"),
        ({"hidden": True}, "hidden"),
        ({"batch_size": 0}, "batch_size"),
        ({"seed": -1}, "seed"),
        ({"anchored": 1}, "anchored"),
        ({"lr": 0.0}, "lr"),
        ({"lr": float("nan")}, "lr"),
        ({"input_noise": -0.1}, "input_noise"),
        ({"label_noise": "0.25"}, "label_noise"),
        ({"patience": 0}, "patience"),
        ({"min_improvement": 1.0}, "min_improvement"),
        ({"final_epochs": -1}, "final_epochs"),
        ({"final_lr_factor": 0.0}, "final_lr_factor"),
    ],
)
def test_schedule_refuses_bad_parameters_by_name(change, name):
    good = learning.schedule_for("ci")
    with pytest.raises(ConfigError, match=name):
        dataclasses.replace(good, **change)


def test_asking_whether_a_model_is_trained_creates_nothing(tmp_path, monkeypatch):
    monkeypatch.setattr(learning, "DATA_DIR", tmp_path)
    write_demos(tmp_path, "shaking", [0.8, 1.2])
    tiny = dataclasses.replace(PROFILES["ci"], epochs=4, window_s=2.0, num_layers=1)
    assert not learning.is_trained("shaking", "vfilc", tiny)
    assert not (tmp_path / "models").exists()
