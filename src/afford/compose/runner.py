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
A sub-task with a ``restart_drop`` whose predicted progress falls that far below its peak
was undone (a person turned the cup back): the hand opens and lifts, the arm homes and
the sub-task begins again in a frame anchored afresh, with its time limit again, at most
``MAX_RESTARTS`` times -- its demonstrations all began there, where a state half-way
through an undone task is one they never showed.
Where the tool is an object in the hand and the checkpoint records the demonstrations'
grasp of it (``Policy.tool_grasp``), each hand target is moved so that the tool held now
lands where the demonstrations' grasp would have put it (``ToolRetarget``); once the
hand lets go of it, the policy sees the tool carried by the grasp it was last held by
(``afford.frames.ToolRelease``), and the hand's targets keep that grasp's correction. A policy
trained with ``progress_input`` gets its own last predicted progress with each state.
A sub-task whose affordance is round about its own z axis (``symmetric_affordance``) shows
the policy that affordance turned about its axis to the bearing its demonstrations had
(``Policy.affordance_bearing``), fixed at the anchor (``symmetric_turn``).

The loop sequences small parts, each tested alone: :class:`GripperLatch`,
:class:`ProgressSwitch`, :class:`ObservationEncoder` with :class:`ToolRetarget`,
:class:`PoseHold` and :class:`SafetyFilter` (docs/compose.md, "The loop's parts").
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from afford.compose.encoding import ObservationEncoder, ToolRetarget
from afford.compose.gripper import GripperLatch
from afford.compose.hold import PoseHold
from afford.compose.rate import at_rate
from afford.compose.robot import Robot, RobotError, RobotState, SubPolicy
from afford.compose.spec import SafetyLimits, TaskSpec
from afford.compose.switch import ProgressSwitch
from afford.frames import (
    ACTION_DIM,
    OBS_HISTORY,
    invert_pose,
    make_representation,
    rotation_angle,
)

