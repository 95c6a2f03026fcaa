"""Content keys and the atomic, resumable stage store."""

from __future__ import annotations

import enum
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import vfilc.core.cache as cache
from vfilc.core.cache import Store, StoreError, canonical_json, code_key, config_key
from vfilc.core.config import PROFILES, ConfigError, Gains
from vfilc.ilc.toyplant import SaturatingPlant, toy_sweep

# --- config_key -----------------------------------------------------------------

CONFIG_SRC = """
from pathlib import Path
import numpy as np
from vfilc.core.config import Gains, PROFILES
from vfilc.core.cache import config_key
config = {
    "gains": Gains(0.25, 0.5, 0.25),
    "profile": PROFILES["ci"],
    "f_cmds": (0.6, 1.4),
    "tags": {"b", "a", "c"},
    "n": np.int64(3),
    "x": np.float64(0.1),
    "out": Path("data/toy"),
    "nested": {"z": [1, 2.5, None, True], "a": "s"},
}
print(config_key(config))
"""


def test_config_key_stable_across_processes():
    keys = set()
    for hash_seed in ("1", "2"):
        env = dict(os.environ, PYTHONHASHSEED=hash_seed)
        out = subprocess.run(
            [sys.executable, "-c", CONFIG_SRC], capture_output=True, text=True, env=env, check=True
        )
        keys.add(out.stdout.strip())
    here: dict = {}
    exec(CONFIG_SRC.replace("print(config_key(config))", ""), here)
    assert keys == {config_key(here["config"])}
    (key,) = keys
    assert len(key) == 16 and int(key, 16) >= 0


def test_canonical_forms():
    assert config_key((0.6, 1.4)) == config_key([0.6, 1.4])
    assert config_key(np.float64(0.1)) == config_key(0.1)
    assert config_key(np.int64(3)) == config_key(3)
    assert config_key(np.bool_(True)) == config_key(True)
    assert config_key({"a": 1, "b": 2}) == config_key({"b": 2, "a": 1})
    assert config_key({3, 1, 2}) == config_key(frozenset({2, 3, 1}))
    assert config_key(Path("a/b")) == config_key(Path("a") / "b")
    # values that compare equal in Python but are different configurations
    assert config_key(1) != config_key(1.0)
    assert config_key(0.0) != config_key(-0.0)
    assert config_key(True) != config_key(1)
    assert config_key("a") != config_key(Path("a"))
    assert config_key(Gains(1, 2, 3)) != config_key({"kp": 1.0, "ki": 2.0, "kd": 3.0})
    assert config_key({1: "x"}) != config_key({"1": "x"})
    assert config_key(float("nan")) == config_key(float("nan"))
    assert config_key(np.arange(3)) != config_key(np.arange(3.0))
    assert config_key(PROFILES["ci"]) != config_key(PROFILES["full"])
    assert json.loads(canonical_json({"f": 0.1}))["f"] == {"__float__": "0.1"}


def test_config_key_refuses_unknown_types():
    class Color(enum.Enum):
        RED = 1

    assert config_key(Color.RED) == config_key(Color.RED)
    with pytest.raises(ConfigError, match=r"config\['plant'\]\[1\].*object"):
        config_key({"plant": [1, object()]})


scalars = st.one_of(
    st.floats(allow_nan=False),
    st.integers(min_value=-(2**62), max_value=2**62),
    st.text(max_size=8),
)
configs = st.dictionaries(st.text(max_size=6), scalars, min_size=1, max_size=6)


def _same(a: object, b: object) -> bool:
    return type(a) is type(b) and repr(a) == repr(b)


@settings(max_examples=150, deadline=None)
@given(config=configs, new=scalars, data=st.data())
def test_config_key_changes_with_any_field(config, new, data):
    key = config_key(config)
    assert config_key(dict(reversed(list(config.items())))) == key
    field = data.draw(st.sampled_from(sorted(config)))
    assume(not _same(config[field], new) and field + "_extra" not in config)
    assert config_key({**config, field: new}) != key
    assert config_key({k: v for k, v in config.items() if k != field}) != key
    assert config_key({**config, field + "_extra": config[field]}) != key


# --- code_key ---------------------------------------------------------------------


