"""Marker tracking on exact synthetic renders (homography-warped ArUco textures)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from afford.frames import invert_pose, make_pose, rotation_angle
from afford.perception import (
    LOST,
    STALE,
    TRACKING,
    AffordanceTracker,
    ArucoMarkerDetector,
    MarkerLayout,
    PinholeCamera,
    choose_solution,
    look_at,
    solve_marker_pose,
)
from afford.perception.synthetic import render_marker_scene

LAYOUT = {
    "tracker": {"max_unseen_s": 0.2, "max_reprojection_px": 2.0},
    "objects": {
        "cup": {
            "markers": [{"id": 3, "length": 0.05, "xyz": [0.0, 0.0, 0.06]}],
            "affordances": [
                {"name": "cup_handle", "xyz": [0.05, 0.0, 0.04], "euler_xyz_deg": [0, 0, 90]},
                {"name": "cup_rim", "xyz": [0.0, 0.0, 0.08]},
            ],
        },
        "teapot": {
            "markers": [{"id": 7, "length": 0.05, "xyz": [0.0, 0.0, 0.10],
                         "euler_xyz_deg": [0, 0, 30]}],
            "affordances": [{"name": "teapot_spout", "xyz": [0.1, 0.0, 0.0]}],
        },
    },
}


def deg(R_a, R_b):
    return float(np.rad2deg(rotation_angle(R_a, R_b)))


def two_cameras():
    a = PinholeCamera.from_fov(640, 480, 45, look_at([0.25, -0.2, 0.42], [0, 0, 0.05]), name="left")
    b = PinholeCamera.from_fov(640, 480, 45, look_at([-0.2, -0.25, 0.42], [0, 0, 0.05]),
                               name="right")
    return a, b


def marker_poses(layout, X_WO_by_object):
    return [
        (m.marker_id, m.length, X_WO_by_object[m.object_name] @ m.X_OM)
        for m in layout.markers.values()
        if m.object_name in X_WO_by_object
    ]


def random_object_pose(rng, p_xy_range=0.06, tilt_deg=25.0):
    R = Rotation.from_euler(
        "xyz", [rng.uniform(-tilt_deg, tilt_deg), rng.uniform(-tilt_deg, tilt_deg),
                rng.uniform(-180, 180)], degrees=True
    ).as_matrix()
    return make_pose(R, [rng.uniform(-p_xy_range, p_xy_range), rng.uniform(-0.05, 0.05), 0.0])


# ---------------------------------------------------------------- camera model
def test_project_backproject_roundtrip_with_distortion():
    K = np.array([[600.0, 0.0, 320.0], [0.0, 610.0, 240.0], [0.0, 0.0, 1.0]])
    cam = PinholeCamera(K, 640, 480, look_at([0.2, 0.1, 0.8], [0, 0, 0]),
                        dist=[0.08, -0.1, 0.001, -0.002, 0.02])
    rng = np.random.default_rng(0)
    p_W = rng.uniform(-0.2, 0.2, (50, 3))
    uv = cam.project(p_W)
    depth = (cam.X_CW[:3, :3] @ p_W.T).T[:, 2] + cam.X_CW[2, 3]
    back = cam.backproject(uv, depth)
    assert np.abs(back - p_W).max() < 1e-6


def test_depth_to_points_and_bad_input():
    cam = PinholeCamera.from_fov(64, 48, 60)
    depth = np.full((48, 64), 2.0)
    depth[0, 0] = 0.0  # invalid pixel is skipped
    pts, uv = cam.depth_to_points(depth, frame="camera")
    assert pts.shape == (64 * 48 - 1, 3)
    np.testing.assert_allclose(pts[:, 2], 2.0)
    f, (cx, cy) = cam.K[0, 0], cam.K[:2, 2]
    np.testing.assert_allclose(pts[:, 0], (uv[:, 0] - cx) / f * 2.0, atol=1e-12)
    np.testing.assert_allclose(pts[:, 1], (uv[:, 1] - cy) / f * 2.0, atol=1e-12)
    # Projecting the points again lands on their pixels.
    np.testing.assert_allclose(cam.project(pts), uv, atol=1e-9)
    with pytest.raises(ValueError, match="depth must have shape"):
        cam.depth_to_points(np.ones((10, 10)))
    with pytest.raises(ValueError, match="focal"):
        PinholeCamera(np.diag([0.0, 1.0, 1.0]), 10, 10)
    with pytest.raises(ValueError, match="width"):
        PinholeCamera.from_fov(0, 10, 60)


# ---------------------------------------------------------- single-marker pose
def test_single_marker_pose_accuracy():
    cam, _ = two_cameras()
    det = ArucoMarkerDetector()
    rng = np.random.default_rng(1)
    pos_err, rot_err = [], []
    for _ in range(12):
        X_WM = random_object_pose(rng)
        img = render_marker_scene(cam, [(5, 0.05, X_WM)], noise_std=2.0, rng=rng)
        found = det.detect(img)
        assert [d.marker_id for d in found] == [5]
        sols = solve_marker_pose(found[0].corners, 0.05, cam)
        assert len(sols) == 2 and sols[0].reprojection_px <= sols[1].reprojection_px
        X_est = cam.X_WC @ sols[0].X_CM
        pos_err.append(np.linalg.norm(X_est[:3, 3] - X_WM[:3, 3]))
        rot_err.append(deg(X_est[:3, :3], X_WM[:3, :3]))
    # ~0.5 m from the camera, 5 cm marker (~60 px): a few millimetres, about a degree.
    assert np.median(pos_err) < 0.0015 and max(pos_err) < 0.004, pos_err
    assert np.median(rot_err) < 0.7 and max(rot_err) < 1.5, rot_err


def test_choose_solution_prefers_prediction_over_reprojection():
    cam, _ = two_cameras()
    X_WM = make_pose(Rotation.from_euler("x", 20, degrees=True).as_matrix(), [0, 0, 0])
    img = render_marker_scene(cam, [(5, 0.05, X_WM)])
    sols = solve_marker_pose(ArucoMarkerDetector().detect(img)[0].corners, 0.05, cam)
    # Prediction equal to the worse-reprojection solution must select it.
    chosen, ratio = choose_solution(sols, sols[1].X_CM)
    assert chosen is sols[1] and 0.0 <= ratio <= 1.0
    chosen, _ = choose_solution(sols, None)
    assert chosen is sols[0]


def test_ambiguity_resolved_by_temporal_consistency():
    """A marker turning toward fronto-parallel far from the camera: per-frame lowest
    reprojection error picks the mirrored IPPE solution, the tracker does not."""
    cam = PinholeCamera.from_fov(640, 480, 45, look_at([0, 0, 1.0], [0, 0, 0], up=(0, 1, 0)),
                                 name="top")
    layout_dict = {
        "tracker": {"max_reprojection_px": 3.0},
        "objects": {"card": {"markers": [{"id": 3, "length": 0.05}],
                             "affordances": [{"name": "card_centre"}]}},
    }
    layout = MarkerLayout.from_dict(layout_dict)
    tracker = AffordanceTracker(layout, [cam])
    rng = np.random.default_rng(0)
    naive_err, tracked_err = [], []
    tilts = list(np.linspace(30, 4, 10)) + [4.0] * 20
    for k, tilt in enumerate(tilts):
        X_WM = make_pose(Rotation.from_euler("xyz", [tilt, 0, 20], degrees=True).as_matrix(),
                         [0.02, 0.01, 0.0])
        img = render_marker_scene(cam, [(3, 0.05, X_WM)], noise_std=3.0, rng=rng)
        out = tracker.update({"top": img}, t=0.05 * k)["card_centre"]
        assert out.status == TRACKING
        tracked_err.append(deg(out.X_WA[:3, :3], X_WM[:3, :3]))
        sols = solve_marker_pose(tracker.last_detections[0].corners, 0.05, cam)
        naive_err.append(deg((cam.X_WC @ sols[0].X_CM)[:3, :3], X_WM[:3, :3]))
    naive_err, tracked_err = np.array(naive_err), np.array(tracked_err)
    assert np.sum(naive_err[10:] > 6.0) >= 3, naive_err  # the ambiguity is real here
    assert tracked_err.max() < 4.0, tracked_err


def test_upright_prior_resolves_first_frame_ambiguity():
    """Small flat markers seen obliquely, no history: the lower-reprojection solution is
    sometimes the flipped one; the upright prior (objects stand on the table) is not."""
    cam = PinholeCamera.from_fov(640, 480, 45, look_at([0.6, 0, 0.6], [0, 0, 0]), name="c")
    layout = MarkerLayout.from_dict({
        "tracker": {"upright_prior": True, "min_side_px": 6.0, "max_reprojection_px": 3.0},
        "objects": {"o": {"markers": [{"id": 3, "length": 0.025}], "affordances": [{"name": "a"}]}},
    })
    rng = np.random.default_rng(0)
    naive, upright = [], []
    for _ in range(20):
        X_WM = make_pose(Rotation.from_euler("z", rng.uniform(-180, 180), degrees=True).as_matrix(),
                         [rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05), 0.0])
        img = render_marker_scene(cam, [(3, 0.025, X_WM)], noise_std=3.0, rng=rng)
        tracker = AffordanceTracker(layout, [cam])
        out = tracker.update({"c": img}, t=0.0)["a"]
        if not tracker.last_detections:
            continue
        sols = solve_marker_pose(tracker.last_detections[0].corners, 0.025, cam)
        naive.append(deg((cam.X_WC @ sols[0].X_CM)[:3, :3], X_WM[:3, :3]))
        upright.append(deg(out.X_WA[:3, :3], X_WM[:3, :3]))
    assert len(naive) >= 15
    assert sum(e > 10.0 for e in naive) >= 2, naive  # flips happen without the prior
    assert max(upright) < 8.0, upright


def test_tracker_two_cameras_affordance_accuracy():
    layout = MarkerLayout.from_dict(LAYOUT)
    cams = two_cameras()
    tracker = AffordanceTracker(layout, cams)
    rng = np.random.default_rng(2)
    pos_err, rot_err, n_both = [], [], 0
    for k in range(6):
        X_WO = {"cup": random_object_pose(rng, tilt_deg=15),
                "teapot": random_object_pose(rng, tilt_deg=15)}
        X_WO["teapot"][0, 3] += 0.15  # keep the objects apart
        images = {c.name: render_marker_scene(c, marker_poses(layout, X_WO), noise_std=2.0,
                                              rng=rng) for c in cams}
        tracker.reset()  # independent trials: no history
        out = tracker.update(images, t=float(k))
        for name, aff in layout.affordances.items():
            tp = out[name]
            assert not tp.lost and tp.status == TRACKING and tp.t == float(k)
            assert 0.0 < tp.quality <= 1.0
            X_true = X_WO[aff.object_name] @ aff.X_OA
            pos_err.append(np.linalg.norm(tp.X_WA[:3, 3] - X_true[:3, 3]))
            rot_err.append(deg(tp.X_WA[:3, :3], X_true[:3, :3]))
            assert set(tp.cameras) <= {"left", "right"} and tp.cameras
            n_both += len(tp.cameras) == 2
    assert n_both >= 9  # of 18: fusion was exercised (steep views are sometimes missed)
    assert np.median(pos_err) < 0.0015 and max(pos_err) < 0.004, pos_err
    assert np.median(rot_err) < 0.7 and max(rot_err) < 1.5, rot_err


def test_missing_marker_reports_tracking_loss():
    layout = MarkerLayout.from_dict(LAYOUT)
    cam, _ = two_cameras()
    tracker = AffordanceTracker(layout, [cam])
    X_WO = {"cup": make_pose(np.eye(3), [0, 0, 0]), "teapot": make_pose(np.eye(3), [0.15, 0, 0])}
    both = render_marker_scene(cam, marker_poses(layout, X_WO))
    cup_only = render_marker_scene(cam, marker_poses(layout, {"cup": X_WO["cup"]}))

    out = tracker.update({"left": cup_only}, t=0.0)
    assert out["teapot_spout"].lost and out["teapot_spout"].X_WA is None
    assert "never seen" in out["teapot_spout"].reason
    out = tracker.update({"left": both}, t=0.1)
    assert out["teapot_spout"].status == TRACKING
    q_seen = out["teapot_spout"].quality
    out = tracker.update({"left": cup_only}, t=0.2)  # 0.1 s unseen < 0.2 s allowed
    assert out["teapot_spout"].status == STALE and not out["teapot_spout"].lost
    assert out["teapot_spout"].quality < q_seen and out["teapot_spout"].t == 0.1
    assert out["cup_rim"].status == TRACKING
    out = tracker.update({"left": cup_only}, t=0.35)  # 0.25 s unseen
    assert out["teapot_spout"].lost and out["teapot_spout"].status == LOST
    assert out["teapot_spout"].quality == 0.0 and "unseen for 0.250 s" in out["teapot_spout"].reason
    assert not out["cup_handle"].lost
    out = tracker.update({"left": both}, t=0.4)  # reacquired
    assert out["teapot_spout"].status == TRACKING


def test_high_reprojection_error_is_rejected_and_reported():
    import cv2

    layout = MarkerLayout.from_dict({**LAYOUT, "tracker": {"max_unseen_s": 0.0,
                                                          "max_reprojection_px": 0.5}})
    cam, _ = two_cameras()
    tracker = AffordanceTracker(layout, [cam])
    X_WO = {"cup": make_pose(np.eye(3), [0, 0, 0])}
    img = render_marker_scene(cam, marker_poses(layout, X_WO))
    assert not tracker.update({"left": img}, t=0.0)["cup_rim"].lost
    assert tracker.last_observations[0].reprojection_px < 0.1
    # Bend the image around one marker corner (a warped sticker): it moves by ~4 px,
    # the four corners no longer fit a square and the fit's RMS error is ~1 px.
    c = tracker.last_detections[0].corners[2]
    v, u = np.mgrid[0:480, 0:640].astype(np.float32)
    w = np.exp(-((u - c[0]) ** 2 + (v - c[1]) ** 2) / (2 * 10.0**2)).astype(np.float32)
    bent = cv2.remap(img, u - 5 * w, v - 5 * w, cv2.INTER_LINEAR)
    out = tracker.update({"left": bent}, t=0.1)["cup_rim"]
    assert out.lost and out.status == LOST and "reprojection error" in out.reason, out.reason
    ob = tracker.last_observations[0]
    assert not ob.accepted and ob.reprojection_px > 0.5
    assert out.t == 0.0  # the last accepted observation


def test_tracker_bad_input():
    layout = MarkerLayout.from_dict(LAYOUT)
    cam, _ = two_cameras()
    tracker = AffordanceTracker(layout, [cam])
    img = np.zeros((480, 640), np.uint8)
    with pytest.raises(ValueError, match="unknown"):
        tracker.update({"nope": img}, t=0.0)
    with pytest.raises(ValueError, match="shape"):
        tracker.update({"left": np.zeros((10, 10), np.uint8)}, t=0.0)
    with pytest.raises(ValueError, match="finite"):
        tracker.update({"left": img}, t=float("nan"))
    tracker.update({"left": img}, t=1.0)
    with pytest.raises(ValueError, match="decrease"):
        tracker.update({"left": img}, t=0.5)


def test_layout_config_validation_and_roundtrip(tmp_path):
    layout = MarkerLayout.from_dict(LAYOUT)
    X_MA = layout.X_MA("teapot_spout")
    expected = invert_pose(layout.markers[7].X_OM) @ layout.affordances["teapot_spout"].X_OA
    np.testing.assert_allclose(X_MA, expected)
    path = tmp_path / "layout.toml"
    path.write_text(layout.to_toml())
    again = MarkerLayout.load(path)
    for name in layout.affordances:
        np.testing.assert_allclose(again.affordances[name].X_OA, layout.affordances[name].X_OA,
                                   atol=1e-12)
    assert again.settings == layout.settings
    bad = {"objects": {"cup": {"markers": [{"id": 3, "length": -1.0}],
                               "affordances": [{"name": "a"}]}}}
    with pytest.raises(ValueError, match=r"objects.cup.markers\[0\].length"):
        MarkerLayout.from_dict(bad)
    dup = {"objects": {"a": {"markers": [{"id": 1, "length": 0.04}], "affordances": [{"name": "x"}]},
                       "b": {"markers": [{"id": 1, "length": 0.04}], "affordances": [{"name": "y"}]}}}
    with pytest.raises(ValueError, match="already used"):
        MarkerLayout.from_dict(dup)
    with pytest.raises(ValueError, match="dictionary"):
        MarkerLayout.from_dict({**LAYOUT, "tracker": {"dictionary": "DICT_NOPE"}})
    with pytest.raises(ValueError, match="unknown field"):
        MarkerLayout.from_dict({"objects": {"c": {"markers": [{"id": 1, "length": 0.1, "xzy": [0, 0, 0]}],
                                                  "affordances": [{"name": "x"}]}}})


def test_example_config_loads():
    from pathlib import Path

    import afford.perception

    path = Path(afford.perception.__file__).parent / "configs" / "example.toml"
    layout = MarkerLayout.load(path)
    assert set(layout.affordances) == {"cup_center", "cup_handle", "saucer_center",
                                       "teapot_handle", "teapot_spout"}
    assert layout.settings.upright_prior and layout.markers[3].length == 0.04


def test_edge_refined_corners_are_unbiased():
    from afford.perception.aruco import marker_corners_world, refine_corners_edges

    cam, _ = two_cameras()
    rng = np.random.default_rng(4)
    err_cv, err_edges = [], []
    for _ in range(8):
        X_WM = random_object_pose(rng, tilt_deg=20)
        img = render_marker_scene(cam, [(5, 0.05, X_WM)], noise_std=1.0, rng=rng)
        det = ArucoMarkerDetector().detect(img)[0]
        truth = cam.project(marker_corners_world(X_WM, 0.05))
        err_cv.append(np.abs(det.corners_opencv - truth).max())
        err_edges.append(np.abs(det.corners - truth).max())
    assert np.median(err_edges) < 0.1 and np.median(err_edges) < 0.5 * np.median(err_cv)
    # No contrast on the edges (a flat image): the input corners come back unchanged.
    flat = np.full((480, 640), 128, np.uint8)
    np.testing.assert_array_equal(refine_corners_edges(flat, truth), truth)


# ------------------------------------------------- several markers per object
def wall_marker(azimuth_deg, radius=0.04, z=0.04):
    """A marker on a cylinder's wall (as the sim's cup carries them): z out of the wall,
    x along it, y up."""
    a = np.radians(azimuth_deg)
    n = np.array([np.cos(a), np.sin(a), 0.0])
    return make_pose(np.stack([[-n[1], n[0], 0.0], [0.0, 0.0, 1.0], n], axis=1), radius * n + [0, 0, z])


# A cup with three 3 cm markers round its wall (none on the handle side, +x).
CUP_SIDES = {1: 180.0, 5: 45.0, 8: 315.0}
CUP_LAYOUT = {
    "tracker": {"upright_prior": True, "min_side_px": 6.0},
    "objects": {"cup": {
        "markers": [{"id": i, "length": 0.03, "matrix": wall_marker(a).tolist()} for i, a in CUP_SIDES.items()],
        "affordances": [{"name": "cup_handle", "xyz": [0.07, 0.0, 0.04]}],
    }},
}


def front_camera(name="front", azimuth_deg=0.0):
    a = np.radians(azimuth_deg)
    return PinholeCamera.from_fov(640, 480, 45, look_at([0.5 * np.cos(a), 0.5 * np.sin(a), 0.35],
                                                        [0, 0, 0.04]), name=name)


def cup_markers(layout, X_WO, ids, moved=None):
    """``(id, length, X_WM)`` of the cup's markers ``ids``; ``moved`` shifts one marker
    (id -> offset in its own frame) as if it were glued elsewhere than the layout says."""
    out = []
    for m in layout.markers.values():
        if m.marker_id in ids:
            X = X_WO @ m.X_OM
            if moved and m.marker_id in moved:
                X = X @ make_pose(np.eye(3), moved[m.marker_id])
            out.append((m.marker_id, m.length, X))
    return out


def test_an_object_is_found_from_whichever_of_its_markers_faces_the_camera():
    """The cup turned so that its first marker faces away and only the third is seen:
    the object's pose comes from that marker's known place on the object."""
    layout = MarkerLayout.from_dict(CUP_LAYOUT)
    cam = front_camera()
    X_WO = make_pose(Rotation.from_euler("z", 60, degrees=True).as_matrix(), [0.01, -0.02, 0.0])
    img = render_marker_scene(cam, cup_markers(layout, X_WO, CUP_SIDES), noise_std=2.0)
    tracker = AffordanceTracker(layout, [cam])
    out = tracker.update({"front": img}, t=0.0)["cup_handle"]
    assert [o.marker_id for o in tracker.last_observations] == [8]  # 1 and 5 face away
    assert out.status == TRACKING
    X_true = X_WO @ layout.affordances["cup_handle"].X_OA
    assert np.linalg.norm(out.X_WA[:3, 3] - X_true[:3, 3]) < 0.003
    assert deg(out.X_WA[:3, :3], X_true[:3, :3]) < 1.5


def test_two_markers_of_one_object_give_a_pose_no_worse_than_either_alone():
    """Handle toward the camera (+-10 deg): markers 5 and 8 are both seen at ~45 deg.
    Tracking each alone and both together on the same views: the joint fit of both
    markers' corners is better than either marker alone, at the median and at worst."""
    layout = MarkerLayout.from_dict(CUP_LAYOUT)
    cam = front_camera()
    rng = np.random.default_rng(0)
    errors = {"5": [], "8": [], "both": []}
    for trial in range(12):
        X_WO = make_pose(Rotation.from_euler("z", rng.uniform(-10, 10), degrees=True).as_matrix(),
                         [rng.uniform(-0.03, 0.03), rng.uniform(-0.03, 0.03), 0.0])
        for key, ids in (("5", [5]), ("8", [8]), ("both", [5, 8])):
            img = render_marker_scene(cam, cup_markers(layout, X_WO, ids), noise_std=2.0,
                                      rng=np.random.default_rng(trial))
            tracker = AffordanceTracker(layout, [cam])
            tracker.update({"front": img}, t=0.0)
            X = tracker.object_pose("cup")
            errors[key].append((np.inf, np.inf) if X is None else
                               (np.linalg.norm(X[:3, 3] - X_WO[:3, 3]), deg(X[:3, :3], X_WO[:3, :3])))
            if key == "both":
                assert sorted(o.marker_id for o in tracker.last_observations) == [5, 8]
    e = {k: np.array(v) for k, v in errors.items()}
    for col in (0, 1):  # position, rotation
        assert np.median(e["both"][:, col]) < min(np.median(e["5"][:, col]), np.median(e["8"][:, col]))
        assert e["both"][:, col].max() < min(e["5"][:, col].max(), e["8"][:, col].max())
    assert e["both"][:, 0].max() < 0.004 and e["both"][:, 1].max() < 1.5, e["both"]


