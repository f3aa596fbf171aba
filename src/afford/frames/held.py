"""Where a policy sees its target object while the hand carries it, and its tool once
the hand has let go of it.

Every representation whose origin follows the affordance (``p_WO(t) = p_WA(t)``)
would hide a lift: once the hand holds the target object (T1's cup by its handle,
T3's teapot, T6's spoon), the affordance moves with the hand, so the tool's pose in
the frame stays the same however high the object goes, and neither the next motion
nor the self-progress can be read from the state. So while the gripper is closed and
the target object moves with the hand, the affordance's *position* stays where it was
when the gripper closed; its orientation stays live (a turned cup is still seen
turning). A target the hand does not carry (T2's saucer, T4's cup) is followed as
before, so a moved target is still tracked.

:class:`AffordanceHold` does this one observation at a time (the runner);
:func:`held_sources` does it for a recorded sequence (the datasets), so the two agree.

The tool has the opposite problem. A tool the hand lets go of (T7's spoon, laid on the
saucer) lies still, so the hand's last moves (lifting off it) leave the state the same:
a policy shown that state chunk after chunk cannot tell how far it has lifted, and T7's
learned stir bobbed above the laid spoon with its progress stuck at 0.9 until the time
limit. So once the hand opens, the tool is shown where the grasp it was last held by
would carry it: ``X_WE X_ET``, the hand with an invisible copy of the tool. While the
hand is closed, and for a tool never held, the tool is shown where it is.
:class:`ToolRelease` does this at run time and :func:`seen_tools` for a recorded sequence.
"""

from __future__ import annotations

import numpy as np

from afford.frames.se3 import invert_pose, rotation_angle

GRIPPER_CLOSED = 0.5  # gripper state above which the hand counts as closed (here and in the runner)
# A gripper command at or above it closes the hand: the runner's latch binarises commands
# so, and the demonstrations' reversals are read from commands binarised the same way.
GRIPPER_CLOSE_COMMAND = 0.5
# How far the target may move relative to the hand and still count as carried: a grasped
# handle settles by a millimetre or two; a static target seen from a moving hand, or a
# cup turned by pinching its wall (it slides in the fingers), leaves these within a few
# steps, and from then on it is followed until the hand opens again.
CARRIED_POSITION_TOL = 0.008  # metres
CARRIED_ROTATION_TOL = np.radians(8.0)


class AffordanceHold:
    """``seen(X_WA, X_WE, gripper)`` -> the affordance pose a policy is shown.

    One instance per sub-task run. Calling it again with the same observation gives
    the same answer, so callers may ask once per encoding.
    """

    def __init__(self):
        self._closed = None  # (X_EA, p_WA) when the gripper closed
        self._slipped = False  # the target left the hand's grip since: follow it

    @property
    def closed_reach(self) -> float | None:
        """Metres from the hand to the target when the gripper closed; ``None`` while it is
        open (as of the last observation this was asked about)."""
        return None if self._closed is None else float(np.linalg.norm(self._closed[0][:3, 3]))

    def holds(self, X_WA, X_WE, gripper) -> bool:
        """Whether the position shown is the one the target had when the gripper closed."""
        if float(gripper) <= GRIPPER_CLOSED:
            self._closed, self._slipped = None, False
            return False
        X_EA = invert_pose(X_WE) @ np.asarray(X_WA, dtype=np.float64)
        if self._closed is None:
            self._closed = (X_EA, np.array(X_WA, dtype=np.float64)[:3, 3])
        self._slipped = self._slipped or not carried(self._closed[0], X_EA)
        return not self._slipped

    def __call__(self, X_WA, X_WE, gripper) -> np.ndarray:
        seen = np.array(X_WA, dtype=np.float64, copy=True)
        if self.holds(X_WA, X_WE, gripper):
            seen[:3, 3] = self._closed[1]
        return seen


