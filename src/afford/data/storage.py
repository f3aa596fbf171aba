"""Episodes on disk: a LeRobot-v3-like layout of Parquet files plus JSON metadata.

::

    DIR/
      meta/info.json                              fps, feature schema, counts
      meta/episodes/chunk-000/file-000.parquet    one row of metadata per episode
      meta/collect.json                           (afford collect) attempted seeds
      data/chunk-000/file-000.parquet             step rows of episode 0
      data/chunk-000/file-001.parquet             step rows of episode 1 ...

One data file per episode (``chunk = index // 1000``, ``file = index % 1000``)
so that each episode lands atomically: it is written to a temporary file,
fsynced and ``os.replace``d into place, and only then is the metadata (also
rewritten atomically) updated. Each data file also carries its episode's
metadata in the Parquet schema metadata, so an episode whose data landed but
whose metadata update was interrupted is adopted on the next open.

Poses are stored as row-major flattened 4x4 float64 (fixed-size lists of 16);
plain pandas (``pd.read_parquet(DIR / "data")``) and Hugging Face ``datasets``
(``load_dataset("parquet", data_files=...)``) both read the step rows.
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
import pyarrow.parquet as pq

from afford.data.episode import Episode
from afford.data.video import VIDEO_PATH, read_video, write_video

FORMAT_NAME = "afford-episodes"
FORMAT_VERSION = 1
CHUNK_SIZE = 1000
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
EPISODES_PATH = "meta/episodes/chunk-000/file-000.parquet"
INFO_PATH = "meta/info.json"
EPISODE_META_KEY = b"afford.episode"

# Columns every step row has; tool/affordance/q/X_WB columns are described per dataset.
BASE_FEATURES = {
    "index": {"dtype": "int64", "shape": [1], "description": "global step index"},
    "episode_index": {"dtype": "int64", "shape": [1], "description": "episode of the row"},
    "frame_index": {"dtype": "int64", "shape": [1], "description": "step within the episode, from 0"},
    "timestamp": {"dtype": "float64", "shape": [1], "description": "seconds since episode start"},
    "subtask": {"dtype": "string", "shape": [1], "description": "sub-task label of the step"},
    "X_WE": {"dtype": "float64", "shape": [4, 4], "role": "observation", "description": "end-effector pose in world, row-major"},
    "gripper": {"dtype": "float64", "shape": [1], "role": "observation", "description": "gripper state"},
    "X_WE_target": {"dtype": "float64", "shape": [4, 4], "role": "action", "description": "commanded end-effector target in world, row-major"},
    "gripper_cmd": {"dtype": "float64", "shape": [1], "role": "action", "description": "gripper command"},
}


def data_relpath(index: int) -> str:
    return DATA_PATH.format(chunk_index=index // CHUNK_SIZE, file_index=index % CHUNK_SIZE)


SAFE_KEY = re.compile(r"[A-Za-z0-9_][A-Za-z0-9._-]{0,99}")


def video_relpath(key: str, index: int) -> str:
    # The key comes from info.json: a '/' or '..' in it must not lead outside the dataset.
    if not isinstance(key, str) or not SAFE_KEY.fullmatch(key) or ".." in key:
        raise ValueError(f"video feature key {key!r} is not a safe file name (letters, digits, '._-')")
    return VIDEO_PATH.format(video_key=key, chunk_index=index // CHUNK_SIZE, file_index=index % CHUNK_SIZE)


def is_pose_feature(spec: dict) -> bool:
    return list(spec.get("shape", [])) == [4, 4]


def episode_features(ep: Episode) -> dict:
    """The feature schema (column -> dtype/shape) of an episode's step rows."""
    feats = {k: dict(v) for k, v in BASE_FEATURES.items()}
    if ep.q is not None:
        feats["q"] = {"dtype": "float64", "shape": [int(ep.q.shape[1])], "role": "observation", "description": "joint positions (rad)"}
    if ep.X_WB is not None:
        feats["X_WB"] = {"dtype": "float64", "shape": [4, 4], "role": "observation", "description": "robot base pose in world, row-major"}
    for name in sorted(ep.tools):
        feats[f"tool.{name}"] = {"dtype": "float64", "shape": [4, 4], "role": "observation", "description": f"tool frame {name!r} in world, row-major"}
    for name in sorted(ep.affordances):
        feats[f"affordance.{name}"] = {"dtype": "float64", "shape": [4, 4], "role": "observation", "description": f"affordance frame {name!r} in world, row-major"}
    for cam in sorted(ep.images):
        h, w = ep.images[cam].shape[1:3]
        feats[f"image.{cam}"] = {"dtype": "video", "shape": [int(h), int(w), 3], "role": "observation",
                                 "codec": "h264", "pix_fmt": "yuv444p", "path": VIDEO_PATH,
                                 "description": f"camera {cam!r}, one MP4 per episode, frame k = step k"}
    return feats


