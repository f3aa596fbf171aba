"""The seven sub-tasks' success predicates. Each reads only the public state of a
:class:`afford.sim.world.TeaPhysics` (contacts, poses, tea, sugar, stirring); the
sub-task table is ``afford.sim.catalog``, outcomes are ``afford.sim.episode``."""

from __future__ import annotations

import math

import mujoco
import numpy as np

from afford.sim import objects as ob
from afford.sim.layouts import TURNED_HANDLE
from afford.sim.subtasks import SUBTASKS, TASK_ORDER

POUR_TARGET_ML = 100.0
POUR_MAX_SPILL_ML = 10.0
STIR_REVOLUTIONS = 2
# Rotate and grasp (T1, T3) counts only once the handle has come round: within this of
# where the demonstrator turns it (it stops within 4 deg; the closing fingers' play adds
# up to ~20). A grasp of an unturned handle is a 'timeout', as is a handle never reached.
TURN_TOLERANCE = math.radians(45)


# ---------------------------------------------------------------- predicates
def _contact_bodies(world) -> set:
    d, m = world.data, world.model
    n = d.ncon
    b1 = m.geom_bodyid[d.contact.geom1[:n]]
    b2 = m.geom_bodyid[d.contact.geom2[:n]]
    return {(min(a, b), max(a, b)) for a, b in zip(b1.tolist(), b2.tolist(), strict=True)}


def _touching(world, a: str, b: str, pairs=None) -> bool:
    pairs = _contact_bodies(world) if pairs is None else pairs
    i, j = world.body[a], world.body[b]
    return (min(i, j), max(i, j)) in pairs


def _robot_touching(world, o: str, pairs) -> bool:
    j = world.body[o]
    return any((a in world.robot_bodies and b == j) or (b in world.robot_bodies and a == j)
               for a, b in pairs)


def _speed(world, o: str) -> float:
    v = world.dadr[o]
    return float(np.linalg.norm(world.data.qvel[v:v + 3]))


PAD_TOUCH_TOL = 0.0015  # m; a pad within this of the grasp geometry still holds it


def _pad_near(world, pad: int, geoms) -> bool:
    m, d = world.model, world.data
    return any(mujoco.mj_geomDistance(m, d, pad, g, 0.01, None) < PAD_TOUCH_TOL
               for g in geoms)


def _held_by_handle(world, o: str) -> bool:
    """Weld on and both pads still on the grasp geometry (contact, or within 1.5 mm:
    MuJoCo drops a contact at the slightest separation while the weld holds)."""
    if world.held != o:
        return False
    gs = world.grasp_geoms[o]
    return _pad_near(world, world.pad[0], gs) and _pad_near(world, world.pad[1], gs)


def _resting_released(world, o: str, support: str, pairs) -> bool:
    return (world.held != o and not _robot_touching(world, o, pairs)
            and _touching(world, o, support, pairs) and _speed(world, o) < 0.02)


def _yaw_from(a, b) -> float:
    return math.atan2(b[1] - a[1], b[0] - a[0])


# the rotate-and-grasp sub-tasks: each turns its target object by the handle
ROTATE_AND_GRASP = ("T1", "T3")


def note_start(world, name: str) -> None:
    """Remember what sub-task ``name``'s predicate measures against from its start.

    T1 (T3) turns the cup's (teapot's) handle relative to the gripper as it began: from
    the handle, the oriented frame's x-axis at t0, which is where the demonstrations turn
    it. Homed, that direction is toward the robot within ~20 deg for the cup and ~50 deg
    for the teapot (its handle is 10.5 cm off its axis, the homed hand close to it); in
    ``sector`` the gripper starts 25-35 deg round the base from the cup's bearing. A
    sub-task that begins by homing the arm notes its start again once homed
    (``TeaWorld.note_start``)."""
    if name in ROTATE_AND_GRASP:
        obj = SUBTASKS[name].target_object
        world.turn_toward[obj] = _yaw_from(world.site_pose(f"{obj}_handle")[:2, 3], world.site_pose("tcp")[:2, 3])