RESTART = "restart"  # a SubTaskResult's reason while its sub-task is begun again
MAX_RESTARTS = 2  # times one sub-task is begun again: an undo the policy cannot redo ends by its time limit
# Before homing for a restart the open hand rises this far, a little each tick, so the
# homing path (a joint move) does not sweep the fingers through the object just let go of.
RESTART_RISE_M = 0.08
RESTART_RISE_STEP_M = 0.01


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
    restarts: int = 0  # times it was begun again from the homed arm (restart_drop)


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

    def __init__(self, spec: TaskSpec, policies: dict[str, SubPolicy], evaluate=None,
                 asynchronous: bool | None = None):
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
        # Predict the next chunk while the current one executes: on a robot whose ticks are
        # wall-clock time (``wall_clock``), by default; a simulator's time stands still while
        # the policy thinks, so it waits for each chunk (and stays reproducible).
        self.asynchronous = asynchronous

    def run(self, robot: Robot, on_step=None, result: RunResult | None = None) -> RunResult:
        """Run the spec once; returns its :class:`RunResult` (``result``, where given, is filled).

        An exception from the robot or the policy (a :class:`RobotError`, a lost connection)
        or a ``KeyboardInterrupt`` (Ctrl-C) ends the run: the sub-task it interrupted goes into
        ``result.subtasks`` with ``reason`` saying what ended it (:func:`interruption`), an
        ``interrupted`` event is logged, and the exception goes on to the caller, who still
        holds ``result`` with every step executed until then."""
        robot = at_rate(robot, self.spec.rate_hz)  # each target lasts one period of the spec's rate
        result = result if result is not None else RunResult(spec=self.spec.name)
        state = robot.observe()
        # Initial scan: every affordance the spec needs must be visible before moving.
        if isinstance(getattr(state, "affordances", None), dict) and isinstance(getattr(state, "tools", None), dict):
            self.spec.validate_frames(state.affordances, state.tools)
        homed = self.spec.homing_subtasks
        if homed and not hasattr(robot, "home"):
            raise ValueError(f"spec {self.spec.name!r} homes the arm before {homed} (home_first = true, or a "
                             "restart_drop to begin it again from there), but "
                             f"{type(getattr(robot, 'robot', robot)).__name__} has no home(subtask) method")
        self._pose = PoseHold()  # where a hold holds, across sub-tasks
        self._latch = GripperLatch()  # its command carries over from one sub-task to the next
        for step in self.spec.subtasks:
            self.current = None
            try:
                if hasattr(robot, "begin_subtask"):  # optional: lets the robot attribute what follows
                    robot.begin_subtask(step.name)
                if step.home_first:  # where its demonstrations began; the robot's own joint motion
                    state = self._home(robot, state, step, result, "home_first")
                state, sub = self._attempts(robot, state, step, result, on_step)
            except BaseException as exc:  # Ctrl-C, a lost robot: the log says where it stopped and why
                reason = interruption(exc)
                run = self.current
                t = run.now() if run is not None else _finite_time(state)
                start = run.clock.t0 if run is not None and run.clock.t0 is not None else t
                result.subtasks.append(SubTaskResult(step.name, start if start is not None else float("nan"),
                                                     t if t is not None else float("nan"), False, reason,
                                                     max_progress=run.switch.peak if run is not None else 0.0))
                result.events.append({"t": t, "subtask": step.name, "event": "interrupted", "reason": reason})
                raise
            if self.evaluate is not None:
                sub.success = bool(self.evaluate(step.name))
            result.subtasks.append(sub)
            if not sub.switched:
                break
        return result

    def _attempts(self, robot, state: RobotState, step, result: RunResult, on_step):
        """Run ``step`` from ``state``, beginning it again from the homed arm each time its
        progress says it was undone (``restart_drop``, at most ``MAX_RESTARTS`` times), each
        attempt within its time limit; returns the last observation and the sub-task's result."""
        first, restarts, peak = None, 0, 0.0
        while True:
            state, sub = self._run_subtask(robot, state, step, result, on_step, may_restart=restarts < MAX_RESTARTS)
            first, peak = first or sub, max(peak, sub.max_progress)
            if sub.reason != RESTART:
                break
            restarts += 1
            state = self._back_off(robot, state, step, result, on_step)
            state = self._home(robot, state, step, result, RESTART)
        sub.start_time, sub.restarts, sub.max_progress = first.start_time, restarts, peak
        return state, sub

    @staticmethod
    def _home(robot, state: RobotState, step, result: RunResult, reason: str) -> RobotState:
        """The robot's own move to ``step``'s homed pose, logged as a ``home`` event."""
        result.events.append({"t": _finite_time(state), "subtask": step.name, "event": "home", "reason": reason})
        robot.home(step.name)
        return robot.observe()

    def _back_off(self, robot, state: RobotState, step, result: RunResult, on_step) -> RobotState:
        """Open the hand and lift it ``RESTART_RISE_M`` straight up, vetted like any target
        (it stops rising where one is refused): what precedes homing for a restart. Its
        steps are logged with the progress last predicted, the one that said undone."""
        self._latch.command = 0.0
        progress = result.steps[-1].progress if result.steps else 0.0
        for _ in range(round(RESTART_RISE_M / RESTART_RISE_STEP_M)):
            target = np.array(state.X_WE, dtype=np.float64)
            target[2, 3] += RESTART_RISE_STEP_M
            target, _, reason = self._vet(robot, state, target, 0.0, progress)
            if reason is not None:
                break
            self._pose.send(robot, invert_pose(state.X_WB) @ target, 0.0)
            state = robot.observe()
            self._log(result, state, step.name, progress, 0.0, target, "restart: rise", on_step)
        return state

    def _run_subtask(self, robot, state: RobotState, step, result: RunResult, on_step, may_restart: bool = False):
        """Run ``step`` from ``state`` until it switches, times out, is stopped or, where
        ``may_restart``, is undone; returns the last observation and the attempt's result."""
        policy = self.policies[step.name]
        safety = self.spec.safety
        self._latch = latch = GripperLatch(
            self.spec.gripper_changes(step), safety.relatch_drop, safety.reversal_wait,
            getattr(policy, "quickest_reversal", None), command=self._latch.command)
        frame = ObservationEncoder(self.representation, step, int(getattr(policy, "obs_horizon", OBS_HISTORY)),
                                   remembers=bool(getattr(policy, "progress_input", False)),
                                   cameras=getattr(policy, "cameras", ()))
        retarget = ToolRetarget(getattr(policy, "tool_grasp", None), step.retarget_tool)
        switch = ProgressSwitch(step.threshold, step.debounce, safety.progress_rise)
        # A policy that keeps to its own plan (``Policy.reset``) forgets it when the sub-task
        # starts and whenever the steps it returned were not all executed.
        forget_plan = getattr(policy, "reset", None) or (lambda: None)
        forget_plan()
        run = _SubtaskRun(robot, state, step, result, on_step, 1.0 / self.spec.rate_hz, safety.max_refusals,
                          self._pose, latch, switch, forget_plan)
        asynchronous = self.asynchronous
        if asynchronous is None:
            asynchronous = bool(getattr(robot, "wall_clock", False)) and not hasattr(robot, "control_dt")
        planner = (_AsyncPlanner if asynchronous else _Planner)(policy, retarget, 1.0 / self.spec.rate_hz,
                                                               forget_plan)
        self.current = run  # what an interrupted run reports (``interrupted``)
        try:
            while True:
                if run.elapsed() >= step.time_limit:
                    return run.done(False, "time_limit")
                if run.problem is not None:
                    run.refuse(run.problem, 0.0, latch.command or 0.0, np.full((4, 4), np.nan))
                    continue
                run.clock.start(run.state)
                latch.take(run.state.gripper)
                if step.affordance in run.state.lost:  # hold still until the frame is found again
                    run.hold_still("tracking lost")
                    continue
                if frame.anchor is None:
                    try:
                        turn = frame.turn_to(getattr(policy, "affordance_bearing", None), run.state)
                        if turn:
                            run.event("turned", f"round affordance shown turned {np.degrees(turn):+.1f} deg "
                                                "to the demonstrations' bearing")
                        frame.anchor_at(run.state)
                    except ValueError as exc:
                        run.refuse(f"cannot anchor the frame: {exc}", 0.0, latch.command, run.state.X_WE)
                        continue
                missing = frame.missing_cameras(run.state)
                if missing:
                    run.refuse(f"the policy sees cameras {missing}, which the robot's observation lacks",
                               0.0, latch.command, run.state.X_WE)
                    continue
                encoded = frame.encode(run.state)
                if encoded is None:
                    run.refuse("observation cannot be encoded in the anchored frame", 0.0, latch.command,
                               run.state.X_WE)
                    continue
                run.note_push(frame)
                frame.begin(encoded)
                chunk, problem = planner.next_chunk(frame, run.state, run.clock.ticks)
                if problem is not None:
                    run.refuse(problem, float("nan"), float("nan"), np.full((4, 4), np.nan))
                    continue
                executed = 0
                for target, grip, progress in chunk:  # receding horizon: until it must re-plan
                    grip, progress = float(grip), float(progress)
                    target, clamped, reason = self._vet(robot, run.state, target, grip, progress)
                    if reason is not None:
                        run.refuse(reason, progress, grip, target)
                        encoded = frame.encode(run.state) if run.problem is None else None
                        if encoded is not None:
                            frame.push(encoded)
                            run.note_push(frame)
                        break
                    run.refusals = 0
                    for note in latch.step(grip, progress, run.elapsed()):
                        run.event("gripper", note)
                    self._pose.send(robot, invert_pose(run.state.X_WB) @ target, latch.command)
                    frame.remember(progress)
                    run.tick()
                    executed += 1
                    run.log(progress, latch.command, target, clamped or "ok")
                    if switch.update(progress):
                        return run.done(True, "progress")
                    if may_restart and switch.undone(progress, step.restart_drop):
                        run.event("restart", f"progress {progress:.2f} fell {step.restart_drop:g} or more below "
                                             f"its peak {switch.peak:.2f}: the sub-task was undone, begin it again")
                        return run.done(False, RESTART)
                    if run.problem is not None:
                        break
                    encoded = frame.encode(run.state)
                    if encoded is None:
                        break
                    frame.push(encoded)
                    if run.note_push(frame) or run.elapsed() >= step.time_limit or step.affordance in run.state.lost:
                        break  # (a pushed affordance: re-plan in the frame anchored afresh)
                    planner.ticked(frame, run.state, run.clock.ticks, len(chunk) - executed)
                if executed < len(chunk):
                    forget_plan()
                    planner.cancel()
        except _Stopped as stopped:
            return stopped.outcome
        finally:
            planner.close()

    def _vet(self, robot, state, target, grip: float, progress: float):
        """``(target, note, reason)``: the target as the safety filter lets it through, a note
        if it was clamped, and why it is refused (``None``: it may be sent). A robot with
        ``check_target`` (e.g. joint limits, via IK) has the last word."""
        with np.errstate(over="ignore", invalid="ignore"):  # huge values are refused, quietly
            target, clamped = self.safety.limit(target, state.X_WE)
            reason = self.safety.check(target, grip, state.X_WE, progress)
        if reason is None and hasattr(robot, "check_target"):
            reason = robot.check_target(invert_pose(state.X_WB) @ target)
        return target, clamped, reason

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


