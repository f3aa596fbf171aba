"""The one interface between the runner and whatever moves: simulator or robot.

A real-robot adapter implements :class:`Robot`:

* ``observe()`` returns a :class:`RobotState` -- the latest EE pose, gripper
  state, every tool frame (``"ee"`` at least; a held tool's frame from forward
  kinematics plus the grasp) and every tracked affordance frame in the world
  (or odometry/map) frame W, plus the names of affordances whose tracking is
  currently lost; for an image-based policy, also ``images``, the latest frame of each
  camera it sees (camera -> H x W x 3 uint8).
* ``command(X_BE_target, gripper)`` sends one end-effector pose target in the
  robot *base* frame B and a gripper command in [0, 1] (1 = close), then returns
  once the next control tick is due (a simulator steps its physics for one tick;
  a real adapter sleeps to hold the rate, e.g. 10 Hz). A Cartesian impedance
  controller behind it tracks the target.

Nothing else is required. Optional methods:

* ``begin_subtask(name)``, called when the runner starts each sub-task (the
  simulator uses it to attribute failure events to the sub-task running at the
  time; a real adapter may log it);
* ``evaluate(subtask)``, used where success can be judged by the machine (the
  simulator's success predicates);
* ``check_target(X_BE_target) -> str | None``, asked before each target is sent: a
  reason (a joint limit its IK would cross, say) makes the runner refuse the target
  and hold;
* ``home(subtask)``, needed only by a spec with ``home_first`` sub-tasks: move the
  arm (its own joint motion, gripper as it is) to the pose the demonstrations of
  ``subtask`` began from, and return once it is there;
* ``start()`` (connect, clear errors, start the controller), ``close()`` (bring
  the arm to rest and release it; must be safe to call twice and after a
  failure) and ``recover() -> bool`` (clear a robot error so that ``start()``
  can run again). Whoever drives a robot calls them through :func:`start_robot`
  and :func:`close_robot`, which do nothing for an adapter that lacks them.

An adapter whose controller fails mid-run raises :class:`RobotError` from
``command()`` or ``observe()`` *after* it has brought the arm to rest, so a
caller only has to report the message.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np


@dataclass
class RobotState:
    t: float
    X_WE: np.ndarray
    gripper: float
    tools: dict[str, np.ndarray]
    affordances: dict[str, np.ndarray]
    X_WB: np.ndarray = field(default_factory=lambda: np.eye(4))
    lost: frozenset[str] = frozenset()
    images: dict[str, np.ndarray] = field(default_factory=dict)  # camera -> H x W x 3 uint8


@runtime_checkable
class Robot(Protocol):
    def observe(self) -> RobotState: ...

    def command(self, X_BE_target: np.ndarray, gripper: float) -> None: ...


class RobotError(RuntimeError):
    """The robot refused to move or its controller failed; the arm has been stopped."""


def start_robot(robot) -> None:
    """``robot.start()`` where the adapter has one (connect, clear errors, start control)."""
    if hasattr(robot, "start"):
        robot.start()


def close_robot(robot) -> None:
    """``robot.close()`` where the adapter has one (stop the arm, release the robot)."""
    if hasattr(robot, "close"):
        robot.close()


@runtime_checkable
class SubPolicy(Protocol):
    """What the runner needs of a trained policy (``afford.policy.Policy`` is one).

    Optional: ``tool_grasp``, the demonstrations' mean hand-to-tool pose (4, 4) or None,
    which the runner's tool retargeting uses where the tool is an object in the hand;
    ``affordance_bearing``, the demonstrations' mean bearing of the affordance from the tool
    (radians) or None, at which the runner shows a round affordance (``symmetric_affordance``);
    ``progress_input`` (default False): the policy wants, as the last dimension of each
    state, the progress it predicted for the step before (``state_dim`` counts it);
    ``quickest_reversal``, per way the gripper goes (``"open"``, ``"close"``), the shortest
    time (s) its demonstrations took to undo a gripper change, which the latch waits for;
    ``cameras`` (default none): an image-based policy's cameras, whose frames of the observed
    steps ``act`` then takes as ``images`` (camera -> (obs_horizon, H, W, 3)).
    """

    representation: str
    state_dim: int

    def act(self, obs_history: np.ndarray, images=None) -> np.ndarray:
        """(obs_horizon, state_dim) raw states -> (n_execute, 11) raw actions."""
        ...


class PolicyWrapper:
    """Base of a policy that wraps another (seeded sampling, a viewer) and overrides ``act``:
    whatever else the runner asks of it (``obs_horizon``, ``tool_grasp``,
    ``affordance_bearing``, ``progress_input``, ...) is the wrapped policy's, so no wrapper can hide one."""

    def __init__(self, policy):
        self.policy = policy
        self.representation = policy.representation
        self.state_dim = policy.state_dim

    def __getattr__(self, name):
        if name == "policy":  # not set yet (e.g. while unpickling): no recursion
            raise AttributeError(name)
        return getattr(self.policy, name)
