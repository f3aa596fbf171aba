"""Marker-free affordance frames (paper, Appendix "Perception pipeline").

1. :class:`GroundingDinoDetector` finds the named object (open-vocabulary box).
2. :class:`SamSegmenter` masks it inside the box.
3. :class:`Dinov2Features` matches the three reference points the demonstrator
   clicked in a reference image to the new crop (cosine similarity of DINOv2 patch
   features, bilinear sampling and a local soft-argmax for sub-patch accuracy).
4. The matched pixels are lifted to 3D with depth and the affordance frame follows
   from the three points (:class:`afford.perception.geometry.ThreePointAffordance`).
5. A :class:`afford.perception.icp.PoseTracker` (built-in ICP, or FoundationPose via
   its adapter) tracks the object; the affordance rides on it with a fixed ``X_OA``.

Every model is loaded with ``from_pretrained(name)``; the names are arguments
(defaults below). Tests build them from tiny random configs and never download.
torch and transformers are imported lazily, so ``afford.perception`` stays light.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

from afford.frames import check_pose, invert_pose
from afford.perception.camera import PinholeCamera
from afford.perception.geometry import ThreePointAffordance, frame_from_three_points
from afford.perception.icp import PoseEstimate, PoseTracker, RGBDFrame

DEFAULT_DETECTOR = "IDEA-Research/grounding-dino-tiny"
DEFAULT_SEGMENTER = "facebook/sam-vit-base"
DEFAULT_FEATURES = "facebook/dinov2-small"
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


def _check_rgb(image, name: str = "image") -> np.ndarray:
    img = np.asarray(image)
    if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
        raise ValueError(f"{name} must be an RGB uint8 array (H, W, 3), got {img.dtype} {img.shape}")
    return img


def _check_box(box, width: int, height: int) -> np.ndarray:
    b = np.asarray(box, dtype=np.float64)
    if b.shape != (4,) or not np.all(np.isfinite(b)) or b[2] <= b[0] or b[3] <= b[1]:
        raise ValueError(f"box must be finite [x0, y0, x1, y1] with x1 > x0 and y1 > y0, got {box!r}")
    return np.clip(b, 0, [width, height, width, height])


@dataclass(frozen=True)
class Detection:
    box_xyxy: np.ndarray  # pixels, float64
    score: float
    label: str


@runtime_checkable
class ObjectDetector(Protocol):
    def detect(self, image: np.ndarray, text: str) -> list[Detection]: ...


@runtime_checkable
class Segmenter(Protocol):
    def segment(self, image: np.ndarray, box_xyxy) -> tuple[np.ndarray, float]: ...


# ------------------------------------------------------------- Grounding DINO
class GroundingDinoDetector:
    """Open-vocabulary detection with Grounding DINO (transformers)."""

    def __init__(self, model, processor, box_threshold: float = 0.35,
                 text_threshold: float = 0.25, device: str = "cpu"):
        self.model = model.to(device).eval()
        self.processor = processor
        self.box_threshold = float(box_threshold)
        self.text_threshold = float(text_threshold)
        self.device = device

    @classmethod
    def from_pretrained(cls, name: str = DEFAULT_DETECTOR, device: str = "cpu", **kwargs):
        from transformers import AutoModelForZeroShotObjectDetection, AutoProcessor

        return cls(AutoModelForZeroShotObjectDetection.from_pretrained(name),
                   AutoProcessor.from_pretrained(name), device=device, **kwargs)

    def detect(self, image, text: str) -> list[Detection]:
        import torch

        img = _check_rgb(image)
        if not isinstance(text, str) or not text.strip():
            raise ValueError(f"text must name the object, got {text!r}")
        # Grounding DINO expects lower-case phrases, each ending with a period.
        prompt = text.strip().lower()
        prompt = prompt if prompt.endswith(".") else prompt + "."
        inputs = self.processor(images=img, text=prompt, return_tensors="pt").to(self.device)
        with torch.no_grad():
            out = self.model(**inputs)
        res = self.processor.post_process_grounded_object_detection(
            out, inputs["input_ids"], threshold=self.box_threshold,
            text_threshold=self.text_threshold, target_sizes=[img.shape[:2]],
        )[0]
        # "text_labels" holds the phrases in recent transformers ("labels" in older ones).
        labels = res["text_labels"] if "text_labels" in res else res["labels"]
        dets = [
            Detection(np.asarray(b, dtype=np.float64), float(s), str(lab))
            for b, s, lab in zip(res["boxes"].cpu().numpy(), res["scores"].cpu().numpy(),
                                 labels, strict=True)
        ]
        return sorted(dets, key=lambda d: -d.score)


# ------------------------------------------------------------------------ SAM
class SamSegmenter:
    """Box-prompted segmentation with SAM (transformers ``SamModel``)."""

    def __init__(self, model, processor, device: str = "cpu"):
        self.model = model.to(device).eval()
        self.processor = processor
        self.device = device

    @classmethod
    def from_pretrained(cls, name: str = DEFAULT_SEGMENTER, device: str = "cpu"):
        from transformers import SamModel, SamProcessor

        return cls(SamModel.from_pretrained(name), SamProcessor.from_pretrained(name), device)

    def segment(self, image, box_xyxy) -> tuple[np.ndarray, float]:
        """Best of SAM's three candidate masks (by predicted IoU) and its score."""
        import torch

        img = _check_rgb(image)
        box = _check_box(box_xyxy, img.shape[1], img.shape[0])
        inputs = self.processor(images=img, input_boxes=[[box.tolist()]], return_tensors="pt")
        inputs = inputs.to(self.device)
        with torch.no_grad():
            out = self.model(**inputs, multimask_output=True)
        masks = self.processor.image_processor.post_process_masks(
            out.pred_masks.cpu(), inputs["original_sizes"].cpu(), inputs["reshaped_input_sizes"].cpu()
        )[0][0]  # (3, H, W)
        iou = out.iou_scores[0, 0].cpu().numpy()
        k = int(np.argmax(iou))
        return masks[k].numpy().astype(bool), float(iou[k])