def interruption(exc: BaseException) -> str:
    """What a sub-task's ``reason`` says when ``exc`` ended the run."""
    if isinstance(exc, KeyboardInterrupt):
        return "interrupted: Ctrl-C (KeyboardInterrupt)"
    if isinstance(exc, RobotError):
        return f"interrupted: robot error: {exc}"
    return f"interrupted: {type(exc).__name__}: {exc}"


def _finite_time(state) -> float | None:
    try:
        t = float(state.t)
    except (TypeError, ValueError, AttributeError):
        return None
    return t if np.isfinite(t) else None


class _Stopped(Exception):
    """Ends a sub-task's loop from inside a refusal: too many in a row (carries the outcome)."""

    def __init__(self, outcome):
        super().__init__(outcome[1].reason)
        self.outcome = outcome


class _Clock:
    """A sub-task's time: the robot's clock where it reads finite, else ``ticks`` control
    periods from where it last did, so a clock that stalls or reads NaN still runs out."""

    def __init__(self, dt: float, state):
        self.dt = dt
        self.ticks = 0  # control ticks spent in this sub-task (holds, refusals and moves)
        self.t0 = _finite_time(state)  # the sub-task's start on the robot's clock

    def start(self, state) -> None:
        """A sub-task begun on an unusable observation starts ``ticks`` periods before this one."""
        if self.t0 is None:
            self.t0 = _finite_time(state) - self.ticks * self.dt

    def now(self, state) -> float:
        t = _finite_time(state)
        return t if t is not None else (self.t0 if self.t0 is not None else 0.0) + self.ticks * self.dt

    def elapsed(self, state) -> float:
        t = _finite_time(state)
        robot_clock = t - self.t0 if (t is not None and self.t0 is not None) else 0.0
        return max(robot_clock, self.ticks * self.dt)


