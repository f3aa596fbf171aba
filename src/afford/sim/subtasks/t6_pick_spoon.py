"""T6, pick up the teaspoon: grasp the spoon standing in the sugar bowl square to its
flat side and lift it straight up, sugar on the scoop."""

from __future__ import annotations

from afford.sim.subtasks.base import SubTask

SUBTASK = SubTask(
    name="T6",
    description="pick up the teaspoon with sugar standing in the sugar bowl",
    label="pick up teaspoon with sugar",
    affordance="spoon_handle", tool="ee", target_object="spoon", max_steps=200,
    threshold=0.95, home_object="spoon",
)