# -------------------------------------------------------------------- DINOv2
class Dinov2Features:
    """Dense DINOv2 patch features and point matching.

    The image (a crop) is resized so its longer side is ``long_side`` pixels, rounded
    to whole patches, normalised with ImageNet statistics and passed through
    ``Dinov2Model``; the patch tokens form an (h, w, C) grid of unit vectors.
    """

    def __init__(self, model, long_side: int = 448, device: str = "cpu",
                 mean=IMAGENET_MEAN, std=IMAGENET_STD):
        self.model = model.to(device).eval()
        self.patch = int(model.config.patch_size)
        self.long_side = int(long_side)
        self.device = device
        self.mean = np.asarray(mean, dtype=np.float32)
        self.std = np.asarray(std, dtype=np.float32)

    @classmethod
    def from_pretrained(cls, name: str = DEFAULT_FEATURES, device: str = "cpu", **kwargs):
        from transformers import Dinov2Model

        return cls(Dinov2Model.from_pretrained(name), device=device, **kwargs)

    def features(self, image) -> np.ndarray:
        """(h, w, C) L2-normalised patch features; patch (i, j) covers pixels scaled by
        ``image.shape / (h, w)``."""
        import cv2
        import torch

        img = _check_rgb(image)
        H, W = img.shape[:2]
        s = self.long_side / max(H, W)
        h = max(1, round(H * s / self.patch))
        w = max(1, round(W * s / self.patch))
        x = cv2.resize(img, (w * self.patch, h * self.patch), interpolation=cv2.INTER_AREA)
        x = (x.astype(np.float32) / 255.0 - self.mean) / self.std
        t = torch.from_numpy(x.transpose(2, 0, 1)[None].copy()).to(self.device)
        with torch.no_grad():
            out = self.model(pixel_values=t).last_hidden_state[0]
        n_reg = out.shape[0] - 1 - h * w  # CLS (+ register tokens for dinov2-with-registers)
        tokens = out[1 + n_reg:].reshape(h, w, -1).cpu().numpy().astype(np.float64)
        return tokens / np.maximum(np.linalg.norm(tokens, axis=-1, keepdims=True), 1e-12)


def sample_features(feat: np.ndarray, uv, image_size: tuple[int, int]) -> np.ndarray:
    """Bilinearly sample an (h, w, C) feature grid at pixels ``uv`` (N, 2) of an image of
    ``image_size`` = (H, W); returns unit descriptors (N, C)."""
    h, w, _ = feat.shape
    H, W = image_size
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    # Patch centres sit at (j + 0.5) * W / w - 0.5 in pixel coordinates.
    gx = np.clip((uv[:, 0] + 0.5) * w / W - 0.5, 0, w - 1)
    gy = np.clip((uv[:, 1] + 0.5) * h / H - 0.5, 0, h - 1)
    x0, y0 = np.floor(gx).astype(int), np.floor(gy).astype(int)
    x1, y1 = np.minimum(x0 + 1, w - 1), np.minimum(y0 + 1, h - 1)
    ax, ay = (gx - x0)[:, None], (gy - y0)[:, None]
    d = ((1 - ax) * (1 - ay) * feat[y0, x0] + ax * (1 - ay) * feat[y0, x1]
         + (1 - ax) * ay * feat[y1, x0] + ax * ay * feat[y1, x1])
    return d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-12)


