"""Rotation vectors and the SO(3) exp/log maps, for single 3x3 rotations.

Scalar ``math`` on purpose: the simulator's controller calls ``rotation_error`` at
the physics rate (500 Hz), where numpy's per-call overhead (or scipy's ``Rotation``)
would dominate. Rotation vectors are world-frame: ``R_target = exp(r) @ R``.
"""

from __future__ import annotations

import math

import numpy as np


def exp(r: np.ndarray) -> np.ndarray:
    """Rotation matrix of the rotation vector ``r`` (axis * angle), Rodrigues' formula."""
    angle = np.linalg.norm(r)
    if angle < 1e-12:
        return np.eye(3)
    k = r / angle
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * (K @ K)


def log(R: np.ndarray) -> np.ndarray:
    """Rotation vector of the rotation matrix ``R`` (the inverse of :func:`exp`)."""
    cos = min(1.0, max(-1.0, (R[0, 0] + R[1, 1] + R[2, 2] - 1.0) / 2.0))
    v = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])  # 2 sin(angle) a
    # atan2, not acos: acos loses half the digits near 0 and near a half turn
    angle = math.atan2(0.5 * float(np.linalg.norm(v)), cos)
    if angle < 1e-6:
        return 0.5 * v
    if math.pi - angle < 1e-4:
        # Near a half turn the antisymmetric part v vanishes into rounding noise, so the
        # axis comes from the symmetric part, (R + R^T) / 2 = cos I + (1 - cos) a a^T: the
        # largest column of a a^T fixes the components' relative signs, and v (still
        # 2 sin(angle) a short of pi) only the overall sign, which at pi itself is arbitrary.
        aat = ((R + R.T) / 2.0 - cos * np.eye(3)) / (1.0 - cos)
        k = int(np.argmax(np.diag(aat)))
        axis = aat[:, k] / math.sqrt(max(aat[k, k], 1e-12))
        if float(axis @ v) < 0.0:
            axis = -axis
        return angle * axis / max(np.linalg.norm(axis), 1e-12)
    return angle / (2.0 * math.sin(angle)) * v


def rotation_error(R_target: np.ndarray, R: np.ndarray) -> np.ndarray:
    """World-frame rotation vector taking ``R`` to ``R_target``: ``R_target = exp(r) @ R``."""
    return log(R_target @ R.T)


def interpolate(R0: np.ndarray, R1: np.ndarray, s: float) -> np.ndarray:
    """The rotation a fraction ``s`` of the way from ``R0`` to ``R1`` along the geodesic."""
    return exp(s * rotation_error(R1, R0)) @ R0


def rotation_about(axis, angle: float) -> np.ndarray:
    """Rotation by ``angle`` (radians) about ``axis`` (any non-zero length)."""
    axis = np.asarray(axis, float)
    return exp(axis / np.linalg.norm(axis) * angle)
