"""State/action representations: the paper's oriented frame and its baselines.

Every representation expresses poses in one *reference frame* R and differs
only in how R is chosen (``reference``):

==================  ==========================================================
``oriented``        R_WO anchored toward the tool at t0, turned about world z
                    only (gravity-aligned, as the authors' released code);
                    origin follows p_WA(t)
``oriented_paper``  as ``oriented``, with Algorithm 1's minimal rotation
``affordance``      R_WA(t0) anchored (no R_align), origin follows p_WA(t)
``end_effector``    the end-effector frame E at the observation time
``global``          the world frame W
``image``           the image-based baseline's: the end-effector frame E at the
                    observation time for actions (as UMI), and a state that sees no
                    object, only the hand (its pose in W and the gripper); the policy
                    sees the objects in camera images (``afford.policy.vision``)
==================  ==========================================================

``oriented`` is the gravity-aligned variant because the minimal rotation keeps a
twist about the funnel axis that follows a symmetric object's arbitrary yaw (the
saucer); measured in Table 1 (T2 16/20 vs 9/20). The paper's variant stays as the
ablation ``oriented_paper``.

State (19-D): ``p_RT`` (3), ``R_RT`` as 6D (6), gripper state (1), ``R_RA`` as
6D (6), and the tool's offset from the affordance at the contact's scale,
``tanh((p_RT - p_RA) / NEAR_SCALE)`` (3). Baselines (every representation but the
oriented ones) also carry the target object position ``p_RA`` (3) before it -> 22-D,
as in the paper.

The contact-scale offset adds no information (it is a function of ``p_RT`` and
``p_RA``) but resolution: normalised over a demonstration that starts 40 cm away, the
4 cm between T1's pinch on the cup's wall and its grasp of the handle was a tenth of
the position's range, and the learned T1 lifted unseen cups by the wall it had pinched
(docs/journal.md, issue 59). Squashed at 4 cm, the two lie far apart.

Action step (11-D): ``p_RE`` (3), ``R_RE`` as 6D (6), gripper command (1),
self-progress (1). Actions of a chunk share the reference of the observation
they were predicted from; ``decode_actions`` returns world-frame EE targets.

``image`` (10-D state): ``p_WE`` (3), ``R_WE`` as 6D (6), gripper state (1). The hand's
pose is in W because the cameras are fixed in W: the policy can relate what it sees to
where its hand is, as Diffusion Policy's image policies do with their proprioception.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from afford.frames.oriented import OrientedAffordanceFrame
from afford.frames.rotations import matrix_from_rot6d, rot6d_from_matrix
from afford.frames.se3 import check_pose, check_vector, invert_pose, make_pose

ACTION_DIM = 11
ACTION_HORIZON = 16  # predicted per chunk
ACTION_EXECUTE = 8  # executed per chunk (receding horizon)
OBS_HISTORY = 2
REPRESENTATIONS = ("oriented", "affordance", "end_effector", "global")
ALL_REPRESENTATIONS = REPRESENTATIONS + ("oriented_paper", "image")
# Representations whose policy also sees camera images (and whose state sees no object).
IMAGE_REPRESENTATIONS = ("image",)
# Names that meant something else before: a clear error instead of a silent change of frame.
RENAMED_REPRESENTATIONS = {
    "oriented_gravity": "the gravity-aligned frame is now called 'oriented' "
                        "(the paper's minimal rotation is 'oriented_paper')",
}

# Slices of an action step, for readers of raw action arrays.
ACTION_POSITION = slice(0, 3)
ACTION_ROT6D = slice(3, 9)
ACTION_GRIPPER = 9
ACTION_PROGRESS = 10

# What each dimension of a state or action step holds (the normaliser scales each kind
# its own way, afford.data.normalize): a position in metres, an entry of a 6D rotation
# (already in [-1, 1]), a quantity defined on [0, 1] (gripper, progress), or a bounded
# feature scaled to the range the demonstrations span (the contact-scale offset).
POSITION, ROT6D, UNIT, RANGE = "position", "rot6d", "unit", "range"
FIELD_KINDS = (POSITION, ROT6D, UNIT, RANGE)
# Metres at which the tool's offset from the affordance is squashed (module docstring).
NEAR_SCALE = 0.04
ACTION_FIELDS = (POSITION,) * 3 + (ROT6D,) * 6 + (UNIT, UNIT)


def _checked_gripper(gripper, shape) -> np.ndarray:
    """The gripper states as float64 of ``shape`` (one per pose), all finite."""
    gripper = np.asarray(gripper, dtype=np.float64)
    if gripper.shape != shape:
        raise ValueError(f"gripper must have shape {shape}, got {gripper.shape}")
    if not np.all(np.isfinite(gripper)):
        raise ValueError("gripper state contains NaN or inf")
    return gripper


@dataclass(frozen=True)
class Anchor:
    """What a representation fixed at sub-task start.

    ``R_WR`` is the anchored rotation of the reference frame (``None`` where the
    reference is not anchored: end-effector and global frames).
    """

    X_WA0: np.ndarray
    p_WT0: np.ndarray
    R_WR: np.ndarray | None


@dataclass(frozen=True)
class DecodedActions:
    """World-frame end-effector targets, gripper commands and progress of a chunk."""

    X_WE: np.ndarray  # (..., N, 4, 4)
    gripper: np.ndarray  # (..., N)
    progress: np.ndarray  # (..., N)


class Representation:
    """Base class: subclasses define ``reference`` (and ``_anchor_rotation``)."""

    name: str = ""
    includes_target_position: bool = True

    @property
    def state_dim(self) -> int:
        return len(self.state_fields)

    @property
    def action_dim(self) -> int:
        return ACTION_DIM

    @property
    def state_fields(self) -> tuple[str, ...]:
        """The kind of each state dimension: ``p_RT``, ``R_RT``, gripper, ``R_RA`` [, ``p_RA``],
        the contact-scale offset."""
        fields = (POSITION,) * 3 + (ROT6D,) * 6 + (UNIT,) + (ROT6D,) * 6
        return fields + ((POSITION,) * 3 if self.includes_target_position else ()) + (RANGE,) * 3

    @property
    def state_names(self) -> list[str]:
        """A name per state dimension (a dataset's column names)."""
        six = [f"6d.{i}" for i in range(6)]
        names = ([f"p_RT.{a}" for a in "xyz"] + [f"R_RT.{s}" for s in six] + ["gripper"]
                 + [f"R_RA.{s}" for s in six])
        if self.includes_target_position:
            names += [f"p_RA.{a}" for a in "xyz"]
        return names + [f"near_RT.{a}" for a in "xyz"]

    @property
    def action_fields(self) -> tuple[str, ...]:
        return ACTION_FIELDS

    def observation_fields(self, progress_input: bool = False) -> tuple[str, ...]:
        """The kind of each dimension a policy is conditioned on, per observed step: the state,
        then, for a policy trained with ``progress_input``, the self-progress it predicted for
        that step (its memory of how far the sub-task has got; docs/policy.md)."""
        return self.state_fields + ((UNIT,) if progress_input else ())

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r})"

    # -- anchoring -----------------------------------------------------------------
    def _anchor_rotation(self, X_WA: np.ndarray, p_WT: np.ndarray) -> np.ndarray | None:
        return None

    def anchor(self, X_WA, p_WT) -> Anchor:
        """Fix the reference at sub-task start from ``X_WA(t0)`` and tool origin ``p_WT(t0)``."""
        X_WA = check_pose(X_WA, "X_WA")
        p_WT = check_vector(p_WT, "p_WT")
        if X_WA.shape != (4, 4) or p_WT.shape != (3,):
            raise ValueError(f"anchor takes one pose and one point, got {X_WA.shape}, {p_WT.shape}")
        return Anchor(X_WA0=X_WA, p_WT0=p_WT, R_WR=self._anchor_rotation(X_WA, p_WT))

    def reference(self, anchor: Anchor, X_WA, X_WE) -> np.ndarray:
        """``X_WR`` (..., 4, 4) for the given current affordance and EE poses."""
        raise NotImplementedError

    # -- encoding ------------------------------------------------------------------
    def encode_state(self, anchor: Anchor, X_WT, gripper, X_WA, X_WE) -> np.ndarray:
        """States (..., state_dim) from world poses of tool, affordance and EE."""
        X_WT = check_pose(X_WT, "X_WT")
        X_WA = check_pose(X_WA, "X_WA")
        X_WE = check_pose(X_WE, "X_WE")
        gripper = _checked_gripper(gripper, X_WT.shape[:-2])
        X_RW = invert_pose(self.reference(anchor, X_WA, X_WE))
        X_RT = X_RW @ X_WT
        X_RA = X_RW @ X_WA
        parts = [
            X_RT[..., :3, 3],
            rot6d_from_matrix(X_RT[..., :3, :3]),
            gripper[..., None],
            rot6d_from_matrix(X_RA[..., :3, :3]),
        ]
        if self.includes_target_position:
            parts.append(X_RA[..., :3, 3])
        parts.append(np.tanh((X_RT[..., :3, 3] - X_RA[..., :3, 3]) / NEAR_SCALE))
        return np.concatenate(parts, axis=-1)

    def encode_actions(self, anchor: Anchor, X_WE_target, gripper_cmd, progress, X_WA, X_WE) -> np.ndarray:
        """Action steps (..., N, 11) from world-frame EE targets.

        ``X_WA``/``X_WE`` are the poses at the observation the chunk is predicted
        from (shape (..., 4, 4), one per chunk).
        """
        X_WE_target = check_pose(X_WE_target, "X_WE_target")
        gripper_cmd = np.asarray(gripper_cmd, dtype=np.float64)
        progress = np.asarray(progress, dtype=np.float64)
        for name, arr in (("gripper_cmd", gripper_cmd), ("progress", progress)):
            if arr.shape != X_WE_target.shape[:-2]:
                raise ValueError(f"{name} must have shape {X_WE_target.shape[:-2]}, got {arr.shape}")
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"{name} contains NaN or inf")
        X_RW = invert_pose(self.reference(anchor, check_pose(X_WA, "X_WA"), check_pose(X_WE, "X_WE")))
        X_RE = X_RW[..., None, :, :] @ X_WE_target
        return np.concatenate(
            [
                X_RE[..., :3, 3],
                rot6d_from_matrix(X_RE[..., :3, :3]),
                gripper_cmd[..., None],
                progress[..., None],
            ],
            axis=-1,
        )

    def decode_actions(self, anchor: Anchor, actions, X_WA, X_WE) -> DecodedActions:
        """World-frame EE targets from predicted action steps (..., N, 11)."""
        actions = check_vector(actions, "actions", dim=ACTION_DIM)
        if actions.ndim < 2:
            raise ValueError(f"actions must have shape (..., N, {ACTION_DIM}), got {actions.shape}")
        X_WR = self.reference(anchor, check_pose(X_WA, "X_WA"), check_pose(X_WE, "X_WE"))
        X_RE = make_pose(matrix_from_rot6d(actions[..., ACTION_ROT6D]), actions[..., ACTION_POSITION])
        return DecodedActions(
            X_WE=X_WR[..., None, :, :] @ X_RE,
            gripper=actions[..., ACTION_GRIPPER].copy(),
            progress=actions[..., ACTION_PROGRESS].copy(),
        )