class _SubtaskRun:
    """A sub-task's bookkeeping around its loop: the latest observation and what makes it
    unusable, the clock, consecutive refusals, events, the step log, holds and the result."""

    def __init__(self, robot, state, step, result: RunResult, on_step, dt: float, max_refusals: int,
                 pose: PoseHold, latch: GripperLatch, switch: ProgressSwitch, forget_plan):
        self.robot, self.step, self.result, self.on_step = robot, step, result, on_step
        self.max_refusals = max_refusals
        self.pose, self.latch, self.switch, self.forget_plan = pose, latch, switch, forget_plan
        self.state = state
        self.problem = observation_problem(state, step)  # once per observation
        self.clock = _Clock(dt, state)
        self.refusals = 0

    def now(self) -> float:
        return self.clock.now(self.state)

    def elapsed(self) -> float:
        return self.clock.elapsed(self.state)

    def event(self, kind: str, reason: str) -> None:
        self.result.events.append({"t": self.now(), "subtask": self.step.name, "event": kind, "reason": reason})

    def note_push(self, frame) -> bool:
        """Log it if the last encoding found the affordance pushed (and the frame anchored
        afresh: ``ObservationEncoder.encode``); whether it did."""
        if frame.pushed:
            self.event("re-anchored", f"the affordance moved {100 * frame.pushed:.1f} cm apart from the tool "
                                      "in one observation: the frame is anchored afresh")
        return bool(frame.pushed)

    def tick(self) -> None:
        """One control tick was spent: observe the robot again (and log the ticks a robot
        that keeps wall-clock time reports late: ``take_overruns``)."""
        self.clock.ticks += 1
        self.state = self.robot.observe()
        self.problem = observation_problem(self.state, self.step)
        take = getattr(self.robot, "take_overruns", None)
        for o in (take() if callable(take) else ()):
            self.result.events.append({
                "t": self.now(), "subtask": self.step.name, "event": "overrun",
                "reason": f"tick {o['late_s']:.3f} s late: {o['dropped']} tick(s) dropped, not caught up",
                "late_s": o["late_s"], "dropped": o["dropped"]})

    def log(self, progress, grip, target, status: str) -> None:
        TaskRunner._log(self.result, self.state, self.step.name, progress, grip, target, status, self.on_step)

    def done(self, switched: bool, reason: str) -> tuple:
        start = self.clock.t0 if self.clock.t0 is not None else self.now()
        return self.state, SubTaskResult(self.step.name, start, self.now(), switched, reason,
                                         max_progress=self.switch.peak)

    def refuse(self, reason: str, progress: float, grip: float, target) -> None:
        """Hold still for this tick and log why, so the loop re-plans from the next
        observation; the ``max_refusals``-th in a row stops the sub-task (:class:`_Stopped`)."""
        self.refusals += 1
        self.forget_plan()
        self.event("refused", reason)
        if self.refusals >= self.max_refusals:
            why = f"stopped: {self.refusals} consecutive refused actions (last: {reason})"
            self.event("stop", why)
            raise _Stopped(self.done(False, why))
        self.pose.hold(self.robot, self.state, self.latch, valid=self.problem is None)
        self.tick()
        self.log(progress, grip, target, f"refused: {reason}")

    def hold_still(self, reason: str) -> None:
        """Hold where the hand is for this tick (the observation is usable) and forget the plan."""
        self.event("hold", reason)
        held = self.state.X_WE
        self.forget_plan()
        self.pose.hold(self.robot, self.state, self.latch)
        self.tick()
        self.log(0.0, self.latch.command, held, f"hold: {reason}")


