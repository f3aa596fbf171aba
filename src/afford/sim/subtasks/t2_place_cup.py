"""T2, place the cup: carry the cup T1 grasped over the saucer, set it down upright and
let go."""

from __future__ import annotations

import math

import numpy as np

from afford.sim import objects as ob
from afford.sim import predicates as pr
from afford.sim.demos import (
    plan_place,
)
from afford.sim.layouts import turned_yaw
from afford.sim.subtasks.base import SubTask


def success(world) -> bool:
    """The cup released upright on the saucer within 3 cm of its centre, the hand clear."""
    pairs = pr.contact_bodies(world)
    X_C, X_S = world.site_pose("cup_base"), world.site_pose("saucer_center")
    off = np.linalg.norm(X_C[:2, 3] - X_S[:2, 3])
    tcp_far = np.linalg.norm(world.site_pose("tcp")[:3, 3] - world.site_pose("cup_handle")[:3, 3])
    return (pr.resting_released(world, "cup", "saucer", pairs) and off < 0.03
            and world.tilt("cup") < math.radians(10) and world.tilt("saucer") < math.radians(10)
            and tcp_far > 0.02)


def stage_done(phys, sample) -> None:
    """T1+T2 done: the cup upright on the saucer, its handle turned as T1 leaves it."""
    sx, sy, _ = sample.poses["saucer"]
    phys.place_object("cup", sx, sy, turned_yaw(sample, "cup"), z=ob.SAUCER_THICK)


plan = plan_place("cup_base", "saucer_center", clearance=0.006, max_off=0.006)


SUBTASK = SubTask(
    name="T2",
    description="place the cup upright on the saucer and release it",
    label="place cup on saucer",
    instruction="Put the cup upright on the saucer and let go of it.",
    affordance="saucer_center", tool="ee", target_object="saucer", max_steps=200,
    threshold=0.87, home_object="cup", warmup=("T1",),
    success=success, plan=plan, stage_done=stage_done,
)