def handle_turned(world, obj: str) -> bool:
    """The handle's direction from the object's axis within TURN_TOLERANCE of
    ``TURNED_HANDLE`` measured from the direction it is turned toward: the gripper as
    its rotate-and-grasp sub-task began (:func:`note_start`), else the robot base."""
    c = world.site_pose(f"{obj}_base")[:2, 3]
    toward = world.turn_toward.get(obj)
    if toward is None:
        toward = _yaw_from(c, world.site_pose("base")[:2, 3])
    # TURNED_HANDLE is given from the object's bearing, half a turn from ``toward``
    rel = _yaw_from(c, world.site_pose(f"{obj}_handle")[:2, 3]) - toward - math.pi
    return abs((rel - TURNED_HANDLE[obj] + math.pi) % (2 * math.pi) - math.pi) < TURN_TOLERANCE


def success_T1(world) -> bool:
    base_z = world.site_pose("cup_base")[2, 3]
    return (_held_by_handle(world, "cup") and base_z > 0.03 and world.tilt("cup") < math.radians(20)
            and handle_turned(world, "cup"))


def success_T2(world) -> bool:
    pairs = _contact_bodies(world)
    X_C, X_S = world.site_pose("cup_base"), world.site_pose("saucer_center")
    off = np.linalg.norm(X_C[:2, 3] - X_S[:2, 3])
    tcp_far = np.linalg.norm(world.site_pose("tcp")[:3, 3] - world.site_pose("cup_handle")[:3, 3])
    return (_resting_released(world, "cup", "saucer", pairs) and off < 0.03
            and world.tilt("cup") < math.radians(10) and world.tilt("saucer") < math.radians(10)
            and tcp_far > 0.02)


def success_T3(world) -> bool:
    base_z = world.site_pose("teapot_base")[2, 3]
    return (_held_by_handle(world, "teapot") and base_z > 0.03
            and world.tilt("teapot") < math.radians(20) and handle_turned(world, "teapot"))


def success_T4(world) -> bool:
    cup_ok = world.tilt("cup") < math.radians(10) and _touching(world, "cup", "saucer")
    flowing = world.tea_in_flight
    return (world.tea_in_cup_ml >= POUR_TARGET_ML and world.tea_spilled_ml <= POUR_MAX_SPILL_ML
            and cup_ok and not flowing and world.held == "teapot")


def success_T5(world) -> bool:
    pairs = _contact_bodies(world)
    X_T, X_P = world.site_pose("teapot_base"), world.site_pose("teapot_place")
    off = np.linalg.norm(X_T[:2, 3] - X_P[:2, 3])
    on_table = world.body_pose("teapot")[2, 3] < 0.005
    return (world.held != "teapot" and not _robot_touching(world, "teapot", pairs)
            and on_table and off < 0.04 and world.tilt("teapot") < math.radians(10)
            and _speed(world, "teapot") < 0.02)


def success_T6(world) -> bool:
    scoop_z = world.site_pose("spoon_scoop")[2, 3]
    rim_z = world.site_pose("bowl_center")[2, 3]
    return (_held_by_handle(world, "spoon") and world.sugar_loaded
            and scoop_z > rim_z + 0.02)


def success_T7(world) -> bool:
    pairs = _contact_bodies(world)
    X_S, X_O = world.site_pose("spoon_scoop"), world.site_pose("saucer_center")
    scoop_on = np.linalg.norm(X_S[:2, 3] - X_O[:2, 3]) < ob.SAUCER_RADIUS
    return (world.sugar_in_cup and world.stir_revolutions >= STIR_REVOLUTIONS
            and world.held != "spoon" and not _robot_touching(world, "spoon", pairs)
            and _touching(world, "spoon", "saucer", pairs) and scoop_on
            and not _touching(world, "spoon", "bowl", pairs) and _speed(world, "spoon") < 0.02
            and world.tilt("cup") < math.radians(10) and _touching(world, "cup", "saucer", pairs))


PREDICATES = {"T1": success_T1, "T2": success_T2, "T3": success_T3, "T4": success_T4,
              "T5": success_T5, "T6": success_T6, "T7": success_T7}


def subtask_success(world, name: str) -> bool:
    if name not in PREDICATES:
        raise ValueError(f"unknown sub-task {name!r}; expected one of {TASK_ORDER}")
    return bool(PREDICATES[name](world))
