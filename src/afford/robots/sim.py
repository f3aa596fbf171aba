"""The simulated tea world as a :class:`afford.compose.Robot`."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from afford.compose.robot import RobotError, RobotState
from afford.sim.catalog import CONTROL_DT


class SimRobot:
    """Drives ``afford.sim.TeaWorld`` through the runner's Robot protocol.

    Affordance poses come from simulator truth unless a ``tracker`` is given:
    a callable ``tracker(env, obs) -> (affordances: dict, lost: set)`` (the
    marker-based perception pipeline provides one). ``video_camera`` records an
    RGB frame per control tick for :meth:`save_video`. ``cameras`` are rendered into each
    observation (``RobotState.images``) for an image-based policy.
    """

    control_dt = CONTROL_DT  # one command() = one tick of the world (the runner paces rate_hz on it)

    def __init__(self, env, obs, tracker=None, video_camera: str | None = None, on_tick=None,
                 cameras=()):
        self.env = env
        self.cameras = tuple(cameras)
        self.obs = obs
        self.tracker = tracker
        self.video_camera = video_camera
        self.on_tick = on_tick  # callable(env, obs) after each tick, e.g. to disturb objects
        self.frames: list[np.ndarray] = []
        self.gripper_cmd = 0.0  # the last gripper command (a homing move keeps it)
        self.events: dict[str, int] = {}
        self.closed = False
        if video_camera:
            self.frames.append(env.render(video_camera)[video_camera])

    def observe(self) -> RobotState:
        obs = self.obs
        if self.tracker is not None:
            affordances, lost = self.tracker(self.env, obs)
        else:
            affordances, lost = obs.affordances, ()
        return RobotState(
            t=float(obs.t),
            X_WE=obs.X_WE,
            gripper=float(obs.gripper),
            tools=obs.tools,
            affordances=affordances,
            X_WB=obs.X_WB,
            lost=frozenset(lost),
            images={cam: self.env.render(cam)[cam] for cam in self.cameras},
        )

    def start(self) -> None:
        """Nothing to connect: the world was reset by whoever made this adapter."""
        self.closed = False

    def close(self) -> None:
        """Refuse further commands (as a real arm's adapter does once stopped)."""
        self.closed = True

    def recover(self) -> bool:
        """The simulator has no error state to clear."""
        return True

    def command(self, X_BE_target, gripper) -> None:
        if self.closed:
            raise RobotError("the simulated robot was closed; call start() before commanding it")
        self.gripper_cmd = float(gripper)
        X_WE_target = self.obs.X_WB @ X_BE_target
        self.obs, info = self.env.step(X_WE_target, float(gripper))
        for name, flag in (info.get("events") or {}).items():
            if flag:
                self.events[name] = self.events.get(name, 0) + 1
        if self.on_tick is not None:
            self.on_tick(self.env, self.obs)
        if self.video_camera:
            self.frames.append(self.env.render(self.video_camera)[self.video_camera])

    def check_target(self, X_BE_target) -> str | None:
        """Refuse a target the arm would reach only by driving a joint past its limit
        (``afford.robots.panda_limits``; the runner asks before sending each target)."""
        from afford.robots.panda_limits import joint_limit_problem

        return joint_limit_problem(self.obs.q, X_BE_target)

    def home(self, subtask: str) -> None:
        """Move the arm to the homed start of ``subtask``'s demonstrations (facing its
        object), along ``TeaWorld.homing_path``, the gripper as it was last commanded."""
        for X_BE in self.env.homing_path(subtask):
            self.command(X_BE, self.gripper_cmd)
        self.env.note_start(subtask)  # the sub-task's turn is judged from where it begins

    def begin_subtask(self, name: str) -> None:
        self.env.begin_subtask(name)  # failure events count for the sub-task now running

    def evaluate(self, subtask: str) -> bool:
        return bool(self.env.subtask_success(subtask))

    def save_video(self, path, fps: float = 10.0) -> Path:
        import imageio.v3 as iio  # only for videos (imageio loads ffmpeg plugins)

        if not self.frames:
            raise ValueError("no frames recorded: create the SimRobot with video_camera=...")
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        iio.imwrite(path, np.stack(self.frames), fps=fps, codec="libx264")
        return path
