"""One recorded episode: raw world-frame streams at the control rate.

Raw world-frame data is the source of truth; every state/action representation
is derived from it on load (``afford.data.windows``), so one recording serves all
of them. Poses are float64 4x4 arrays ``X_W*`` (stored row-major on disk).

Step ``t`` pairs the observation taken at ``t`` (poses, gripper state, joints)
with the command sent after it (``X_WE_target``, ``gripper_cmd``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from afford.frames import check_pose, progress_labels

# Names of the per-episode metadata fields (everything JSON-serialisable).
META_FIELDS = ("tasks", "subtasks", "outcome", "success", "layout", "seed", "fps", "extra")


def _segments(labels: np.ndarray) -> list[tuple[str, int, int]]:
    """Contiguous runs ``(label, start, stop)`` of equal labels, in order."""
    out: list[tuple[str, int, int]] = []
    start = 0
    for t in range(1, len(labels) + 1):
        if t == len(labels) or labels[t] != labels[start]:
            out.append((str(labels[start]), start, t))
            start = t
    return out


@dataclass
class Episode:
    """Streams of one episode (T steps) plus its metadata.

    ``subtasks`` maps each sub-task label used in ``subtask`` to
    ``{"affordance": name, "tool": name}`` naming entries of ``affordances`` and
    ``tools``. ``outcome`` is a free-form string (``"success"``, a failure reason).
    """

    timestamp: np.ndarray  # (T,) seconds, strictly increasing
    X_WE: np.ndarray  # (T, 4, 4) end effector
    X_WE_target: np.ndarray  # (T, 4, 4) commanded end-effector target
    gripper: np.ndarray  # (T,) gripper state
    gripper_cmd: np.ndarray  # (T,) gripper command
    tools: dict[str, np.ndarray]  # name -> (T, 4, 4) tool frames T
    affordances: dict[str, np.ndarray]  # name -> (T, 4, 4) affordance frames A
    subtask: np.ndarray  # (T,) str labels
    subtasks: dict[str, dict[str, str]]
    fps: float
    q: np.ndarray | None = None  # (T, n_joints) joint positions
    X_WB: np.ndarray | None = None  # (T, 4, 4) robot base
    tasks: list[str] = field(default_factory=list)
    outcome: str = "success"
    success: bool = True
    layout: str = ""
    seed: int | None = None
    extra: dict = field(default_factory=dict)
    index: int | None = None  # set by the dataset
    images: dict[str, np.ndarray] = field(default_factory=dict)  # camera -> (T, H, W, 3) uint8

    @property
    def length(self) -> int:
        return int(self.timestamp.shape[0])

    @property
    def duration(self) -> float:
        """Seconds covered, counting the last step as lasting one control period."""
        return float(self.length / self.fps)

    def segments(self, task: str | None = None) -> list[tuple[str, int, int]]:
        """Contiguous sub-task segments ``(label, start, stop)``; filtered by ``task``."""
        segs = _segments(self.subtask)
        return [s for s in segs if task is None or s[0] == task]

    def progress(self, label: str, offsets: np.ndarray) -> np.ndarray:
        """Self-progress labels of segment ``label``'s steps at ``offsets`` (from its first
        step, increasing): linear 0 -> 1 over them (``frames.progress_labels``), unless the
        episode labels the segment itself, as a redo demonstration does
        (``extra["progress_knots"][label]``: ``[[offset, progress], ...]``, interpolated)."""
        offsets = np.asarray(offsets)
        knots = (self.extra.get("progress_knots") or {}).get(label)
        if not knots:
            return progress_labels(len(offsets)) if len(offsets) > 1 else np.ones(len(offsets))
        kx, ky = np.asarray(knots, dtype=float).reshape(-1, 2).T
        if len(kx) < 2 or np.any(np.diff(kx) <= 0) or np.any((ky < 0) | (ky > 1)):
            raise ValueError(f"episode {self.index}: progress_knots of {label!r} must be [[offset, progress], ...] "
                             f"with increasing offsets and progress in [0, 1], got {knots}")
        return np.interp(offsets, kx, ky)

    def meta(self) -> dict:
        """The JSON-serialisable per-episode metadata."""
        return {
            "tasks": list(self.tasks),
            "subtasks": {k: dict(v) for k, v in self.subtasks.items()},
            "outcome": str(self.outcome),
            "success": bool(self.success),
            "layout": str(self.layout),
            "seed": None if self.seed is None else int(self.seed),
            "fps": float(self.fps),
            "extra": dict(self.extra),
        }

    def validate(self) -> Episode:
        """Raise ``ValueError`` naming the field if any stream is malformed."""
        T = self.length
        if self.timestamp.ndim != 1 or T < 1:
            raise ValueError(f"timestamp must have shape (T,) with T >= 1, got {self.timestamp.shape}")
        if not np.all(np.isfinite(self.timestamp)):
            raise ValueError("timestamp contains NaN or inf")
        if T > 1 and np.any(np.diff(self.timestamp) <= 0):
            t = int(np.argmax(np.diff(self.timestamp) <= 0)) + 1
            raise ValueError(f"timestamp must increase strictly; step {t} has {self.timestamp[t]!r}")
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise ValueError(f"fps must be positive, got {self.fps!r}")
        poses = {"X_WE": self.X_WE, "X_WE_target": self.X_WE_target}
        if self.X_WB is not None:
            poses["X_WB"] = self.X_WB
        poses.update({f"tool.{k}": v for k, v in self.tools.items()})
        poses.update({f"affordance.{k}": v for k, v in self.affordances.items()})
        for name, X in poses.items():
            if X.shape != (T, 4, 4):
                raise ValueError(f"{name} must have shape ({T}, 4, 4), got {X.shape}")
            try:
                check_pose(X, name)
            except ValueError:
                for t in range(T):  # name the first bad step
                    check_pose(X[t], f"{name} at step {t}")
                raise
        for name, v in (("gripper", self.gripper), ("gripper_cmd", self.gripper_cmd)):
            if v.shape != (T,):
                raise ValueError(f"{name} must have shape ({T},), got {v.shape}")
            if not np.all(np.isfinite(v)):
                raise ValueError(f"{name} contains NaN or inf")
        if self.q is not None:
            if self.q.ndim != 2 or self.q.shape[0] != T:
                raise ValueError(f"q must have shape ({T}, n_joints), got {self.q.shape}")
            if not np.all(np.isfinite(self.q)):
                raise ValueError("q contains NaN or inf")
        for cam, frames in self.images.items():
            f = np.asarray(frames)
            if f.dtype != np.uint8 or f.ndim != 4 or f.shape[0] != T or f.shape[-1] != 3:
                raise ValueError(f"images[{cam!r}] must be uint8 ({T}, H, W, 3), got {f.dtype} {f.shape}")
        if self.subtask.shape != (T,):
            raise ValueError(f"subtask must have shape ({T},), got {self.subtask.shape}")
        for label in dict.fromkeys(self.subtask.tolist()):
            if label not in self.subtasks:
                raise ValueError(
                    f"subtask label {label!r} has no entry in subtasks {sorted(self.subtasks)}"
                )
        for label, spec in self.subtasks.items():
            for key, pool in (("affordance", self.affordances), ("tool", self.tools)):
                if key not in spec:
                    raise ValueError(f"subtasks[{label!r}] lacks {key!r}: {spec!r}")
                if spec[key] not in pool:
                    raise ValueError(
                        f"subtasks[{label!r}].{key} = {spec[key]!r} is not among the recorded "
                        f"{key} frames {sorted(pool)}"
                    )
        return self


class EpisodeBuilder:
    """Accumulates steps while recording; ``finish`` returns a validated ``Episode``."""

    def __init__(self, fps: float, subtasks: dict[str, dict[str, str]]):
        self.fps = float(fps)
        self.subtasks = {k: dict(v) for k, v in subtasks.items()}
        self._rows: dict[str, list] = {
            k: [] for k in ("timestamp", "X_WE", "X_WE_target", "gripper", "gripper_cmd", "subtask")
        }
        self._q: list = []
        self._X_WB: list = []
        self._tools: dict[str, list] = {}
        self._affordances: dict[str, list] = {}
        self._images: dict[str, list] = {}

    def __len__(self) -> int:
        return len(self._rows["timestamp"])

    def add_step(
        self,
        *,
        timestamp: float,
        X_WE,
        X_WE_target,
        gripper: float,
        gripper_cmd: float,
        tools: dict,
        affordances: dict,
        subtask: str,
        q=None,
        X_WB=None,
        images: dict | None = None,
    ) -> None:
        n = len(self)
        images = images or {}
        if n == 0:
            self._tools = {k: [] for k in tools}
            self._affordances = {k: [] for k in affordances}
            self._images = {k: [] for k in images}
        if set(images) != set(self._images):
            raise ValueError(f"step {n}: cameras changed from {sorted(self._images)} to {sorted(images)}")
        for k, v in images.items():
            self._images[k].append(np.asarray(v, dtype=np.uint8))
        for pool, new, what in ((self._tools, tools, "tools"), (self._affordances, affordances, "affordances")):
            if set(pool) != set(new):
                raise ValueError(
                    f"step {n}: {what} changed from {sorted(pool)} to {sorted(new)}"
                )
            for k, v in new.items():
                pool[k].append(np.array(v, dtype=np.float64))
        self._rows["timestamp"].append(float(timestamp))
        self._rows["X_WE"].append(np.array(X_WE, dtype=np.float64))
        self._rows["X_WE_target"].append(np.array(X_WE_target, dtype=np.float64))
        self._rows["gripper"].append(float(np.asarray(gripper, dtype=np.float64).reshape(())))
        self._rows["gripper_cmd"].append(float(np.asarray(gripper_cmd, dtype=np.float64).reshape(())))
        self._rows["subtask"].append(str(subtask))
        if q is not None:
            self._q.append(np.array(q, dtype=np.float64).reshape(-1))
        if X_WB is not None:
            self._X_WB.append(np.array(X_WB, dtype=np.float64))

    def finish(self, **meta) -> Episode:
        """Build the episode; ``meta`` are ``Episode`` metadata fields (outcome, seed...)."""
        if len(self) == 0:
            raise ValueError("cannot finish an episode with no steps")
        n = len(self)
        r = self._rows
        for name, got in (("q", self._q), ("X_WB", self._X_WB)):
            if 0 < len(got) < n:
                raise ValueError(f"{name} was given on {len(got)} of {n} steps; give it on all or none")
        ep = Episode(
            timestamp=np.asarray(r["timestamp"]),
            X_WE=np.stack(r["X_WE"]),
            X_WE_target=np.stack(r["X_WE_target"]),
            gripper=np.asarray(r["gripper"]),
            gripper_cmd=np.asarray(r["gripper_cmd"]),
            tools={k: np.stack(v) for k, v in self._tools.items()},
            affordances={k: np.stack(v) for k, v in self._affordances.items()},
            subtask=np.asarray(r["subtask"], dtype=object),
            subtasks=self.subtasks,
            fps=self.fps,
            q=np.stack(self._q) if len(self._q) == n else None,
            X_WB=np.stack(self._X_WB) if len(self._X_WB) == n else None,
            images={k: np.stack(v) for k, v in self._images.items()},
            **meta,
        )
        return ep.validate()
