"""Parameter validation refuses bad input by name before any run."""

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from vfilc.core.config import (
    GAIN_SETS,
    TASKS,
    ConfigError,
    Gains,
    check_frequency,
    check_gains,
    check_method,
    check_positive_int,
    check_profile,
    check_task,
)


def test_tasks_carry_the_paper_numbers():
    assert {t: s.f0 for t, s in TASKS.items()} == {"wiping": 0.6, "mixing": 0.5, "shaking": 1.0}
    assert {t: s.measure_joint for t, s in TASKS.items()} == {
        "wiping": "j2",
        "mixing": "j4",
        "shaking": "j7",
    }
    assert GAIN_SETS["basic"] == Gains(0.25, 0.5, 0.25)
    assert [GAIN_SETS[k].as_tuple() for k in ("large_kp", "large_ki", "large_kd")] == [
        (0.5, 0.5, 0.25),
        (0.25, 1.0, 0.25),
        (0.25, 0.5, 0.5),
    ]


def test_unknown_names():
    with pytest.raises(ConfigError, match=r"task.*'cooking'.*allowed"):
        check_task("cooking")
    with pytest.raises(ConfigError, match=r"profile.*'huge'"):
        check_profile("huge")
    with pytest.raises(ConfigError, match="unknown gain set"):
        check_gains("fast")
    assert check_method("non_vfil") == "non_vfil"
    with pytest.raises(ConfigError, match=r"method.*'vfil'.*allowed.*'vfilc', 'non_vfil'"):
        check_method("vfil")


@pytest.mark.parametrize("bad", [0, -0.5, math.inf, math.nan, "1.0", None, True])
def test_bad_frequencies(bad):
    with pytest.raises(ConfigError, match="f_cmd"):
        check_frequency(bad, "f_cmd")


@pytest.mark.parametrize(
    "bad", [("a", 1, 1), (1, 2), {"kp": 1, "ki": 1}, {"kp": 1, "ki": 1, "kd": None}, 3.0]
)
def test_bad_gains(bad):
    with pytest.raises(ConfigError, match="gain"):
        check_gains(bad)


def test_good_gains_forms():
    assert check_gains((0.5, 0.5, 0.25)) == GAIN_SETS["large_kp"]
    assert check_gains({"kp": 0.25, "ki": 1.0, "kd": 0.25}) == GAIN_SETS["large_ki"]


@given(st.floats(allow_nan=True, allow_infinity=True))
def test_frequency_check_accepts_exactly_positive_finite(x):
    if math.isfinite(x) and x > 0:
        assert check_frequency(x) == x
    else:
        with pytest.raises(ConfigError):
            check_frequency(x)


@given(st.one_of(st.integers(), st.floats(), st.booleans(), st.text(max_size=3)))
def test_positive_int_check(x):
    ok = isinstance(x, int) and not isinstance(x, bool) and x >= 1
    if ok:
        assert check_positive_int(x, "n_trials") == x
    else:
        with pytest.raises(ConfigError, match="n_trials"):
            check_positive_int(x, "n_trials")


def test_profiles_and_what_they_train_with():
    from vfilc.core.config import PROFILES

    assert set(PROFILES) == {"ci", "full", "paper"}
    paper = PROFILES["paper"]
    assert (paper.epochs, paper.num_layers, paper.lr, paper.batch_size) == (5000, 8, 1e-4, 20)
    assert paper.window_s is None and paper.device == "auto"
    assert all(PROFILES[p].device == "cpu" for p in ("ci", "full"))


def test_device_resolution(monkeypatch):
    import torch

    from vfilc.core.config import resolve_device

    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    assert resolve_device("auto") == "cpu" and resolve_device("cpu") == "cpu"
    with pytest.raises(ConfigError, match="no GPU"):
        resolve_device("cuda")
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    assert resolve_device("auto") == "cuda" == resolve_device("cuda")
    with pytest.raises(ConfigError, match="device"):
        resolve_device("gpu")


@pytest.mark.parametrize("bad", [0, -1, 1.0, True, "2", None])
def test_workers_check(bad):
    from vfilc.core.config import check_workers

    assert check_workers(3) == 3
    with pytest.raises(ConfigError, match="workers"):
        check_workers(bad)
