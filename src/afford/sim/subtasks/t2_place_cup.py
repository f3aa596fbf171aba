"""T2, place the cup: carry the cup T1 grasped over the saucer, set it down upright and
let go."""

from __future__ import annotations

from afford.sim import objects as ob
from afford.sim.layouts import turned_yaw
from afford.sim.subtasks.base import SubTask


def stage_done(phys, sample) -> None:
    """T1+T2 done: the cup upright on the saucer, its handle turned as T1 leaves it."""
    sx, sy, _ = sample.poses["saucer"]
    phys.place_object("cup", sx, sy, turned_yaw(sample, "cup"), z=ob.SAUCER_THICK)


SUBTASK = SubTask(
    name="T2",
    description="place the cup upright on the saucer and release it",
    label="place cup on saucer",
    affordance="saucer_center", tool="ee", target_object="saucer", max_steps=200,
    threshold=0.87, home_object="cup", warmup=("T1",),
    stage_done=stage_done,
)
