"""A recorded demonstration in the model's place: what the plant alone does to a motion.

:class:`SequenceReplay` is a perfect model of one demonstration, and
:func:`replay_demonstration` runs it through an autonomous iteration at any commanded
frequency, so that a frequency error can be split into the model's part and the plant's.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vfilc.core.config import ConfigError, check_frequency, check_method, check_task
from vfilc.learning.training import load_demos, sequences_from_demo
from vfilc.runs.experiment import run_iteration
from vfilc.sim.tasks import make_task

__all__ = ["SequenceReplay", "replay_demonstration"]


class SequenceReplay:
    """A perfect model of one demonstration: it ignores its inputs and returns the recorded
    next sample, step after step (a :class:`vfilc.runs.experiment.Predictor`).

    Run in the leader's place, it separates what the learned model gets wrong from what the
    plant does to a fast-forwarded motion: the replay's frequency error is the plant's alone.
    """

    def __init__(self, outputs: np.ndarray) -> None:
        self.outputs = np.asarray(outputs, dtype=float)
        if self.outputs.ndim != 2 or len(self.outputs) < 2:
            raise ConfigError(
                f"SequenceReplay needs (T >= 2, 42) outputs, got {self.outputs.shape}"
            )
        self.reset()

    def reset(self) -> None:
        self._k = 0

    def step(self, x: np.ndarray) -> np.ndarray:
        self._k = min(self._k + 1, len(self.outputs) - 1)
        return self.outputs[self._k]


def replay_demonstration(
    task: str,
    condition: str,
    f_ref: float,
    *,
    f_demo: float | None = None,
    method: str = "vfilc",
    seed: int = 0,
    demos_dir: Path | None = None,
):
    """One autonomous iteration of ``task`` with a recorded demonstration in the model's place.

    The first successful demonstration at metronome frequency ``f_demo`` (default: the
    task's base frequency f0) of ``condition``, or of the demonstrated condition for an
    unseen one, is resampled as for training (``method``) and
    played back at the model clock of ``f_ref``; returns the
    :class:`vfilc.runs.experiment.Iteration`.
    """
    spec = check_task(task)
    method = check_method(method)
    f_demo = spec.f0 if f_demo is None else check_frequency(f_demo, "f_demo")
    if condition not in spec.conditions:
        raise ConfigError(f"condition: {condition!r} is not one of {list(spec.conditions)}")
    shown = condition if condition in spec.demo_conditions else spec.demo_conditions[0]
    demos = [d for d in load_demos(spec.name, demos_dir) if f"_{shown}_" in d[2] and d[1] == f_demo]
    if not demos:
        raise ConfigError(f"no successful {task} demonstration of {shown!r} at {f_demo} Hz")
    table, _, _ = demos[0]
    _, outs = sequences_from_demo(table, f_demo, method, spec.f0)
    env = make_task(spec.name, condition, mode="autonomous", seed=seed)
    label = f_ref if method == "vfilc" else f_demo
    return run_iteration(env, SequenceReplay(outs[0]), method, f_ref, label, seed=seed)