def match_descriptors(desc: np.ndarray, feat: np.ndarray, image_size: tuple[int, int],
                      mask: np.ndarray | None = None, temperature: float = 0.02):
    """Best match of each descriptor (N, C) in a feature grid (h, w, C).

    Returns pixel coordinates (N, 2) in an image of ``image_size`` and the cosine
    similarity of the best patch (N,). Sub-patch position: soft-argmax over the 3x3
    patches around the best one. ``mask`` (H, W) restricts matches to the object.
    """
    h, w, C = feat.shape
    H, W = image_size
    sim = np.einsum("nc,hwc->nhw", np.asarray(desc, dtype=np.float64), feat)
    if mask is not None:
        import cv2

        m = cv2.resize(np.asarray(mask, np.uint8), (w, h), interpolation=cv2.INTER_AREA) > 0
        if m.any():
            sim = np.where(m[None], sim, -np.inf)
    uv, best = np.zeros((len(sim), 2)), np.zeros(len(sim))
    for n, s in enumerate(sim):
        i, j = np.unravel_index(int(np.argmax(s)), s.shape)
        best[n] = s[i, j]
        i0, i1, j0, j1 = max(i - 1, 0), min(i + 2, h), max(j - 1, 0), min(j + 2, w)
        win = s[i0:i1, j0:j1]
        wgt = np.exp((np.where(np.isfinite(win), win, -1e9) - best[n]) / temperature)
        ii, jj = np.mgrid[i0:i1, j0:j1]
        gi, gj = (wgt * ii).sum() / wgt.sum(), (wgt * jj).sum() / wgt.sum()
        uv[n] = [(gj + 0.5) * W / w - 0.5, (gi + 0.5) * H / h - 0.5]
    return uv, best


def lift_pixels(camera: PinholeCamera, depth, uv, window: int = 2) -> np.ndarray:
    """3D world points of pixels ``uv`` (N, 2): median of valid depth in a small window
    (robust to holes and edges); raises if a pixel has no valid depth around it."""
    depth = np.asarray(depth, dtype=np.float64)
    pts = []
    for u, v in np.asarray(uv, dtype=np.float64).reshape(-1, 2):
        ui, vi = int(round(u)), int(round(v))
        patch = depth[max(vi - window, 0):vi + window + 1, max(ui - window, 0):ui + window + 1]
        good = patch[np.isfinite(patch) & (patch > 0)]
        if good.size == 0:
            raise ValueError(f"no valid depth around pixel ({u:.1f}, {v:.1f})")
        pts.append(camera.backproject(np.array([u, v]), np.median(good)))
    return np.stack(pts)


# ------------------------------------------------------ reference & pipeline
@dataclass
class AffordanceReference:
    """What the demonstrator provides once: object name, three clicked points (their
    DINOv2 descriptors) and the affordance relative to the three-point frame."""

    object_name: str
    descriptors: np.ndarray  # (3, C)
    X_FA: np.ndarray  # affordance in the three-point frame (origin: centroid)

    @classmethod
    def from_reference_view(cls, object_name: str, features: Dinov2Features, frame: RGBDFrame,
                            box_xyxy, clicks_uv, X_WA) -> AffordanceReference:
        """Reference view, object box, three clicked pixels (full-image coordinates)
        and the affordance pose in that view (e.g. measured once with a marker)."""
        clicks = np.asarray(clicks_uv, dtype=np.float64)
        if clicks.shape != (3, 2):
            raise ValueError(f"clicks_uv must be three pixels (3, 2), got {clicks.shape}")
        img = _check_rgb(frame.color, "frame.color")
        box = _check_box(box_xyxy, img.shape[1], img.shape[0]).round().astype(int)
        crop = img[box[1]:box[3], box[0]:box[2]]
        feat = features.features(crop)
        desc = sample_features(feat, clicks - box[:2], crop.shape[:2])
        pts = lift_pixels(frame.camera, frame.depth, clicks)
        tp = ThreePointAffordance.from_reference(pts, check_pose(X_WA, "X_WA"))
        return cls(object_name, desc, tp.X_FA)

    def save(self, path) -> None:
        Path(path).write_text(json.dumps({
            "object_name": self.object_name, "descriptors": self.descriptors.tolist(),
            "X_FA": self.X_FA.tolist()}))

    @classmethod
    def load(cls, path) -> AffordanceReference:
        d = json.loads(Path(path).read_text())
        desc = np.asarray(d["descriptors"], dtype=np.float64)
        if desc.ndim != 2 or desc.shape[0] != 3:
            raise ValueError(f"descriptors in {path} must be (3, C), got {desc.shape}")
        return cls(d["object_name"], desc, check_pose(d["X_FA"], "X_FA"))


