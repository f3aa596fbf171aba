"""GripperLatch: clamp and binarise, the change budget, re-arming, reversal waits."""

import pytest

from afford.compose import GripperLatch


def test_with_nothing_latched_it_takes_the_hand_as_observed():
    assert GripperLatch().take(0.7) == 1.0
    assert GripperLatch().take(0.2) == 0.0
    latch = GripperLatch(command=0.0)  # carried over from the sub-task before
    assert latch.take(0.9) == 0.0 and latch.command == 0.0


@pytest.mark.parametrize("grip, command", [(1.7, 1.0), (0.5, 1.0), (0.49, 0.0), (-0.3, 0.0)])
def test_commands_are_clamped_and_binarised(grip, command):
    latch = GripperLatch(allowed=1, command=1.0 - command)
    assert latch.step(grip, 0.0, elapsed=0.0) == ["close" if command else "open"]
    assert latch.command == command


def test_asking_for_what_is_latched_changes_nothing():
    latch = GripperLatch(allowed=1, command=1.0)
    assert latch.step(0.9, 0.1, 0.0) == [] and latch.changes == 0


def test_at_most_the_allowed_changes_go_through():
    latch = GripperLatch(allowed=2, command=0.0)
    asks = [1.0, 0.0, 1.0, 0.0]
    notes = [latch.step(g, 0.1 * k, elapsed=0.1 * k) for k, g in enumerate(asks)]
    assert notes == [["close"], ["open"], [], []]
    assert latch.command == 0.0 and latch.changes == 2


def test_a_progress_fall_below_the_peak_re_arms_the_budget():
    latch = GripperLatch(allowed=1, relatch_drop=0.3, command=0.0)
    assert latch.step(1.0, 0.5, 0.0) == ["close"]
    assert latch.step(0.0, 0.6, 0.1) == []  # latched; the peak is now 0.6
    assert latch.step(0.0, 0.35, 0.2) == []  # 0.25 below it: not far enough
    assert latch.step(0.0, 0.3, 0.3) == ["latch re-armed", "open"]
    assert latch.peak == 0.3 and latch.changes == 1  # armed again from here
    assert latch.step(1.0, 0.31, 0.4) == []


def test_no_re_arming_without_a_change_or_with_relatch_drop_zero():
    untouched = GripperLatch(allowed=1, relatch_drop=0.3, command=1.0)
    untouched.step(1.0, 0.9, 0.0)
    assert untouched.step(1.0, 0.0, 0.1) == []  # nothing to redo: no change was made
    never = GripperLatch(allowed=1, relatch_drop=0.0, command=0.0)
    never.step(1.0, 0.9, 0.0)
    assert never.step(0.0, 0.0, 0.1) == [] and never.command == 1.0


def test_a_reversal_waits_its_share_of_the_demonstrations_quickest_and_says_so_once():
    latch = GripperLatch(allowed=3, reversal_wait=0.5, quickest={"open": 1.0}, command=0.0)
    assert latch.waits == {"open": 0.5}
    assert latch.step(1.0, 0.1, elapsed=1.0) == ["close"]  # the first change never waits
    assert latch.step(0.0, 0.1, elapsed=1.2) == [
        "open waits: 0.2 s after the last change, the demonstrations' quickest 1.0 s"]
    assert latch.step(0.0, 0.1, elapsed=1.3) == [] and latch.waiting  # noted once per run of asks
    assert latch.step(1.0, 0.1, elapsed=1.4) == [] and not latch.waiting  # asked for what is latched
    assert latch.step(0.0, 0.1, elapsed=1.45)[0].startswith("open waits: 0.4 s")  # a new run of asks
    assert latch.step(0.0, 0.1, elapsed=1.5) == ["open"] and latch.changed_at == 1.5
    assert latch.step(1.0, 0.1, elapsed=1.6) == ["close"]  # no recorded quickest close: no wait


def test_a_reversal_past_the_budget_is_not_a_wait():
    latch = GripperLatch(allowed=1, reversal_wait=1.0, quickest={"open": 5.0}, command=0.0)
    latch.step(1.0, 0.0, 0.0)
    assert latch.step(0.0, 0.0, 0.1) == [] and not latch.waiting
