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
    affordance.cup_handle=perception:observation.images.front,camera=front.json,markers=tea.toml
                                       ArUco tracking over the episode's video (below)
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

``perception:VIDEO,camera=CAMERA.json,markers=LAYOUT.toml[,frame=NAME][,max_gap_s=S]``
(or, as JSON, ``{"source": "perception", "video": ..., "camera": FILE or object,
"markers": FILE or object, "frame": ..., "max_gap_s": ...}``) decodes the episode's
frames of the video feature ``VIDEO`` and runs afford's ArUco tracker on each
(``afford.perception.video_track``): ``camera`` is a ``PinholeCamera`` JSON with
``X_WC`` (fixed) or ``X_EC`` (on the end effector, moved with the mapped ``ee``),
``markers`` a marker layout (``afford perception``'s TOML), ``frame`` the layout's name
of the frame (default: the target's name). Steps without an observation keep the
last observed pose for at most ``max_gap_s`` (default: the layout's
``max_unseen_s``); a longer gap or a frame never seen is an error naming the
episode and the frame.

Timestamps must lie on LeRobot's grid (``step / fps`` within 1e-4 s, starting at 0)
and each video's ``from_timestamp..to_timestamp`` must span the episode, as
``afford dataset check`` demands; ``timestamps="accept"`` keeps irregular ones as they
are, ``"regrid"`` replaces them by ``step / fps``.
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

from afford.data.check import timestamp_problems, video_span_problems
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
from afford.data.video import iter_video, read_video
from afford.frames import make_pose

ROTATIONS = ("quat_xyzw", "quat_wxyz", "rotvec", "rpy")
TIMESTAMPS = ("check", "accept", "regrid")
PERCEPTION = "perception"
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
        source = source.strip()
        if source.startswith("{"):
            try:
                source = json.loads(source)
            except json.JSONDecodeError as exc:
                raise ValueError(f"--map {target.strip()}=...: the source is not valid JSON ({exc})") from exc
        out[target.strip()] = source
    return out


def _perception_spec(target: str, spec) -> dict:
    """``perception:VIDEO,key=value,...`` or ``{"source": "perception", ...}`` -> one dict."""
    if isinstance(spec, str):
        video, *rest = spec[len(PERCEPTION) + 1:].split(",")
        d = {"video": video.strip()}
        for kv in rest:
            k, sep, v = kv.partition("=")
            if not sep:
                raise ValueError(f"{target}={spec}: perception options look like key=value, got {kv!r}")
            d[k.strip()] = v.strip()
    else:
        d = {k: v for k, v in spec.items() if k != "source"}
    unknown = sorted(set(d) - {"video", "camera", "markers", "frame", "max_gap_s"})
    missing = [k for k in ("video", "camera", "markers") if not d.get(k)]
    if unknown or missing:
        raise ValueError(f"{target}: a perception source takes video, camera, markers (required), frame and "
                         f"max_gap_s; " + (f"unknown {unknown}" if unknown else f"missing {missing}"))
    return d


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

    def __init__(self, target: str, spec, features: dict):
        self.target = target
        self.spec = spec if isinstance(spec, str) else json.dumps(spec, sort_keys=True)
        self.kind = "feature"
        if isinstance(spec, dict) and spec.get("source") == PERCEPTION or \
                isinstance(spec, str) and spec.startswith(PERCEPTION + ":"):
            self._init_perception(_perception_spec(target, spec), features)
            return
        if not isinstance(spec, str):
            raise ValueError(f"{target}: a source is a string (feature, const:, episodes:, perception:) or "
                             f'{{"source": "perception", ...}}, got {self.spec}')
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

    def _init_perception(self, d: dict, features: dict) -> None:
        # Data flows perception -> frames -> data: afford.perception never imports afford.data,
        # so this makes no import cycle; it is imported here, not at the top, so that reading
        # datasets does not load OpenCV.
        from afford.perception.video_track import load_camera, load_layout

        self.kind = PERCEPTION
        videos = sorted(k for k, v in features.items() if v.get("dtype") == "video")
        if d["video"] not in videos:
            raise ValueError(f"{self.target}={self.spec}: no video feature {d['video']!r} in the LeRobot dataset "
                             f"(its videos: {videos or 'none'})")
        self.video = d["video"]
        try:
            self.camera, self.X_EC = load_camera(d["camera"])
            self.layout = load_layout(d["markers"])
        except ValueError as exc:
            raise ValueError(f"{self.target}: {exc}") from exc
        self.frame = str(d.get("frame") or self.target.split(".", 1)[1])
        if self.frame not in self.layout.affordances:
            raise ValueError(f"{self.target}: the marker layout has no frame {self.frame!r} (it has "
                             f"{sorted(self.layout.affordances)}); name it with frame=NAME")
        try:
            self.max_gap_s = float(d.get("max_gap_s", self.layout.settings.max_unseen_s))
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{self.target}: max_gap_s must be a number of seconds ({exc})") from exc
        if not self.max_gap_s >= 0:
            raise ValueError(f"{self.target}: max_gap_s must be >= 0 seconds, got {self.max_gap_s}")
        # Sources that share a video, camera and layout share one tracking pass.
        self.group = json.dumps([self.video, d["camera"], d["markers"]], sort_keys=True, default=str)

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


def _missing_frames_message(absent: list[str], features: dict) -> str:
    """What the sub-tasks need that the mapping lacks, and every source that can give it."""
    a = absent[0]
    videos = sorted(k for k, v in features.items() if v.get("dtype") == "video")
    track = (f"or to ArUco marker tracking over one of its videos ({a}=perception:{videos[0]},"
             "camera=CAMERA.json,markers=LAYOUT.toml)") if videos else \
        "(marker tracking over a video, perception:VIDEO,..., needs a video, and this dataset has none)"
    return (f"a LeRobot dataset has no affordance or tool frames, and the sub-tasks need {absent}: map each "
            f"to a constant pose ({a}=const:x,y,z,qx,qy,qz,qw), to one pose per episode "
            f"({a}=episodes:FILE.json), to a feature that holds it ({a}=FEATURE[a:b]) {track}")


def _video_frames(root: Path, info: dict, row: dict, key: str, T: int, fps: float, where: str,
                  check_span: bool, stream: bool = False):
    """The T frames of video feature ``key`` that belong to the episode of ``row`` (with
    ``stream``, an iterator over them that decodes one at a time)."""
    start_s, end_s = float(row[f"videos/{key}/from_timestamp"]), float(row[f"videos/{key}/to_timestamp"])
    vrel = info["video_path"].format(video_key=key, chunk_index=row[f"videos/{key}/chunk_index"],
                                     file_index=row[f"videos/{key}/file_index"])
    if check_span:
        for column, message in video_span_problems(start_s, end_s, T, fps):
            raise ValueError(f"{where}, field videos/{key}/{column}: {message} (pass --timestamps accept to "
                             "take the frames from from_timestamp on anyway)")
    start = int(round(start_s * fps))
    if not (root / vrel).resolve().is_relative_to(root.resolve()):
        raise ValueError(f"{where}: video path {vrel} lies outside the dataset")
    if not (root / vrel).exists():
        raise ValueError(f"{where}: video {vrel} is missing")
    if stream:
        return iter_video(root / vrel, start, T)
    frames = read_video(root / vrel, start, T)
    if len(frames) != T:
        raise ValueError(f"{where}: {vrel} has {len(frames)} frames from {start} for {T} steps")
    return frames


class _EpisodeVideos:
    """``frames(key)``: one episode's frames of a video feature, decoded once."""

    def __init__(self, root, info, row, T, fps, where, check_span):
        self.args = (root, info, row)
        self.T, self.fps, self.where, self.check_span = T, fps, where, check_span
        self.decoded: dict[str, np.ndarray] = {}

    def __call__(self, key: str) -> np.ndarray:
        if key not in self.decoded:
            self.decoded[key] = _video_frames(*self.args, key, self.T, self.fps, self.where, self.check_span)
        return self.decoded[key]

    def stream(self, key: str):
        """The frames one at a time (decoded already, or decoding as they are used)."""
        if key in self.decoded:
            return iter(self.decoded[key])
        return _video_frames(*self.args, key, self.T, self.fps, self.where, self.check_span, stream=True)


def read_lerobot(root, mapping: dict, subtasks: dict, task_labels: dict | None = None,
                 rotation: str = "quat_xyzw", images: bool = False, layout: str = "imported",
                 episodes=None, success: bool = True, outcome: str = "success",
                 timestamps: str = "check") -> list[Episode]:
    """Episodes of the LeRobot v3.0 dataset at ``root`` as afford ``Episode``s.

    ``mapping`` says where each afford stream comes from (module docstring),
    ``subtasks`` declares the sub-task labels with their affordance and tool
    names, ``task_labels`` maps LeRobot task strings to those labels,
    ``timestamps`` is ``"check"`` (refuse timestamps off LeRobot's 1/fps grid),
    ``"accept"`` or ``"regrid"``. Raises ``ValueError`` naming what is missing.
    """
    root = Path(root)
    info = read_info(root)
    if not str(info.get("codebase_version", "")).startswith("v3"):
        raise ValueError(f"{root}: codebase_version is {info.get('codebase_version')!r}; afford reads LeRobot v3.0 "
                         "(convert older ones with LeRobot's convert_dataset_v21_to_v30)")
    if rotation not in ROTATIONS:
        raise ValueError(f"unknown rotation {rotation!r}; choose one of {ROTATIONS}")
    if timestamps not in TIMESTAMPS:
        raise ValueError(f"unknown timestamps policy {timestamps!r}; choose one of {TIMESTAMPS}")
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
        raise ValueError(_missing_frames_message(absent, features))
    unknown = [t for t in mapping if t not in REQUIRED + ("base", "q") and not t.startswith(("affordance.", "tool."))]
    if unknown:
        raise ValueError(f"unknown mapping target(s) {unknown}; use {list(REQUIRED)}, base, q, "
                         "affordance.NAME or tool.NAME")
    sources = {t: _Source(t, s, features) for t, s in mapping.items()}
    perceived = {t: s for t, s in sources.items() if s.kind == PERCEPTION}
    for t in perceived:
        if not t.startswith(("affordance.", "tool.")):
            raise ValueError(f"{t}: perception gives affordance and tool frames only")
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
        ts = column_array(table, "timestamp", ())
        extra = {"source": str(root), "source_episode": ep_i}
        if timestamps == "check":
            for step, message in timestamp_problems(ts, fps)[:1]:
                raise ValueError(f"{rel}: episode {ep_i}, step {step}, field timestamp: {message}; pass "
                                 "--timestamps regrid (step / fps) or --timestamps accept (keep them) to import it")
        elif timestamps == "regrid":
            grid = np.arange(T) / fps
            extra["regridded_max_shift_s"] = float(np.max(np.abs(ts - ts[0] - grid)))
            ts = grid
        vals = {}
        for t, src in sources.items():
            if src.kind == PERCEPTION:
                continue
            try:
                vals[t] = src.values_for(ep_i, table, T)
            except ValueError as exc:
                raise ValueError(f"{where}: {exc}") from exc
        poses = {}
        for t in ("ee", "ee_target", "base"):
            if t in vals:
                poses[t] = _pose_from_values(vals[t], rotation, f"{where}: {t}={mapping[t]}")
        frames = _EpisodeVideos(root, info, r, T, fps, where, timestamps != "accept")
        for key in video_keys:  # decoded once for the episode's images, tracked from memory
            if any(src.video == key for src in perceived.values()):
                frames(key)
        if perceived:
            vals.update(_perceive(perceived, frames, ts - ts[0], poses["ee"], where, extra))
        affs = {t[len("affordance."):]: _pose_from_values(v, rotation, f"{where}: {t}={sources[t].spec}")
                for t, v in vals.items() if t.startswith("affordance.")}
        tools = {t[len("tool."):]: _pose_from_values(v, rotation, f"{where}: {t}={sources[t].spec}")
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
        extra["lerobot_tasks"] = list(dict.fromkeys(task_strings))
        ep = Episode(
            timestamp=ts - ts[0], X_WE=poses["ee"], X_WE_target=poses["ee_target"],
            gripper=vals["gripper"][:, 0], gripper_cmd=vals["gripper_cmd"][:, 0],
            tools=tools, affordances=affs, subtask=np.asarray(labels, dtype=object),
            subtasks={k: dict(v) for k, v in subtasks.items() if k in used}, fps=fps,
            q=vals.get("q"), X_WB=poses.get("base"), tasks=used, layout=layout,
            success=success, outcome=outcome, extra=extra,
        )
        for key in video_keys:
            name = key[len(CAMERA_PREFIX):] if key.startswith(CAMERA_PREFIX) else key
            ep.images[name] = frames(key)
        try:
            out.append(ep.validate())
        except ValueError as exc:
            raise ValueError(f"{where}: {exc}") from exc
    return out


def _perceive(perceived: dict, frames, ts: np.ndarray, X_WE: np.ndarray, where: str, extra: dict) -> dict:
    """Poses (T, 16) of every perception-mapped target of one episode; one tracking pass
    per video, camera and marker layout."""
    # A function-level import for the reason given in _Source._init_perception.
    from afford.perception.video_track import hold_through_gaps, track_video

    out, info = {}, {}
    groups: dict[str, list[str]] = {}
    for t, src in perceived.items():
        groups.setdefault(src.group, []).append(t)
    for targets in groups.values():
        first = perceived[targets[0]]
        try:
            track = track_video(frames.stream(first.video), ts, first.layout, first.camera, X_WE=X_WE,
                                X_EC=first.X_EC, name=first.video)
        except (ValueError, OSError) as exc:  # OSError: a video the decoder cannot read
            raise ValueError(f"{where}: {', '.join(targets)}: {exc}") from exc
        for t in targets:
            src = perceived[t]
            X = hold_through_gaps(track, src.frame, src.max_gap_s, what=f"{where}: {t}: {src.video}: ")
            out[t] = X.reshape(len(X), 16)
            n = int(track.seen[src.frame].sum())
            info[t] = {"video": src.video, "frame": src.frame, "observed_steps": n, "held_steps": len(X) - n}
    extra["perception"] = info
    return out


def import_lerobot(root, out, mapping: dict[str, str], subtasks: dict, **kw) -> list[int]:
    """Read a LeRobot v3.0 dataset and append its episodes to the afford dataset ``out``."""
    episodes = read_lerobot(root, mapping, subtasks, **kw)
    fps = episodes[0].fps if episodes else None
    with DatasetWriter(out, fps=fps) as w:
        return [w.add_episode(ep) for ep in episodes]
