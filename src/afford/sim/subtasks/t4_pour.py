"""T4, pour: tilt the teapot T3 grasped over the cup until it holds the target amount of
tea, without spilling, and set the teapot upright aside."""

from __future__ import annotations

import math

from afford.sim import predicates as pr
from afford.sim.subtasks.base import SubTask

POUR_TARGET_ML = 100.0
POUR_MAX_SPILL_ML = 10.0


def success(world) -> bool:
    """At least POUR_TARGET_ML in the cup, at most POUR_MAX_SPILL_ML spilled, none in the
    air, the cup upright on the saucer and the teapot still in the hand."""
    cup_ok = world.tilt("cup") < math.radians(10) and pr.touching(world, "cup", "saucer")
    flowing = world.tea_in_flight
    return (world.tea_in_cup_ml >= POUR_TARGET_ML and world.tea_spilled_ml <= POUR_MAX_SPILL_ML
            and cup_ok and not flowing and world.held == "teapot")

SUBTASK = SubTask(
    name="T4",
    description="pour tea from the spout into the cup without spilling",
    label="pour tea into cup",
    affordance="cup_center", tool="teapot_spout", target_object="cup", max_steps=300,
    threshold=0.9, home_object="teapot", warmup=("T3",),
    symmetric_affordance=True,
    success=success,
)
