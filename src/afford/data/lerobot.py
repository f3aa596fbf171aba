"""Conversions between afford's datasets and LeRobot's: upgrading afford's first
layout, and bringing a LeRobot v3.0 dataset (a local folder) into afford.

A LeRobot dataset knows nothing of affordance or tool frames, and names its
columns as its robot does, so importing takes a *mapping* from afford's streams
to LeRobot features, one ``TARGET=SOURCE`` each::

    ee=observation.state[0:7]          end-effector pose (required)
    ee_target=action[0:7]              commanded end-effector pose (required)
    gripper=observation.state[7]       gripper state (required)
    gripper_cmd=action[7]              gripper command (required)
    affordance.cup_handle=const:0.5,0.1,0.05,0,0,0,1      one pose for every step
    affordance.cup_handle=episodes:handle_poses.json      one pose per episode
    tool.spout=observation.spout_pose  a tool other than the end effector (``tool.ee`` is ``ee``)
    base=observation.base_pose         robot base, optional
    q=observation.state[0:7]           joint positions, optional

A source is a feature, one index of it (``f[7]``) or a slice (``f[0:7]``); a
pose of 7 values is ``x y z qx qy qz qw`` (``rotation="quat_wxyz"`` for scalar
first), of 6 values ``x y z`` plus a rotation vector (``rotation="rotvec"``) or
roll/pitch/yaw (``rotation="rpy"``, extrinsic xyz), of 16 values a row-major 4x4.
``const:`` takes 7 or 16 numbers; ``episodes:FILE.json`` maps each LeRobot
episode index to 7 or 16 numbers. LeRobot's per-frame task strings become
sub-task labels through ``task_labels`` (task string -> label); with a single
declared sub-task every frame gets it.
"""

from __future__ import annotations

import json
import os
import re
import shutil
from pathlib import Path

import numpy as np
import pyarrow.compute as pc
import pyarrow.parquet as pq
from scipy.spatial.transform import Rotation

from afford.data.episode import Episode
from afford.data.storage import (
    CAMERA_PREFIX,
    FORMAT_VERSION,
    TASKS_PATH,
    Dataset,
    DatasetWriter,
    camera_name,
    column_array,
    read_info,
)
from afford.data.video import read_video
from afford.frames import make_pose

ROTATIONS = ("quat_xyzw", "quat_wxyz", "rotvec", "rpy")
REQUIRED = ("ee", "ee_target", "gripper", "gripper_cmd")
_SOURCE = re.compile(r"^(?P<name>[^\[\]]+?)(\[(?P<a>-?\d+)?(?P<colon>:)?(?P<b>-?\d+)?\])?$")


# -- afford format 1 -> LeRobot v3.0 ---------------------------------------------------
def upgrade_dataset(src, out=None) -> Path:
    """Rewrite an afford format-1 dataset in LeRobot's layout, losslessly.

    Poses and every other stream are copied bit for bit, videos byte for byte.
    With ``out`` the result goes there; without, ``src`` is replaced and the
    original kept beside it as ``<src>.format1``. Returns the new directory.
    """
    src = Path(src)
    ds = Dataset(src)
    if ds.format_version >= FORMAT_VERSION:
        raise ValueError(f"{src} is already in format {ds.format_version} (LeRobot v3.0); nothing to upgrade")
    backup = src.with_name(src.name + ".format1")
    target = Path(out) if out is not None else src.with_name(src.name + ".upgrading")
    if out is None and backup.exists():
        raise ValueError(f"{backup} exists (an earlier upgrade?); move it away first")
    if target.exists():
        if out is not None:
            raise ValueError(f"{target} exists; give a new directory")
        shutil.rmtree(target)  # our own leftover of an interrupted upgrade
    with DatasetWriter(target, fps=ds.fps) as w:
        for i in range(len(ds)):
            ep = ds.episode(i)
            videos = {camera_name(k): ds.video_path(i, k) for k in ds.video_keys}
            w.add_episode(ep, video_files=videos)
    for extra in ("meta/collect.json",):
        if (src / extra).exists():
            shutil.copy2(src / extra, target / extra)
    if out is None:
        os.replace(src, backup)
        os.replace(target, src)
        return src
    return target


