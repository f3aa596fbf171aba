"""World manipulations a bench cell applies while the policies run: typed settings.

A :class:`Disturbance` moves a sub-task's target object once, part-way through it (the
paper's disturbance figure); a :class:`BaseMotion` drives the mobile base during
execution. Both are frozen dataclasses that a :class:`afford.bench.engine.cells.Cell`
holds and puts in its cache key; calling one builds a fresh ``on_tick(env, obs)`` hook
for one episode (``afford.evaluation.evaluate(make_on_tick=...)``), so hooks may keep
per-episode state. This module imports nothing of the bench, so the engine
(``experiments``) and the benches that offer these settings (``disturbance``,
``moving_base``) both import it without a cycle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from afford.errors import InputError

SHIFT_FRAMES = ("world", "approach")


@dataclass(frozen=True)
class DisturbanceTarget:
    """What a disturbance of one sub-task moves, and its default push."""

    obj: str  # the sub-task's target object (a body of afford.sim.TeaWorld)
    at_s: float  # seconds after the sub-task begins
    shift: tuple[float, float]  # metres, in ``frame``
    turn_deg: float  # yaw added to the object
    frame: str
    grasped: bool  # the sub-task closes the gripper on this object
    tasks: tuple[str, ...]  # what is run: the sub-task alone or a composite that has it
    undo: bool = False  # turn the object back by what it was turned since the sub-task began
    # at_s counts from the moment the hand has let go of the object (the gripper opened
    # after closing on it) and risen this site's height + CLEAR_ABOVE, not from the start
    after_release_above: str | None = None


UNDO_MIN_TURN = math.radians(20)  # an undo needs this much rotation to take back
CLEAR_ABOVE = 0.02  # metres the hand is above the released object's top before it is moved

TARGETS = {
    # T1 (rotate and grasp) opens cup rearrangement: once the hand has turned the cup, let
    # go of it and risen over the rim, the cup is turned back to its starting yaw (the
    # paper's disturbance figure: the rotation is undone), and the composite shows
    # whether the whole task survives. A fixed time would catch most learned episodes
    # with the cup still pinched, or not yet turned.
    "T1": DisturbanceTarget("cup", 0.0, (0.0, 0.0), 0.0, "world", grasped=True, tasks=("T1", "T2"),
                            undo=True, after_release_above="cup_center"),
    # T2 alone starts with the cup already in the hand (the simulator stages it with the
    # scripted T1): every episode is disturbed, not only those whose learned T1 grasp held.
    "T2": DisturbanceTarget("saucer", 3.0, (0.12, 0.0), 0.0, "approach", grasped=False, tasks=("T2",)),
}


@dataclass(frozen=True)
class Disturbance:
    """``at_s`` seconds after ``subtask`` begins (or, with ``after_release``, after the hand
    let go of the object and rose clear of it), push its target object by ``shift`` metres
    (in ``frame``: world, or approach = x away from the gripper, y to its left) and turn it
    by ``turn_rad``. The object is left alone if it is in the hand or the gripper is closing
    on it: a human would not yank it out of the hand. A hook that moved the object says
    when in its ``disturbed_at`` (seconds from the episode's start)."""

    subtask: str
    at_s: float
    shift: tuple[float, float]
    turn_rad: float
    frame: str
    # instead of ``turn_rad``: turn the object back to its yaw when the sub-task began
    # (left alone if it turned less than UNDO_MIN_TURN by then)
    undo: bool = False
    after_release: bool = False

    def __post_init__(self):
        if self.subtask not in TARGETS:
            raise InputError(f"no disturbance for sub-task {self.subtask!r}; choose from {tuple(TARGETS)}")
        if self.frame not in SHIFT_FRAMES:
            raise InputError(f"unknown shift frame {self.frame!r}; choose from {SHIFT_FRAMES}")
        if self.after_release and TARGETS[self.subtask].after_release_above is None:
            raise InputError(f"the disturbance of {self.subtask} has no release to wait for; use a time")
        if not (math.isfinite(self.at_s) and self.at_s >= 0):
            raise InputError(f"a disturbance's time must be >= 0 seconds, got {self.at_s}")
        shift = tuple(float(v) for v in self.shift)
        if len(shift) != 2 or not all(math.isfinite(v) for v in shift) or not math.isfinite(self.turn_rad):
            raise InputError(f"a disturbance needs a finite 2-D shift and turn, got {self.shift}, {self.turn_rad}")
        object.__setattr__(self, "shift", shift)  # lists from JSON compare equal to tuples
        object.__setattr__(self, "at_s", float(self.at_s))
        object.__setattr__(self, "turn_rad", float(self.turn_rad))

    @classmethod
    def default(cls, subtask: str = "T1", **changes) -> Disturbance:
        """The default push of ``subtask`` (:data:`TARGETS`), with ``changes`` applied."""
        if subtask not in TARGETS:
            raise InputError(f"no disturbance for sub-task {subtask!r}; choose from {tuple(TARGETS)}")
        t = TARGETS[subtask]
        fields = {"at_s": t.at_s, "shift": t.shift, "turn_rad": math.radians(t.turn_deg), "frame": t.frame,
                  "undo": t.undo, "after_release": t.after_release_above is not None}
        fields.update({k: v for k, v in changes.items() if v is not None})
        return cls(subtask=subtask, **fields)

    @property
    def target(self) -> DisturbanceTarget:
        return TARGETS[self.subtask]

    def __call__(self):
        """A fresh ``on_tick(env, obs)`` hook for one episode."""
        s = self.target
        dx, dy = self.shift
        done = closed = False
        yaw0 = None  # the object's yaw when the sub-task began (for an undo)
        released = None  # when the hand had let go of the object and risen clear of it

        def on_tick(env, obs):
            nonlocal done, yaw0, closed, released
            start = env.subtask_start_time(self.subtask) if obs.task == self.subtask else None
            if start is not None and yaw0 is None:
                X0 = env.body_pose(s.obj)
                yaw0 = float(np.arctan2(X0[1, 0], X0[0, 0]))
            if done or start is None:
                return
            if self.after_release:
                if released is None:
                    closed |= obs.gripper > 0.5
                    above = obs.X_WE[2, 3] > obs.affordances[s.after_release_above][2, 3] + CLEAR_ABOVE
                    if closed and obs.gripper < 0.5 and obs.scene.get("held") != s.obj and above:
                        released = obs.t
                if released is None or obs.t - released < self.at_s:
                    return
            elif obs.t - start < self.at_s:
                return
            done = True
            if obs.scene.get("held") == s.obj or (s.grasped and obs.gripper > 0.5):
                return
            X = env.body_pose(s.obj)
            push = np.array([dx, dy])
            if self.frame == "approach":  # x: from the gripper toward the object, horizontally
                away = X[:2, 3] - obs.X_WE[:2, 3]
                away /= max(np.linalg.norm(away), 1e-9)
                push = dx * away + dy * np.array([-away[1], away[0]])
            yaw = float(np.arctan2(X[1, 0], X[0, 0]))
            turn = self.turn_rad
            if self.undo:
                turn = float((yaw0 - yaw + np.pi) % (2 * np.pi) - np.pi)
                if abs(turn) < UNDO_MIN_TURN:
                    return  # not turned far enough yet to take back
            env.place_object(s.obj, X[0, 3] + push[0], X[1, 3] + push[1], yaw + turn)
            on_tick.disturbed_at = obs.t

        on_tick.disturbed_at = None
        return on_tick


@dataclass(frozen=True)
class BaseMotion:
    """Drive the mobile base back and forth (``speed`` m/s) and turn it (``turn`` rad/s),
    sinusoidally with ``period_s``."""

    speed: float = 0.04
    turn: float = 0.08
    period_s: float = 4.0

    def __post_init__(self):
        if not all(math.isfinite(v) for v in (self.speed, self.turn, self.period_s)) or self.period_s <= 0:
            raise InputError(f"base motion needs finite speeds and a positive period, got {self}")

    def __call__(self):
        """A fresh ``on_tick(env, obs)`` hook for one episode."""

        def on_tick(env, obs):
            w = 2 * np.pi * obs.t / self.period_s
            env.set_base_velocity(self.speed * np.sin(w), 0.5 * self.speed * np.cos(w), self.turn * np.sin(w))

        return on_tick
