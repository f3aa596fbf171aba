"""T4, pour: tilt the teapot T3 grasped over the cup until it holds the target amount of
tea, without spilling, and set the teapot upright aside."""

from __future__ import annotations

import math

import numpy as np

from afford.frames import invert_pose, make_pose, so3
from afford.sim import predicates as pr
from afford.sim.catalog import CONTROL_DT
from afford.sim.demos import (
    Phase,
    const_goal,
    offset_goal,
    operator_style,
)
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


# ---------------------------------------------------------------- demonstrator
POUR_LEAVE = (0.08, 0.04)  # metres aside and up that the poured teapot leaves the cup
POUR_RISE = 0.03  # metres the spout rises while the cup fills (the height tells how much is in)
THROW_PER_RISE = 0.4  # metres back per metre up that keep the longer-falling stream in the cup


def plan(obs, rng, ctx):
    st = operator_style(rng)
    X_ES = invert_pose(obs.X_WE) @ obs.tools["teapot_spout"]
    X_SE = invert_pose(X_ES)
    R_S0 = obs.tools["teapot_spout"][:3, :3].copy()
    h = R_S0[:, 0].copy()
    h[2] = 0
    h /= np.linalg.norm(h)
    axis = np.cross([0.0, 0.0, 1.0], h)  # +angle lowers the spout
    above = rng.uniform(0.02, 0.03)
    back = rng.uniform(0.018, 0.024)  # the stream's throw, as an operator learns it
    ramp = math.radians(rng.uniform(1.0, 1.4)) * CONTROL_DT  # tilt per tick while it flows
    target_ml = rng.uniform(115.0, 140.0)
    ctx["tilt"], ctx["flowing"] = 0.0, False

    def spout_goal(o, tilt, filled=0.0):
        # ``filled`` (share of the target in the cup) raises the spout: a pour held at one
        # pose looks the same with the cup empty and full, and a state-based policy could
        # not tell when to stop
        rise = filled * POUR_RISE
        p = (o.affordances["cup_center"][:3, 3] - (back + THROW_PER_RISE * rise) * h
             + np.array([0, 0, above + rise]))
        R = so3.rotation_about(axis, tilt) @ R_S0
        return make_pose(R, p) @ X_SE

    def pour_goal(o):
        # tilt quickly until tea flows, then on slowly and steadily (never holding), to the
        # target amount: the pot drains to about the level its tilt leaves above the spout,
        # so the tilt, which is in the state, tells how much has been poured
        if o.scene["tea_flow_ml_s"] > 0:
            ctx["flowing"] = True
        step = ramp if ctx["flowing"] else math.radians(rng.uniform(0.6, 1.2))
        ctx["tilt"] = min(ctx["tilt"] + step, math.radians(85))
        return spout_goal(o, ctx["tilt"], min(1.0, o.scene["tea_in_cup_ml"] / target_ml))

    lift = obs.X_WE.copy()
    lift[2, 3] += rng.uniform(0.05, 0.08)
    start_tilt = math.radians(rng.uniform(12, 18))
    pour = Phase(pour_goal, 1.0, duration=20.0, min_ticks=1)
    pour.track = True
    pour.done_when = lambda o: o.scene["tea_in_cup_ml"] >= target_ml

    # aside = the oriented frame's y at the start (x: from the cup toward the spout)
    to_spout = obs.tools["teapot_spout"][:2, 3] - obs.affordances["cup_center"][:2, 3]
    aside = np.array([-to_spout[1], to_spout[0], 0.0]) / np.linalg.norm(to_spout)

    def leave_cup(o):
        X = spout_goal(o, 0.0, 1.0)
        X[:3, 3] += POUR_LEAVE[0] * aside + np.array([0, 0, POUR_LEAVE[1]])
        return X

    def start_tilt_goal(o):
        ctx["tilt"] = start_tilt
        return spout_goal(o, start_tilt)

    return [
        Phase(const_goal(lift), 1.0, speed=st["v"] * 0.6, min_ticks=5),
        Phase(offset_goal(lambda o: spout_goal(o, 0.0), dz=0.05), 1.0, speed=st["v"],
              noise=st["noise"], min_ticks=10),
        Phase(lambda o: spout_goal(o, 0.0), 1.0, speed=st["v"] * 0.5, min_ticks=6),
        Phase(start_tilt_goal, 1.0, speed=st["v"] * 0.5, ang_speed=0.6, min_ticks=8),
        pour,
        # set the teapot upright while moving it up and aside: upright over the cup is where
        # the tilt began, and a state-based policy back there could not tell (the tea in the
        # cup is in no state) whether it had poured yet
        Phase(leave_cup, 1.0, duration=rng.uniform(1.4, 1.8), min_ticks=8),
        Phase(leave_cup, 1.0, duration=rng.uniform(0.5, 0.8), min_ticks=5),
    ]


SUBTASK = SubTask(
    name="T4",
    description="pour tea from the spout into the cup without spilling",
    label="pour tea into cup",
    instruction="Pour tea from the teapot into the cup without spilling.",
    affordance="cup_center", tool="teapot_spout", target_object="cup", max_steps=300,
    threshold=0.9, home_object="teapot", warmup=("T3",),
    symmetric_affordance=True,
    # its ten demonstrations cut 7,218 windows, 113 batches an epoch (T1's: 151): at fast's
    # 90 epochs one training seed in three poured short on 8 of 19 starts, at 180 none of
    # three did (docs/policy.md, "Epochs a sub-task trains")
    epochs_scale=2.0,
    success=success, plan=plan,
)