def test_a_marker_that_does_not_fit_the_others_is_left_out():
    """Marker 1 glued 2 cm from where the layout says, seen by a camera behind the cup:
    its own fit is fine, but it cannot agree with markers 5 and 8 (front camera) on
    one object pose, so the pose comes from those two and the back camera is not used."""
    layout = MarkerLayout.from_dict(CUP_LAYOUT)
    front, back = front_camera(), front_camera("back", 180.0)
    X_WO = make_pose(np.eye(3), [0.0, 0.0, 0.0])
    markers = cup_markers(layout, X_WO, CUP_SIDES, moved={1: [0.02, 0.0, 0.0]})
    images = {c.name: render_marker_scene(c, markers, noise_std=2.0) for c in (front, back)}
    tracker = AffordanceTracker(layout, [front, back])
    out = tracker.update(images, t=0.0)["cup_handle"]
    assert sorted(o.marker_id for o in tracker.last_observations) == [1, 5, 8]
    assert out.cameras == ("front",)
    X_true = X_WO @ layout.affordances["cup_handle"].X_OA
    assert np.linalg.norm(out.X_WA[:3, 3] - X_true[:3, 3]) < 0.004
    assert deg(out.X_WA[:3, :3], X_true[:3, :3]) < 1.5


@pytest.mark.parametrize("dist", [np.zeros(5), np.array([0.05, -0.02, 0.001, 0.0005, 0.0])])
def test_refine_object_pose_recovers_the_pose_from_exact_corners(dist):
    """The joint fit on exact corners (projected with the camera's own model, lens
    distortion included) of two markers in two cameras, from a start 1 cm / 3 deg off."""
    from afford.perception.aruco import marker_corners_world
    from afford.perception.tracker import refine_object_pose

    layout = MarkerLayout.from_dict(CUP_LAYOUT)
    cams = [PinholeCamera(c.K, c.width, c.height, c.X_WC, dist, c.name)
            for c in (front_camera(), front_camera("left", 60.0))]
    X_WO = make_pose(Rotation.from_euler("z", 20, degrees=True).as_matrix(), [0.01, 0.02, 0.0])
    views = [(cam, m.X_OM, m.length, cam.project(marker_corners_world(X_WO @ m.X_OM, m.length)))
             for cam in cams for m in layout.markers.values() if m.marker_id in (5, 8)]
    start = X_WO @ make_pose(Rotation.from_euler("xyz", [2, -1, 2], degrees=True).as_matrix(),
                             [0.01, -0.005, 0.003])
    X, rms = refine_object_pose(start, views)
    assert rms.shape == (4,) and rms.max() < 1e-6
    assert np.linalg.norm(X[:3, 3] - X_WO[:3, 3]) < 1e-8 and deg(X[:3, :3], X_WO[:3, :3]) < 1e-4
