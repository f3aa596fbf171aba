"""Rerun logging of afford's frames, trajectories, action chunks and progress.

Entity paths (``{ep}`` is ``ep000``, ``ep001``, ... for recorded episodes and
``live`` for a running robot)::

    world/{ep}/ee                        end effector E (transform + axes)
    world/{ep}/tools/{tool}              tool frames T
    world/{ep}/affordances/{name}        affordance frames A
    world/{ep}/frames/{subtask}          the sub-task's reference frame (the oriented
                                         frame O for "oriented"), anchored at its start
    world/{ep}/trajectories/{subtask}    the tool's path in the world (line strip)
    frames/{subtask}/{ep}                the same path expressed in the anchored frame:
                                         episodes line up along its x (funnel) axis
    world/{ep}/target                    the target just sent (live)
    world/{ep}/actions                   the predicted action chunk in the world (live)
    progress/{subtask}/{ep}              self-progress (labels t/(T-1) for a recording,
                                         the policy's prediction live)
    gripper/{ep}                         gripper state

Times are on the ``t`` timeline (seconds since the episode or run started).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from afford.compose.robot import PolicyWrapper
from afford.frames import (
    AffordanceHold,
    ToolRelease,
    invert_pose,
    make_representation,
    seen_affordances,
    seen_tools,
)

AXIS_LENGTH = {"ee": 0.06, "tool": 0.05, "affordance": 0.05, "frame": 0.1}


def import_rerun():
    try:
        import rerun as rr
    except ImportError as exc:
        raise ImportError("the viewer needs rerun: pip install 'afford[viz]' (rerun-sdk)") from exc
    return rr


class FrameView:
    """One rerun recording: spawns the viewer (``target="spawn"``), or saves to a
    ``.rrd`` file (``target`` a path) without any window."""

    def __init__(self, target="spawn", name: str = "afford"):
        self.rr = rr = import_rerun()
        self.rec = rr.RecordingStream("afford", recording_id=None)
        self.rec.send_recording_name(name)
        self.file = None  # the .rrd written, if any
        if target == "spawn":
            self.rec.spawn()
        else:
            self.file = Path(target)
            if self.file.suffix != ".rrd":
                raise ValueError(f"a saved view must end in .rrd, got {str(self.file)!r}")
            self.file.parent.mkdir(parents=True, exist_ok=True)
            self.rec.save(self.file)
        self.rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)

    def time(self, t: float) -> None:
        self.rec.set_time("t", duration=float(t))

    def pose(self, path: str, X, axis_length: float) -> None:
        X = np.asarray(X, dtype=np.float64)
        self.rec.log(path, self.rr.Transform3D(translation=X[:3, 3], mat3x3=X[:3, :3]),
                     self.rr.TransformAxes3D(axis_length))

    def path(self, entity: str, points, static: bool = True) -> None:
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        if len(pts) >= 2:
            self.rec.log(entity, self.rr.LineStrips3D([pts]), static=static)

    def scalar(self, entity: str, value: float) -> None:
        self.rec.log(entity, self.rr.Scalars(float(value)))

    def points(self, entity: str, points, radius: float = 0.004) -> None:
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        self.rec.log(entity, self.rr.Points3D(pts, radii=radius))

    def state(self, ep: str, X_WE, tools: dict, affordances: dict, gripper: float | None = None) -> None:
        self.pose(f"world/{ep}/ee", X_WE, AXIS_LENGTH["ee"])
        for k, X in tools.items():
            if k != "ee":
                self.pose(f"world/{ep}/tools/{k}", X, AXIS_LENGTH["tool"])
        for k, X in affordances.items():
            self.pose(f"world/{ep}/affordances/{k}", X, AXIS_LENGTH["affordance"])
        if gripper is not None:
            self.scalar(f"gripper/{ep}", gripper)

    def close(self) -> None:
        self.rec.flush()
        self.rec.disconnect()


def log_episode(view: FrameView, ep, representation: str = "oriented", name: str | None = None) -> None:
    """Every step of a recorded :class:`afford.data.Episode`: frames, paths, progress."""
    rep = make_representation(representation)
    key = name or f"ep{(ep.index if ep.index is not None else 0):03d}"
    t0 = float(ep.timestamp[0])
    for label, a, b in ep.segments():
        spec = ep.subtasks[label]
        X_WA, X_WT = ep.affordances[spec["affordance"]], ep.tools[spec["tool"]]
        anchor = rep.anchor(X_WA[a], X_WT[a][:3, 3])
        X_WR = rep.reference(anchor, seen_affordances(X_WA[a:b], ep.X_WE[a:b], ep.gripper[a:b]),
                             ep.X_WE[a:b])
        p_RT = (invert_pose(X_WR) @ seen_tools(X_WT[a:b], ep.X_WE[a:b], ep.gripper[a:b]))[:, :3, 3]
        for k in range(a, b):
            view.time(float(ep.timestamp[k]) - t0)
            view.state(key, ep.X_WE[k], {n: v[k] for n, v in ep.tools.items()},
                       {n: v[k] for n, v in ep.affordances.items()}, float(ep.gripper[k]))
            view.pose(f"world/{key}/frames/{label}", X_WR[k - a], AXIS_LENGTH["frame"])
            view.scalar(f"progress/{label}/{key}", (k - a) / max(b - a - 1, 1))
        view.path(f"world/{key}/trajectories/{label}", X_WT[a:b, :3, 3])
        view.path(f"frames/{label}/{key}", p_RT)


def log_dataset(root, target, representation: str = "oriented", episodes=None) -> FrameView:
    """Log ``episodes`` (default all) of the dataset at ``root``; returns the closed view."""
    from afford.data.storage import Dataset

    ds = Dataset(root)
    if len(ds) == 0:
        raise ValueError(f"{root}: the dataset holds no episodes")
    chosen = range(len(ds)) if episodes is None else list(episodes)
    for i in chosen:
        if not 0 <= i < len(ds):
            raise ValueError(f"episode {i} out of range: {root} holds {len(ds)} episodes")
    view = FrameView(target, name=f"dataset {Path(root).name}")
    for i in chosen:
        log_episode(view, ds.episode(i), representation)
    view.close()
    return view


class RunView:
    """Streams a running robot: wraps the robot (states, targets, sub-task frames) and
    the policies (predicted action chunks, progress) without touching the runner."""

    def __init__(self, view: FrameView, ep: str = "live"):
        self.view = view
        self.ep = ep
        self.state = None
        self.subtask = None
        self.anchor = None
        self.rep = None
        self.steps = {}
        self.seen = AffordanceHold()  # as the runner shows a carried target
        self.tool = ToolRelease()  # and a released tool

    @classmethod
    def open(cls, target, name: str = "afford run") -> RunView:
        return cls(FrameView(target, name=name))

    def wrap(self, robot, spec):
        self.rep = make_representation(spec.representation)
        self.steps = {s.name: s for s in spec.subtasks}
        return _ViewedRobot(robot, self)

    def wrap_policies(self, policies: dict) -> dict:
        return {name: _ViewedPolicy(p, self) for name, p in policies.items()}

    def begin(self, name: str) -> None:
        """The runner anchors sub-task ``name`` on the last observed state: do the same."""
        self.subtask = name
        self.seen = AffordanceHold()
        self.tool = ToolRelease()
        step, s = self.steps.get(name), self.state
        if step is None or s is None or step.affordance not in s.affordances or step.tool not in s.tools:
            self.anchor = None
            return
        self.anchor = self.rep.anchor(s.affordances[step.affordance], s.tools[step.tool][:3, 3])

    def observed(self, state) -> None:
        self.state = state
        v = self.view
        v.time(state.t)
        v.state(self.ep, state.X_WE, state.tools, state.affordances, state.gripper)
        step = self.steps.get(self.subtask)
        if self.anchor is not None and step.affordance in state.affordances:
            X_WA = self.seen(state.affordances[step.affordance], state.X_WE, state.gripper)
            X_WR = self.rep.reference(self.anchor, X_WA, state.X_WE)
            v.pose(f"world/{self.ep}/frames/{self.subtask}", X_WR, AXIS_LENGTH["frame"])
            X_RT = invert_pose(X_WR) @ self.tool(state.tools[step.tool], state.X_WE, state.gripper)
            v.points(f"frames/{self.subtask}/{self.ep}", X_RT[:3, 3])

    def commanded(self, X_WE_target) -> None:
        self.view.points(f"world/{self.ep}/target", np.asarray(X_WE_target)[:3, 3], radius=0.006)

    def predicted(self, actions) -> None:
        s, step = self.state, self.steps.get(self.subtask)
        a = np.asarray(actions, dtype=np.float64)
        if self.anchor is None or s is None or not np.all(np.isfinite(a)):
            return
        X_WA = self.seen(s.affordances[step.affordance], s.X_WE, s.gripper)
        decoded = self.rep.decode_actions(self.anchor, a, X_WA, s.X_WE)
        self.view.path(f"world/{self.ep}/actions", decoded.X_WE[:, :3, 3], static=False)
        self.view.scalar(f"progress/{self.subtask}/{self.ep}", float(decoded.progress[0]))

    def close(self) -> None:
        self.view.close()


class _ViewedRobot:
    def __init__(self, robot, run_view: RunView):
        self.robot = robot
        self.run_view = run_view

    def observe(self):
        state = self.robot.observe()
        self.run_view.observed(state)
        return state

    def command(self, X_BE_target, gripper):
        if self.run_view.state is not None:
            self.run_view.commanded(self.run_view.state.X_WB @ X_BE_target)
        return self.robot.command(X_BE_target, gripper)

    def begin_subtask(self, name: str) -> None:
        self.run_view.begin(name)
        if hasattr(self.robot, "begin_subtask"):
            self.robot.begin_subtask(name)

    def __getattr__(self, name):  # start(), close(), evaluate(), ... of the inner robot
        return getattr(self.robot, name)


class _ViewedPolicy(PolicyWrapper):
    def __init__(self, policy, run_view: RunView):
        super().__init__(policy)
        self.run_view = run_view

    def act(self, obs_history, images=None):
        actions = self.policy.act(obs_history) if images is None else self.policy.act(obs_history, images=images)
        self.run_view.predicted(actions)
        return actions
