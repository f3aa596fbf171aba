"""The simulator's names and numbers, importable without MuJoCo: the control tick,
the seven sub-tasks, the layouts, the failure events and outcome classes, and the
one success rule of a rollout. Parsers, specs and benches read them from here
instead of spelling them out."""

from __future__ import annotations

from dataclasses import dataclass

CONTROL_DT = 0.1  # s: one control tick (10 Hz), what ``TeaWorld.step`` advances
# see afford.sim.layouts: the demonstrations, the paper's held-out set, robustness sets
LAYOUTS = ("ind", "ood", "start_noise", "yaw_extrap", "sector")
PAPER_OOD = ("ood",)  # the layouts Table 1's OOD column stands for
ROBUSTNESS = ("start_noise", "yaw_extrap", "sector")  # reported apart from the paper's OOD
# The one success rule of every rollout (afford.sim.rollout): once the actor is done it
# holds its last command for at most this many ticks (within the sub-task's step
# budget) until the success predicate holds; the sub-task is then judged by ``outcome``.
SETTLE_TICKS = 10


@dataclass(frozen=True)
class SubTaskSpec:
    name: str
    description: str
    affordance: str  # key of Observation.affordances the sub-task acts on
    tool: str  # key of Observation.tools
    target_object: str
    max_steps: int  # 10 Hz ticks a policy gets before the attempt counts as a timeout
    progress_threshold: float  # suggested switch threshold for composition
    # open/close changes the runner lets through (its gripper latch): as many as the
    # demonstrations make (T1 pinches the cup's wall to turn it, lets go, grasps the handle)
    gripper_changes: int = 1
    # Whether the runner maps its hand actions through the demonstrations' grasp of a held
    # tool (docs/compose.md, "Tool retargeting"): on for both tools; it carries the pour
    # (T4) to unseen teapots and the stir (T7) through the learned T6's grasp of the spoon.
    retarget_tool: bool = True
    # Whether the runner treats the affordance as round about its z axis (docs/compose.md,
    # "Round affordances"): the cup's centre for the pour and the stir, which do not care
    # where the handle points; earlier sub-tasks leave it turned 5-25 deg from where the
    # staged demonstrations had it. The saucer's demonstrations already span every yaw.
    symmetric_affordance: bool = False
    # The object whose yaw a recording of the sub-task spreads over its demonstrations
    # (afford.sim.layouts.spread_yaw), as a person showing the task would, instead of n
    # independent draws that leave wide gaps (T3's ten seeds turned the teapot only from
    # -117 to +142 deg, and the learned T3 failed most starts beyond that; docs/policy.md).
    spread_yaw: str | None = None


SUBTASKS = {
    "T1": SubTaskSpec("T1", "rotate and grasp: turn the cup (pinching its wall) until the "
                      "handle faces the robot, then grasp the handle", "cup_handle", "ee", "cup", 300, 0.9,
                      gripper_changes=3),
    "T2": SubTaskSpec("T2", "place the cup upright on the saucer and release it",
                      "saucer_center", "ee", "saucer", 200, 0.9),
    "T3": SubTaskSpec("T3", "rotate and grasp: turn the teapot by its handle until the spout "
                      "faces the cup's side, then grasp the handle", "teapot_handle", "ee",
                      "teapot", 400, 0.9, spread_yaw="teapot"),  # 40 s: a drag the other way round re-grasps
    "T4": SubTaskSpec("T4", "pour tea from the spout into the cup without spilling",
                      "cup_center", "teapot_spout", "cup", 300, 0.9, symmetric_affordance=True),
    "T5": SubTaskSpec("T5", "place the teapot upright on the marked table spot and release it",
                      "teapot_place", "ee", "table", 200, 0.9),
    "T6": SubTaskSpec("T6", "pick up the teaspoon with sugar standing in the sugar bowl",
                      "spoon_handle", "ee", "spoon", 200, 0.9),
    "T7": SubTaskSpec("T7", "put the sugar into the cup, stir, and place the spoon on the saucer",
                      "cup_center", "spoon_scoop", "cup", 400, 0.9, symmetric_affordance=True),
}
TASK_ORDER = tuple(SUBTASKS)
# Held prerequisites of a sub-task: its demonstrations (and its start when run alone)
# begin where these sub-tasks' demonstrations leave the arm, holding what they grasped.
WARMUP = {"T2": ("T1",), "T4": ("T3",), "T5": ("T3", "T4"), "T7": ("T6",)}


def homed_start(task: str) -> bool:
    """Whether ``task``'s demonstrations begin at the homed arm with an empty hand (T1, T3,
    T6): in a composite the runner homes the arm before it (``home_first``)."""
    return task not in WARMUP


def spreads_demonstrations(tasks) -> bool:
    """Whether a recording of ``tasks`` spreads its starts over its demonstrations: its
    first sub-task names a ``spread_yaw`` object (T3's teapot; ``TeaWorld.reset(demo=)``)."""
    return SUBTASKS[check_tasks(tasks)[0]].spread_yaw is not None


# per-tick failure flags of ``TeaWorld.step`` and the outcome class each one gives
EVENT_OUTCOME = {"joint_limit_violation": "joint_limit", "dropped": "dropped",
                 "knocked_over": "knocked_over", "table_collision": "table_collision"}
EVENT_NAMES = tuple(EVENT_OUTCOME)
OUTCOMES = ("success", "timeout", *EVENT_OUTCOME.values())


def check_tasks(tasks) -> tuple:
    """``tasks`` as a tuple of consecutive sub-task names; ``ValueError`` naming what is wrong."""
    if isinstance(tasks, str):
        tasks = (tasks,)
    try:
        tasks = tuple(tasks)
    except TypeError as exc:
        raise ValueError(f"tasks must be a sequence of sub-task names, got {tasks!r}") from exc
    if not tasks:
        raise ValueError("tasks must name at least one sub-task")
    for t in tasks:
        if t not in SUBTASKS:
            raise ValueError(f"unknown sub-task {t!r} in tasks; expected names from {TASK_ORDER}")
    idx = [TASK_ORDER.index(t) for t in tasks]
    if idx != list(range(idx[0], idx[0] + len(idx))):
        raise ValueError(f"tasks must be consecutive sub-tasks in order {TASK_ORDER}, got {tasks}")
    return tasks
