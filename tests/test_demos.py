"""Demonstration files, their index, and when they are reused or regenerated (issue 4).

What is asserted:

- a demonstration table has exactly the columns ``t``, ``phase``, ``<side>_<joint>_<q|dq|tau>``
  for leader and follower and the seven learned joints, then the task's metrics; 500 Hz
  (``t`` steps of 2 ms within 1e-9 s); the file reads back with plain pandas, equal to what
  was recorded;
- ``generate_demos`` follows the paper's protocol (18 / 9 / 9 demonstrations), writes one
  Parquet per demonstration, ``index.parquet``, ``index.csv`` (the same rows) and
  ``manifest.json``; a second call reuses every file (none rewritten); a change of
  configuration (profile's demonstration length) or of the code hash regenerates all; a
  deleted demonstration is the only one regenerated; files outside the plan are removed;
- bad task, condition, frequency, duration or profile are refused with a ConfigError before
  any scene is built, from Python and from the command line.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pandas as pd
import pytest

from vfilc.core.config import LEARNED_JOINTS, PROFILES, ConfigError
from vfilc.runs import demos
from vfilc.sim import tasks

TINY = dataclasses.replace(PROFILES["ci"], name="tiny", demo_s=1.0)
TINY2 = dataclasses.replace(PROFILES["ci"], name="tiny", demo_s=1.2)


def test_protocol_follows_the_paper() -> None:
    w = demos.demo_plan("wiping", "full")
    assert len(w) == 18 and {d.condition for d in w} == {"h10cm", "h15cm"}
    assert sorted({d.frequency for d in w}) == [0.4, 0.6, 0.8]
    m = demos.demo_plan("mixing", "ci")
    assert len(m) == 9 and {d.condition for d in m} == {"salt"}
    s = demos.demo_plan("shaking", "full")
    assert len(s) == 9 and {d.condition for d in s} == {"water10ml"}
    assert sorted({d.frequency for d in s}) == [0.8, 1.0, 1.2]
    assert len({d.seed for d in w}) == 18 and len({d.demo_id for d in w}) == 18
    long = dataclasses.replace(PROFILES["full"], name="long", demo_s=300.0)
    assert demos.demo_duration("shaking", long) == 100.0  # the paper's cut
    assert demos.demo_duration("wiping", long) == 300.0


def test_demo_table_schema() -> None:
    frame = demos.record_demo("shaking", "water10ml", 1.0, 0, 0.5)
    want = ["t", "phase"]
    for side in ("leader", "follower"):
        for j in LEARNED_JOINTS:
            want += [f"{side}_{j}_q", f"{side}_{j}_dq", f"{side}_{j}_tau"]
    want += list(tasks.METRICS["shaking"])
    assert list(frame.columns) == want == demos.demo_columns("shaking")
    assert len(frame) == 250
    assert np.allclose(np.diff(frame["t"]), 0.002, atol=1e-9) and frame["t"].iloc[0] == 0.0
    assert set(frame["phase"]) == {"approach"}
    assert all(frame[c].dtype == np.float64 for c in want if c != "phase")
    assert frame.attrs["task"] == "shaking" and "measured_hz" in frame.attrs
    # the sensed angle is the encoder's: whole counts
    counts = frame["follower_j2_q"] / (2 * np.pi / 4096)
    assert np.allclose(counts, np.round(counts), atol=1e-6)


def test_generate_write_reuse_regenerate(tmp_path, monkeypatch) -> None:
    out = tmp_path / "demos"
    index = demos.generate_demos("shaking", TINY, out, progress=False)
    folder = out / "shaking"
    assert index.attrs == {"generated": 9, "reused": 0}
    assert list(index.columns[:14]) == [
        "demo_id",
        "task",
        "condition",
        "frequency_hz",
        "rep",
        "seed",
        "duration_s",
        "measured_hz",
        "freq_error_hz",
        "freq_ok",
        "n_peaks",
        "success",
        "failure",
        "file",
    ]
    assert sorted(index["frequency_hz"].unique()) == [0.8, 1.0, 1.2]
    files = sorted(p.name for p in folder.glob("shaking_*.parquet"))
    assert files == sorted(index["file"])
    # the states of the chapter's video demonstration, and of none other
    from vfilc.sim.rollout import load_rollout

    shown = demos.video_demo("shaking", TINY)
    assert [p.name for p in folder.glob("*.npz")] == [f"{shown.demo_id}_states.npz"]
    ro = load_rollout(demos.states_file(folder, shown))
    assert (
        ro.duration == pytest.approx(shown.duration_s, abs=0.05) and ro.meta["seed"] == shown.seed
    )
    csv = pd.read_csv(folder / "index.csv")
    assert list(csv["demo_id"]) == list(index["demo_id"])
    assert np.allclose(csv["frequency_hz"], index["frequency_hz"])
    pq_index = pd.read_parquet(folder / "index.parquet")
    assert list(pq_index["demo_id"]) == list(index["demo_id"])
    manifest = json.loads((folder / "manifest.json").read_text())
    assert manifest["config_hash"] == demos.config_hash("shaking", TINY)
    assert manifest["code_hash"] == demos.code_hash()
    assert manifest["demos"] == list(index["demo_id"])
    # a stored file reads back, without our code, as it was recorded
    first = pd.read_parquet(folder / index["file"].iloc[0])
    again = demos.run_demo("shaking", "water10ml", 0.8, 0, 1.0).frame
    assert list(first.columns) == demos.demo_columns("shaking")
    pd.testing.assert_frame_equal(first, again, check_dtype=False)

    mtimes = {p: p.stat().st_mtime_ns for p in folder.glob("shaking_*.parquet")}
    calls = []
    real = demos.run_demo
    monkeypatch.setattr(demos, "run_demo", lambda *a, **k: calls.append(a) or real(*a, **k))
    # current: everything reused, nothing rewritten
    index2 = demos.generate_demos("shaking", TINY, out, progress=False)
    assert index2.attrs == {"generated": 0, "reused": 9} and not calls
    assert {p: p.stat().st_mtime_ns for p in mtimes} == mtimes
    pd.testing.assert_frame_equal(index2, index)
    # an interrupted generation: only the missing demonstration is made
    (folder / index["file"].iloc[4]).unlink()
    assert demos.generate_demos("shaking", TINY, out, progress=False).attrs["generated"] == 1
    assert len(calls) == 1
    # configuration changed: all regenerated
    assert demos.config_hash("shaking", TINY2) != demos.config_hash("shaking", TINY)
    assert demos.generate_demos("shaking", TINY2, out, progress=False).attrs["generated"] == 9
    # code changed: all regenerated
    monkeypatch.setattr(demos, "code_hash", lambda: "0" * 64)
    assert demos.generate_demos("shaking", TINY2, out, progress=False).attrs["generated"] == 9
    # a file outside the plan is removed
    stray = folder / "shaking_water10ml_f3.00_r0.parquet"
    stray.write_bytes(b"old")
    demos.generate_demos("shaking", TINY2, out, progress=False)
    assert not stray.exists()


def test_config_hash_covers_the_configuration(monkeypatch) -> None:
    from vfilc.core import config

    before = demos.config_hash("wiping", "ci")
    assert before == demos.config_hash("wiping", "ci")
    assert before != demos.config_hash("wiping", "full")
    monkeypatch.setattr(config, "ERASER_FRICTION", 0.3)
    assert demos.config_hash("wiping", "ci") != before


def test_bad_arguments_are_refused_before_work(tmp_path, monkeypatch) -> None:
    def boom(*a, **k):  # any scene built means work started
        raise AssertionError("work started")

    monkeypatch.setattr(demos, "make_task", boom)
    with pytest.raises(ConfigError, match="task.*cooking"):
        demos.generate_demos("cooking", "ci", tmp_path)
    with pytest.raises(ConfigError, match="profile.*huge"):
        demos.generate_demos("wiping", "huge", tmp_path)
    with pytest.raises(ConfigError, match="condition.*h20cm"):
        demos.record_demo("wiping", "h20cm", 0.6, 0, 1.0)
    with pytest.raises(ConfigError, match="frequency"):
        demos.record_demo("wiping", "h10cm", -0.6, 0, 1.0)
    with pytest.raises(ConfigError, match="frequency"):
        demos.record_demo("wiping", "h10cm", "fast", 0, 1.0)
    with pytest.raises(ConfigError, match="duration_s"):
        demos.record_demo("wiping", "h10cm", 0.6, 0, 0.0)
    with pytest.raises(ConfigError, match="seed"):
        demos.record_demo("wiping", "h10cm", 0.6, -2, 1.0)
    assert not any(tmp_path.iterdir())


def test_command_line_validates_first(tmp_path, monkeypatch, capsys) -> None:
    calls = []
    monkeypatch.setattr(demos, "generate_demos", lambda *a, **k: calls.append(a) or pd.DataFrame())
    assert demos.main(["--task", "cooking", "--profile", "ci", "--out", str(tmp_path)]) == 2
    assert "cooking" in capsys.readouterr().err
    assert demos.main(["--task", "wiping", "--profile", "huge", "--out", str(tmp_path)]) == 2
    assert not calls and not any(tmp_path.iterdir())


def test_two_workers_write_what_one_writes(tmp_path) -> None:
    one = demos.generate_demos("shaking", TINY, tmp_path / "one", progress=False)
    two = demos.generate_demos("shaking", TINY, tmp_path / "two", progress=False, workers=2)
    pd.testing.assert_frame_equal(one, two)
    for name in one["file"]:
        a = pd.read_parquet(tmp_path / "one" / "shaking" / name)
        b = pd.read_parquet(tmp_path / "two" / "shaking" / name)
        pd.testing.assert_frame_equal(a, b)
