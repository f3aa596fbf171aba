"""Progress-arbitrated execution of independent sub-policies (paper Sec. 3.2).

For each sub-task of a spec: anchor the representation's frame from the current
affordance and tool poses, then run the policy with receding-horizon execution
(predict 16, execute 8) at the robot's control rate. Actions are decoded into
world-frame EE targets, checked by :class:`SafetyFilter`, turned into base-frame
targets and sent. When the predicted self-progress of the executed steps stays
at or above the sub-task's threshold for ``debounce`` consecutive steps
(default 1: the first crossing switches), the next sub-task's frame is anchored
and its policy takes over -- no separate arbitration policy.
"""

from __future__ import annotations

from collections import deque
from dataclasses import asdict, dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from afford.compose.rate import at_rate
from afford.compose.robot import Robot, RobotState, SubPolicy
from afford.compose.spec import SafetyLimits, TaskSpec
from afford.frames import OBS_HISTORY, invert_pose, make_representation, rotation_angle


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
    (with ``on_jump = "clamp"``, :meth:`limit` first pulls far targets in)."""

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
        if not np.all(np.isfinite(X_WE_target)):
            return X_WE_target, None  # refused by check()
        X = X_WE_target.copy()
        notes = []
        inside = 1.0 - 1e-6  # land just inside the limits, so check() cannot refuse on rounding
        p_now = X_WE_now[:3, 3]
        jump = float(np.linalg.norm(X[:3, 3] - p_now))
        if jump > self.limits.max_step:
            X[:3, 3] = p_now + (X[:3, 3] - p_now) * (inside * self.limits.max_step / jump)
            notes.append(f"jump {jump:.3f} m")
        R_now = X_WE_now[:3, :3]
        turn = float(rotation_angle(X[:3, :3], R_now))
        if turn > self.limits.max_turn:
            rotvec = Rotation.from_matrix(R_now.T @ X[:3, :3]).as_rotvec()
            X[:3, :3] = R_now @ Rotation.from_rotvec(rotvec * (inside * self.limits.max_turn / turn)).as_matrix()
            notes.append(f"turn {turn:.2f} rad")
        return X, ("clamped " + ", ".join(notes)) if notes else None

    def check(self, X_WE_target: np.ndarray, gripper: float, X_WE_now: np.ndarray) -> str | None:
        """``None`` if the action may be sent, else the reason it is refused."""
        if not (np.all(np.isfinite(X_WE_target)) and np.isfinite(gripper)):
            return "non-finite action"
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


class TaskRunner:
    """Runs a :class:`TaskSpec` on a :class:`Robot` with one policy per sub-task."""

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
        self.spec.validate_frames(state.affordances, state.tools)
        for step in self.spec.subtasks:
            if hasattr(robot, "begin_subtask"):  # optional: lets the robot attribute what follows
                robot.begin_subtask(step.name)
            state, sub = self._run_subtask(robot, state, step, result, on_step)
            if self.evaluate is not None:
                sub.success = bool(self.evaluate(step.name))
            result.subtasks.append(sub)
            if not sub.switched:
                break
        return result

    def _encode(self, anchor, state: RobotState, step) -> np.ndarray:
        return self.representation.encode_state(
            anchor, state.tools[step.tool], state.gripper, state.affordances[step.affordance], state.X_WE
        )

    def _run_subtask(self, robot, state: RobotState, step, result: RunResult, on_step):
        policy = self.policies[step.name]
        rep = self.representation
        X_WA = state.affordances[step.affordance]
        anchor = rep.anchor(X_WA, state.tools[step.tool][:3, 3])
        first = self._encode(anchor, state, step)
        history = deque([first] * OBS_HISTORY, maxlen=OBS_HISTORY)
        t0 = state.t
        above = 0
        refusals = 0
        max_progress = 0.0
        last_gripper = float(state.gripper > 0.5)
        while True:
            if state.t - t0 >= step.time_limit:
                return state, SubTaskResult(step.name, t0, state.t, False, "time_limit", max_progress=max_progress)
            if step.affordance in state.lost:
                # Lost tracking: hold still where we are until the frame is found again.
                result.events.append({"t": state.t, "subtask": step.name, "event": "hold", "reason": "tracking lost"})
                robot.command(invert_pose(state.X_WB) @ state.X_WE, last_gripper)
                state = robot.observe()
                self._log(result, state, step.name, 0.0, last_gripper, state.X_WE, "hold: tracking lost", on_step)
                continue
            actions = np.asarray(policy.act(np.stack(history)), dtype=np.float64)
            if np.all(np.isfinite(actions)):
                decoded = rep.decode_actions(anchor, actions, state.affordances[step.affordance], state.X_WE)
                chunk = zip(decoded.X_WE, decoded.gripper, decoded.progress, strict=True)
            else:  # refused below, without decoding garbage
                chunk = [(np.full((4, 4), np.nan), np.nan, np.nan)]
            for target, grip, progress in chunk:
                grip, progress = float(grip), float(progress)
                target, clamped = self.safety.limit(target, state.X_WE)
                reason = self.safety.check(target, grip, state.X_WE)
                if reason is not None:
                    refusals += 1
                    result.events.append({"t": state.t, "subtask": step.name, "event": "refused", "reason": reason})
                    if refusals >= self.spec.safety.max_refusals:
                        why = f"stopped: {refusals} consecutive refused actions (last: {reason})"
                        result.events.append({"t": state.t, "subtask": step.name, "event": "stop", "reason": why})
                        return state, SubTaskResult(step.name, t0, state.t, False, why, max_progress=max_progress)
                    # Hold still for this tick, then re-plan from the new observation.
                    robot.command(invert_pose(state.X_WB) @ state.X_WE, last_gripper)
                    state = robot.observe()
                    history.append(self._encode(anchor, state, step))
                    self._log(result, state, step.name, progress, grip, target, f"refused: {reason}", on_step)
                    break
                refusals = 0
                last_gripper = grip
                robot.command(invert_pose(state.X_WB) @ target, grip)
                state = robot.observe()
                history.append(self._encode(anchor, state, step))
                max_progress = max(max_progress, progress)
                self._log(result, state, step.name, progress, grip, target, clamped or "ok", on_step)
                above = above + 1 if progress >= step.threshold else 0
                if above >= step.debounce:
                    return state, SubTaskResult(step.name, t0, state.t, True, "progress", max_progress=max_progress)
                if state.t - t0 >= step.time_limit or step.affordance in state.lost:
                    break

    @staticmethod
    def _log(result, state, name, progress, grip, target, status, on_step):
        log = StepLog(
            t=float(state.t),
            subtask=name,
            progress=float(progress),
            gripper_cmd=float(grip),
            target=np.asarray(target)[:3, 3].round(5).tolist(),
            ee=state.X_WE[:3, 3].round(5).tolist(),
            status=status,
        )
        result.steps.append(log)
        if on_step is not None:
            on_step(log)