def _fixed_list(arr: np.ndarray, width: int) -> pa.Array:
    flat = np.ascontiguousarray(arr, dtype=np.float64).reshape(-1)
    return pa.FixedSizeListArray.from_arrays(pa.array(flat, type=pa.float64()), width)


def episode_table(ep: Episode, index: int, first_row: int) -> pa.Table:
    """Step rows of one episode as an Arrow table (episode metadata in the schema)."""
    T = ep.length
    cols: dict[str, pa.Array] = {
        "index": pa.array(np.arange(first_row, first_row + T, dtype=np.int64)),
        "episode_index": pa.array(np.full(T, index, dtype=np.int64)),
        "frame_index": pa.array(np.arange(T, dtype=np.int64)),
        "timestamp": pa.array(np.asarray(ep.timestamp, dtype=np.float64)),
        "subtask": pa.array([str(s) for s in ep.subtask], type=pa.string()),
        "X_WE": _fixed_list(ep.X_WE, 16),
        "gripper": pa.array(np.asarray(ep.gripper, dtype=np.float64)),
        "X_WE_target": _fixed_list(ep.X_WE_target, 16),
        "gripper_cmd": pa.array(np.asarray(ep.gripper_cmd, dtype=np.float64)),
    }
    if ep.q is not None:
        cols["q"] = _fixed_list(ep.q, ep.q.shape[1])
    if ep.X_WB is not None:
        cols["X_WB"] = _fixed_list(ep.X_WB, 16)
    for name in sorted(ep.tools):
        cols[f"tool.{name}"] = _fixed_list(ep.tools[name], 16)
    for name in sorted(ep.affordances):
        cols[f"affordance.{name}"] = _fixed_list(ep.affordances[name], 16)
    meta = dict(ep.meta(), episode_index=index, length=T)
    table = pa.table(cols)
    return table.replace_schema_metadata({EPISODE_META_KEY: json.dumps(meta).encode()})


def _fsync_file(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _atomic_write_bytes(path: Path, data: bytes) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _atomic_write_table(path: Path, table: pa.Table) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    pq.write_table(table, tmp, compression="zstd")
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


def episode_from_table(table: pa.Table, meta: dict | None = None) -> Episode:
    """Rebuild an ``Episode`` from its step rows (and metadata, else the embedded copy)."""
    if meta is None:
        raw = (table.schema.metadata or {}).get(EPISODE_META_KEY)
        if raw is None:
            raise ValueError("data file carries no episode metadata")
        meta = json.loads(raw)
    names = table.column_names
    for req in BASE_FEATURES:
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
        tasks=list(meta.get("tasks", [])),
        outcome=meta.get("outcome", ""),
        success=bool(meta.get("success", False)),
        layout=meta.get("layout", ""),
        seed=meta.get("seed"),
        extra=meta.get("extra", {}),
        index=meta.get("episode_index"),
    )


# Columns of meta/episodes/...parquet (LeRobot v3 names where one exists).
_EPISODE_META_COLUMNS = (
    "episode_index", "length", "tasks", "subtasks", "outcome", "success", "layout", "seed",
    "fps", "duration_s", "data/chunk_index", "data/file_index", "dataset_from_index",
    "dataset_to_index", "extra",
)


def _episodes_table(rows: list[dict]) -> pa.Table:
    cols = {c: [] for c in _EPISODE_META_COLUMNS}
    for r in rows:
        for c in _EPISODE_META_COLUMNS:
            v = r.get(c)
            if c in ("subtasks", "extra"):
                v = json.dumps(v or {}, sort_keys=True)
            cols[c].append(v)
    schema = pa.schema([
        ("episode_index", pa.int64()), ("length", pa.int64()), ("tasks", pa.list_(pa.string())),
        ("subtasks", pa.string()), ("outcome", pa.string()), ("success", pa.bool_()),
        ("layout", pa.string()), ("seed", pa.int64()), ("fps", pa.float64()),
        ("duration_s", pa.float64()), ("data/chunk_index", pa.int64()),
        ("data/file_index", pa.int64()), ("dataset_from_index", pa.int64()),
        ("dataset_to_index", pa.int64()), ("extra", pa.string()),
    ])
    return pa.table(cols, schema=schema)


