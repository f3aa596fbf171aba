"""Depth back-projection, three-point frames and ICP tracking on MuJoCo renders."""

from __future__ import annotations

import numpy as np
import pytest

from afford.frames import invert_pose, rotation_angle, transform_points
from afford.perception.geometry import (
    ThreePointAffordance,
    frame_from_three_points,
    rigid_transform_from_points,
)
from afford.perception.icp import FoundationPoseAdapter, ICPPoseTracker, ObjectModel, RGBDFrame
from afford.perception.mujoco_scenes import CAMERAS, MugScene, mug_boxes_in_O, pose


def deg(R_a, R_b):
    return float(np.rad2deg(rotation_angle(R_a, R_b)))


@pytest.fixture(scope="module")
def scene():
    s = MugScene()
    yield s
    s.renderer.close()


@pytest.fixture(scope="module")
def model():
    return ObjectModel.from_boxes(mug_boxes_in_O(), n_points=4000)


def inside_mug(p_O, tol):
    inside = np.zeros(len(p_O), bool)
    for X_OB, h in mug_boxes_in_O():
        q = np.abs(p_O - X_OB[:3, 3])
        inside |= np.all(q <= np.asarray(h) + tol, axis=1)
    return inside


# ---------------------------------------------------------- depth -> points
def test_depth_backprojection_on_render(scene):
    X_WO = pose([0.02, -0.01, 0.05], [0, 0, 35])
    scene.set_pose(X_WO)
    for name in CAMERAS:
        out, mask = scene.render(name)
        np.testing.assert_allclose(out.camera.X_WC, CAMERAS[name], atol=1e-6)
        table = (out.segmentation >= 0) & ~mask
        p_table, _ = out.camera.depth_to_points(out.depth, mask=table)
        assert len(p_table) > 1000 and np.abs(p_table[:, 2]).max() < 5e-4
        p_mug, _ = out.camera.depth_to_points(out.depth, mask=mask)
        assert len(p_mug) > 500
        p_O = transform_points(invert_pose(X_WO), p_mug)
        assert inside_mug(p_O, tol=1e-3).mean() > 0.999


# ------------------------------------------------------- three-point frame
def test_three_point_frame_exact_and_equivariant():
    rng = np.random.default_rng(0)
    for _ in range(20):
        P = rng.uniform(-0.1, 0.1, (3, 3))
        X = frame_from_three_points(*P)
        R = X[:3, :3]
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) > 0
        np.testing.assert_allclose(X[:3, 3], P[0])
        np.testing.assert_allclose(R[:, 0], (P[1] - P[0]) / np.linalg.norm(P[1] - P[0]), atol=1e-12)
        p2_F = transform_points(invert_pose(X), P[2])
        assert abs(p2_F[2]) < 1e-12 and p2_F[1] > 0  # third point in the x-y plane, +y side
        T = pose(rng.uniform(-1, 1, 3), rng.uniform(-180, 180, 3))
        np.testing.assert_allclose(frame_from_three_points(*transform_points(T, P)), T @ X,
                                   atol=1e-12)
    with pytest.raises(ValueError, match="collinear"):
        frame_from_three_points([0, 0, 0], [1, 0, 0], [2, 0, 0])
    with pytest.raises(ValueError, match="coincide"):
        frame_from_three_points([0, 0, 0], [0, 0, 0], [0, 1, 0])


def test_three_point_frame_degrades_gracefully_with_noise():
    rng = np.random.default_rng(1)
    P = np.array([[0.0, 0.0, 0.0], [0.06, 0.0, 0.0], [0.02, 0.05, 0.0]])
    X_true = frame_from_three_points(*P, origin="centroid")
    mean_err = []
    for sigma in (0.0005, 0.001, 0.002, 0.004):
        errs = [deg(frame_from_three_points(*(P + rng.normal(0, sigma, P.shape)),
                                            origin="centroid")[:3, :3], X_true[:3, :3])
                for _ in range(300)]
        mean_err.append(np.mean(errs))
        # Bounded by a few times sigma / baseline (small-angle error propagation).
        assert np.mean(errs) < np.rad2deg(3 * sigma / 0.05), (sigma, np.mean(errs))
    assert np.all(np.diff(mean_err) > 0)  # grows with noise ...
    ratios = np.array(mean_err[1:]) / np.array(mean_err[:-1])
    assert np.all((ratios > 1.5) & (ratios < 2.5))  # ... roughly linearly, no blow-up


def test_rigid_transform_from_points():
    rng = np.random.default_rng(2)
    p_A = rng.uniform(-0.1, 0.1, (10, 3))
    T = pose([0.1, -0.2, 0.3], [10, 20, 30])
    np.testing.assert_allclose(rigid_transform_from_points(p_A, transform_points(T, p_A)), T,
                               atol=1e-10)
    with pytest.raises(ValueError, match="N>=3"):
        rigid_transform_from_points(p_A[:2], p_A[:2])


