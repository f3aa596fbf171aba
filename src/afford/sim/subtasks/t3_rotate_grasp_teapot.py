"""T3, rotate and grasp the teapot: drag its handle round with the open fingers until the
spout faces the cup's side, then grasp the handle."""

from __future__ import annotations

import math

import numpy as np

from afford.data.recipe import CONTACT_NOISE_SIGMA
from afford.sim import predicates as pr
from afford.sim.demos import (
    HOOK_GRIP,
    HOOK_LEAD,
    TURN_SPEED,
    Phase,
    advance_turn,
    hand_down,
    handle_bearing,
    handle_grasp_style,
    homed_over,
    lift_phases,
    offset_goal,
    operator_style,
    pause,
    turn_goal,
    turn_phase,
    turning_side,
    wrap,
)
from afford.sim.subtasks.base import SubTask


def success(world) -> bool:
    """The teapot held by its handle, lifted, upright within 20 deg, the handle turned round."""
    return pr.turned_and_grasped(world, "teapot")


def note_start(world) -> None:
    pr.note_turn_start(world, "teapot")


# ---------------------------------------------------------------- demonstrator
GRASP_SIDE = 1.0  # how the dragged handle is always grasped: fingers along +tangent
REGRASP_RISE = 0.04  # m the open hand first rises off the bar to take that grasp


def _plan_rotate_and_grasp(aff: str, center: str, obj: str, yaw_bias: float = 0.6):
    """Rotate and grasp by a drag (T3: the teapot's body is solid; T1 pinches the cup,
    ``_plan_pinch_rotate_and_grasp``): straddle the handle's outer bar with the open
    fingers, drag it round the object's axis (by contact: the gripper stays below the grasp
    command, so nothing welds) until it points where ``turn_goal`` says (in its frame),
    then close on it and lift.

    The strategy is one continuous rule, the same in every demonstration: the shorter
    way round, and of the two finger orientations the one that keeps joint 7 inside its
    range over the whole sweep and ends nearest the comfortable wrist yaw (bearing +
    ``yaw_bias``). The handle is always grasped the same way round (``GRASP_SIDE``, the
    comfortable one): where the drag needed the other orientation, the open hand rises
    off the bar, comes over the handle as at the homed start (a half turn of the wrist
    in place runs the arm into joint 4's limit) and comes down the other way round. The
    later sub-tasks see only the tool's pose, never the hand's, so two grasps of one
    teapot would give them two hand poses for one state (issue 15: the learned pour spun
    the wrist half a circle at its first step)."""
    def plan(obs, rng, ctx):
        st = operator_style(rng)
        c0 = obs.affordances[center][:3, 3]
        phi0 = handle_bearing(obs, aff, center)
        delta = wrap(turn_goal(obs, aff, obj, rng, ctx) - phi0)
        ctx["goal"] = phi0 + delta
        r_bar = float(np.linalg.norm((obs.affordances[aff][:3, 3] - c0)[:2]))
        sgn = 1.0 if delta >= 0 else -1.0

        side_sign = turning_side(obs, phi0 + np.pi / 2, delta, yaw_bias)  # fingers tangential

        def at(o, phi, dz=0.0, side=side_sign):
            c = o.affordances[center][:3, 3]
            p = c + r_bar * np.array([math.cos(phi), math.sin(phi), 0.0])
            p[2] = o.affordances[aff][2, 3] + dz
            return hand_down(side * np.array([-math.sin(phi), math.cos(phi), 0.0]), p)

        ctx["phi"] = phi0

        def drag(o):
            advance_turn(ctx, ctx["goal"] + sgn * HOOK_LEAD)
            return at(o, ctx["phi"])

        def grasp(o):
            X = at(o, handle_bearing(o, aff, center), side=GRASP_SIDE)
            X[2, 3] += dz
            return X

        def off_bar(o):  # the open hand straight up off the bar
            return at(o, handle_bearing(o, aff, center), REGRASP_RISE)

        dz, pre_h, side, lift = handle_grasp_style(rng)
        turn = turn_phase(drag, HOOK_GRIP, abs(delta) / TURN_SPEED + 4.0, ctx, aff, center)
        ctx["regrasp"] = side_sign != GRASP_SIDE
        regrasp = [  # up, over the handle as at the homed start, down the other way round
            Phase(off_bar, HOOK_GRIP, speed=st["v"] * 0.6, min_ticks=5),
            Phase(lambda o: homed_over(o.affordances[aff]), HOOK_GRIP, speed=st["v"],
                  ang_speed=st["w"], min_ticks=8),
            Phase(offset_goal(grasp, dz=pre_h + 0.03), HOOK_GRIP, speed=st["v"], ang_speed=st["w"],
                  min_ticks=8),
            Phase(grasp, HOOK_GRIP, speed=st["v"] * 0.45, min_ticks=5),
        ] if ctx["regrasp"] else []
        phases = [
            Phase(offset_goal(lambda o: at(o, phi0), dz=pre_h + 0.03, dp=side), 0.0, speed=st["v"],
                  ang_speed=st["w"], noise=st["noise"], min_ticks=12),
            Phase(lambda o: at(o, phi0, pre_h), 0.0, speed=st["v"] * 0.6, min_ticks=5),
            pause(ctx, rng, st, 0.0),
            Phase(lambda o: at(o, phi0), 0.0, duration=pre_h / (st["v"] * 0.45), min_ticks=8),
            Phase(lambda o: at(o, phi0), HOOK_GRIP, duration=0.4, min_ticks=3),  # settle on the bar
            turn,
            *regrasp,
            Phase(grasp, HOOK_GRIP, duration=rng.uniform(0.6, 0.9), min_ticks=6),
            Phase(grasp, lambda a: HOOK_GRIP + (1 - HOOK_GRIP) * a,
                  duration=rng.uniform(0.5, 0.8), min_ticks=4),
            Phase(grasp, 1.0, duration=rng.uniform(0.2, 0.4), min_ticks=2),
        ]
        return phases + lift_phases(ctx, rng, st, lift)
    return plan




plan = _plan_rotate_and_grasp("teapot_handle", "teapot_base", "teapot", yaw_bias=0.6 + np.pi / 2)


SUBTASK = SubTask(
    name="T3",
    description="rotate and grasp: turn the teapot by its handle until the spout faces the cup's side, "
                "then grasp the handle",
    label="rotate and grasp teapot",
    instruction="Turn the teapot by its handle until the spout faces the cup, then pick it up.",
    affordance="teapot_handle", tool="ee", target_object="teapot",
    max_steps=400,  # 40 s: a drag the other way round re-grasps
    threshold=0.95, home_object="teapot",
    spread_yaw="teapot",
    success=success, plan=plan, note_start=note_start,
    # the open fingers drag a 1 cm bar: the default 1 cm of copy noise hid whether they
    # straddled it (docs/policy.md, "Copies noisy at the scale of the contact")
    data={"noise_sigma": CONTACT_NOISE_SIGMA},
    spec_notes={"name": "rotate and grasp: turn the teapot by its handle, then grasp it",
                "time_limit": "seconds: a drag that needed the other hand orientation re-grasps"},
)
