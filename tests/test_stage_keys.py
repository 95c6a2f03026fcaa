"""No stored result outlives the code that made it: every stage's key covers its layers.

The package is copied, one file of the copy is changed as a developer would change it, and
each stage's code key (:func:`vfilc.core.cache.stage_code_key`) is computed on the copy.
A scene's constant must rerun everything downstream of the scene; a book module nothing.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

import vfilc
from vfilc.core.cache import STAGE_SOURCES, stage_code_key
from vfilc.core.config import ConfigError

PKG = Path(vfilc.__file__).resolve().parent
STAGES = sorted(STAGE_SOURCES)


@pytest.fixture
def copy(tmp_path: Path) -> Path:
    dst = tmp_path / "vfilc"
    shutil.copytree(PKG, dst, ignore=shutil.ignore_patterns("__pycache__"))
    return dst


def _keys(root: Path) -> dict[str, str]:
    return {s: stage_code_key(s, root) for s in STAGES}


def _edit(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text, f"{old!r} is not in {path}"
    path.write_text(text.replace(old, new, 1))


def test_the_copy_keys_as_the_package_does(copy: Path) -> None:
    assert _keys(copy) == _keys(PKG)


def test_a_scene_constant_reruns_every_stage_that_touches_the_scene(copy: Path) -> None:
    before = _keys(copy)
    # the wiping scene's own file, as a developer would retune it
    wiping = copy / "sim" / "tasks" / "wiping.py"
    wiping.write_text(wiping.read_text() + "\n# a retuned constant\n")
    after = _keys(copy)
    changed = [s for s in STAGES if after[s] != before[s]]
    assert changed == ["budget", "demos", "per_cycle", "trials"]


def test_a_config_constant_reruns_every_stage(copy: Path) -> None:
    before = _keys(copy)
    _edit(copy / "core" / "config.py", "MODEL_HZ: float = 25.0", "MODEL_HZ: float = 25.5")
    after = _keys(copy)
    assert all(after[s] != before[s] for s in STAGES)


def test_the_robot_model_file_reruns_the_simulated_stages(copy: Path) -> None:
    before = _keys(copy)
    xml = sorted((copy / "assets" / "crane_x7").glob("*.xml"))[0]
    xml.write_text(xml.read_text() + "\n<!-- edited -->\n")
    after = _keys(copy)
    assert all(after[s] != before[s] for s in STAGES)


def test_the_model_step_reruns_training_and_trials_but_not_demonstrations(copy: Path) -> None:
    before = _keys(copy)
    step = copy / "learning" / "step.py"
    step.write_text(step.read_text() + "\n# another order of the sums\n")
    after = _keys(copy)
    changed = [s for s in STAGES if after[s] != before[s]]
    assert changed == ["budget", "models", "per_cycle", "trials"]


def test_the_per_cycle_runner_reruns_only_the_per_cycle_trials(copy: Path) -> None:
    before = _keys(copy)
    beyond = copy / "runs" / "beyond.py"
    beyond.write_text(beyond.read_text() + "\n# changed\n")
    after = _keys(copy)
    assert [s for s in STAGES if after[s] != before[s]] == ["per_cycle"]


def test_the_budget_runner_reruns_only_the_budget_trials(copy: Path) -> None:
    before = _keys(copy)
    budget = copy / "runs" / "budget.py"
    budget.write_text(budget.read_text() + "\n# changed\n")
    after = _keys(copy)
    assert [s for s in STAGES if after[s] != before[s]] == ["budget"]


def test_a_book_module_reruns_nothing(copy: Path) -> None:
    before = _keys(copy)
    plots = copy / "book" / "plots.py"
    plots.write_text(plots.read_text() + "\n# a new colour\n")
    assert _keys(copy) == before


def test_an_unknown_stage_is_refused() -> None:
    with pytest.raises(ConfigError, match="unknown stage 'videos'"):
        stage_code_key("videos")
