"""Validation of a dataset directory: every problem as one line naming where it is.

``check_dataset`` never raises on a corrupt dataset. It checks LeRobot's v3.0
layout (what ``LeRobotDataset`` needs: info.json fields and feature shapes,
meta/tasks.parquet, meta/stats.json, the episode table's columns, data files
whose rows match it, videos covering each episode) for any dataset, a plain
LeRobot one included, and afford's own rules on top for an afford dataset
(sub-task labels and maps, poses finite and orthonormal, time increasing).
Each ``Problem`` names the file, episode, step and field it is about
(``str(p)`` is the line ``afford dataset check`` prints). Per-step problems of
one kind in one field are capped so that one bad column does not flood the
terminal.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from afford.data.storage import (
    AFFORD_PATH,
    BASE_FEATURES,
    CODEBASE_VERSION,
    DATA_PATH,
    EPISODES_META_KEY,
    FORMAT_NAME,
    FORMAT_VERSION,
    INFO_PATH,
    STATS_PATH,
    TASKS_PATH,
    file_number,
    is_pose_feature,
)
from afford.frames.se3 import ORTHONORMAL_TOL

# What LeRobot 0.6 reads from info.json (its DatasetInfo fields) and from the episode table.
LEROBOT_INFO_FIELDS = ("codebase_version", "fps", "features", "total_episodes", "total_frames",
                       "total_tasks", "chunks_size", "data_files_size_in_mb", "video_files_size_in_mb",
                       "data_path", "video_path", "robot_type", "splits", "tools")
_REQUIRED_INFO = ("codebase_version", "fps", "features", "total_episodes", "total_frames", "total_tasks",
                  "chunks_size", "data_path")
LEROBOT_EPISODE_COLUMNS = ("episode_index", "tasks", "length", "data/chunk_index", "data/file_index",
                           "dataset_from_index", "dataset_to_index")
LEROBOT_ROW_FEATURES = ("timestamp", "frame_index", "episode_index", "index", "task_index")
_INDEX_COLUMNS = ("episode_index", "length", "data/chunk_index", "data/file_index", "dataset_from_index",
                  "dataset_to_index")
_AFFORD_EPISODE_COLUMNS = ("subtasks", "success", "outcome")
_VIDEO_COLUMNS = ("chunk_index", "file_index", "from_timestamp", "to_timestamp")
# LeRobotDataset's default tolerance_s: its video decoder wants the frame of a row within this
# of from_timestamp + timestamp, and frame k of a video sits at k / fps.
LEROBOT_TOLERANCE_S = 1e-4


@dataclass(frozen=True)
class Problem:
    message: str
    episode: int | None = None
    step: int | None = None
    field: str | None = None
    file: str | None = None

    def __str__(self) -> str:
        where = []
        if self.episode is not None:
            where.append(f"episode {self.episode}")
        if self.step is not None:
            where.append(f"step {self.step}")
        if self.field is not None:
            where.append(f"field {self.field}")
        head = f"{self.file}: " if self.file else ""
        return head + (", ".join(where) + ": " if where else "") + self.message


class _Report:
    def __init__(self, max_per_kind: int):
        self.problems: list[Problem] = []
        self.max = max_per_kind

    def add(self, message, episode=None, step=None, field=None, file=None):
        self.problems.append(Problem(message, episode, step, field, file))

    def steps(self, mask: np.ndarray, message_of, episode, field, file=None):
        """One problem per flagged step, capped at ``max`` plus a summary line."""
        bad = np.flatnonzero(mask)
        for s in bad[: self.max]:
            self.add(message_of(int(s)), episode, int(s), field, file)
        if len(bad) > self.max:
            self.add(f"... and {len(bad) - self.max} more steps with this problem", episode, None, field, file)


def _read_json(root: Path, rel: str, rep: _Report, required: bool = True):
    path = root / rel
    if not path.exists():
        if required:
            rep.add("missing" + ("" if rel != INFO_PATH else ": not a dataset directory"), file=rel)
        return None
    try:
        value = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as exc:
        rep.add(f"not valid JSON ({exc})", file=rel)
        return None
    except OSError as exc:  # a directory, unreadable
        rep.add(f"cannot read it ({exc.strerror or exc})", file=rel)
        return None
    if not isinstance(value, dict):
        rep.add(f"must hold a JSON object, got {type(value).__name__}", file=rel)
        return None
    return value


def _check_info(info: dict, rep: _Report) -> dict | None:
    f = INFO_PATH
    for name in _REQUIRED_INFO:
        if name not in info:
            rep.add(f"lacks {name!r} (LeRobot needs it)", field=name, file=f)
    for name in sorted(set(info) - set(LEROBOT_INFO_FIELDS)):
        rep.add("unknown field: LeRobot warns about it (afford's own metadata goes in "
                f"{AFFORD_PATH})", field=name, file=f)
    if "codebase_version" in info and info["codebase_version"] != CODEBASE_VERSION:
        rep.add(f"codebase_version is {info['codebase_version']!r}; LeRobot 0.6 reads {CODEBASE_VERSION!r}",
                field="codebase_version", file=f)
    fps = info.get("fps")
    if "fps" in info and (isinstance(fps, bool) or not isinstance(fps, (int, float))
                          or not np.isfinite(fps) or fps <= 0):
        rep.add(f"must be a positive number, got {fps!r}", field="fps", file=f)
    feats = info.get("features")
    if not isinstance(feats, dict):
        if "features" in info:
            rep.add(f"must be a mapping, got {type(feats).__name__}", field="features", file=f)
        return None
    for name in LEROBOT_ROW_FEATURES:
        if name not in feats:
            rep.add("feature schema lacks this column (LeRobot needs it)", field=name, file=f)
    good = {}
    for name, spec in feats.items():
        shape = spec.get("shape") if isinstance(spec, dict) else None
        if not isinstance(spec, dict) or "dtype" not in spec or not isinstance(shape, list) \
                or not all(isinstance(s, int) and s > 0 for s in shape):
            rep.add(f"feature needs a dtype and a shape (list of positive ints), got {spec!r}", field=name, file=f)
            continue
        if shape == [4, 4] and spec["dtype"] != "video":
            rep.add("a pose declared [4, 4] over rows of 16 values: LeRobot cannot cast it "
                    "(afford's format 1; run `afford dataset upgrade`)", field=name, file=f)
        if spec["dtype"] == "video" and "video_path" not in info:
            rep.add("video feature but info.json has no video_path", field=name, file=f)
        good[name] = spec
    return good


def _read_tasks(root: Path, rep: _Report) -> list[str] | None:
    path = root / TASKS_PATH
    if not path.exists():
        rep.add("missing (LeRobot maps task_index to a task through it)", file=TASKS_PATH)
        return None
    try:
        df = pq.read_table(path).to_pandas()
    except Exception as exc:
        rep.add(f"cannot read (truncated or corrupt?): {exc}", file=TASKS_PATH)
        return None
    if "task_index" not in df.columns:
        rep.add("lacks the task_index column", field="task_index", file=TASKS_PATH)
        return None
    tasks = df["task"].tolist() if "task" in df.columns else [str(x) for x in df.index]
    order = df["task_index"].tolist()
    if sorted(order) != list(range(len(order))):
        rep.add(f"task_index must run 0..{len(order) - 1}, got {order}", field="task_index", file=TASKS_PATH)
    by_index = dict(zip(order, tasks, strict=True))
    return [by_index.get(i, "") for i in range(len(order))]


def _read_episode_rows(root: Path, video_keys: list[str], afford: bool, rep: _Report) -> list[dict] | None:
    paths = sorted((root / "meta" / "episodes").glob("chunk-*/file-*.parquet"))
    if not paths:
        rep.add("missing: no episode table", file="meta/episodes/chunk-000/file-000.parquet")
        return None
    need = list(LEROBOT_EPISODE_COLUMNS) + [f"videos/{k}/{c}" for k in video_keys for c in _VIDEO_COLUMNS]
    if afford:
        need += list(_AFFORD_EPISODE_COLUMNS)
    out = []
    for path in paths:
        rel = str(path.relative_to(root))
        try:
            table = pq.read_table(path)
        except Exception as exc:
            rep.add(f"cannot read (truncated or corrupt?): {exc}", file=rel)
            return None
        missing = [c for c in need if c not in table.column_names]
        for c in missing:
            rep.add("lacks this column (LeRobot needs it)" if c not in _AFFORD_EPISODE_COLUMNS
                    else "lacks this column (afford needs it)", field=c, file=rel)
        if missing:
            return None
        keep = [c for c in table.column_names if not c.startswith("stats/")]
        for k, r in enumerate(table.select(keep).to_pylist()):
            r["_file"] = rel
            bad = [c for c in _INDEX_COLUMNS
                   if isinstance(r[c], bool) or not isinstance(r[c], int) or r[c] < 0]
            if bad:
                for c in bad:
                    rep.add(f"row {k}: must be a whole number >= 0, got {r[c]!r}",
                            r["episode_index"] if "episode_index" not in bad else None, None, c, rel)
                continue
            if afford:
                try:
                    r["subtasks"] = json.loads(r["subtasks"] or "{}")
                except (json.JSONDecodeError, TypeError) as exc:
                    rep.add(f"subtasks metadata is not valid JSON ({exc})", r["episode_index"], None, "subtasks", rel)
                    r["subtasks"] = {}
            out.append(r)
    seen = [r["episode_index"] for r in out]
    if len(set(seen)) != len(seen):
        rep.add(f"lists an episode index twice: {sorted(seen)}", file=out[0]["_file"])
    out.sort(key=lambda r: r["episode_index"])
    gaps = sorted(set(range(len(out))) - set(seen))
    if gaps and len(set(seen)) == len(seen):
        rep.add(f"episode indices must run 0..{len(out) - 1} (LeRobot reads episode k at row k), "
                f"but {gaps[:5]} {'are' if len(gaps) > 1 else 'is'} missing", field="episode_index",
                file=out[0]["_file"])
    start = 0
    for r in out:
        if r["dataset_from_index"] != start or r["dataset_to_index"] - r["dataset_from_index"] != r["length"]:
            rep.add(f"dataset_from_index..to_index is {r['dataset_from_index']}..{r['dataset_to_index']}, "
                    f"expected {start}..{start + (r['length'] or 0)} (rows follow each other)",
                    r["episode_index"], None, "dataset_from_index", r["_file"])
        start = (r["dataset_to_index"] or 0)
    return out


def _check_stats(root: Path, feats: dict, rep: _Report) -> None:
    stats = _read_json(root, STATS_PATH, rep)
    if stats is None:
        return
    for name, spec in feats.items():
        if spec["dtype"] in ("string",):
            continue
        s = stats.get(name)
        if not isinstance(s, dict):
            rep.add("no statistics for this feature (LeRobot's normalisation needs them)", field=name, file=STATS_PATH)
            continue
        missing = [k for k in ("min", "max", "mean", "std", "count") if k not in s]
        if missing:
            rep.add(f"statistics lack {missing}", field=name, file=STATS_PATH)
            continue
        want = [3, 1, 1] if spec["dtype"] in ("video", "image") else [int(np.prod(spec["shape"]))]
        try:
            got = list(np.shape(np.asarray(s["mean"], dtype=np.float64)))
        except (ValueError, TypeError):
            rep.add(f"mean is not a regular array of numbers: {s['mean']!r}"[:200], field=name, file=STATS_PATH)
            continue
        if spec["dtype"] not in ("video", "image") and got != want and not (want == [1] and got == []):
            rep.add(f"mean has shape {got}, expected {want}", field=name, file=STATS_PATH)


def _column(table: pa.Table, name: str, spec: dict, ep: int, rep: _Report, file: str) -> np.ndarray | None:
    """Column as float64 (T, *shape), or None after reporting a type/shape problem."""
    col = table.column(name).combine_chunks()
    shape = [int(s) for s in spec["shape"]]
    width = int(np.prod(shape))
    scalar = shape == [1]
    if spec["dtype"] == "string":
        return None
    if pa.types.is_fixed_size_list(col.type) or pa.types.is_list(col.type):
        if scalar:
            rep.add("shape mismatch: expected one value per step, got a list", ep, None, name, file)
            return None
        if len(shape) > 1 and not pa.types.is_list(col.type.value_type) \
                and not pa.types.is_fixed_size_list(col.type.value_type):
            rep.add(f"shape mismatch: declared {shape} but the rows hold flat lists; LeRobot cannot cast "
                    f"them (declare [{width}])", ep, 0, name, file)
            return None
        lengths = (
            np.full(len(col), col.type.list_size)
            if pa.types.is_fixed_size_list(col.type)
            else col.value_lengths().to_numpy(zero_copy_only=False)
        )
        if np.any(lengths != width):
            s = int(np.argmax(lengths != width))
            rep.add(f"shape mismatch: expected {shape} ({width} values), got {int(lengths[s])} values",
                    ep, s, name, file)
            return None
        try:
            vals = col.flatten().to_numpy(zero_copy_only=False).astype(np.float64)
        except (pa.ArrowInvalid, ValueError, TypeError) as exc:
            rep.add(f"values are not numeric ({exc})", ep, None, name, file)
            return None
        return vals.reshape([len(col)] + shape)
    if not scalar:
        rep.add(f"shape mismatch: expected {shape} per step, got a scalar column of {col.type}", ep, None, name, file)
        return None
    try:
        return col.to_numpy(zero_copy_only=False).astype(np.float64)
    except (pa.ArrowInvalid, ValueError, TypeError) as exc:
        rep.add(f"values are not numeric ({exc})", ep, None, name, file)
        return None


def timestamp_problems(t: np.ndarray, fps: float, tol: float = LEROBOT_TOLERANCE_S) -> list[tuple[int, str]]:
    """``(step, message)`` for every step of one episode whose ``timestamp`` is not
    ``step / fps`` within ``tol`` (LeRobot's grid: it must start at 0 and stay regular)."""
    t = np.asarray(t, dtype=np.float64)
    if len(t) == 0 or not np.all(np.isfinite(t)):
        return []
    out = []
    if abs(t[0]) > tol:
        out.append((0, f"timestamp starts at {t[0]:.6g} s, not 0 (LeRobot reads video frames at "
                       "from_timestamp + timestamp)"))
    want = t[0] + np.arange(len(t)) / fps
    for s in np.flatnonzero(np.abs(t - want) > tol):
        out.append((int(s), f"timestamp {t[s]:.6g} s is off the 1/fps grid by {t[s] - want[s]:+.3g} s "
                            f"(expected {want[s]:.6g} s at {fps:g} fps; LeRobot's tolerance is {tol:g} s)"))
    return out


def video_span_problems(start: float, end: float, length: int, fps: float,
                        tol: float = LEROBOT_TOLERANCE_S) -> list[tuple[str, str]]:
    """``(column, message)`` where an episode's ``from_timestamp``/``to_timestamp`` of one
    video disagree with its length (``to - from`` must be ``length / fps``, ``from`` a frame's time)."""
    out = []
    if not (np.isfinite(start) and np.isfinite(end)):
        return [("from_timestamp", f"from_timestamp..to_timestamp {start!r}..{end!r} s is not finite")]
    if start < -tol or abs(start * fps - round(start * fps)) / fps > tol:
        out.append(("from_timestamp", f"from_timestamp {start:.6g} s is not the time of a frame (k / fps at "
                                      f"{fps:g} fps, within {tol:g} s)"))
    if abs((end - start) - length / fps) > tol:
        out.append(("to_timestamp", f"from_timestamp..to_timestamp {start:.6g}..{end:.6g} s spans "
                                    f"{end - start:.6g} s, but {length} steps at {fps:g} fps take "
                                    f"{length / fps:.6g} s"))
    return out


def _check_pose(X: np.ndarray, ep: int, name: str, rep: _Report, file: str) -> None:
    X = X.reshape(len(X), 4, 4)
    finite = np.all(np.isfinite(X.reshape(len(X), -1)), axis=1)
    rep.steps(~finite, lambda s: f"pose contains NaN or inf: {X[s].reshape(-1).tolist()}", ep, name, file)
    Xf = np.where(finite[:, None, None], X, np.eye(4))
    row_err = np.abs(Xf[:, 3, :] - np.array([0.0, 0.0, 0.0, 1.0])).max(axis=1)
    rep.steps(row_err > ORTHONORMAL_TOL, lambda s: f"bottom row must be [0, 0, 0, 1], got {Xf[s, 3].tolist()}",
              ep, name, file)
    R = Xf[:, :3, :3]
    orth = np.abs(np.swapaxes(R, 1, 2) @ R - np.eye(3)).max(axis=(1, 2))
    rep.steps(orth > ORTHONORMAL_TOL,
              lambda s: f"rotation is not orthonormal (max |R^T R - I| = {orth[s]:.3g})", ep, name, file)
    det = np.linalg.det(R)
    rep.steps((orth <= ORTHONORMAL_TOL) & (det < 0), lambda s: "rotation is a reflection (det -1)", ep, name, file)


def _check_rows(table: pa.Table, row: dict, feats: dict, n_tasks: int | None, afford_meta: dict | None,
                rep: _Report, file: str, fps: float | None = None) -> None:
    """The rows of one episode (already cut out of its data file)."""
    ep = int(row["episode_index"])
    T = table.num_rows
    if T != row["length"]:
        rep.add(f"has {T} rows but the episode table says length {row['length']}", ep, None, "length", file)
    if T == 0:
        return
    cols = {}
    for name, spec in feats.items():
        if spec["dtype"] not in ("video", "image") and name in table.column_names:
            cols[name] = _column(table, name, spec, ep, rep, file)
    for name, spec in feats.items():
        X = cols.get(name)
        if X is None:
            continue
        if is_pose_feature(spec) and afford_meta is not None:
            _check_pose(X, ep, name, rep, file)
        else:
            flat = X.reshape(len(X), -1)
            rep.steps(~np.all(np.isfinite(flat), axis=1), lambda s, f=flat: f"value is NaN or inf: {f[s].tolist()}",
                      ep, name, file)
    t = cols.get("timestamp")
    if t is not None and T > 1:
        dt = np.diff(t)
        rep.steps(np.concatenate([[False], ~(dt > 0)]),
                  lambda s: f"time is not increasing: {float(t[s - 1]):g} -> {float(t[s]):g}", ep, "timestamp", file)
    if t is not None and fps is not None:
        off = dict(timestamp_problems(t, fps))
        mask = np.zeros(T, dtype=bool)
        mask[list(off)] = True
        rep.steps(mask, off.__getitem__, ep, "timestamp", file)
    fi = cols.get("frame_index")
    if fi is not None:
        rep.steps(fi != np.arange(T), lambda s: f"frame_index is {int(fi[s])}, expected {s}", ep, "frame_index", file)
    gi = cols.get("index")
    if gi is not None:
        want = np.arange(row["dataset_from_index"], row["dataset_from_index"] + T)
        rep.steps(gi != want, lambda s: f"index is {int(gi[s])}, expected {int(want[s])} (dataset_from_index + step)",
                  ep, "index", file)
    ti = cols.get("task_index")
    if ti is not None and n_tasks is not None:
        rep.steps((ti < 0) | (ti >= n_tasks), lambda s: f"task_index {int(ti[s])} is not a row of {TASKS_PATH} "
                  f"(0..{n_tasks - 1})", ep, "task_index", file)
    if afford_meta is not None and "subtask" in table.column_names:
        labels = np.asarray(table.column("subtask").to_pylist(), dtype=object)
        subtasks = row.get("subtasks") or {}
        if not subtasks:
            rep.add("episode metadata has no sub-task map", ep, None, "subtasks", file)
        known = np.array([isinstance(x, str) and x in subtasks for x in labels])
        rep.steps(~known, lambda s: f"sub-task label {labels[s]!r} is not one of {sorted(subtasks)}", ep, "subtask", file)
        for label, spec in subtasks.items():
            for key, prefix in (("affordance", "affordance."), ("tool", "tool.")):
                name = spec.get(key) if isinstance(spec, dict) else None
                if name is None:
                    rep.add(f"sub-task {label!r} names no {key}", ep, None, "subtasks", file)
                elif prefix + name not in feats:
                    rep.add(f"sub-task {label!r} uses {key} {name!r} but no field {prefix + name} exists",
                            ep, None, "subtasks", file)


def _check_videos(root: Path, row: dict, info: dict, video_keys: list[str], rep: _Report,
                  fps: float | None) -> None:
    """Each video of one episode exists and covers it (its timing only with a valid fps,
    whose fault is reported with info.json)."""
    from afford.data.video import count_frames

    ep = int(row["episode_index"])
    for key in video_keys:
        try:
            rel = info["video_path"].format(video_key=key, chunk_index=int(row[f"videos/{key}/chunk_index"]),
                                            file_index=int(row[f"videos/{key}/file_index"]))
        except (KeyError, TypeError, ValueError, IndexError, AttributeError) as exc:
            rep.add(f"cannot form the video path ({exc})", ep, None, key, INFO_PATH)
            continue
        path = (root / rel).resolve()
        if not path.is_relative_to(root.resolve()):
            rep.add(f"video path {rel} lies outside the dataset", ep, None, key, INFO_PATH)
            continue
        if not path.exists():
            rep.add(f"video {rel} is missing", ep, None, key)
            continue
        try:
            n = count_frames(path)
        except Exception as exc:
            rep.add(f"cannot read the video ({exc})", ep, None, key, rel)
            continue
        try:
            start = float(row[f"videos/{key}/from_timestamp"])
            end = float(row[f"videos/{key}/to_timestamp"])
        except (TypeError, ValueError):
            rep.add(f"from_timestamp..to_timestamp {row[f'videos/{key}/from_timestamp']!r}.."
                    f"{row[f'videos/{key}/to_timestamp']!r} is not a pair of numbers", ep, None,
                    f"videos/{key}/from_timestamp", row["_file"])
            continue
        if fps is None:
            continue
        need = int(round(start * fps)) + int(row["length"])
        for column, message in video_span_problems(start, end, int(row["length"]), fps):
            rep.add(message, ep, None, f"videos/{key}/{column}", row["_file"])
        if n < need:
            rep.add(f"video has {n} frames; the episode needs frames {int(round(start * fps))}..{need - 1}",
                    ep, None, key, rel)


def check_dataset(root, max_per_kind: int = 5) -> list[Problem]:
    """Every problem found in the dataset at ``root`` (empty list: it is valid)."""
    root = Path(root)
    rep = _Report(max_per_kind)
    if not root.is_dir():
        return [Problem(f"{root} is not a directory")]
    info = _read_json(root, INFO_PATH, rep)
    if info is None:
        return rep.problems
    afford_meta = _read_json(root, AFFORD_PATH, rep, required=False)
    if afford_meta is None and info.get("format") == FORMAT_NAME:
        rep.add(f"afford's format {info.get('format_version', 1)}, not LeRobot's layout: convert it with "
                f"`afford dataset upgrade {root}`", file=INFO_PATH)
        return rep.problems
    if afford_meta is not None:
        if afford_meta.get("format") != FORMAT_NAME:
            rep.add(f"format is {afford_meta.get('format')!r}, expected {FORMAT_NAME!r}", file=AFFORD_PATH)
            return rep.problems
        if afford_meta.get("format_version") != FORMAT_VERSION:
            rep.add(f"format_version is {afford_meta.get('format_version')!r}, this afford reads {FORMAT_VERSION}",
                    file=AFFORD_PATH)
    feats = _check_info(info, rep)
    if feats is None:
        return rep.problems
    if afford_meta is not None:
        for name in BASE_FEATURES:
            if name not in feats:
                rep.add("feature schema lacks this afford field", field=name, file=INFO_PATH)
    video_keys = [k for k, v in feats.items() if v["dtype"] == "video"]
    tasks = _read_tasks(root, rep)
    rows = _read_episode_rows(root, video_keys, afford_meta is not None, rep)
    _check_stats(root, feats, rep)
    if rows is None:
        return rep.problems
    for name, want in (("total_episodes", len(rows)), ("total_frames", sum(int(r["length"] or 0) for r in rows)),
                       ("total_tasks", None if tasks is None else len(tasks))):
        if want is not None and name in info and info[name] != want:
            rep.add(f"is {info[name]}, but the dataset holds {want}", field=name, file=INFO_PATH)
    if tasks is not None:
        for r in rows:
            unknown = [t for t in (r.get("tasks") or []) if t not in tasks]
            if unknown:
                rep.add(f"tasks {unknown} are not in {TASKS_PATH}", r["episode_index"], None, "tasks", r["_file"])
    columns = [k for k, v in feats.items() if v["dtype"] not in ("video",)]
    fps = info.get("fps")
    fps = float(fps) if isinstance(fps, (int, float)) and not isinstance(fps, bool) and np.isfinite(fps) \
        and fps > 0 else None
    by_file: dict[int, list[dict]] = {}
    for r in rows:
        by_file.setdefault(file_number(r["data/chunk_index"], r["data/file_index"]), []).append(r)
    template = info.get("data_path", "")
    if afford_meta is not None and template != DATA_PATH:  # afford reads the fixed layout, so check that
        rep.add(f"is {template!r}, but afford reads its data from {DATA_PATH!r}", field="data_path", file=INFO_PATH)
        template = DATA_PATH
    for n, eps in sorted(by_file.items()):
        try:
            rel = template.format(chunk_index=n // int(info.get("chunks_size") or 1000),
                                  file_index=n % int(info.get("chunks_size") or 1000))
        except (KeyError, ValueError, IndexError, TypeError, AttributeError) as exc:
            rep.add(f"cannot form data file paths ({exc})", field="data_path", file=INFO_PATH)
            break
        path = root / rel
        if not path.resolve().is_relative_to(root.resolve()):
            rep.add(f"data file {rel} lies outside the dataset", field="data_path", file=INFO_PATH)
            continue
        if not path.exists():
            for r in eps:
                rep.add(f"data file {rel} is missing", r["episode_index"])
            continue
        try:
            table = pq.read_table(path)
        except Exception as exc:
            for r in eps:
                rep.add(f"cannot read data file {rel} (truncated or corrupt?): {exc}", r["episode_index"])
            continue
        names = set(table.column_names)
        for name in columns:
            if name not in names:
                rep.add("missing field (declared in meta/info.json features)", None, None, name, rel)
        for name in sorted(names - set(columns)):
            rep.add("unexpected field (not in meta/info.json features)", None, None, name, rel)
        if "episode_index" not in names:
            continue
        ep_col = table.column("episode_index").to_numpy()
        listed = {int(r["episode_index"]) for r in eps}
        for extra in sorted(set(ep_col.tolist()) - listed):
            rep.add("rows of an episode not listed in the episode table (an interrupted recording; "
                    "`afford collect` adopts it on resume)", int(extra), None, None, rel)
        for r in eps:
            part = table.filter(pa.array(ep_col == int(r["episode_index"])))
            _check_rows(part, r, feats, None if tasks is None else len(tasks), afford_meta, rep, rel, fps)
            _check_videos(root, r, info, video_keys, rep, fps)
    for path in sorted((root / "data").glob("*/*.parquet")):
        try:
            chunk = int(path.parent.name.split("-")[1])
            n = file_number(chunk, int(path.stem.split("-")[1]))
        except (IndexError, ValueError):
            rep.add("unexpected file (not chunk-XXX/file-XXX.parquet)", file=str(path.relative_to(root)))
            continue
        if n not in by_file:
            try:
                embedded = json.loads(pq.read_schema(path).metadata[EPISODES_META_KEY])
                what = f"episodes {[e['episode_index'] for e in embedded]}"
            except Exception:
                what = "rows"
            rep.add(f"data file with {what} that the episode table does not list (an interrupted recording; "
                    "`afford collect` adopts it on resume)", file=str(path.relative_to(root)))
    return rep.problems
