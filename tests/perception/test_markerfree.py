"""Marker-free pipeline with tiny random Grounding DINO / SAM / DINOv2 (nothing downloaded)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from afford.perception.mujoco_scenes import MugScene, mug_boxes_in_O, pose

torch = pytest.importorskip("torch")
transformers = pytest.importorskip("transformers")
sys.path.insert(0, str(Path(__file__).parent))  # the suite runs with --import-mode=importlib
import tiny_models  # noqa: E402

from afford.frames import invert_pose, rotation_angle, transform_points  # noqa: E402
from afford.perception.geometry import frame_from_three_points  # noqa: E402
from afford.perception.icp import ICPPoseTracker, ObjectModel, RGBDFrame  # noqa: E402
from afford.perception.markerfree import (  # noqa: E402
    AffordanceReference,
    Detection,
    MarkerFreeAffordanceTracker,
    ObjectDetector,
    Segmenter,
    lift_pixels,
    match_descriptors,
    sample_features,
)


@pytest.fixture(scope="module")
def tiny_dino():
    return tiny_models.tiny_dino()


@pytest.fixture(scope="module")
def tiny_grounding_dino():
    return tiny_models.tiny_grounding_dino()


@pytest.fixture(scope="module")
def tiny_sam():
    return tiny_models.tiny_sam()


@pytest.fixture(scope="module")
def scene():
    s = MugScene()
    yield s
    s.renderer.close()


class TruthDetector:
    """Box of the rendered mug from the segmentation (stands in for a good detector)."""

    def __init__(self, mask_fn):
        self.mask_fn = mask_fn

    def detect(self, image, text):
        v, u = np.nonzero(self.mask_fn())
        return [Detection(np.array([u.min() - 3.0, v.min() - 3.0, u.max() + 4.0, v.max() + 4.0]),
                          1.0, text)]


class TruthSegmenter:
    def __init__(self, mask_fn):
        self.mask_fn = mask_fn

    def segment(self, image, box):
        return self.mask_fn(), 1.0


def test_tiny_models_run_end_to_end(scene, tiny_grounding_dino, tiny_sam, tiny_dino):
    scene.set_pose(pose([0.0, 0.0, 0.05], [0, 0, 20]))
    out, _ = scene.render("front")
    assert isinstance(tiny_grounding_dino, ObjectDetector) and isinstance(tiny_sam, Segmenter)
    dets = tiny_grounding_dino.detect(out.rgb, "mug")
    assert len(dets) > 0
    assert all(d.box_xyxy.shape == (4,) and 0.0 <= d.score <= 1.0 for d in dets)
    assert [d.score for d in dets] == sorted((d.score for d in dets), reverse=True)
    box = np.clip(dets[0].box_xyxy, 0, [320, 240, 320, 240])
    mask, iou = tiny_sam.segment(out.rgb, [40, 30, 200, 180])
    assert mask.shape == (240, 320) and mask.dtype == bool and np.isfinite(iou)
    feat = tiny_dino.features(out.rgb)
    assert feat.shape == (12, 16, 32)  # 128 px long side / patch 8, aspect kept
    np.testing.assert_allclose(np.linalg.norm(feat, axis=-1), 1.0, atol=1e-9)
    # The whole marker-free chain with the real (tiny, random) models: it must either
    # give a valid affordance pose or say why not.
    reference = AffordanceReference("mug", sample_features(feat, [[10, 10], [50, 20], [30, 60]],
                                                           (240, 320)), np.eye(4))
    mf = MarkerFreeAffordanceTracker(reference, tiny_grounding_dino, tiny_sam, tiny_dino,
                                     min_match_score=-1.0)
    res = mf.locate(RGBDFrame(out.rgb, out.depth, 0.0, out.camera))
    np.testing.assert_allclose(res.box_xyxy, box)
    assert res.mask.shape == (240, 320) and res.points_uv.shape == (3, 2)
    # With min_match_score=-1 only the lift can fail, and the three matches land on the
    # rendered mug (seeded random models): the pose is found, and it is the one the three
    # matched pixels give, lifted through the depth image independently here.
    assert not res.lost, res.reason
    points_W = lift_pixels(out.camera, out.depth, res.points_uv)
    np.testing.assert_allclose(res.points_W, points_W, atol=1e-12)
    np.testing.assert_allclose(res.X_WA, frame_from_three_points(*points_W, origin="centroid"), atol=1e-9)
    with pytest.raises(ValueError, match="RGB uint8"):
        tiny_grounding_dino.detect(out.depth, "mug")
    with pytest.raises(ValueError, match="text"):
        tiny_grounding_dino.detect(out.rgb, "  ")
    with pytest.raises(ValueError, match="box"):
        tiny_sam.segment(out.rgb, [10, 10, 5, 5])


def test_match_descriptors_recovers_points_on_synthetic_features():
    rng = np.random.default_rng(0)
    h, w, C = 12, 16, 24
    feat = rng.normal(size=(h, w, C))
    feat /= np.linalg.norm(feat, axis=-1, keepdims=True)
    H, W = 96, 128  # 8 px per patch
    uv_true = np.array([[4 + 8 * 3, 4 + 8 * 2], [4 + 8 * 10, 4 + 8 * 7], [4 + 8 * 15, 4 + 8 * 11]],
                       dtype=float) - 0.5
    desc = sample_features(feat, uv_true, (H, W))
    uv, score = match_descriptors(desc, feat, (H, W))
    assert np.abs(uv - uv_true).max() < 1.0 and np.all(score > 0.999)
    mask = np.zeros((H, W), bool)
    mask[:, :96] = True  # the third point lies outside: it must land inside the mask
    uv_m, _ = match_descriptors(desc, feat, (H, W), mask=mask)
    assert np.abs(uv_m[:2] - uv_true[:2]).max() < 1.0 and uv_m[2, 0] < 96


class OracleFeatures:
    """View-invariant features from simulator truth: an RBF code of the object-frame
    coordinates under each patch. Stands in for DINOv2 so that the transfer logic
    (matching in a moved view, lifting, three-point frame, tracking) is tested on
    features that do transfer; the tiny random DINOv2 cannot."""

    centres = np.random.default_rng(0).uniform([-0.05, -0.05, -0.05], [0.07, 0.05, 0.08], (64, 3))

    def __init__(self):
        self.p_O = None  # (H, W, 3) object coordinates per pixel, NaN off the object
        self.box = None

    def set_view(self, out, mask, X_WO):
        pts, uv = out.camera.depth_to_points(out.depth, mask=mask)
        p_O = np.full(out.depth.shape + (3,), np.nan)
        p_O[uv[:, 1].astype(int), uv[:, 0].astype(int)] = transform_points(invert_pose(X_WO), pts)
        self.p_O = p_O

    def features(self, crop):
        b = self.box
        p = self.p_O[b[1]:b[3], b[0]:b[2]][::2, ::2]  # 2 px "patches"
        d2 = ((p[..., None, :] - self.centres) ** 2).sum(-1)
        f = np.exp(-d2 / (2 * 0.02**2))
        f = np.where(np.isfinite(f), f, 0.0) + 1e-6
        return f / np.linalg.norm(f, axis=-1, keepdims=True)


def test_affordance_transfer_to_moved_object_and_icp_tracking(scene):
    """Reference view with three clicks -> the object moved and turned: matched points,
    depth lifting and the three-point frame give the affordance; ICP then carries it."""
    state = {}
    feats = OracleFeatures()

    def mask_fn():
        return state["mask"]

    def frame_at(X_WO):
        scene.set_pose(X_WO)
        out, mask = scene.render("front")
        state["mask"] = mask
        feats.set_view(out, mask, X_WO)
        feats.box = TruthDetector(mask_fn).detect(out.rgb, "mug")[0].box_xyxy.round().astype(int)
        return RGBDFrame(out.rgb, out.depth, 0.0, out.camera), out

    X_OA = pose([0.06, 0.0, 0.0], [0, 0, 90])
    X_WO_ref = pose([0.0, 0.0, 0.05], [0, 0, 20])
    frame, out = frame_at(X_WO_ref)
    pts_O = np.array([[0.05, 0.0, 0.035], [0.025, -0.025, 0.05], [-0.02, 0.01, 0.07]])
    clicks = np.round(out.camera.project(transform_points(X_WO_ref, pts_O)))  # user clicks
    ref = AffordanceReference.from_reference_view("mug", feats, frame, feats.box, clicks,
                                                  X_WO_ref @ X_OA)
    X_WF_ref = frame_from_three_points(*lift_pixels(frame.camera, frame.depth, clicks),
                                       origin="centroid")
    X_FO = invert_pose(X_WF_ref) @ X_WO_ref
    model = ObjectModel.from_boxes(mug_boxes_in_O())
    mf = MarkerFreeAffordanceTracker(ref, TruthDetector(mask_fn), TruthSegmenter(mask_fn), feats,
                                     tracker=ICPPoseTracker(model),
                                     initial_object_pose=lambda X_WF: X_WF @ X_FO,
                                     min_match_score=0.5)
    X_WO = pose([0.04, 0.02, 0.05], [0, 0, -5])  # moved 4.5 cm and turned 25 degrees
    frame, out = frame_at(X_WO)
    res = mf.initialize(frame)
    assert not res.lost, res.reason
    expected_uv = out.camera.project(transform_points(X_WO, pts_O))
    assert np.abs(res.points_uv - expected_uv).max() < 3.0
    X_true = X_WO @ X_OA
    e_p = np.linalg.norm(res.X_WA[:3, 3] - X_true[:3, 3])
    e_r = np.rad2deg(rotation_angle(res.X_WA[:3, :3], X_true[:3, :3]))
    print(f"transferred affordance error: {1e3 * e_p:.1f} mm, {e_r:.1f} deg")
    assert e_p < 0.01 and e_r < 8.0
    for k in range(1, 4):
        X_WO = pose([0.04 + 0.01 * k, 0.02 + 0.005 * k, 0.05], [0, 0, -5 - 4 * k])
        frame, _ = frame_at(X_WO)
        tr = mf.track(frame, state["mask"])
        assert not tr.lost, tr.reason
        X_true = X_WO @ X_OA
        # The tracked affordance keeps the initial three-point error; ICP adds little.
        assert np.linalg.norm(tr.X_WA[:3, 3] - X_true[:3, 3]) < e_p + 0.003
        assert np.rad2deg(rotation_angle(tr.X_WA[:3, :3], X_true[:3, :3])) < e_r + 1.5


def test_affordance_reference_roundtrip(tiny_dino, scene, tmp_path):
    scene.set_pose(pose([0.0, 0.0, 0.05]))
    out, mask = scene.render("front")
    frame = RGBDFrame(out.rgb, out.depth, 0.0, out.camera)
    v, u = np.nonzero(mask)
    clicks = np.array([[u.min() + 5, v.min() + 8], [u.max() - 5, v.min() + 12],
                       [int(u.mean()), v.max() - 5]], dtype=float)
    ref = AffordanceReference.from_reference_view(
        "mug", tiny_dino, frame, [u.min(), v.min(), u.max() + 1, v.max() + 1], clicks, pose([0, 0, 0.1]))
    assert ref.descriptors.shape == (3, 32)
    ref.save(tmp_path / "ref.json")
    again = AffordanceReference.load(tmp_path / "ref.json")
    np.testing.assert_allclose(again.descriptors, ref.descriptors)
    np.testing.assert_allclose(again.X_FA, ref.X_FA)
    with pytest.raises(ValueError, match="three pixels"):
        AffordanceReference.from_reference_view("mug", tiny_dino, frame, [0, 0, 10, 10],
                                                clicks[:2], np.eye(4))
