"""Switch thresholds derived from the demonstrator: the same episodes the recording runs."""

import pytest

from afford.sim import TeaWorld
from afford.sim.rollout import run_demo_episode
from afford.sim.thresholds import derive_thresholds, threshold_from_holds


def test_derived_threshold_follows_when_success_starts_to_hold():
    env = TeaWorld(layout="ind")
    est = derive_thresholds(["T1"], demos=2, env=env)["T1"]
    holds = tuple(run_demo_episode(env, ("T1",), seed=s).holds_from["T1"] for s in (0, 1))
    assert est.holds_from == holds and est.demos == 2
    assert est.threshold == threshold_from_holds(holds)
    # switches only after success held in every demo, unless the 0.95 cap binds (the
    # open-finger T1 demos hold success from up to 95.5% of their length)
    assert est.threshold <= 0.95
    assert est.latest < est.threshold or est.threshold == 0.95
    with pytest.raises(ValueError, match="demos must be >= 1"):
        derive_thresholds(["T1"], demos=0, env=env)
