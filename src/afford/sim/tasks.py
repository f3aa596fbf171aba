"""The seven tea-serving sub-tasks: specs, start conditions, success predicates and
outcome classes. Every predicate reads only the simulator's state."""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from afford.sim import objects as ob


@dataclass(frozen=True)
class SubTaskSpec:
    name: str
    description: str
    affordance: str  # key of Observation.affordances the sub-task acts on
    tool: str  # key of Observation.tools
    target_object: str
    max_steps: int  # 10 Hz ticks a policy gets before the attempt counts as a timeout
    progress_threshold: float  # suggested switch threshold for composition


SUBTASKS = {
    "T1": SubTaskSpec("T1", "rotate the gripper to the handle and grasp the cup by its handle",
                      "cup_handle", "ee", "cup", 200, 0.9),
    "T2": SubTaskSpec("T2", "place the cup upright on the saucer and release it",
                      "saucer_center", "ee", "saucer", 200, 0.9),
    "T3": SubTaskSpec("T3", "rotate the gripper to the teapot handle and grasp the teapot",
                      "teapot_handle", "ee", "teapot", 200, 0.9),
    "T4": SubTaskSpec("T4", "pour tea from the spout into the cup without spilling",
                      "cup_center", "teapot_spout", "cup", 300, 0.9),
    "T5": SubTaskSpec("T5", "place the teapot upright on the marked table spot and release it",
                      "teapot_place", "ee", "table", 200, 0.9),
    "T6": SubTaskSpec("T6", "pick up the teaspoon with sugar standing in the sugar bowl",
                      "spoon_handle", "ee", "spoon", 200, 0.9),
    "T7": SubTaskSpec("T7", "put the sugar into the cup, stir, and place the spoon on the saucer",
                      "cup_center", "spoon_scoop", "cup", 400, 0.9),
}
TASK_ORDER = tuple(SUBTASKS)
OUTCOMES = ("success", "timeout", "joint_limit", "dropped", "knocked_over", "table_collision")
POUR_TARGET_ML = 100.0
POUR_MAX_SPILL_ML = 10.0
STIR_REVOLUTIONS = 2


def check_tasks(tasks) -> tuple:
    if isinstance(tasks, str):
        tasks = (tasks,)
    try:
        tasks = tuple(tasks)
    except TypeError as exc:
        raise ValueError(f"tasks must be a sequence of sub-task names, got {tasks!r}") from exc
    if not tasks:
        raise ValueError("tasks must name at least one sub-task")
    for t in tasks:
        if t not in SUBTASKS:
            raise ValueError(f"unknown sub-task {t!r} in tasks; expected names from {TASK_ORDER}")
    idx = [TASK_ORDER.index(t) for t in tasks]
    if idx != list(range(idx[0], idx[0] + len(idx))):
        raise ValueError(f"tasks must be consecutive sub-tasks in order {TASK_ORDER}, got {tasks}")
    return tasks


# ---------------------------------------------------------------- start conditions
def stage_start(world, task: str, rng: np.random.Generator, attempts: int = 4):
    """Bring ``world`` to the start condition of ``task``.

    Resting prerequisites are staged by placing objects where earlier sub-tasks leave
    them (cup on the saucer, teapot on its spot, tea in the cup); held prerequisites
    are produced by running the earlier sub-tasks' demonstrators in the simulator
    (T2: T1; T4: T3; T5: T3+T4; T7: T6), with the ticks then discarded. If such a
    warm-up run fails, it is retried from a fresh staging with the next seed.
    """
    from afford.sim.demos import make_demonstrator

    k = TASK_ORDER.index(task)
    warmup = {"T2": ("T1",), "T4": ("T3",), "T5": ("T3", "T4"), "T7": ("T6",)}.get(task, ())
    for _attempt in range(attempts):
        world._reset_physics()
        L = world.layout_sample
        if k >= 2:  # T1+T2 done: cup upright on the saucer
            sx, sy, _ = L.poses["saucer"]
            world.place_object("cup", sx, sy, L.poses["cup"][2], z=ob.SAUCER_THICK)
        if k >= 5:  # T3..T5 done: teapot on its spot, tea in the cup
            px, py, _ = L.poses["place"]
            world.place_object("teapot", px, py, L.poses["teapot"][2])
            world.tea_pot_ml -= 150.0
            world.tea_poured_ml = world.tea_in_cup_ml = 150.0
        mujoco.mj_forward(world.model, world.data)
        world._update_visuals()
        ok = True
        sub = np.random.default_rng(rng.integers(2**63))
        for w in warmup:
            world.begin_subtask(w)
            demo = make_demonstrator(w, rng=sub)
            obs = world.observe()
            for _ in range(SUBTASKS[w].max_steps):
                X, g = demo.act(obs)
                obs, _ = world.step(X, g)
                if demo.done:
                    break
            if not subtask_success(world, w):
                ok = False
                break
        if ok:
            world.tick = 0
            world._events_log = {e: [] for e in world._events_log}
            world._task_start = {}
            return
    raise RuntimeError(f"could not reach the start condition of {task} in {attempts} attempts")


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


def success_T1(world) -> bool:
    base_z = world.site_pose("cup_base")[2, 3]
    return _held_by_handle(world, "cup") and base_z > 0.03 and world.tilt("cup") < math.radians(20)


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
            and world.tilt("teapot") < math.radians(20))


def success_T4(world) -> bool:
    cup_ok = world.tilt("cup") < math.radians(10) and _touching(world, "cup", "saucer")
    flowing = len(world._drops_vol) > 0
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


def outcome(world, name: str) -> str:
    """The first failure event since ``name`` began (joint limit, drop, knock-over,
    table collision: a real robot would have faulted or the scene is spoiled, so it
    counts even if the end state looks right); otherwise 'success' if the predicate
    holds now, else 'timeout'."""
    start = world._task_start.get(name, 0)
    first = {}
    for e, ticks in world._events_log.items():
        later = [t for t in ticks if t > start]
        if later:
            first[e] = later[0]
    if first:
        cls = {"joint_limit_violation": "joint_limit", "dropped": "dropped",
               "knocked_over": "knocked_over", "table_collision": "table_collision"}
        return cls[min(first, key=first.get)]
    return "success" if subtask_success(world, name) else "timeout"
