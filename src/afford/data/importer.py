"""Import a user's own per-step recordings (CSV, JSON lines or npz) into a dataset.

Per-step schema (one row / JSON object per control step; npz: one array per key):

==========================  ==================================================
``episode``                 int, optional (default 0): rows with the same value
                            form one episode, in order of first appearance
``timestamp``               seconds, optional (default ``frame / fps``); must lie
                            on the 1/fps grid (``timestamps="check"``, LeRobot's
                            tolerance) unless ``"accept"`` or ``"regrid"``
``subtask``                 str label, optional when one sub-task is declared
``ee.*``                    end-effector pose (required)
``ee_target.*``             commanded end-effector target pose (required)
``tool.<name>.*``           tool frame poses (``tool.ee`` defaults to ``ee``)
``affordance.<name>.*``     affordance frame poses (at least one)
``base.*``                  robot base pose, optional
``gripper``, ``gripper_cmd``  gripper state and command (required)
``q.0`` .. ``q.<n-1>``      joint positions, optional
==========================  ==================================================

A pose ``P`` is 7 columns ``P.x P.y P.z`` (metres, world frame) and
``P.qx P.qy P.qz P.qw`` (unit quaternion, scalar last as in scipy); quaternions
are normalised on import. In npz, ``P`` is one array of shape (T, 7) in that
order or (T, 4, 4); ``q`` is (T, n). Sub-task labels are mapped to their
affordance and tool by ``subtasks={"T1": {"affordance": ..., "tool": ...}}``
(CLI: ``--subtask T1=mug_handle:ee``).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

from afford.data.check import timestamp_problems
from afford.data.episode import Episode
from afford.data.storage import DatasetWriter
from afford.frames import make_pose

POSE_SUFFIXES = ("x", "y", "z", "qx", "qy", "qz", "qw")
FORMATS = ("csv", "jsonl", "npz")
TIMESTAMPS = ("check", "accept", "regrid")


def _pose_from_vec(v: np.ndarray, name: str, rows: np.ndarray) -> np.ndarray:
    if not np.all(np.isfinite(v)):
        bad = int(np.argmax(~np.all(np.isfinite(v), axis=1)))
        raise ValueError(f"{name}: row {int(rows[bad])} has a non-finite value {v[bad].tolist()}")
    n = np.linalg.norm(v[:, 3:], axis=1)
    if np.any(n < 1e-6):
        bad = int(np.argmax(n < 1e-6))
        raise ValueError(f"{name}: row {int(rows[bad])} has a zero quaternion {v[bad, 3:].tolist()}")
    R = Rotation.from_quat(v[:, 3:] / n[:, None]).as_matrix()
    return make_pose(R, v[:, :3])


def _pose_vec(X: np.ndarray) -> np.ndarray:
    return np.concatenate([X[:, :3, 3], Rotation.from_matrix(X[:, :3, :3]).as_quat()], axis=1)


def _columns_to_streams(cols: dict[str, np.ndarray], n: int) -> dict:
    """Group flat per-step columns into poses/scalars; ``cols`` values are (n,) or (n, k)."""
    poses: dict[str, np.ndarray] = {}
    names = set(cols)
    for key in sorted(names):
        if key.endswith(".x"):
            base = key[:-2]
            need = [f"{base}.{s}" for s in POSE_SUFFIXES]
            missing = [c for c in need if c not in names]
            if missing:
                raise ValueError(f"pose {base!r} lacks columns {missing}")
            poses[base] = np.stack([np.asarray(cols[c], dtype=np.float64) for c in need], axis=1)
    for key, v in cols.items():  # npz: whole poses as one array
        v = np.asarray(v)
        if v.ndim == 3 and v.shape[1:] == (4, 4):
            poses[key] = v.astype(np.float64)
        elif v.ndim == 2 and v.shape[1] == 7 and key != "q":
            poses[key] = v.astype(np.float64)
    q_cols = sorted((k for k in names if k.startswith("q.")), key=lambda k: int(k[2:]))
    q = None
    if q_cols:
        q = np.stack([np.asarray(cols[c], dtype=np.float64) for c in q_cols], axis=1)
    elif "q" in cols:
        q = np.asarray(cols["q"], dtype=np.float64).reshape(n, -1)
    return {"poses": poses, "q": q}


def _episode_from_columns(cols, n, fps, subtasks, meta, rows, timestamps="check") -> Episode:
    streams = _columns_to_streams(cols, n)
    poses = {}
    for name, v in streams["poses"].items():
        poses[name] = v if v.ndim == 3 else _pose_from_vec(v, name, rows)
    for req in ("ee", "ee_target"):
        if req not in poses:
            raise ValueError(f"missing required pose {req!r} (columns {req}.x .. {req}.qw)")
    for req in ("gripper", "gripper_cmd"):
        if req not in cols:
            raise ValueError(f"missing required column {req!r}")
    tools = {k[5:]: v for k, v in poses.items() if k.startswith("tool.")}
    tools.setdefault("ee", poses["ee"])
    affordances = {k[11:]: v for k, v in poses.items() if k.startswith("affordance.")}
    if not affordances:
        raise ValueError("no affordance poses (columns affordance.<name>.x ..): nothing to learn relative to")
    if "subtask" in cols:
        labels = np.asarray([str(s) for s in cols["subtask"]], dtype=object)
    elif len(subtasks) == 1:
        labels = np.full(n, next(iter(subtasks)), dtype=object)
    else:
        raise ValueError(f"no 'subtask' column and {len(subtasks)} sub-tasks declared; add the column")
    if "timestamp" in cols and timestamps != "regrid":
        ts = np.asarray(cols["timestamp"], dtype=np.float64)
        ts = ts - ts[0]  # rebased, so only the grid is checked
        if timestamps == "check":
            for step, message in timestamp_problems(ts, fps)[:1]:
                raise ValueError(f"row {int(rows[step])}, step {step}, field timestamp: {message}; pass "
                                 "--timestamps regrid (step / fps) or --timestamps accept (keep them) to import it")
    else:
        ts = np.arange(n) / fps
    used = {k: v for k, v in subtasks.items() if k in set(labels.tolist())}
    return Episode(
        timestamp=ts, X_WE=poses["ee"], X_WE_target=poses["ee_target"],
        gripper=np.asarray(cols["gripper"], dtype=np.float64),
        gripper_cmd=np.asarray(cols["gripper_cmd"], dtype=np.float64),
        tools=tools, affordances=affordances, subtask=labels, subtasks=used or subtasks, fps=fps,
        q=streams["q"], X_WB=poses.get("base"), tasks=sorted(used), **meta,
    ).validate()


def _read_table(path: Path, fmt: str) -> dict[str, np.ndarray]:
    if fmt == "csv":
        df = pd.read_csv(path)
    elif fmt == "jsonl":
        # Parsed by json, not pandas.read_json: no date guessing on "timestamp" (seconds).
        with open(path) as f:
            records = []
            for n, line in enumerate(f, 1):
                if line.strip():
                    try:
                        record = json.loads(line)
                    except json.JSONDecodeError as exc:
                        raise ValueError(f"line {n} is not JSON ({exc})") from exc
                    if not isinstance(record, dict):
                        raise ValueError(f"line {n} must be a JSON object, got {type(record).__name__}")
                    records.append(record)
        df = pd.DataFrame.from_records(records)
    else:
        # No pickles from user files: store labels as np.array(labels, dtype=str).
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    return {c: df[c].to_numpy() for c in df.columns}


def read_recordings(sources, fps: float, subtasks: dict, fmt: str | None = None,
                    layout: str = "imported", outcome: str = "success", success: bool = True,
                    timestamps: str = "check") -> list[Episode]:
    """Parse per-step recordings into validated episodes (see the module docstring)."""
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be positive, got {fps!r}")
    if timestamps not in TIMESTAMPS:
        raise ValueError(f"unknown timestamps policy {timestamps!r}; choose one of {TIMESTAMPS}")
    if not subtasks:
        raise ValueError("declare at least one sub-task, e.g. subtasks={'T1': {'affordance': 'mug', 'tool': 'ee'}}")
    for label, spec in subtasks.items():
        if not isinstance(spec, dict) or set(spec) < {"affordance", "tool"}:
            raise ValueError(f"sub-task {label!r} needs 'affordance' and 'tool', got {spec!r}")
    if isinstance(sources, (str, Path)):
        sources = [sources]
    episodes = []
    for src in sources:
        path = Path(src)
        f = fmt or {".csv": "csv", ".jsonl": "jsonl", ".json": "jsonl", ".ndjson": "jsonl", ".npz": "npz"}.get(path.suffix.lower())
        if f not in FORMATS:
            raise ValueError(f"{path}: cannot tell the format from {path.suffix!r}; pass one of {FORMATS}")
        try:
            cols = _read_table(path, f)
        except (OSError, ValueError) as exc:
            raise ValueError(f"{path}: cannot read as {f} ({exc})") from exc
        lengths = {k: len(v) for k, v in cols.items()}
        if len(set(lengths.values())) > 1:
            raise ValueError(f"{path}: columns have different lengths {lengths}")
        n = next(iter(lengths.values()), 0)
        if n == 0:
            raise ValueError(f"{path}: no rows")
        ep_col = np.asarray(cols.pop("episode", np.zeros(n, dtype=np.int64)))
        if ep_col.dtype.kind == "f" and not np.all(np.isfinite(ep_col)):  # NaN never equals itself
            raise ValueError(f"{path}: episode id of row {int(np.flatnonzero(~np.isfinite(ep_col))[0])} "
                             "is not a finite number")
        _, first = np.unique(ep_col, return_index=True)
        for value in ep_col[np.sort(first)]:
            rows = np.flatnonzero(ep_col == value)
            part = {k: np.asarray(v)[rows] for k, v in cols.items()}
            try:
                ep = _episode_from_columns(part, len(rows), float(fps), subtasks,
                                           {"layout": layout, "outcome": outcome, "success": success,
                                            "extra": {"source": str(path), "source_episode": str(value)}}, rows,
                                           timestamps)
            except ValueError as exc:
                raise ValueError(f"{path} episode {value}: {exc}") from exc
            episodes.append(ep)
    return episodes


def import_recordings(sources, out, fps: float, subtasks: dict, fmt: str | None = None, **kw) -> list[int]:
    """Read recordings and append them to the dataset at ``out``; returns episode indices."""
    episodes = read_recordings(sources, fps, subtasks, fmt, **kw)
    with DatasetWriter(out, fps=fps) as w:
        return [w.add_episode(ep) for ep in episodes]


def episode_to_columns(ep: Episode) -> dict[str, np.ndarray]:
    """The inverse: an episode as flat per-step columns of the import schema."""
    cols: dict[str, np.ndarray] = {"timestamp": ep.timestamp, "subtask": np.asarray(ep.subtask, dtype=str)}
    poses = {"ee": ep.X_WE, "ee_target": ep.X_WE_target}
    if ep.X_WB is not None:
        poses["base"] = ep.X_WB
    poses.update({f"tool.{k}": v for k, v in ep.tools.items()})
    poses.update({f"affordance.{k}": v for k, v in ep.affordances.items()})
    for name, X in poses.items():
        v = _pose_vec(X)
        for j, s in enumerate(POSE_SUFFIXES):
            cols[f"{name}.{s}"] = v[:, j]
    cols["gripper"] = ep.gripper
    cols["gripper_cmd"] = ep.gripper_cmd
    if ep.q is not None:
        for j in range(ep.q.shape[1]):
            cols[f"q.{j}"] = ep.q[:, j]
    return cols


def parse_subtask_specs(specs) -> dict:
    """``["T1=mug_handle:ee", ...]`` (or a JSON mapping string) -> subtasks mapping."""
    out = {}
    for s in specs or []:
        if s.strip().startswith("{"):
            out.update(json.loads(s))
            continue
        label, sep, rest = s.partition("=")
        aff, sep2, tool = rest.partition(":")
        if not (sep and sep2 and label and aff and tool):
            raise ValueError(f"--subtask must look like LABEL=AFFORDANCE:TOOL, got {s!r}")
        out[label] = {"affordance": aff, "tool": tool}
    return out
