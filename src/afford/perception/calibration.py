"""Marker-to-affordance calibration and drawing helpers.

Calibration: a few observations, each a marker pose ``X_WM`` (from an image) and the
affordance pose ``X_WA`` measured some other way (e.g. the robot's tool frame placed
on the affordance, or the simulator's truth). ``X_MA = inv(X_WM) X_WA`` per
observation; the result is their pose average, with per-observation residuals.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from afford.frames import check_pose, invert_pose, rotation_angle
from afford.perception.aruco import ArucoMarkerDetector, choose_solution, solve_marker_pose
from afford.perception.camera import PinholeCamera
from afford.perception.tracker import average_poses


@dataclass(frozen=True)
class Calibration:
    X_MA: np.ndarray
    residual_mm: np.ndarray  # per observation
    residual_deg: np.ndarray


def calibrate_marker_to_affordance(X_WM_list, X_WA_list) -> Calibration:
    if len(X_WM_list) != len(X_WA_list) or len(X_WM_list) == 0:
        raise ValueError(f"need as many X_WM as X_WA (>= 1), got {len(X_WM_list)} and {len(X_WA_list)}")
    X_MA_i = [invert_pose(check_pose(a, f"X_WM[{k}]")) @ check_pose(b, f"X_WA[{k}]")
              for k, (a, b) in enumerate(zip(X_WM_list, X_WA_list, strict=True))]
    X_MA = average_poses(X_MA_i, np.ones(len(X_MA_i)))
    res_mm = np.array([1e3 * np.linalg.norm(X[:3, 3] - X_MA[:3, 3]) for X in X_MA_i])
    res_deg = np.array([np.rad2deg(rotation_angle(X[:3, :3], X_MA[:3, :3])) for X in X_MA_i])
    return Calibration(X_MA, res_mm, res_deg)


def marker_pose_in_image(image, camera: PinholeCamera, marker_id: int, length: float,
                         dictionary: str = "DICT_4X4_50", upright: bool = False) -> np.ndarray:
    """``X_WM`` of one marker in one image (lower reprojection error, or the solution
    with the marker z closest to world up when ``upright``)."""
    dets = [d for d in ArucoMarkerDetector(dictionary).detect(image) if d.marker_id == marker_id]
    if not dets:
        raise ValueError(f"marker {marker_id} not found in the image")
    sols = solve_marker_pose(dets[0].corners, length, camera)
    if upright:
        X = max((camera.X_WC @ s.X_CM for s in sols), key=lambda X: X[2, 2])
        return X
    sol, _ = choose_solution(sols)
    return camera.X_WC @ sol.X_CM


def draw_frame(image, camera: PinholeCamera, X_WA, label: str = "", length: float = 0.03,
               color=(255, 255, 0)) -> np.ndarray:
    """Draw the axes of world pose ``X_WA`` (x red, y green, z blue) with a label."""
    X_CA = camera.X_CW @ np.asarray(X_WA, dtype=np.float64)
    if X_CA[2, 3] <= 0:
        return image
    rvec, _ = cv2.Rodrigues(X_CA[:3, :3])
    # Images are RGB here; drawFrameAxes draws x as (0,0,255) in BGR -> swap around it.
    bgr = np.ascontiguousarray(image[..., ::-1])
    cv2.drawFrameAxes(bgr, camera.K, camera.dist, rvec, X_CA[:3, 3], length, 2)
    out = np.ascontiguousarray(bgr[..., ::-1])
    if label:
        uv = camera.project(X_WA[:3, 3])
        if np.all(np.isfinite(uv)):
            cv2.putText(out, label, (int(uv[0]) + 4, int(uv[1]) - 4), cv2.FONT_HERSHEY_SIMPLEX,
                        0.4, color, 1, cv2.LINE_AA)
    return out
