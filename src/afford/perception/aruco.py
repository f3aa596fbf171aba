"""ArUco marker detection and single-marker pose with the IPPE two-solution ambiguity.

Marker frame M (OpenCV's convention for ``SOLVEPNP_IPPE_SQUARE``): origin at the
marker centre, x to the right and y up in the printed marker image, z out of the
printed face toward the viewer. ``length`` is the edge of the outer black square
in metres (what ``cv2.aruco.generateImageMarker`` draws including its border).

A planar square seen from a distance has two poses that explain its corners almost
equally well (the marker tilted toward or away from the camera). ``solvePnPGeneric``
with ``SOLVEPNP_IPPE_SQUARE`` returns both; :func:`choose_solution` keeps the one
that agrees with a prediction (temporal consistency) and falls back to the lower
reprojection error when there is no history.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from afford.frames import make_pose, rotation_angle
from afford.perception.camera import PinholeCamera

DICTIONARIES = {
    name: getattr(cv2.aruco, name) for name in dir(cv2.aruco) if name.startswith("DICT_")
}


def get_dictionary(name: str):
    if name not in DICTIONARIES:
        raise ValueError(
            f"dictionary must be one of cv2.aruco's DICT_* names, got {name!r}"
            f" (e.g. 'DICT_4X4_50')"
        )
    return cv2.aruco.getPredefinedDictionary(DICTIONARIES[name])


def marker_image(marker_id: int, pixels: int, dictionary: str = "DICT_4X4_50",
                 white_margin: int = 0) -> np.ndarray:
    """The printable marker (uint8, black border included), optionally with a white margin."""
    img = cv2.aruco.generateImageMarker(get_dictionary(dictionary), int(marker_id), int(pixels))
    if white_margin:
        img = cv2.copyMakeBorder(img, *([int(white_margin)] * 4), cv2.BORDER_CONSTANT, value=255)
    return img


def marker_object_points(length: float) -> np.ndarray:
    """Corner coordinates in M, in the order IPPE_SQUARE and the detector use."""
    h = float(length) / 2.0
    return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])


@dataclass(frozen=True)
class MarkerDetection:
    """One detected marker: id and its four corners (4, 2) in pixels of ``camera``."""

    marker_id: int
    corners: np.ndarray
    camera: str
    # OpenCV's own corners when ``corners`` were re-estimated from the edges.
    corners_opencv: np.ndarray | None = None

    @property
    def side_px(self) -> float:
        """Mean edge length in pixels: a proxy for how well the pose is constrained."""
        c = self.corners
        return float(np.mean(np.linalg.norm(c - np.roll(c, -1, axis=0), axis=1)))


@dataclass(frozen=True)
class MarkerPoseSolution:
    X_CM: np.ndarray
    reprojection_px: float


def refine_corners_edges(gray, corners, n_samples: int = 12) -> np.ndarray:
    """Re-estimate a marker's four corners as intersections of its four outer edges.

    Why: OpenCV's sub-pixel corner refinement is made for chessboard X-corners; on the
    L-corners of a marker it shrinks the square by ~0.3 px, a depth bias of ~1 % of the
    distance for 30-60 px markers, and APRILTAG refinement costs 75-170 ms an image. Here
    each edge is sampled at ``n_samples`` points away from the corners; along the edge
    normal the 50 % crossing between the outside (white quiet zone) and the inside
    (black border) is located with sub-pixel interpolation (unbiased under symmetric
    blur and anti-aliasing), a robust line (``cv2.fitLine``, Huber) is fitted per edge
    and adjacent lines are intersected. Measured in docs/perception.md: 10x smaller
    position error on synthetic and MuJoCo renders at ~1-2 ms per marker. Falls back to
    the input corners when an edge has too little contrast or the result moves a
    corner by more than 2 px.
    """
    g = np.asarray(gray, np.float32)
    c = np.asarray(corners, np.float64).reshape(4, 2)
    side = float(np.mean(np.linalg.norm(c - np.roll(c, -1, 0), axis=1)))
    # Stay within the black border (one module = side / 6 for 4x4 markers).
    hw = max(1.5, min(4.0, 0.8 * side / 6.0))
    a, b = c, np.roll(c, -1, 0)  # edge i runs from corner i to corner i + 1
    d = (b - a) / np.maximum(np.linalg.norm(b - a, axis=1, keepdims=True), 1e-9)
    nrm = np.stack([-d[:, 1], d[:, 0]], 1)
    nrm *= np.sign(np.einsum("ij,ij->i", c.mean(0) - a, nrm))[:, None]  # toward the inside
    ts = np.linspace(0.15, 0.85, n_samples)
    offs = np.linspace(-hw, hw, int(np.ceil(2 * hw / 0.25)) + 1)
    base = a[:, None, :] + ts[None, :, None] * (b - a)[:, None, :]  # (4, S, 2)
    P = base[:, :, None, :] + offs[None, None, :, None] * nrm[:, None, None, :]
    prof = cv2.remap(g, P[..., 0].reshape(4 * n_samples, -1).astype(np.float32),
                     P[..., 1].reshape(4 * n_samples, -1).astype(np.float32), cv2.INTER_LINEAR)
    light, dark = prof[:, :3].mean(1), prof[:, -3:].mean(1)
    sgn = prof - 0.5 * (light + dark)[:, None]
    cross = (sgn[:, :-1] > 0) & (sgn[:, 1:] <= 0)
    j = np.argmin(np.where(cross, np.abs(offs[:-1])[None], np.inf), axis=1)
    r = np.arange(len(j))
    step = sgn[r, j] - sgn[r, j + 1]
    o = offs[j] + (offs[1] - offs[0]) * sgn[r, j] / np.where(step == 0, 1.0, step)
    ok = (cross.any(1) & (light - dark > 20)).reshape(4, n_samples)
    pts = (base.reshape(-1, 2) + o[:, None] * np.repeat(nrm, n_samples, 0)).reshape(4, n_samples, 2)
    lines = []
    for i in range(4):
        if ok[i].sum() < 3:
            return c
        vx, vy, x0, y0 = cv2.fitLine(pts[i][ok[i]].astype(np.float32), cv2.DIST_HUBER, 0,
                                     0.01, 0.01).ravel()
        lines.append((np.array([x0, y0], float), np.array([vx, vy], float)))
    out = np.zeros((4, 2))
    for i in range(4):  # corner i joins edge i - 1 and edge i
        (p1, d1), (p2, d2) = lines[i - 1], lines[i]
        A = np.array([d1, -d2]).T
        if abs(np.linalg.det(A)) < 1e-6:
            return c
        out[i] = p1 + np.linalg.solve(A, p2 - p1)[0] * d1
    return c if np.abs(out - c).max() > 2.0 else out


class ArucoMarkerDetector:
    """``cv2.aruco.ArucoDetector`` plus corner refinement.

    ``corner_refinement``: ``"edges"`` (default: OpenCV sub-pixel, then
    :func:`refine_corners_edges`), or one of OpenCV's ``"none"``, ``"subpix"``,
    ``"contour"``, ``"apriltag"``.
    """

    def __init__(self, dictionary: str = "DICT_4X4_50", corner_refinement: str = "edges",
                 parameters: cv2.aruco.DetectorParameters | None = None):
        refine = {
            "none": cv2.aruco.CORNER_REFINE_NONE,
            "subpix": cv2.aruco.CORNER_REFINE_SUBPIX,
            "contour": cv2.aruco.CORNER_REFINE_CONTOUR,
            "apriltag": cv2.aruco.CORNER_REFINE_APRILTAG,
        }
        if corner_refinement not in (*refine, "edges"):
            raise ValueError(f"corner_refinement must be one of {sorted((*refine, 'edges'))}, "
                             f"got {corner_refinement!r}")
        self.dictionary_name = dictionary
        self.edges = corner_refinement == "edges"
        if parameters is None:
            params = cv2.aruco.DetectorParameters()
            # Measured (docs/perception.md) on exact synthetic and on MuJoCo renders:
            # OpenCV's default sub-pixel window (0.3 of a module) shrinks the detected
            # square by ~0.3 px, a ~1 % depth bias; 0.4 with more iterations reduces it
            # on both, while larger windows (0.7) help synthetic images but pull corners
            # toward the inner bits on rendered textures (rotation errors of 2 deg).
            # APRILTAG refinement is more accurate but costs 75-170 ms per image.
            params.cornerRefinementWinSize = 10
            params.relativeCornerRefinmentWinSize = 0.4  # (sic) OpenCV's spelling
            params.cornerRefinementMaxIterations = 100
            params.cornerRefinementMinAccuracy = 0.01
        else:
            params = parameters
        params.cornerRefinementMethod = refine["subpix" if self.edges else corner_refinement]
        self._detector = cv2.aruco.ArucoDetector(get_dictionary(dictionary), params)

    def detect(self, image, camera: str = "camera") -> list[MarkerDetection]:
        img = np.asarray(image)
        if img.ndim == 3 and img.shape[2] in (3, 4):
            img = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY if img.shape[2] == 3 else cv2.COLOR_RGBA2GRAY)
        elif img.ndim != 2:
            raise ValueError(f"image must be (H, W) or (H, W, 3|4), got shape {img.shape}")
        if img.dtype != np.uint8:
            raise ValueError(f"image must be uint8, got dtype {img.dtype}")
        corners, ids, _ = self._detector.detectMarkers(img)
        if ids is None:
            return []
        out = []
        for c, i in zip(corners, ids.ravel(), strict=True):
            c = np.asarray(c, dtype=np.float64).reshape(4, 2)
            if self.edges:
                out.append(MarkerDetection(int(i), refine_corners_edges(img, c), camera, c))
            else:
                out.append(MarkerDetection(int(i), c, camera))
        return out


def solve_marker_pose(corners, length: float, camera: PinholeCamera) -> list[MarkerPoseSolution]:
    """Both IPPE_SQUARE solutions ``X_CM``, best reprojection error first."""
    if not length > 0:
        raise ValueError(f"marker length must be > 0 metres, got {length!r}")
    img = np.ascontiguousarray(np.asarray(corners, dtype=np.float64).reshape(4, 1, 2))
    obj = np.ascontiguousarray(marker_object_points(length).reshape(4, 1, 3))
    n, rvecs, tvecs, errs = cv2.solvePnPGeneric(
        obj, img, camera.K, camera.dist, flags=cv2.SOLVEPNP_IPPE_SQUARE
    )
    sols = []
    for k in range(n):
        R, _ = cv2.Rodrigues(rvecs[k])
        sols.append(MarkerPoseSolution(make_pose(R, tvecs[k].ravel()), float(np.ravel(errs)[k])))
    sols.sort(key=lambda s: s.reprojection_px)
    return sols


def pose_distance(X_a, X_b, metres_per_radian: float = 0.1) -> float:
    """Scalar pose distance: translation (m) + rotation angle (rad) scaled to metres."""
    return float(
        np.linalg.norm(X_a[:3, 3] - X_b[:3, 3])
        + metres_per_radian * rotation_angle(X_a[:3, :3], X_b[:3, :3])
    )


def choose_solution(
    solutions: list[MarkerPoseSolution], X_CM_predicted: np.ndarray | None = None
) -> tuple[MarkerPoseSolution, float]:
    """Pick one IPPE solution; returns it and an ambiguity ratio in [0, 1].

    With a prediction (previous pose expressed in this camera), keep the solution
    whose rotation is closest to it: the flip between the two solutions is a
    rotation, while the positions nearly coincide. Without one, keep the lower
    reprojection error. The ratio ``err_best / err_other`` is near 1 when the two
    solutions are indistinguishable from the image alone.
    """
    if not solutions:
        raise ValueError("solutions must not be empty")
    if len(solutions) == 1:
        return solutions[0], 0.0
    a, b = solutions[0], solutions[1]
    ratio = a.reprojection_px / b.reprojection_px if b.reprojection_px > 0 else 1.0
    if X_CM_predicted is None:
        return a, float(ratio)
    best = min(solutions, key=lambda s: pose_distance(s.X_CM, X_CM_predicted))
    return best, float(ratio)


def reprojection_rms(X_CM, corners, length: float, camera: PinholeCamera) -> float:
    uv = camera.project_camera(
        (X_CM[:3, :3] @ marker_object_points(length).T).T + X_CM[:3, 3]
    )
    return float(np.sqrt(np.mean(np.sum((uv - np.asarray(corners)) ** 2, axis=-1))))


def marker_corners_world(X_WM, length: float) -> np.ndarray:
    """Corner positions (4, 3) of a marker at ``X_WM`` in detector order."""
    return (X_WM[:3, :3] @ marker_object_points(length).T).T + X_WM[:3, 3]


__all__ = [
    "ArucoMarkerDetector",
    "MarkerDetection",
    "MarkerPoseSolution",
    "choose_solution",
    "get_dictionary",
    "marker_corners_world",
    "marker_image",
    "marker_object_points",
    "refine_corners_edges",
    "pose_distance",
    "reprojection_rms",
    "solve_marker_pose",
]
