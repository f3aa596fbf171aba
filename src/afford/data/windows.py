"""Dataset + representation name -> training windows for a diffusion policy.

Each sub-task segment of an episode (a contiguous run of one sub-task label) is
one demonstration of that sub-task. For a segment of L steps:

* the representation is anchored once, at the segment's first step, from
  ``X_WA(t0)`` of the sub-task's affordance and ``p_WT(t0)`` of its tool;
* states are ``encode_state`` of every step (each step with its own poses, the
  affordance's position held while the hand carries the target, and a tool the hand
  has let go of seen carried by its last grasp: :mod:`afford.frames.held`);
* progress is ``Episode.progress``: linear 0..1 over the segment (``progress_labels(L)``),
  unless the episode labels it itself (a redo demonstration: it drops at the undo);
* windows follow Diffusion Policy's sequence sampler: 16-step windows with
  ``pad_before = obs_horizon - 1`` and ``pad_after = action_execute - 1``
  (plus the recipe's ``end_windows``), padding by repeating the first / last step. The observation is the first
  ``obs_horizon`` steps of the window (``[t-1, t]``), the actions are all 16
  (``[t-1 .. t+14]``), encoded with the reference poses ``X_WA(t)``, ``X_WE(t)``
  of the latest observation step ``t``; the runner executes ``actions[1:9]``.

What is cut, and how, is one :class:`afford.data.DataRecipe` (noisy copies,
subsampling, horizons, normaliser margin); its defaults are the only defaults.
Noisy copies (``noise_copies``, as the authors' code did with 5 copies and
sigma 0.01) perturb the *observed* world poses (EE, tool, affordance) of a
segment, step by step, with Gaussian position noise of ``noise_sigma`` metres and
rotation noise of ``noise_sigma`` radians (a random rotation vector); the anchor
and the action reference are recomputed from the noisy poses while the action
targets stay the recorded ones, mimicking tracking noise at run time.
Temporal subsampling (``subsample=k``) keeps every k-th step; each of the k
phases becomes its own sequence so no recorded step is dropped.

``data_hash`` covers the clean segments, the recipe and the noise seed, so windows
cut by another recipe never share a hash.

Where the sub-task's tool is an object the hand holds (the teapot's spout, the spoon's
scoop), ``tool_grasp`` is the demonstrations' mean hand-to-tool pose ``X_ET`` over the
steps where the gripper is closed on it (T7 lets go of the spoon on the saucer and backs
off 8 cm, which is no grasp): the runner uses it to put another grasp's (or another
object's) tool where these demonstrations put theirs (docs/compose.md, "Tool
retargeting").
``affordance_bearing`` is the circular mean of the affordance's bearing from the tool at
the segments' starts (:func:`afford.frames.bearing`): the runner shows a round affordance
at that bearing (docs/compose.md, "Round affordances"). None where it has no mean.

``quickest_reversal`` says, for each way the gripper goes (``"open"``, ``"close"``), the
shortest time (seconds) a demonstration took from one gripper change in a segment to the
next change, made that way (T1's ten pinch, let go and grasp: a close 3.1 s at the
quickest after a let-go, a let-go 0.6 s after a pinch). Commands are binarised at 0.5, as
the runner does; a way no segment reverses into is absent. The runner makes a policy's
reversals wait for it (``safety.reversal_wait``; docs/compose.md, "Gripper latch").

With ``cameras`` (the image-based baseline) the windows also carry the recorded camera
frames: ``frames[camera]`` holds each used step's image once, ``frame_index`` (N,
obs_horizon) names the frames of each window's observed steps (noisy copies share the
clean one's: the pose noise mimics tracking, and a camera needs no tracking).

With ``recipe.progress_input`` every observed step also carries its progress label as
the last state dimension (noisy copies add ``progress_noise`` to it); the runner feeds
the policy's own prediction back there (docs/policy.md, "Progress as an input").
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from afford.data.episode import Episode
from afford.data.normalize import Normalizer
from afford.data.recipe import DataRecipe
from afford.frames import (
    ACTION_EXECUTE,
    ACTION_HORIZON,
    GRIPPER_CLOSE_COMMAND,
    GRIPPER_CLOSED,
    OBS_HISTORY,
    Anchor,
    DecodedActions,
    average_poses,
    bearing,
    held_poses,
    held_sources,
    invert_pose,
    make_representation,
    mean_bearing,
    seen_tools,
)


@dataclass
class TrainingWindows:
    """Raw (unnormalised) observation/action windows of one sub-task.

    ``obs`` (N, obs_horizon, state_dim: the state, then the progress where the recipe has
    ``progress_input``) and ``actions`` (N, action_horizon, 11)
    are float32. Per window: ``episode_index``, ``step_index`` (the latest
    observation step t within its episode), ``segment_index`` (into ``anchors``),
    ``copy_index`` (0 = clean, 1.. = noisy copies) and the float64 reference
    poses ``ref_X_WA``/``ref_X_WE`` at t that ``decode`` needs.
    """

    obs: np.ndarray
    actions: np.ndarray
    representation: str
    state_dim: int
    task: str | None
    affordance: str
    tool: str
    data_hash: str
    episode_index: np.ndarray
    step_index: np.ndarray
    segment_index: np.ndarray
    copy_index: np.ndarray
    ref_X_WA: np.ndarray
    ref_X_WE: np.ndarray
    anchors: list[Anchor] = field(repr=False)
    fps: float = 0.0  # control rate of the windows (dataset fps / subsample)
    subsample: int = 1
    obs_horizon: int = OBS_HISTORY
    action_horizon: int = ACTION_HORIZON
    action_execute: int = ACTION_EXECUTE
    segment_lengths: list[int] = field(default_factory=list)
    tasks: list[str] = field(default_factory=list)  # sub-task labels included
    recipe: DataRecipe = field(default_factory=DataRecipe)  # what cut these windows
    # The demonstrations' mean grasp of a held tool, X_ET (4, 4); None when the tool is the hand.
    tool_grasp: np.ndarray | None = None
    # The affordance's mean bearing from the tool at the segments' starts (radians); None
    # where it has none (a tool straight above it, bearings that cancel out).
    affordance_bearing: float | None = None
    # Per way the gripper goes, the shortest time (s) from a change to the next, made that way.
    quickest_reversal: dict[str, float] = field(default_factory=dict)
    # Camera -> (F, H, W, 3) uint8 frames, and the frames of each window's observed steps
    # (N, obs_horizon); empty / None without cameras.
    frames: dict[str, np.ndarray] = field(default_factory=dict, repr=False)
    frame_index: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.obs.shape[0])

    def normalizers(self) -> tuple[Normalizer, Normalizer]:
        """The normalisers a policy trains with: positions scaled with the recipe's margin,
        6D rotations as they are, gripper and progress on the fixed [0, 1]."""
        rep = make_representation(self.representation)
        margin = self.recipe.position_margin
        return (Normalizer.fit(self.obs, rep.observation_fields(self.recipe.progress_input), margin),
                Normalizer.fit(self.actions, rep.action_fields, margin))

    def decode(self, i) -> DecodedActions:
        """World-frame EE targets of window(s) ``i`` (int, slice or index array)."""
        rep = make_representation(self.representation)
        idx = np.atleast_1d(np.arange(len(self))[i])
        Xs, gs, ps = [], [], []
        for j in idx:
            d = rep.decode_actions(
                self.anchors[self.segment_index[j]], self.actions[j].astype(np.float64),
                self.ref_X_WA[j], self.ref_X_WE[j],
            )
            Xs.append(d.X_WE)
            gs.append(d.gripper)
            ps.append(d.progress)
        out = DecodedActions(X_WE=np.stack(Xs), gripper=np.stack(gs), progress=np.stack(ps))
        if np.ndim(i) == 0 and not isinstance(i, slice):
            return DecodedActions(X_WE=out.X_WE[0], gripper=out.gripper[0], progress=out.progress[0])
        return out


def window_indices(length: int, horizon: int, pad_before: int, pad_after: int) -> np.ndarray:
    """Diffusion Policy's sampler: (n, horizon) step indices, padded by clamping.

    Window starts run from ``-pad_before`` to ``length - horizon + pad_after``;
    indices outside ``[0, length)`` repeat the first / last step.
    """
    starts = np.arange(-pad_before, length - horizon + pad_after + 1)
    if starts.size == 0:
        return np.zeros((0, horizon), dtype=np.int64)
    return np.clip(starts[:, None] + np.arange(horizon)[None, :], 0, length - 1)


def _perturb(X: np.ndarray, sigma: float, rng: np.random.Generator) -> np.ndarray:
    out = X.copy()
    n = X.shape[0]
    out[:, :3, 3] += rng.normal(0.0, sigma, size=(n, 3))
    dR = Rotation.from_rotvec(rng.normal(0.0, sigma, size=(n, 3))).as_matrix()
    out[:, :3, :3] = X[:, :3, :3] @ dR
    return out


def _as_episodes(source) -> tuple[list[Episode], float | None]:
    from afford.data.storage import Dataset  # local: storage pulls in pyarrow

    if isinstance(source, Dataset):
        return list(source), source.fps
    if isinstance(source, Episode):
        return [source], source.fps
    if isinstance(source, (list, tuple)) and all(isinstance(e, Episode) for e in source):
        return list(source), (source[0].fps if source else None)
    ds = Dataset(source)
    return list(ds), ds.fps


def _add_images(source, episodes: list[Episode]) -> None:
    """Decode the camera frames of ``episodes`` (the chosen ones only) from the dataset
    ``source`` into them; episodes given in memory keep the images they hold."""
    from afford.data.storage import Dataset

    if isinstance(source, Episode) or isinstance(source, (list, tuple)):
        return
    ds = source if isinstance(source, Dataset) else Dataset(source)
    position = {row["episode_index"]: i for i, row in enumerate(ds.episodes)}
    for ep in episodes:
        ep.images = ds.camera_frames(position[ep.index], ep.length)


def _hash_segment(h, ep_index, label, idx, arrays) -> None:
    h.update(f"{ep_index}|{label}|{idx[0]}|{idx[-1]}|{len(idx)}|".encode())
    for a in arrays:
        h.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())


def load_training_windows(
    path,
    representation: str = "oriented",
    task: str | None = None,
    recipe: DataRecipe | None = None,
    seed: int = 0,
    only_success: bool = True,
    episodes=None,
    cameras=(),
    **recipe_fields,
) -> TrainingWindows:
    """Training windows of ``task`` (None: every segment; they must share an affordance).

    ``path`` is a dataset directory, a ``Dataset``, or a list of ``Episode``.
    ``recipe`` (default ``DataRecipe()``) says how to cut them; keyword fields
    (``noise_copies=0``, ``obs_horizon=3``, ...) override single fields of it.
    ``seed`` seeds the noisy copies. Failed episodes are skipped unless
    ``only_success=False``. ``episodes`` limits the demonstrations used: an int
    keeps the first n (after the success filter), a sequence keeps those episode
    indices. ``cameras`` names the recorded cameras whose frames the windows carry.
    """
    rep = make_representation(representation)
    cameras = tuple(cameras or ())
    recipe = (recipe or DataRecipe()).replace(**recipe_fields)
    obs_horizon, action_horizon = recipe.obs_horizon, recipe.action_horizon
    action_execute, subsample = recipe.action_execute, recipe.subsample
    noise_copies, noise_sigma = recipe.noise_copies, recipe.noise_sigma
    selection = episodes
    episodes, fps = _as_episodes(path)
    if only_success:
        episodes = [e for e in episodes if e.success]
    if isinstance(selection, (int, np.integer)) and not isinstance(selection, bool):
        if selection < 1 or selection > len(episodes):
            raise ValueError(f"episodes={selection} but the dataset has {len(episodes)} usable episodes")
        episodes = episodes[: int(selection)]
    elif selection is not None:
        wanted = [int(i) for i in selection]
        by_index = {e.index: e for e in episodes}
        missing = [i for i in wanted if i not in by_index]
        if missing:
            raise ValueError(f"episodes {missing} are not among the usable episodes {sorted(by_index)}")
        episodes = [by_index[i] for i in wanted]
    if not episodes:
        raise ValueError(f"{path}: no {'successful ' if only_success else ''}episodes")
    if cameras:
        _add_images(path, episodes)

    # Which segments, and do they agree on the affordance and tool?
    chosen = [(ep, seg) for ep in episodes for seg in ep.segments(task)]
    if not chosen:
        labels = sorted({s[0] for ep in episodes for s in ep.segments()})
        raise ValueError(f"task {task!r} has no segments; labels in the dataset: {labels}")
    pairs = {}
    for ep, (label, _, _) in chosen:
        spec = subtask_frames(ep, label)
        pairs.setdefault((spec["affordance"], spec["tool"]), set()).add(label)
    if len(pairs) > 1:
        raise ValueError(
            f"task={task!r} mixes sub-tasks with different affordance/tool frames "
            f"{ {f'{a}/{t}': sorted(v) for (a, t), v in pairs.items()} }; pick one with task="
        )
    (affordance, tool), labels = next(iter(pairs.items()))
    for ep in {id(ep): ep for ep, _ in chosen}.values():
        missing = [c for c in cameras if c not in ep.images]
        if missing:
            raise ValueError(f"episode {ep.index} has no images of camera(s) {missing} (recorded: "
                             f"{sorted(ep.images) or 'none'}); record with images (afford collect --images)")

    pad_before, pad_after = obs_horizon - 1, action_execute - 1 + recipe.end_windows
    rng = np.random.default_rng(seed)
    progress_rng = np.random.default_rng((int(seed), 1))  # its own stream: the pose noise stays as it is
    h = hashlib.sha256()
    # The recipe and the noise seed change the windows as much as the recording does.
    h.update(f"{sorted(recipe.to_dict().items())}|seed={int(seed) if noise_copies else 0}|".encode())
    out = {k: [] for k in ("obs", "act", "ep", "step", "seg", "copy", "XA", "XE", "frame")}
    frames: dict[str, list] = {c: [] for c in cameras}
    n_frames = 0
    anchors: list[Anchor] = []
    seg_lengths: list[int] = []
    grasps: list[np.ndarray] = []  # hand-to-tool poses of every clean step
    bearings: list[float] = []  # the affordance's bearing from the tool at each clean start
    reversals: dict[str, float] = {}  # the quickest change after a change, per way it goes
    for ep, (label, s, e) in chosen:
        spec = ep.subtasks[label]
        if fps:
            for way, gap in quickest_reversal(ep.gripper_cmd[s:e], fps).items():
                reversals[way] = min(reversals.get(way, gap), gap)
        for phase in range(subsample):
            idx = np.arange(s + phase, e, subsample)
            if len(idx) < 2:
                continue
            X_WT = ep.tools[spec["tool"]][idx]
            X_WA = ep.affordances[spec["affordance"]][idx]
            X_WE = ep.X_WE[idx]
            grip, target, cmd = ep.gripper[idx], ep.X_WE_target[idx], ep.gripper_cmd[idx]
            L = len(idx)
            win = window_indices(L, action_horizon, pad_before, pad_after)
            if len(win) == 0:
                continue
            progress = ep.progress(label, idx - s)
            # an episode's own progress labels are data too (linear ones follow from idx)
            own = (progress,) if (ep.extra.get("progress_knots") or {}).get(label) else ()
            _hash_segment(h, ep.index, label, idx, (X_WT, X_WA, X_WE, grip, target, cmd, *own))
            for cam in cameras:
                frames[cam].append(ep.images[cam][idx])
                h.update(cam.encode())
                h.update(np.ascontiguousarray(frames[cam][-1]).tobytes())
            seen_frames = n_frames + win[:, :obs_horizon]
            n_frames += L if cameras else 0
            holding = grip > GRIPPER_CLOSED  # after the release the tool lies where it was put
            if not np.array_equal(X_WT, X_WE) and holding.any():
                grasps.append((invert_pose(X_WE) @ X_WT)[holding])
            X_WT = seen_tools(X_WT, X_WE, grip)  # a released tool is seen carried by its last grasp
            seg_lengths.append(L)
            if phase == 0:
                bearings.append(_start_bearing(X_WA[0], X_WT[0]))
            ref = win[:, obs_horizon - 1]
            # where the hand carries the target, every copy sees it where the clean one does
            held = held_sources(X_WA, X_WE, grip)
            for c in range(noise_copies + 1):
                if c == 0:
                    nT, nA, nE = X_WT, X_WA, X_WE
                else:
                    nE = _perturb(X_WE, noise_sigma, rng)
                    nA = _perturb(X_WA, noise_sigma, rng)
                    # The EE used as tool is the same frame: keep it consistent.
                    nT = nE if np.array_equal(X_WT, X_WE) else _perturb(X_WT, noise_sigma, rng)
                nA = held_poses(nA, held)
                anchor = rep.anchor(nA[0], nT[0, :3, 3])
                states = rep.encode_state(anchor, nT, grip, nA, nE)
                acts = rep.encode_actions(
                    anchor, target[win], cmd[win], progress[win], nA[ref], nE[ref]
                )
                if recipe.progress_input:  # each observed step with its progress (noisy in copies)
                    seen = progress if c == 0 else np.clip(
                        progress + progress_rng.normal(0.0, recipe.progress_noise, L), 0.0, 1.0)
                    states = np.concatenate([states, seen[:, None]], axis=1)
                out["obs"].append(states[win[:, :obs_horizon]])
                out["act"].append(acts)
                out["ep"].append(np.full(len(win), -1 if ep.index is None else ep.index))
                out["step"].append(idx[ref])
                out["seg"].append(np.full(len(win), len(anchors)))
                out["copy"].append(np.full(len(win), c))
                out["XA"].append(nA[ref])
                out["XE"].append(nE[ref])
                out["frame"].append(seen_frames)
                anchors.append(anchor)
    if not out["obs"]:
        raise ValueError(
            f"no training windows: every segment of task {task!r} is shorter than "
            f"{action_horizon - pad_after} steps after subsampling by {subsample}"
        )
    return TrainingWindows(
        obs=np.concatenate(out["obs"]).astype(np.float32),
        actions=np.concatenate(out["act"]).astype(np.float32),
        representation=rep.name,
        state_dim=len(rep.observation_fields(recipe.progress_input)),
        task=task,
        affordance=affordance,
        tool=tool,
        data_hash=h.hexdigest(),
        episode_index=np.concatenate(out["ep"]).astype(np.int64),
        step_index=np.concatenate(out["step"]).astype(np.int64),
        segment_index=np.concatenate(out["seg"]).astype(np.int64),
        copy_index=np.concatenate(out["copy"]).astype(np.int64),
        ref_X_WA=np.concatenate(out["XA"]),
        ref_X_WE=np.concatenate(out["XE"]),
        anchors=anchors,
        fps=float(fps or 0.0) / subsample,
        subsample=int(subsample),
        obs_horizon=int(obs_horizon),
        action_horizon=int(action_horizon),
        action_execute=int(action_execute),
        segment_lengths=seg_lengths,
        tasks=sorted(labels),
        recipe=recipe,
        tool_grasp=average_poses(np.concatenate(grasps)) if grasps else None,
        affordance_bearing=_mean_or_none(bearings),
        quickest_reversal=reversals,
        frames={c: np.concatenate(v) for c, v in frames.items()},
        frame_index=np.concatenate(out["frame"]).astype(np.int64) if cameras else None,
    )


def quickest_reversal(commands, fps: float) -> dict[str, float]:
    """``{way: seconds}``: per way the gripper goes (``"open"``, ``"close"``), the shortest
    time in ``commands`` (recorded at ``fps``) from a change to the next, made that way."""
    closed = np.asarray(commands, dtype=np.float64) >= GRIPPER_CLOSE_COMMAND  # as the runner's latch
    at = np.flatnonzero(closed[1:] != closed[:-1]) + 1  # the steps a change takes effect
    out: dict[str, float] = {}
    for before, after in zip(at[:-1], at[1:], strict=True):
        way, gap = ("close" if closed[after] else "open"), float(after - before) / float(fps)
        out[way] = min(out.get(way, gap), gap)
    return out


def _start_bearing(X_WA, X_WT) -> float:
    try:
        return bearing(X_WA, X_WT[:3, 3])
    except ValueError:
        return float("nan")


def _mean_or_none(bearings) -> float | None:
    try:
        return mean_bearing(bearings)
    except ValueError:  # none, a start without a bearing, or bearings that cancel out
        return None


def subtask_frames(ep, label: str) -> dict:
    """The sub-task's affordance/tool names, checked to be recorded in the episode."""
    spec = ep.subtasks.get(label)
    if not isinstance(spec, dict) or not {"affordance", "tool"} <= set(spec):
        raise ValueError(f"episode {ep.index}: sub-task {label!r} does not name its affordance and tool")
    for what, names in (("affordance", ep.affordances), ("tool", ep.tools)):
        if spec[what] not in names:
            raise ValueError(f"episode {ep.index}: sub-task {label!r} names {what} {spec[what]!r}, "
                             f"which the episode does not record (recorded: {sorted(names)})")
    return spec
