"""The sub-tasks, one module each, and the composites: the one place that says what a
sub-task is. Specs (``afford.sim.subtasks.specs``), ``afford.evaluation.make_spec``,
the simulator's episodes, the demonstrator, the benches and ``afford train``'s data
defaults all read it from here.

A module ``tN_<what>.py`` defines ``SUBTASK``, a :class:`SubTask`: its spec fields
(affordance, tool, step budget, switch threshold, gripper changes, ...), its success
predicate, its scripted demonstrator's plan, the object the homed arm faces, its held
prerequisites (``warmup``) and resting result (``stage_done``), and its data-recipe
departures. Adding a sub-task is writing one such module and naming it in
``MODULES`` (docs/sim.md, "Adding a sub-task").

Imports numpy only (MuJoCo loads with the world, ``afford.sim.TeaWorld``), so the
command line reads the names at start-up.
"""

from __future__ import annotations

import math

import numpy as np

from afford.sim.demos import Demonstrator, RedoDemonstrator, SlipDemonstrator
from afford.sim.subtasks import (
    t1_rotate_grasp_cup,
    t2_place_cup,
    t3_rotate_grasp_teapot,
    t4_pour,
    t5_place_teapot,
    t6_pick_spoon,
    t7_stir,
)
from afford.sim.subtasks.base import Composite, SubTask

MODULES = (t1_rotate_grasp_cup, t2_place_cup, t3_rotate_grasp_teapot, t4_pour, t5_place_teapot,
            t6_pick_spoon, t7_stir)
# name -> SubTask, in the order a composite runs them (a composite's sub-tasks are consecutive)
SUBTASKS: dict[str, SubTask] = {m.SUBTASK.name: m.SUBTASK for m in MODULES}
TASK_ORDER = tuple(SUBTASKS)  # the shipped sub-tasks, in order

COMPOSITES: dict[str, Composite] = {c.name: c for c in (
    Composite("cup_rearrangement", "T1+T2", "cup rearrangement",
              "turn the cup by its handle and grasp it, place it on the saucer.", ("T1", "T2")),
    Composite("utilise_teapot", "T3+T4+T5", "utilise teapot",
              "grasp the teapot, pour tea into the cup, put the teapot down.", ("T3", "T4", "T5")),
    Composite("add_sugar", "T6+T7", "add sugar",
              "pick up the teaspoon with sugar, put it into the cup, stir, place the spoon.", ("T6", "T7")),
    Composite("serve_tea", "T1..T7", "serve tea", "the whole task.", TASK_ORDER),
)}


def check_tasks(tasks) -> tuple:
    """``tasks`` as a tuple of consecutive sub-task names; ``ValueError`` naming what is wrong."""
    order = tuple(SUBTASKS)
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
            raise ValueError(f"unknown sub-task {t!r} in tasks; expected names from {order}")
    idx = [order.index(t) for t in tasks]
    if idx != list(range(idx[0], idx[0] + len(idx))):
        raise ValueError(f"tasks must be consecutive sub-tasks in order {order}, got {tasks}")
    return tasks


def make_demonstrator(task: str, rng: np.random.Generator | None = None) -> Demonstrator:
    """Scripted demonstrator for sub-task ``task`` (its ``SubTask.plan``)."""
    if task not in SUBTASKS:
        raise ValueError(f"unknown sub-task {task!r}; expected one of {tuple(SUBTASKS)}")
    if rng is None:
        rng = np.random.default_rng()
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"rng must be a numpy Generator, got {type(rng).__name__}")
    return Demonstrator(task, rng, SUBTASKS[task].plan)


def slip_degrees(task: str, slip: float | None = None) -> float:
    """``slip`` (0 where None) checked as the most degrees a recording of ``task`` may slip
    its object by: a number >= 0, and only for a sub-task with a ``slip_at``."""
    at = SUBTASKS[task].slip_at
    if slip is None:
        return 0.0
    if not math.isfinite(slip) or slip < 0:
        raise ValueError(f"--slip must be a number of degrees >= 0, got {slip!r}")
    if slip and at is None:
        raise ValueError(f"{task} has no slip demonstration; these have: {_having('slip_at')}")
    return float(slip)


