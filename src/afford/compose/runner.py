"""Progress-arbitrated execution of independent sub-policies (paper Sec. 3.2).

For each sub-task of a spec: anchor the representation's frame from the current
affordance and tool poses, then run the policy with receding-horizon execution
(predict 16, execute 8) at the robot's control rate. Actions are decoded into
world-frame EE targets, checked by :class:`SafetyFilter`, turned into base-frame
targets and sent. When the predicted self-progress of the executed steps, its
rises limited to ``safety.progress_rise`` a step, stays at or above the
sub-task's threshold for ``debounce`` consecutive steps (default 1: the first
crossing switches), the next sub-task's frame is anchored and its policy takes
over -- no separate arbitration policy. A sub-task marked ``home_first`` begins with
the robot's own move to its homed pose (``Robot.home``), where its demonstrations began.
Where the tool is an object in the hand and the checkpoint records the demonstrations'
grasp of it (``Policy.tool_grasp``), each hand target is moved so that the tool held now
lands where the demonstrations' grasp would have put it (``retarget_tool``); once the
hand lets go of it, the policy sees the tool carried by the grasp it was last held by
(``afford.frames.ToolRelease``), and the hand's targets keep that grasp's correction. A policy
trained with ``progress_input`` gets its own last predicted progress with each state.
A sub-task whose affordance is round about its own z axis (``symmetric_affordance``) shows
the policy that affordance turned about its axis to the bearing its demonstrations had
(``Policy.affordance_bearing``), fixed at the anchor (``symmetric_turn``).
"""

from __future__ import annotations

from collections import deque
from dataclasses import asdict, dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from afford.compose.rate import at_rate
from afford.compose.robot import Robot, RobotState, SubPolicy
from afford.compose.spec import SafetyLimits, TaskSpec
from afford.frames import (
    ACTION_DIM,
    GRIPPER_CLOSE_COMMAND,
    GRIPPER_CLOSED,
    OBS_HISTORY,
    AffordanceHold,
    ToolRelease,
    bearing,
    invert_pose,
    make_representation,
    rotation_angle,
    turned_about_axis,
    wrap_angle,
)


@dataclass
class StepLog:
    t: float
    subtask: str
    progress: float
    gripper_cmd: float
    target: list[float]  # world-frame EE target position
    ee: list[float]  # world-frame EE position
    status: str  # "ok" | "refused: ..." | "hold: ..."


@dataclass
class SubTaskResult:
    name: str
    start_time: float
    end_time: float
    switched: bool  # progress crossed the threshold
    reason: str  # "progress" | "time_limit" | "stopped: ..."
    success: bool | None = None  # judged by robot.evaluate where available
    max_progress: float = 0.0


@dataclass
class RunResult:
    spec: str
    subtasks: list[SubTaskResult] = field(default_factory=list)
    steps: list[StepLog] = field(default_factory=list)
    events: list[dict] = field(default_factory=list)  # refusals, holds, stops with reasons

    @property
    def completed(self) -> bool:
        return len(self.subtasks) > 0 and all(s.switched for s in self.subtasks)

    @property
    def success(self) -> bool | None:
        judged = [s.success for s in self.subtasks]
        if any(j is None for j in judged):
            return None
        return self.completed and all(judged)

    @property
    def stop_reason(self) -> str:
        for s in self.subtasks:
            if not s.switched:
                return f"{s.name}: {s.reason}"
        return "completed"

    def to_dict(self) -> dict:
        return {
            "spec": self.spec,
            "success": self.success,
            "completed": self.completed,
            "stop_reason": self.stop_reason,
            "subtasks": [asdict(s) for s in self.subtasks],
            "events": self.events,
        }


