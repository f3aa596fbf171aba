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

    def to_dict(self) -> dict:
        return {"seed": self.seed, "tasks": list(self.tasks), "success": self.success,
                "outcomes": self.outcomes, "ticks": self.ticks, "measures": self.measures}


def run_demo_episode(env, tasks, seed: int, frame_hook=None, demo_seed: int | None = None
                     ) -> EpisodeResult:
    """Reset ``env`` with ``seed`` and run the demonstrator for each sub-task in turn,
    each starting where the previous one ended. A sub-task stops at its step budget
    (``SUBTASKS[name].max_steps``); a failed sub-task ends the episode.
    ``frame_hook(env, obs)`` is called after every tick (for videos)."""
    tasks = check_tasks(tasks)
    obs = env.reset(seed=seed, tasks=tasks)
    rng = np.random.default_rng(seed if demo_seed is None else demo_seed)
    outcomes, ticks = {}, {}
    if frame_hook:
        frame_hook(env, obs)
    for i, name in enumerate(tasks):
        if i > 0:
            env.begin_subtask(name)
        demo = make_demonstrator(name, rng=rng)
        budget = SUBTASKS[name].max_steps
        n, settle = 0, 0
        X = g = None
        while n < budget:
            if not demo.done:
                X, g = demo.act(obs)
            obs, _ = env.step(X, g)
            n += 1
            if frame_hook:
                frame_hook(env, obs)
            if demo.done:
                if env.subtask_success(name) or settle >= SETTLE_TICKS:
                    break
                settle += 1
        outcomes[name] = env.outcome(name)
        ticks[name] = n
        if outcomes[name] != "success":
            break
    measures = {"tea_in_cup_ml": round(env.tea_in_cup_ml, 2),
                "tea_spilled_ml": round(env.tea_spilled_ml, 2),
                "sugar_in_cup": env.sugar_in_cup, "stir_revolutions": env.stir_revolutions}
    ok = len(outcomes) == len(tasks) and all(o == "success" for o in outcomes.values())
    return EpisodeResult(seed, tasks, outcomes, ticks, ok, measures)
