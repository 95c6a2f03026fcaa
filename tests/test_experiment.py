"""The model's clock in autonomous runs: f_ref F / f0 to the 2 ms tick, ZOH, 25 Hz baseline."""

import numpy as np
import pytest

from vfilc.config import ConfigError
from vfilc.experiment import ModelLeader, model_step_ticks, sampling_hz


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


def _drive(leader, seconds, hz=500):
    held = []
    for n in range(int(seconds * hz)):
        held.append(leader(n / hz)[0][0])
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
        read_follower=lambda: ([0.0] * 7, [0.0] * 7, [0.0] * 7),
    )
    _drive(leader, 15.0)
    step_hz = f_ref * 25.0 / f0
    t = leader.step_times
    k = np.arange(t.size)
    assert np.max(np.abs(t - k / step_hz)) <= 0.001 + 1e-12  # nearest 2 ms tick
    assert np.all(np.diff(leader.done_ticks) >= 1)
    assert (t[-1] - t[0]) / (t.size - 1) == pytest.approx(1 / step_hz, rel=2e-4)
    assert t.size == pytest.approx(15.0 * step_hz, abs=1.0)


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
        read_follower=lambda: ([0.0] * 7, [1.0] * 7, [0.0] * 7),
    )
    _drive(leader, 4.0)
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
        read_follower=lambda: ([0.0] * 7, [0.0] * 7, [0.0] * 7),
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

    leader = ModelLeader(
        Echo(), "vfilc", 1.2, 0.6, 1.2, 1.0, read_follower=lambda: ([0.0] * 7, [3.0] * 7, [0.5] * 7)
    )
    q, dq, tau = leader(0.0)
    assert leader.predictor.inputs[0][8] == pytest.approx(1.5)  # 3.0 * f0 / f_ref
    assert dq[0] == pytest.approx(3.0)  # scaled back to real time
    assert leader.predictor.inputs[0][0] == 1.2  # label follows f_ref
    assert leader.predictor.inputs[0][15] == 0.5  # torque untouched


def test_bad_parameters_refused_before_running():
    with pytest.raises(ConfigError, match="method"):
        ModelLeader(Counter(), "vfil_fast", 1.0, 0.5, 1.0, 15.0)
    with pytest.raises(ConfigError, match="f_ref"):
        ModelLeader(Counter(), "vfilc", -1.0, 0.5, 1.0, 15.0)
    with pytest.raises(ConfigError, match="exceeds"):
        model_step_ticks(600.0, 100)
