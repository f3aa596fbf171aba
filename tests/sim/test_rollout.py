"""The one rollout loop's stopping rule and success, on a stand-in world (no MuJoCo)."""

from types import SimpleNamespace

import numpy as np
import pytest

from afford.data.record import record_episode
from afford.sim.catalog import SETTLE_TICKS
from afford.sim.rollout import run_episode, run_subtask
from afford.sim.subtasks import SUBTASKS


class TickWorld:
    """Success holds from tick ``ready`` on; ``event_at`` flags a failure at that tick."""

    def __init__(self, ready, event_at=None):
        self.ready, self.event_at = ready, event_at

    def reset(self, seed, tasks):
        self.tick, self.commands = 0, []
        return self._obs()

    def _obs(self):
        X = np.eye(4)
        return SimpleNamespace(t=0.1 * self.tick, X_WE=X, gripper=0.0, q=np.zeros(7), X_WB=X,
                               tools={"ee": X}, affordances={"cup_handle": X, "saucer_center": X})

    def step(self, X, g):
        self.tick += 1
        self.commands.append((X, g))
        return self._obs(), {}

    def subtask_success(self, name):
        return self.tick >= self.ready

    def outcome(self, name):
        if self.event_at is not None and self.tick >= self.event_at:
            return "dropped"
        return "success" if self.subtask_success(name) else "timeout"


class Actor:
    def __init__(self, n):
        self.n, self.k = n, 0

    @property
    def done(self):
        return self.k >= self.n

    def act(self, obs):
        self.k += 1
        X = np.eye(4)
        X[0, 3] = self.k
        return X, 1.0


def test_success_right_at_the_end_stops_without_settling():
    w = TickWorld(ready=5)
    run = run_subtask(w, "T1", Actor(5), w.reset(0, ("T1",)))
    assert run.success and run.ticks == 5 and run.holds == [False] * 4 + [True]


def test_a_done_actor_holds_its_last_command_until_the_predicate_holds():
    w = TickWorld(ready=8)
    run = run_subtask(w, "T1", Actor(5), w.reset(0, ("T1",)))
    assert run.success and run.ticks == 8
    assert all(X[0, 3] == 5 for X, _ in w.commands[5:])  # held, not re-planned


def test_settling_is_bounded_and_then_judged():
    w = TickWorld(ready=10**6)
    run = run_subtask(w, "T1", Actor(5), w.reset(0, ("T1",)))
    assert run.outcome == "timeout" and run.ticks == 5 + SETTLE_TICKS
    w = TickWorld(ready=10**6)
    run = run_subtask(w, "T1", Actor(10**6), w.reset(0, ("T1",)))
    assert run.outcome == "timeout" and run.ticks == SUBTASKS["T1"].max_steps


def test_a_failure_event_fails_the_subtask_even_if_the_end_state_looks_right():
    w = TickWorld(ready=3, event_at=2)
    r = run_episode(w, ("T1", "T2"), seed=0, make_actor=lambda name, rng: Actor(4))
    assert not r.success and r.outcomes == {"T1": "dropped"}  # the episode ends there


def test_recording_uses_the_same_rule_and_stores_the_settle_ticks():
    """Before the loop was shared, the recorder judged at the demonstration's last tick:
    this demonstration (success 3 ticks after it ends) counted as a failure."""
    spec = SimpleNamespace(affordance="cup_handle", tool="ee", max_steps=200)
    ep, ok = record_episode(TickWorld(ready=8), lambda name, rng: Actor(5), {"T1": spec},
                            ("T1",), seed=0, fps=10.0)
    assert ok and ep.length == 8
    ep, ok = record_episode(TickWorld(ready=3, event_at=2), lambda name, rng: Actor(5), {"T1": spec},
                            ("T1",), seed=0, fps=10.0)
    assert not ok and ep.outcome == "T1: dropped"


@pytest.mark.parametrize("max_steps", [3, 7])
def test_a_recorders_step_budget_replaces_the_subtasks(max_steps):
    w = TickWorld(ready=10**6)
    r = run_episode(w, ("T1",), 0, make_actor=lambda name, rng: Actor(100), max_steps={"T1": max_steps})
    assert r.ticks == {"T1": max_steps} and r.outcomes == {"T1": "timeout"}
