"""A kinematic fake robot and scripted fake policies for runner tests."""

from __future__ import annotations

import numpy as np

from afford.compose import RobotState
from afford.frames import make_pose, make_representation


class FakeRobot:
    """EE jumps to each commanded target; affordances move by a user callback."""

    def __init__(self, affordances, X_WE=None, rate_hz=10.0, move=None, lost=None, X_WB=None):
        self.t = 0.0
        self.dt = 1.0 / rate_hz
        self.X_WB = np.eye(4) if X_WB is None else X_WB
        self.X_WE = make_pose(np.eye(3), [0.3, 0.0, 0.4]) if X_WE is None else X_WE
        self.gripper = 0.0
        self.affordances = dict(affordances)
        self.move = move  # callable(t, affordances) -> None, mutates in place
        self.lost = lost  # callable(t) -> set of lost affordance names
        self.commands = []

    def observe(self) -> RobotState:
        return RobotState(
            t=self.t,
            X_WE=self.X_WE.copy(),
            gripper=self.gripper,
            tools={"ee": self.X_WE.copy()},
            affordances={k: v.copy() for k, v in self.affordances.items()},
            X_WB=self.X_WB,
            lost=frozenset(self.lost(self.t) if self.lost else ()),
        )

    def command(self, X_BE_target, gripper):
        self.commands.append((self.t, X_BE_target.copy(), gripper))
        self.X_WE = self.X_WB @ X_BE_target
        self.gripper = float(gripper)
        self.t = round(self.t + self.dt, 9)
        if self.move:
            self.move(self.t, self.affordances)


class ScriptedPolicy:
    """Holds the EE where it is (tool == EE) and reports a scripted progress."""

    def __init__(self, progress, representation="oriented", state_dim=None, n_execute=8, action=None):
        self.progress = list(progress)
        self.representation = representation
        self.state_dim = make_representation(representation).state_dim if state_dim is None else state_dim
        self.n_execute = n_execute
        self.calls = 0
        self.seen = []
        self.k = 0
        self.action = action  # fixed 11-D action overriding the hold

    def act(self, obs_history):
        assert obs_history.shape == (2, self.state_dim)
        self.seen.append(obs_history.copy())
        self.calls += 1
        out = np.zeros((self.n_execute, 11))
        for i in range(self.n_execute):
            if self.action is not None:
                out[i] = self.action
            else:
                out[i, :9] = obs_history[-1, :9]  # p_RT and R_RT of the EE: stay put
            out[i, 10] = self.progress[min(self.k + i, len(self.progress) - 1)]
        self.k += self.n_execute  # scripted per predicted chunk
        return out
