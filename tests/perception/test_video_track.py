"""The marker tracker over a recorded video: per-frame poses, held over short losses,
an error for long ones and for frames never seen; a camera on the end effector."""

import numpy as np
import pytest

from afford.frames import invert_pose, make_pose, rotation_angle
from afford.perception import MarkerLayout, PinholeCamera, look_at
from afford.perception.synthetic import render_marker_scene
from afford.perception.video_track import hold_through_gaps, load_camera, load_layout, track_video

LAYOUT = {"tracker": {"upright_prior": True},
          "objects": {"cup": {"markers": [{"id": 1, "length": 0.05}],
                              "affordances": [{"name": "cup_handle", "xyz": [0.04, 0.0, -0.02]}]}}}


def _cup(k):
    """The cup (marker frame = object frame) sliding along x and turning about z."""
    R = make_pose(np.array([[np.cos(0.05 * k), -np.sin(0.05 * k), 0], [np.sin(0.05 * k), np.cos(0.05 * k), 0],
                            [0, 0, 1.0]]), [0.01 * k, 0.0, 0.0])
    return R


def _video(camera, blank=(), T=8):
    frames = []
    for k in range(T):
        img = render_marker_scene(camera, [] if k in blank else [(1, 0.05, _cup(k))])
        frames.append(np.repeat(img[..., None], 3, axis=2))
    return np.stack(frames), np.arange(T) / 10.0


def _err(X, Y):
    return np.linalg.norm(X[:3, 3] - Y[:3, 3]), np.rad2deg(rotation_angle(X[:3, :3], Y[:3, :3]))


def test_poses_per_frame_held_over_short_losses():
    layout = load_layout(LAYOUT)
    cam = PinholeCamera.from_fov(640, 480, 45, look_at([0.3, -0.2, 0.4], [0, 0, 0]), name="front")
    frames, t = _video(cam, blank=(0, 4, 5))
    track = track_video(frames, t, layout, cam)
    assert track.seen["cup_handle"].tolist() == [k not in (0, 4, 5) for k in range(8)]
    X = hold_through_gaps(track, "cup_handle", max_gap_s=0.25)
    X_OA = layout.affordances["cup_handle"].X_OA
    for k in (1, 2, 3, 6, 7):
        dp, dr = _err(X[k], _cup(k) @ X_OA)
        assert dp < 0.003 and dr < 1.5, (k, dp, dr)
    np.testing.assert_array_equal(X[0], X[1])  # before the first sighting: the first observed pose
    np.testing.assert_array_equal(X[4], X[3])  # a loss: the last observed pose
    np.testing.assert_array_equal(X[5], X[3])
    with pytest.raises(ValueError, match=r"ep 3: 'cup_handle' unseen in steps 4..5 \(0.2 s > max_gap_s 0.15\)"):
        hold_through_gaps(track, "cup_handle", max_gap_s=0.15, what="ep 3: ")
    with pytest.raises(ValueError, match="no frame 'saucer'"):
        hold_through_gaps(track, "saucer", max_gap_s=1.0)


def test_a_frame_never_seen_is_an_error_with_the_reason():
    layout = load_layout(LAYOUT)
    cam = PinholeCamera.from_fov(320, 240, 45, look_at([0.3, -0.2, 0.4], [0, 0, 0]))
    frames, t = _video(cam, blank=range(4), T=4)
    with pytest.raises(ValueError, match=r"'cup_handle' was never seen in 4 frames \(cup: object never seen\)"):
        hold_through_gaps(track_video(frames, t, layout, cam), "cup_handle", max_gap_s=10.0)


def test_a_camera_on_the_end_effector_moves_with_it(tmp_path):
    layout = load_layout(LAYOUT)
    X_WE = [make_pose(np.eye(3), [0.25 - 0.03 * k, -0.2 + 0.01 * k, 0.35]) for k in range(5)]
    # mounted 5 cm behind and above the hand, looking at the cup from the start pose
    X_EC = invert_pose(X_WE[0]) @ look_at([0.3, -0.2, 0.4], [0, 0, 0])
    cam = PinholeCamera.from_fov(640, 480, 45, np.eye(4), name="wrist")
    frames = np.stack([np.repeat(render_marker_scene(cam.with_pose(X_WE[k] @ X_EC), [(1, 0.05, _cup(k))])[..., None],
                                 3, axis=2) for k in range(5)])
    spec = {**cam.to_dict(), "X_EC": X_EC.tolist()}
    del spec["X_WC"]
    cam2, X_EC2 = load_camera(spec)
    np.testing.assert_array_equal(X_EC2, X_EC)
    X = hold_through_gaps(track_video(frames, np.arange(5) / 10, layout, cam2, X_WE=X_WE, X_EC=X_EC2),
                          "cup_handle", 0.0)
    for k in range(5):
        dp, dr = _err(X[k], _cup(k) @ layout.affordances["cup_handle"].X_OA)
        assert dp < 0.003 and dr < 1.5, (k, dp, dr)
    with pytest.raises(ValueError, match="needs the end-effector pose of every frame"):
        track_video(frames, np.arange(5) / 10, layout, cam2, X_EC=X_EC2)
    with pytest.raises(ValueError, match="exactly one of X_WC .* and X_EC .*, got both"):
        load_camera({**spec, "X_WC": np.eye(4).tolist()})
    no_pose = {k: v for k, v in spec.items() if k != "X_EC"}
    with pytest.raises(ValueError, match="got neither"):  # not silently the identity
        load_camera(no_pose)
    with pytest.raises(ValueError, match=r"unknown field\(s\) \['XWC'\]"):
        load_camera({**no_pose, "XWC": np.eye(4).tolist()})
    with pytest.raises(ValueError, match="got 4 frames for 5 steps"):
        track_video(iter(frames[:4]), np.arange(5) / 10, layout, cam2, X_WE=X_WE, X_EC=X_EC2)
    assert isinstance(load_layout(LAYOUT), MarkerLayout)
    # Taken as fixed, the first frame's camera pose would put the later poses off by centimetres.
    fixed = hold_through_gaps(track_video(frames, np.arange(5) / 10, layout, cam2.with_pose(X_WE[0] @ X_EC)),
                              "cup_handle", 0.0)
    assert _err(fixed[4], _cup(4) @ layout.affordances["cup_handle"].X_OA)[0] > 0.05