def test_code_key_follows_the_source(tmp_path, monkeypatch):
    import vfilc.ilc.law
    import vfilc.ilc.toyplant

    assert code_key(vfilc.ilc.law) == code_key("vfilc.ilc.law")
    by_name = code_key("vfilc.ilc.law", "vfilc.ilc.toyplant")
    assert by_name == code_key(vfilc.ilc.toyplant, vfilc.ilc.law)
    assert code_key("vfilc.ilc.law") != code_key("vfilc.ilc.toyplant")

    mod = tmp_path / "vfilc_tmp_mod.py"
    mod.write_text("X = 1\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    before = code_key("vfilc_tmp_mod")
    mod.write_text("X = 2\n")
    assert code_key("vfilc_tmp_mod") != before
    with pytest.raises(ConfigError, match="no_such_module"):
        code_key("no_such_module")
    with pytest.raises(ConfigError, match="source"):
        code_key(sys)


# --- Store --------------------------------------------------------------------------


@pytest.fixture
def table() -> pd.DataFrame:
    return toy_sweep(SaturatingPlant(), (0.6, 1.4), ("basic",), 1, 3)


def test_store_round_trip_and_manifest(tmp_path, table):
    cfg = {"f_cmds": (0.6, 1.4), "gains": Gains(0.25, 0.5, 0.25)}
    store = Store.for_config(tmp_path, "toy", cfg, ["vfilc.ilc.toyplant", "vfilc.ilc.law"])
    assert store.path == tmp_path / "toy" / store.key
    man = store.manifest()
    assert man["stage"] == "toy" and man["key"] == store.key
    assert man["code_key"] == code_key("vfilc.ilc.toyplant", "vfilc.ilc.law")
    assert man["config"] == json.loads(canonical_json(cfg))
    assert man["created_utc"].endswith("+00:00")

    assert not store.has("t") and store.names() == []
    store.save_table("t", table)
    store.save_json("summary", {"n": 3, "f": [0.5, 1.0]})
    assert store.has("t") and store.has("summary")
    assert store.names() == ["summary", "t"]
    pd.testing.assert_frame_equal(store.load_table("t"), table)
    assert store.load_json("summary") == {"n": 3, "f": [0.5, 1.0]}

    # reopening the same key finds the same results and keeps the creation time
    again = Store.for_config(tmp_path, "toy", cfg, ["vfilc.ilc.toyplant", "vfilc.ilc.law"])
    assert again.path == store.path and again.created_utc == store.created_utc
    pd.testing.assert_frame_equal(again.load("t"), table)


def test_different_config_or_code_is_a_different_folder(tmp_path, monkeypatch):
    a = Store.for_config(tmp_path, "toy", {"n": 1}, ["vfilc.ilc.law"])
    b = Store.for_config(tmp_path, "toy", {"n": 2}, ["vfilc.ilc.law"])
    c = Store.for_config(tmp_path, "toy", {"n": 1}, ["vfilc.ilc.toyplant"])
    d = Store.for_config(tmp_path, "other", {"n": 1}, ["vfilc.ilc.law"])
    assert len({a.path, b.path, c.path, d.path}) == 4
    a.save_json("r", 1)
    assert not b.has("r") and not c.has("r")
    # a folder whose manifest says another configuration is refused, not reused
    with pytest.raises(StoreError, match="config"):
        Store(tmp_path, "toy", a.key, config={"n": 3})

    removed = b.prune_others()
    assert sorted(removed) == sorted([a.path, c.path])
    assert b.path.exists() and d.path.exists() and not a.path.exists()


def test_atomic_writes_leave_no_temp_files(tmp_path, table, monkeypatch):
    store = Store(tmp_path, "toy", "k1")
    for i in range(3):
        store.save_table("t", table.iloc[: i + 1])
        store.save_json("j", {"i": i})
    assert sorted(p.name for p in store.path.iterdir()) == ["j.json", "manifest.json", "t.parquet"]

    # a write that fails half-way keeps the old file and removes its temporary file
    def failing_replace(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(cache.os, "replace", failing_replace)
    with pytest.raises(OSError, match="disk full"):
        store.save_table("t", table)
    with pytest.raises(OSError, match="disk full"):
        store.save_json("new", {"a": 1})
    monkeypatch.undo()
    assert sorted(p.name for p in store.path.iterdir()) == ["j.json", "manifest.json", "t.parquet"]
    pd.testing.assert_frame_equal(store.load_table("t"), table.iloc[:3])


@pytest.mark.parametrize("damage", ["garbage", "truncated", "empty"])
def test_corrupt_parquet_names_the_file(tmp_path, table, damage):
    store = Store(tmp_path, "toy", "k1", regenerate="make reproduce PROFILE=ci")
    path = store.save_table("t", table)
    data = path.read_bytes()
    damaged = {"garbage": b"not parquet", "truncated": data[: len(data) // 2], "empty": b""}
    path.write_bytes(damaged[damage])
    with pytest.raises(StoreError) as info:
        store.load_table("t")
    msg = str(info.value)
    assert str(path) in msg and "corrupt" in msg and "make reproduce PROFILE=ci" in msg


def test_corrupt_json_and_manifest(tmp_path):
    store = Store(tmp_path, "toy", "k1")
    path = store.save_json("j", {"a": 1})
    path.write_text("{not json")
    with pytest.raises(StoreError, match=r"j\.json.*corrupt.*make reproduce"):
        store.load_json("j")
    (store.path / "manifest.json").write_text("")
    with pytest.raises(StoreError, match=r"manifest\.json.*make reproduce"):
        Store(tmp_path, "toy", "k1")


def test_a_readonly_store_only_looks(tmp_path, table):
    cfg = {"n": 1}
    looking = Store.for_config(tmp_path, "toy", cfg, ["vfilc.ilc.law"], readonly=True)
    # a stage never run: nothing is created and nothing is there
    assert not (tmp_path / "toy").exists()
    assert not looking.has("t") and looking.names() == [] and looking.created_utc == ""
    with pytest.raises(StoreError, match=r"t\.parquet"):
        looking.load_table("t")
    for write in (lambda: looking.save_table("t", table), lambda: looking.save_json("j", 1),
                  looking.prune_others):  # fmt: skip
        with pytest.raises(StoreError, match="read-only"):
            write()
    assert list(tmp_path.iterdir()) == []
    # a stage that ran: its results are read, its manifest still checked
    store = Store.for_config(tmp_path, "toy", cfg, ["vfilc.ilc.law"])
    store.save_table("t", table)
    again = Store.for_config(tmp_path, "toy", cfg, ["vfilc.ilc.law"], readonly=True)
    assert again.path == store.path and again.created_utc == store.created_utc
    assert again.names() == ["t"]
    pd.testing.assert_frame_equal(again.load("t"), table)
    with pytest.raises(StoreError, match="config"):
        Store(tmp_path, "toy", store.key, config={"n": 3}, readonly=True)


def test_missing_result_and_bad_names(tmp_path):
    store = Store(tmp_path, "toy", "k1")
    with pytest.raises(StoreError, match=r"t\.parquet.*make reproduce"):
        store.load_table("t")
    with pytest.raises(StoreError, match=r"j\.json"):
        store.load("j")
    for bad in ("../x", "a/b", ".hidden", "", 3):
        with pytest.raises(ConfigError, match="name"):
            store.has(bad)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="stage"):
        Store(tmp_path, "../up", "k")
    with pytest.raises(ConfigError, match="key"):
        Store(tmp_path, "toy", "a/b")
    with pytest.raises(ConfigError, match="DataFrame"):
        store.save_table("t", {"a": [1]})  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="JSON"):
        store.save_json("j", {"a": object()})


def test_a_reused_stage_says_so():
    from vfilc.core.cache import describe_reuse

    assert describe_reuse(0, 36, "demonstrations", "generated", 0.4) == (
        "all 36 demonstrations reused from cache"
    )
    assert describe_reuse(6, 0, "models", "trained", 268.2) == "6 models trained in 268 s"
    assert describe_reuse(3, 97, "trials", "run", 61.0) == (
        "3 trials run in 61 s, 97 reused from cache"
    )
    assert describe_reuse(2, 1, "trials", "run") == "2 trials run, 1 reused from cache"
    assert describe_reuse(0, 0, "trials", "run") == "no trials"
    with pytest.raises(ConfigError, match="reused"):
        describe_reuse(1, -1, "trials", "run")
