"""T6, pick up the teaspoon: grasp the spoon standing in the sugar bowl square to its
flat side and lift it straight up, sugar on the scoop."""

from __future__ import annotations

from afford.data.recipe import DataRecipe
from afford.sim import predicates as pr
from afford.sim.demos import (
    plan_handle_grasp,
)
from afford.sim.subtasks.base import SubTask


def success(world) -> bool:
    """The spoon held by its handle with its sugar, the scoop 2 cm above the bowl's rim."""
    scoop_z = world.site_pose("spoon_scoop")[2, 3]
    rim_z = world.site_pose("bowl_center")[2, 3]
    return (pr.held_by_handle(world, "spoon") and world.sugar_loaded
            and scoop_z > rim_z + 0.02)


def plan(obs, rng, ctx):
    # grasp the standing spoon square to its flat side and lift it straight up: the
    # scoop leaves the sugar level enough (< 30 degrees) to keep its load
    return plan_handle_grasp("spoon_handle", normal=True)(obs, rng, ctx)


SUBTASK = SubTask(
    name="T6",
    description="pick up the teaspoon with sugar standing in the sugar bowl",
    label="pick up teaspoon with sugar",
    instruction="Pick up the teaspoon with sugar from the sugar bowl.",
    affordance="spoon_handle", tool="ee", target_object="spoon", max_steps=200,
    threshold=0.95, home_object="spoon",
    success=success, plan=plan,
    # Its demonstrations end the moment the scoop clears the rim, so a learned T6 that has
    # lifted the spoon sat in a state no window observed: its progress levelled at 0.92-0.96
    # under the 0.95 switch and the hand drifted on into a joint limit. Windows that observe
    # the last steps, holding there at progress 1, teach it that it is done (docs/policy.md).
    data={"end_windows": DataRecipe().max_end_windows},
)
