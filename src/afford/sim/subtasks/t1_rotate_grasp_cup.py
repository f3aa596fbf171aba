"""T1, rotate and grasp the cup: pinch its wall, turn it until the handle faces the
robot, let go and grasp the handle from above."""

from __future__ import annotations

import math

import numpy as np

from afford.sim import predicates as pr
from afford.sim.demos import (
    FOLLOW_HANDLE,
    TURN_SPEED,
    Phase,
    advance_turn,
    bearing_from_base,
    comfortable_q7,
    hand_down,
    handle_bearing,
    handle_grasp_style,
    lift_phases,
    offset_goal,
    operator_style,
    pause,
    turn_goal,
    turn_phase,
    turning_side,
    wrap,
    wrist_sweep,
)
from afford.sim.subtasks.base import SubTask


def success(world) -> bool:
    """The cup held by its handle, lifted, upright within 20 deg, the handle turned round."""
    return pr.turned_and_grasped(world, "cup")


def note_start(world) -> None:
    pr.note_turn_start(world, "cup")


# ---------------------------------------------------------------- demonstrator
def pinch_sweep(obs, c, r_wall: float, phi0: float, off: float, s: float, delta: float) -> tuple[float, float]:
    """Joint 7 as the pinch closes on the wall ``off`` round from the handle at ``phi0``
    (about the axis ``c``, radius ``r_wall``; closing axis sign ``s``) and after it has
    turned the cup by ``delta``. The hand's yaw is shared between joint 7 and joint 1,
    and joint 1 follows the hand's bearing from the base (measured: a 30 deg bearing
    change moved joint 7 30 deg more than the yaw alone says)."""
    def at(phi):
        return c[:2] + r_wall * np.array([math.cos(phi), math.sin(phi)])

    q7_start, q7_end = wrist_sweep(obs, phi0 + off, s, delta)
    start_shift = wrap(bearing_from_base(obs, at(phi0 + off)) - bearing_from_base(obs, obs.X_WE[:3, 3]))
    turn_shift = wrap(bearing_from_base(obs, at(phi0 + off + delta)) - bearing_from_base(obs, at(phi0 + off)))
    return q7_start + start_shift, q7_end + start_shift + turn_shift


# Joint 7's prediction misses what the arm's other joints take up as it reaches and
# turns, so a pinch plans this far inside the limit (166 deg).
PINCH_Q7_RANGE = math.radians(140)
PINCH_LONG_WAY = math.radians(40)  # a turn this close to half a circle may go the long way
PINCH_SHORTFALL = math.radians(30)  # the most a turn stops early where the wrist runs out
# joint 7's mean speed while the hand comes to the pinch (rad/s): a minimum-jerk move
# peaks at 1.9 times it, and the arm's other joints add up to ~30% (measured), which
# keeps a long spin under joint 7's 2.61 rad/s limit
WRIST_SPIN_SPEED = 0.9


def pinch_grip(obs, c, r_wall: float, phi0: float, goal: float, yaw_bias: float) -> tuple[float, float, float]:
    """How the pinch turns the cup from the handle's ``phi0`` to ``goal`` (world yaws from
    the cup's axis ``c``, whose wall is ``r_wall`` from it): (the turn, radians; where the
    fingers take the wall, radians from the handle; the closing axis's sign, +/-1). The
    fingers take the wall behind the handle as it turns (ahead of it the cup lags the
    hand and the turn falls short), ``PINCH_FROM_HANDLE`` from it, or
    ``PINCH_NEAR_HANDLE`` where only that fits.

    One continuous rule: the shorter way round, or, for a turn of nearly half a circle,
    the longer one (the wrist turns with the cup, and a long turn fits only some
    starts); of the grips, one whose whole sweep keeps joint 7 within
    ``PINCH_Q7_RANGE`` (where none makes the whole turn, the turn stops up to
    ``PINCH_SHORTFALL`` early: a person turns as far as the wrist goes), and of those
    the one that spins the wrist least on the way in (a long spin trips joint 7's speed
    limit) and ends nearest the comfortable wrist yaw."""
    short = float(wrap(goal - phi0))
    turns = [short]
    if abs(short) > np.pi - PINCH_LONG_WAY:
        turns.append(short - math.copysign(2 * np.pi, short))
    q7_now, comfort = float(obs.q[6]), comfortable_q7(yaw_bias)
    best = None
    for delta in turns:
        for near, from_handle in enumerate((PINCH_FROM_HANDLE, PINCH_NEAR_HANDLE)):
            off = -math.copysign(from_handle, delta)
            for s in (1.0, -1.0):
                q7_start, q7_end = pinch_sweep(obs, c, r_wall, phi0, off, s, delta)
                end = float(np.clip(q7_end, -PINCH_Q7_RANGE, PINCH_Q7_RANGE))
                shortfall = abs(q7_end - end)
                over = max(abs(q7_start) - PINCH_Q7_RANGE, shortfall - PINCH_SHORTFALL)
                cost = abs(q7_start - q7_now) + abs(end - comfort) + abs(delta) - abs(short) + shortfall
                key = (over > 0, max(over, 0.0), shortfall > 0, near, cost)
                if best is None or key < best[0]:
                    best = (key, (delta - math.copysign(min(shortfall, PINCH_SHORTFALL), delta), off, s))
    return best[1]


