"""T7, stir: put the sugar on the spoon T6 picked up into the cup, stir, and lay the spoon
on the saucer."""

from __future__ import annotations

from afford.data.recipe import CONTACT_NOISE_SIGMA
from afford.sim.subtasks.base import SubTask

SUBTASK = SubTask(
    name="T7",
    description="put the sugar into the cup, stir, and place the spoon on the saucer",
    label="stir spoon in cup",
    affordance="cup_center", tool="spoon_scoop", target_object="cup", max_steps=400,
    threshold=0.95, home_object="spoon", warmup=("T6",),
    symmetric_affordance=True,
    # It stirs for a demonstrated number of revolutions and then leaves: without a memory
    # of its progress the policy skipped the stir in a third of the episodes. Its stir
    # draws a 10-12 mm circle, which 1 cm of copy noise hid (docs/policy.md).
    data={"progress_input": True, "noise_sigma": CONTACT_NOISE_SIGMA},
)
