"""Run the scripted demonstrator through one or more consecutive sub-tasks."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from afford.sim.demos import make_demonstrator
from afford.sim.tasks import SUBTASKS, check_tasks

SETTLE_TICKS = 10  # ticks a finished demo may hold its last target while things settle


@dataclass
class EpisodeResult:
    seed: int
    tasks: tuple
    outcomes: dict  # sub-task -> outcome class
    ticks: dict  # sub-task -> control ticks used
    success: bool
    measures: dict = field(default_factory=dict)
    # sub-task -> fraction of the demonstrator's ticks after which its success predicate
    # holds to the end (None: only after the demonstration ended). A progress threshold
    # below it switches before the sub-task is done, since progress labels are t / T.
    holds_from: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"seed": self.seed, "tasks": list(self.tasks), "success": self.success,
                "outcomes": self.outcomes, "ticks": self.ticks, "measures": self.measures,
                "holds_from": self.holds_from}


def run_demo_episode(env, tasks, seed: int, frame_hook=None, demo_seed: int | None = None
                     ) -> EpisodeResult:
    """Reset ``env`` with ``seed`` and run the demonstrator for each sub-task in turn,
    each starting where the previous one ended. A sub-task stops at its step budget
    (``SUBTASKS[name].max_steps``); a failed sub-task ends the episode.
    ``frame_hook(env, obs)`` is called after every tick (for videos)."""
    tasks = check_tasks(tasks)
    obs = env.reset(seed=seed, tasks=tasks)
    rng = np.random.default_rng(seed if demo_seed is None else demo_seed)
    outcomes, ticks, holds_from = {}, {}, {}
    if frame_hook:
        frame_hook(env, obs)
    for i, name in enumerate(tasks):
        if i > 0:
            env.begin_subtask(name)
        demo = make_demonstrator(name, rng=rng)
        budget = SUBTASKS[name].max_steps
        n, settle = 0, 0
        X = g = None
        holds = []  # the predicate after each tick the demonstrator acted
        while n < budget:
            acting = not demo.done
            if acting:
                X, g = demo.act(obs)
            obs, _ = env.step(X, g)
            n += 1
            if acting:
                holds.append(bool(env.subtask_success(name)))
            if frame_hook:
                frame_hook(env, obs)
            if demo.done:
                if env.subtask_success(name) or settle >= SETTLE_TICKS:
                    break
                settle += 1
        outcomes[name] = env.outcome(name)
        ticks[name] = n
        holds_from[name] = _holds_from(holds)
        if outcomes[name] != "success":
            break
    measures = {"tea_in_cup_ml": round(env.tea_in_cup_ml, 2),
                "tea_spilled_ml": round(env.tea_spilled_ml, 2),
                "sugar_in_cup": env.sugar_in_cup, "stir_revolutions": env.stir_revolutions}
    ok = len(outcomes) == len(tasks) and all(o == "success" for o in outcomes.values())
    return EpisodeResult(seed, tasks, outcomes, ticks, ok, measures, holds_from)


def _holds_from(holds: list[bool]) -> float | None:
    """Fraction of the ticks done when the predicate starts holding for good (1-based)."""
    if not holds or not holds[-1]:
        return None
    last_false = max((i for i, h in enumerate(holds) if not h), default=-1)
    return round((last_false + 2) / len(holds), 3)