def read_episodes_meta(root) -> list[dict]:
    """Per-episode metadata rows (``subtasks``/``extra`` decoded), sorted by index."""
    path = Path(root) / EPISODES_PATH
    if not path.exists():
        return []
    rows = pq.read_table(path).to_pylist()
    for r in rows:
        r["subtasks"] = json.loads(r["subtasks"] or "{}")
        r["extra"] = json.loads(r["extra"] or "{}")
    return sorted(rows, key=lambda r: r["episode_index"])


def read_info(root) -> dict:
    path = Path(root) / INFO_PATH
    if not path.exists():
        raise ValueError(f"{root}: not a dataset (missing {INFO_PATH})")
    try:
        info = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: invalid JSON ({exc})") from exc
    if not isinstance(info, dict):
        raise ValueError(f"{path}: must be a JSON object, got {type(info).__name__}")
    return info


class DatasetWriter:
    """Appends episodes to a dataset directory (creating it), one atomic file each.

    Holds an exclusive ``flock`` on ``meta/.lock`` while open, so two recorders
    cannot interleave; the lock dies with the process, so a killed recording
    never blocks the next one. Use as a context manager.
    """

    def __init__(self, root, fps: float | None = None):
        self.root = Path(root)
        (self.root / "meta").mkdir(parents=True, exist_ok=True)
        self._lock = open(self.root / "meta" / ".lock", "w")  # noqa: SIM115 - held while open
        try:
            fcntl.flock(self._lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError as exc:
            self._lock.close()
            raise ValueError(f"{self.root} is being written by another process") from exc
        self.info = self._load_or_init_info(fps)
        self.episodes = read_episodes_meta(self.root)
        self._recover()
        if self.episodes and not (self.root / INFO_PATH).exists():
            self._rebuild_info()

    def _rebuild_info(self):
        """Episodes are listed but info.json is gone (a crash before it landed): rebuild it on
        disk from the first episode, so the dataset reads back as it was reported."""
        if any((self.root / "videos").glob("*")):
            raise ValueError(f"{self.root}: {INFO_PATH} is missing and the dataset has videos; "
                             "restore it from a backup or record into a new folder")
        ep = episode_from_table(pq.read_table(self.root / data_relpath(self.episodes[0]["episode_index"])))
        self.info["fps"] = float(ep.fps) if self.info["fps"] is None else self.info["fps"]
        self.info["features"] = episode_features(ep)
        self._write_meta()

    # -- setup ---------------------------------------------------------------------
    def _load_or_init_info(self, fps):
        path = self.root / INFO_PATH
        if path.exists():
            info = read_info(self.root)
            if info.get("format") != FORMAT_NAME:
                raise ValueError(f"{path}: format is {info.get('format')!r}, expected {FORMAT_NAME!r}")
            if fps is not None and abs(float(info["fps"]) - float(fps)) > 1e-9:
                raise ValueError(f"dataset fps is {info['fps']}, cannot append episodes at fps {fps}")
            return info
        return {
            "codebase_version": "v3.0",
            "format": FORMAT_NAME,
            "format_version": FORMAT_VERSION,
            "fps": None if fps is None else float(fps),
            "total_episodes": 0,
            "total_frames": 0,
            "chunks_size": CHUNK_SIZE,
            "data_path": DATA_PATH,
            "episodes_path": EPISODES_PATH,
            "pose_layout": "row-major flattened 4x4 homogeneous transform, float64",
            "features": None,
        }

    def _recover(self):
        """Drop temporary files of an interrupted write; adopt landed but unlisted episodes."""
        for pattern in ("data/chunk-*/*.tmp", "meta/**/*.tmp", "videos/*/chunk-*/*.tmp.mp4"):
            for tmp in list(self.root.glob(pattern)):
                tmp.unlink()
        listed = {r["episode_index"] for r in self.episodes}
        adopted = False
        for path in sorted((self.root / "data").glob("chunk-*/file-*.parquet")):
            try:
                chunk = int(path.parent.name.split("-")[1])
                index = chunk * CHUNK_SIZE + int(path.stem.split("-")[1])
            except (IndexError, ValueError):
                continue
            if index in listed:
                continue
            try:
                table = pq.read_table(path)
                ep = episode_from_table(table)
            except Exception as exc:  # a foreign or corrupt file: leave it for `dataset check`
                raise ValueError(
                    f"{path}: unlisted data file that cannot be read ({exc}); "
                    "run `afford dataset check` and remove it"
                ) from exc
            self.episodes.append(self._meta_row(ep, index, int(table.column("index")[0].as_py())))
            adopted = True
        if adopted:
            self.episodes.sort(key=lambda r: r["episode_index"])
            self._write_meta()

    # -- writing -------------------------------------------------------------------
    def _meta_row(self, ep: Episode, index: int, first_row: int) -> dict:
        return dict(
            ep.meta(),
            episode_index=index,
            length=ep.length,
            duration_s=ep.duration,
            **{"data/chunk_index": index // CHUNK_SIZE, "data/file_index": index % CHUNK_SIZE},
            dataset_from_index=first_row,
            dataset_to_index=first_row + ep.length,
        )

    def add_episode(self, ep: Episode) -> int:
        """Validate and store one episode; returns its index."""
        ep.validate()
        if self.info["fps"] is None:
            self.info["fps"] = float(ep.fps)
        elif abs(float(self.info["fps"]) - float(ep.fps)) > 1e-9:
            raise ValueError(f"episode fps {ep.fps} differs from the dataset's {self.info['fps']}")
        feats = episode_features(ep)
        if self.info["features"] is None:
            self.info["features"] = feats
        else:
            # Only what the rows hold matters (descriptions may change between versions).
            def key(f):
                return {k: (v["dtype"], list(v["shape"])) for k, v in f.items()}
            have, got = key(self.info["features"]), key(feats)
            if have != got:
                diff = sorted(set(have) ^ set(got)) or sorted(k for k in got if got[k] != have[k])
                raise ValueError(f"episode features differ from the dataset's: {diff}")
        index = self.episodes[-1]["episode_index"] + 1 if self.episodes else 0
        first_row = self.episodes[-1]["dataset_to_index"] if self.episodes else 0
        # Videos first: the episode only counts once its data file lands.
        for cam, frames in ep.images.items():
            write_video(self.root / video_relpath(f"image.{cam}", index), frames, ep.fps)
        _atomic_write_table(self.root / data_relpath(index), episode_table(ep, index, first_row))
        self.episodes.append(self._meta_row(ep, index, first_row))
        self._write_meta()
        ep.index = index
        return index

    def _write_meta(self):
        _atomic_write_table(self.root / EPISODES_PATH, _episodes_table(self.episodes))
        self.info["total_episodes"] = len(self.episodes)
        self.info["total_frames"] = int(sum(r["length"] for r in self.episodes))
        self.info["subtasks"] = _merge_subtasks(self.episodes)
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


def _merge_subtasks(rows: list[dict]) -> dict:
    out: dict = {}
    for r in rows:
        for k, v in r["subtasks"].items():
            out.setdefault(k, v)
    return out


class Dataset:
    """Read access to a dataset directory: metadata up front, episodes on demand."""

    def __init__(self, root):
        self.root = Path(root)
        self.info = read_info(self.root)
        if self.info.get("format") != FORMAT_NAME:
            raise ValueError(f"{self.root}: format is {self.info.get('format')!r}, expected {FORMAT_NAME!r}")
        self.episodes = read_episodes_meta(self.root)

    def __len__(self) -> int:
        return len(self.episodes)

    @property
    def fps(self) -> float:
        return float(self.info["fps"])

    def episode(self, i: int, images: bool = False) -> Episode:
        """Episode ``i`` (position in the sorted metadata) read from its data file.

        Camera frames are decoded only with ``images=True``.
        """
        row = self.episodes[i]
        path = self.root / data_relpath(row["episode_index"])
        try:
            table = pq.read_table(path)
        except Exception as exc:
            raise ValueError(f"episode {row['episode_index']}: cannot read {path} ({exc})") from exc
        ep = episode_from_table(table, row)
        ep.index = row["episode_index"]
        if images:
            for key, spec in (self.info.get("features") or {}).items():
                if spec.get("dtype") == "video":
                    ep.images[key[len("image."):]] = read_video(self.root / video_relpath(key, ep.index))
        return ep

    def __iter__(self):
        for i in range(len(self)):
            yield self.episode(i)


def write_episodes(root, episodes, fps: float | None = None) -> list[int]:
    """Convenience: append ``episodes`` to the dataset at ``root``."""
    with DatasetWriter(root, fps=fps) as w:
        return [w.add_episode(ep) for ep in episodes]
