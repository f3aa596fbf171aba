"""Where a round affordance is seen to point.

An affordance the sub-task treats as round about its own z axis (the centre of a cup's
opening, for a pour or a stir) has a yaw that means nothing to the motion, yet the state
holds its full orientation (``R_RA``). Demonstrations staged alike all show one bearing
(T7's ten: the handle 103-110 deg round from the spoon), so a cup left turned by an
earlier sub-task shows the policy an orientation it never saw. Its *bearing* is the angle
about world z from the horizontal direction affordance->tool to the affordance's x axis
at the sub-task's start; ``turned_about_axis`` relabels the frame about its own z axis
(the object and every position stay where they are), so the runner can show the policy
the demonstrations' mean bearing whatever way the cup was left (docs/compose.md,
"Round affordances").
"""

from __future__ import annotations

import numpy as np

from afford.frames.se3 import check_pose, check_vector, rotation_z

_MIN_HORIZONTAL = 1e-9  # metres: below this the tool is straight above the affordance


def bearing(X_WA, p_WT) -> float:
    """The affordance's x-axis bearing (radians, in (-pi, pi]) from the tool's horizontal
    direction, about world z; ``ValueError`` if either has no horizontal direction."""
    X_WA = check_pose(X_WA, "X_WA")
    p_WT = check_vector(p_WT, "p_WT", dim=3)
    if X_WA.shape != (4, 4) or p_WT.shape != (3,):
        raise ValueError(f"bearing takes one pose and one point, got {X_WA.shape}, {p_WT.shape}")
    to_tool = p_WT[:2] - X_WA[:2, 3]
    x_axis = X_WA[:2, 0]
    for what, v in (("the tool", to_tool), ("the affordance's x axis", x_axis)):
        if np.linalg.norm(v) < _MIN_HORIZONTAL:
            raise ValueError(f"{what} has no horizontal direction, so the affordance has no bearing")
    return wrap_angle(np.arctan2(x_axis[1], x_axis[0]) - np.arctan2(to_tool[1], to_tool[0]))


def turned_about_axis(X_WA, angle: float) -> np.ndarray:
    """``X_WA`` (..., 4, 4) turned by ``angle`` radians about its own z axis."""
    out = np.array(X_WA, dtype=np.float64, copy=True)
    out[..., :3, :3] = out[..., :3, :3] @ rotation_z(float(angle))
    return out


def mean_bearing(angles) -> float:
    """The circular mean of bearings (radians); ``ValueError`` for none or an undefined mean."""
    angles = np.asarray(angles, dtype=np.float64).ravel()
    if angles.size == 0 or not np.all(np.isfinite(angles)):
        raise ValueError(f"mean_bearing needs finite angles, got {angles.tolist()}")
    s, c = np.sin(angles).mean(), np.cos(angles).mean()
    if np.hypot(s, c) < 1e-9:  # e.g. two opposite bearings: no mean
        raise ValueError("the bearings cancel out: they have no mean direction")
    return float(np.arctan2(s, c))


def wrap_angle(angle) -> float:
    """``angle`` in (-pi, pi]."""
    return -((-float(angle) + np.pi) % (2 * np.pi) - np.pi)
