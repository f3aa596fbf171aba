"""T7, stir: put the sugar on the spoon T6 picked up into the cup, stir, and lay the spoon
on the saucer."""

from __future__ import annotations

import math

import numpy as np

from afford.data.recipe import CONTACT_NOISE_SIGMA
from afford.frames import invert_pose, make_pose, so3
from afford.sim import objects as ob
from afford.sim import predicates as pr
from afford.sim.catalog import CONTROL_DT
from afford.sim.demos import (
    Phase,
    operator_style,
)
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


# ---------------------------------------------------------------- demonstrator
SPOON_SCOOP = 0.125  # grasp point to scoop along the spoon (objects.SPOON_SCOOP_X)
STIR_END_DEPTH = 0.008  # the scoop's depth below the rim as the stir ends (it counts below 0.004)
LEAVE_SHIFT = 0.03  # the stirred spoon leaves the cup this far toward where it is laid


def _spoon_pose_for_scoop(o, X_ES, p_scoop, heading, tilt):
    """EE pose that puts the scoop at p_scoop, the spoon's x along ``heading``
    (horizontal) pitched down by ``tilt`` (scoop lower than the handle)."""
    z = np.array([0.0, 0.0, 1.0])
    x = heading / np.linalg.norm(heading)
    y = np.cross(z, x)
    R0 = np.column_stack([x, y, z])
    R = so3.rotation_about(y, tilt) @ R0
    return make_pose(R, p_scoop) @ invert_pose(X_ES)


