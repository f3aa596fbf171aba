"""Episodes on disk as a LeRobot v3.0 dataset that ``LeRobotDataset`` opens as is.

::

    DIR/
      meta/info.json                             LeRobot's: fps, features, counts, path templates
      meta/tasks.parquet                         task string -> task_index (a sub-task's instruction)
      meta/stats.json                            per-feature min/max/mean/std/count/quantiles
      meta/episodes/chunk-000/file-000.parquet   one row per episode (LeRobot's columns + afford's)
      meta/afford.json                           afford's own: format version, representation, sub-task map
      meta/collect.json                          (afford collect) attempted seeds
      data/chunk-000/file-000.parquet            step rows of several episodes, packed as LeRobot does
      videos/observation.images.<cam>/chunk-000/file-000.mp4   one MP4 per camera and episode

Episodes are packed into data files until a file would pass
``data_files_size_in_mb`` (10 MB here, LeRobot's default is 100 MB: every append
rewrites the file being filled, so the limit bounds that cost), then a new file starts.
Each append still lands atomically: the file's old rows plus the new episode
are written to a temporary file, fsynced and ``os.replace``d, and only then is
the metadata (also rewritten atomically) updated. Every data file carries the
metadata of the episodes it holds in its Parquet schema metadata, so an episode
whose rows landed but whose metadata update was interrupted is adopted on the
next open; a crash mid-write leaves the previous file intact.

Raw poses stay float64 4x4 transforms flattened row-major (features of shape
``[16]`` whose ``names`` are ``POSE_NAMES``): lossless. Beside them every row has
``observation.state``, ``observation.environment_state`` (the affordance) and
``action`` (float32) in the layout of the dataset's representation (``oriented`` by
default: 19-D state, 9-D affordance, 11-D action, see ``encode_steps``), which is what
LeRobot policies train on; a row's task is its sub-task's instruction. afford's extras
(poses, ``subtask``, success, outcome) are extra features and episode columns,
which LeRobot carries along untouched.

Directories in afford's first layout (``format_version`` 1: one data file per
episode, poses declared ``[4, 4]``) are still read; ``afford dataset upgrade``
converts them.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import re
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from afford.data.episode import Episode
from afford.data.video import VIDEO_PATH, read_video, write_video

FORMAT_NAME = "afford-episodes"
FORMAT_VERSION = 2
CODEBASE_VERSION = "v3.0"
CHUNK_SIZE = 1000
DATA_FILES_SIZE_IN_MB = 10  # LeRobot's default is 100; each append rewrites the open file
VIDEO_FILES_SIZE_IN_MB = 200
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
EPISODES_PATH = "meta/episodes/chunk-000/file-000.parquet"
INFO_PATH = "meta/info.json"
TASKS_PATH = "meta/tasks.parquet"
STATS_PATH = "meta/stats.json"
AFFORD_PATH = "meta/afford.json"
EPISODE_META_KEY = b"afford.episode"  # format 1: one episode's metadata per data file
EPISODES_META_KEY = b"afford.episodes"  # format 2: the metadata of every episode in the file
DEFAULT_REPRESENTATION = "oriented"
STATE_KEY = "observation.state"
# What LeRobot's policies read as the object's state (``OBS_ENV_STATE``): its diffusion and
# ACT policies refuse a dataset with neither a camera nor this feature. Here: the sub-task's
# affordance seen from the reference frame, ``p_RA`` (3) and ``R_RA`` as 6D (6).
ENV_STATE_KEY = "observation.environment_state"
ENV_STATE_NAMES = [f"p_RA.{a}" for a in "xyz"] + [f"R_RA.6d.{i}" for i in range(6)]
ACTION_KEY = "action"
CAMERA_PREFIX = "observation.images."
LEGACY_CAMERA_PREFIX = "image."
POSE_NAMES = [f"r{i}c{j}" for i in range(4) for j in range(4)]
STAT_NAMES = ("min", "max", "mean", "std", "count", "q01", "q10", "q50", "q90", "q99")
_QUANTILES = {"q01": 0.01, "q10": 0.10, "q50": 0.50, "q90": 0.90, "q99": 0.99}


def _pose(description: str, role: str = "observation") -> dict:
    return {"dtype": "float64", "shape": [16], "names": list(POSE_NAMES), "role": role,
            "description": description + " (4x4, row-major)"}


# Columns every step row has; tool/affordance/q/X_WB/state/action columns are per dataset.
BASE_FEATURES = {
    "X_WE": _pose("end-effector pose in world"),
    "gripper": {"dtype": "float64", "shape": [1], "names": None, "role": "observation", "description": "gripper state"},
    "X_WE_target": _pose("commanded end-effector target in world", "action"),
    "gripper_cmd": {"dtype": "float64", "shape": [1], "names": None, "role": "action", "description": "gripper command"},
    "subtask": {"dtype": "string", "shape": [1], "names": None, "description": "sub-task label of the step"},
    "timestamp": {"dtype": "float64", "shape": [1], "names": None, "description": "seconds since episode start"},
    "frame_index": {"dtype": "int64", "shape": [1], "names": None, "description": "step within the episode, from 0"},
    "episode_index": {"dtype": "int64", "shape": [1], "names": None, "description": "episode of the row"},
    "index": {"dtype": "int64", "shape": [1], "names": None, "description": "global step index"},
    "task_index": {"dtype": "int64", "shape": [1], "names": None, "description": "row of meta/tasks.parquet"},
}


def data_relpath(n: int) -> str:
    """Path of the n-th data file (chunk ``n // 1000``, file ``n % 1000``)."""
    return DATA_PATH.format(chunk_index=n // CHUNK_SIZE, file_index=n % CHUNK_SIZE)


SAFE_KEY = re.compile(r"[A-Za-z0-9_][A-Za-z0-9._-]{0,99}")


def video_relpath(key: str, n: int) -> str:
    """Path of the n-th video file of feature ``key``."""
    # The key comes from info.json: a '/' or '..' in it must not lead outside the dataset.
    if not isinstance(key, str) or not SAFE_KEY.fullmatch(key) or ".." in key:
        raise ValueError(f"video feature key {key!r} is not a safe file name (letters, digits, '._-')")
    return VIDEO_PATH.format(video_key=key, chunk_index=n // CHUNK_SIZE, file_index=n % CHUNK_SIZE)


def file_number(chunk_index: int, file_index: int) -> int:
    return int(chunk_index) * CHUNK_SIZE + int(file_index)


def is_pose_feature(spec: dict) -> bool:
    """A 4x4 pose column: ``[16]`` with ``POSE_NAMES`` (format 2) or shape ``[4, 4]`` (format 1)."""
    if not isinstance(spec, dict):
        return False
    shape = list(spec.get("shape", []))
    return shape == [4, 4] or (shape == [16] and spec.get("names") == POSE_NAMES)


def camera_key(cam: str) -> str:
    return CAMERA_PREFIX + cam


def camera_name(key: str) -> str:
    for prefix in (CAMERA_PREFIX, LEGACY_CAMERA_PREFIX):
        if key.startswith(prefix):
            return key[len(prefix):]
    return key


def _vector_names(rep) -> tuple[list[str], list[str]]:
    six = [f"6d.{i}" for i in range(6)]
    state = rep.state_names
    action = [f"p_RE.{a}" for a in "xyz"] + [f"R_RE.{s}" for s in six] + ["gripper_cmd", "progress"]
    if len(state) != rep.state_dim or len(action) != rep.action_dim:  # a representation of another layout
        state = [f"state.{i}" for i in range(rep.state_dim)]
        action = [f"action.{i}" for i in range(rep.action_dim)]
    return state, action


def episode_features(ep: Episode, representation: str = DEFAULT_REPRESENTATION) -> dict:
    """The LeRobot feature schema (column -> dtype/shape/names) of an episode's rows."""
    from afford.frames import make_representation

    rep = make_representation(representation)
    state_names, action_names = _vector_names(rep)
    feats: dict = {
        STATE_KEY: {"dtype": "float32", "shape": [rep.state_dim], "names": state_names,
                    "description": f"{rep.name} representation: R is the sub-task's reference frame"},
        ACTION_KEY: {"dtype": "float32", "shape": [rep.action_dim], "names": action_names,
                     "description": f"{rep.name} representation of X_WE_target, gripper_cmd and progress"},
        ENV_STATE_KEY: {"dtype": "float32", "shape": [len(ENV_STATE_NAMES)], "names": list(ENV_STATE_NAMES),
                        "description": f"the sub-task's affordance in the {rep.name} reference frame R "
                                       "(what LeRobot's policies read as the environment's state)"},
    }
    feats.update({k: dict(v) for k, v in BASE_FEATURES.items()})
    if ep.q is not None:
        feats["q"] = {"dtype": "float64", "shape": [int(ep.q.shape[1])], "names": None,
                      "role": "observation", "description": "joint positions (rad)"}
    if ep.X_WB is not None:
        feats["X_WB"] = _pose("robot base pose in world")
    for name in sorted(ep.tools):
        feats[f"tool.{name}"] = _pose(f"tool frame {name!r} in world")
    for name in sorted(ep.affordances):
        feats[f"affordance.{name}"] = _pose(f"affordance frame {name!r} in world")
    for cam in sorted(ep.images):
        h, w = ep.images[cam].shape[1:3]
        feats[camera_key(cam)] = {
            "dtype": "video", "shape": [int(h), int(w), 3], "names": ["height", "width", "channels"],
            "info": {"video.height": int(h), "video.width": int(w), "video.codec": "h264",
                     "video.pix_fmt": "yuv444p", "video.is_depth_map": False,
                     "video.fps": _json_fps(ep.fps), "video.channels": 3, "has_audio": False},
            "description": f"camera {cam!r}, one MP4 per episode, frame k = step k",
        }
    return feats


def encode_steps(ep: Episode, representation: str = DEFAULT_REPRESENTATION,
                 environment: bool = False) -> tuple[np.ndarray, ...]:
    """Per-step ``observation.state`` (T, state_dim) and ``action`` (T, 11), float64, and
    with ``environment`` also ``observation.environment_state`` (T, 9): the affordance in
    the reference frame (``p_RA``, ``R_RA`` as 6D), as the state encodes it.

    As ``load_training_windows`` does, each sub-task segment is anchored at its
    first step and progress runs linearly from 0 to 1 over it; the action of step
    t is step t's target seen from the reference frame at t (a policy that
    predicts chunks takes the following rows' actions as they are).
    """
    from afford.frames import (
        invert_pose,
        make_representation,
        rot6d_from_matrix,
        seen_affordances,
        seen_tools,
    )

    rep = make_representation(representation)
    T = ep.length
    state = np.empty((T, rep.state_dim))
    action = np.empty((T, rep.action_dim))
    env = np.empty((T, len(ENV_STATE_NAMES)))
    for label, s, e in ep.segments():
        spec = ep.subtasks[label]
        X_WE = ep.X_WE[s:e]
        X_WT = seen_tools(ep.tools[spec["tool"]][s:e], X_WE, ep.gripper[s:e])
        X_WA = seen_affordances(ep.affordances[spec["affordance"]][s:e], X_WE, ep.gripper[s:e])
        try:
            anchor = rep.anchor(X_WA[0], X_WT[0, :3, 3])
        except ValueError as exc:
            raise ValueError(f"sub-task {label!r} at step {s}: cannot anchor the {rep.name} frame ({exc})") from exc
        progress = ep.progress(label, np.arange(e - s))
        state[s:e] = rep.encode_state(anchor, X_WT, ep.gripper[s:e], X_WA, X_WE)
        action[s:e] = rep.encode_actions(anchor, ep.X_WE_target[s:e, None], ep.gripper_cmd[s:e, None],
                                         progress[:, None], X_WA, X_WE)[:, 0]
        if environment:
            X_RA = invert_pose(rep.reference(anchor, X_WA, X_WE)) @ X_WA
            env[s:e] = np.concatenate([X_RA[:, :3, 3], rot6d_from_matrix(X_RA[:, :3, :3])], axis=-1)
    return (state, action, env) if environment else (state, action)


def task_text(ep: Episode, label: str) -> str:
    """LeRobot's task string of sub-task ``label``: its ``instruction`` (natural language, what a
    language-conditioned policy reads) where the episode's sub-task map gives one, else the label."""
    text = (ep.subtasks.get(str(label)) or {}).get("instruction")
    return str(text) if text else str(label)


def _fixed_list(arr: np.ndarray, width: int, dtype=np.float64) -> pa.Array:
    flat = np.ascontiguousarray(arr, dtype=dtype).reshape(-1)
    return pa.FixedSizeListArray.from_arrays(pa.array(flat), width)


def _json_fps(fps: float):
    return int(round(fps)) if abs(fps - round(fps)) < 1e-9 else float(fps)


def episode_columns(ep: Episode, index: int, first_row: int, task_index: dict[str, int],
                    representation: str = DEFAULT_REPRESENTATION) -> dict[str, pa.Array]:
    """Step rows of one episode as Arrow arrays, in the order of ``episode_features``;
    ``task_index`` maps a task string (:func:`task_text`) to its row of the task table."""
    T = ep.length
    text = {str(label): task_text(ep, label) for label in dict.fromkeys(ep.subtask)}
    state, action, env = encode_steps(ep, representation, environment=True)
    cols: dict[str, pa.Array] = {
        STATE_KEY: _fixed_list(state, state.shape[1], np.float32),
        ACTION_KEY: _fixed_list(action, action.shape[1], np.float32),
        ENV_STATE_KEY: _fixed_list(env, env.shape[1], np.float32),
        "X_WE": _fixed_list(ep.X_WE, 16),
        "gripper": pa.array(np.asarray(ep.gripper, dtype=np.float64)),
        "X_WE_target": _fixed_list(ep.X_WE_target, 16),
        "gripper_cmd": pa.array(np.asarray(ep.gripper_cmd, dtype=np.float64)),
        "subtask": pa.array([str(s) for s in ep.subtask], type=pa.string()),
        "timestamp": pa.array(np.asarray(ep.timestamp, dtype=np.float64)),
        "frame_index": pa.array(np.arange(T, dtype=np.int64)),
        "episode_index": pa.array(np.full(T, index, dtype=np.int64)),
        "index": pa.array(np.arange(first_row, first_row + T, dtype=np.int64)),
        "task_index": pa.array(np.array([task_index[text[str(s)]] for s in ep.subtask], dtype=np.int64)),
    }
    if ep.q is not None:
        cols["q"] = _fixed_list(ep.q, ep.q.shape[1])
    if ep.X_WB is not None:
        cols["X_WB"] = _fixed_list(ep.X_WB, 16)
    for name in sorted(ep.tools):
        cols[f"tool.{name}"] = _fixed_list(ep.tools[name], 16)
    for name in sorted(ep.affordances):
        cols[f"affordance.{name}"] = _fixed_list(ep.affordances[name], 16)
    return cols


# -- statistics (LeRobot's meta/stats.json and stats/* episode columns) --------------
def array_stats(values: np.ndarray) -> dict[str, list]:
    """Stats over axis 0 of (T, ...) values, as LeRobot stores them."""
    v = np.asarray(values, dtype=np.float64)
    out = {"min": v.min(axis=0), "max": v.max(axis=0), "mean": v.mean(axis=0), "std": v.std(axis=0)}
    qs = np.quantile(v, list(_QUANTILES.values()), axis=0)
    out.update({k: qs[i] for i, k in enumerate(_QUANTILES)})
    res = {k: np.atleast_1d(x).tolist() for k, x in out.items()}
    res["count"] = [int(v.shape[0])]
    return res


def image_stats(frames: np.ndarray) -> dict[str, list]:
    """Per-channel stats of (T, H, W, 3) uint8 frames scaled to [0, 1], shape (3, 1, 1).

    Computed from each channel's 256-level histogram: the same numbers as ``array_stats``
    over every pixel (quantiles interpolated between order statistics as ``np.quantile``
    does), without sorting millions of values (a 1280x960 episode took seconds that way).
    """
    px = np.asarray(frames)
    if px.dtype != np.uint8:
        raise ValueError(f"frames must be uint8, got {px.dtype}")
    px = px.reshape(-1, 3)
    n = len(px)
    levels = np.arange(256) / 255.0
    res: dict[str, list] = {k: [] for k in ("min", "max", "mean", "std", *_QUANTILES)}
    for c in range(3):
        hist = np.bincount(px[:, c], minlength=256)
        cum = np.cumsum(hist)
        seen = np.flatnonzero(hist)
        mean = float(hist @ levels) / n
        values = {"min": levels[seen[0]], "max": levels[seen[-1]], "mean": mean,
                  "std": float(np.sqrt(hist @ (levels - mean) ** 2 / n))}
        for name, q in _QUANTILES.items():
            pos = (n - 1) * q
            lo = int(np.floor(pos))
            a, b = (levels[np.searchsorted(cum, k, side="right")] for k in (lo, min(lo + 1, n - 1)))
            values[name] = a + (b - a) * (pos - lo)
        for k, v in values.items():
            res[k].append([[float(v)]])
    res["count"] = [int(len(frames))]
    return res


def aggregate_stats(per_episode: list[dict]) -> dict:
    """Combine per-episode stats: exact min/max/mean/std/count, count-weighted quantiles."""
    out: dict = {}
    keys = dict.fromkeys(k for s in per_episode for k in s)
    for key in keys:
        items = [s[key] for s in per_episode if key in s]
        n = np.array([float(it["count"][0]) for it in items])
        w = (n / n.sum()).reshape((-1,) + (1,) * np.ndim(items[0]["mean"]))
        mean = np.stack([np.asarray(it["mean"]) for it in items])
        std = np.stack([np.asarray(it["std"]) for it in items])
        total = (w * mean).sum(axis=0)
        var = (w * (std**2 + (mean - total) ** 2)).sum(axis=0)
        agg = {"min": np.min([it["min"] for it in items], axis=0),
               "max": np.max([it["max"] for it in items], axis=0),
               "mean": total, "std": np.sqrt(np.maximum(var, 0.0))}
        for q in _QUANTILES:
            agg[q] = (w * np.stack([np.asarray(it[q]) for it in items])).sum(axis=0)
        out[key] = {k: np.asarray(v).tolist() for k, v in agg.items()}
        out[key]["count"] = [int(n.sum())]
    return out


def table_stats(table: pa.Table, features: dict) -> dict:
    """Stats of every numeric feature of the rows in ``table``."""
    out = {}
    for name, spec in features.items():
        if spec.get("dtype") in ("video", "image", "string") or name not in table.column_names:
            continue
        out[name] = array_stats(column_array(table, name, tuple(spec["shape"]) if spec["shape"] != [1] else ()))
    return out


_DICTIONARY_COLUMNS = ("subtask", "episode_index", "task_index")  # few distinct values per file


def _fsync_file(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _atomic_write_bytes(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _atomic_write_table(path: Path, table: pa.Table, **options) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    pq.write_table(table, tmp, compression="zstd", **options)
    _fsync_file(tmp)
    os.replace(tmp, path)


def column_array(table: pa.Table, name: str, shape: tuple[int, ...]) -> np.ndarray:
    """A column as float64 numpy ``(T, *shape)`` (fixed-size lists are flattened)."""
    col = table.column(name).combine_chunks()
    if pa.types.is_fixed_size_list(col.type) or pa.types.is_list(col.type):
        values = col.flatten().to_numpy(zero_copy_only=False).astype(np.float64, copy=False)
        width = int(np.prod(shape))
        if values.size != len(col) * width:
            raise ValueError(
                f"column {name!r} holds {values.size} values for {len(col)} steps; "
                f"expected {width} per step (shape {list(shape)})"
            )
        return values.reshape((len(col),) + tuple(shape))
    return col.to_numpy(zero_copy_only=False).astype(np.float64, copy=False)


def episode_from_table(table: pa.Table, meta: dict) -> Episode:
    """Rebuild an ``Episode`` from its step rows and its metadata row."""
    names = table.column_names
    for req in ("timestamp", "X_WE", "X_WE_target", "gripper", "gripper_cmd", "subtask"):
        if req not in names:
            raise ValueError(f"missing field {req!r}")
    q = None
    if "q" in names:
        width = table.schema.field("q").type.list_size
        q = column_array(table, "q", (width,))
    return Episode(
        timestamp=column_array(table, "timestamp", ()),
        X_WE=column_array(table, "X_WE", (4, 4)),
        X_WE_target=column_array(table, "X_WE_target", (4, 4)),
        gripper=column_array(table, "gripper", ()),
        gripper_cmd=column_array(table, "gripper_cmd", ()),
        tools={n[5:]: column_array(table, n, (4, 4)) for n in names if n.startswith("tool.")},
        affordances={
            n[11:]: column_array(table, n, (4, 4)) for n in names if n.startswith("affordance.")
        },
        subtask=np.asarray(table.column("subtask").to_pylist(), dtype=object),
        subtasks=meta["subtasks"],
        fps=float(meta["fps"]),
        q=q,
        X_WB=column_array(table, "X_WB", (4, 4)) if "X_WB" in names else None,
        tasks=list(meta["afford/tasks"] if meta.get("afford/tasks") is not None else meta.get("tasks") or []),
        outcome=meta.get("outcome", ""),
        success=bool(meta.get("success", False)),
        layout=meta.get("layout", ""),
        seed=meta.get("seed"),
        extra=meta.get("extra", {}),
        index=meta.get("episode_index"),
    )


# -- the episode table (meta/episodes) -------------------------------------------------
# LeRobot's columns, then afford's (sub-task map, outcome, success, layout, seed...).
_LEROBOT_EPISODE_COLUMNS = (
    "episode_index", "tasks", "length", "data/chunk_index", "data/file_index",
    "dataset_from_index", "dataset_to_index",
)
_AFFORD_EPISODE_COLUMNS = ("subtasks", "outcome", "success", "layout", "seed", "fps", "duration_s", "extra")
_INT_COLUMNS = {"episode_index", "length", "data/chunk_index", "data/file_index", "dataset_from_index",
                "dataset_to_index", "seed", "meta/episodes/chunk_index", "meta/episodes/file_index"}


def _episodes_table(rows: list[dict], video_keys: list[str]) -> pa.Table:
    fields: list[tuple[str, pa.DataType]] = []
    for c in _LEROBOT_EPISODE_COLUMNS:
        fields.append((c, pa.list_(pa.string()) if c == "tasks" else pa.int64()))
    for key in video_keys:
        fields += [(f"videos/{key}/chunk_index", pa.int64()), (f"videos/{key}/file_index", pa.int64()),
                   (f"videos/{key}/from_timestamp", pa.float64()), (f"videos/{key}/to_timestamp", pa.float64())]
    stat_cols = sorted(dict.fromkeys(f"stats/{f}/{s}" for r in rows for f in r.get("stats", {}) for s in STAT_NAMES),
                       key=lambda c: (c.rsplit("/", 1)[0], STAT_NAMES.index(c.rsplit("/", 1)[1])))
    fields += [("meta/episodes/chunk_index", pa.int64()), ("meta/episodes/file_index", pa.int64())]
    fields += [("afford/tasks", pa.list_(pa.string())), ("subtasks", pa.string()), ("outcome", pa.string()), ("success", pa.bool_()),
               ("layout", pa.string()), ("seed", pa.int64()), ("fps", pa.float64()),
               ("duration_s", pa.float64()), ("extra", pa.string())]
    cols: dict[str, list] = {name: [] for name, _ in fields}
    stats_vals: dict[str, list] = {c: [] for c in stat_cols}
    for r in rows:
        for name, _ in fields:
            v = r.get(name, 0 if name.startswith("meta/episodes/") else None)
            if name in ("subtasks", "extra"):
                v = json.dumps(v or {}, sort_keys=True)
            cols[name].append(v)
        for c in stat_cols:
            feat, stat = c[len("stats/"):].rsplit("/", 1)
            stats_vals[c].append(r.get("stats", {}).get(feat, {}).get(stat))
    arrays = [pa.array(cols[name], type=t) for name, t in fields]
    names = [name for name, _ in fields]
    for c in stat_cols:
        arrays.append(pa.array(stats_vals[c]))
        names.append(c)
    return pa.Table.from_arrays(arrays, names=names)


def _decode_episode_rows(rows: list[dict]) -> list[dict]:
    for r in rows:
        for k in ("subtasks", "extra"):
            v = r.get(k)
            r[k] = json.loads(v) if isinstance(v, str) and v else (v if isinstance(v, dict) else {})
        stats = {}
        for c in [c for c in r if c.startswith("stats/")]:
            feat, stat = c[len("stats/"):].rsplit("/", 1)
            if r[c] is not None:
                stats.setdefault(feat, {})[stat] = r[c]
            del r[c]
        r["stats"] = stats
    return sorted(rows, key=lambda r: r["episode_index"])


def read_episodes_meta(root) -> list[dict]:
    """Per-episode metadata rows (``subtasks``/``extra`` decoded, ``stats`` nested), sorted."""
    path = Path(root) / EPISODES_PATH
    if not path.exists():
        return []
    return _decode_episode_rows(pq.read_table(path).to_pylist())


def read_info(root) -> dict:
    path = Path(root) / INFO_PATH
    if not path.exists():
        raise ValueError(f"{root}: not a dataset (missing {INFO_PATH})")
    try:
        info = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as exc:
        raise ValueError(f"{path}: invalid JSON ({exc or 'nested too deep'})") from None
    except OSError as exc:  # a directory, unreadable
        raise ValueError(f"{path}: cannot read it ({exc.strerror or exc})") from None
    if not isinstance(info, dict):
        raise ValueError(f"{path}: must be a JSON object, got {type(info).__name__}")
    return info


def read_afford_meta(root, info: dict | None = None) -> dict:
    """afford's metadata of a dataset (``format_version`` 1 kept it inside info.json).

    Raises ``ValueError`` for a directory that is not an afford dataset (a plain
    LeRobot dataset, say), naming what to do.
    """
    root = Path(root)
    info = read_info(root) if info is None else info
    path = root / AFFORD_PATH
    if path.exists():
        try:
            meta = json.loads(path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as exc:
            raise ValueError(f"{path}: invalid JSON ({exc or 'nested too deep'})") from None
        if not isinstance(meta, dict) or meta.get("format") != FORMAT_NAME:
            raise ValueError(f"{path}: format is {meta.get('format') if isinstance(meta, dict) else meta!r}, "
                             f"expected {FORMAT_NAME!r}")
        return meta
    if info.get("format") == FORMAT_NAME:  # format 1
        return {"format": FORMAT_NAME, "format_version": int(info.get("format_version", 1)),
                "subtasks": info.get("subtasks", {})}
    if info.get("codebase_version", "").startswith("v3"):
        raise ValueError(f"{root}: a LeRobot {info['codebase_version']} dataset, not an afford one "
                         f"(no {AFFORD_PATH}); bring it in with `afford dataset import {root} --out DIR --map ...` (docs/data.md)")
    raise ValueError(f"{root}: format is {info.get('format')!r}, expected {FORMAT_NAME!r}")


def _legacy_error(root: Path) -> ValueError:
    return ValueError(f"{root} is in afford's format 1 (one file per episode, not LeRobot's layout); "
                      f"convert it with `afford dataset upgrade {root}`")


class DatasetWriter:
    """Appends episodes to a dataset directory (creating it), each append atomic.

    Holds an exclusive ``flock`` on ``meta/.lock`` while open, so two recorders
    cannot interleave; the lock dies with the process, so a killed recording
    never blocks the next one. Use as a context manager.

    ``representation`` names the frames of ``observation.state``/``action`` of a
    new dataset (an existing one keeps its own). ``data_files_size_in_mb`` is
    LeRobot's packing limit.
    """

    def __init__(self, root, fps: float | None = None, representation: str | None = None,
                 data_files_size_in_mb: float | None = None, robot_type: str | None = None):
        self.root = Path(root)
        self._written: dict = {}  # what _write_meta last wrote of the files that rarely change
        self._open_file = None  # (n, rows, their metadata) of the data file this writer last wrote
        (self.root / "meta").mkdir(parents=True, exist_ok=True)
        self._lock = open(self.root / "meta" / ".lock", "w")  # noqa: SIM115 - held while open
        try:
            fcntl.flock(self._lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError as exc:
            self._lock.close()
            raise ValueError(f"{self.root} is being written by another process") from exc
        try:
            self._load_or_init(fps, representation, data_files_size_in_mb, robot_type)
            self.episodes = read_episodes_meta(self.root)
            if self.info["features"] is None and (self.episodes or any((self.root / "data").glob("*/*.parquet"))):
                self._rebuild_features()
            self._recover()
        except BaseException:
            self.close()
            raise

    # -- setup ---------------------------------------------------------------------
    def _load_or_init(self, fps, representation, size_mb, robot_type):
        path = self.root / INFO_PATH
        if path.exists():
            info = read_info(self.root)
            afford = read_afford_meta(self.root, info)
            if int(afford.get("format_version", 1)) < FORMAT_VERSION:
                raise _legacy_error(self.root)
            if fps is not None and info.get("fps") is not None and abs(float(info["fps"]) - float(fps)) > 1e-9:
                raise ValueError(f"dataset fps is {info['fps']}, cannot append episodes at fps {fps}")
            if representation is not None and representation != afford.get("representation"):
                raise ValueError(f"the dataset's observation.state/action use the {afford.get('representation')!r} "
                                 f"representation, not {representation!r}")
            self.info, self.afford = info, afford
            return
        from afford.frames import make_representation

        rep = make_representation(representation or DEFAULT_REPRESENTATION)
        self.info = {
            "codebase_version": CODEBASE_VERSION,
            "fps": None if fps is None else _json_fps(float(fps)),
            "features": None,
            "total_episodes": 0,
            "total_frames": 0,
            "total_tasks": 0,
            "chunks_size": CHUNK_SIZE,
            "data_files_size_in_mb": size_mb or DATA_FILES_SIZE_IN_MB,
            "video_files_size_in_mb": VIDEO_FILES_SIZE_IN_MB,
            "data_path": DATA_PATH,
            "video_path": VIDEO_PATH,
            "robot_type": robot_type,
            "splits": {},
        }
        self.afford = {
            "format": FORMAT_NAME,
            "format_version": FORMAT_VERSION,
            "representation": rep.name,
            "pose_layout": "features with names r0c0..r3c3: a 4x4 homogeneous transform, row-major, float64",
            "subtasks": {},
        }

    @property
    def video_keys(self) -> list[str]:
        return [k for k, v in (self.info.get("features") or {}).items() if v.get("dtype") == "video"]

    def _rebuild_features(self):
        """info.json is gone but episodes landed (a crash before it did): rebuild the schema from
        the first data file so the dataset reads back as the recorder reported it."""
        paths = sorted((self.root / "data").glob("chunk-*/file-*.parquet"))
        table = pq.read_table(paths[0])
        first = json.loads(table.schema.metadata[EPISODES_META_KEY])[0]
        rows = table.filter(pc.equal(table.column("episode_index"), first["episode_index"]))
        ep = episode_from_table(rows, first)
        for key in sorted(p.name for p in (self.root / "videos").glob("*") if p.is_dir()):
            n = file_number(first[f"videos/{key}/chunk_index"], first[f"videos/{key}/file_index"])
            ep.images[camera_name(key)] = read_video(self.root / video_relpath(key, n))
        if self.info["fps"] is None:
            self.info["fps"] = _json_fps(float(ep.fps))
        if (self.root / AFFORD_PATH).exists():  # written just before info.json: keep its representation
            self.afford["representation"] = read_afford_meta(self.root, {})["representation"]
        self.info["features"] = episode_features(ep, self.afford["representation"])
        self.info["total_episodes"] = -1  # force the metadata rewrite in _recover

    def _recover(self):
        """Drop temporary files of an interrupted write; adopt landed but unlisted episodes."""
        for pattern in ("data/chunk-*/*.tmp", "meta/**/*.tmp", "meta/*.tmp", "videos/*/chunk-*/*.tmp.mp4"):
            for tmp in list(self.root.glob(pattern)):
                tmp.unlink()
        listed = {r["episode_index"] for r in self.episodes}
        adopted = False
        for path in sorted((self.root / "data").glob("chunk-*/file-*.parquet")):
            try:
                embedded = json.loads(pq.read_schema(path).metadata[EPISODES_META_KEY])
            except Exception as exc:  # a foreign or corrupt file: leave it for `dataset check`
                raise ValueError(
                    f"{path}: data file whose episode metadata cannot be read ({exc}); "
                    "run `afford dataset check` and remove it"
                ) from exc
            for row in embedded:
                if row["episode_index"] not in listed:
                    self.episodes.append(self._with_stats(row, path))
                    listed.add(row["episode_index"])
                    adopted = True
        if adopted:
            self.episodes.sort(key=lambda r: r["episode_index"])
        if adopted or self.info.get("total_episodes") != len(self.episodes):
            self._write_meta()

    def _with_stats(self, row: dict, path: Path) -> dict:
        """An adopted episode's metadata row with its statistics recomputed from its rows."""
        table = pq.read_table(path)
        part = table.filter(pc.equal(table.column("episode_index"), row["episode_index"]))
        row = dict(row, stats=table_stats(part, self.info["features"]))
        for key in self.video_keys:
            n = file_number(row[f"videos/{key}/chunk_index"], row[f"videos/{key}/file_index"])
            row["stats"][key] = image_stats(read_video(self.root / video_relpath(key, n)))
        return row

    # -- writing -------------------------------------------------------------------
    def _tasks(self) -> list[str]:
        """Task strings in order of first use (a sub-task's instruction, or its label)."""
        return list(dict.fromkeys(t for r in self.episodes for t in r["tasks"]))

    def add_episode(self, ep: Episode, video_files: dict[str, Path] | None = None) -> int:
        """Validate and store one episode; returns its index.

        ``video_files`` (camera -> MP4 with one frame per step) are copied as they
        are instead of encoding ``ep.images`` again (``afford dataset upgrade``);
        their frames are decoded only for the image statistics.
        """
        ep.validate()
        video_files = dict(video_files or {})
        if video_files:
            ep.images = {**ep.images, **{c: read_video(Path(p)) for c, p in video_files.items()
                                         if c not in ep.images}}
        if self.info["fps"] is None:
            self.info["fps"] = _json_fps(float(ep.fps))
        elif abs(float(self.info["fps"]) - float(ep.fps)) > 1e-9:
            raise ValueError(f"episode fps {ep.fps} differs from the dataset's {self.info['fps']}")
        feats = episode_features(ep, self.afford["representation"])
        if self.info["features"] is None:
            self.info["features"] = feats
        else:
            # Only what the rows hold matters (descriptions may change between versions).
            def key(f):
                return {k: (v["dtype"], list(v["shape"])) for k, v in f.items()}
            have, got = key(self.info["features"]), key(feats)
            if ENV_STATE_KEY not in have:  # a dataset written before it existed keeps its columns
                got.pop(ENV_STATE_KEY, None)
            if have != got:
                diff = sorted(set(have) ^ set(got)) or sorted(k for k in got if got[k] != have[k])
                raise ValueError(f"episode features differ from the dataset's: {diff}")
        index = self.episodes[-1]["episode_index"] + 1 if self.episodes else 0
        first_row = self.episodes[-1]["dataset_to_index"] if self.episodes else 0
        tasks = self._tasks()
        tasks += [t for t in dict.fromkeys(task_text(ep, s) for s in ep.subtask) if t not in tasks]
        cols = episode_columns(ep, index, first_row, {t: i for i, t in enumerate(tasks)},
                               self.afford["representation"])
        order = [k for k in self.info["features"] if k in cols]
        new = pa.table({k: cols[k] for k in order})
        row = self._meta_row(ep, index, first_row)
        row["stats"] = table_stats(new, self.info["features"])
        # Videos first (one file per episode and camera): the episode only counts once its rows land.
        for cam, frames in ep.images.items():
            key = camera_key(cam)
            dst = self.root / video_relpath(key, index)
            if cam in video_files:
                _copy_atomic(Path(video_files[cam]), dst)
            else:
                write_video(dst, frames, ep.fps)
            row[f"videos/{key}/chunk_index"] = index // CHUNK_SIZE
            row[f"videos/{key}/file_index"] = index % CHUNK_SIZE
            row[f"videos/{key}/from_timestamp"] = 0.0
            row[f"videos/{key}/to_timestamp"] = float(ep.length / ep.fps)
            row["stats"][key] = image_stats(frames)
        n, old, old_rows = self._target_file(new)
        row["data/chunk_index"], row["data/file_index"] = n // CHUNK_SIZE, n % CHUNK_SIZE
        table = pa.concat_tables([old, new]) if old is not None else new
        # Stats stay out of the embedded copy (they are most of a row): adoption recomputes them.
        rows_in_file = old_rows + [{k: v for k, v in row.items() if k != "stats"}]
        embedded = json.dumps(rows_in_file).encode()
        # Dictionary encoding only where values repeat: tried on the float pose columns it
        # falls back to plain pages after building a dictionary of unique doubles, which made
        # the rewrite of a 10,000-row file 2-3x slower and the file 30% larger (docs/data.md).
        _atomic_write_table(self.root / data_relpath(n), table.replace_schema_metadata({EPISODES_META_KEY: embedded}),
                            use_dictionary=[c for c in _DICTIONARY_COLUMNS if c in table.column_names])
        # The next append to this file starts from these rows instead of reading the file back
        # (the lock keeps other writers out, so the file holds exactly them).
        self._open_file = (n, table.combine_chunks(), rows_in_file)
        self.episodes.append(row)
        self._write_meta()
        ep.index = index
        return index

    def _target_file(self, new: pa.Table) -> tuple[int, pa.Table | None, list[dict]]:
        """The data file the episode goes to, with the rows and metadata already in it."""
        if not self.episodes:
            return 0, None, []
        last = self.episodes[-1]
        n = file_number(last["data/chunk_index"], last["data/file_index"])
        path = self.root / data_relpath(n)
        limit = float(self.info.get("data_files_size_in_mb") or DATA_FILES_SIZE_IN_MB) * 1024 * 1024
        rows_in_file = sum(r["length"] for r in self.episodes
                           if file_number(r["data/chunk_index"], r["data/file_index"]) == n)
        size = path.stat().st_size
        if size + size / max(rows_in_file, 1) * new.num_rows > limit:  # as compressed as the file so far
            return n + 1, None, []
        if self._open_file is not None and self._open_file[0] == n:
            return self._open_file
        table = pq.read_table(path)
        rows = json.loads(table.schema.metadata[EPISODES_META_KEY])
        return n, table.replace_schema_metadata(None), rows

    def _meta_row(self, ep: Episode, index: int, first_row: int) -> dict:
        return dict(
            ep.meta(),
            tasks=list(dict.fromkeys(task_text(ep, s) for s in ep.subtask)),  # LeRobot's: the tasks of its rows
            **{"afford/tasks": list(ep.tasks)},  # afford's: the sub-tasks the episode was recorded for
            episode_index=index,
            length=ep.length,
            duration_s=ep.duration,
            dataset_from_index=first_row,
            dataset_to_index=first_row + ep.length,
            **{"meta/episodes/chunk_index": 0, "meta/episodes/file_index": 0},
        )

    def _episodes_arrow(self) -> pa.Table:
        """The episode table; appends the newest row to the last one written when it can."""
        cached = getattr(self, "_episodes_cache", None)
        table = None
        if cached is not None and cached.num_rows == len(self.episodes) - 1:
            row = _episodes_table(self.episodes[-1:], self.video_keys)
            if row.schema.equals(cached.schema):
                table = pa.concat_tables([cached, row])
        if table is None:
            table = _episodes_table(self.episodes, self.video_keys)
        # One chunk per column: a table of N appended rows has N chunks in each of its ~200
        # columns, and writing that took twice as long as writing it combined.
        table = table.combine_chunks()
        self._episodes_cache = table
        return table

    def _write_meta(self):
        # ~200 columns of short lists (the stats): dictionaries and column statistics only cost here.
        _atomic_write_table(self.root / EPISODES_PATH, self._episodes_arrow(),
                            use_dictionary=False, write_statistics=False)
        tasks = self._tasks()
        # tasks.parquet and afford.json rarely change between appends; this writer rewrites them
        # (each an fsync) only when their content differs from what it wrote last.
        written = self._written
        if written.get(TASKS_PATH) != tasks:
            _atomic_write_table(self.root / TASKS_PATH, pa.table({
                "task_index": pa.array(np.arange(len(tasks), dtype=np.int64)),
                "task": pa.array(tasks, type=pa.string())}).replace_schema_metadata(_pandas_index_meta()))
            written[TASKS_PATH] = list(tasks)
        _atomic_write_bytes(self.root / STATS_PATH, json.dumps(
            aggregate_stats([r["stats"] for r in self.episodes if r.get("stats")]), indent=1).encode())
        self.afford["subtasks"] = _merge_subtasks(self.episodes)
        afford = json.dumps(self.afford, indent=2).encode()
        if written.get(AFFORD_PATH) != afford:
            _atomic_write_bytes(self.root / AFFORD_PATH, afford)
            written[AFFORD_PATH] = afford
        self.info["total_episodes"] = len(self.episodes)
        self.info["total_frames"] = int(sum(r["length"] for r in self.episodes))
        self.info["total_tasks"] = len(tasks)
        self.info["splits"] = {"train": f"0:{len(self.episodes)}"}
        _atomic_write_bytes(self.root / INFO_PATH, json.dumps(self.info, indent=2).encode())

    def close(self):
        if not self._lock.closed:
            with contextlib.suppress(OSError):
                fcntl.flock(self._lock, fcntl.LOCK_UN)
            self._lock.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _pandas_index_meta() -> dict:
    """Schema metadata that makes pandas (and so LeRobot's ``load_tasks``) index tasks by string."""
    meta = {"index_columns": ["task"], "column_indexes": [], "columns": [
        {"name": "task_index", "field_name": "task_index", "pandas_type": "int64", "numpy_type": "int64", "metadata": None},
        {"name": "task", "field_name": "task", "pandas_type": "unicode", "numpy_type": "object", "metadata": None}],
        "pandas_version": "2.0.0"}
    return {b"pandas": json.dumps(meta).encode()}


def _copy_atomic(src: Path, dst: Path) -> None:
    _atomic_write_bytes(dst, src.read_bytes())


def _merge_subtasks(rows: list[dict]) -> dict:
    out: dict = {}
    for r in rows:
        for k, v in r["subtasks"].items():
            out.setdefault(k, v)
    return out


class Dataset:
    """Read access to a dataset directory: metadata up front, episodes on demand.

    ``info`` is meta/info.json, ``afford`` afford's metadata (meta/afford.json).
    Reads afford's format 1 as well (``format_version``).
    """

    def __init__(self, root):
        self.root = Path(root)
        self.info = read_info(self.root)
        self.afford = read_afford_meta(self.root, self.info)
        self.format_version = int(self.afford.get("format_version", 1))
        self.episodes = read_episodes_meta(self.root)  # format 1's table has the same core columns
        self._cached: tuple[int, pa.Table] | None = None

    def __len__(self) -> int:
        return len(self.episodes)

    @property
    def fps(self) -> float:
        fps = self.info.get("fps")
        if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not np.isfinite(fps) or fps <= 0:
            raise ValueError(f"{self.root / INFO_PATH}: fps must be a positive number, got {fps!r}")
        return float(fps)

    @property
    def subtasks(self) -> dict:
        return dict(self.afford.get("subtasks") or {})

    @property
    def video_keys(self) -> list[str]:
        return [k for k, v in (self.info.get("features") or {}).items()
                if isinstance(v, dict) and v.get("dtype") == "video"]

    def rows(self, i: int) -> pa.Table:
        """The step rows of episode ``i`` (position in the sorted metadata) as stored."""
        row = self.episodes[i]
        if self.format_version == 1:
            n = int(row["episode_index"])
        else:
            n = file_number(row["data/chunk_index"], row["data/file_index"])
        path = self.root / data_relpath(n)
        if self._cached is None or self._cached[0] != n:
            try:
                self._cached = (n, pq.read_table(path))
            except Exception as exc:
                raise ValueError(f"episode {row['episode_index']}: cannot read {path} ({exc})") from exc
        table = self._cached[1]
        if self.format_version == 1:
            return table
        mask = pc.equal(table.column("episode_index"), row["episode_index"])
        return table.filter(mask)

    def video_path(self, i: int, key: str) -> Path:
        row = self.episodes[i]
        if self.format_version == 1:
            return self.root / video_relpath(key, int(row["episode_index"]))
        return self.root / video_relpath(key, file_number(row[f"videos/{key}/chunk_index"],
                                                          row[f"videos/{key}/file_index"]))

    def episode(self, i: int, images: bool = False) -> Episode:
        """Episode ``i`` (position in the sorted metadata) read from its data file.

        Camera frames are decoded only with ``images=True``.
        """
        row = self.episodes[i]
        ep = episode_from_table(self.rows(i), row)
        ep.index = row["episode_index"]
        if images:
            ep.images = self.camera_frames(i, ep.length)
        return ep

    def camera_frames(self, i: int, length: int) -> dict[str, np.ndarray]:
        """Camera -> (length, H, W, 3) uint8: the decoded frames of episode ``i`` (position in the
        sorted metadata), ``length`` steps long."""
        row, out = self.episodes[i], {}
        for key in self.video_keys:
            frames = read_video(self.video_path(i, key))
            if self.format_version > 1:
                start = int(round(float(row[f"videos/{key}/from_timestamp"]) * self.fps))
                frames = frames[start:start + length]
            out[camera_name(key)] = frames
        return out

    def __iter__(self):
        for i in range(len(self)):
            yield self.episode(i)


def collect_log_problem(log) -> str | None:
    """Why ``log`` (parsed ``meta/collect.json``) is not a collect log, or None: an object
    whose ``attempts`` is a list of objects, each with a whole-number ``seed`` >= 0."""
    if not isinstance(log, dict):
        return f"must hold a JSON object, got {type(log).__name__}"
    attempts = log.get("attempts", [])
    if not isinstance(attempts, list):
        return f"attempts must be a list, got {type(attempts).__name__}"
    for i, a in enumerate(attempts):
        seed = a.get("seed") if isinstance(a, dict) else None
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            return f"attempt #{i + 1} must be an object with a whole-number seed >= 0, got {a!r}"[:200]
    return None


def write_episodes(root, episodes, fps: float | None = None) -> list[int]:
    """Convenience: append ``episodes`` to the dataset at ``root``."""
    with DatasetWriter(root, fps=fps) as w:
        return [w.add_episode(ep) for ep in episodes]
