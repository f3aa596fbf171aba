"""Marker/affordance layout loaded from TOML.

Each object carries one or more markers (pose ``X_OM`` of marker M in the object
frame O) and one or more affordance frames (``X_OA``). The marker-to-affordance
transform is ``X_MA = inv(X_OM) @ X_OA``; with one marker per object simply set
``X_OM`` to identity and write the affordances relative to the marker.

```toml
[tracker]
dictionary = "DICT_4X4_50"
max_unseen_s = 0.5          # lost when no valid observation for longer than this
max_reprojection_px = 2.0   # observations worse than this are rejected
min_side_px = 12.0          # markers smaller than this in the image are ignored

[objects.cup]
markers = [{ id = 3, length = 0.04, xyz = [0.0, 0.0, 0.05], euler_xyz_deg = [0, 0, 0] }]
affordances = [{ name = "cup_rim", xyz = [0.0, 0.0, 0.09] }]
```

Rotations are given as ``euler_xyz_deg`` (extrinsic x, then y, then z, degrees,
scipy's ``"xyz"``), ``quat_wxyz``, or a full ``matrix`` (4x4, row major); with none
of them the rotation is identity.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from afford.files import read_toml
from afford.frames import check_pose, invert_pose, make_pose
from afford.perception.aruco import DICTIONARIES


def pose_from_spec(spec: dict, where: str) -> np.ndarray:
    """A 4x4 pose from ``xyz`` plus at most one of ``euler_xyz_deg``/``quat_wxyz``/``matrix``."""
    if not isinstance(spec, dict):
        raise ValueError(f"{where} must be a table, got {spec!r}")
    keys = [k for k in ("euler_xyz_deg", "quat_wxyz", "matrix") if k in spec]
    if len(keys) > 1:
        raise ValueError(f"{where} gives several rotations {keys}; give at most one")
    if "matrix" in spec:
        if "xyz" in spec:
            raise ValueError(f"{where} gives both 'matrix' and 'xyz'; the matrix holds the origin")
        return check_pose(spec["matrix"], f"{where}.matrix")
    xyz = np.asarray(spec.get("xyz", [0.0, 0.0, 0.0]), dtype=np.float64)
    if xyz.shape != (3,) or not np.all(np.isfinite(xyz)):
        raise ValueError(f"{where}.xyz must be 3 finite numbers, got {spec.get('xyz')!r}")
    R = np.eye(3)
    if "euler_xyz_deg" in spec:
        e = np.asarray(spec["euler_xyz_deg"], dtype=np.float64)
        if e.shape != (3,) or not np.all(np.isfinite(e)):
            raise ValueError(f"{where}.euler_xyz_deg must be 3 finite numbers, got {spec['euler_xyz_deg']!r}")
        R = Rotation.from_euler("xyz", e, degrees=True).as_matrix()
    elif "quat_wxyz" in spec:
        q = np.asarray(spec["quat_wxyz"], dtype=np.float64)
        if q.shape != (4,) or not np.all(np.isfinite(q)) or np.linalg.norm(q) < 1e-9:
            raise ValueError(f"{where}.quat_wxyz must be 4 finite numbers, not all zero, got {spec['quat_wxyz']!r}")
        R = Rotation.from_quat(q[[1, 2, 3, 0]]).as_matrix()
    unknown = set(spec) - {"xyz", "euler_xyz_deg", "quat_wxyz", "matrix", "id", "length", "name"}
    if unknown:
        raise ValueError(f"{where} has unknown field(s) {sorted(unknown)}")
    return make_pose(R, xyz)


def _toml_list(values) -> str:
    return "[" + ", ".join(repr(float(v)) for v in values) + "]"


def pose_to_spec(X) -> dict:
    """Inverse of :func:`pose_from_spec` (``xyz`` + ``quat_wxyz``), for writing TOML."""
    X = check_pose(X, "X")
    q = Rotation.from_matrix(X[:3, :3]).as_quat()  # xyzw
    return {"xyz": X[:3, 3].tolist(), "quat_wxyz": [float(q[3]), float(q[0]), float(q[1]), float(q[2])]}


@dataclass(frozen=True)
class MarkerSpec:
    marker_id: int
    length: float
    X_OM: np.ndarray
    object_name: str


@dataclass(frozen=True)
class AffordanceSpec:
    name: str
    object_name: str
    X_OA: np.ndarray


@dataclass(frozen=True)
class TrackerSettings:
    dictionary: str = "DICT_4X4_50"
    max_unseen_s: float = 0.5
    max_reprojection_px: float = 2.0
    min_side_px: float = 12.0
    # Scale of the quality term exp(-err / scale); 0.5 px is typical sub-pixel noise.
    reprojection_scale_px: float = 0.5
    # A rotation jump larger than this between frames is treated as an IPPE flip.
    max_rotation_jump_deg: float = 30.0
    # Without history, pick the IPPE solution that keeps the object's z axis closest
    # to world up (objects standing on a table) instead of the lower reprojection error.
    upright_prior: bool = False
    # Observations of one object farther than this from its best observation are
    # dropped before fusion.
    fusion_gate_deg: float = 3.0
    fusion_gate_m: float = 0.01

    def __post_init__(self) -> None:
        if self.dictionary not in DICTIONARIES:
            raise ValueError(f"tracker.dictionary must be a cv2.aruco DICT_* name, got {self.dictionary!r}")
        for key in ("max_unseen_s", "max_reprojection_px", "min_side_px",
                    "reprojection_scale_px", "max_rotation_jump_deg", "fusion_gate_deg",
                    "fusion_gate_m"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int | float) or not np.isfinite(v) or v < 0:
                raise ValueError(f"tracker.{key} must be a finite number >= 0, got {v!r}")
        if not isinstance(self.upright_prior, bool):
            raise ValueError(f"tracker.upright_prior must be true or false, got {self.upright_prior!r}")


@dataclass(frozen=True)
class MarkerLayout:
    """All objects, their markers and affordance frames."""

    markers: dict[int, MarkerSpec]
    affordances: dict[str, AffordanceSpec]
    settings: TrackerSettings = field(default_factory=TrackerSettings)

    @property
    def objects(self) -> list[str]:
        return sorted({m.object_name for m in self.markers.values()})

    def X_MA(self, affordance: str, marker_id: int | None = None) -> np.ndarray:
        """Marker-to-affordance transform (first marker of the object by default)."""
        a = self.affordances[affordance]
        ms = [m for m in self.markers.values() if m.object_name == a.object_name]
        if marker_id is not None:
            ms = [m for m in ms if m.marker_id == marker_id]
            if not ms:
                raise ValueError(f"marker_id {marker_id} is not on object {a.object_name!r}")
        return invert_pose(ms[0].X_OM) @ a.X_OA

    @classmethod
    def from_dict(cls, d: dict) -> MarkerLayout:
        tracker = dict(d.get("tracker", {}))
        try:
            settings = TrackerSettings(**tracker)
        except TypeError as exc:
            raise ValueError(f"[tracker] has an unknown field: {exc}") from exc
        objects = d.get("objects")
        if not isinstance(objects, dict) or not objects:
            raise ValueError("config needs at least one [objects.NAME] table")
        markers: dict[int, MarkerSpec] = {}
        affordances: dict[str, AffordanceSpec] = {}
        for obj, spec in objects.items():
            unknown = set(spec) - {"markers", "affordances"}
            if unknown:
                raise ValueError(f"objects.{obj} has unknown field(s) {sorted(unknown)}")
            ms = spec.get("markers", [])
            if not ms:
                raise ValueError(f"objects.{obj}.markers must list at least one marker")
            for k, m in enumerate(ms):
                where = f"objects.{obj}.markers[{k}]"
                if "id" not in m or not isinstance(m["id"], int) or m["id"] < 0:
                    raise ValueError(f"{where}.id must be an integer >= 0, got {m.get('id')!r}")
                length = m.get("length")
                if not isinstance(length, int | float) or not length > 0:
                    raise ValueError(f"{where}.length must be > 0 metres, got {length!r}")
                if m["id"] in markers:
                    raise ValueError(
                        f"{where}.id {m['id']} is already used by object {markers[m['id']].object_name!r}"
                    )
                markers[m["id"]] = MarkerSpec(m["id"], float(length), pose_from_spec(m, where), obj)
            for k, a in enumerate(spec.get("affordances", [])):
                where = f"objects.{obj}.affordances[{k}]"
                name = a.get("name")
                if not isinstance(name, str) or not name:
                    raise ValueError(f"{where}.name must be a non-empty string, got {name!r}")
                if name in affordances:
                    raise ValueError(f"{where}.name {name!r} is defined twice")
                affordances[name] = AffordanceSpec(name, obj, pose_from_spec(a, where))
        if not affordances:
            raise ValueError("config defines no affordances (objects.NAME.affordances)")
        return cls(markers, affordances, settings)

    @classmethod
    def load(cls, path) -> MarkerLayout:
        path = Path(path)
        if not path.is_file():
            raise ValueError(f"perception config {str(path)!r} does not exist")
        return cls.from_dict(read_toml(path, name=f"perception config {str(path)!r}"))

    def to_toml(self) -> str:
        """Serialise (``xyz`` + ``quat_wxyz`` for every pose)."""
        s = self.settings
        lines = ["[tracker]", f'dictionary = "{s.dictionary}"']
        for key in ("max_unseen_s", "max_reprojection_px", "min_side_px",
                    "reprojection_scale_px", "max_rotation_jump_deg", "fusion_gate_deg",
                    "fusion_gate_m"):
            lines.append(f"{key} = {float(getattr(s, key))!r}")
        lines.append(f"upright_prior = {'true' if s.upright_prior else 'false'}")
        for obj in self.objects:
            lines += ["", f"[objects.{obj}]", "markers = ["]
            for m in self.markers.values():
                if m.object_name == obj:
                    p = pose_to_spec(m.X_OM)
                    lines.append(f"  {{ id = {m.marker_id}, length = {m.length!r}, "
                                 f"xyz = {_toml_list(p['xyz'])}, quat_wxyz = {_toml_list(p['quat_wxyz'])} }},")
            lines += ["]", "affordances = ["]
            for a in self.affordances.values():
                if a.object_name == obj:
                    p = pose_to_spec(a.X_OA)
                    lines.append(f'  {{ name = "{a.name}", xyz = {_toml_list(p["xyz"])}, '
                                 f"quat_wxyz = {_toml_list(p['quat_wxyz'])} }},")
            lines.append("]")
        return "\n".join(lines) + "\n"
