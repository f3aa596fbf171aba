"""``benchmarks/demonstrator_recovery.py``: the scripted T1 under the T1 disturbance, as
recorded and re-planning once the cup is turned back (the reference for the learned
policy's recoveries, docs/bench.md)."""

import numpy as np
import pytest


@pytest.fixture
def demonstrator_recovery(benchmark_script):
    return benchmark_script("demonstrator_recovery")


class _Inner:
    """A demonstrator that plans on its first act after ``phases`` is cleared."""

    def __init__(self):
        self.phases, self.i, self.ctx, self.done = None, 0, {}, False
        self.plans = []
        self.X_last, self.g_last = np.eye(4), 1.0

    def replan(self):
        self.phases = None

    def act(self, obs):
        if self.phases is None:
            self.plans.append(obs)
            self.phases, self.i, self.ctx = ["reach", "turn", "grasp"], 0, {"goal": obs}
        self.i = min(self.i + 1, len(self.phases) - 1)
        return np.eye(4), 0.0


def test_the_demonstrator_plans_again_once_the_disturbance_has_struck_and_only_once(demonstrator_recovery):
    hook = type("Hook", (), {"disturbed_at": None})()
    inner = _Inner()
    actor = demonstrator_recovery.ReplanningDemonstrator(inner, hook)
    for t in range(3):
        actor.act(t)
    assert inner.plans == [0] and inner.i == 2  # one plan, kept while nothing happens
    hook.disturbed_at = 3.0  # the cup was turned back after the step that made observation 3
    X, g = actor.act(3)
    assert inner.plans == [0] and g == 1.0 and np.array_equal(X, inner.X_last)  # held for a tick
    actor.act(4)  # the first observation that shows the cup turned back
    assert inner.plans == [0, 4] and inner.ctx == {"goal": 4}
    for t in range(5, 8):
        actor.act(t)
    assert inner.plans == [0, 4] and not actor.done


def test_the_summary_counts_disturbed_episodes_finished_by_each_budget(demonstrator_recovery):
    rows = [{"seed": 0, "disturbed_at_s": None, "outcome": "success", "seconds": 12.0},  # never disturbed
            {"seed": 1, "disturbed_at_s": 10.0, "outcome": "success", "seconds": 28.0},
            {"seed": 2, "disturbed_at_s": 11.0, "outcome": "success", "seconds": 34.0},
            {"seed": 3, "disturbed_at_s": 9.0, "outcome": "timeout", "seconds": 30.0}]
    summarise = demonstrator_recovery.summarise
    by_limit, by_long = summarise(rows, 30.0), summarise(rows)
    assert (by_limit["disturbed"], by_limit["finished"], by_limit["max_s"]) == (3, 1, 28.0)
    assert (by_long["finished"], by_long["median_s"], by_long["max_s"]) == (2, 31.0, 34.0)
    lo, hi = by_limit["wilson95"]
    assert 0.0 < lo < 1 / 3 < hi < 1.0
