"""The pieces the sub-tasks' success predicates are made of. Each reads only the public
state of a :class:`afford.sim.world.TeaPhysics` (contacts, poses, tea, sugar,
stirring); every predicate itself is its sub-task's ``success`` (afford.sim.subtasks),
outcomes are ``afford.sim.episode``. Numpy only: MuJoCo is imported where a distance
is measured, so the sub-task modules load without it."""

from __future__ import annotations

import math

import numpy as np

from afford.sim.layouts import TURNED_HANDLE

# Rotate and grasp (T1, T3) counts only once the handle has come round: within this of
# where the demonstrator turns it (it stops within 4 deg; the closing fingers' play adds
# up to ~20). A grasp of an unturned handle is a 'timeout', as is a handle never reached.
TURN_TOLERANCE = math.radians(45)


# ---------------------------------------------------------------- predicates
def contact_bodies(world) -> set:
    d, m = world.data, world.model
    n = d.ncon
    b1 = m.geom_bodyid[d.contact.geom1[:n]]
    b2 = m.geom_bodyid[d.contact.geom2[:n]]
    return {(min(a, b), max(a, b)) for a, b in zip(b1.tolist(), b2.tolist(), strict=True)}


def touching(world, a: str, b: str, pairs=None) -> bool:
    pairs = contact_bodies(world) if pairs is None else pairs
    i, j = world.body[a], world.body[b]
    return (min(i, j), max(i, j)) in pairs


def robot_touching(world, o: str, pairs) -> bool:
    j = world.body[o]
    return any((a in world.robot_bodies and b == j) or (b in world.robot_bodies and a == j)
               for a, b in pairs)


def speed(world, o: str) -> float:
    v = world.dadr[o]
    return float(np.linalg.norm(world.data.qvel[v:v + 3]))


PAD_TOUCH_TOL = 0.0015  # m; a pad within this of the grasp geometry still holds it


def _pad_near(world, pad: int, geoms) -> bool:
    import mujoco  # loaded with the world already

    m, d = world.model, world.data
    return any(mujoco.mj_geomDistance(m, d, pad, g, 0.01, None) < PAD_TOUCH_TOL
               for g in geoms)


def held_by_handle(world, o: str) -> bool:
    """Weld on and both pads still on the grasp geometry (contact, or within 1.5 mm:
    MuJoCo drops a contact at the slightest separation while the weld holds)."""
    if world.held != o:
        return False
    gs = world.grasp_geoms[o]
    return _pad_near(world, world.pad[0], gs) and _pad_near(world, world.pad[1], gs)


def resting_released(world, o: str, support: str, pairs) -> bool:
    return (world.held != o and not robot_touching(world, o, pairs)
            and touching(world, o, support, pairs) and speed(world, o) < 0.02)


def _yaw_from(a, b) -> float:
    return math.atan2(b[1] - a[1], b[0] - a[0])


def note_turn_start(world, obj: str) -> None:
    """Remember what a rotate-and-grasp predicate (T1, T3: each turns ``obj`` by its
    handle) measures against from its start.

    T1 (T3) turns the cup's (teapot's) handle relative to the gripper as it began: from
    the handle, the oriented frame's x-axis at t0, which is where the demonstrations turn
    it. Homed, that direction is toward the robot within ~20 deg for the cup and ~50 deg
    for the teapot (its handle is 10.5 cm off its axis, the homed hand close to it); in
    ``sector`` the gripper starts 25-35 deg round the base from the cup's bearing. A
    sub-task that begins by homing the arm notes its start again once homed
    (``TeaWorld.note_start``)."""
    world.turn_toward[obj] = _yaw_from(world.site_pose(f"{obj}_handle")[:2, 3], world.site_pose("tcp")[:2, 3])


def turned_and_grasped(world, obj: str) -> bool:
    """Rotate and grasp done (T1, T3): ``obj`` held by its handle, its base lifted over
    3 cm, upright within 20 deg, the handle turned round (:func:`handle_turned`)."""
    base_z = world.site_pose(f"{obj}_base")[2, 3]
    return (held_by_handle(world, obj) and base_z > 0.03 and world.tilt(obj) < math.radians(20)
            and handle_turned(world, obj))


def handle_turned(world, obj: str) -> bool:
    """The handle's direction from the object's axis within TURN_TOLERANCE of
    ``TURNED_HANDLE`` measured from the direction it is turned toward: the gripper as
    its rotate-and-grasp sub-task began (:func:`note_turn_start`), else the robot base."""
    c = world.site_pose(f"{obj}_base")[:2, 3]
    toward = world.turn_toward.get(obj)
    if toward is None:
        toward = _yaw_from(c, world.site_pose("base")[:2, 3])
    # TURNED_HANDLE is given from the object's bearing, half a turn from ``toward``
    rel = _yaw_from(c, world.site_pose(f"{obj}_handle")[:2, 3]) - toward - math.pi
    return abs((rel - TURNED_HANDLE[obj] + math.pi) % (2 * math.pi) - math.pi) < TURN_TOLERANCE
