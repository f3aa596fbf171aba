"""Perception: finding and tracking affordance frames.

Marker-based (ArUco, the paper's main evaluation setup): :class:`PinholeCamera`,
:class:`ArucoMarkerDetector`, :class:`MarkerLayout` (TOML config of markers and
affordance frames per object) and :class:`AffordanceTracker` (multi-camera fusion,
tracking-loss status). Marker-free (paper appendix): see
``afford.perception.markerfree`` (Grounding DINO, SAM, DINOv2 wrappers; torch and
transformers are imported only there) and ``afford.perception.icp``.

Imports only ``afford.frames`` and libraries, never policies.
"""

from afford.perception.aruco import (
    ArucoMarkerDetector,
    MarkerDetection,
    choose_solution,
    marker_image,
    solve_marker_pose,
)
from afford.perception.camera import PinholeCamera, look_at
from afford.perception.config import AffordanceSpec, MarkerLayout, MarkerSpec, TrackerSettings
from afford.perception.tracker import (
    LOST,
    STALE,
    TRACKING,
    AffordanceTracker,
    MarkerObservation,
    TrackedPose,
    average_poses,
)

__all__ = [
    "LOST",
    "STALE",
    "TRACKING",
    "AffordanceSpec",
    "AffordanceTracker",
    "ArucoMarkerDetector",
    "MarkerDetection",
    "MarkerLayout",
    "MarkerObservation",
    "MarkerSpec",
    "PinholeCamera",
    "TrackedPose",
    "TrackerSettings",
    "average_poses",
    "choose_solution",
    "look_at",
    "marker_image",
    "solve_marker_pose",
]
