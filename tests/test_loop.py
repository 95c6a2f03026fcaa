"""The one episode loop (vfilc.sim.loop.run_episode): what ends an episode, and in what order
a period runs, on the follower's real physics with stand-in tasks."""

import numpy as np
import pytest

from vfilc.core.config import HOME_POSTURE, TASKS
from vfilc.sim.loop import ModelDrive, SourceDrive, run_episode
from vfilc.sim.robot import load_follower_scene, set_posture


class FailsAt:
    """A stand-in task on the bare follower: its check fails from period ``k_fail`` on and
    counts its calls; ``ends`` is its :attr:`ends_on_failure`."""

    def __init__(self, k_fail: int, ends: bool, why: str = "grasp_lost", plant: str = "full"):
        self.scene = load_follower_scene(plant=plant)
        set_posture(self.scene.model, self.scene.data, self.scene.follower)
        self.spec = TASKS["wiping"]
        self.k_fail, self.ends_on_failure, self.why = k_fail, ends, why
        self.calls: list[float] = []

    def period_check(self, controller):
        def check(t, onsets):
            self.calls.append(t)
            return self.why if len(self.calls) > self.k_fail else ""

        return check


def rest(t):
    return HOME_POSTURE, np.zeros(7), np.zeros(7)


@pytest.mark.parametrize("ends", [True, False])
def test_the_first_failure_is_kept_and_ends_the_episode_only_where_the_task_says(ends):
    env = FailsAt(k_fail=40, ends=ends)
    drive = SourceDrive(rest)
    ep = run_episode(env, drive, 100)
    assert ep.failure == "grasp_lost"
    assert ep.failure_t == pytest.approx(40 * 0.002)
    # an autonomous run stops at the failing period; a demonstration runs its length and
    # its task is checked every period
    assert ep.ticks == (41 if ends else 100)
    assert len(env.calls) == ep.ticks
    assert env.scene.data.time == pytest.approx(ep.ticks * 0.002)


def test_a_task_without_failures_runs_every_period_and_keeps_states_on_its_schedule():
    env = FailsAt(k_fail=10**9, ends=True)
    ep = run_episode(env, SourceDrive(rest), 50, record_every=10)
    assert (ep.failure, ep.ticks) == ("", 50)
    assert np.isnan(ep.failure_t)
    assert ep.states.shape == (5, env.scene.model.nq)
    assert ep.states.dtype == np.float32


class Jump:
    """A leader whose first step asks J1 for a velocity past the speed limit (on the ideal
    plant, whose servos have no torque-speed envelope to hold it back)."""

    def __init__(self):
        self.ticks = [0]

    def next_tick(self):
        return self.ticks[0] if self.ticks else -1

    def step(self, controller, tick):
        self.ticks.pop()
        controller.reference[0] = HOME_POSTURE
        controller.reference[0][0] += 1.5
        controller.reference[1] = 0.0
        controller.reference[1][0] = 40.0


def test_a_speed_limit_onset_reaches_the_tasks_check_in_the_period_it_happens():
    class Speed(FailsAt):
        def period_check(self, controller):
            def check(t, onsets):
                self.calls.append((t, onsets, len(controller.monitor.events)))
                return "speed_limit" if onsets else ""

            return check

    env = Speed(0, True, plant="ideal")
    drive = ModelDrive(Jump())
    ep = run_episode(env, drive, 500)
    assert ep.failure == "speed_limit"
    t, onsets, events = env.calls[-1]
    assert onsets & 1  # J1's bit
    assert events >= 1  # the controller reported the onset before the task saw it
    assert all(o == 0 for _, o, _ in env.calls[:-1])
    assert ep.controller.monitor.speed_limit
    # the log holds exactly the periods run, the last one past the limit
    assert len(drive.log[: ep.ticks]) == ep.ticks
    assert np.all(np.isfinite(drive.log[: ep.ticks]))