class OrientedRepresentation(Representation):
    """Ours: the oriented affordance frame (gravity-aligned by default, or the paper's)."""

    includes_target_position = False

    def __init__(self, variant: str = "gravity"):
        self.variant = variant
        self.name = "oriented" if variant == "gravity" else f"oriented_{variant}"

    def _anchor_rotation(self, X_WA, p_WT):
        return OrientedAffordanceFrame.anchor(X_WA, p_WT, variant=self.variant).R_WO

    def reference(self, anchor, X_WA, X_WE):
        return make_pose(anchor.R_WR, X_WA[..., :3, 3])


class AffordanceRepresentation(Representation):
    """Baseline: the affordance frame anchored at t0 without the turn toward the tool."""

    name = "affordance"

    def _anchor_rotation(self, X_WA, p_WT):
        return X_WA[:3, :3].copy()

    def reference(self, anchor, X_WA, X_WE):
        return make_pose(anchor.R_WR, X_WA[..., :3, 3])


class EndEffectorRepresentation(Representation):
    """Baseline: everything relative to the end effector at the observation time."""

    name = "end_effector"

    def reference(self, anchor, X_WA, X_WE):
        return np.array(X_WE, dtype=np.float64)


class GlobalRepresentation(Representation):
    """Baseline: everything in the world frame."""

    name = "global"

    def reference(self, anchor, X_WA, X_WE):
        return np.broadcast_to(np.eye(4), np.broadcast_shapes(X_WA.shape, X_WE.shape)).copy()


