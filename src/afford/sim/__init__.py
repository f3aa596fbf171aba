"""MuJoCo tea-serving world: the project's own Panda model, an operational-space
controller tracking 10 Hz end-effector targets, the tea set with procedural
variants, the seven sub-tasks with simulator-state success predicates, seeded
layouts and scripted demonstrators. See docs/sim.md.

The package imports lazily (PEP 562): ``afford.sim.catalog`` (names and numbers),
``afford.sim.subtasks`` (the sub-tasks, one module each),
``afford.sim.layouts``, ``afford.sim.demos`` and ``afford.sim.rollout`` load
without MuJoCo; MuJoCo loads with the first name that needs it (``TeaWorld``).
"""

import os

from afford._lazy import lazy_exports

# headless rendering unless the caller chose a backend (must precede the mujoco import)
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

_HOME = {
    "CONTROL_DT": "catalog", "LAYOUTS": "catalog", "OUTCOMES": "catalog",
    "SETTLE_TICKS": "catalog",
    "COMPOSITES": "subtasks", "SUBTASKS": "subtasks", "TASK_ORDER": "subtasks", "SubTask": "subtasks",
    "check_tasks": "subtasks", "spreads_demonstrations": "subtasks",
    "CUP_VARIANTS": "objects", "TEAPOT_VARIANTS": "objects",
    "Demonstrator": "demos", "make_demonstrator": "subtasks",
    "RedoDemonstrator": "demos", "make_redo_demonstrator": "subtasks", "check_redoes": "subtasks",
    "SlipDemonstrator": "demos", "make_recording_demonstrator": "subtasks", "slip_degrees": "subtasks",
    "EpisodeResult": "rollout", "run_episode": "rollout", "run_subtask": "rollout",
    "PHYSICS_DT": "scene",
    "Observation": "world", "TeaPhysics": "world",
    "StagingError": "episode", "TeaWorld": "episode",
}

__all__ = sorted(_HOME)


__getattr__, __dir__ = lazy_exports(__name__, _HOME)
