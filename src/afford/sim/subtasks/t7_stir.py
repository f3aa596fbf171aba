"""T7, stir: put the sugar on the spoon T6 picked up into the cup, stir, and lay the spoon
on the saucer."""

from __future__ import annotations

import math

import numpy as np

from afford.data.recipe import CONTACT_NOISE_SIGMA
from afford.sim import objects as ob
from afford.sim import predicates as pr
from afford.sim.subtasks.base import SubTask

STIR_REVOLUTIONS = 2


def success(world) -> bool:
    """The sugar in the cup, stirred STIR_REVOLUTIONS times, the spoon released at rest on
    the saucer (scoop over it, clear of the bowl), the cup upright on the saucer."""
    pairs = pr.contact_bodies(world)
    X_S, X_O = world.site_pose("spoon_scoop"), world.site_pose("saucer_center")
    scoop_on = np.linalg.norm(X_S[:2, 3] - X_O[:2, 3]) < ob.SAUCER_RADIUS
    return (world.sugar_in_cup and world.stir_revolutions >= STIR_REVOLUTIONS
            and world.held != "spoon" and not pr.robot_touching(world, "spoon", pairs)
            and pr.touching(world, "spoon", "saucer", pairs) and scoop_on
            and not pr.touching(world, "spoon", "bowl", pairs) and pr.speed(world, "spoon") < 0.02
            and world.tilt("cup") < math.radians(10) and pr.touching(world, "cup", "saucer", pairs))

SUBTASK = SubTask(
    name="T7",
    description="put the sugar into the cup, stir, and place the spoon on the saucer",
    label="stir spoon in cup",
    affordance="cup_center", tool="spoon_scoop", target_object="cup", max_steps=400,
    threshold=0.95, home_object="spoon", warmup=("T6",),
    symmetric_affordance=True,
    success=success,
    # It stirs for a demonstrated number of revolutions and then leaves: without a memory
    # of its progress the policy skipped the stir in a third of the episodes. Its stir
    # draws a 10-12 mm circle, which 1 cm of copy noise hid (docs/policy.md).
    data={"progress_input": True, "noise_sigma": CONTACT_NOISE_SIGMA},
)
