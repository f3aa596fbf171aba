"""Geometry core: SE(3) helpers, SO(3) exp/log (``so3``), 6D rotations, the oriented
affordance frame, the state/action representations, where a carried target and a
released tool are seen (``held``) and where a round affordance is seen to point
(``symmetry``). Pure numpy (float64); no training, no MuJoCo, no files (torch only for
tensors a caller passes in)."""

from afford.frames import so3
from afford.frames.held import (
    GRIPPER_CLOSE_COMMAND,
    GRIPPER_CLOSED,
    AffordanceHold,
    ToolRelease,
    held_poses,
    held_sources,
    seen_affordances,
    seen_tools,
)
from afford.frames.oriented import VARIANTS, OrientedAffordanceFrame, align_rotation
from afford.frames.representations import (
    ACTION_DIM,
    ACTION_EXECUTE,
    ACTION_HORIZON,
    ALL_REPRESENTATIONS,
    IMAGE_REPRESENTATIONS,
    OBS_HISTORY,
    REPRESENTATIONS,
    Anchor,
    DecodedActions,
    Representation,
    make_representation,
    progress_labels,
)
from afford.frames.rotations import matrix_from_rot6d, rot6d_from_matrix
from afford.frames.se3 import (
    average_poses,
    check_pose,
    check_rotation,
    check_vector,
    invert_pose,
    make_pose,
    relative_pose,
    rotation_angle,
    rotation_z,
    transform_points,
)
from afford.frames.symmetry import bearing, mean_bearing, turned_about_axis, wrap_angle

__all__ = [
    "ACTION_DIM",
    "ACTION_EXECUTE",
    "ACTION_HORIZON",
    "ALL_REPRESENTATIONS",
    "IMAGE_REPRESENTATIONS",
    "GRIPPER_CLOSE_COMMAND",
    "GRIPPER_CLOSED",
    "AffordanceHold",
    "OBS_HISTORY",
    "REPRESENTATIONS",
    "VARIANTS",
    "Anchor",
    "DecodedActions",
    "OrientedAffordanceFrame",
    "Representation",
    "ToolRelease",
    "align_rotation",
    "average_poses",
    "bearing",
    "check_pose",
    "check_rotation",
    "check_vector",
    "held_poses",
    "held_sources",
    "invert_pose",
    "make_pose",
    "make_representation",
    "mean_bearing",
    "matrix_from_rot6d",
    "progress_labels",
    "relative_pose",
    "rot6d_from_matrix",
    "rotation_angle",
    "rotation_z",
    "seen_affordances",
    "seen_tools",
    "so3",
    "transform_points",
    "turned_about_axis",
    "wrap_angle",
]