def _plan(policy, frame: ObservationEncoder, retarget: ToolRetarget, state) -> tuple[list, str | None]:
    """The policy's next chunk on the frame's history, as ``[(X_WE target, gripper,
    progress), ...]`` with the tool retargeted, or the reason it is refused."""
    return _decoded(_act(policy, frame.observed()), frame.decoder(state), retarget, frame.grasp)


def _act(policy, observed: tuple):
    """``policy.act`` on ``ObservationEncoder.observed()``: states, and images where it sees some."""
    window, images = observed
    return policy.act(window) if images is None else policy.act(window, images=images)


def _decoded(raw, decode, retarget: ToolRetarget, grasp) -> tuple[list, str | None]:
    actions, problem = _as_chunk(raw)
    if problem is not None:
        return [], problem
    try:
        with np.errstate(over="ignore", invalid="ignore"):
            decoded = decode(actions)
            targets = retarget(decoded.X_WE, grasp)
        return list(zip(targets, decoded.gripper, decoded.progress, strict=True)), None
    except ValueError as exc:  # e.g. a degenerate 6D rotation
        return [], f"undecodable action: {exc}"


class _Planner:
    """Where the loop's chunks come from: the policy, asked when the last chunk is spent
    (the simulator's way: its clock waits for the policy)."""

    def __init__(self, policy, retarget: ToolRetarget, period: float, forget_plan):
        self.policy, self.retarget, self.period, self.forget_plan = policy, retarget, period, forget_plan

    def next_chunk(self, frame: ObservationEncoder, state, ticks: int) -> tuple[list, str | None]:
        return _plan(self.policy, frame, self.retarget, state)

    def ticked(self, frame: ObservationEncoder, state, ticks: int, remaining: int) -> None:
        """A step of the chunk was executed and observed; ``remaining`` steps of it are left."""

    def cancel(self) -> None:
        """The chunk was left before its end: a prediction under way is not wanted."""

    def close(self) -> None:
        pass


