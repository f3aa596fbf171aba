"""T1, rotate and grasp the cup: pinch its wall, turn it until the handle faces the
robot, let go and grasp the handle from above."""

from __future__ import annotations

from afford.sim.subtasks.base import SubTask

SUBTASK = SubTask(
    name="T1",
    description="rotate and grasp: turn the cup (pinching its wall) until the handle faces the robot, "
                "then grasp the handle",
    label="rotate and grasp cup",
    affordance="cup_handle", tool="ee", target_object="cup", max_steps=300,
    threshold=0.95, home_object="cup",
    gripper_changes=3,
    spec_notes={"name": "rotate and grasp: pinch the cup's wall, turn it until the handle faces the robot, "
                        "grasp the handle",
                "gripper_changes": "pinch, let go, grasp the handle (afford.sim.SUBTASKS)"},
)