def plan(obs, rng, ctx):
    st = operator_style(rng)
    X_ES = invert_pose(obs.X_WE) @ obs.tools["spoon_scoop"]
    h = obs.tools["spoon_scoop"][:3, 0].copy()
    h[2] = 0
    h /= np.linalg.norm(h)
    carry_tilt = math.radians(rng.uniform(12, 18))
    stir_tilt = math.radians(rng.uniform(46, 50))
    depth = rng.uniform(0.018, 0.024)
    radius = rng.uniform(0.010, 0.012)  # 7-9 mm drew circles the learned stir kept missing
    revs = rng.uniform(3.0, 3.6)  # room above the predicate's 2 for a policy that stirs slower
    period = rng.uniform(1.2, 1.6)
    # one stirring strategy for every demonstration: counter-clockwise seen from above,
    # starting on the side of the cup the spoon comes from (the oriented frame's +x)
    direction = 1.0
    to_tool = obs.tools["spoon_scoop"][:2, 3] - obs.affordances["cup_center"][:2, 3]
    phase0 = math.atan2(to_tool[1], to_tool[0]) + rng.uniform(-0.2, 0.2)

    def at_cup(o, dz, tilt, ang=None):
        c = o.affordances["cup_center"][:3, 3].copy()
        p = c + np.array([0, 0, dz])
        if ang is not None:
            p[:2] += radius * np.array([math.cos(ang), math.sin(ang)])
        return _spoon_pose_for_scoop(o, X_ES, p, h, tilt)

    stir_T = revs * period
    n_stir = int(math.ceil(stir_T / CONTROL_DT))
    ctx["stir_k"] = 0

    def stir(o):
        # spiral up while stirring: the scoop's height tells how far the stir has got, where
        # a flat circle comes back to the same states every revolution
        ctx["stir_k"] += 1
        f = min(ctx["stir_k"], n_stir) / n_stir
        ang = phase0 + direction * 2 * np.pi * f * revs
        return at_cup(o, -depth + f * (depth - STIR_END_DEPTH), stir_tilt, ang)

    # lay the spoon along a chord of the saucer beside the cup so that the scoop and
    # the spoon's centre of mass both rest on the saucer (the handle overhangs). The
    # operator picks the side of the cup and a small turn of the spoon that keep the
    # spoon clear of the cup (radius judged from the handle's distance) and its handle,
    # and the hand clear of the teapot.
    chord = rng.uniform(0.030, 0.034)  # half the scoop-to-COM distance (~0.064 m)
    gap = rng.uniform(0.020, 0.024)

    def choose_spot(o, c):
        axis = o.affordances["cup_center"][:3, 3].copy()
        axis[2] = c[2]
        handle = o.affordances["cup_handle"][:3, 3].copy()
        handle[2] = c[2]
        r_cup = np.linalg.norm(handle - axis) - 0.026  # a handle sticks out >= 26 mm
        pot = [o.affordances["teapot_base"][:3, 3], o.tools["teapot_spout"][:3, 3],
               o.affordances["teapot_handle"][:3, 3]]
        pot = [np.array([q[0], q[1], c[2]]) for q in pot]
        best = None
        for turn in (0.0, 0.35, -0.35, 0.7, -0.7):
            hd = so3.rotation_about([0, 0, 1], turn) @ h
            right = np.array([hd[1], -hd[0], 0.0])
            for sd in (right, -right):
                mid = axis + sd * (r_cup + gap)  # chord middle, beside the cup
                mid -= hd * float((mid - c) @ hd)  # centre the chord on the saucer
                scoop, com = mid + hd * chord, mid - hd * chord
                hand = scoop - hd * SPOON_SCOOP
                on = max(np.linalg.norm(scoop - c), np.linalg.norm(com - c))
                cup_clear = min(np.linalg.norm(handle - hand), np.linalg.norm(handle - mid))
                pot_clear = min(np.linalg.norm(q - hand) for q in pot)
                score = (min(cup_clear, 0.08) + min(pot_clear, 0.16) - 0.02 * abs(turn)
                         - 10.0 * max(0.0, on - 0.076))
                if best is None or score > best[0]:
                    best = (score, scoop - c, hd)
        return best[1], best[2]

    def spot(o):
        """Where the scoop is laid, from the saucer's centre, and the spoon's heading there
        (chosen once, when first needed)."""
        if "spot" not in ctx:
            ctx["spot"], ctx["heading"] = choose_spot(o, o.affordances["saucer_center"][:3, 3])
        return ctx["spot"], ctx["heading"]

    def place(o, dz):
        offset, heading = spot(o)
        p = o.affordances["saucer_center"][:3, 3] + offset + np.array([0, 0, dz])
        return _spoon_pose_for_scoop(o, X_ES, p, heading, 0.0)

    def leave_cup(o):
        offset, _ = spot(o)
        toward = offset[:2] / np.linalg.norm(offset[:2])
        X = at_cup(o, 0.08, 0.0)
        X[:2, 3] += LEAVE_SHIFT * toward
        return X

    rel_h = ob.SPOON_THICK / 2 + 0.003 + rng.uniform(0.0, 0.004)
    stir_phase = Phase(stir, 1.0, duration=stir_T, min_ticks=n_stir)
    stir_phase.track = True
    return [
        Phase(lambda o: at_cup(o, 0.08, carry_tilt), 1.0, speed=st["v"], ang_speed=st["w"],
              noise=st["noise"], min_ticks=12),
        # tilt into the stirring pose at 0.3 rad/s: the tilted spoon puts the wrist near
        # its singularity (joint 6 ~ 160 deg), where 0.6 rad/s drove joint 5 to its
        # velocity limit whenever the spoon's heading lay beyond the demonstrated range
        Phase(lambda o: at_cup(o, 0.05, stir_tilt), 1.0, speed=st["v"] * 0.5,
              ang_speed=0.3, min_ticks=8),
        Phase(lambda o: at_cup(o, -depth, stir_tilt, phase0), 1.0, speed=st["v"] * 0.35,
              min_ticks=8),
        stir_phase,
        # leave the cup rising, levelling and moving toward the saucer spot: the tilted pose
        # over the cup is where the dip began, and a state-based policy that met it again
        # after the stir could not tell whether it had stirred yet
        Phase(leave_cup, 1.0, speed=st["v"] * 0.4, ang_speed=0.3, min_ticks=8),
        Phase(lambda o: place(o, 0.06), 1.0, speed=st["v"], ang_speed=0.45,
              noise=st["noise"], min_ticks=12),
        Phase(lambda o: place(o, rel_h), 1.0, speed=st["v"] * 0.4, min_ticks=8),
        Phase(lambda o: place(o, rel_h), lambda a: 1 - a, duration=rng.uniform(0.4, 0.7),
              min_ticks=4),
        Phase(lambda o: place(o, rel_h + 0.08), 0.0, duration=rng.uniform(1.0, 1.4),
              min_ticks=8),
    ]


SUBTASK = SubTask(
    name="T7",
    description="put the sugar into the cup, stir, and place the spoon on the saucer",
    label="stir spoon in cup",
    instruction="Put the sugar into the cup, stir, and lay the spoon on the saucer.",
    affordance="cup_center", tool="spoon_scoop", target_object="cup", max_steps=400,
    threshold=0.95, home_object="spoon", warmup=("T6",),
    symmetric_affordance=True,
    success=success, plan=plan,
    # It stirs for a demonstrated number of revolutions and then leaves: without a memory
    # of its progress the policy skipped the stir in a third of the episodes. Its stir
    # draws a 10-12 mm circle, which 1 cm of copy noise hid (docs/policy.md).
    data={"progress_input": True, "noise_sigma": CONTACT_NOISE_SIGMA},
)
