"""Pinhole camera model with OpenCV conventions.

Camera frame C: x right, y down, z forward along the optical axis (OpenCV). ``X_WC``
is the pose of the camera in the world. Distortion coefficients follow OpenCV's
order ``(k1, k2, p1, p2[, k3[, k4, k5, k6]])``; all geometry is float64.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from afford.frames import check_pose, invert_pose, transform_points


def _check_intrinsics(K) -> np.ndarray:
    K = np.asarray(K, dtype=np.float64)
    if K.shape != (3, 3):
        raise ValueError(f"camera K must have shape (3, 3), got {K.shape}")
    if not np.all(np.isfinite(K)):
        raise ValueError(f"camera K contains NaN or inf: {K.tolist()}")
    if K[0, 0] <= 0 or K[1, 1] <= 0:
        raise ValueError(f"camera K focal lengths must be > 0, got fx={K[0, 0]}, fy={K[1, 1]}")
    if not np.allclose(K[2], [0.0, 0.0, 1.0]) or K[1, 0] != 0.0:
        raise ValueError(f"camera K must be upper triangular with last row [0, 0, 1], got {K.tolist()}")
    return K


@dataclass(frozen=True)
class PinholeCamera:
    """Intrinsics ``K`` (3x3), distortion ``dist``, image size and extrinsics ``X_WC``."""

    K: np.ndarray
    width: int
    height: int
    X_WC: np.ndarray = field(default_factory=lambda: np.eye(4))
    dist: np.ndarray = field(default_factory=lambda: np.zeros(5))
    name: str = "camera"

    def __post_init__(self) -> None:
        object.__setattr__(self, "K", _check_intrinsics(self.K))
        for key in ("width", "height"):
            value = getattr(self, key)
            if int(value) != value or value <= 0:
                raise ValueError(f"camera {key} must be a positive integer, got {value!r}")
            object.__setattr__(self, key, int(value))
        object.__setattr__(self, "X_WC", check_pose(self.X_WC, "camera X_WC").copy())
        dist = np.asarray(self.dist, dtype=np.float64).ravel()
        if dist.size not in (4, 5, 8, 12, 14) or not np.all(np.isfinite(dist)):
            raise ValueError(f"camera dist must be 4, 5, 8, 12 or 14 finite values, got {dist.tolist()}")
        object.__setattr__(self, "dist", dist)

    # ----------------------------------------------------------------- builders
    @classmethod
    def from_fov(cls, width: int, height: int, fovy_deg: float, X_WC=None, name="camera"):
        """Square pixels, principal point at the image centre, vertical field of view."""
        if not 0.0 < fovy_deg < 180.0:
            raise ValueError(f"fovy_deg must be in (0, 180), got {fovy_deg!r}")
        f = 0.5 * height / np.tan(np.deg2rad(fovy_deg) / 2.0)
        K = np.array([[f, 0.0, (width - 1) / 2.0], [0.0, f, (height - 1) / 2.0], [0, 0, 1.0]])
        return cls(K=K, width=width, height=height, X_WC=np.eye(4) if X_WC is None else X_WC,
                   name=name)

    def with_pose(self, X_WC) -> PinholeCamera:
        return PinholeCamera(self.K, self.width, self.height, X_WC, self.dist, self.name)

    @property
    def X_CW(self) -> np.ndarray:
        return invert_pose(self.X_WC)

    @property
    def has_distortion(self) -> bool:
        return bool(np.any(self.dist != 0.0))

    # ------------------------------------------------------------- projection
    def project(self, p_W) -> np.ndarray:
        """World points (..., 3) to pixel coordinates (..., 2) (with distortion).

        Points behind the camera give NaN pixels rather than a mirrored image.
        """
        p_W = np.asarray(p_W, dtype=np.float64)
        p_C = transform_points(self.X_CW, p_W)
        return self.project_camera(p_C)

    def project_camera(self, p_C) -> np.ndarray:
        p_C = np.asarray(p_C, dtype=np.float64)
        shape = p_C.shape[:-1]
        pts = p_C.reshape(-1, 3)
        uv, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), self.K, self.dist)
        uv = uv.reshape(-1, 2)
        uv[pts[:, 2] <= 0] = np.nan
        return uv.reshape(shape + (2,))

    def undistort_pixels(self, uv) -> np.ndarray:
        """Pixels (..., 2) to normalised image coordinates (x/z, y/z) (..., 2)."""
        uv = np.asarray(uv, dtype=np.float64)
        shape = uv.shape[:-1]
        if not self.has_distortion:
            xy = (uv.reshape(-1, 2) - self.K[:2, 2]) / np.diag(self.K)[:2]
            # account for skew
            xy[:, 0] -= self.K[0, 1] / self.K[0, 0] * xy[:, 1]
            return xy.reshape(shape + (2,))
        out = cv2.undistortPoints(uv.reshape(-1, 1, 2), self.K, self.dist)
        return out.reshape(shape + (2,))

    def backproject(self, uv, depth, frame: str = "world") -> np.ndarray:
        """Pixels (..., 2) with z-depth (...) in metres to 3D points (..., 3).

        ``depth`` is the distance along the optical axis (what RealSense and the
        MuJoCo renderer give), not the ray length.
        """
        depth = np.asarray(depth, dtype=np.float64)
        xy = self.undistort_pixels(uv)
        p_C = np.concatenate([xy, np.ones(xy.shape[:-1] + (1,))], axis=-1) * depth[..., None]
        if frame == "camera":
            return p_C
        if frame != "world":
            raise ValueError(f"frame must be 'world' or 'camera', got {frame!r}")
        return transform_points(self.X_WC, p_C)

    def ray(self, uv) -> np.ndarray:
        """Unit viewing rays in the world frame for pixels (..., 2)."""
        xy = self.undistort_pixels(uv)
        d_C = np.concatenate([xy, np.ones(xy.shape[:-1] + (1,))], axis=-1)
        d_C /= np.linalg.norm(d_C, axis=-1, keepdims=True)
        return d_C @ self.X_WC[:3, :3].T

    def depth_to_points(self, depth, mask=None, frame: str = "world", stride: int = 1):
        """Depth image (H, W) in metres to an (N, 3) point cloud.

        Pixels with depth <= 0, non-finite depth, or outside ``mask`` are skipped;
        ``stride`` subsamples rows and columns. Returns ``(points, pixels)``.
        """
        depth = np.asarray(depth, dtype=np.float64)
        if depth.shape != (self.height, self.width):
            raise ValueError(
                f"depth must have shape ({self.height}, {self.width}) for camera "
                f"{self.name!r}, got {depth.shape}"
            )
        if int(stride) < 1:
            raise ValueError(f"stride must be >= 1, got {stride!r}")
        valid = np.isfinite(depth) & (depth > 0)
        if mask is not None:
            mask = np.asarray(mask, dtype=bool)
            if mask.shape != depth.shape:
                raise ValueError(f"mask must have shape {depth.shape}, got {mask.shape}")
            valid &= mask
        sub = np.zeros_like(valid)
        sub[::stride, ::stride] = True
        v, u = np.nonzero(valid & sub)
        uv = np.stack([u, v], axis=-1).astype(np.float64)
        return self.backproject(uv, depth[v, u], frame=frame), uv

    # -------------------------------------------------------------- file i/o
    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "width": self.width,
            "height": self.height,
            "K": self.K.tolist(),
            "dist": self.dist.tolist(),
            "X_WC": self.X_WC.tolist(),
        }

    @classmethod
    def from_dict(cls, d: dict) -> PinholeCamera:
        missing = [k for k in ("K", "width", "height") if k not in d]
        if missing:
            raise ValueError(f"camera description is missing field(s) {missing}")
        return cls(
            K=d["K"],
            width=d["width"],
            height=d["height"],
            X_WC=d.get("X_WC", np.eye(4)),
            dist=d.get("dist", np.zeros(5)),
            name=d.get("name", "camera"),
        )

    def save(self, path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=2))

    @classmethod
    def load(cls, path) -> PinholeCamera:
        return cls.from_dict(read_camera_file(path))


def read_camera_file(path) -> dict:
    """The JSON object of a camera file, with a clear error if it is missing or not JSON."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"camera file {str(path)!r} does not exist")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"camera file {str(path)!r} is not valid JSON: {exc}") from exc


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """``X_WC`` of an OpenCV camera at ``eye`` looking at ``target`` (y down in image)."""
    eye = np.asarray(eye, dtype=np.float64)
    z = np.asarray(target, dtype=np.float64) - eye
    if np.linalg.norm(z) < 1e-12:
        raise ValueError("look_at: eye and target coincide")
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, dtype=np.float64))
    if np.linalg.norm(x) < 1e-9:
        x = np.cross(z, [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    X = np.eye(4)
    X[:3, :3] = np.stack([x, y, z], axis=1)
    X[:3, 3] = eye
    return X
