"""Validation of a dataset directory: every problem as one line naming where it is.

``check_dataset`` never raises on a corrupt dataset: it reports schema, shape,
finiteness, rotation-orthonormality, sub-task-label and time problems as
``Problem`` records (``str(p)`` is the one-line message ``afford dataset check``
prints). Per-step problems of one kind in one field are capped so that one bad
column does not flood the terminal.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from afford.data.storage import (
    BASE_FEATURES,
    CHUNK_SIZE,
    EPISODES_PATH,
    FORMAT_NAME,
    INFO_PATH,
    data_relpath,
    is_pose_feature,
    video_relpath,
)
from afford.frames.se3 import ORTHONORMAL_TOL

_EPISODE_COLUMNS = ("episode_index", "length", "subtasks", "success")


@dataclass(frozen=True)
class Problem:
    message: str
    episode: int | None = None
    step: int | None = None
    field: str | None = None

    def __str__(self) -> str:
        where = []
        if self.episode is not None:
            where.append(f"episode {self.episode}")
        if self.step is not None:
            where.append(f"step {self.step}")
        if self.field is not None:
            where.append(f"field {self.field}")
        return (", ".join(where) + ": " if where else "") + self.message


class _Report:
    def __init__(self, max_per_kind: int):
        self.problems: list[Problem] = []
        self.max = max_per_kind

    def add(self, message, episode=None, step=None, field=None):
        self.problems.append(Problem(message, episode, step, field))

    def steps(self, mask: np.ndarray, message_of, episode, field):
        """One problem per flagged step, capped at ``max`` plus a summary line."""
        bad = np.flatnonzero(mask)
        for s in bad[: self.max]:
            self.add(message_of(int(s)), episode, int(s), field)
        if len(bad) > self.max:
            self.add(f"... and {len(bad) - self.max} more steps with this problem", episode, None, field)


def _read_info(root: Path, rep: _Report) -> dict | None:
    path = root / INFO_PATH
    if not path.exists():
        rep.add(f"missing {INFO_PATH}: not a dataset directory")
        return None
    try:
        info = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        rep.add(f"{INFO_PATH} is not valid JSON ({exc})")
        return None
    if not isinstance(info, dict):
        rep.add(f"{INFO_PATH} must be a JSON object, got {type(info).__name__}")
        return None
    if info.get("format") != FORMAT_NAME:
        rep.add(f"{INFO_PATH}: format is {info.get('format')!r}, expected {FORMAT_NAME!r}")
    fps = info.get("fps")
    if not isinstance(fps, (int, float)) or not np.isfinite(fps) or fps <= 0:
        rep.add(f"{INFO_PATH}: fps must be a positive number, got {fps!r}")
    feats = info.get("features")
    if not isinstance(feats, dict):
        rep.add(f"{INFO_PATH}: features must be a mapping, got {type(feats).__name__}")
        return None
    for name in BASE_FEATURES:
        if name not in feats:
            rep.add(f"{INFO_PATH}: feature schema lacks required field {name!r}", field=name)
    for name, spec in feats.items():
        if not isinstance(spec, dict) or "shape" not in spec or "dtype" not in spec:
            rep.add(f"{INFO_PATH}: feature {name!r} needs dtype and shape, got {spec!r}", field=name)
    return info


def _read_episode_rows(root: Path, rep: _Report) -> list[dict] | None:
    path = root / EPISODES_PATH
    if not path.exists():
        rep.add(f"missing {EPISODES_PATH}")
        return None
    try:
        rows = pq.read_table(path).to_pylist()
    except Exception as exc:
        rep.add(f"cannot read {EPISODES_PATH} (truncated or corrupt?): {exc}")
        return None
    out = []
    for r in rows:
        missing = [c for c in _EPISODE_COLUMNS if c not in r]
        if missing:
            rep.add(f"{EPISODES_PATH} lacks columns {missing}")
            return None
        try:
            r["subtasks"] = json.loads(r["subtasks"] or "{}")
        except json.JSONDecodeError as exc:
            rep.add(f"subtasks metadata is not valid JSON ({exc})", r["episode_index"], None, "subtasks")
            r["subtasks"] = {}
        out.append(r)
    seen = [r["episode_index"] for r in out]
    if len(set(seen)) != len(seen):
        rep.add(f"{EPISODES_PATH} lists an episode index twice: {sorted(seen)}")
    return sorted(out, key=lambda r: r["episode_index"])


def _column(table: pa.Table, name: str, spec: dict, ep: int, rep: _Report) -> np.ndarray | None:
    """Column as float64 (T, *shape), or None after reporting a type/shape problem."""
    col = table.column(name).combine_chunks()
    shape = [int(s) for s in spec["shape"]]
    width = int(np.prod(shape))
    scalar = shape == [1]
    if spec["dtype"] == "string":
        return None
    if pa.types.is_fixed_size_list(col.type) or pa.types.is_list(col.type):
        if scalar:
            rep.add("shape mismatch: expected one value per step, got a list", ep, None, name)
            return None
        lengths = (
            np.full(len(col), col.type.list_size)
            if pa.types.is_fixed_size_list(col.type)
            else col.value_lengths().to_numpy(zero_copy_only=False)
        )
        if np.any(lengths != width):
            s = int(np.argmax(lengths != width))
            rep.add(
                f"shape mismatch: expected {shape} ({width} values), got {int(lengths[s])} values",
                ep, s, name,
            )
            return None
        try:
            vals = col.flatten().to_numpy(zero_copy_only=False).astype(np.float64)
        except (pa.ArrowInvalid, ValueError, TypeError) as exc:
            rep.add(f"values are not numeric ({exc})", ep, None, name)
            return None
        return vals.reshape([len(col)] + shape)
    if not scalar:
        rep.add(f"shape mismatch: expected {shape} per step, got a scalar column of {col.type}", ep, None, name)
        return None
    try:
        return col.to_numpy(zero_copy_only=False).astype(np.float64)
    except (pa.ArrowInvalid, ValueError, TypeError) as exc:
        rep.add(f"values are not numeric ({exc})", ep, None, name)
        return None


def _check_pose(X: np.ndarray, ep: int, name: str, rep: _Report) -> None:
    finite = np.all(np.isfinite(X.reshape(len(X), -1)), axis=1)
    rep.steps(~finite, lambda s: f"pose contains NaN or inf: {X[s].reshape(-1).tolist()}", ep, name)
    Xf = np.where(finite[:, None, None], X, np.eye(4))
    row_err = np.abs(Xf[:, 3, :] - np.array([0.0, 0.0, 0.0, 1.0])).max(axis=1)
    rep.steps(row_err > ORTHONORMAL_TOL, lambda s: f"bottom row must be [0, 0, 0, 1], got {Xf[s, 3].tolist()}", ep, name)
    R = Xf[:, :3, :3]
    orth = np.abs(np.swapaxes(R, 1, 2) @ R - np.eye(3)).max(axis=(1, 2))
    rep.steps(orth > ORTHONORMAL_TOL,
              lambda s: f"rotation is not orthonormal (max |R^T R - I| = {orth[s]:.3g})", ep, name)
    det = np.linalg.det(R)
    rep.steps((orth <= ORTHONORMAL_TOL) & (det < 0), lambda s: "rotation is a reflection (det -1)", ep, name)


def _check_episode(root: Path, row: dict, info: dict, rep: _Report) -> None:
    ep = int(row["episode_index"])
    path = root / data_relpath(ep)
    if not path.exists():
        rep.add(f"data file {path.relative_to(root)} is missing", ep)
        return
    try:
        table = pq.read_table(path)
    except Exception as exc:
        rep.add(f"cannot read data file {path.relative_to(root)} (truncated or corrupt?): {exc}", ep)
        return
    feats = {k: v for k, v in info["features"].items() if not (isinstance(v, dict) and v.get("dtype") == "video")}
    videos = [k for k, v in info["features"].items() if isinstance(v, dict) and v.get("dtype") == "video"]
    names = set(table.column_names)
    for key in videos:
        try:
            vpath = root / video_relpath(key, ep)
        except ValueError as exc:
            rep.add(str(exc), ep, None, key)
            continue
        if not vpath.exists():
            rep.add(f"video {vpath.relative_to(root)} is missing", ep, None, key)
            continue
        from afford.data.video import count_frames

        try:
            n = count_frames(vpath)
        except Exception as exc:
            rep.add(f"cannot read video {vpath.relative_to(root)} ({exc})", ep, None, key)
            continue
        if n != table.num_rows:
            rep.add(f"video has {n} frames for {table.num_rows} steps", ep, None, key)
    for name in feats:
        if name not in names:
            rep.add("missing field (declared in meta/info.json features)", ep, None, name)
    for name in sorted(names - set(feats)):
        rep.add("unexpected field (not in meta/info.json features)", ep, None, name)
    T = table.num_rows
    if row.get("length") is not None and T != row["length"]:
        rep.add(f"has {T} steps but meta/episodes says length {row['length']}", ep, None, "length")
    if T == 0:
        rep.add("episode has no steps", ep)
        return
    cols = {}
    for name, spec in feats.items():
        if name in names and isinstance(spec, dict) and "shape" in spec:
            cols[name] = _column(table, name, spec, ep, rep)
    for name, spec in feats.items():
        X = cols.get(name)
        if X is None:
            continue
        if is_pose_feature(spec):
            _check_pose(X, ep, name, rep)
        else:
            flat = X.reshape(len(X), -1)
            rep.steps(~np.all(np.isfinite(flat), axis=1), lambda s, f=flat: f"value is NaN or inf: {f[s].tolist()}", ep, name)
    t = cols.get("timestamp")
    if t is not None and T > 1:
        dt = np.diff(t)
        rep.steps(np.concatenate([[False], ~(dt > 0)]),
                  lambda s: f"time is not increasing: {float(t[s - 1]):g} -> {float(t[s]):g}", ep, "timestamp")
    fi = cols.get("frame_index")
    if fi is not None:
        rep.steps(fi != np.arange(T), lambda s: f"frame_index is {int(fi[s])}, expected {s}", ep, "frame_index")
    ei = cols.get("episode_index")
    if ei is not None:
        rep.steps(ei != ep, lambda s: f"episode_index is {int(ei[s])}, expected {ep}", ep, "episode_index")
    if "subtask" in names:
        labels = np.asarray(table.column("subtask").to_pylist(), dtype=object)
        subtasks = row.get("subtasks") or {}
        if not subtasks:
            rep.add("episode metadata has no sub-task map", ep, None, "subtasks")
        known = np.array([isinstance(x, str) and x in subtasks for x in labels])
        rep.steps(~known, lambda s: f"sub-task label {labels[s]!r} is not one of {sorted(subtasks)}", ep, "subtask")
        for label, spec in subtasks.items():
            for key, prefix in (("affordance", "affordance."), ("tool", "tool.")):
                name = spec.get(key) if isinstance(spec, dict) else None
                if name is None:
                    rep.add(f"sub-task {label!r} names no {key}", ep, None, "subtasks")
                elif prefix + name not in feats:
                    rep.add(f"sub-task {label!r} uses {key} {name!r} but no field {prefix + name} exists", ep, None, "subtasks")


def check_dataset(root, max_per_kind: int = 5) -> list[Problem]:
    """Every problem found in the dataset at ``root`` (empty list: it is valid)."""
    root = Path(root)
    rep = _Report(max_per_kind)
    if not root.is_dir():
        return [Problem(f"{root} is not a directory")]
    info = _read_info(root, rep)
    rows = _read_episode_rows(root, rep)
    if info is None or rows is None or not isinstance(info.get("features"), dict):
        return rep.problems
    if info.get("total_episodes") != len(rows):
        rep.add(f"meta/info.json total_episodes is {info.get('total_episodes')}, "
                f"but meta/episodes lists {len(rows)}")
    frames = sum(int(r["length"] or 0) for r in rows)
    if info.get("total_frames") != frames:
        rep.add(f"meta/info.json total_frames is {info.get('total_frames')}, episodes sum to {frames}")
    for r in rows:
        _check_episode(root, r, info, rep)
    listed = {int(r["episode_index"]) for r in rows}
    for path in sorted((root / "data").glob("chunk-*/file-*.parquet")):
        try:
            idx = int(path.parent.name.split("-")[1]) * CHUNK_SIZE + int(path.stem.split("-")[1])
        except (IndexError, ValueError):
            rep.add(f"unexpected file {path.relative_to(root)}")
            continue
        if idx not in listed:
            rep.add(f"data file {path.relative_to(root)} is not listed in meta/episodes "
                    "(an interrupted recording; `afford collect` adopts it on resume)", idx)
    return rep.problems
