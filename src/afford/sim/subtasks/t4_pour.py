"""T4, pour: tilt the teapot T3 grasped over the cup until it holds the target amount of
tea, without spilling, and set the teapot upright aside."""

from __future__ import annotations

from afford.sim.subtasks.base import SubTask

SUBTASK = SubTask(
    name="T4",
    description="pour tea from the spout into the cup without spilling",
    label="pour tea into cup",
    affordance="cup_center", tool="teapot_spout", target_object="cup", max_steps=300,
    threshold=0.9, home_object="teapot", warmup=("T3",),
    symmetric_affordance=True,
)
