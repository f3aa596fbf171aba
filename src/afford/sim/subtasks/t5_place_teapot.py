"""T5, place the teapot: carry the poured teapot to its marked spot on the table, set it
down upright and let go."""

from __future__ import annotations

import math

import numpy as np

from afford.sim import predicates as pr
from afford.sim.demos import plan_place
from afford.sim.layouts import turned_yaw
from afford.sim.subtasks.base import SubTask

STAGED_TEA_ML = 150.0  # tea in the cup when T3..T5 count as done


def success(world) -> bool:
    """The teapot released upright on the table within 4 cm of its spot, at rest."""
    pairs = pr.contact_bodies(world)
    X_T, X_P = world.site_pose("teapot_base"), world.site_pose("teapot_place")
    off = np.linalg.norm(X_T[:2, 3] - X_P[:2, 3])
    on_table = world.body_pose("teapot")[2, 3] < 0.005
    return (world.held != "teapot" and not pr.robot_touching(world, "teapot", pairs)
            and on_table and off < 0.04 and world.tilt("teapot") < math.radians(10)
            and pr.speed(world, "teapot") < 0.02)


def stage_done(phys, sample) -> None:
    """T3..T5 done: the teapot on its spot, its handle turned as T3 leaves it, tea in the cup."""
    px, py, _ = sample.poses["place"]
    phys.place_object("teapot", px, py, turned_yaw(sample, "teapot"))
    phys.fill_cup(STAGED_TEA_ML)


plan = plan_place("teapot_base", "teapot_place", clearance=0.006, max_off=0.01)


SUBTASK = SubTask(
    name="T5",
    description="place the teapot upright on the marked table spot and release it",
    label="place teapot on table",
    instruction="Put the teapot down upright on its spot on the table and let go of it.",
    affordance="teapot_place", tool="ee", target_object="table", max_steps=200,
    threshold=0.6, home_object="teapot", warmup=("T3", "T4"),
    success=success, plan=plan, stage_done=stage_done,
)