def test_three_point_affordance_transfer_on_renders():
    """Clicked pixels -> depth -> 3D points -> frame; moved object, affordance follows.

    The clicks are whole pixels (~1.3 mm on the object at 640x480) and the three points
    are 4-6 cm apart while the affordance sits ~6 cm from their centroid, which bounds
    the accuracy: measured ~2-5 mm and ~1-3 degrees."""
    scene = MugScene(640, 480)
    # Three points on visible faces (object frame): handle top, body top, top block top.
    pts_O = np.array([[0.05, 0.0, 0.035], [0.025, -0.025, 0.05], [-0.02, 0.01, 0.07]])
    X_OA = pose([0.06, 0.0, 0.0], [0, 0, 90])  # e.g. a handle grasp frame

    def measured_points(X_WO):
        scene.set_pose(X_WO)
        out, _ = scene.render("front")
        uv = np.round(out.camera.project(transform_points(X_WO, pts_O)))  # a user's click
        d = out.depth[uv[:, 1].astype(int), uv[:, 0].astype(int)]
        return out.camera.backproject(uv, d)

    X_WO_ref = pose([0.0, 0.0, 0.05], [0, 0, 10])
    aff = ThreePointAffordance.from_reference(measured_points(X_WO_ref), X_WO_ref @ X_OA)
    for X_WO in (pose([0.05, 0.03, 0.05], [0, 0, 40]), pose([-0.04, 0.02, 0.05], [0, 0, -15])):
        X_WA = aff.affordance_pose(measured_points(X_WO))
        X_true = X_WO @ X_OA
        print("three-point transfer error (mm, deg):",
              1e3 * np.linalg.norm(X_WA[:3, 3] - X_true[:3, 3]), deg(X_WA[:3, :3], X_true[:3, :3]))
        assert np.linalg.norm(X_WA[:3, 3] - X_true[:3, 3]) < 0.006
        assert deg(X_WA[:3, :3], X_true[:3, :3]) < 4.0
    scene.renderer.close()


# --------------------------------------------------------------------- ICP
def test_icp_initialise_and_track_on_renders(scene, model):
    tracker = ICPPoseTracker(model)
    X_WO = pose([0.0, 0.0, 0.05], [0, 0, 20])
    scene.set_pose(X_WO)
    out, mask = scene.render("front")
    guess = pose([0.015, -0.01, 0.055], [3, -2, 28])  # 1.8 cm, ~9 deg off
    est = tracker.initialize(RGBDFrame(out.rgb, out.depth, 0.0, out.camera), mask, guess)
    assert not est.lost and est.fitness > 0.8 and est.rmse_m < 0.003
    assert np.linalg.norm(est.X_WO[:3, 3] - X_WO[:3, 3]) < 0.001
    assert deg(est.X_WO[:3, :3], X_WO[:3, :3]) < 0.5
    errs = []
    for k in range(1, 7):  # the object slides and turns: 1.3 cm and 5 deg per frame
        X_WO = pose([0.012 * k, 0.004 * k, 0.05], [0, 0, 20 - 5 * k])
        scene.set_pose(X_WO)
        out, mask = scene.render("front" if k % 2 else "side")
        est = tracker.track(RGBDFrame(out.rgb, out.depth, 0.1 * k, out.camera), mask)
        assert not est.lost, est.reason
        errs.append((np.linalg.norm(est.X_WO[:3, 3] - X_WO[:3, 3]), deg(est.X_WO[:3, :3], X_WO[:3, :3])))
    errs = np.array(errs)
    print("ICP tracking error (mm, deg) per frame:", (errs * [1e3, 1]).round(2).tolist())
    assert np.median(errs[:, 0]) < 0.0015 and errs[:, 0].max() < 0.003, errs
    assert errs[:, 1].max() < 1.0, errs


