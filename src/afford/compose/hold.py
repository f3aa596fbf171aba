"""Where the arm holds when it must not move (a refused action, lost tracking)."""

from __future__ import annotations

import numpy as np

from afford.compose.gripper import GripperLatch
from afford.frames import invert_pose


class PoseHold:
    """The last base-frame pose commanded, or observed valid: a hold commands it again
    with the latched gripper. One per run, so a sub-task's first hold, before it has sent
    anything, can hold where the last one left the arm when its observation is unusable."""

    def __init__(self):
        self.X_BE: np.ndarray | None = None

    def send(self, robot, X_BE: np.ndarray, gripper: float) -> None:
        """Command ``X_BE`` (and remember it as where to hold)."""
        self.X_BE = X_BE
        robot.command(X_BE.copy(), gripper)

    def hold(self, robot, state, latch: GripperLatch, valid: bool = True) -> None:
        """Command the pose observed in ``state`` (if ``valid``), else the last safe one;
        nothing if there is none yet."""
        if valid:
            self.X_BE = invert_pose(state.X_WB) @ state.X_WE
            latch.take(state.gripper)
        if self.X_BE is not None:
            robot.command(self.X_BE.copy(), latch.command)