# -- LeRobot v3.0 -> afford ------------------------------------------------------------
def parse_mapping(items) -> dict[str, str]:
    """``["ee=observation.state[0:7]", ...]`` (or one JSON object string) -> mapping."""
    out: dict[str, str] = {}
    for item in items or []:
        if item.strip().startswith("{"):
            out.update(json.loads(item))
            continue
        target, sep, source = item.partition("=")
        if not (sep and target.strip() and source.strip()):
            raise ValueError(f"--map must look like TARGET=SOURCE (e.g. ee=observation.state[0:7]), got {item!r}")
        out[target.strip()] = source.strip()
    return out


def parse_task_labels(items) -> dict[str, str]:
    """``["pick up the cup=T1", ...]`` -> {task string: label} (the last ``=`` splits)."""
    out = {}
    for item in items or []:
        task, sep, label = item.rpartition("=")
        if not (sep and task and label):
            raise ValueError(f"--task-label must look like 'TASK TEXT=LABEL', got {item!r}")
        out[task] = label
    return out


def _pose_from_values(v: np.ndarray, rotation: str, what: str) -> np.ndarray:
    """(T, k) numbers -> (T, 4, 4) poses, as the module docstring describes."""
    v = np.asarray(v, dtype=np.float64)
    if v.ndim == 1:
        v = v[None]
    if not np.all(np.isfinite(v)):
        bad = int(np.argmax(~np.all(np.isfinite(v), axis=1)))
        raise ValueError(f"{what}: step {bad} has a non-finite value {v[bad].tolist()}")
    k = v.shape[1]
    if k == 16:
        return v.reshape(-1, 4, 4).copy()
    if k == 7:
        q = v[:, 3:] if rotation != "quat_wxyz" else v[:, [4, 5, 6, 3]]
        n = np.linalg.norm(q, axis=1)
        if np.any(n < 1e-6):
            raise ValueError(f"{what}: step {int(np.argmax(n < 1e-6))} has a zero quaternion")
        R = Rotation.from_quat(q / n[:, None]).as_matrix()
    elif k == 6 and rotation in ("rotvec", "rpy"):
        R = (Rotation.from_rotvec(v[:, 3:]) if rotation == "rotvec" else Rotation.from_euler("xyz", v[:, 3:])).as_matrix()
    elif k == 6:
        raise ValueError(f"{what}: 6 values per step; say how the rotation is given (rotation='rotvec' or 'rpy')")
    else:
        raise ValueError(f"{what}: a pose needs 7 (x y z + quaternion), 6 (x y z + rotvec/rpy) "
                         f"or 16 (4x4) values per step, got {k}")
    return make_pose(R, v[:, :3])


class _Source:
    """One mapped stream of one LeRobot episode."""

    def __init__(self, target: str, spec: str, features: dict):
        self.target, self.spec = target, spec
        self.kind = "feature"
        if spec.startswith("const:"):
            self.kind = "const"
            try:
                self.values = np.array([float(x) for x in spec[len("const:"):].split(",")])
            except ValueError as exc:
                raise ValueError(f"{target}={spec}: const: takes comma-separated numbers ({exc})") from exc
            return
        if spec.startswith("episodes:"):
            self.kind = "episodes"
            path = Path(spec[len("episodes:"):])
            try:
                raw = json.loads(path.read_text())
            except (OSError, json.JSONDecodeError) as exc:
                raise ValueError(f"{target}={spec}: cannot read {path} ({exc})") from exc
            if not isinstance(raw, dict):
                raise ValueError(f"{target}={spec}: {path} must map episode indices to poses")
            self.per_episode = {int(k): np.asarray(v, dtype=np.float64) for k, v in raw.items()}
            return
        m = _SOURCE.match(spec)
        if not m or m["name"] not in features:
            raise ValueError(f"{target}={spec}: no feature {m['name'] if m else spec!r} in the LeRobot dataset "
                             f"(it has {sorted(features)})")
        self.name = m["name"]
        shape = list(features[self.name].get("shape", [1]))
        width = int(np.prod(shape))
        if m["colon"]:
            self.index = slice(int(m["a"]) if m["a"] else 0, int(m["b"]) if m["b"] else width)
        elif m["a"] is not None:
            self.index = int(m["a"])
        else:
            self.index = None
        self.shape = shape

    def values_for(self, episode: int, table, T: int) -> np.ndarray:
        if self.kind == "const":
            return np.broadcast_to(self.values, (T, len(self.values))).copy()
        if self.kind == "episodes":
            if episode not in self.per_episode:
                raise ValueError(f"{self.target}={self.spec}: no pose for episode {episode}")
            return np.broadcast_to(self.per_episode[episode], (T, self.per_episode[episode].size)).copy()
        shape = () if self.shape == [1] else tuple(self.shape)
        v = column_array(table, self.name, shape).reshape(T, -1)
        if self.index is None:
            return v
        if isinstance(self.index, int):
            if not -v.shape[1] <= self.index < v.shape[1]:
                raise ValueError(f"{self.target}={self.spec}: index out of range for {v.shape[1]} values")
            return v[:, [self.index]]
        return v[:, self.index]


