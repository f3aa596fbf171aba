"""PoseHold: where a refusal or lost tracking holds the arm."""

import numpy as np

from afford.compose import GripperLatch, PoseHold, RobotState
from afford.frames import invert_pose, make_pose, rotation_z


class Recorder:
    def __init__(self):
        self.commands = []

    def command(self, X_BE, gripper):
        self.commands.append((X_BE, gripper))


def _state(X_WE, gripper=0.8, bad=False):
    X_WB = make_pose(rotation_z(0.4), [0.1, -0.2, 0.0])
    if bad:
        X_WE = np.full((4, 4), np.nan)
    return RobotState(t=0.0, X_WE=X_WE, gripper=gripper, tools={}, affordances={}, X_WB=X_WB)


def test_a_valid_observation_is_held_in_the_base_frame_with_the_hand_as_it_is():
    robot, hold, latch = Recorder(), PoseHold(), GripperLatch()
    state = _state(make_pose(rotation_z(1.0), [0.5, 0.1, 0.3]))
    hold.hold(robot, state, latch)
    (X_BE, gripper), = robot.commands
    np.testing.assert_allclose(state.X_WB @ X_BE, state.X_WE, atol=1e-12)
    assert gripper == 1.0 and latch.command == 1.0  # nothing latched yet: the observed closed hand


def test_an_unusable_observation_holds_the_last_pose_sent_or_nothing():
    robot, hold, latch = Recorder(), PoseHold(), GripperLatch(command=0.0)
    hold.hold(robot, _state(None, bad=True), latch, valid=False)
    assert robot.commands == []  # nowhere known to hold
    X_BE = make_pose(np.eye(3), [0.4, 0.0, 0.2])
    hold.send(robot, X_BE, 1.0)
    robot.commands[0][0][0, 3] = 9.0  # a robot that changes what it was sent does not move the hold
    hold.hold(robot, _state(None, bad=True), latch, valid=False)
    np.testing.assert_array_equal(robot.commands[1][0], X_BE)
    assert robot.commands[1][1] == 0.0  # with the latched command, not the one sent before


def test_a_valid_hold_after_a_send_holds_where_the_hand_is_now():
    robot, hold, latch = Recorder(), PoseHold(), GripperLatch(command=1.0)
    hold.send(robot, make_pose(np.eye(3), [0.4, 0.0, 0.2]), 1.0)
    now = _state(make_pose(np.eye(3), [0.45, 0.0, 0.2]), gripper=0.1)
    hold.hold(robot, now, latch)
    np.testing.assert_allclose(hold.X_BE, invert_pose(now.X_WB) @ now.X_WE)
    assert robot.commands[-1][1] == 1.0  # the latch keeps its command