def test_icp_reports_loss(scene, model):
    tracker = ICPPoseTracker(model)
    X_WO = pose([0.0, 0.0, 0.05], [0, 0, 20])
    scene.set_pose(X_WO)
    out, mask = scene.render("front")
    assert not tracker.initialize(RGBDFrame(out.rgb, out.depth, 0.0, out.camera), mask, X_WO).lost
    last_good = tracker.X_WO.copy()
    # Object jumps far away (e.g. knocked over, out of view): nothing near the prediction.
    scene.set_pose(pose([2.0, 2.0, 0.05]))
    out, mask = scene.render("front")
    est = tracker.track(RGBDFrame(out.rgb, out.depth, 0.1, out.camera), mask)
    assert est.lost and "min_points" in est.reason
    np.testing.assert_allclose(tracker.X_WO, last_good)  # the last good pose is kept
    # A wrong mask (the table instead of the mug): the model cannot explain the points.
    scene.set_pose(X_WO)
    out, mask = scene.render("front")
    table = (out.segmentation >= 0) & ~mask
    table[: out.camera.height // 2] = False
    est = tracker.track(RGBDFrame(out.rgb, out.depth, 0.2, out.camera), table)
    assert est.lost and ("fitness" in est.reason or "rmse" in est.reason), est.reason


def test_foundationpose_adapter_with_estimator_double(scene, model):
    X_WO = pose([0.01, 0.0, 0.05], [0, 0, 5])
    scene.set_pose(X_WO)
    out, mask = scene.render("front")
    frame = RGBDFrame(out.rgb, out.depth, 0.0, out.camera)

    class Double:  # answers like FoundationPose: pose of the object in the camera frame
        def __init__(self, X_CO):
            self.X_CO = X_CO

        def register(self, K, rgb, depth, ob_mask, iteration):
            assert ob_mask.shape == depth.shape and K.shape == (3, 3)
            return self.X_CO

        def track_one(self, rgb, depth, K, iteration):
            return self.X_CO

    good = FoundationPoseAdapter(Double(out.camera.X_CW @ X_WO), model)
    est = good.initialize(frame, mask)
    np.testing.assert_allclose(est.X_WO, X_WO, atol=1e-9)
    assert not est.lost and est.fitness > 0.8
    bad = FoundationPoseAdapter(Double(out.camera.X_CW @ pose([0.06, 0.0, 0.05], [0, 0, 50])), model)
    assert bad.initialize(frame, mask).lost
    with pytest.raises(ValueError, match="register"):
        FoundationPoseAdapter(object(), model)


def test_icp_open3d_backend_agrees(scene, model):
    pytest.importorskip("open3d", reason="optional extra afford[icp]")
    X_WO = pose([0.0, 0.0, 0.05], [0, 0, 20])
    scene.set_pose(X_WO)
    out, mask = scene.render("front")
    guess = pose([0.01, -0.008, 0.055], [2, -2, 26])
    est = ICPPoseTracker(model, backend="open3d").initialize(
        RGBDFrame(out.rgb, out.depth, 0.0, out.camera), mask, guess)
    assert not est.lost, est.reason
    assert np.linalg.norm(est.X_WO[:3, 3] - X_WO[:3, 3]) < 0.002
    assert deg(est.X_WO[:3, :3], X_WO[:3, :3]) < 1.0


def test_icp_tracks_without_masks(scene, model):
    """After a masked start, track from depth alone (ROI around the predicted surface)."""
    tracker = ICPPoseTracker(model)
    X_WO = pose([0.0, 0.0, 0.05], [0, 0, 20])
    scene.set_pose(X_WO)
    out, mask = scene.render("front")
    tracker.initialize(RGBDFrame(out.rgb, out.depth, 0.0, out.camera), mask, X_WO)
    errs = []
    for k in range(1, 9):  # 4.5 mm and 1.5 deg per frame
        X_WO = pose([0.004 * k, 0.002 * k, 0.05], [0, 0, 20 - 1.5 * k])
        scene.set_pose(X_WO)
        out, _ = scene.render("front")
        est = tracker.track(RGBDFrame(out.rgb, out.depth, 0.1 * k, out.camera))
        assert not est.lost, est.reason
        errs.append((np.linalg.norm(est.X_WO[:3, 3] - X_WO[:3, 3]), deg(est.X_WO[:3, :3], X_WO[:3, :3])))
    errs = np.array(errs)
    assert errs[:, 0].max() < 0.0015 and errs[:, 1].max() < 2.5, errs


def test_icp_recovers_from_a_jump_with_a_mask(scene, model):
    """A 5 cm jump (e.g. the object lifted between frames) is outside ICP's basin; with a
    mask the tracker re-seeds from the masked points and keeps tracking."""
    tracker = ICPPoseTracker(model)
    X_WO = pose([0.0, 0.0, 0.05], [0, 0, 20])
    scene.set_pose(X_WO)
    out, mask = scene.render("front")
    tracker.initialize(RGBDFrame(out.rgb, out.depth, 0.0, out.camera), mask, X_WO)
    X_WO = pose([0.04, 0.03, 0.05], [0, 0, 28])
    scene.set_pose(X_WO)
    out, mask = scene.render("front")
    est = tracker.track(RGBDFrame(out.rgb, out.depth, 0.1, out.camera), mask)
    assert not est.lost, est.reason
    assert np.linalg.norm(est.X_WO[:3, 3] - X_WO[:3, 3]) < 0.002
    assert deg(est.X_WO[:3, :3], X_WO[:3, :3]) < 1.0
