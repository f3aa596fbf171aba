"""MuJoCo tea-serving world: the project's own Panda model, an operational-space
controller tracking 10 Hz end-effector targets, the tea set with procedural
variants, the seven sub-tasks with simulator-state success predicates, seeded
layouts and scripted demonstrators. See docs/sim.md."""

import os

# headless rendering unless the caller chose a backend (must precede the mujoco import)
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

from afford.sim.demos import Demonstrator, make_demonstrator
from afford.sim.layouts import LAYOUTS
from afford.sim.objects import CUP_VARIANTS, TEAPOT_VARIANTS
from afford.sim.tasks import OUTCOMES, SUBTASKS, TASK_ORDER, SubTaskSpec
from afford.sim.world import CONTROL_DT, PHYSICS_DT, Observation, TeaWorld

__all__ = [
    "CONTROL_DT",
    "CUP_VARIANTS",
    "LAYOUTS",
    "OUTCOMES",
    "PHYSICS_DT",
    "SUBTASKS",
    "TASK_ORDER",
    "TEAPOT_VARIANTS",
    "Demonstrator",
    "Observation",
    "SubTaskSpec",
    "TeaWorld",
    "make_demonstrator",
]
