"""The learning chapter's training-budget study: which models it keeps, which demonstrations
it holds out, what it runs, and how its page reads the curves."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
import torch

from vfilc.book.budget import (
    budget_caption,
    budget_lines,
    budget_points,
    budget_rises,
    loss_title,
    trainings_caption,
    trainings_lines,
)
from vfilc.core.config import (
    EXTRAPOLATION_GRIDS,
    HELD_OUT_SEED0,
    TASKS,
    ConfigError,
)
from vfilc.learning.model import Normalizer, VFILCNet, save_model
from vfilc.learning.train import TrainingSchedule
from vfilc.learning.training import (
    SNAPSHOTS,
    model_snapshots,
    schedule_for,
    snapshot_epochs,
    teacher_forced_loss,
)
from vfilc.runs import demos
from vfilc.runs.budget import budget_losses, budget_specs


def TERM(kind: str) -> str:  # noqa: N802 - reads as the MyST role it writes
    return "{term}`" + kind + "`"


def _schedule(epochs: int, **more) -> TrainingSchedule:
    return TrainingSchedule(epochs=epochs, window=None, windows_per_sequence=None, hidden=8,
                            num_layers=1, plateau_stop=False, **more)  # fmt: skip


def test_snapshot_epochs_are_the_quarters_rounded_up() -> None:
    assert snapshot_epochs(_schedule(12)) == (3, 6, 9, 12)
    assert snapshot_epochs(_schedule(10)) == (3, 5, 8, 10)
    assert snapshot_epochs(_schedule(2)) == (1, 2)
    assert snapshot_epochs(schedule_for("full"))[-1] == schedule_for("full").epochs
    with pytest.raises(ConfigError, match="must be a TrainingSchedule"):
        snapshot_epochs(12)


def test_held_out_plan_is_one_per_setting_by_operators_no_training_demo_has() -> None:
    for task in TASKS:
        plan = demos.demo_plan(task, "ci")
        held = demos.demo_plan(task, "ci", held_out=True)
        spec = TASKS[task]
        assert len(held) == len(spec.demo_conditions) * len(spec.demo_freqs)
        assert {d.seed for d in held}.isdisjoint({d.seed for d in plan})
        assert min(d.seed for d in held) == HELD_OUT_SEED0
        assert all(d.demo_id.endswith("_h0") for d in held)
        assert {(d.condition, d.frequency) for d in held} == {
            (d.condition, d.frequency) for d in plan
        }
    with pytest.raises(ConfigError, match="held_out must be True or False"):
        demos.demo_plan("wiping", "ci", held_out="yes")
    assert demos.held_out_dir("/x").as_posix() == "/x/held_out"


def _save(path, seed: int, epochs_run: int, training_seed: int | None = 0) -> None:
    torch.manual_seed(seed)
    net = VFILCNet(hidden=8, num_layers=1)
    rng = np.random.default_rng(seed)
    in_norm = Normalizer().fit(rng.normal(size=(50, 22)))
    out_norm = Normalizer().fit(rng.normal(size=(50, 42)))
    meta = {"epochs_run": epochs_run}
    if training_seed is not None:
        meta["schedule_seed"] = training_seed
    save_model(path, net, in_norm, out_norm, meta)


def _model_with_snapshots(tmp_path, kept=(1, 2, 3), epochs_run=4, training_seed=0):
    tmp_path.mkdir(exist_ok=True)
    weights = tmp_path / "model.pt"
    _save(weights, 0, epochs_run, training_seed)
    (tmp_path / SNAPSHOTS).mkdir()
    for e in kept:
        _save(tmp_path / SNAPSHOTS / f"e{e}.pt", e, e, training_seed)
    return weights


def test_model_snapshots_lists_the_kept_budgets_and_the_model_last(tmp_path) -> None:
    weights = _model_with_snapshots(tmp_path, kept=(1, 2, 3, 4), epochs_run=4)
    snaps = model_snapshots(weights)
    assert list(snaps) == [1, 2, 3, 4]
    assert snaps[4] == weights  # the model itself stands for its own epochs
    other = tmp_path / "other"
    other.mkdir()
    _save(other / "model.pt", 0, 4)
    with pytest.raises(FileNotFoundError, match="snapshots is missing"):
        model_snapshots(other / "model.pt")


def test_teacher_forced_loss_is_the_next_step_mse_with_the_models_normalisers(tmp_path) -> None:
    from vfilc.learning.model import load_model

    weights = tmp_path / "model.pt"
    _save(weights, 3, 1)
    rng = np.random.default_rng(1)
    ins = [rng.normal(size=(12, 22)), rng.normal(size=(12, 22)), rng.normal(size=(7, 22))]
    outs = [rng.normal(size=(len(a), 42)) for a in ins]
    net, in_norm, out_norm, _ = load_model(weights)
    errs = []
    with torch.no_grad():
        for a, b in zip(ins, outs, strict=True):
            pred, _ = net(torch.from_numpy(in_norm.transform(a[:-1])).float()[None])
            errs.append((pred[0].double().numpy() - out_norm.transform(b[1:])) ** 2)
    expected = float(np.concatenate([e.ravel() for e in errs]).mean())
    assert teacher_forced_loss(weights, ins, outs) == pytest.approx(expected, rel=1e-6)
    with pytest.raises(ConfigError, match="same number"):
        teacher_forced_loss(weights, ins, outs[:2])


def test_budget_specs_run_every_budget_at_every_point_with_one_seed(tmp_path) -> None:
    weights = _model_with_snapshots(tmp_path)
    specs = budget_specs("wiping", "ci", weights)
    grid = EXTRAPOLATION_GRIDS["ci"]["wiping"]
    conds = TASKS["wiping"].conditions
    assert len(specs) == len(conds) * len(grid) * 4
    assert {s.method for s in specs} == {"vfilc"}
    assert {(s.n_iterations, s.max_retries, s.gain_set) for s in specs} == {(1, 0, "basic")}
    by_point: dict = {}
    for s in specs:
        by_point.setdefault((s.condition, s.f_cmd), []).append(s)
    assert len(by_point) == len(conds) * len(grid)
    for group in by_point.values():
        assert len({s.seed for s in group}) == 1  # the budgets meet the same seed
        assert len({s.model_path for s in group}) == 4
    assert len({g[0].seed for g in by_point.values()}) == len(by_point)
    with pytest.raises(ConfigError, match="seed"):
        budget_specs("wiping", "ci", weights, seed=-1)
    with pytest.raises(ConfigError, match="profile"):
        budget_specs("wiping", "fast", weights)
    with pytest.raises(ConfigError, match="method"):
        budget_losses("wiping", "lstm", weights)


def test_budget_specs_meet_every_training_with_the_same_seeds(tmp_path) -> None:
    first = _model_with_snapshots(tmp_path / "t0", training_seed=0)
    second = _model_with_snapshots(tmp_path / "t1", training_seed=1)
    one = budget_specs("wiping", "ci", first)
    both = budget_specs("wiping", "ci", [first, second])
    assert len(both) == 2 * len(one)
    by_point: dict = {}
    for s in both:
        by_point.setdefault((s.condition, s.f_cmd), []).append(s)
    for group in by_point.values():
        assert len({s.seed for s in group}) == 1  # trainings and budgets meet one seed
        assert len({s.model_path for s in group}) == 8
    assert {s.seed for s in one} == {s.seed for s in both}
    with pytest.raises(ConfigError, match="one model twice"):
        budget_specs("wiping", "ci", [first, first])
    with pytest.raises(ConfigError, match="at least one"):
        budget_specs("wiping", "ci", [])
    same = _model_with_snapshots(tmp_path / "t0b", training_seed=0)
    with pytest.raises(ConfigError, match=r"different seeds, got seeds \[0, 0\]"):
        budget_specs("wiping", "ci", [first, same])
    bare = tmp_path / "bare"
    bare.mkdir()
    _save(bare / "model.pt", 0, 4, training_seed=None)
    with pytest.raises(ConfigError, match="records no training seed"):
        budget_specs("wiping", "ci", bare / "model.pt")


def _table(rows, training_seed: int = 0) -> pd.DataFrame:
    cols = ["epochs", "condition", "f_cmd", "f_res", "failure"]
    d = pd.DataFrame(rows, columns=cols)
    return d.assign(iteration=1, attempt=0, success=d["failure"] == "",
                    training_seed=training_seed)  # fmt: skip


def test_budget_rises_reads_each_curve_up_to_its_first_failure() -> None:
    nan = math.nan
    table = _table([
        # 4 epochs, h10cm: rises 0.3 -> 0.6 -> 1.0, fails at 1.4, a slow wipe past it
        (4, "h10cm", 0.3, 0.31, ""), (4, "h10cm", 0.6, 0.58, ""), (4, "h10cm", 1.0, 0.95, ""),
        (4, "h10cm", 1.4, nan, "speed_limit"), (4, "h10cm", 2.0, 0.5, ""),
        # 2 epochs, h10cm: falls at 1.0 (0.60 after 0.62), no failure
        (2, "h10cm", 0.3, 0.33, ""), (2, "h10cm", 0.6, 0.62, ""), (2, "h10cm", 1.0, 0.60, ""),
        (2, "h10cm", 1.4, 0.9, ""), (2, "h10cm", 2.0, 1.1, ""),
        # 4 epochs, h15cm: fails at its first command
        (4, "h15cm", 0.3, nan, "no_round_trip_15s"), (4, "h15cm", 0.6, 0.6, ""),
        (4, "h15cm", 1.0, 0.9, ""), (4, "h15cm", 1.4, 1.2, ""), (4, "h15cm", 2.0, 1.3, ""),
    ])  # fmt: skip
    points = budget_points({"wiping": table})
    r = budget_rises(points).set_index(["condition", "epochs"])
    # judged from the slowest demonstration (0.4 Hz) up: 0.6 and 1.0 Hz before the failure
    a = r.loc[("h10cm", 4)]
    assert a.rises and a.first_failure == 1.4 and a.failure_kind == "speed_limit"
    assert a.before == 2 and math.isnan(a.falls_at) and a.below_band == ""
    assert (a.peak, a.peak_at) == (0.95, 1.0)
    b = r.loc[("h10cm", 2)]
    assert not b.rises and b.falls_at == 1.0 and math.isnan(b.first_failure)
    assert (b.peak, b.peak_at) == (1.1, 2.0)
    # a failure below the band is listed on its own; the curve above it rises
    c = r.loc[("h15cm", 4)]
    assert c.rises and c.before == 4 and math.isnan(c.first_failure)
    assert c.below_band == "0.3 Hz no_round_trip_15s"

    losses = {"wiping": pd.DataFrame({"training_seed": 0, "epochs": [2, 4],
                                      "held_out": [0.02, 0.015],
                                      "training": [0.01, 0.008]})}  # fmt: skip
    text = budget_lines(budget_rises(points), losses)
    assert text.startswith("- **wiping, training seed 0 (the model the chapters run)**: ")
    assert "0.0200 after 2 epochs to 0.0150 after 4" in text
    assert "it fell by 25 % (on the training demonstrations it fell by 20 %)" in text
    assert "rises from the slowest demonstration (0.4 Hz) up to its first failure" in text
    assert "0 of 1 after 2 epochs (h10cm falls at 1 Hz), 2 of 2 after 4 epochs." in text
    # each failure kind in the prose links to its glossary entry; the table keeps the code
    assert (
        f"Failures below 0.4 Hz: h15cm after 4 epochs: 0.3 Hz {TERM('no_round_trip_15s')}." in text
    )
    assert (
        "The fastest motion of the 4-epoch model: h10cm 0.95 Hz at a 1 Hz command, first "
        f"failure from 0.4 Hz up at 1.4 Hz ({TERM('speed_limit')}); h15cm 1.30 Hz at a 2 Hz "
        "command, no failure from 0.4 Hz up." in text
    )
    cap = budget_caption(points, {"wiping": 6})
    assert "after 2 and 4 epochs" in cap and "(5 commands per curve)" in cap
    assert "operators no model saw (wiping 6)" in cap
    # only a task whose losses are measured on part of each demonstration says which part
    assert "first resampling offset: filled" in cap and loss_title("wiping") == "wiping"
    cut = TASKS["shaking"].extra["max_demo_s"]
    cap = budget_caption(points, {"wiping": 6, "shaking": 3})
    assert f"first resampling offset (shaking's first {cut:g} s): filled" in cap
    assert loss_title("shaking") == f"shaking (first {cut:g} s of each demo)"
    with pytest.raises(ConfigError):
        loss_title("cooking")

    # a curve that fails everywhere says so, not "fails first at"
    dead = _table([(1, "h10cm", f, math.nan, "grasp_lost") for f in (0.3, 0.6, 1.0)])
    r1 = budget_rises(budget_points({"wiping": dead}))
    t1 = budget_lines(r1, {"wiping": losses["wiping"].iloc[:1]})
    assert "0 of 1 after 1 epochs (h10cm fails at every command)" in t1
    assert "model: h10cm fails at every command." in t1


def test_budget_points_refuse_a_table_without_budgets() -> None:
    with pytest.raises(ConfigError, match="lacks"):
        budget_points({"wiping": pd.DataFrame({"f_cmd": [1.0]})})
    with pytest.raises(ConfigError, match="unknown task|task"):
        budget_points({"sweeping": _table([(1, "h10cm", 1.0, 1.0, "")])})


def test_trainings_lines_compare_the_trainings_at_the_largest_budget() -> None:
    nan = math.nan
    seed0 = _table([
        (4, "h10cm", 0.6, 0.6, ""), (4, "h10cm", 1.0, 0.9, ""), (4, "h10cm", 1.4, 1.1, ""),
        (4, "h15cm", 0.6, 0.6, ""), (4, "h15cm", 1.0, 0.9, ""),
        (4, "h15cm", 1.4, nan, "speed_limit"),
        (2, "h10cm", 0.6, 0.6, ""), (2, "h10cm", 1.0, 0.5, ""), (2, "h10cm", 1.4, 0.4, ""),
    ], training_seed=0)  # fmt: skip
    seed1 = _table([
        (4, "h10cm", 0.6, 0.6, ""), (4, "h10cm", 1.0, 0.7, ""), (4, "h10cm", 1.4, 0.65, ""),
        (4, "h15cm", 0.6, 0.62, ""), (4, "h15cm", 1.0, 0.95, ""), (4, "h15cm", 1.4, 1.2, ""),
    ], training_seed=1)  # fmt: skip
    points = budget_points({"wiping": pd.concat([seed0, seed1])})
    rises = budget_rises(points)
    assert set(rises["training_seed"]) == {0, 1}
    text = trainings_lines(rises)
    # only the largest budget (4 epochs) is compared
    assert text.startswith("- **wiping** after 4 epochs, training seeds 0, 1: ")
    assert (
        "h10cm: seed 0 rises, fastest 1.10 Hz at a 1.4 Hz command, no failure from 0.4 Hz up; "
        "seed 1 falls at 1.4 Hz, fastest 0.70 Hz at a 1 Hz command, no failure from 0.4 Hz "
        "up." in text
    )
    assert (
        "h15cm: seed 0 rises, fastest 0.90 Hz at a 1 Hz command, first failure from 0.4 Hz up "
        f"at 1.4 Hz ({TERM('speed_limit')}); seed 1 rises, fastest 1.20 Hz at a 1.4 Hz command"
        in text
    )
    assert text.endswith(
        "At the largest budget the trainings agree on whether the curve rises on 1 of 2 "
        "conditions, and on its first failure from the slowest demonstration up (the command, "
        "or that there is none) on 1 of 2."
    )
    losses = {"wiping": pd.DataFrame({"training_seed": [0, 0, 1], "epochs": [2, 4, 4],
                                      "held_out": [0.02, 0.015, 0.03],
                                      "training": [0.01, 0.008, 0.009]})}  # fmt: skip
    lines = budget_lines(rises, losses).split("\n")
    assert len(lines) == 2
    assert lines[1].startswith("- **wiping, training seed 1**: the VFIL model's held-out loss "
                               "went from 0.0300 after 4 epochs to 0.0300 after 4.")  # fmt: skip
    cap = trainings_caption(points[points.epochs == 4])
    assert "2 trainings" in cap and "seeds 0 and 1; seed 0 is the model" in cap
    assert "after all its epochs (4)" in cap
    # a curve that fails at its slowest demonstration does not rise, and says so once
    early = _table([(4, "h10cm", 0.6, nan, "grasp_lost"), (4, "h10cm", 1.0, 0.9, ""),
                    (4, "h10cm", 1.4, 1.1, "")], training_seed=1)  # fmt: skip
    r2 = budget_rises(budget_points({"wiping": pd.concat([seed0[seed0.condition == "h10cm"],
                                                          early])}))  # fmt: skip
    t2 = trainings_lines(r2)
    assert (
        f"seed 1 does not rise: it fails first at 0.6 Hz ({TERM('grasp_lost')}), no successful "
        "command from 0.4 Hz up before it; fastest 1.10 Hz at a 1.4 Hz command." in t2
    )
    assert "rises on 0 of 1 conditions, and on its first failure" in t2 and t2.endswith(
        "on 0 of 1."
    )
    with pytest.raises(ConfigError, match="one training"):
        trainings_lines(rises[rises.training_seed == 0])
