"""The oriented affordance frame (paper Sec. 3.1, Algorithm 1).

At the start of a sub-task the affordance frame A on the target object is turned
so that its x ("funnel") axis points at the tool origin; that rotation is then
anchored for the whole sub-task while the origin keeps following the object:

    R_WO = R_WA(t0) @ R_align(p_AT(t0)),   p_WO(t) = p_WA(t).

Two variants (selected by name):

* ``"paper"`` -- the minimal rotation of Algorithm 1 (Rodrigues about x cross d).
* ``"gravity"`` -- what the authors' released real-robot code does: make the
  frame z-up (world z is "up"), then turn it about the world vertical only so
  that x points at the tool's horizontal bearing. The frame never tilts, which
  keeps "up" meaningful for pouring and placing.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from afford.frames.se3 import check_pose, check_vector, make_pose, rotation_z, skew

VARIANTS = ("paper", "gravity")
_MIN_TOOL_DISTANCE = 1e-9  # metres; below this no direction to the tool exists
_FUNNEL_AXIS = np.array([1.0, 0.0, 0.0])


def align_rotation(d) -> np.ndarray:
    """The minimal rotation R with ``R @ [1, 0, 0] == d / |d|`` (Algorithm 1).

    ``x cross d = (0, -d_z, d_y)`` is computed exactly, so the axis stays accurate
    however close ``d`` is to +-x. Exactly on the axis: ``d`` along +x gives the
    identity and ``d`` along -x a half turn about z (any axis perpendicular to x
    is minimal there; z is the documented choice). Zero-length or non-finite
    ``d`` raises ``ValueError``.
    """
    d = np.asarray(d, dtype=np.float64)
    if d.shape != (3,):
        raise ValueError(f"direction d must have shape (3,), got {d.shape}")
    if not np.all(np.isfinite(d)):
        raise ValueError(f"direction d must be finite, got {d.tolist()}")
    norm = np.linalg.norm(d)
    if norm < 1e-12:
        raise ValueError(f"direction d has zero length, got {d.tolist()}")
    d = d / norm
    r = np.array([0.0, -d[2], d[1]])  # x cross d, exact
    c = d[0]  # cos(theta)
    big = np.abs(r).max()
    if big == 0.0:
        return np.eye(3) if c > 0 else np.diag([-1.0, -1.0, 1.0])
    # scaled first: the squares of components near 1e-160 underflow and would bend the axis
    axis = r / big
    s = big * np.linalg.norm(axis)  # sin(theta)
    K = skew(axis / np.linalg.norm(axis))
    # 1 - cos(theta) without cancellation when theta is tiny.
    one_minus_c = s * s / (1.0 + c) if c > 0 else 1.0 - c
    return np.eye(3) + s * K + one_minus_c * (K @ K)


def _z_up_yaw_toward(R_WA: np.ndarray, v_W: np.ndarray) -> np.ndarray:
    """Rotation about world z whose x axis points along the horizontal part of ``v_W``.

    If the tool is (almost) straight above or below the affordance, the yaw of the
    affordance frame itself is kept: the horizontal projection of its x axis, or
    of its y axis when x is vertical.
    """
    h = v_W[:2]
    if np.linalg.norm(h) < _MIN_TOOL_DISTANCE:
        h = R_WA[:2, 0]
        if np.linalg.norm(h) < 1e-6:
            h = R_WA[:2, 1]
    return rotation_z(np.arctan2(h[1], h[0]))


@dataclass(frozen=True)
class OrientedAffordanceFrame:
    """An affordance frame whose rotation was anchored toward the tool at ``t0``.

    Build it with :meth:`anchor`; ``pose(X_WA_now)`` then gives ``X_WO`` with the
    anchored rotation and the affordance's current origin.
    """

    R_WO: np.ndarray
    X_WA0: np.ndarray
    p_WT0: np.ndarray
    variant: str = "paper"

    @classmethod
    def anchor(cls, X_WA, p_WT, variant: str = "paper") -> OrientedAffordanceFrame:
        """Anchor the frame at sub-task start from ``X_WA(t0)`` and tool origin ``p_WT(t0)``."""
        if variant not in VARIANTS:
            raise ValueError(f"unknown oriented-frame variant {variant!r}; choose one of {VARIANTS}")
        X_WA = check_pose(X_WA, "X_WA")
        p_WT = check_vector(p_WT, "p_WT")
        if X_WA.shape != (4, 4) or p_WT.shape != (3,):
            raise ValueError(f"anchor takes one pose and one point, got {X_WA.shape}, {p_WT.shape}")
        R_WA, p_WA = X_WA[:3, :3], X_WA[:3, 3]
        v_W = p_WT - p_WA
        if np.linalg.norm(v_W) < _MIN_TOOL_DISTANCE:
            raise ValueError(
                f"tool origin {p_WT.tolist()} coincides with the affordance origin: "
                "the funnel axis is undefined"
            )
        if variant == "paper":
            R_WO = R_WA @ align_rotation(R_WA.T @ v_W)
        else:
            R_WO = _z_up_yaw_toward(R_WA, v_W)
        R_WO.setflags(write=False)
        return cls(R_WO=R_WO, X_WA0=X_WA, p_WT0=p_WT, variant=variant)

    def pose(self, X_WA_now) -> np.ndarray:
        """``X_WO`` now: anchored rotation, origin at the affordance's current origin."""
        X_WA_now = check_pose(X_WA_now, "X_WA_now")
        return make_pose(self.R_WO, X_WA_now[..., :3, 3])


def funnel_axis() -> np.ndarray:
    """The x axis that the oriented frame turns toward the tool."""
    return _FUNNEL_AXIS.copy()
