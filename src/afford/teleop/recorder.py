"""Teleoperated episodes on any :class:`afford.compose.Robot`, written with the dataset
writer ``afford collect`` uses (:class:`EpisodeBuilder`, :class:`DatasetWriter`).

Each tick: read the device, move the target by its increment (kept within
``max_step``/``max_turn`` of the measured end effector, so a stalled arm does not
wind the target up), record the step -- the observation and the command sent
after it, as the scripted recorder does -- and send the command. The ``n`` key
(or a device button) starts the next sub-task: steps after it carry the next
label. Each finished episode is written at once, so an interrupt loses at most
the episode in progress.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from afford.compose.robot import close_robot, start_robot
from afford.data.episode import EpisodeBuilder
from afford.data.storage import DatasetWriter
from afford.frames import invert_pose, rotation_angle


@dataclass
class TeleopResult:
    saved: list[int] = field(default_factory=list)  # dataset indices written this run
    discarded: list[str] = field(default_factory=list)  # why each dropped episode was dropped
    quit: bool = False


def _move_target(target: np.ndarray, dp, dr, X_WE: np.ndarray, max_step: float, max_turn: float) -> np.ndarray:
    X = target.copy()
    X[:3, 3] = X[:3, 3] + np.asarray(dp, dtype=np.float64)
    dr = np.asarray(dr, dtype=np.float64)
    if np.any(dr):
        X[:3, :3] = Rotation.from_rotvec(dr).as_matrix() @ X[:3, :3]
    # keep the target within reach of where the arm is
    off = X[:3, 3] - X_WE[:3, 3]
    dist = float(np.linalg.norm(off))
    if dist > max_step:
        X[:3, 3] = X_WE[:3, 3] + off * (max_step / dist)
    turn = float(rotation_angle(X[:3, :3], X_WE[:3, :3]))
    if turn > max_turn:
        rv = Rotation.from_matrix(X[:3, :3] @ X_WE[:3, :3].T).as_rotvec()
        X[:3, :3] = Rotation.from_rotvec(rv * (max_turn / turn)).as_matrix() @ X_WE[:3, :3]
    return X


def record_teleop_episode(robot, device, subtasks: dict, tasks: Sequence[str], fps: float,
                          max_steps: int = 3000, max_step: float = 0.05, max_turn: float = 0.35,
                          judge: Callable | None = None, on_step: Callable | None = None):
    """One teleoperated episode of ``tasks`` (in order) on a started ``robot``.

    ``subtasks[name]`` is ``{"affordance": ..., "tool": ...}``. ``judge(name)``,
    where success can be judged by the machine (the simulator), returns
    ``(ok, outcome)`` when a sub-task ends; without it the operator's finish key is
    the verdict. Returns ``(episode or None, status)`` with status ``"finished"``,
    ``"discarded"``, ``"quit"`` or ``"max_steps"``.
    """
    tasks = list(tasks)
    state = robot.observe()
    t0 = float(state.t)
    target = state.X_WE.copy()
    grip = 1.0 if state.gripper > 0.5 else 0.0
    builder = EpisodeBuilder(fps, {t: dict(subtasks[t]) for t in tasks})
    k = 0
    recorded: list[str] = []  # sub-tasks that got at least one step, in order
    outcomes: dict[str, str] = {}
    status = "max_steps"
    if hasattr(robot, "begin_subtask"):
        robot.begin_subtask(tasks[0])
    for _ in range(int(max_steps)):
        cmd = device.poll(state, target)
        if cmd.quit or cmd.discard:
            return None, "quit" if cmd.quit else "discarded"
        if cmd.next_subtask or cmd.finish:
            if tasks[k] in recorded and judge is not None and tasks[k] not in outcomes:
                ok, why = judge(tasks[k])
                outcomes[tasks[k]] = "success" if ok else str(why)
            if cmd.finish or k + 1 == len(tasks):
                status = "finished"
                break
            k += 1
            if hasattr(robot, "begin_subtask"):
                robot.begin_subtask(tasks[k])
        if cmd.toggle_gripper:
            grip = 1.0 - grip
        target = _move_target(target, cmd.dp, cmd.dr, state.X_WE, max_step, max_turn)
        if not recorded or recorded[-1] != tasks[k]:
            recorded.append(tasks[k])
        builder.add_step(timestamp=float(state.t) - t0, X_WE=state.X_WE, X_WE_target=target,
                         gripper=state.gripper, gripper_cmd=grip, tools=state.tools,
                         affordances=state.affordances, subtask=tasks[k], X_WB=state.X_WB)
        robot.command(invert_pose(state.X_WB) @ target, grip)
        state = robot.observe()
        if on_step is not None:
            on_step(state, target, tasks[k])
    if not recorded:
        return None, "discarded" if status == "finished" else status
    if judge is not None:
        for t in recorded:  # a sub-task never marked finished is judged now
            if t not in outcomes:
                ok, why = judge(t)
                outcomes[t] = "success" if ok else str(why)
        success = all(outcomes[t] == "success" for t in recorded)
    else:
        success = status == "finished"
        outcomes = {t: "kept by the operator" if success else status for t in recorded}
    outcome = "success" if success else "; ".join(f"{t}: {o}" for t, o in outcomes.items())
    ep = builder.finish(tasks=recorded, outcome=outcome, success=success,
                        extra={"outcomes": outcomes, "teleop": True, "status": status})
    ep.subtasks = {t: ep.subtasks[t] for t in recorded}  # only the sub-tasks that were recorded
    return ep.validate(), status


def record_teleop_episodes(out, make_episode_robot: Callable, device, subtasks: dict,
                           tasks: Sequence[str], episodes: int, fps: float, layout: str = "",
                           judge_for: Callable | None = None, keep_failed: bool = False,
                           print_fn=print, max_attempts: int | None = None,
                           **episode_kwargs) -> TeleopResult:
    """Record until ``episodes`` were kept (or the operator quits) into dataset ``out``.

    ``make_episode_robot(i) -> (robot, seed or None)`` prepares episode ``i`` (a
    reset simulator, or the arm as it stands); ``judge_for(robot)`` gives that
    episode's ``judge`` (the simulator's success predicates). Failed judged
    episodes are dropped unless ``keep_failed``, as ``afford collect`` does; after
    ``max_attempts`` episodes (default ``3 * episodes + 10``) recording stops.
    """
    budget = max_attempts if max_attempts is not None else 3 * episodes + 10
    res = TeleopResult()
    robot = None
    with DatasetWriter(out, fps=fps) as writer:
        kept = 0
        attempt = 0
        try:
            while kept < episodes and attempt < budget:
                new, seed = make_episode_robot(attempt)
                if robot is not None and new is not robot:
                    close_robot(robot)
                robot = new
                attempt += 1
                start_robot(robot)  # an arm homes again: the next episode starts from there
                ep, status = record_teleop_episode(robot, device, subtasks, tasks, fps,
                                                   judge=judge_for(robot) if judge_for else None,
                                                   **episode_kwargs)
                if hasattr(robot, "stop"):
                    robot.stop()  # at rest while the operator resets the scene
                kept += _keep(writer, res, ep, status, layout, seed, keep_failed, print_fn)
                if res.quit:
                    break
        finally:
            if robot is not None:
                close_robot(robot)
    return res


def _keep(writer, res: TeleopResult, ep, status: str, layout: str, seed, keep_failed: bool,
          print_fn) -> int:
    """Write ``ep`` if it is to be kept; 1 if it was written."""
    if status == "quit":
        res.quit = True
        print_fn("quit: the episode in progress was dropped")
        return 0
    if ep is None:
        res.discarded.append(status)
        print_fn(f"episode dropped ({status})")
        return 0
    if not ep.success and not keep_failed:
        res.discarded.append(ep.outcome)
        print_fn(f"episode failed and was dropped: {ep.outcome}")
        return 0
    ep.layout, ep.seed = layout, seed
    index = writer.add_episode(ep)
    res.saved.append(index)
    # A failed outcome names its sub-tasks already ("T1: timeout"); a success does not.
    verdict = f"{', '.join(ep.tasks)}: success" if ep.success else ep.outcome
    print_fn(f"episode {index} saved ({ep.length} steps, {verdict})")
    return 1