def make_recording_demonstrator(env, task: str, rng: np.random.Generator | None = None,
                                slip: float | None = None):
    """The demonstrator a recording of ``task`` in ``env`` uses: the scripted one, or with
    ``slip`` degrees its object slipping as the hand takes it, by a uniform draw within
    +/- that, where the sub-task's ``slip_at`` says (:class:`afford.sim.demos.SlipDemonstrator`)."""
    degrees = slip_degrees(task, slip)
    inner = make_demonstrator(task, rng)
    if not degrees:
        return inner
    obj, phase = SUBTASKS[task].slip_at
    # drawn from a child stream, so the plan draws what the same seed's plain one would
    slip = inner.rng.spawn(1)[0].uniform(-degrees, degrees)
    return SlipDemonstrator(env, inner, obj, phase, math.radians(slip))


def make_redo_demonstrator(env, task: str, rng: np.random.Generator | None = None,
                           slip: float | None = None) -> RedoDemonstrator:
    """The recording demonstrator of ``task`` in ``env`` (``make_recording_demonstrator``),
    showing a redo where the sub-task's ``redo_at`` says
    (:class:`afford.sim.demos.RedoDemonstrator`)."""
    check_redoes(task)
    return RedoDemonstrator(env, make_recording_demonstrator(env, task, rng, slip), *SUBTASKS[task].redo_at)


def check_redoes(task: str) -> None:
    """Raise ``ValueError``, naming the sub-tasks that have one, unless ``task`` has a redo
    demonstration (``SubTask.redo_at``)."""
    if SUBTASKS[task].redo_at is None:
        raise ValueError(f"{task} has no redo demonstration; these have: {_having('redo_at')}")


def _having(field: str) -> list[str]:
    """The sub-tasks whose ``field`` is set (what a refusal names)."""
    return sorted(t for t, st in SUBTASKS.items() if getattr(st, field) is not None)


def homed_start(task: str) -> bool:
    """Whether ``task``'s demonstrations begin at the homed arm with an empty hand (T1, T3,
    T6): in a composite the runner homes the arm before it (``home_first``)."""
    return SUBTASKS[task].homed_start


def spreads_demonstrations(tasks) -> bool:
    """Whether a recording of ``tasks`` spreads its starts over its demonstrations: its
    first sub-task names a ``spread_yaw`` object (T3's teapot; ``TeaWorld.reset(demo=)``)."""
    return SUBTASKS[check_tasks(tasks)[0]].spread_yaw is not None


def subtask_data(task: str | None) -> dict:
    """The data-recipe fields ``task`` trains with by default (empty for most sub-tasks;
    ``SubTask.data``); what a caller sets explicitly goes on top."""
    return dict(SUBTASKS[task].data) if task in SUBTASKS else {}


def subtask_epochs(task: str | None, preset_epochs: int) -> int:
    """The epochs ``task`` trains for with a preset of ``preset_epochs``: the preset's times
    its ``epochs_scale`` (the preset's own for a task that is no shipped sub-task)."""
    scale = SUBTASKS[task].epochs_scale if task in SUBTASKS else 1.0
    return max(1, round(preset_epochs * scale))


def subtask_preset(task: str | None, default: str) -> str:
    """The training preset ``task`` takes where the caller names none: its own
    (``SubTask.preset``: T1 trains with ``cpu``), else ``default``."""
    own = SUBTASKS[task].preset if task in SUBTASKS else None
    return own or default


# the sub-tasks whose data recipe departs from the defaults, for help texts
SUBTASK_DATA = {t: dict(s.data) for t, s in SUBTASKS.items() if s.data}
# the sub-tasks that train with a preset of their own where none is named, for help texts
SUBTASK_PRESETS = {t: s.preset for t, s in SUBTASKS.items() if s.preset}


def task_groups() -> dict[str, tuple[str, tuple]]:
    """The benches' rows: ``{name: (label, sub-tasks)}`` for every sub-task on its own,
    then every composite."""
    rows = {t: (f"({t}) {s.label}", (t,)) for t, s in SUBTASKS.items()}
    rows.update({c.name: (f"({c.tag}) {c.label}", c.tasks) for c in COMPOSITES.values()})
    return rows


__all__ = ["COMPOSITES", "Composite", "SUBTASKS", "SUBTASK_DATA", "SUBTASK_PRESETS", "SubTask", "TASK_ORDER",
           "check_tasks", "homed_start", "make_demonstrator", "spreads_demonstrations", "subtask_data",
           "subtask_epochs", "subtask_preset", "task_groups"]