class ImageRepresentation(EndEffectorRepresentation):
    """Baseline: an image-based policy's proprioception. Actions relative to the end
    effector at the observation time (as UMI); the state is the hand alone, so the target
    object is known only from the cameras."""

    name = "image"
    includes_target_position = False

    @property
    def state_fields(self) -> tuple[str, ...]:
        return (POSITION,) * 3 + (ROT6D,) * 6 + (UNIT,)

    @property
    def state_names(self) -> list[str]:
        return [f"p_WE.{a}" for a in "xyz"] + [f"R_WE.6d.{i}" for i in range(6)] + ["gripper"]

    def encode_state(self, anchor: Anchor, X_WT, gripper, X_WA, X_WE) -> np.ndarray:
        X_WE = check_pose(X_WE, "X_WE")
        gripper = _checked_gripper(gripper, X_WE.shape[:-2])
        return np.concatenate([X_WE[..., :3, 3], rot6d_from_matrix(X_WE[..., :3, :3]), gripper[..., None]], axis=-1)


def make_representation(name: str) -> Representation:
    """Representation by name: one of ``ALL_REPRESENTATIONS``."""
    factories = {
        "oriented": lambda: OrientedRepresentation("gravity"),
        "oriented_paper": lambda: OrientedRepresentation("paper"),
        "affordance": AffordanceRepresentation,
        "end_effector": EndEffectorRepresentation,
        "global": GlobalRepresentation,
        "image": ImageRepresentation,
    }
    if name in RENAMED_REPRESENTATIONS:
        raise ValueError(f"representation {name!r} was renamed: {RENAMED_REPRESENTATIONS[name]}")
    if name not in factories:
        raise ValueError(f"unknown representation {name!r}; choose one of {ALL_REPRESENTATIONS}")
    return factories[name]()


def progress_labels(T: int) -> np.ndarray:
    """Self-progress of a T-step demonstration: ``t / (T - 1)``, linear 0 -> 1."""
    if int(T) != T or T < 2:
        raise ValueError(f"a demonstration needs at least 2 steps for progress labels, got T={T}")
    return np.linspace(0.0, 1.0, int(T))
