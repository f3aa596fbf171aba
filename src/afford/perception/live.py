"""Affordance sources for a real robot: no simulator behind them.

A source has ``update(t) -> (affordances, lost)`` -- the world pose ``X_WA`` of
every affordance it knows and the names whose tracking is lost at time ``t`` --
and ``close()``. Two kinds:

* :class:`FixedAffordances`: poses measured once (objects that do not move while
  the arm works, or a first test of a new robot);
* :class:`TrackedAffordances`: ArUco marker tracking (:class:`AffordanceTracker`)
  on one or more camera sources (a RealSense, or a recording played back).

:func:`affordance_source_from_dict` builds either from a TOML table::

    [affordances]
    kind = "fixed"
    cup_handle = { xyz = [0.55, 0.1, 0.06], euler_xyz_deg = [0, 0, 180] }

    [affordances]
    kind = "markers"
    layout = "markers.toml"                       # MarkerLayout, relative to the file
    cameras = [{ realsense = "", X_WC = { xyz = [...], quat_wxyz = [...] } },
               { recording = "rec/front" }]      # a recording carries its own X_WC
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from afford.frames import check_pose
from afford.perception.config import MarkerLayout, pose_from_spec
from afford.perception.sim_adapter import affordances_and_lost
from afford.perception.tracker import AffordanceTracker


class FixedAffordances:
    """Affordance frames that stay where they were measured; never lost."""

    def __init__(self, poses: dict):
        if not poses:
            raise ValueError("FixedAffordances needs at least one affordance pose")
        self.poses = {str(k): check_pose(v, f"affordance {k!r}") for k, v in poses.items()}

    def update(self, t: float) -> tuple[dict[str, np.ndarray], frozenset]:
        return {k: v.copy() for k, v in self.poses.items()}, frozenset()

    def close(self) -> None:
        pass


class TrackedAffordances:
    """Marker-tracked affordance frames from camera sources (one frame each per update)."""

    def __init__(self, layout: MarkerLayout, sources):
        sources = list(sources)
        if not sources:
            raise ValueError("TrackedAffordances needs at least one camera source")
        self.sources = {}
        for k, src in enumerate(sources):
            name = getattr(src.camera, "name", "") or f"camera{k}"
            if name in self.sources:
                name = f"{name}{k}"
            self.sources[name] = src
        cameras = {n: s.camera if s.camera.name == n else _renamed(s.camera, n)
                   for n, s in self.sources.items()}
        self.tracker = AffordanceTracker(layout, cameras)
        self.last_tracked = {}

    def update(self, t: float) -> tuple[dict[str, np.ndarray], frozenset]:
        images = {}
        for name, src in self.sources.items():
            frame = src.read()
            if frame is not None:  # a finished recording simply stops contributing
                images[name] = frame.color
        self.last_tracked = self.tracker.update(images, float(t))
        return affordances_and_lost(self.last_tracked)

    def close(self) -> None:
        for src in self.sources.values():
            src.close()


def _renamed(camera, name: str):
    from dataclasses import replace

    return replace(camera, name=name)


def affordance_source_from_dict(table: dict, base: Path | None = None, where: str = "[affordances]"):
    """A :class:`FixedAffordances` or :class:`TrackedAffordances` from a TOML table."""
    if not isinstance(table, dict):
        raise ValueError(f"{where} must be a table, got {table!r}")
    base = Path(base) if base is not None else Path.cwd()
    kind = table.get("kind", "fixed")
    if kind == "fixed":
        poses = {k: pose_from_spec(v, f"{where}.{k}") for k, v in table.items() if k != "kind"}
        if not poses:
            raise ValueError(f"{where} (kind = \"fixed\") lists no affordance poses")
        return FixedAffordances(poses)
    if kind == "markers":
        from afford.perception.sources import RealSenseCamera, RecordingPlayer

        unknown = set(table) - {"kind", "layout", "cameras"}
        if unknown:
            raise ValueError(f"{where} has unknown key(s) {sorted(unknown)}")
        if "layout" not in table:
            raise ValueError(f"{where} (kind = \"markers\") needs layout = \"MARKERS.toml\"")
        layout = MarkerLayout.load(_path(table["layout"], base))
        cams = table.get("cameras")
        if not isinstance(cams, list) or not cams:
            raise ValueError(f"{where}.cameras must list at least one camera")
        sources = []
        for k, cam in enumerate(cams):
            w = f"{where}.cameras[{k}]"
            if not isinstance(cam, dict) or ("recording" in cam) == ("realsense" in cam):
                raise ValueError(f"{w} needs exactly one of recording = PATH or realsense = SERIAL")
            if "recording" in cam:
                sources.append(RecordingPlayer(_path(cam["recording"], base)))
            else:
                if "X_WC" not in cam:
                    raise ValueError(f"{w} needs X_WC (the camera's pose in the world)")
                sources.append(RealSenseCamera(serial=str(cam["realsense"]) or None,
                                               X_WC=pose_from_spec(cam["X_WC"], f"{w}.X_WC"),
                                               name=str(cam.get("name", f"realsense{k}"))))
        return TrackedAffordances(layout, sources)
    raise ValueError(f"{where}.kind must be \"fixed\" or \"markers\", got {kind!r}")


def _path(value, base: Path) -> Path:
    p = Path(str(value))
    return p if p.is_absolute() else base / p
