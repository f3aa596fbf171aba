"""Affordance (and tool) frames over a recorded video: the ArUco tracker run offline,
frame by frame, as it runs live.

``track_video(frames, timestamps, layout, camera)`` feeds every frame to one
:class:`AffordanceTracker` at its own timestamp and keeps, for every frame name of
the layout, the pose the tracker reports and whether that frame had an
accepted observation. ``hold_through_gaps`` turns that into a pose for every
frame: frames without an observation keep the last observed pose (the first
observed one before the first sighting), as long as the gap is at most
``max_gap_s``; a longer gap, or a frame never seen at all, is an error naming
the frame and the steps. A camera fixed in the world has its ``X_WC``; a camera
on the hand gives ``X_EC`` (its pose in the end-effector frame) and the caller
passes the end-effector pose of every frame.

This module knows videos only as arrays: decoding a dataset's files is the data
layer's business (``afford.data.lerobot``), which calls into here.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from afford.frames import check_pose
from afford.perception.camera import PinholeCamera, read_camera_file
from afford.perception.config import MarkerLayout
from afford.perception.tracker import TRACKING, AffordanceTracker


def load_camera(spec) -> tuple[PinholeCamera, np.ndarray | None]:
    """A camera from a JSON file or a dict (``PinholeCamera.to_dict`` fields: ``K``,
    ``width``, ``height``, optional ``dist``, and ``X_WC`` for a camera fixed in the
    world or ``X_EC`` for one on the end effector). Returns ``(camera, X_EC or None)``."""
    if isinstance(spec, (str, Path)):
        spec = read_camera_file(spec)
    if not isinstance(spec, dict):
        raise ValueError(f"camera must be a JSON file or an object with K, width, height and X_WC or X_EC, "
                         f"got {spec!r:.80}")
    unknown = sorted(set(spec) - {"name", "width", "height", "K", "dist", "X_WC", "X_EC"})
    if unknown:
        raise ValueError(f"camera has unknown field(s) {unknown}; it takes K, width, height, dist, name "
                         "and X_WC or X_EC")
    if ("X_WC" in spec) == ("X_EC" in spec):
        raise ValueError("camera needs exactly one of X_WC (fixed in the world) and X_EC (on the end effector), "
                         f"got {'both' if 'X_WC' in spec else 'neither'}")
    X_EC = check_pose(spec["X_EC"], "camera X_EC") if "X_EC" in spec else None
    return PinholeCamera.from_dict({k: v for k, v in spec.items() if k != "X_EC"}), X_EC


def load_layout(spec) -> MarkerLayout:
    """A marker layout from a TOML file (``MarkerLayout.load``) or a dict (``from_dict``)."""
    if isinstance(spec, MarkerLayout):
        return spec
    if isinstance(spec, (str, Path)):
        return MarkerLayout.load(spec)
    if isinstance(spec, dict):
        return MarkerLayout.from_dict(spec)
    raise ValueError(f"markers must be a layout TOML file or an object, got {spec!r:.80}")


@dataclass(frozen=True)
class VideoTrack:
    """Per frame name of the layout: the tracker's pose (T, 4, 4), NaN before the
    first sighting, and ``seen`` (T,) — an accepted observation at that frame."""

    X_WA: dict[str, np.ndarray]
    seen: dict[str, np.ndarray]
    reasons: dict[str, str]  # why the last frame did not see it ("" if it did)
    timestamps: np.ndarray


def track_video(frames, timestamps, layout: MarkerLayout, camera: PinholeCamera,
                X_WE=None, X_EC=None, name: str | None = None) -> VideoTrack:
    """Run the marker tracker over ``frames`` at ``timestamps`` (T,): a (T, H, W, 3) uint8
    array or any iterable of T such frames (a decoder streaming them, say)."""
    t = np.asarray(timestamps, dtype=np.float64)
    if X_EC is not None and (X_WE is None or len(X_WE) != len(t)):
        raise ValueError("a camera on the end effector (X_EC) needs the end-effector pose of every frame")
    cam_name = name or camera.name
    tracker = AffordanceTracker(layout, {cam_name: camera})
    T = len(t)
    names = list(layout.affordances)
    X = {n: np.full((T, 4, 4), np.nan) for n in names}
    seen = {n: np.zeros(T, dtype=bool) for n in names}
    reasons = dict.fromkeys(names, "")
    k = -1
    for k, frame in enumerate(frames):
        if k >= T:
            break
        if X_EC is not None:
            tracker.set_camera_pose(cam_name, np.asarray(X_WE[k]) @ X_EC)
        out = tracker.update({cam_name: np.asarray(frame)}, float(t[k]))
        for n, tp in out.items():
            if tp.X_WA is not None:
                X[n][k] = tp.X_WA
            seen[n][k] = tp.status == TRACKING
            reasons[n] = tp.reason
    if k + 1 != T:
        raise ValueError(f"need one frame per timestamp, got {k + 1} frames for {T} steps")
    return VideoTrack(X, seen, reasons, t)


def hold_through_gaps(track: VideoTrack, name: str, max_gap_s: float, what: str = "") -> np.ndarray:
    """Poses (T, 4, 4) of frame ``name`` on every frame, holding the last observed pose
    over gaps of at most ``max_gap_s`` (before the first sighting: the first observed
    pose). Raises ``ValueError`` naming ``what``, the steps and the reason otherwise."""
    if name not in track.X_WA:
        raise ValueError(f"{what}the marker layout has no frame {name!r} (it has {sorted(track.X_WA)})")
    seen, t = track.seen[name], track.timestamps
    T = len(t)
    if not seen.any():
        raise ValueError(f"{what}{name!r} was never seen in {T} frames ({track.reasons[name] or 'no marker found'})")
    idx = np.flatnonzero(seen)
    # A gap runs from the last frame that saw it (or the episode's start) to the next (or its
    # end); its span is how old the held pose gets (before the first sighting: how far ahead).
    bounds = [(None, idx[0])] + list(zip(idx[:-1], idx[1:], strict=True)) + [(idx[-1], None)]
    for a, b in bounds:
        lo = 0 if a is None else a + 1
        hi = T - 1 if b is None else b - 1
        if hi < lo:
            continue
        span = t[b] - t[lo] if a is None else t[hi] - t[a]
        if span > max_gap_s + 1e-9:
            raise ValueError(f"{what}{name!r} unseen in steps {lo}..{hi} ({span:.3g} s > max_gap_s {max_gap_s:g}); "
                             "raise max_gap_s to hold its last pose that long, or give it another source")
    last = np.maximum.accumulate(np.where(seen, np.arange(T), -1))
    last[last < 0] = idx[0]  # before the first sighting: the first observed pose
    return track.X_WA[name][last].copy()
