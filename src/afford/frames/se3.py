"""Rigid-transform helpers in monogram notation (``X_WA``: pose of A in W, 4x4).

Everything here is float64 numpy; validation helpers raise ``ValueError`` naming
the offending argument so bad poses never travel silently into a policy.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

ORTHONORMAL_TOL = 1e-6


def _as_array(value, name: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be numeric, got {value!r}") from exc
    return arr


def check_vector(p, name: str = "p", dim: int = 3) -> np.ndarray:
    """Return ``p`` as float64 with trailing dimension ``dim``; raise if malformed."""
    arr = _as_array(p, name)
    if arr.ndim < 1 or arr.shape[-1] != dim:
        raise ValueError(f"{name} must have shape (..., {dim}), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf: {arr.tolist()}")
    return arr


def check_rotation(R, name: str = "R", tol: float = ORTHONORMAL_TOL) -> np.ndarray:
    """Return ``R`` (..., 3, 3) as float64; raise unless finite, orthonormal, det +1."""
    arr = _as_array(R, name)
    if arr.ndim < 2 or arr.shape[-2:] != (3, 3):
        raise ValueError(f"{name} must have shape (..., 3, 3), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    err = np.abs(np.swapaxes(arr, -1, -2) @ arr - np.eye(3)).max(initial=0.0)
    if err > tol:
        raise ValueError(f"{name} is not orthonormal (max |R^T R - I| = {err:.3g} > {tol:g})")
    det = np.linalg.det(arr)
    if np.any(det < 0):
        raise ValueError(f"{name} is a reflection (det = {np.min(det):.3g}), not a rotation")
    return arr


def check_pose(X, name: str = "X", tol: float = ORTHONORMAL_TOL) -> np.ndarray:
    """Return ``X`` (..., 4, 4) as float64; raise unless it is a finite rigid transform."""
    arr = _as_array(X, name)
    if arr.ndim < 2 or arr.shape[-2:] != (4, 4):
        raise ValueError(f"{name} must have shape (..., 4, 4), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    if np.abs(arr[..., 3, :] - np.array([0.0, 0.0, 0.0, 1.0])).max(initial=0.0) > tol:
        raise ValueError(f"{name} bottom row must be [0, 0, 0, 1]")
    check_rotation(arr[..., :3, :3], f"{name} rotation", tol)
    return arr


def make_pose(R, p) -> np.ndarray:
    """Stack rotation(s) ``R`` (..., 3, 3) and origin(s) ``p`` (..., 3) into 4x4 poses."""
    R = np.asarray(R, dtype=np.float64)
    p = np.asarray(p, dtype=np.float64)
    batch = np.broadcast_shapes(R.shape[:-2], p.shape[:-1])
    X = np.zeros(batch + (4, 4))
    X[..., :3, :3] = R
    X[..., :3, 3] = p
    X[..., 3, 3] = 1.0
    return X


def invert_pose(X) -> np.ndarray:
    """Inverse of rigid transform(s) without a general matrix inverse."""
    X = np.asarray(X, dtype=np.float64)
    R_T = np.swapaxes(X[..., :3, :3], -1, -2)
    return make_pose(R_T, -(R_T @ X[..., :3, 3:4])[..., 0])


def relative_pose(X_WA, X_WB) -> np.ndarray:
    """``X_AB = inv(X_WA) @ X_WB`` (broadcasts over leading dimensions)."""
    return invert_pose(X_WA) @ np.asarray(X_WB, dtype=np.float64)


def transform_points(X_AB, p_B) -> np.ndarray:
    """Points given in B, expressed in A: ``p_A = R_AB p_B + p_AB``."""
    X_AB = np.asarray(X_AB, dtype=np.float64)
    p_B = np.asarray(p_B, dtype=np.float64)
    return (X_AB[..., :3, :3] @ p_B[..., None])[..., 0] + X_AB[..., :3, 3]


def rotation_z(theta) -> np.ndarray:
    """Rotation(s) about +z by ``theta`` radians."""
    theta = np.asarray(theta, dtype=np.float64)
    c, s = np.cos(theta), np.sin(theta)
    R = np.zeros(theta.shape + (3, 3))
    R[..., 0, 0], R[..., 0, 1] = c, -s
    R[..., 1, 0], R[..., 1, 1] = s, c
    R[..., 2, 2] = 1.0
    return R


def skew(v) -> np.ndarray:
    """The cross-product matrix ``[v]_x`` with ``[v]_x @ w == v x w``."""
    v = np.asarray(v, dtype=np.float64)
    K = np.zeros(v.shape[:-1] + (3, 3))
    K[..., 0, 1], K[..., 0, 2] = -v[..., 2], v[..., 1]
    K[..., 1, 0], K[..., 1, 2] = v[..., 2], -v[..., 0]
    K[..., 2, 0], K[..., 2, 1] = -v[..., 1], v[..., 0]
    return K


def rotation_angle(R_a, R_b) -> np.ndarray:
    """Geodesic angle (radians) between rotations, batched."""
    R = np.swapaxes(np.asarray(R_a), -1, -2) @ np.asarray(R_b)
    cos = (np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0
    return np.arccos(np.clip(cos, -1.0, 1.0))


def average_poses(poses, weights=None) -> np.ndarray:
    """Weighted mean of rigid transforms (positions: mean; rotations: quaternion mean);
    ``weights`` None weighs every pose alike."""
    P = np.stack(poses) if len(poses) else np.zeros((0, 4, 4))
    w = np.ones(len(P)) if weights is None else np.asarray(weights, dtype=np.float64)
    if len(P) == 0 or w.shape != (len(P),) or np.any(w < 0) or w.sum() <= 0:
        raise ValueError(f"average_poses needs >= 1 pose and positive weights, got {w.tolist()}")
    p = (w[:, None] * P[:, :3, 3]).sum(0) / w.sum()
    R = Rotation.from_matrix(P[:, :3, :3]).mean(weights=w).as_matrix()
    return make_pose(R, p)
