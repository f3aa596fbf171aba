"""T3, rotate and grasp the teapot: drag its handle round with the open fingers until the
spout faces the cup's side, then grasp the handle."""

from __future__ import annotations

import math

from afford.data.recipe import CONTACT_NOISE_SIGMA
from afford.sim import predicates as pr
from afford.sim.subtasks.base import SubTask


def success(world) -> bool:
    """The teapot held by its handle, lifted, upright within 20 deg, the handle turned round."""
    base_z = world.site_pose("teapot_base")[2, 3]
    return (pr.held_by_handle(world, "teapot") and base_z > 0.03
            and world.tilt("teapot") < math.radians(20) and pr.handle_turned(world, "teapot"))


def note_start(world) -> None:
    pr.note_turn_start(world, "teapot")

SUBTASK = SubTask(
    name="T3",
    description="rotate and grasp: turn the teapot by its handle until the spout faces the cup's side, "
                "then grasp the handle",
    label="rotate and grasp teapot",
    affordance="teapot_handle", tool="ee", target_object="teapot",
    max_steps=400,  # 40 s: a drag the other way round re-grasps
    threshold=0.95, home_object="teapot",
    spread_yaw="teapot",
    success=success, note_start=note_start,
    # the open fingers drag a 1 cm bar: the default 1 cm of copy noise hid whether they
    # straddled it (docs/policy.md, "Copies noisy at the scale of the contact")
    data={"noise_sigma": CONTACT_NOISE_SIGMA},
    spec_notes={"name": "rotate and grasp: turn the teapot by its handle, then grasp it",
                "time_limit": "seconds: a drag that needed the other hand orientation re-grasps"},
)