class SafetyFilter:
    """Refuses targets that are NaN, outside the workspace or too far from the EE
    (with ``on_jump = "clamp"``, the default, :meth:`limit` first pulls far targets in)."""

    def __init__(self, limits: SafetyLimits):
        self.limits = limits

    def limit(self, X_WE_target: np.ndarray, X_WE_now: np.ndarray) -> tuple[np.ndarray, str | None]:
        """The target as ``on_jump`` lets it through to :meth:`check`, and a note if clamped."""
        if self.limits.on_jump == "clamp":
            return self.clamp(X_WE_target, X_WE_now)
        return X_WE_target, None

    def clamp(self, X_WE_target: np.ndarray, X_WE_now: np.ndarray) -> tuple[np.ndarray, str | None]:
        """The target moved at most ``max_step`` and turned at most ``max_turn`` away
        from the EE, along the straight line and the geodesic toward it, and a note
        saying what was clamped (``None`` if nothing)."""
        if not np.all(np.isfinite(X_WE_target)) or _pose_problem(X_WE_target, "target"):
            return X_WE_target, None  # refused by check()
        X = X_WE_target.copy()
        notes = []
        inside = 1.0 - 1e-6  # land just inside the limits, so check() cannot refuse on rounding
        p_now = X_WE_now[:3, 3]
        jump = float(np.linalg.norm(X[:3, 3] - p_now))
        reach = float(np.linalg.norm(np.subtract(self.limits.workspace_max, self.limits.workspace_min)))
        if not jump <= reach:  # farther than the workspace is wide: nonsense, refused by check()
            return X_WE_target, None
        if jump > self.limits.max_step and np.isfinite(jump):
            X[:3, 3] = p_now + (X[:3, 3] - p_now) * (inside * self.limits.max_step / jump)
            notes.append(f"jump {jump:.3f} m")
        R_now = X_WE_now[:3, :3]
        turn = float(rotation_angle(X[:3, :3], R_now))
        if turn > self.limits.max_turn:
            rotvec = Rotation.from_matrix(R_now.T @ X[:3, :3]).as_rotvec()
            X[:3, :3] = R_now @ Rotation.from_rotvec(rotvec * (inside * self.limits.max_turn / turn)).as_matrix()
            notes.append(f"turn {turn:.2f} rad")
        return X, ("clamped " + ", ".join(notes)) if notes else None

    def check(self, X_WE_target: np.ndarray, gripper: float, X_WE_now: np.ndarray,
              progress: float = 0.0) -> str | None:
        """``None`` if the action may be sent, else the reason it is refused."""
        if not (np.all(np.isfinite(X_WE_target)) and np.isfinite(gripper) and np.isfinite(progress)):
            return "non-finite action"
        problem = _pose_problem(X_WE_target, "target")
        if problem:
            return problem
        p = X_WE_target[:3, 3]
        if np.any(p < self.limits.workspace_min) or np.any(p > self.limits.workspace_max):
            return f"target {np.round(p, 3).tolist()} outside the workspace"
        jump = float(np.linalg.norm(p - X_WE_now[:3, 3]))
        if jump > self.limits.max_step:
            return f"target jumps {jump:.3f} m > max_step {self.limits.max_step:.3f} m"
        turn = float(rotation_angle(X_WE_target[:3, :3], X_WE_now[:3, :3]))
        if turn > self.limits.max_turn:
            return f"target turns {turn:.2f} rad > max_turn {self.limits.max_turn:.2f} rad"
        return None


def _pose_problem(X, name: str, tol: float = 1e-6) -> str | None:
    """What is wrong with ``X`` as a rigid transform, or ``None`` (``frames.check_pose``'s
    tests, written out for one 4x4 pose: the runner asks several times a tick)."""
    try:
        X = np.asarray(X, dtype=np.float64)
    except (TypeError, ValueError):
        return f"{name} must be numeric"
    if X.shape != (4, 4):
        return f"{name} must have shape (4, 4), got {X.shape}"
    with np.errstate(over="ignore", invalid="ignore"):  # huge finite values: refused, quietly
        if not np.isfinite(X).all():
            return f"{name} contains NaN or inf"
        if abs(X[3, 0]) + abs(X[3, 1]) + abs(X[3, 2]) + abs(X[3, 3] - 1.0) > tol:
            return f"{name} bottom row must be [0, 0, 0, 1]"
        R = X[:3, :3]
        err = np.abs(R.T @ R - _EYE3).max()
        if not err <= tol:
            return f"{name} rotation is not orthonormal (max |R^T R - I| = {err:.3g})"
        if np.linalg.det(R) < 0:
            return f"{name} rotation is a reflection, not a rotation"
    return None


_EYE3 = np.eye(3)