def carried(X_EA0: np.ndarray, X_EA: np.ndarray) -> bool:
    """Whether the target kept its pose in the hand since ``X_EA0`` (it moves with the hand)."""
    moved = float(np.linalg.norm(X_EA[:3, 3] - X_EA0[:3, 3]))
    turned = float(rotation_angle(X_EA0[:3, :3], X_EA[:3, :3]))
    return moved <= CARRIED_POSITION_TOL and turned <= CARRIED_ROTATION_TOL


def held_sources(X_WA, X_WE, gripper) -> np.ndarray:
    """For a sequence ``(T, 4, 4)``, ``(T, 4, 4)``, ``(T,)``: the index of the step whose
    affordance position each step is shown (its own, unless the hand carries the target),
    step by step as :class:`AffordanceHold` decides at run time.

    Indices rather than poses, so that noisy copies of a demonstration can take their
    positions from the same steps as the clean one.
    """
    X_WA, X_WE, gripper = _sequences("held_sources", X_WA, X_WE, gripper)
    sources = np.arange(len(X_WA))
    hold, closed_at = AffordanceHold(), None
    for t in range(len(X_WA)):
        closed_at = None if gripper[t] <= GRIPPER_CLOSED else (t if closed_at is None else closed_at)
        if hold.holds(X_WA[t], X_WE[t], gripper[t]):
            sources[t] = closed_at
    return sources


def held_poses(X_WA, sources) -> np.ndarray:
    """``X_WA`` with each step's position taken from ``sources`` (see :func:`held_sources`)."""
    seen = np.array(X_WA, dtype=np.float64, copy=True)
    seen[:, :3, 3] = seen[sources, :3, 3]
    return seen


def seen_affordances(X_WA, X_WE, gripper) -> np.ndarray:
    """A recorded sequence's affordance poses as a policy is shown them."""
    return held_poses(X_WA, held_sources(X_WA, X_WE, gripper))


class ToolRelease:
    """``seen(X_WT, X_WE, gripper)`` -> the tool pose a policy is shown (module docstring).

    One instance per sub-task run. :attr:`grasp` is the hand-to-tool pose ``X_ET`` the
    tool is held by now, or was last held by once released (``None`` before it was held):
    the grasp the runner's tool retargeting corrects for. A tool that is the hand itself
    is shown as it is.
    """

    def __init__(self):
        self.grasp = None

    def __call__(self, X_WT, X_WE, gripper) -> np.ndarray:
        X_WT = np.array(X_WT, dtype=np.float64, copy=True)
        X_WE = np.asarray(X_WE, dtype=np.float64)
        if np.array_equal(X_WT, X_WE):
            return X_WT
        if float(gripper) > GRIPPER_CLOSED:  # NaN counts as open
            self.grasp = invert_pose(X_WE) @ X_WT
            return X_WT
        return X_WT if self.grasp is None else X_WE @ self.grasp


def seen_tools(X_WT, X_WE, gripper) -> np.ndarray:
    """A recorded sequence's tool poses ``(T, 4, 4)`` as a policy is shown them, step by
    step as :class:`ToolRelease` decides at run time."""
    X_WT, X_WE, gripper = _sequences("seen_tools", X_WT, X_WE, gripper)
    if np.array_equal(X_WT, X_WE):
        return X_WT.copy()
    release = ToolRelease()
    return np.stack([release(X_WT[t], X_WE[t], gripper[t]) for t in range(len(X_WT))])


def _sequences(caller: str, X_W, X_WE, gripper):
    """``(T, 4, 4)``, ``(T, 4, 4)``, ``(T,)`` float64 arrays, or ``ValueError`` naming ``caller``."""
    X_W = np.asarray(X_W, dtype=np.float64)
    X_WE = np.asarray(X_WE, dtype=np.float64)
    gripper = np.asarray(gripper, dtype=np.float64)
    if X_W.shape != X_WE.shape or X_W.ndim != 3 or gripper.shape != X_W.shape[:1]:
        raise ValueError(f"{caller} takes (T, 4, 4), (T, 4, 4), (T,); got {X_W.shape}, "
                         f"{X_WE.shape}, {gripper.shape}")
    return X_W, X_WE, gripper