@dataclass(frozen=True)
class MarkerFreeResult:
    X_WA: np.ndarray | None
    box_xyxy: np.ndarray | None
    mask: np.ndarray | None
    points_uv: np.ndarray | None
    points_W: np.ndarray | None
    match_scores: np.ndarray | None
    lost: bool
    reason: str = ""
    pose: PoseEstimate | None = None


class MarkerFreeAffordanceTracker:
    """Detect -> segment -> match three points -> affordance frame; then track the
    object with a ``PoseTracker`` and carry the affordance along (fixed ``X_OA``).

    ``initial_object_pose(X_WF)`` gives the tracker's starting ``X_WO`` from the
    three-point frame (e.g. ``lambda X_WF: X_WF @ X_FO`` with the reference view's
    ``X_FO``); without it the three-point frame itself is used as object frame,
    which fits trackers that re-register from the mask (FoundationPose).
    """

    def __init__(self, reference: AffordanceReference, detector: ObjectDetector,
                 segmenter: Segmenter, features: Dinov2Features, tracker: PoseTracker | None = None,
                 initial_object_pose=None, min_match_score: float = 0.3):
        self.reference = reference
        self.detector = detector
        self.segmenter = segmenter
        self.features = features
        self.tracker = tracker
        self.initial_object_pose = initial_object_pose
        self.min_match_score = float(min_match_score)
        self.X_OA: np.ndarray | None = None

    def locate(self, frame: RGBDFrame) -> MarkerFreeResult:
        """One-shot localisation of the affordance frame (no tracking state used)."""
        img = _check_rgb(frame.color, "frame.color")
        if frame.depth is None:
            raise ValueError("marker-free localisation needs depth (frame.depth is None)")
        dets = self.detector.detect(img, self.reference.object_name)
        if not dets:
            return MarkerFreeResult(None, None, None, None, None, None, True,
                                    f"no {self.reference.object_name!r} detected")
        box = _check_box(dets[0].box_xyxy, img.shape[1], img.shape[0])
        bi = box.round().astype(int)
        if bi[2] - bi[0] < 2 or bi[3] - bi[1] < 2:
            return MarkerFreeResult(None, box, None, None, None, None, True, f"box too small: {box}")
        mask, _ = self.segmenter.segment(img, box)
        crop = img[bi[1]:bi[3], bi[0]:bi[2]]
        feat = self.features.features(crop)
        uv_crop, scores = match_descriptors(self.reference.descriptors, feat, crop.shape[:2],
                                            mask=mask[bi[1]:bi[3], bi[0]:bi[2]])
        uv = uv_crop + bi[:2]
        if scores.min() < self.min_match_score:
            return MarkerFreeResult(None, box, mask, uv, None, scores, True,
                                    f"weak feature match (cosine {scores.min():.2f} < "
                                    f"min_match_score {self.min_match_score})")
        try:
            pts = lift_pixels(frame.camera, frame.depth, uv)
            X_WA = ThreePointAffordance(self.reference.X_FA).affordance_pose(pts)
        except ValueError as exc:  # no depth there, or the three matches collapsed
            return MarkerFreeResult(None, box, mask, uv, None, scores, True, str(exc))
        return MarkerFreeResult(X_WA, box, mask, uv, pts, scores, False)

    def initialize(self, frame: RGBDFrame) -> MarkerFreeResult:
        res = self.locate(frame)
        if res.lost or self.tracker is None:
            return res
        X_WF = frame_from_three_points(*res.points_W, origin="centroid")
        X_WO0 = X_WF if self.initial_object_pose is None else self.initial_object_pose(X_WF)
        est = self.tracker.initialize(frame, res.mask, X_WO0)
        if est.lost:
            return MarkerFreeResult(None, res.box_xyxy, res.mask, res.points_uv, res.points_W,
                                    res.match_scores, True, f"pose tracker: {est.reason}", est)
        self.X_OA = invert_pose(est.X_WO) @ res.X_WA
        return MarkerFreeResult(res.X_WA, res.box_xyxy, res.mask, res.points_uv, res.points_W,
                                res.match_scores, False, "", est)

    def track(self, frame: RGBDFrame, mask=None) -> MarkerFreeResult:
        if self.tracker is None or self.X_OA is None:
            raise ValueError("track() needs a pose tracker and a successful initialize()")
        est = self.tracker.track(frame, mask)
        X_WA = est.X_WO @ self.X_OA
        return MarkerFreeResult(None if est.lost else X_WA, None, mask, None, None, None,
                                est.lost, est.reason, est)