PINCH_FROM_HANDLE = math.radians(60)  # the pinch grips the wall this far round from the handle
PINCH_NEAR_HANDLE = math.radians(45)  # or this far, where only that keeps joint 7 in range
MAX_SLIP_MADE_UP = math.radians(60)  # a slip demonstration's most turn beyond (or short of) its plan
RIM_FROM_BAR = 0.033  # handle bar to the middle of the wall, radially (cups: 28-38 mm)


def _plan_pinch_rotate_and_grasp(aff: str, center: str, rim: str, obj: str, yaw_bias: float = 0.6):
    """Rotate and grasp a hollow object (the cup, T1) by a pinch: the open fingers come
    down over the wall 60 deg round from the handle (45 where only that keeps the wrist in
    range), on the side it turns away from, one finger inside and one outside, closing
    radially; the closed hand turns the object about its axis by friction alone (only a
    grasp of the handle attaches anything in the simulator) until the handle points
    where ``layouts.TURNED_HANDLE`` says; then it lets go, rises over the rim and grasps
    the handle from above.

    A pinch holds however the object slides, where the open fingers dragging the
    handle's 1 cm bar (``_plan_rotate_and_grasp``) lose it at a centimetre's error: the
    wall sits anywhere in the 8 cm between the fingers. One continuous rule, as there:
    the shorter way round, and the grip that keeps joint 7 in range (``pinch_grip``)."""
    def plan(obs, rng, ctx):
        st = operator_style(rng)
        c0 = obs.affordances[center][:3, 3]
        phi0 = handle_bearing(obs, aff, center)
        r_wall = float(np.linalg.norm((obs.affordances[aff][:3, 3] - c0)[:2])) - RIM_FROM_BAR
        delta, off, side_sign = pinch_grip(obs, c0, r_wall, phi0, turn_goal(obs, aff, obj, rng, ctx), yaw_bias)
        ctx["goal"] = phi0 + delta
        z_pinch = obs.affordances[aff][2, 3] + rng.uniform(-0.004, 0.004)
        z_over_rim = obs.affordances[rim][2, 3] + 0.03

        def pinch(c, phi, z=None):
            """The pinch on the wall while the handle is at ``phi`` round the axis ``c``."""
            u = np.array([math.cos(phi + off), math.sin(phi + off), 0.0])
            p = c + r_wall * u
            p[2] = z_pinch if z is None else z
            return hand_down(side_sign * u, p)

        def start(o, dz=0.0):
            return pinch(o.affordances[center][:3, 3], phi0, z_pinch + dz)

        ctx["phi"] = phi0

        def turn(o):  # about the axis where it stood as the fingers closed
            c = ctx.setdefault("axis", o.affordances[center][:3, 3].copy())
            goal = ctx["goal"]
            if ctx.get(FOLLOW_HANDLE):  # a slip demonstration: on until the handle is at the
                # goal, so a cup that slipped in the closing fingers, or lags them, turns further
                slip = wrap(handle_bearing(o, aff, center) - ctx["phi"])
                goal -= float(np.clip(slip, -MAX_SLIP_MADE_UP, MAX_SLIP_MADE_UP))
            advance_turn(ctx, goal)
            return pinch(c, ctx["phi"])

        def grasp(o):  # from above, fingers tangential; the side that keeps joint 7 in range
            X_WA = o.affordances[aff]
            phi = handle_bearing(o, aff, center)
            if "grasp_side" not in ctx:  # chosen once, from the wrist the turn left
                ctx["grasp_side"] = turning_side(o, phi + np.pi / 2, 0.0, yaw_bias)
            tangent = np.array([-math.sin(phi), math.cos(phi), 0.0])
            return hand_down(ctx["grasp_side"] * tangent, X_WA[:3, 3] + [0.0, 0.0, dz])

        def over_handle(o):
            X = grasp(o)
            X[2, 3] = max(X[2, 3] + 0.03, z_over_rim)
            return X

        dz, pre_h, side, lift = handle_grasp_style(rng)
        turning = turn_phase(turn, 1.0, abs(delta) / TURN_SPEED + 3.0, ctx, aff, center)
        spin = abs(pinch_sweep(obs, c0, r_wall, phi0, off, side_sign, delta)[0] - float(obs.q[6]))
        phases = [
            Phase(offset_goal(start, dz=pre_h + 0.03, dp=side), 0.0, speed=st["v"],
                  ang_speed=st["w"], noise=st["noise"], min_ticks=12,
                  min_duration=spin / WRIST_SPIN_SPEED),
            Phase(lambda o: start(o, pre_h), 0.0, speed=st["v"] * 0.6, min_ticks=5),
            pause(ctx, rng, st, 0.0),
            Phase(start, 0.0, duration=pre_h / (st["v"] * 0.45), min_ticks=8),
            Phase(start, 1.0, duration=0.5, min_ticks=4),  # pinch the wall
            turning,
            Phase(lambda o: pinch(ctx["axis"], ctx["phi"]), 0.0, duration=0.5, min_ticks=4),  # let go
            Phase(lambda o: pinch(ctx["axis"], ctx["phi"], z_over_rim), 0.0, speed=st["v"] * 0.6,
                  min_ticks=5),
            Phase(over_handle, 0.0, speed=st["v"], ang_speed=st["w"], min_ticks=8),
            Phase(grasp, 0.0, speed=st["v"] * 0.45, min_ticks=5),
            Phase(grasp, lambda a: a, duration=rng.uniform(0.5, 0.8), min_ticks=4),
            Phase(grasp, 1.0, duration=rng.uniform(0.2, 0.4), min_ticks=2),
        ]
        return phases + lift_phases(ctx, rng, st, lift)
    return plan




