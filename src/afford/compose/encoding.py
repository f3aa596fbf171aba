"""One sub-task's observations as its policy sees them, and its actions back as hand targets.

:class:`ObservationEncoder` anchors the representation's frame at the sub-task's start
and encodes each observation in it: the affordance turned to the demonstrations' bearing
if round (``symmetric_affordance``) and held where the gripper closed while the hand
carries it (``afford.frames.AffordanceHold``), the tool carried by its last grasp once
let go (``afford.frames.ToolRelease``), and, for a policy trained with
``progress_input``, its own last predicted progress. It keeps the policy's observation
history (with each observed step's camera frames, for an image-based policy) and decodes
the policy's actions in the same frame. :class:`ToolRetarget` moves each decoded hand
target so that the tool held now lands where the demonstrations' grasp would have put it.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from afford.frames import (
    GRIPPER_CLOSED,
    OBS_HISTORY,
    AffordanceHold,
    ToolRelease,
    bearing,
    invert_pose,
    rotation_angle,
    turned_about_axis,
    wrap_angle,
)

# Metres the affordance may move between two observations, apart from the tool, before it
# counts as moved by someone else (a push, not the hand dragging or carrying it): 0.3 m/s.
PUSH_JUMP = 0.03
# A push turns the affordance less than this; one turned further (a cup turned back while
# its handle was being turned) keeps its frame: the anchored bearing is where it must face.
PUSH_MAX_TURN = np.radians(10.0)
# Fingers that close this near the affordance (metres, from the hand) closed on the target
# itself: T1's pinch closes 5-7 cm from the handle, a grasp at it; a hand that carries the
# cup to its saucer starts T2 18-35 cm from the saucer (the demonstrations).
GRASP_REACH = 0.10


class ObservationEncoder:
    """One sub-task's frame, observation encoding and observation history.

    ``representation`` is an :func:`afford.frames.make_representation`; ``step`` the
    sub-task (its ``affordance``, ``tool`` and ``symmetric_affordance``); ``horizon`` the
    policy's observation history (``obs_horizon``); ``remembers``: the policy is shown its
    own last predicted progress with each state (``progress_input``); ``cameras``: the
    cameras whose frames an image-based policy sees with each state.
    """

    def __init__(self, representation, step, horizon: int = OBS_HISTORY, remembers: bool = False,
                 cameras=()):
        self.representation = representation
        self.step = step
        self.horizon = horizon
        self.remembers = remembers
        self.anchor = None  # the representation's anchor, fixed by anchor_at
        self.turn = 0.0  # radians a round affordance is shown turned about its axis (fixed at the anchor)
        self.memory = 0.0  # the progress predicted for the step just executed (0 before the first)
        self.history: deque | None = None
        self.cameras = tuple(cameras)
        self.frames: deque | None = None  # the observed steps' camera frames, beside history
        self._seen: dict = {}  # the frames of the state encoded last
        self._held = AffordanceHold()  # where the policy is shown a target the hand carries
        self._tool = ToolRelease()  # where it is shown a tool the hand has let go of
        self._last = None  # (the affordance's pose, the tool's position) at the last encoding
        self.pushed = 0.0  # metres the last encoding found the affordance pushed (0: not)

    @property
    def grasp(self) -> np.ndarray | None:
        """The hand-to-tool grasp ``X_ET`` held now, or last held (``ToolRelease.grasp``)."""
        return self._tool.grasp

    def affordance(self, state) -> np.ndarray:
        """The affordance pose the policy is shown: turned if round, held if carried."""
        X_WA = state.affordances[self.step.affordance]
        return self._held(turned_about_axis(X_WA, self.turn) if self.turn else X_WA, state.X_WE, state.gripper)

    def turn_to(self, demo_bearing, state) -> float:
        """Fix the turn a round affordance is shown with (:func:`symmetric_turn`); returns it."""
        self.turn = symmetric_turn(demo_bearing, state, self.step)
        return self.turn

    def anchor_at(self, state) -> None:
        """Anchor the frame at the affordance as shown and the tool's position now
        (``ValueError`` if it cannot be)."""
        self.anchor = self.representation.anchor(self.affordance(state), state.tools[self.step.tool][:3, 3])

    def encode(self, state) -> np.ndarray | None:
        """``state`` in the anchored frame, as the policy is shown it; ``None`` if it cannot
        be encoded (a degenerate pose, a non-finite result).

        An affordance that moved more than ``PUSH_JUMP`` since the last observation while
        the tool did not move with it, turning less than ``PUSH_MAX_TURN`` (someone pushed
        the saucer away; not a cup turned back, whose handle must still face the anchored
        bearing), starts the sub-task afresh from here: the frame is anchored again, turned
        toward the tool as at a start, and the history holds only this state (``pushed``
        says how far; the runner then re-plans). Anchored as it was, the push showed the cup
        beside the saucer's line from the tool, where no demonstration had been, and the
        progress did not answer it. While the hand's own fingers are closed on the target
        (:meth:`_hand_on_target`), what moves it is the hand, so nothing is a push."""
        try:
            X_WA = self.affordance(state)
            X_WT = self._tool(state.tools[self.step.tool], state.X_WE, state.gripper)
            jump, self.pushed = self._push_since_last(X_WA, X_WT[:3, 3]), 0.0
            if jump > PUSH_JUMP and self.anchor is not None and not self._hand_on_target(state):
                self.anchor_at(state)
                self.history, self.pushed = None, jump
            obs = self.representation.encode_state(self.anchor, X_WT, state.gripper, X_WA, state.X_WE)
        except ValueError:
            return None
        if not np.all(np.isfinite(obs)):
            return None
        self._seen = {cam: state.images[cam] for cam in self.cameras}
        return np.append(obs, self.memory) if self.remembers else obs

    def _hand_on_target(self, state) -> bool:
        """Whether the fingers are closed on the target itself: the tool is the bare hand, and
        they closed (or were first seen closed) within ``GRASP_REACH`` of the affordance (as
        the affordance hold noted when :meth:`affordance` showed it this observation). A
        cup pinched by its wall slides and jumps as it turns; taken for a push, the frame was
        anchored afresh mid-turn and T1 lost unseen cups to it (docs/journal.md, "A pinched
        cup is not pushed"). A person does not push what the fingers hold."""
        if not float(state.gripper) > GRIPPER_CLOSED:  # NaN counts as open
            return False
        return self._held.closed_reach <= GRASP_REACH and np.array_equal(state.tools[self.step.tool], state.X_WE)

    def _push_since_last(self, X_WA: np.ndarray, p_WT: np.ndarray) -> float:
        """Metres the affordance moved since the last observation, and apart from the tool
        (the least of the two: the hand may be quick, or carry it); 0 if it turned
        ``PUSH_MAX_TURN`` or more, or a pose is not finite. Remembers this observation's."""
        last, self._last = self._last, (X_WA.copy(), np.array(p_WT, dtype=np.float64))
        if last is None or not (np.all(np.isfinite(X_WA)) and np.all(np.isfinite(p_WT))):
            return 0.0
        X_last, p_last = last
        if rotation_angle(X_WA[:3, :3], X_last[:3, :3]) >= PUSH_MAX_TURN:
            return 0.0  # turned, not pushed away
        moved = X_WA[:3, 3] - X_last[:3, 3]
        return min(float(np.linalg.norm(moved)), float(np.linalg.norm(moved - (p_WT - p_last))))

    def remember(self, progress: float) -> None:
        """The progress predicted for the step just executed, shown with the next states."""
        self.memory = progress

    def begin(self, encoded: np.ndarray) -> None:
        """Fill the history with ``encoded`` if it is empty (the sub-task's first encoding);
        later observations enter it by :meth:`push` only."""
        if self.history is None:
            self.history = deque([encoded] * self.horizon, maxlen=self.horizon)
            self.frames = deque([self._seen] * self.horizon, maxlen=self.horizon)

    def push(self, encoded: np.ndarray) -> None:
        """``encoded`` (the state :meth:`encode` gave last) enters the history, with its frames
        (or fills it, after a push started the sub-task afresh)."""
        if self.history is None:
            return self.begin(encoded)
        self.history.append(encoded)
        self.frames.append(self._seen)

    def missing_cameras(self, state) -> list[str]:
        """The cameras the policy sees that ``state`` carries no frame of."""
        return [cam for cam in self.cameras if cam not in getattr(state, "images", {})]

    def observed(self) -> tuple[np.ndarray, dict | None]:
        """What the policy acts on: the state history, and the frames of its steps (camera ->
        (horizon, H, W, 3)) for an image-based policy, else None."""
        if not self.cameras:
            return self.window(), None
        return self.window(), {cam: np.stack([f[cam] for f in self.frames]) for cam in self.cameras}

    def window(self) -> np.ndarray:
        """The observation history the policy acts on, ``(horizon, state_dim)``."""
        return np.stack(self.history)

    def decode(self, actions: np.ndarray, state):
        """The policy's actions as world-frame hand targets, gripper and progress
        (``DecodedActions``), against the affordance as shown in ``state``."""
        return self.decoder(state)(actions)

    def decoder(self, state):
        """``decode`` against ``state`` as it is now, for actions that arrive later (a chunk
        predicted while the robot moves on): the affordance as shown is fixed here."""
        X_WA, X_WE, anchor = self.affordance(state), np.array(state.X_WE, dtype=np.float64), self.anchor
        return lambda actions: self.representation.decode_actions(anchor, actions, X_WA, X_WE)


class ToolRetarget:
    """Hand targets that put the tool held now where the demonstrations' grasp would have.

    The policy's action is the hand's pose; with the demonstrations' mean grasp ``X_ET``
    of the tool (``demo_grasp``, ``Policy.tool_grasp``) that hand pose means a tool pose,
    and with the grasp held now (``grasp_now``, measured in this observation:
    ``ToolRelease.grasp``) the hand must go to ``X_WE' = X_WE X_ET(demo) X_ET(now)^-1`` to
    reach it. A teapot whose spout sits 2 cm nearer its handle, a grasp a few mm off: the
    tool still follows the demonstrated path. Once the hand has let go of the tool (the
    spoon laid on the saucer), ``grasp_now`` is the grasp it was last held by: the hand
    backs off as the demonstrations' did from where they let go, and the correction does
    not vanish at the release (it did: T7's hand then jumped 4-5 cm sideways above the
    laid spoon). Unchanged where the tool is the hand, the checkpoint has no grasp, the
    sub-task says ``retarget_tool = false`` (``enabled``), or the tool has not been held
    (``grasp_now`` None).
    """

    def __init__(self, demo_grasp, enabled: bool = True):
        self.demo_grasp = None if demo_grasp is None else np.asarray(demo_grasp)
        self.enabled = enabled

    def __call__(self, X_WE_targets: np.ndarray, grasp_now) -> np.ndarray:
        if self.demo_grasp is None or grasp_now is None or not self.enabled:
            return X_WE_targets
        return X_WE_targets @ (self.demo_grasp @ invert_pose(np.asarray(grasp_now)))


def symmetric_turn(demo_bearing, state, step) -> float:
    """Radians to turn a round affordance about its own z axis so that it shows, from the tool,
    the bearing its demonstrations had (``demo_bearing``, :func:`afford.frames.bearing`).

    A cup's opening is round: a pour or a stir does not care where its handle points, but
    the state holds the cup's whole orientation, and demonstrations staged alike all show
    one bearing (T7's ten: 103-110 deg). A cup left turned 20 deg by earlier sub-tasks is
    shown as they had it. 0 where the sub-task does not say ``symmetric_affordance``, the
    checkpoint has no bearing, or this scene has none (a tool straight above the affordance).
    """
    if demo_bearing is None or not step.symmetric_affordance:
        return 0.0
    try:  # the observation was checked before the anchor (observation_problem)
        now = bearing(state.affordances[step.affordance], state.tools[step.tool][:3, 3])
    except ValueError:  # no horizontal direction: no bearing to turn to
        return 0.0
    return wrap_angle(float(demo_bearing) - now)