def observation_problem(state, step) -> str | None:
    """What makes ``state`` unusable for ``step`` (NaN or malformed poses, a missing frame), or
    ``None``. The runner holds and counts a refusal instead of encoding such a state."""
    try:
        if not np.isfinite(float(state.t)):
            return f"observation time is {state.t!r}"
        if not np.isfinite(float(state.gripper)):
            return f"observed gripper is {state.gripper!r}"
        for name, X in (("X_WE", state.X_WE), ("X_WB", state.X_WB)):
            problem = _pose_problem(X, f"observed {name}")
            if problem:
                return problem
        if step.tool not in state.tools:
            return f"tool {step.tool!r} missing from the observation"
        problem = _pose_problem(state.tools[step.tool], f"observed tool {step.tool!r}")
        if problem:
            return problem
        if step.affordance in state.lost:
            return None  # held as "tracking lost", not refused
        if step.affordance not in state.affordances:
            return f"affordance {step.affordance!r} missing from the observation"
        return _pose_problem(state.affordances[step.affordance], f"observed affordance {step.affordance!r}")
    except (TypeError, ValueError, AttributeError, KeyError) as exc:
        return f"malformed observation: {type(exc).__name__}: {exc}"


def _as_chunk(raw) -> tuple[np.ndarray | None, str | None]:
    """The policy's output as a float64 (n >= 1, 11) array, or the reason it is refused."""
    try:
        actions = np.asarray(raw, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        return None, f"malformed policy output: {exc}"
    if actions.ndim != 2 or actions.shape[0] < 1 or actions.shape[1] != ACTION_DIM:
        return None, f"malformed policy output: shape {actions.shape}, expected (n >= 1, {ACTION_DIM})"
    if not np.all(np.isfinite(actions)):
        return None, "non-finite action"
    return actions, None


class TaskRunner:
    """Runs a :class:`TaskSpec` on a :class:`Robot` with one policy per sub-task.

    Whatever the policy or the robot returns, the loop neither raises nor sends a
    non-finite, out-of-workspace or too-far target: a malformed action or observation
    is a refusal (hold, log the reason, re-plan), ``max_refusals`` consecutive refusals
    stop the run, and every sub-task ends by its time limit, counted both in the
    robot's clock and in control ticks at ``rate_hz`` (so a robot whose clock stalls or
    reads NaN still stops). Gripper commands are clamped to [0, 1], binarised at 0.5
    and latched: at most ``gripper_changes`` open/close changes per sub-task, allowed
    again when the predicted progress falls ``relatch_drop`` below its peak; a change that
    undoes the sub-task's last one waits ``reversal_wait`` of the quickest such reversal in
    the policy's demonstrations (``quickest_reversal``).
    """

    def __init__(self, spec: TaskSpec, policies: dict[str, SubPolicy], evaluate=None):
        missing = [s.name for s in spec.subtasks if s.name not in policies]
        if missing:
            raise ValueError(f"no policy for sub-task(s) {missing}")
        for step in spec.subtasks:
            pol = policies[step.name]
            if pol.representation != spec.representation:
                raise ValueError(
                    f"policy for {step.name!r} uses representation {pol.representation!r}, "
                    f"spec runs {spec.representation!r}"
                )
        self.spec = spec
        self.policies = policies
        self.representation = make_representation(spec.representation)
        self.safety = SafetyFilter(spec.safety)
        self.evaluate = evaluate  # optional callable(subtask_name) -> bool

    def run(self, robot: Robot, on_step=None) -> RunResult:
        robot = at_rate(robot, self.spec.rate_hz)  # each target lasts one period of the spec's rate
        result = RunResult(spec=self.spec.name)
        state = robot.observe()
        # Initial scan: every affordance the spec needs must be visible before moving.
        if isinstance(getattr(state, "affordances", None), dict) and isinstance(getattr(state, "tools", None), dict):
            self.spec.validate_frames(state.affordances, state.tools)
        homed = [s.name for s in self.spec.subtasks if s.home_first]
        if homed and not hasattr(robot, "home"):
            raise ValueError(f"spec {self.spec.name!r} homes the arm before {homed} (home_first = true), "
                             f"but {type(getattr(robot, 'robot', robot)).__name__} has no home(subtask) method")
        self._safe_X_BE = None  # the last pose commanded or observed valid: where a hold holds
        self._gripper = None  # the latched gripper command (0 or 1)
        for step in self.spec.subtasks:
            if hasattr(robot, "begin_subtask"):  # optional: lets the robot attribute what follows
                robot.begin_subtask(step.name)
            if step.home_first:  # where its demonstrations began; the robot's own joint motion
                result.events.append({"t": _finite_time(state), "subtask": step.name, "event": "home",
                                      "reason": "home_first"})
                robot.home(step.name)
                state = robot.observe()
            state, sub = self._run_subtask(robot, state, step, result, on_step)
            if self.evaluate is not None:
                sub.success = bool(self.evaluate(step.name))
            result.subtasks.append(sub)
            if not sub.switched:
                break
        return result

    def _encode(self, anchor, state: RobotState, X_WT, X_WA) -> np.ndarray | None:
        try:
            obs = self.representation.encode_state(anchor, X_WT, state.gripper, X_WA, state.X_WE)
        except ValueError:
            return None
        return obs if np.all(np.isfinite(obs)) else None

    def _hold(self, robot, state, valid: bool) -> None:
        """Command the current pose (or, if the observation is unusable, the last safe one)."""
        if valid:
            self._safe_X_BE = invert_pose(state.X_WB) @ state.X_WE
            if self._gripper is None:
                self._gripper = float(state.gripper > GRIPPER_CLOSED)
        if self._safe_X_BE is not None:
            robot.command(self._safe_X_BE.copy(), self._gripper)

    def _run_subtask(self, robot, state: RobotState, step, result: RunResult, on_step):
        policy = self.policies[step.name]
        rep = self.representation
        dt = 1.0 / self.spec.rate_hz
        t0 = None
        ticks = 0  # control ticks spent in this sub-task (holds, refusals and moves)
        anchor = history = None
        seen = AffordanceHold()  # where the policy is shown a target the hand carries
        tool = ToolRelease()  # where it is shown a tool the hand has let go of
        turn = 0.0  # radians a round affordance is shown turned about its axis (fixed at the anchor)
        above = refusals = changes = 0
        allowed_changes = self.spec.gripper_changes(step)
        relatch = self.spec.safety.relatch_drop
        # A change undoing the sub-task's last one waits part of the demonstrations' quickest.
        quickest = dict(getattr(policy, "quickest_reversal", None) or {})
        waits = {way: self.spec.safety.reversal_wait * s for way, s in quickest.items()}  # seconds
        changed_at, waiting = None, False  # elapsed() at the sub-task's last gripper change
        horizon = int(getattr(policy, "obs_horizon", OBS_HISTORY))  # the policy's own data recipe
        max_progress = 0.0
        switch_progress = 0.0  # the predicted progress, its rises limited (SafetyLimits.progress_rise)
        rise = self.spec.safety.progress_rise
        latch_peak = 0.0  # the highest progress since the latch was last armed
        # A policy conditioned on its own progress sees, with each state, what it predicted for
        # the step just executed (0 before its first action): its memory of how far it has got.
        remembers = bool(getattr(policy, "progress_input", False))
        memory = 0.0

        def shown() -> np.ndarray:
            """The affordance pose the policy is shown: turned if round, held if carried."""
            X_WA = state.affordances[step.affordance]
            return seen(turned_about_axis(X_WA, turn) if turn else X_WA, state.X_WE, state.gripper)

        def encode():
            try:
                X_WA = shown()
                X_WT = tool(state.tools[step.tool], state.X_WE, state.gripper)
            except ValueError:
                return None
            encoded = self._encode(anchor, state, X_WT, X_WA)
            return encoded if encoded is None or not remembers else np.append(encoded, memory)

        def now() -> float:
            t = _finite_time(state)
            return t if t is not None else (t0 if t0 is not None else 0.0) + ticks * dt

        def elapsed() -> float:
            t = _finite_time(state)
            robot_clock = t - t0 if (t is not None and t0 is not None) else 0.0
            return max(robot_clock, ticks * dt)

        def done(switched: bool, reason: str) -> tuple:
            start = t0 if t0 is not None else now()
            return state, SubTaskResult(step.name, start, now(), switched, reason, max_progress=max_progress)

        def observe():
            nonlocal state, state_problem
            state = robot.observe()
            state_problem = observation_problem(state, step)  # once per observation

        # A policy that keeps to its own plan (``Policy.reset``) forgets it when the sub-task
        # starts and whenever the steps it returned were not all executed.
        forget_plan = getattr(policy, "reset", None) or (lambda: None)
        forget_plan()

        def refuse(reason: str, progress: float, grip: float, target):
            nonlocal refusals, ticks
            refusals += 1
            forget_plan()
            result.events.append({"t": now(), "subtask": step.name, "event": "refused", "reason": reason})
            if refusals >= self.spec.safety.max_refusals:
                why = f"stopped: {refusals} consecutive refused actions (last: {reason})"
                result.events.append({"t": now(), "subtask": step.name, "event": "stop", "reason": why})
                return done(False, why)
            # Hold still for this tick, then re-plan from the new observation.
            self._hold(robot, state, state_problem is None)
            ticks += 1
            observe()
            self._log(result, state, step.name, progress, grip, target, f"refused: {reason}", on_step)
            return None

        state_problem = observation_problem(state, step)
        t0 = _finite_time(state)
        while True:
            if elapsed() >= step.time_limit:
                return done(False, "time_limit")
            if state_problem is not None:
                stop = refuse(state_problem, 0.0, self._gripper or 0.0, np.full((4, 4), np.nan))
                if stop:
                    return stop
                continue
            if t0 is None:
                t0 = _finite_time(state) - ticks * dt
            if self._gripper is None:
                self._gripper = float(state.gripper > GRIPPER_CLOSED)
            if step.affordance in state.lost:
                # Lost tracking: hold still where we are until the frame is found again.
                result.events.append({"t": now(), "subtask": step.name, "event": "hold", "reason": "tracking lost"})
                held = state.X_WE
                forget_plan()
                self._hold(robot, state, True)
                ticks += 1
                observe()
                self._log(result, state, step.name, 0.0, self._gripper, held, "hold: tracking lost", on_step)
                continue
            if anchor is None:
                try:
                    turn = symmetric_turn(getattr(policy, "affordance_bearing", None), state, step)
                    if turn:
                        result.events.append({"t": now(), "subtask": step.name, "event": "turned",
                                              "reason": f"round affordance shown turned {np.degrees(turn):+.1f} deg "
                                                        "to the demonstrations' bearing"})
                    anchor = rep.anchor(shown(), state.tools[step.tool][:3, 3])
                except ValueError as exc:
                    stop = refuse(f"cannot anchor the frame: {exc}", 0.0, self._gripper, state.X_WE)
                    if stop:
                        return stop
                    continue
            encoded = encode()
            if encoded is None:
                stop = refuse("observation cannot be encoded in the anchored frame", 0.0, self._gripper, state.X_WE)
                if stop:
                    return stop
                continue
            if history is None:
                history = deque([encoded] * horizon, maxlen=horizon)
            actions, problem = _as_chunk(policy.act(np.stack(history)))
            chunk = []
            if problem is None:
                try:
                    with np.errstate(over="ignore", invalid="ignore"):
                        decoded = rep.decode_actions(anchor, actions, shown(), state.X_WE)
                        targets = retarget_tool(decoded.X_WE, getattr(policy, "tool_grasp", None), tool.grasp,
                                                step)
                    chunk = list(zip(targets, decoded.gripper, decoded.progress, strict=True))
                except ValueError as exc:  # e.g. a degenerate 6D rotation
                    problem = f"undecodable action: {exc}"
            if problem is not None:
                stop = refuse(problem, float("nan"), float("nan"), np.full((4, 4), np.nan))
                if stop:
                    return stop
                continue
            executed = 0
            for target, grip, progress in chunk:
                grip, progress = float(grip), float(progress)
                with np.errstate(over="ignore", invalid="ignore"):  # huge values are refused, quietly
                    target, clamped = self.safety.limit(target, state.X_WE)
                    reason = self.safety.check(target, grip, state.X_WE, progress)
                if reason is None and hasattr(robot, "check_target"):  # e.g. joint limits, via IK
                    reason = robot.check_target(invert_pose(state.X_WB) @ target)
                if reason is not None:
                    stop = refuse(reason, progress, grip, target)
                    if stop:
                        return stop
                    encoded = encode() if state_problem is None else None
                    if encoded is not None:
                        history.append(encoded)
                    break
                refusals = 0
                latch_peak = max(latch_peak, progress)
                if changes and relatch > 0 and progress <= latch_peak - relatch:
                    changes, latch_peak = 0, progress  # the sub-task was partly undone: redo it
                    result.events.append({"t": now(), "subtask": step.name, "event": "gripper",
                                          "reason": "latch re-armed"})
                wanted = 1.0 if min(max(grip, 0.0), 1.0) >= GRIPPER_CLOSE_COMMAND else 0.0  # clamp, binarise
                way = "close" if wanted else "open"
                since = None if changed_at is None else elapsed() - changed_at
                if wanted == self._gripper or changes >= allowed_changes:
                    waiting = False
                elif since is not None and since < waits.get(way, 0.0):
                    if not waiting:  # once per run of asks: the policy asks again every tick
                        result.events.append({"t": now(), "subtask": step.name, "event": "gripper",
                                              "reason": f"{way} waits: {since:.1f} s after the last change, "
                                                        f"the demonstrations' quickest {quickest[way]:.1f} s"})
                    waiting = True
                else:
                    changes += 1
                    self._gripper, changed_at, waiting = wanted, elapsed(), False
                    result.events.append({"t": now(), "subtask": step.name, "event": "gripper", "reason": way})
                self._safe_X_BE = invert_pose(state.X_WB) @ target
                robot.command(self._safe_X_BE.copy(), self._gripper)
                memory = progress
                ticks += 1
                executed += 1
                observe()
                max_progress = max(max_progress, progress)
                self._log(result, state, step.name, progress, self._gripper, target, clamped or "ok", on_step)
                switch_progress = min(progress, switch_progress + rise)
                above = above + 1 if switch_progress >= step.threshold else 0
                if above >= step.debounce:
                    return done(True, "progress")
                if state_problem is not None:
                    break
                encoded = encode()
                if encoded is None:
                    break
                history.append(encoded)
                if elapsed() >= step.time_limit or step.affordance in state.lost:
                    break
            if executed < len(chunk):
                forget_plan()

    @staticmethod
    def _log(result, state, name, progress, grip, target, status, on_step):
        try:
            ee = np.asarray(state.X_WE, dtype=np.float64)[:3, 3].round(5).tolist()
            t = float(state.t)
        except (TypeError, ValueError, IndexError, AttributeError):
            ee, t = [float("nan")] * 3, float("nan")
        try:
            target_p = np.asarray(target, dtype=np.float64)[:3, 3].round(5).tolist()
        except (TypeError, ValueError, IndexError):
            target_p = [float("nan")] * 3
        log = StepLog(
            t=t,
            subtask=name,
            progress=float(progress),
            gripper_cmd=float(grip),
            target=target_p,
            ee=ee,
            status=status,
        )
        result.steps.append(log)
        if on_step is not None:
            on_step(log)


def retarget_tool(X_WE_targets: np.ndarray, demo_grasp, grasp_now, step) -> np.ndarray:
    """Hand targets that put the tool held now where the demonstrations' grasp would have.

    The policy's action is the hand's pose; with the demonstrations' mean grasp ``X_ET``
    of the tool (``demo_grasp``) that hand pose means a tool pose, and with the grasp held
    now (``grasp_now``, measured in this observation: ``ToolRelease.grasp``) the hand must
    go to ``X_WE' = X_WE X_ET(demo) X_ET(now)^-1`` to reach it. A teapot whose spout sits
    2 cm nearer its handle, a grasp a few mm off: the tool still follows the demonstrated
    path. Once the hand has let go of the tool (the spoon laid on the saucer),
    ``grasp_now`` is the grasp it was last held by: the hand backs off as the
    demonstrations' did from where they let go, and the correction does not vanish at the
    release (it did: T7's hand then jumped 4-5 cm sideways above the laid spoon).
    Unchanged where the tool is the hand, the checkpoint has no grasp, the sub-task says
    ``retarget_tool = false``, or the tool has not been held (``grasp_now`` None).
    """
    if demo_grasp is None or grasp_now is None or not step.retarget_tool:
        return X_WE_targets
    return X_WE_targets @ (np.asarray(demo_grasp) @ invert_pose(np.asarray(grasp_now)))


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


def _finite_time(state) -> float | None:
    try:
        t = float(state.t)
    except (TypeError, ValueError, AttributeError):
        return None
    return t if np.isfinite(t) else None
