"""Marker perception for the simulated tea world (duck-typed: no ``afford.sim`` import).

The world provides ``marker_layout()`` (per object: its markers' ids, ``side_m`` and
``X_OM``, and ``X_OA`` per affordance), ``camera_info()`` (per camera: ``K``, ``X_WC`` in OpenCV
convention, ``width``, ``height``) and ``render(camera)``. :class:`SimMarkerPerception`
renders the chosen cameras, runs :class:`AffordanceTracker` on them and returns the
tracked affordance poses, so the runner can use them instead of ground truth.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from afford.perception.camera import PinholeCamera
from afford.perception.config import MarkerLayout
from afford.perception.tracker import AffordanceTracker, TrackedPose


def layout_from_marker_layout(marker_layout: dict, **tracker_settings) -> MarkerLayout:
    """A :class:`MarkerLayout` from a world's ``marker_layout()`` dictionary.

    Per object either ``markers`` (a list of ``{"id", "side_m", "X_OM"}``, any number
    of markers on the object) with ``X_OA`` (affordance poses in the object frame), or
    the single-marker form ``id``, ``side_m``, ``X_OM`` with ``X_MA`` (affordance
    poses in the marker frame)."""
    objects = {}
    for obj, spec in marker_layout["objects"].items():
        if "markers" in spec:
            markers = spec["markers"]
            X_OA = {name: np.asarray(X, dtype=np.float64) for name, X in spec["X_OA"].items()}
        else:
            markers = [spec]
            X_OM = np.asarray(spec["X_OM"], dtype=np.float64)
            X_OA = {name: X_OM @ np.asarray(X_MA, dtype=np.float64) for name, X_MA in spec["X_MA"].items()}
        objects[obj] = {
            "markers": [{"id": int(m["id"]), "length": float(m["side_m"]),
                         "matrix": np.asarray(m["X_OM"], dtype=np.float64).tolist()} for m in markers],
            "affordances": [{"name": name, "matrix": X.tolist()} for name, X in X_OA.items()],
        }
    settings = {"dictionary": marker_layout.get("dictionary", "DICT_4X4_50"), **tracker_settings}
    return MarkerLayout.from_dict({"tracker": settings, "objects": objects})


def cameras_from_info(camera_info: dict, names=None) -> dict[str, PinholeCamera]:
    names = list(camera_info) if names is None else list(names)
    out = {}
    for n in names:
        if n not in camera_info:
            raise ValueError(f"camera {n!r} not in camera_info; known: {sorted(camera_info)}")
        c = camera_info[n]
        out[n] = PinholeCamera(c["K"], c["width"], c["height"], c["X_WC"], name=n)
    return out


class SimMarkerPerception:
    """Tracked affordance poses of a simulated world from its rendered cameras."""

    def __init__(self, env, cameras=("front", "side"), **tracker_settings):
        self.env = env
        self.camera_names = tuple(cameras)
        self.layout = layout_from_marker_layout(env.marker_layout(), **tracker_settings)
        self.tracker = AffordanceTracker(self.layout,
                                         cameras_from_info(env.camera_info(), self.camera_names))

    def update(self, t: float) -> dict[str, TrackedPose]:
        info = self.env.camera_info()
        images = {}
        for n in self.camera_names:
            # Moving cameras (wrist) get their current extrinsics every frame.
            self.tracker.set_camera_pose(n, info[n]["X_WC"])
            images[n] = self.env.render(n)[n]
        return self.tracker.update(images, t)

    def affordance_poses(self, tracked: dict[str, TrackedPose]) -> dict[str, np.ndarray]:
        """Last known ``X_WA`` of every affordance that was seen at least once."""
        return {k: v.X_WA for k, v in tracked.items() if v.X_WA is not None}


def affordances_and_lost(tracked: dict[str, TrackedPose]) -> tuple[dict[str, np.ndarray], frozenset]:
    """What a runner state needs: last known ``X_WA`` per affordance and the lost names."""
    poses = {k: v.X_WA for k, v in tracked.items() if v.X_WA is not None}
    return poses, frozenset(k for k, v in tracked.items() if v.lost)


class PerceivedRobot:
    """Wraps a robot/simulator adapter so that ``observe()`` reports *tracked*
    affordance poses (and their loss) instead of ground truth.

    ``robot.observe()`` must return a state with ``t`` and ``affordances`` (and
    optionally ``lost``), e.g. ``afford.compose.robot.RobotState``; every other field
    and ``command()`` pass through. Affordances the layout does not cover are dropped
    unless ``keep_untracked`` (then they keep the inner robot's values).
    """

    def __init__(self, robot, perception: SimMarkerPerception, keep_untracked: bool = False):
        self.robot = robot
        self.perception = perception
        self.keep_untracked = keep_untracked
        self.last_tracked: dict[str, TrackedPose] = {}

    def observe(self):
        state = self.robot.observe()
        self.last_tracked = self.perception.update(float(state.t))
        poses, lost = affordances_and_lost(self.last_tracked)
        if self.keep_untracked:
            poses = {**{k: v for k, v in state.affordances.items() if k not in self.last_tracked},
                     **poses}
        lost = frozenset(lost | set(getattr(state, "lost", frozenset())))
        if dataclasses.is_dataclass(state):
            return dataclasses.replace(state, affordances=poses, lost=lost)
        state.affordances, state.lost = poses, lost
        return state

    def command(self, *args, **kwargs):
        return self.robot.command(*args, **kwargs)

    def __getattr__(self, name):  # evaluate(), close(), ... of the inner adapter
        return getattr(self.robot, name)