class _AsyncPlanner(_Planner):
    """Predicts the next chunk in a worker thread while the current one executes, so a robot
    that keeps wall-clock time gets a target every tick however long the policy takes.

    ``lead`` steps before the current chunk's end (as many control periods as the last
    prediction took, at least 1 and at most half a chunk), the latest observation history
    is handed to the policy; when the chunk is spent its answer is taken (waited for if it
    is not ready: the robot holds its last target, and a robot that keeps time reports the
    late tick), and its first steps, which belong to the ticks executed since that
    observation, are skipped. The policy's own plan (``reset``) is forgotten before each
    prediction: it assumes each chunk starts where the last one's executed steps ended."""

    def __init__(self, policy, retarget, period, forget_plan):
        from concurrent.futures import ThreadPoolExecutor

        super().__init__(policy, retarget, period, forget_plan)
        self.pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="afford-policy")
        self.pending = None  # (future, decode, grasp, ticks at its observation)
        self.busy = None  # the worker's last future, cancelled ones included: one act at a time
        self.lead = 1
        self.n_execute = None

    def _act(self, observed):
        import time

        t = time.perf_counter()
        out = _act(self.policy, observed)
        return out, time.perf_counter() - t

    def _learn(self, seconds: float, n: int) -> None:
        self.n_execute = n
        self.lead = int(min(max(1, np.ceil(seconds / self.period)), max(1, n // 2)))

    def _wait_idle(self) -> None:
        if self.busy is not None:
            try:
                self.busy.result()
            except Exception:
                pass
            self.busy = None

    def next_chunk(self, frame, state, ticks):
        if self.pending is None:  # nothing under way (a sub-task's start, after a refusal): ask now
            self._wait_idle()
            raw, seconds = self._act(frame.observed())
            chunk, problem = _decoded(raw, frame.decoder(state), self.retarget, frame.grasp)
            self._learn(seconds, len(chunk))
            return chunk, problem
        future, decode, grasp, at = self.pending
        self.pending = None
        try:
            raw, seconds = future.result()
        except Exception as exc:  # the policy raised in the worker: refused, as a malformed output
            return [], f"policy failed: {type(exc).__name__}: {exc}"
        chunk, problem = _decoded(raw, decode, self.retarget, grasp)
        if problem is not None:
            return [], problem
        self._learn(seconds, len(chunk))
        skip = ticks - at  # its first steps were meant for ticks already executed
        if skip >= len(chunk):  # nothing of it is still ahead: ask again, now
            return self.next_chunk(frame, state, ticks)
        return chunk[skip:], None

    def ticked(self, frame, state, ticks, remaining):
        if self.pending is None and remaining <= self.lead:
            self._wait_idle()
            self.forget_plan()
            window, images = frame.observed()
            self.busy = self.pool.submit(self._act, (window.copy(), images))
            self.pending = (self.busy, frame.decoder(state), frame.grasp, ticks)

    def cancel(self):
        self.pending = None  # its answer is not used; the worker finishes it (see busy)

    def close(self):
        self.pending = None
        self.pool.shutdown(wait=True)
