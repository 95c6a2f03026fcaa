"""Tests of vfilc.learning.model: shapes, files, the numpy step, training, seeding and resuming."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from vfilc.core.config import LEARNED_JOINTS, ConfigError
from vfilc.learning.model import (
    DEFAULT_HIDDEN,
    DEFAULT_NUM_LAYERS,
    INPUT_NAMES,
    N_INPUTS,
    N_OUTPUTS,
    OUTPUT_NAMES,
    ModelFileError,
    Normalizer,
    VFILCNet,
    load_model,
    save_model,
)
from vfilc.learning.step import StepPredictor
from vfilc.learning.train import TrainingSchedule, train

SMALL = {"hidden": 16, "num_layers": 2}


def _net(seed: int = 0) -> VFILCNet:
    torch.manual_seed(seed)
    return VFILCNet(**SMALL).eval()


def _norms(seed: int = 0) -> tuple[Normalizer, Normalizer]:
    rng = np.random.default_rng(seed)
    in_norm = Normalizer().fit(rng.normal(size=(200, N_INPUTS)) * 3.0 + 1.0)
    out_norm = Normalizer().fit(rng.normal(size=(200, N_OUTPUTS)) * 0.5 - 2.0)
    return in_norm, out_norm


def _torch_predict(
    net: VFILCNet, in_norm: Normalizer, out_norm: Normalizer, x: np.ndarray
) -> np.ndarray:
    """Reference: the whole sequence through torch, physical units in and out."""
    with torch.no_grad():
        xt = torch.from_numpy(in_norm.transform(x)).to(next(net.parameters()).dtype)
        y, _ = net(xt.unsqueeze(0))
    return out_norm.inverse(y[0].double().numpy())


def _sine_data(n_seq: int = 4, T: int = 41, seed: int = 0) -> tuple[list, list]:
    """A learnable toy: sinusoids in every channel, predicting their next sample."""
    rng = np.random.default_rng(seed)
    xs, ys = [], []
    for k in range(n_seq):
        t = np.arange(T)[:, None] * 0.3
        ph_in = rng.uniform(0, 2 * np.pi, size=N_INPUTS)
        ph_out = rng.uniform(0, 2 * np.pi, size=N_OUTPUTS)
        x = np.sin(t + ph_in) + 0.1 * k
        x[:, 0] = 0.5 + 0.1 * k  # frequency label
        y = np.sin(t + ph_out)
        xs.append(x)
        ys.append(y)
    return xs, ys


# ----------------------------------------------------------------------------- names, shapes


def test_feature_names() -> None:
    assert len(INPUT_NAMES) == N_INPUTS == 22
    assert len(OUTPUT_NAMES) == N_OUTPUTS == 42
    assert INPUT_NAMES[0] == "f_label"
    assert INPUT_NAMES[1] == f"follower_{LEARNED_JOINTS[0]}_q"
    assert INPUT_NAMES[8] == f"follower_{LEARNED_JOINTS[0]}_dq"
    assert OUTPUT_NAMES[0] == f"leader_{LEARNED_JOINTS[0]}_q"
    assert OUTPUT_NAMES[21] == f"follower_{LEARNED_JOINTS[0]}_q"
    assert len(set(INPUT_NAMES)) == 22 and len(set(OUTPUT_NAMES)) == 42
    # the follower part of the output lines up with the input after the label
    assert OUTPUT_NAMES[21:] == INPUT_NAMES[1:]


def test_default_shapes() -> None:
    net = VFILCNet()
    assert net.hidden == DEFAULT_HIDDEN == 200
    assert net.num_layers == DEFAULT_NUM_LAYERS == 8
    assert net.lstm.input_size == 22 and net.lstm.hidden_size == 200
    assert net.fc.in_features == 200 and net.fc.out_features == 42
    y, (h, c) = net(torch.zeros(2, 3, 22))
    assert y.shape == (2, 3, 42)
    assert h.shape == c.shape == (8, 2, 200)


def test_small_shapes() -> None:
    y, _ = _net()(torch.zeros(1, 5, N_INPUTS))
    assert y.shape == (1, 5, N_OUTPUTS)


# ----------------------------------------------------------------------------- normaliser


def test_noise_floor_keeps_a_dithering_joint_from_dominating() -> None:
    rng = np.random.default_rng(2)
    moving = np.sin(np.linspace(0, 20, 2000)) * 0.3
    dither = rng.integers(-1, 2, size=2000) * 1.5e-3  # one encoder count either way
    data = np.stack([moving, dither], axis=1)
    plain = Normalizer().fit(data)
    floored = Normalizer().fit(data, floor=[0.01, 0.01])
    assert plain.std[1] < 2e-3 and floored.std[1] == 0.01
    assert floored.std[0] == pytest.approx(plain.std[0])
    # the dither's share of a unit-variance loss shrinks by (std / floor)^2
    assert np.var(floored.transform(data)[:, 1]) < 0.03
    for bad in ([0.01], [0.01, -1.0], [0.01, np.nan]):
        with pytest.raises(ConfigError, match="floor"):
            Normalizer().fit(data, floor=bad)


def test_model_floors_follow_the_feature_names() -> None:
    from vfilc.learning.model import INPUT_NAMES, OUTPUT_NAMES, STD_FLOOR, std_floors

    fin, fout = std_floors(INPUT_NAMES), std_floors(OUTPUT_NAMES)
    assert fin[0] == STD_FLOOR["label"] == 1.0  # the label is scaled in Hz
    assert fin[INPUT_NAMES.index("follower_j1_q")] == STD_FLOOR["q"]
    assert fout[OUTPUT_NAMES.index("leader_grip_dq")] == STD_FLOOR["dq"]
    assert fout[OUTPUT_NAMES.index("follower_j7_tau")] == STD_FLOOR["tau"]


def test_normalizer_roundtrip_and_floor() -> None:
    rng = np.random.default_rng(1)
    data = rng.normal(size=(3, 50, 4)) * [1.0, 10.0, 0.1, 0.0] + [0.0, 5.0, -1.0, 7.0]
    norm = Normalizer().fit(data)
    assert norm.std[3] == 1.0  # constant feature: centred only
    z = norm.transform(data)
    np.testing.assert_allclose(z[..., :3].reshape(-1, 3).mean(0), 0.0, atol=1e-12)
    np.testing.assert_allclose(z[..., :3].reshape(-1, 3).std(0), 1.0, atol=1e-12)
    np.testing.assert_allclose(norm.inverse(z), data, atol=1e-12)
    again = Normalizer.from_state_dict(norm.state_dict())
    np.testing.assert_array_equal(again.mean, norm.mean)
    np.testing.assert_array_equal(again.std, norm.std)
    with pytest.raises(ConfigError):
        norm.transform(np.zeros((2, 5)))
    with pytest.raises(RuntimeError):
        Normalizer().transform(np.zeros(3))


# ----------------------------------------------------------------------------- files


def test_save_load_roundtrip(tmp_path) -> None:
    net = _net()
    in_norm, out_norm = _norms()
    meta = {"task": "wiping", "vfil": True, "f0": np.float64(0.6), "freqs": np.array([0.4, 0.8])}
    path = save_model(tmp_path / "sub" / "m.pt", net, in_norm, out_norm, meta)
    assert path.exists()
    assert [p.name for p in path.parent.iterdir()] == ["m.pt"]  # no temp file left
    net2, in2, out2, meta2 = load_model(path)
    assert not net2.training
    assert net2.config == net.config
    x = np.random.default_rng(2).normal(size=(30, N_INPUTS))
    np.testing.assert_array_equal(
        _torch_predict(net, in_norm, out_norm, x), _torch_predict(net2, in2, out2, x)
    )
    for a, b in ((in_norm, in2), (out_norm, out2)):
        np.testing.assert_array_equal(a.mean, b.mean)
        np.testing.assert_array_equal(a.std, b.std)
    assert meta2 == {"task": "wiping", "vfil": True, "f0": 0.6, "freqs": [0.4, 0.8]}


def test_save_refuses_odd_meta(tmp_path) -> None:
    in_norm, out_norm = _norms()
    with pytest.raises(ConfigError, match="meta"):
        save_model(tmp_path / "m.pt", _net(), in_norm, out_norm, {"bad": object()})
    assert not (tmp_path / "m.pt").exists()


def test_load_missing_and_corrupt(tmp_path) -> None:
    missing = tmp_path / "nothere.pt"
    with pytest.raises(FileNotFoundError, match="nothere.pt"):
        load_model(missing)
    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes(b"this is not a model file")
    with pytest.raises(ModelFileError, match="corrupt.pt"):
        load_model(corrupt)
    foreign = tmp_path / "foreign.pt"
    torch.save({"weights": torch.zeros(3)}, foreign)
    with pytest.raises(ModelFileError, match="foreign.pt"):
        load_model(foreign)
    # a truncated real file
    in_norm, out_norm = _norms()
    good = save_model(tmp_path / "good.pt", _net(), in_norm, out_norm, {})
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(good.read_bytes()[:200])
    with pytest.raises(ModelFileError, match="truncated.pt"):
        load_model(truncated)


# ----------------------------------------------------------------------------- StepPredictor


def test_step_predictor_matches_torch() -> None:
    net = _net(3)
    in_norm, out_norm = _norms(3)
    x = np.random.default_rng(4).normal(size=(50, N_INPUTS)) * 3.0 + 1.0
    ref = _torch_predict(net, in_norm, out_norm, x)
    pred = StepPredictor(net, in_norm, out_norm)  # float32, as the model was trained
    got = np.stack([pred.step(xt) for xt in x])
    assert got.shape == (50, N_OUTPUTS)
    np.testing.assert_allclose(got, ref, rtol=1e-4, atol=1e-4)
    # in float64 against the same model in float64 the agreement is much tighter
    pred64 = StepPredictor(net, in_norm, out_norm, dtype=np.float64)
    got64 = np.stack([pred64.step(xt) for xt in x])
    ref64 = _torch_predict(net.double(), in_norm, out_norm, x)
    np.testing.assert_allclose(got64, ref64, rtol=1e-10, atol=1e-10)
    # reset starts a new trial
    pred.reset()
    np.testing.assert_array_equal(pred.step(x[0]), got[0])
    with pytest.raises(ConfigError, match="dtype"):
        StepPredictor(net, in_norm, out_norm, dtype=np.int32)


def test_step_predictor_batch_matches_torch() -> None:
    net = _net(5)
    in_norm, out_norm = _norms(5)
    rng = np.random.default_rng(6)
    xb = rng.normal(size=(3, 50, N_INPUTS)) * 2.0
    refs = [_torch_predict(net, in_norm, out_norm, xb[b]) for b in range(3)]
    pred = StepPredictor(net, in_norm, out_norm)
    pred.reset(batch=3)
    got = np.stack([pred.step_batch(xb[:, t]) for t in range(50)], axis=1)
    assert got.shape == (3, 50, N_OUTPUTS)
    for b in range(3):
        np.testing.assert_allclose(got[b], refs[b], rtol=1e-4, atol=1e-4)
    with pytest.raises(ConfigError):
        pred.step(xb[0, 0])  # batch state
    with pytest.raises(ConfigError):
        pred.step_batch(xb[:2, 0])  # wrong batch size
    pred.reset()
    with pytest.raises(ConfigError):
        pred.step(np.zeros(21))


def test_step_output_is_not_overwritten() -> None:
    pred = StepPredictor(_net(), *_norms())
    a = pred.step(np.ones(N_INPUTS))
    a_copy = a.copy()
    pred.step(np.zeros(N_INPUTS))
    np.testing.assert_array_equal(a, a_copy)


# ----------------------------------------------------------------------------- training


def _schedule(**fields) -> TrainingSchedule:
    """A schedule for the toy: ``SMALL``, and what ``train`` did before it took a schedule
    (lr 1e-4, batches of 20, whole episodes, no noise, no anchoring, no plateau rule), with
    ``fields`` over them."""
    base = {
        "epochs": 1,
        "window": None,
        "windows_per_sequence": None,
        "lr": 1e-4,
        "batch_size": 20,
        "anchored": False,
        "input_noise": 0.0,
        "label_noise": 0.0,
        "plateau_stop": False,
        **SMALL,
    }
    return TrainingSchedule(**{**base, **fields})


def test_training_reduces_loss() -> None:
    xs, ys = _sine_data()
    res = train(xs, ys, _schedule(epochs=40, lr=1e-2, batch_size=2), progress=False)
    assert len(res.losses) == 40
    assert res.losses[-1] < 0.3 * res.losses[0]
    assert not res.net.training
    # the teacher-forcing target is outputs[t+1]: check the reported loss definition
    x = torch.from_numpy(res.in_norm.transform(xs[0][:-1])).float()[None]
    with torch.no_grad():
        pred, _ = res.net(x)
    target = res.out_norm.transform(ys[0][1:])
    mse = float(np.mean((pred[0].double().numpy() - target) ** 2))
    assert mse < 0.3 * res.losses[0]


def test_training_windows_and_unequal_lengths() -> None:
    xs, ys = _sine_data(n_seq=3, T=30)
    xs[1], ys[1] = xs[1][:20], ys[1][:20]
    res = train(xs, ys, _schedule(epochs=3, lr=1e-2, batch_size=2), progress=False)
    assert len(res.losses) == 3 and all(np.isfinite(res.losses))
    res = train(xs, ys, _schedule(epochs=3, window=8, batch_size=4), progress=False)
    assert len(res.losses) == 3 and all(np.isfinite(res.losses))


def _weights(net: VFILCNet) -> dict[str, torch.Tensor]:
    return {k: v.detach().clone() for k, v in net.state_dict().items()}


def _assert_same(a: VFILCNet, b: VFILCNet) -> None:
    wa, wb = _weights(a), _weights(b)
    assert wa.keys() == wb.keys()
    for k in wa:
        assert torch.equal(wa[k], wb[k]), k


def test_same_seed_same_weights() -> None:
    xs, ys = _sine_data()
    kw = {"epochs": 3, "lr": 1e-3, "batch_size": 3, "window": 10}
    torch.manual_seed(123)
    before = torch.rand(1)
    torch.manual_seed(123)
    a = train(xs, ys, _schedule(seed=7, **kw), progress=False)
    after = torch.rand(1)
    assert torch.equal(before, after)  # the caller's torch RNG is left alone
    b = train(xs, ys, _schedule(seed=7, **kw), progress=False)
    _assert_same(a.net, b.net)
    assert a.losses == b.losses
    c = train(xs, ys, _schedule(seed=8, **kw), progress=False)
    assert not torch.equal(a.net.fc.weight, c.net.fc.weight)


def test_resume_equals_uninterrupted(tmp_path) -> None:
    xs, ys = _sine_data()
    kw = {"lr": 1e-3, "batch_size": 3, "window": 10, "seed": 2}
    straight = train(xs, ys, _schedule(epochs=6, **kw), progress=False)
    ckpt = tmp_path / "ckpt.pt"
    run = {"checkpoint_path": ckpt, "progress": False}
    first = train(xs, ys, _schedule(epochs=3, **kw), checkpoint_every=2, **run)
    assert ckpt.exists() and len(first.losses) == 3
    resumed = train(xs, ys, _schedule(epochs=6, **kw), checkpoint_every=2, **run)
    assert resumed.losses == straight.losses
    _assert_same(resumed.net, straight.net)
    # finished: asking again for 6 epochs returns the same without training
    again = train(xs, ys, _schedule(epochs=6, **kw), **run)
    assert again.losses == straight.losses
    _assert_same(again.net, straight.net)
    with pytest.raises(ConfigError, match="epochs"):
        train(xs, ys, _schedule(epochs=4, **kw), **run)
    # another configuration refuses the checkpoint unless told not to resume
    other = {**kw, "lr": 2e-3}
    with pytest.raises(ConfigError, match="checkpoint_path"):
        train(xs, ys, _schedule(epochs=6, **other), **run)
    fresh = train(xs, ys, _schedule(epochs=1, **other), resume=False, **run)
    assert len(fresh.losses) == 1


def _interrupt_at_epoch(monkeypatch, epoch: int):
    """Make training raise KeyboardInterrupt when it draws epoch ``epoch``'s windows, as a
    killed run would; returns the real window drawer, to put back with monkeypatch."""
    import vfilc.learning.train as train_mod

    real = train_mod._epoch_batches

    def dies(lengths, window, batch_size, seed, e, *rest):
        if e == epoch:
            raise KeyboardInterrupt
        return real(lengths, window, batch_size, seed, e, *rest)

    monkeypatch.setattr(train_mod, "_epoch_batches", dies)
    return real


def test_resume_after_real_interruption(tmp_path, monkeypatch) -> None:
    """A run killed mid-way resumes from its last periodic checkpoint and ends identically."""
    xs, ys = _sine_data()
    schedule = _schedule(epochs=6, lr=1e-3, batch_size=3, window=10, seed=4)
    straight = train(xs, ys, schedule, progress=False)
    ckpt = tmp_path / "ckpt.pt"
    run = {"checkpoint_path": ckpt, "checkpoint_every": 2, "progress": False}
    real = _interrupt_at_epoch(monkeypatch, 3)
    with pytest.raises(KeyboardInterrupt):
        train(xs, ys, schedule, **run)
    monkeypatch.setattr("vfilc.learning.train._epoch_batches", real)
    assert torch.load(ckpt, weights_only=True)["epoch"] == 2  # epoch 3 was lost
    resumed = train(xs, ys, schedule, **run)
    assert resumed.losses == straight.losses
    _assert_same(resumed.net, straight.net)


def test_corrupt_checkpoint_names_file(tmp_path) -> None:
    xs, ys = _sine_data(n_seq=2, T=12)
    ckpt = tmp_path / "broken_ckpt.pt"
    ckpt.write_bytes(b"garbage")
    with pytest.raises(ModelFileError, match="broken_ckpt.pt"):
        train(xs, ys, _schedule(), checkpoint_path=ckpt, progress=False)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"epochs": 0}, "epochs"),
        ({"epochs": 2.5}, "epochs"),
        ({"epochs": True}, "epochs"),
        ({"batch_size": 0}, "batch_size"),
        ({"lr": 0.0}, "lr"),
        ({"lr": float("nan")}, "lr"),
        ({"lr": float("inf")}, "lr"),
        ({"lr": "0.1"}, "lr"),
        ({"seed": -1}, "seed"),
        ({"window": 0}, "window"),
        ({"window": 1000}, "window"),
        ({"hidden": 0}, "hidden"),
        ({"num_layers": 0}, "num_layers"),
        ({"checkpoint_every": 0}, "checkpoint_every"),
    ],
)
def test_bad_arguments(kwargs: dict, name: str) -> None:
    """A bad value is refused by name: by the schedule (its own values) or by train (what
    only the data or the run decide: a window longer than the episodes, checkpoint_every)."""
    xs, ys = _sine_data(n_seq=2, T=12)
    run = {k: v for k, v in kwargs.items() if k == "checkpoint_every"}
    fields = {k: v for k, v in kwargs.items() if k not in run}
    with pytest.raises(ConfigError, match=name):
        train(xs, ys, _schedule(**fields), progress=False, **run)


def test_train_refuses_what_is_not_a_schedule() -> None:
    xs, ys = _sine_data(n_seq=2, T=12)
    with pytest.raises(ConfigError, match="schedule must be a TrainingSchedule, got dict"):
        train(xs, ys, {"epochs": 1, **SMALL}, progress=False)
    for bad in ({"progress": "yes"}, {"resume": 1}):
        with pytest.raises(ConfigError, match=next(iter(bad))):
            train(xs, ys, _schedule(), **{"progress": False, **bad})


def test_bad_sequences() -> None:
    xs, ys = _sine_data(n_seq=2, T=12)
    schedule = _schedule()
    with pytest.raises(ConfigError, match=r"sequences_in\[1\]"):
        train([xs[0], xs[1][:, :21]], ys, schedule, progress=False)
    with pytest.raises(ConfigError, match=r"sequences_out\[0\]"):
        train(xs, [ys[0][:, :41], ys[1]], schedule, progress=False)
    with pytest.raises(ConfigError, match="sequences_in"):
        train([], ys, schedule, progress=False)
    with pytest.raises(ConfigError, match="sequences_in"):
        train(xs[:1], ys, schedule, progress=False)
    with pytest.raises(ConfigError, match=r"sequences_in\[0\]"):
        train([xs[0][:5], xs[1]], ys, schedule, progress=False)
    bad = xs[0].copy()
    bad[3, 4] = np.nan
    with pytest.raises(ConfigError, match=r"sequences_in\[0\]"):
        train([bad, xs[1]], ys, schedule, progress=False)


def test_windows_per_sequence_sets_the_epoch_size():
    from vfilc.learning.train import _epoch_batches

    full = _epoch_batches([100, 300], 10, 4, 0, 0)
    one = _epoch_batches([100, 300], 10, 4, 0, 0, per_sequence=1)
    assert sum(len(b) for b in full) == 10 + 30
    assert sum(len(b) for b in one) == 2
    assert sorted(k for b in one for k, _, _ in b) == [0, 1]
    anchored = _epoch_batches([100, 300], 10, 4, 0, 3, per_sequence=2, anchored=True)
    starts = sorted((k, s) for b in anchored for k, s, _ in b)
    assert (0, 0) in starts and (1, 0) in starts and len(starts) == 4
    with pytest.raises(ConfigError, match="windows_per_sequence"):
        train([np.zeros((20, 22))], [np.zeros((20, 42))], _schedule(windows_per_sequence=2))


def test_input_noise_is_seeded_and_changes_training() -> None:
    xs, ys = _sine_data()
    kw = {"epochs": 2, "lr": 1e-3, "batch_size": 3, "window": 10, "seed": 3}
    each = {"anchored": True, "windows_per_sequence": 2, **kw}
    a = train(xs, ys, _schedule(input_noise=0.2, **each), progress=False)
    b = train(xs, ys, _schedule(input_noise=0.2, **each), progress=False)
    c = train(xs, ys, _schedule(**each), progress=False)
    assert a.losses == b.losses and a.losses != c.losses
    with pytest.raises(ConfigError, match="input_noise"):
        _schedule(input_noise=-1.0, **kw)


def test_label_noise_shifts_whole_windows_and_is_seeded(monkeypatch) -> None:
    import vfilc.learning.model as model_mod

    xs, ys = _sine_data()
    seen: list[torch.Tensor] = []
    forward = model_mod.VFILCNet.forward

    def spy(self, x, state=None):
        seen.append(x.detach().clone())
        return forward(self, x, state)

    kw = {"epochs": 1, "lr": 1e-3, "batch_size": 3, "window": 10, "seed": 3}
    monkeypatch.setattr(model_mod.VFILCNet, "forward", spy)
    a = train(xs, ys, _schedule(label_noise=0.3, windows_per_sequence=2, **kw), progress=False)
    labels = torch.cat([x[..., 0] for x in seen])
    seen.clear()
    plain = train(xs, ys, _schedule(windows_per_sequence=2, **kw), progress=False)
    clean = torch.cat([x[..., 0] for x in seen])
    monkeypatch.undo()
    # each window's label is shifted by one draw, constant along the window
    shift = labels - clean
    assert torch.allclose(shift, shift[:, :1].expand_as(shift), atol=1e-6)
    assert shift[:, 0].std() > 0.05 and not torch.allclose(shift, torch.zeros_like(shift))
    b = train(xs, ys, _schedule(label_noise=0.3, windows_per_sequence=2, **kw), progress=False)
    assert a.losses == b.losses and a.losses != plain.losses
    with pytest.raises(ConfigError, match="label_noise"):
        _schedule(label_noise=-0.1, **kw)


# ----------------------------------------------------------------------------- plateau stop

#: a loss curve that levels off: block means of two epochs (newer vs older) are 0.55 vs 0.9
#: after 4 epochs, 0.475 vs 0.7, 0.445 vs 0.55, then 0.435 vs 0.475 after 7, the first block
#: that is not 10 % lower (0.435 > 0.9 * 0.475 = 0.4275)
LEVELLING = [1.0, 0.8, 0.6, 0.5, 0.45, 0.44, 0.43, 0.42, 0.41]


def test_plateau_rule_on_a_hand_computed_sequence() -> None:
    from vfilc.learning.train import PlateauStop

    rule = PlateauStop(patience=2, min_improvement=0.1)
    assert [rule.levelled_off(LEVELLING[:n]) for n in range(1, 8)] == [False] * 6 + [True]
    assert PlateauStop(2, 0.1, min_epochs=8).levelled_off(LEVELLING[:7]) is False
    assert PlateauStop(2, 0.1, min_epochs=8).levelled_off(LEVELLING[:8]) is True
    assert not any(PlateauStop(2, 0.0).levelled_off(LEVELLING[:n]) for n in range(10))
    assert PlateauStop(1, 0.0).levelled_off([1.0, 0.5, 0.6])  # a rise levels off at once
    assert not PlateauStop(3, 0.5).levelled_off(LEVELLING[:5])  # needs 2 * patience epochs


def test_plateau_plan_turns_to_the_lower_rate_then_stops() -> None:
    from vfilc.learning.train import PlateauStop

    rule = PlateauStop(patience=2, min_improvement=0.1, final_epochs=2, final_lr_factor=0.25)
    assert rule.turn(LEVELLING, epochs=20) == 7
    plan = [rule.lr_scale(LEVELLING[:e], 20) for e in range(10)]
    assert plan == [1.0] * 7 + [0.25, 0.25, None]  # epochs 8 and 9 at a quarter, then stop
    # the cap: no levelling off within 20 - 2 epochs of a steadily falling loss, so the
    # lower rate starts at 18 and the run ends at the cap
    falling = [0.5**k for k in range(20)]
    assert rule.turn(falling, 20) == 18
    assert [rule.lr_scale(falling[:e], 20) for e in (17, 18, 19, 20)] == [1.0, 0.25, 0.25, None]
    # without final epochs the plan stops where the loss levels off, or at the cap
    plain = PlateauStop(patience=2, min_improvement=0.1)
    assert [plain.lr_scale(LEVELLING[:e], 20) for e in (6, 7)] == [1.0, None]
    assert plain.lr_scale(falling[:12], 12) is None


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"patience": 0, "min_improvement": 0.1}, "patience"),
        ({"patience": 2.0, "min_improvement": 0.1}, "patience"),
        ({"patience": 2, "min_improvement": -0.1}, "min_improvement"),
        ({"patience": 2, "min_improvement": 1.0}, "min_improvement"),
        ({"patience": 2, "min_improvement": float("nan")}, "min_improvement"),
        ({"patience": 2, "min_improvement": "5%"}, "min_improvement"),
        ({"patience": 2, "min_improvement": 0.1, "final_epochs": -1}, "final_epochs"),
        ({"patience": 2, "min_improvement": 0.1, "final_epochs": 1.5}, "final_epochs"),
        ({"patience": 2, "min_improvement": 0.1, "final_lr_factor": 0.0}, "final_lr_factor"),
        ({"patience": 2, "min_improvement": 0.1, "final_lr_factor": 1.5}, "final_lr_factor"),
        ({"patience": 2, "min_improvement": 0.1, "final_lr_factor": math.inf}, "final_lr_factor"),
        ({"patience": 2, "min_improvement": 0.1, "min_epochs": -1}, "min_epochs"),
        ({"patience": 2, "min_improvement": 0.1, "min_epochs": True}, "min_epochs"),
    ],
)
def test_plateau_rule_refuses_bad_parameters(kwargs: dict, name: str) -> None:
    from vfilc.learning.train import PlateauStop

    with pytest.raises(ConfigError, match=name):
        PlateauStop(**kwargs)


def _plateau(**stop: float) -> dict:
    """Schedule fields of the toy with the plateau rule (patience 2, 20 %, no final epochs
    unless given).  On this toy the loss levels off after 8 epochs: the rule decides, not
    the 2 * patience = 4 epochs it needs before it can judge at all."""
    rule = {"patience": 2, "min_improvement": 0.2, "final_epochs": 0, "final_lr_factor": 0.1}
    toy = {"lr": 1e-2, "batch_size": 2, "window": 10, "seed": 5, "plateau_stop": True}
    return {**toy, **rule, **stop}


def test_plateau_stop_ends_training_where_the_rule_says() -> None:
    xs, ys = _sine_data()
    kw = _plateau(final_epochs=2, final_lr_factor=0.1)
    schedule = _schedule(epochs=60, **kw)
    res = train(xs, ys, schedule, progress=False)
    turn = len(res.losses) - 2
    assert 4 < turn < 58 and res.losses[-1] < 0.5 * res.losses[0]
    rule = schedule.stop
    assert rule.levelled_off(res.losses[:turn])
    assert not any(rule.levelled_off(res.losses[:n]) for n in range(turn))
    assert res.lr_scales == [1.0] * turn + [0.1, 0.1]
    # the same epochs without the rule: the same losses up to the turn, then other ones
    free = train(
        xs, ys, _schedule(epochs=turn + 2, **{**kw, "plateau_stop": False}), progress=False
    )
    assert free.losses[:turn] == res.losses[:turn] and free.losses[turn:] != res.losses[turn:]
    assert free.lr_scales == [1.0] * (turn + 2)
    with pytest.raises(ConfigError, match="epochs"):
        _schedule(epochs=2, **kw)  # no room for the two final epochs
    with pytest.raises(ConfigError, match="schedule"):
        train(xs, ys, {"epochs": 6, **kw}, progress=False)


@pytest.mark.parametrize("dies", [-1, 1], ids=["before the turn", "after the turn"])
def test_plateau_stop_resumes_to_the_same_epoch_and_weights(tmp_path, monkeypatch, dies) -> None:
    xs, ys = _sine_data()
    kw = _plateau(final_epochs=2)
    schedule = _schedule(epochs=60, **kw)
    straight = train(xs, ys, schedule, progress=False)
    turn = len(straight.losses) - 2
    ckpt = tmp_path / "ckpt.pt"
    run = {"checkpoint_path": ckpt, "progress": False}
    real = _interrupt_at_epoch(monkeypatch, turn + dies)
    with pytest.raises(KeyboardInterrupt):
        train(xs, ys, schedule, checkpoint_every=1, **run)
    monkeypatch.setattr("vfilc.learning.train._epoch_batches", real)
    assert torch.load(ckpt, weights_only=True)["epoch"] == turn + dies
    resumed = train(xs, ys, schedule, checkpoint_every=1, **run)
    assert resumed.losses == straight.losses and resumed.lr_scales == straight.lr_scales
    _assert_same(resumed.net, straight.net)
    assert torch.load(ckpt, weights_only=True)["epoch"] == turn + 2  # saved where it stopped
    # a finished run is returned as it is, also under a larger cap
    again = train(xs, ys, _schedule(epochs=80, **kw), **run)
    assert again.losses == straight.losses
    _assert_same(again.net, straight.net)
    # a plan that differs on the epochs already run is refused, naming what to change
    with pytest.raises(ConfigError, match="stop"):
        train(xs, ys, _schedule(epochs=60, **{**kw, "plateau_stop": False}), **run)
    with pytest.raises(ConfigError, match="stop"):
        train(xs, ys, _schedule(epochs=60, **_plateau(final_epochs=1)), **run)


def test_plateau_stop_at_the_cap_refuses_a_larger_cap(tmp_path) -> None:
    xs, ys = _sine_data()
    kw = _plateau(final_epochs=2)
    run = {"checkpoint_path": tmp_path / "ckpt.pt", "progress": False}
    capped = train(xs, ys, _schedule(epochs=6, **kw), **run)  # turns at 4, by the cap
    assert capped.lr_scales == [1.0] * 4 + [0.1, 0.1]
    with pytest.raises(ConfigError, match="epochs=8"):
        train(xs, ys, _schedule(epochs=8, **kw), **run)


def test_cosine_schedule_runs_the_rates_of_half_a_cosine() -> None:
    xs, ys = _sine_data()
    toy = {"lr": 1e-2, "batch_size": 2, "window": 10, "seed": 5, "lr_schedule": "cosine"}
    res = train(xs, ys, _schedule(epochs=4, **toy), progress=False)
    # by hand: (1 + cos(pi e / 4)) / 2 for e = 0..3
    assert res.lr_scales == pytest.approx([1.0, 0.8535533905932737, 0.5, 0.14644660940672627])
    assert len(res.losses) == 4
    # the same first epoch as a constant rate, then other weights
    const = train(xs, ys, _schedule(epochs=4, **{**toy, "lr_schedule": "constant"}), progress=False)
    assert const.losses[0] == res.losses[0] and const.losses[1:] != res.losses[1:]
    with pytest.raises(ConfigError, match="plateau_stop"):
        _schedule(epochs=4, **{**toy, "plateau_stop": True})
    with pytest.raises(ConfigError, match="lr_schedule"):
        _schedule(epochs=4, **{**toy, "lr_schedule": "linear"})


def test_cosine_schedule_resumes_bit_for_bit_and_refuses_another_length(
    tmp_path, monkeypatch
) -> None:
    xs, ys = _sine_data()
    toy = {"lr": 1e-2, "batch_size": 2, "window": 10, "seed": 5, "lr_schedule": "cosine"}
    schedule = _schedule(epochs=6, **toy)
    straight = train(xs, ys, schedule, progress=False)
    ckpt = tmp_path / "ckpt.pt"
    run = {"checkpoint_path": ckpt, "progress": False}
    real = _interrupt_at_epoch(monkeypatch, 3)
    with pytest.raises(KeyboardInterrupt):
        train(xs, ys, schedule, checkpoint_every=1, **run)
    monkeypatch.setattr("vfilc.learning.train._epoch_batches", real)
    assert torch.load(ckpt, weights_only=True)["epoch"] == 3
    resumed = train(xs, ys, schedule, checkpoint_every=1, **run)
    assert resumed.losses == straight.losses and resumed.lr_scales == straight.lr_scales
    _assert_same(resumed.net, straight.net)
    # 8 epochs would have run the first three at other rates: refused, not spliced
    shorter = tmp_path / "short.pt"
    train(xs, ys, _schedule(epochs=3, **toy), checkpoint_path=shorter, progress=False)
    with pytest.raises(ConfigError, match="lr_schedule='cosine'"):
        train(xs, ys, _schedule(epochs=8, **toy), checkpoint_path=shorter, progress=False)
    # a constant-rate checkpoint is another configuration
    with pytest.raises(ConfigError, match="another configuration"):
        train(xs, ys, _schedule(epochs=6, **{**toy, "lr_schedule": "constant"}), **run)


def test_on_epoch_sees_every_epoch_and_each_equals_a_shorter_training() -> None:
    """The budget study's snapshots: after epoch e the weights are those of an e-epoch
    training (a constant rate plans no epoch by the total), and keeping them changes
    nothing in the run itself."""
    xs, ys = _sine_data()
    kw = {"lr": 1e-3, "batch_size": 3, "window": 10, "seed": 5}
    seen: dict[int, dict] = {}

    def keep(epoch, net, in_norm, out_norm) -> None:
        assert net.training  # called mid-training, not on the returned net
        seen[epoch] = _weights(net)

    full = train(xs, ys, _schedule(epochs=4, **kw), progress=False, on_epoch=keep)
    assert sorted(seen) == [1, 2, 3, 4]
    _assert_same(full.net, train(xs, ys, _schedule(epochs=4, **kw), progress=False).net)
    two = train(xs, ys, _schedule(epochs=2, **kw), progress=False)
    assert all(torch.equal(seen[2][k], v) for k, v in _weights(two.net).items())
    assert not torch.equal(seen[2]["fc.weight"], seen[4]["fc.weight"])


def test_on_epoch_must_be_callable() -> None:
    xs, ys = _sine_data()
    with pytest.raises(ConfigError, match="on_epoch must be callable"):
        train(xs, ys, _schedule(), progress=False, on_epoch=3)
