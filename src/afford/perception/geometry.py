"""Three-point affordance frames and rigid alignment of matched points.

The demonstrator clicks three reference points on the object (paper, Appendix
"Perception pipeline"). :func:`frame_from_three_points` builds the frame F they
define: origin at the first point (or their centroid), x toward the second point,
z along the normal of the plane of the three points (right-handed with the third
point on the +y side), y = z x x. An affordance frame is stored relative to F
(``X_FA``) so that on a new view the matched points give ``X_WA = X_WF_new X_FA``.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from afford.frames import check_pose, invert_pose, make_pose

_MIN_BASELINE = 1e-6  # metres
_MIN_SINE = 1e-3  # three points closer to a line than ~0.06 degrees are degenerate


def frame_from_three_points(p0, p1, p2, origin: str = "first") -> np.ndarray:
    """``X_WF`` from three points (3,) each; raise ``ValueError`` when degenerate."""
    P = np.asarray([p0, p1, p2], dtype=np.float64)
    if P.shape != (3, 3) or not np.all(np.isfinite(P)):
        raise ValueError(f"three finite 3D points are needed, got {np.asarray([p0, p1, p2]).tolist()}")
    if origin not in ("first", "centroid"):
        raise ValueError(f"origin must be 'first' or 'centroid', got {origin!r}")
    a, b = P[1] - P[0], P[2] - P[0]
    if np.linalg.norm(a) < _MIN_BASELINE or np.linalg.norm(b) < _MIN_BASELINE:
        raise ValueError(f"points coincide: {P.tolist()}")
    x = a / np.linalg.norm(a)
    n = np.cross(x, b / np.linalg.norm(b))
    if np.linalg.norm(n) < _MIN_SINE:
        raise ValueError(f"points are (nearly) collinear: {P.tolist()}")
    z = n / np.linalg.norm(n)
    y = np.cross(z, x)
    o = P[0] if origin == "first" else P.mean(axis=0)
    return make_pose(np.stack([x, y, z], axis=1), o)


def rigid_transform_from_points(p_A, p_B, weights=None) -> np.ndarray:
    """Least-squares rigid ``X_BA`` with ``p_B ~ X_BA p_A`` (Kabsch, via scipy).

    Needs >= 3 non-collinear correspondences (N, 3).
    """
    p_A = np.asarray(p_A, dtype=np.float64)
    p_B = np.asarray(p_B, dtype=np.float64)
    if p_A.shape != p_B.shape or p_A.ndim != 2 or p_A.shape[1] != 3 or len(p_A) < 3:
        raise ValueError(f"p_A and p_B must both be (N>=3, 3), got {p_A.shape} and {p_B.shape}")
    w = np.ones(len(p_A)) if weights is None else np.asarray(weights, dtype=np.float64)
    ca = (w[:, None] * p_A).sum(0) / w.sum()
    cb = (w[:, None] * p_B).sum(0) / w.sum()
    R, _ = Rotation.align_vectors(p_B - cb, p_A - ca, weights=w)
    Rm = R.as_matrix()
    return make_pose(Rm, cb - Rm @ ca)


class ThreePointAffordance:
    """An affordance frame defined by three reference points on the object.

    ``X_FA`` is measured once (reference view): the affordance pose relative to the
    three-point frame. Later, three matched points give the affordance pose.
    """

    def __init__(self, X_FA, origin: str = "centroid"):
        self.X_FA = check_pose(X_FA, "X_FA").copy()
        self.origin = origin

    @classmethod
    def from_reference(cls, points_W, X_WA, origin: str = "centroid") -> ThreePointAffordance:
        X_WF = frame_from_three_points(*np.asarray(points_W, dtype=np.float64), origin=origin)
        return cls(invert_pose(X_WF) @ check_pose(X_WA, "X_WA"), origin)

    def affordance_pose(self, points_W) -> np.ndarray:
        X_WF = frame_from_three_points(*np.asarray(points_W, dtype=np.float64), origin=self.origin)
        return X_WF @ self.X_FA
