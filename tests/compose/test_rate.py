"""The spec's rate_hz sets the control rate on a robot with a fixed tick."""

import numpy as np
import pytest

from afford.compose import TaskRunner

from .fakes import FakeRobot, ScriptedPolicy
from .test_runner import obj_pose, spec


class TickedRobot(FakeRobot):
    """A robot whose command() advances one 0.1 s tick, like the simulator."""

    control_dt = 0.1


def run_at(rate_hz):
    robot = TickedRobot(obj_pose(), rate_hz=10.0)  # its clock: 0.1 s per command()
    policy = ScriptedPolicy([0.1 * k for k in range(20)])
    result = TaskRunner(spec(n=1, threshold=0.5, rate_hz=rate_hz), {"S1": policy}).run(robot)
    return robot, result


def test_rate_hz_sets_how_long_each_target_is_held():
    fast, r10 = run_at(10.0)
    slow, r5 = run_at(5.0)
    # the same 6 policy steps reach progress 0.5: one tick each at 10 Hz, two at 5 Hz
    assert len(r10.steps) == len(r5.steps) == 6
    assert len(fast.commands) == 6 and len(slow.commands) == 12
    assert r10.subtasks[0].end_time == pytest.approx(0.6)
    assert r5.subtasks[0].end_time == pytest.approx(1.2)
    held = slow.commands
    for a, b in zip(held[0::2], held[1::2], strict=True):  # each target sent for two ticks
        assert np.array_equal(a[1], b[1]) and a[2] == b[2]


def test_a_rate_the_tick_cannot_hold_is_refused():
    with pytest.raises(ValueError, match=r"rate_hz = 3.0 needs a control period of 0.333333 s, "
                                         r"which is not a whole number of the robot's 0.1 s ticks"):
        run_at(3.0)


def test_a_robot_without_a_fixed_tick_gets_each_target_once():
    robot = FakeRobot(obj_pose(), rate_hz=10.0)
    TaskRunner(spec(n=1, threshold=0.5, rate_hz=5.0), {"S1": ScriptedPolicy([0.1 * k for k in range(20)])}).run(robot)
    assert len(robot.commands) == 6