def _episode_rows(root: Path) -> list[dict]:
    paths = sorted((root / "meta" / "episodes").glob("chunk-*/file-*.parquet"))
    if not paths:
        raise ValueError(f"{root}: no meta/episodes/chunk-*/file-*.parquet; not a LeRobot v3.0 dataset")
    rows = []
    for p in paths:
        t = pq.read_table(p)
        rows += t.select([c for c in t.column_names if not c.startswith("stats/")]).to_pylist()
    return sorted(rows, key=lambda r: r["episode_index"])


def read_lerobot(root, mapping: dict[str, str], subtasks: dict, task_labels: dict | None = None,
                 rotation: str = "quat_xyzw", images: bool = False, layout: str = "imported",
                 episodes=None, success: bool = True, outcome: str = "success") -> list[Episode]:
    """Episodes of the LeRobot v3.0 dataset at ``root`` as afford ``Episode``s.

    ``mapping`` says where each afford stream comes from (module docstring),
    ``subtasks`` declares the sub-task labels with their affordance and tool
    names, ``task_labels`` maps LeRobot task strings to those labels. Raises
    ``ValueError`` naming what is missing.
    """
    root = Path(root)
    info = read_info(root)
    if not str(info.get("codebase_version", "")).startswith("v3"):
        raise ValueError(f"{root}: codebase_version is {info.get('codebase_version')!r}; afford reads LeRobot v3.0 "
                         "(convert older ones with LeRobot's convert_dataset_v21_to_v30)")
    if rotation not in ROTATIONS:
        raise ValueError(f"unknown rotation {rotation!r}; choose one of {ROTATIONS}")
    if not subtasks:
        raise ValueError("declare at least one sub-task with its affordance and tool (LABEL=AFFORDANCE:TOOL)")
    features = info.get("features") or {}
    missing = [t for t in REQUIRED if t not in mapping]
    if missing:
        pose_like = sorted(k for k, v in features.items() if v.get("dtype", "").startswith("float"))
        raise ValueError(f"the mapping lacks {missing}: say which LeRobot feature holds each, e.g. "
                         f"ee=observation.state[0:7] (float features here: {pose_like})")
    need_aff = sorted({s["affordance"] for s in subtasks.values()})
    need_tool = sorted({s["tool"] for s in subtasks.values()} - {"ee"})
    absent = [f"affordance.{a}" for a in need_aff if f"affordance.{a}" not in mapping]
    absent += [f"tool.{t}" for t in need_tool if f"tool.{t}" not in mapping]
    if absent:
        raise ValueError(
            f"a LeRobot dataset has no affordance or tool frames, and the sub-tasks need {absent}: map each "
            f"to a constant pose ({absent[0]}=const:x,y,z,qx,qy,qz,qw), to one pose per episode "
            f"({absent[0]}=episodes:FILE.json) or to a feature that holds it ({absent[0]}=FEATURE[a:b])")
    unknown = [t for t in mapping if t not in REQUIRED + ("base", "q") and not t.startswith(("affordance.", "tool."))]
    if unknown:
        raise ValueError(f"unknown mapping target(s) {unknown}; use {list(REQUIRED)}, base, q, "
                         "affordance.NAME or tool.NAME")
    sources = {t: _Source(t, s, features) for t, s in mapping.items()}
    task_labels = dict(task_labels or {})
    tasks_df = pq.read_table(root / TASKS_PATH).to_pandas()
    task_of = dict(zip(tasks_df["task_index"].tolist(),
                       tasks_df["task"].tolist() if "task" in tasks_df.columns else [str(i) for i in tasks_df.index],
                       strict=True))
    fps = float(info["fps"])
    rows = _episode_rows(root)
    if episodes is not None:
        wanted = {int(e) for e in episodes}
        rows = [r for r in rows if r["episode_index"] in wanted]
    video_keys = [k for k, v in features.items() if v.get("dtype") == "video"] if images else []
    out, cache = [], {}
    for r in rows:
        ep_i = int(r["episode_index"])
        rel = info["data_path"].format(chunk_index=r["data/chunk_index"], file_index=r["data/file_index"])
        if rel not in cache:
            cache.clear()
            cache[rel] = pq.read_table(root / rel)
        table = cache[rel]
        table = table.filter(pc.equal(table.column("episode_index"), ep_i))
        T = table.num_rows
        where = f"{root} episode {ep_i}"
        if T == 0:
            raise ValueError(f"{where}: no rows in {rel}")
        vals = {}
        for t, src in sources.items():
            try:
                vals[t] = src.values_for(ep_i, table, T)
            except ValueError as exc:
                raise ValueError(f"{where}: {exc}") from exc
        poses = {}
        for t in ("ee", "ee_target", "base"):
            if t in vals:
                poses[t] = _pose_from_values(vals[t], rotation, f"{where}: {t}={mapping[t]}")
        affs = {t[len("affordance."):]: _pose_from_values(v, rotation, f"{where}: {t}={mapping[t]}")
                for t, v in vals.items() if t.startswith("affordance.")}
        tools = {t[len("tool."):]: _pose_from_values(v, rotation, f"{where}: {t}={mapping[t]}")
                 for t, v in vals.items() if t.startswith("tool.")}
        tools.setdefault("ee", poses["ee"])
        for t in ("gripper", "gripper_cmd"):
            if vals[t].shape[1] != 1:
                raise ValueError(f"{where}: {t}={mapping[t]} gives {vals[t].shape[1]} values per step; pick one, "
                                 f"e.g. {mapping[t]}[0]")
        task_strings = [task_of.get(int(i), "") for i in table.column("task_index").to_numpy()]
        if len(subtasks) == 1 and not task_labels:
            labels = [next(iter(subtasks))] * T
        else:
            labels = [task_labels.get(s, s) for s in task_strings]
            bad = sorted({s for s, lab in zip(task_strings, labels, strict=True) if lab not in subtasks})
            if bad:
                raise ValueError(f"{where}: LeRobot task(s) {bad} are no declared sub-task {sorted(subtasks)}; "
                                 "map each with --task-label 'TASK TEXT=LABEL'")
        used = list(dict.fromkeys(labels))
        ts = column_array(table, "timestamp", ())
        ep = Episode(
            timestamp=ts - ts[0], X_WE=poses["ee"], X_WE_target=poses["ee_target"],
            gripper=vals["gripper"][:, 0], gripper_cmd=vals["gripper_cmd"][:, 0],
            tools=tools, affordances=affs, subtask=np.asarray(labels, dtype=object),
            subtasks={k: dict(v) for k, v in subtasks.items() if k in used}, fps=fps,
            q=vals.get("q"), X_WB=poses.get("base"), tasks=used, layout=layout,
            success=success, outcome=outcome,
            extra={"source": str(root), "source_episode": ep_i, "lerobot_tasks": list(dict.fromkeys(task_strings))},
        )
        for key in video_keys:
            vrel = info["video_path"].format(video_key=key, chunk_index=r[f"videos/{key}/chunk_index"],
                                             file_index=r[f"videos/{key}/file_index"])
            start = int(round(float(r[f"videos/{key}/from_timestamp"]) * fps))
            frames = read_video(root / vrel)[start:start + T]
            if len(frames) != T:
                raise ValueError(f"{where}: {vrel} has {len(frames)} frames from {start} for {T} steps")
            name = key[len(CAMERA_PREFIX):] if key.startswith(CAMERA_PREFIX) else key
            ep.images[name] = frames
        try:
            out.append(ep.validate())
        except ValueError as exc:
            raise ValueError(f"{where}: {exc}") from exc
    return out


def import_lerobot(root, out, mapping: dict[str, str], subtasks: dict, **kw) -> list[int]:
    """Read a LeRobot v3.0 dataset and append its episodes to the afford dataset ``out``."""
    episodes = read_lerobot(root, mapping, subtasks, **kw)
    fps = episodes[0].fps if episodes else None
    with DatasetWriter(out, fps=fps) as w:
        return [w.add_episode(ep) for ep in episodes]