plan = _plan_pinch_rotate_and_grasp("cup_handle", "cup_base", "cup_center", "cup")
# the plan's phase over the handle: the hand has let go of the turned cup and risen over its
# rim, where the disturbance bench turns the cup back and where a redo demonstration does
REDO_PHASE = 8
PINCH_PHASE = 4  # the plan's phase that closes the fingers on the wall (they are open round it)


SUBTASK = SubTask(
    name="T1",
    description="rotate and grasp: turn the cup (pinching its wall) until the handle faces the robot, "
                "then grasp the handle",
    label="rotate and grasp cup",
    instruction="Turn the cup until its handle faces the robot, then pick it up by the handle.",
    affordance="cup_handle", tool="ee", target_object="cup", max_steps=300,
    redo_at=("cup", REDO_PHASE),
    slip_at=("cup", PINCH_PHASE),
    threshold=0.95, home_object="cup",
    gripper_changes=3,
    # a cup turned back after the turn (the paper's disturbance) drops T1's progress 0.22-0.46
    # below its peak, undisturbed runs at most 0.10: begun again from the homed arm, the
    # learned T1 finished 17 of 19 disturbed development episodes against 6 of 19, and all
    # 37 disturbed reporting-seed episodes of two training seeds against 8 (docs/compose.md,
    # "Beginning again")
    restart_drop=0.2,
    # with fast, T1 lost more unseen cups mid-turn; cpu (5x T1's arithmetic, 1.7x the
    # task set's): unseen cups 196/200 over four training seeds against 180/200, the same
    # rearrangement (docs/policy.md, "What `fast` costs T1 off the paper's layouts")
    preset="cpu",
    success=success, plan=plan, note_start=note_start,
    spec_notes={"name": "rotate and grasp: pinch the cup's wall, turn it until the handle faces the robot, "
                        "grasp the handle",
                "gripper_changes": "pinch, let go, grasp the handle (afford.sim.SUBTASKS)"},
)
