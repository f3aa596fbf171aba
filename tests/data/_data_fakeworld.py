"""A tiny stand-in for afford.sim with the same interface (no MuJoCo): the EE moves
halfway to each commanded target; the demonstrator approaches the sub-task's
affordance. Seeds listed in ``fail_seeds`` report failure."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from afford.frames import make_pose

X_ES = make_pose(Rotation.from_rotvec([0.2, 0.0, 0.3]).as_matrix(), [0.0, 0.04, 0.1])


@dataclass(frozen=True)
class Spec:
    affordance: str
    tool: str
    max_steps: int


SUBTASKS = {"T1": Spec("mug_handle", "ee", 60), "T2": Spec("cup_rim", "spout", 60)}


@dataclass
class Obs:
    t: float
    X_WE: np.ndarray
    gripper: float
    q: np.ndarray
    X_WB: np.ndarray
    affordances: dict = field(default_factory=dict)
    tools: dict = field(default_factory=dict)


def _pose(rng, c, s):
    return make_pose(Rotation.random(random_state=int(rng.integers(2**31))).as_matrix(),
                     np.asarray(c) + rng.uniform(-s, s, 3))


class FakeWorld:
    fps = 10.0

    def __init__(self, layout="ind", fail_seeds=(), step_delay=0.0):
        self.layout = layout
        self.fail_seeds = set(fail_seeds)
        self.step_delay = step_delay
        self.demos_asked = []  # (seed, reset's demo=k) for each reset

    def reset(self, seed, tasks, demo=None):
        self.demos_asked.append((seed, demo))
        rng = np.random.default_rng(1000 + seed)
        self.seed = seed
        self.t = 0.0
        self.X_WE = _pose(rng, (0.4, 0.0, 0.5), 0.1)
        self.gripper = 0.0
        self.aff = {"mug_handle": _pose(rng, (0.6, 0.2, 0.1), 0.1),
                    "cup_rim": _pose(rng, (0.6, -0.2, 0.1), 0.1)}
        return self._obs()

    def _obs(self):
        return Obs(t=self.t, X_WE=self.X_WE.copy(), gripper=self.gripper,
                   q=np.sin(self.t + np.arange(7)), X_WB=np.eye(4),
                   affordances={k: v.copy() for k, v in self.aff.items()},
                   tools={"ee": self.X_WE.copy(), "spout": self.X_WE @ X_ES})

    def step(self, X_WE_target, gripper_cmd):
        if self.step_delay:
            time.sleep(self.step_delay)
        X = np.array(X_WE_target, dtype=np.float64)
        X[:3, 3] = 0.5 * (self.X_WE[:3, 3] + X[:3, 3])
        self.X_WE = X
        self.gripper = float(gripper_cmd)
        self.t += 1.0 / self.fps
        self.aff["mug_handle"][:3, 3] += 0.0005  # the object drifts a little
        return self._obs(), {}

    def subtask_success(self, name):
        return self.seed not in self.fail_seeds

    def outcome(self, name):
        return "success" if self.subtask_success(name) else "dropped"


class Demo:
    def __init__(self, name, rng):
        self.spec = SUBTASKS[name]
        self.n = int(rng.integers(18, 26))
        self.k = 0
        self.offset = rng.normal(0, 0.01, 3) + [0.05, 0, 0]

    @property
    def done(self):
        return self.k >= self.n

    def act(self, obs):
        X_WA = obs.affordances[self.spec.affordance]
        goal = X_WA[:3, 3] + X_WA[:3, :3] @ self.offset
        s = (self.k + 1) / self.n
        target = obs.X_WE.copy()
        target[:3, 3] = (1 - s) * obs.X_WE[:3, 3] + s * goal
        self.k += 1
        return target, float(s > 0.8)


def make_demonstrator(name, rng):
    return Demo(name, rng)
