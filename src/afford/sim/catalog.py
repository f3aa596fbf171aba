"""The simulator's names and numbers, importable without MuJoCo: the control tick,
the layouts, the failure events and outcome classes, and the one success rule of a
rollout. Parsers, specs and benches read them from here instead of spelling them out;
the sub-tasks themselves are ``afford.sim.subtasks``."""

from __future__ import annotations

CONTROL_DT = 0.1  # s: one control tick (10 Hz), what ``TeaWorld.step`` advances
# see afford.sim.layouts: the demonstrations, the paper's held-out set, robustness sets
LAYOUTS = ("ind", "ood", "start_noise", "yaw_extrap", "sector")
PAPER_OOD = ("ood",)  # the layouts Table 1's OOD column stands for
ROBUSTNESS = ("start_noise", "yaw_extrap", "sector")  # reported apart from the paper's OOD
# The one success rule of every rollout (afford.sim.rollout): once the actor is done it
# holds its last command for at most this many ticks (within the sub-task's step
# budget) until the success predicate holds; the sub-task is then judged by ``outcome``.
SETTLE_TICKS = 10


# per-tick failure flags of ``TeaWorld.step`` and the outcome class each one gives
EVENT_OUTCOME = {"joint_limit_violation": "joint_limit", "dropped": "dropped",
                 "knocked_over": "knocked_over", "table_collision": "table_collision"}
EVENT_NAMES = tuple(EVENT_OUTCOME)
OUTCOMES = ("success", "timeout", *EVENT_OUTCOME.values())
