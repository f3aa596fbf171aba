"""The world adapter on a stand-in world that answers like TeaWorld (duck typing)."""

from __future__ import annotations

import numpy as np

from afford.frames import make_pose, rotation_angle
from afford.perception import PinholeCamera, look_at
from afford.perception.sim_adapter import SimMarkerPerception
from afford.perception.synthetic import render_marker_scene


class FakeWorld:
    def __init__(self):
        self.X_WO = make_pose(np.eye(3), [0.02, 0.0, 0.0])
        self.X_OM = make_pose(np.eye(3), [0.0, 0.0, 0.05])
        self.X_MA = make_pose(np.eye(3), [0.04, 0.0, -0.02])
        self.cams = {
            "front": PinholeCamera.from_fov(640, 480, 45, look_at([0.3, -0.2, 0.4], [0, 0, 0])),
            "wrist": PinholeCamera.from_fov(640, 480, 45, look_at([-0.1, -0.3, 0.4], [0, 0, 0])),
        }

    def marker_layout(self):
        return {"dictionary": "DICT_4X4_50",
                "objects": {"cup": {"id": 1, "side_m": 0.05, "X_OM": self.X_OM,
                                    "X_MA": {"cup_handle": self.X_MA}}},
                "cameras": self.camera_info()}

    def camera_info(self):
        return {n: {"K": c.K, "X_WC": c.X_WC, "width": c.width, "height": c.height}
                for n, c in self.cams.items()}

    def render(self, camera):
        img = render_marker_scene(self.cams[camera], [(1, 0.05, self.X_WO @ self.X_OM)])
        return {camera: np.repeat(img[..., None], 3, axis=2)}


def test_sim_marker_perception_tracks_world_affordances():
    world = FakeWorld()
    perception = SimMarkerPerception(world, ("front", "wrist"), upright_prior=True)
    out = perception.update(0.0)["cup_handle"]
    X_true = world.X_WO @ world.X_OM @ world.X_MA
    assert not out.lost and set(out.cameras) == {"front", "wrist"}
    assert np.linalg.norm(out.X_WA[:3, 3] - X_true[:3, 3]) < 0.004
    assert np.rad2deg(rotation_angle(out.X_WA[:3, :3], X_true[:3, :3])) < 1.0
    # The wrist camera moves: the adapter must pick up its new extrinsics each frame.
    world.cams["wrist"] = world.cams["wrist"].with_pose(look_at([0.0, -0.35, 0.35], [0, 0, 0]))
    world.X_WO = make_pose(np.eye(3), [0.05, 0.02, 0.0])
    out = perception.update(0.1)["cup_handle"]
    X_true = world.X_WO @ world.X_OM @ world.X_MA
    assert np.linalg.norm(out.X_WA[:3, 3] - X_true[:3, 3]) < 0.004
    assert set(perception.affordance_poses({"cup_handle": out})) == {"cup_handle"}


def test_perceived_robot_replaces_truth_with_tracked_poses():
    from dataclasses import dataclass, field

    from afford.perception.sim_adapter import PerceivedRobot

    @dataclass
    class State:  # the fields the runner's RobotState has that matter here
        t: float
        affordances: dict
        lost: frozenset = field(default_factory=frozenset)

    world = FakeWorld()
    truth = world.X_WO @ world.X_OM @ world.X_MA

    class Inner:
        def __init__(self):
            self.t, self.commands = 0.0, []

        def observe(self):
            return State(self.t, {"cup_handle": truth, "saucer_center": np.eye(4)})

        def command(self, X, g):
            self.commands.append(g)

        def evaluate(self, name):
            return name == "ok"

    inner = Inner()
    robot = PerceivedRobot(inner, SimMarkerPerception(world, ("front",), max_unseen_s=0.2))
    s = robot.observe()
    assert set(s.affordances) == {"cup_handle"} and not s.lost
    assert 0 < np.linalg.norm(s.affordances["cup_handle"][:3, 3] - truth[:3, 3]) < 0.004
    robot.command(np.eye(4), 1.0)
    assert inner.commands == [1.0] and robot.evaluate("ok")
    # The marker disappears (e.g. occluded by the arm): held pose, then reported lost.
    world.render = lambda cam: {cam: np.full((480, 640, 3), 110, np.uint8)}
    inner.t = 0.1
    assert not robot.observe().lost
    inner.t = 0.5
    s = robot.observe()
    assert s.lost == {"cup_handle"} and "cup_handle" in s.affordances
    keep = PerceivedRobot(inner, SimMarkerPerception(FakeWorld(), ("front",)), keep_untracked=True)
    assert set(keep.observe().affordances) == {"cup_handle", "saucer_center"}
