"""Exact synthetic marker images: ArUco textures warped into a pinhole camera.

Used by tests and the speed benchmark where ground truth must be exact. Each
marker is drawn (with a white margin, as printed on an object) by a homography
from its texture to the image, rendered at ``supersample`` times the resolution
and area-averaged down, which gives realistic anti-aliased edges. Lens distortion
is not simulated (use ``dist = 0`` cameras).
"""

from __future__ import annotations

import cv2
import numpy as np

from afford.frames import transform_points
from afford.perception.aruco import marker_image
from afford.perception.camera import PinholeCamera


def render_marker_scene(
    camera: PinholeCamera,
    markers,
    dictionary: str = "DICT_4X4_50",
    background: int = 110,
    supersample: int = 3,
    noise_std: float = 0.0,
    margin_fraction: float = 0.25,
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    """Grey uint8 image (H, W) of ``markers``: iterable of ``(marker_id, length, X_WM)``.

    Markers facing away from the camera or partly behind it are not drawn.
    """
    S = int(supersample)
    if S < 1:
        raise ValueError(f"supersample must be >= 1, got {supersample!r}")
    W, H = camera.width * S, camera.height * S
    K = camera.K.copy()
    K[:2, :] *= S
    K[0, 2] = S * (camera.K[0, 2] + 0.5) - 0.5
    K[1, 2] = S * (camera.K[1, 2] + 0.5) - 0.5
    canvas = np.full((H, W), int(background), np.uint8)
    X_CW = camera.X_CW
    n_px = 120  # texture resolution of the black square
    margin = int(round(margin_fraction * n_px))
    for marker_id, length, X_WM in markers:
        X_CM = X_CW @ np.asarray(X_WM, dtype=np.float64)
        to_cam = -X_CM[:3, 3]
        if float(X_CM[:3, 2] @ to_cam) <= 0:
            continue  # back face
        tex = marker_image(marker_id, n_px, dictionary, white_margin=margin)
        h = length / 2.0 * (n_px + 2 * margin) / n_px
        corners_M = np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]])
        p_C = transform_points(X_CM, corners_M)
        if np.any(p_C[:, 2] <= 1e-6):
            continue
        uv = (K @ (p_C / p_C[:, 2:3]).T).T[:, :2]
        n = tex.shape[0]
        src = np.array([[-0.5, -0.5], [n - 0.5, -0.5], [n - 0.5, n - 0.5], [-0.5, n - 0.5]])
        Hm = cv2.getPerspectiveTransform(src.astype(np.float32), uv.astype(np.float32))
        cv2.warpPerspective(tex, Hm, (W, H), dst=canvas, flags=cv2.INTER_LINEAR,
                            borderMode=cv2.BORDER_TRANSPARENT)
    img = cv2.resize(canvas, (camera.width, camera.height), interpolation=cv2.INTER_AREA) \
        if S > 1 else canvas
    if noise_std > 0:
        rng = rng or np.random.default_rng(0)
        img = np.clip(img + rng.normal(0.0, noise_std, img.shape), 0, 255).astype(np.uint8)
    return img
