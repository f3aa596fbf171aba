"""The one rollout loop: an actor (the scripted demonstrator, or anything with
``act(obs) -> (X_WE_target, gripper_cmd)`` and ``done``) through one sub-task, or
through consecutive sub-tasks as an episode.

The one stopping rule and definition of success, used by recording
(``afford.data.record``), staging (``afford.sim.episode``), ``afford sim demo`` and
the benchmarks: the actor acts until it is done or the sub-task's step budget
(``SUBTASKS[name].max_steps``) is spent; once done, its last command is held for at
most ``SETTLE_TICKS`` ticks (within the budget) until the success predicate holds.
The sub-task is then judged by ``env.outcome(name)``: the first failure event since
it began, else ``success`` if the predicate holds, else ``timeout``.

No MuJoCo here: the loop drives any world with ``reset(seed=, tasks=)``,
``step(X_WE_target, gripper_cmd)``, ``subtask_success(name)``, ``outcome(name)`` and
optionally ``begin_subtask(name)`` and ``measures()``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from afford.sim.catalog import SETTLE_TICKS
from afford.sim.subtasks import SUBTASKS, check_tasks, make_demonstrator


@dataclass
class SubtaskRun:
    name: str
    outcome: str  # an afford.sim.catalog.OUTCOMES class (or what the world's outcome() says)
    ticks: int  # control ticks used, settle ticks included
    holds: list  # the predicate after each tick the actor acted
    obs: object  # the observation after the last tick

    @property
    def success(self) -> bool:
        return self.outcome == "success"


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


def run_subtask(env, name: str, actor, obs, max_steps: int | None = None,
                on_step: Callable | None = None, step_kwargs: dict | None = None) -> SubtaskRun:
    """Run ``actor`` on sub-task ``name`` from ``obs`` under the one stopping rule
    (module docstring). ``on_step(name, obs, X_WE_target, gripper_cmd, next_obs)`` is
    called after every tick with the observation the command was chosen on and the one
    after it. ``max_steps`` defaults to the sub-task's budget."""
    budget = SUBTASKS[name].max_steps if max_steps is None else int(max_steps)
    kw = step_kwargs or {}
    n, settle = 0, 0
    X = g = None
    holds = []
    while n < budget:
        acting = not actor.done
        if acting:
            X, g = actor.act(obs)
        prev = obs
        obs, _ = env.step(X, g, **kw)
        n += 1
        if acting:
            holds.append(bool(env.subtask_success(name)))
        if on_step is not None:
            on_step(name, prev, X, g, obs)
        if actor.done:
            if env.subtask_success(name) or settle >= SETTLE_TICKS:
                break
            settle += 1
    return SubtaskRun(name, str(env.outcome(name)), n, holds, obs)


def run_episode(env, tasks, seed: int, make_actor: Callable = make_demonstrator,
                demo_seed: int | None = None, on_reset: Callable | None = None,
                on_step: Callable | None = None, step_kwargs: dict | None = None,
                max_steps: dict | None = None, reset_kwargs: dict | None = None) -> EpisodeResult:
    """Reset ``env`` with ``seed`` and run ``make_actor(name, rng)`` (the scripted
    demonstrator by default; ``rng`` seeded with ``demo_seed``, default ``seed``, and
    shared by the sub-tasks) for each sub-task in turn, each starting where the
    previous one ended; a failed sub-task ends the episode. ``on_reset(obs)`` sees the
    first observation; ``on_step`` and ``step_kwargs`` are as in :func:`run_subtask`
    (``step_kwargs`` also go to ``reset``, e.g. ``render=True``); ``max_steps`` maps
    sub-tasks to step budgets other than ``SUBTASKS[name].max_steps``; ``reset_kwargs`` go
    to ``reset`` only (a recording's ``demo=k``)."""
    tasks = check_tasks(tasks)
    kw = step_kwargs or {}
    obs = env.reset(seed=seed, tasks=tasks, **kw, **(reset_kwargs or {}))
    if on_reset is not None:
        on_reset(obs)
    rng = np.random.default_rng(seed if demo_seed is None else demo_seed)
    outcomes, ticks, holds_from = {}, {}, {}
    for i, name in enumerate(tasks):
        if i > 0 and hasattr(env, "begin_subtask"):
            env.begin_subtask(name)  # failure events count for the sub-task now running
        run = run_subtask(env, name, make_actor(name, rng), obs, (max_steps or {}).get(name),
                          on_step=on_step, step_kwargs=kw)
        obs = run.obs
        outcomes[name] = run.outcome
        ticks[name] = run.ticks
        holds_from[name] = _holds_from(run.holds)
        if not run.success:
            break
    measures = env.measures() if hasattr(env, "measures") else {}
    ok = len(outcomes) == len(tasks) and all(o == "success" for o in outcomes.values())
    return EpisodeResult(seed, tasks, outcomes, ticks, ok, measures, holds_from)


def run_demo_episode(env, tasks, seed: int, frame_hook=None, demo_seed: int | None = None
                     ) -> EpisodeResult:
    """:func:`run_episode` with the scripted demonstrator; ``frame_hook(env, obs)`` is
    called after the reset and after every tick (for videos)."""
    hooks = {}
    if frame_hook is not None:
        hooks = {"on_reset": lambda obs: frame_hook(env, obs),
                 "on_step": lambda _name, _obs, _X, _g, nxt: frame_hook(env, nxt)}
    return run_episode(env, tasks, seed, demo_seed=demo_seed, **hooks)


def _holds_from(holds: list[bool]) -> float | None:
    """Fraction of the ticks done when the predicate starts holding for good (1-based)."""
    if not holds or not holds[-1]:
        return None
    last_false = max((i for i, h in enumerate(holds) if not h), default=-1)
    return round((last_false + 2) / len(holds), 3)
