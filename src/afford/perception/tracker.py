"""Multi-camera ArUco tracking of affordance frames.

``AffordanceTracker.update(images, t)`` detects markers in every camera image,
solves each marker's pose (IPPE_SQUARE, two solutions), picks the solution that
agrees with the object's previous pose (or, without history, with the least
ambiguous observation of the same object), turns each marker observation into an
object pose ``X_WO = X_WC X_CM inv(X_OM)``, fuses all observations of an object by
quality-weighted averaging (positions: weighted mean; rotations: scipy's weighted
quaternion mean), and returns the world pose of every configured affordance frame
``X_WA = X_WO X_OA`` with its timestamp, quality and a tracking-loss flag.

Tracking loss: an affordance is ``lost`` when its object had no accepted
observation for more than ``max_unseen_s`` (observations with reprojection error
above ``max_reprojection_px`` are rejected and do not count). Until then the last
pose is returned with status ``"stale"`` and decaying quality so the runner can
decide; once lost the runner should hold the arm.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np
from scipy.optimize import least_squares

from afford.frames import average_poses, invert_pose, make_pose, rotation_angle
from afford.perception.aruco import (
    ArucoMarkerDetector,
    MarkerDetection,
    choose_solution,
    marker_object_points,
    solve_marker_pose,
)
from afford.perception.camera import PinholeCamera
from afford.perception.config import MarkerLayout

TRACKING, STALE, LOST = "tracking", "stale", "lost"


@dataclass(frozen=True)
class TrackedPose:
    """World pose of one affordance frame as the runner reads it.

    ``X_WA`` is None only if the object was never seen. ``t`` is the time of the
    last accepted observation (NaN if none), ``quality`` in [0, 1] (0 when lost).
    """

    name: str
    X_WA: np.ndarray | None
    t: float
    quality: float
    lost: bool
    status: str
    reason: str = ""
    cameras: tuple[str, ...] = ()


@dataclass(frozen=True)
class MarkerObservation:
    """One marker seen by one camera, before fusion (kept for inspection/debugging)."""

    camera: str
    marker_id: int
    object_name: str
    corners: np.ndarray
    X_CM: np.ndarray
    X_WO: np.ndarray
    reprojection_px: float
    ambiguity: float
    quality: float
    accepted: bool
    reason: str = ""
    # the camera (intrinsics and pose) at the time of the observation, for the joint fit
    pinhole: PinholeCamera | None = field(default=None, repr=False, compare=False)


@dataclass
class _ObjectState:
    X_WO: np.ndarray | None = None
    t: float = float("nan")
    quality: float = 0.0
    cameras: tuple[str, ...] = ()
    last_reject: str = ""


def refine_object_pose(X_WO: np.ndarray, views, loss: str = "huber") -> tuple[np.ndarray, np.ndarray]:
    """Object pose that best reprojects the corners of all its observed markers.

    ``views`` is a list of ``(camera, X_OM, length, corners)``: a marker on the object
    (pose ``X_OM`` in the object frame, black square ``length``) whose four detected
    corners (4, 2) in ``camera`` are ``corners``. Starting from ``X_WO``, one 6-DOF
    fit of every corner in every camera (scipy ``least_squares`` with a robust
    ``loss`` on a 1 px scale: ``huber`` lets a bad corner pull less than a good one,
    ``cauchy`` nearly ignores views far off). Returns the pose and each view's RMS
    reprojection error in pixels.
    """
    cams = [cam for cam, *_ in views]
    P_O = np.stack([X_OM[:3, :3] @ marker_object_points(L).T + X_OM[:3, 3:4] for _, X_OM, L, _ in views])
    uv = np.stack([np.asarray(c, dtype=np.float64).reshape(4, 2) for *_, c in views])
    X_CW = np.stack([cam.X_CW for cam in cams])
    K = np.stack([cam.K for cam in cams])
    pinhole = not any(cam.has_distortion for cam in cams)

    def pose(x):  # cv2.Rodrigues: ~50x faster than scipy's Rotation here, called ~40 times a fit
        return X_WO @ make_pose(cv2.Rodrigues(np.asarray(x[:3], dtype=np.float64))[0], x[3:])

    def errors(x):  # (views, 4, 2) pixels
        X = pose(x)
        P_W = X[:3, :3] @ P_O + X[:3, 3:4]  # (views, 3, 4)
        if pinhole:  # vectorised over views: the fit evaluates this many times
            P_C = X_CW[:, :3, :3] @ P_W + X_CW[:, :3, 3:4]
            z = P_C[:, 2:3]
            proj = np.swapaxes((K @ P_C)[:, :2] / np.where(z > 0, z, np.nan), 1, 2)
        else:
            proj = np.stack([cam.project(p.T) for cam, p in zip(cams, P_W, strict=True)])
        r = proj - uv
        return np.where(np.isfinite(r), r, 1e3)  # a corner behind a camera: far off

    sol = least_squares(lambda x: errors(x).ravel(), np.zeros(6), loss=loss, f_scale=1.0,
                        x_scale=[0.01] * 3 + [0.001] * 3, ftol=1e-6, xtol=1e-6)
    rms = np.sqrt(np.mean(np.sum(errors(sol.x) ** 2, axis=-1), axis=-1))
    return pose(sol.x), rms


class AffordanceTracker:
    """World poses of all configured affordance frames from one or more cameras."""

    def __init__(self, layout: MarkerLayout, cameras):
        if isinstance(cameras, PinholeCamera):
            cameras = [cameras]
        if not isinstance(cameras, dict):
            cameras = {c.name: c for c in cameras}
        if not cameras:
            raise ValueError("cameras must contain at least one PinholeCamera")
        for name, cam in cameras.items():
            if not isinstance(cam, PinholeCamera):
                raise ValueError(f"cameras[{name!r}] must be a PinholeCamera, got {type(cam).__name__}")
        self.layout = layout
        self.cameras: dict[str, PinholeCamera] = dict(cameras)
        self.settings = layout.settings
        self.detector = ArucoMarkerDetector(layout.settings.dictionary)
        self._objects = {name: _ObjectState() for name in layout.objects}
        self._t_last = -np.inf
        self.last_observations: list[MarkerObservation] = []
        self.last_detections: list[MarkerDetection] = []

    def reset(self) -> None:
        self._objects = {name: _ObjectState() for name in self.layout.objects}
        self._t_last = -np.inf

    def set_camera_pose(self, camera: str, X_WC) -> None:
        """Move a camera (e.g. wrist camera after forward kinematics)."""
        if camera not in self.cameras:
            raise ValueError(f"camera {camera!r} is unknown; known: {sorted(self.cameras)}")
        self.cameras[camera] = self.cameras[camera].with_pose(X_WC)

    # ------------------------------------------------------------------ core
    def _quality(self, err: float, side_px: float, ambiguity: float, had_history: bool) -> float:
        s = self.settings
        q = np.exp(-err / max(s.reprojection_scale_px, 1e-9))
        q *= min(1.0, side_px / 60.0)  # small markers constrain rotation poorly
        if not had_history:
            q *= 1.0 - 0.5 * ambiguity  # nearly-equal IPPE solutions: less sure
        return float(q)

    def observe(self, images: dict, t: float) -> list[MarkerObservation]:
        """Per-camera marker observations (no state change apart from detections)."""
        s = self.settings
        raw = []  # (camera, detection, spec, solutions)
        self.last_detections = []
        for cam_name, image in images.items():
            if cam_name not in self.cameras:
                raise ValueError(f"images has camera {cam_name!r}, unknown; known: {sorted(self.cameras)}")
            if image is None:
                continue
            cam = self.cameras[cam_name]
            img = np.asarray(image)
            if img.shape[:2] != (cam.height, cam.width):
                raise ValueError(
                    f"images[{cam_name!r}] has shape {img.shape}, camera expects "
                    f"({cam.height}, {cam.width}[, C])"
                )
            dets = self.detector.detect(img, cam_name)
            self.last_detections += dets
            for det in dets:
                spec = self.layout.markers.get(det.marker_id)
                if spec is None or det.side_px < s.min_side_px:
                    continue
                sols = solve_marker_pose(det.corners, spec.length, cam)
                if det.corners_opencv is not None:
                    # Edge refinement can fail on a partly occluded or cut-off edge: its
                    # corners then no longer fit a square (well-refined ones fit to
                    # ~0.05 px). OpenCV's corners are biased but consistent; fall back.
                    if sols[0].reprojection_px > 0.25:
                        alt = solve_marker_pose(det.corners_opencv, spec.length, cam)
                        if alt[0].reprojection_px < 0.5 * sols[0].reprojection_px:
                            sols = alt
                raw.append((cam, det, spec, sols))

        # Group by object; pick the IPPE solution per observation.
        obs: list[MarkerObservation] = []
        by_object: dict[str, list] = {}
        for item in raw:
            by_object.setdefault(item[2].object_name, []).append(item)
        for obj, items in by_object.items():
            state = self._objects[obj]
            X_WO_ref = state.X_WO
            had_history = X_WO_ref is not None
            if not had_history:
                # Anchor on the least ambiguous observation, then make the others agree.
                def ambiguity(item):
                    sols = item[3]
                    return sols[0].reprojection_px / max(sols[1].reprojection_px, 1e-12) \
                        if len(sols) > 1 else 0.0
                cam, det, spec, sols = min(items, key=ambiguity)
                cands = [cam.X_WC @ sol.X_CM @ invert_pose(spec.X_OM) for sol in sols]
                if s.upright_prior:
                    X_WO_ref = max(cands, key=lambda X: X[2, 2])  # object z closest to up
                else:
                    X_WO_ref = cands[0]
            for cam, det, spec, sols in items:
                X_CM_pred = cam.X_CW @ X_WO_ref @ spec.X_OM
                sol, amb = choose_solution(sols, X_CM_pred)
                X_WO = cam.X_WC @ sol.X_CM @ invert_pose(spec.X_OM)
                accepted, reason = True, ""
                if sol.reprojection_px > s.max_reprojection_px:
                    accepted = False
                    reason = (f"marker {spec.marker_id} in {cam.name}: reprojection error "
                              f"{sol.reprojection_px:.2f} px > max_reprojection_px {s.max_reprojection_px}")
                obs.append(MarkerObservation(
                    cam.name, spec.marker_id, obj, det.corners, sol.X_CM, X_WO,
                    sol.reprojection_px, amb,
                    self._quality(sol.reprojection_px, det.side_px, amb, had_history),
                    accepted, reason, cam,
                ))
        return obs

    def _agree(self, a: MarkerObservation, b: MarkerObservation) -> bool:
        s = self.settings
        return (np.rad2deg(rotation_angle(a.X_WO[:3, :3], b.X_WO[:3, :3])) <= s.fusion_gate_deg
                and np.linalg.norm(a.X_WO[:3, 3] - b.X_WO[:3, 3]) <= s.fusion_gate_m)

    def _fuse(self, good: list[MarkerObservation]) -> tuple[np.ndarray, list[MarkerObservation]]:
        """One object's pose from its accepted observations, and the ones it used.

        Each observation seeds a start: the quality-weighted mean of the observations
        that agree with it (``fusion_gate_deg`` / ``fusion_gate_m``). From each start
        one joint corner fit of every view (:func:`refine_object_pose`, Cauchy loss,
        so views far off barely pull) counts the views that reproject within
        ``max_reprojection_px``; the start with the most such views (then the most
        quality) wins, and if it left views out the pose is refitted on the others
        (Huber loss). If no view fits, the best observation's gated mean stands (with
        one observation, that observation's pose)."""
        def views(obs):
            return [(o.pinhole, self.layout.markers[o.marker_id].X_OM,
                     self.layout.markers[o.marker_id].length, o.corners) for o in obs]

        ranked = sorted(good, key=lambda o: -o.quality)
        gated = [o for o in ranked if o is ranked[0] or self._agree(o, ranked[0])]
        fallback = (average_poses([o.X_WO for o in gated], [o.quality for o in gated]), gated)
        if len(good) == 1:
            return fallback
        best, best_score, tried = None, None, set()
        for ref in ranked:
            group = [o for o in ranked if o is ref or self._agree(o, ref)]
            key = frozenset(map(id, group))
            if key in tried:
                continue
            tried.add(key)
            start = average_poses([o.X_WO for o in group], [o.quality for o in group])
            X, rms = refine_object_pose(start, views(ranked), loss="cauchy")
            inliers = [o for o, r in zip(ranked, rms, strict=True) if r <= self.settings.max_reprojection_px]
            score = (len(inliers), sum(o.quality for o in inliers))
            if inliers and (best_score is None or score > best_score):
                best, best_score = (X, inliers), score
            if len(inliers) == len(ranked):
                break  # every view fits: no start can do better
        if best is None:
            return fallback
        X, inliers = best
        if len(inliers) == len(ranked):
            return X, inliers  # all views fit: the Cauchy fit is the least-squares one
        X, rms = refine_object_pose(X, views(inliers))
        if np.all(rms <= self.settings.max_reprojection_px):
            return X, inliers
        return fallback

    def update(self, images: dict, t: float) -> dict[str, TrackedPose]:
        """Process one set of simultaneous images taken at time ``t`` (seconds)."""
        if not isinstance(t, int | float) or not np.isfinite(t):
            raise ValueError(f"t must be a finite time in seconds, got {t!r}")
        if t < self._t_last:
            raise ValueError(f"t must not decrease: got {t} after {self._t_last}")
        if not isinstance(images, dict):
            raise ValueError(f"images must be a dict camera name -> image, got {type(images).__name__}")
        self._t_last = float(t)
        obs = self.observe(images, t)
        self.last_observations = obs
        s = self.settings
        for obj, state in self._objects.items():
            mine = [o for o in obs if o.object_name == obj]
            good = [o for o in mine if o.accepted and o.quality > 0]
            if not good:
                rejected = [o.reason for o in mine if not o.accepted]
                if rejected:
                    state.last_reject = rejected[0]
                continue
            # Why a joint fit rather than the best marker or a mean of per-marker poses:
            # a single small marker fixes its depth poorly (20 px at 0.8 m in TeaWorld:
            # 5-15 mm along the view ray), so two markers' object poses often disagree by
            # more than the gate, and a mean of two such estimates gains at most
            # sqrt(2). Fitting all corners of all the object's markers (several sides of
            # a cup) in all cameras at once uses what the object knows: the markers sit
            # centimetres apart on one rigid body and the cameras see it from different
            # sides, which pins depth down far better (docs/perception.md, "Several
            # markers per object"). The fit works on the detected corners, so a marker
            # whose IPPE branch was wrong still fits; a view that cannot agree with the
            # others on one pose (a corrupted corner, a marker glued elsewhere than the
            # layout says) is left out. With one observation this is the gated pose.
            X_WO, used = self._fuse(good)
            if state.X_WO is not None:
                jump = np.rad2deg(rotation_angle(state.X_WO[:3, :3], X_WO[:3, :3]))
                if jump > s.max_rotation_jump_deg and t - state.t <= s.max_unseen_s:
                    # Most likely a wrong IPPE choice in every camera; keep the old pose.
                    state.last_reject = f"rotation jump {jump:.1f} deg > max_rotation_jump_deg"
                    continue
            state.X_WO = X_WO
            state.t = float(t)
            state.quality = float(1.0 - np.prod([1.0 - o.quality for o in used]))
            state.cameras = tuple(sorted({o.camera for o in used}))
            state.last_reject = ""
        return self.poses(t)

    def poses(self, t: float) -> dict[str, TrackedPose]:
        """Current estimate of every affordance at time ``t`` (no new images)."""
        s = self.settings
        out = {}
        for name, aff in self.layout.affordances.items():
            st = self._objects[aff.object_name]
            if st.X_WO is None:
                reason = st.last_reject or "object never seen"
                out[name] = TrackedPose(name, None, float("nan"), 0.0, True, LOST,
                                        f"{aff.object_name}: {reason}")
                continue
            X_WA = st.X_WO @ aff.X_OA
            age = t - st.t
            if age <= 0:
                out[name] = TrackedPose(name, X_WA, st.t, st.quality, False, TRACKING, "",
                                        st.cameras)
            elif age <= s.max_unseen_s:
                q = st.quality * (1.0 - age / s.max_unseen_s)
                out[name] = TrackedPose(name, X_WA, st.t, q, False, STALE,
                                        f"{aff.object_name}: unseen for {age:.3f} s"
                                        + (f"; {st.last_reject}" if st.last_reject else ""),
                                        st.cameras)
            else:
                out[name] = TrackedPose(
                    name, X_WA, st.t, 0.0, True, LOST,
                    f"{aff.object_name}: unseen for {age:.3f} s > max_unseen_s {s.max_unseen_s}"
                    + (f"; {st.last_reject}" if st.last_reject else ""),
                    st.cameras,
                )
        return out

    def object_pose(self, object_name: str) -> np.ndarray | None:
        if object_name not in self._objects:
            raise ValueError(f"object {object_name!r} is unknown; known: {sorted(self._objects)}")
        return self._objects[object_name].X_WO
