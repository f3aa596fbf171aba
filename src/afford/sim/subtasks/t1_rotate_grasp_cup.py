"""T1, rotate and grasp the cup: pinch its wall, turn it until the handle faces the
robot, let go and grasp the handle from above."""

from __future__ import annotations

import math

from afford.sim import predicates as pr
from afford.sim.subtasks.base import SubTask


def success(world) -> bool:
    """The cup held by its handle, lifted, upright within 20 deg, the handle turned round."""
    base_z = world.site_pose("cup_base")[2, 3]
    return (pr.held_by_handle(world, "cup") and base_z > 0.03 and world.tilt("cup") < math.radians(20)
            and pr.handle_turned(world, "cup"))


def note_start(world) -> None:
    pr.note_turn_start(world, "cup")


SUBTASK = SubTask(
    name="T1",
    description="rotate and grasp: turn the cup (pinching its wall) until the handle faces the robot, "
                "then grasp the handle",
    label="rotate and grasp cup",
    affordance="cup_handle", tool="ee", target_object="cup", max_steps=300,
    threshold=0.95, home_object="cup",
    gripper_changes=3,
    success=success, note_start=note_start,
    spec_notes={"name": "rotate and grasp: pinch the cup's wall, turn it until the handle faces the robot, "
                        "grasp the handle",
                "gripper_changes": "pinch, let go, grasp the handle (afford.sim.SUBTASKS)"},
)
