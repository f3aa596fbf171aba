"""Seeded object layouts, the robot's homed start, and the held-out sets.

The tea set is an *arrangement*: every object has a region given in polar
coordinates about the robot base (distance, bearing relative to the arrangement's
heading) and a yaw relative to its own bearing, so that turning or moving the whole
arrangement keeps every object's pose relative to the robot's line of sight. The
layouts differ only in where the arrangement lies:

* ``ind`` (the demonstrations): heading within 8 degrees of straight ahead, the
  nominal distance (within 1 cm).
* ``ood`` (the paper's held-out set, Fig. "start-config": objects in parts of the
  workspace the demonstrations never used): the arrangement turned 22-40 degrees to
  the left or the right, or moved 6-8.5 cm nearer, or 5-7 cm farther: every object's
  (distance, bearing) region is disjoint from its demonstration region. Object yaws
  relative to the bearing stay inside the demonstrated ranges; the cup and the
  teapot, which T1 and T3 turn by their handles, take any yaw in every layout.

Robustness sets (extra tests, reported separately from the paper's OOD column):

* ``start_noise``: the ``ind`` scene with every robot joint of the homed start
  perturbed by up to 0.22 rad (the demonstrations: 0.04 rad).
* ``yaw_extrap``: the ``ind`` scene with the sugar bowl's and the teaspoon's headings
  10-35 degrees beyond their demonstrated ranges (the cup's and the teapot's yaws
  cover the whole circle in every layout, so they have no outside).
* ``sector``: the ``ind`` scene turned 25-35 degrees about the robot base while the
  robot starts homed on the *unturned* scene, so the gripper's start is not homed on
  the first object (the pre-homing protocol).

The homed start follows the authors' real-robot recipe (fixed joints, joint 1 turned
to the bearing of the first object) with the shoulder leaned back so the gripper waits
*short of* the object: joints ``[bearing, -45, 0, -150, 0, 105, 45]`` degrees put it
pointing down 38 cm above the table, 32 cm from the base, 11-30 cm before the cup
(``home_q``). The authors' own joints ``[bearing, 0, 0, -110, 0, 110, 45]`` put it
right over our objects (56 cm out, the cup is at 42-61 cm), and then the oriented
frame's x-axis, turned at t0 from the handle toward the tool, points wherever the
handle happens to sit instead of toward the robot: a rotate-and-grasp policy could not
see where to stop turning (docs/sim.md). ``afford.sim.TeaWorld`` homes on the first
sub-task it runs (its ``home_object``, afford.sim.subtasks).

World frame: table top at z = 0, robot base at the origin facing +x. Object yaws are
the body's yaw (the cup's handle points along its body +x, the teapot's spout along
its +x and its handle along -x). The teaspoon stands in the sugar bowl: only its
heading is drawn, and its entry in a layout is the grasp point's (x, y) with that
heading.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from afford.sim import objects as ob
from afford.sim.catalog import LAYOUTS

D = np.radians
ANY_YAW = (-np.pi, np.pi)


@dataclass(frozen=True)
class Region:
    r: tuple  # distance from the robot base, metres
    bearing: tuple  # bearing relative to the arrangement's heading, radians
    yaw: tuple  # yaw relative to the object's own bearing (a range, or ANY_YAW)


# the arrangement at heading 0 and nominal distance; every object clear of the others
# for any yaw of the cup and the teapot (their handles sweep a circle when turned)
ARRANGEMENT = {
    "cup": Region((0.51, 0.54), (D(13), D(19)), ANY_YAW),
    "saucer": Region((0.53, 0.56), (D(-12), D(-7)), ANY_YAW),
    "teapot": Region((0.52, 0.55), (D(-44), D(-39)), ANY_YAW),
    "place": Region((0.46, 0.49), (D(-30), D(-26)), (0.0, 0.0)),
    "bowl": Region((0.64, 0.67), (D(31), D(35)), (D(125), D(185))),
}
# heading of the teaspoon standing in the bowl, relative to the bowl's bearing
SPOON_HEADING = (D(55), D(75))
YAW_EXTRAP = (D(10), D(35))  # yaw_extrap: bowl and spoon headings this far beyond their range
IND_HEADING = (D(-8), D(8))
IND_SHIFT = (-0.01, 0.01)  # metres along the bearing
# ood: (heading range, radial shift range); one is drawn per episode, left and right
# turns twice as often as the nearer and farther placements
OOD_PLACEMENTS = (
    ((D(22), D(40)), IND_SHIFT),
    ((D(-40), D(-22)), IND_SHIFT),
    ((D(22), D(40)), IND_SHIFT),
    ((D(-40), D(-22)), IND_SHIFT),
    (IND_HEADING, (-0.085, -0.06)),
    (IND_HEADING, (0.05, 0.07)),
)
SECTOR_TURN = (D(25), D(35))
# where T1 and T3 turn a handle to before grasping it: the handle's direction from the
# object's axis, relative to the object's bearing from the robot base. The cup's handle
# comes round to face the robot; the teapot's to its right-hand side, spout toward the
# cup, as the pour (T4) needs.
TURNED_HANDLE = {"cup": np.pi, "teapot": D(-55)}
START_Q_SPREAD = {"ind": 0.04, "ood": 0.04, "start_noise": 0.22, "yaw_extrap": 0.04,
                  "sector": 0.04}
START_BASE_SPREAD = {"ind": 0.0, "ood": 0.03}  # metres, only with a mobile base
HOME_JOINTS = np.array([0.0, D(-45), 0.0, D(-150), 0.0, D(105), D(45)])  # joint 1: the bearing

# footprint circles: (object, offset along its yaw, radius); pairs that may overlap
# (the teapot's start and its place spot are never occupied at the same time). The
# cup's and the teapot's circles hold the handle (and spout) at any yaw.
FOOTPRINT = {"cup": (0.0, 0.095), "saucer": (0.0, 0.092), "teapot": (0.0, 0.14),
             "place": (0.0, 0.085), "bowl": (0.0, 0.062), "spoon": (0.0, 0.035)}
MAY_OVERLAP = {frozenset(("teapot", "place")), frozenset(("bowl", "spoon"))}


def _clear(poses: dict) -> bool:
    c = {}
    for n, (x, y, yaw) in poses.items():
        off, r = FOOTPRINT[n]
        c[n] = (x + off * np.cos(yaw), y + off * np.sin(yaw), r)
    names = list(c)
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            if frozenset((a, b)) in MAY_OVERLAP:
                continue
            if np.hypot(c[a][0] - c[b][0], c[a][1] - c[b][1]) < c[a][2] + c[b][2]:
                return False
    return True


@dataclass
class Layout:
    poses: dict  # object -> (x, y, yaw)
    q_spread: np.ndarray  # per-joint offset added to the homed start
    base: tuple  # (x, y, yaw) of the robot base
    heading: float = 0.0  # the arrangement's heading (radians)
    shift: float = 0.0  # the arrangement's radial shift (metres)
    home_turn: float = 0.0  # sector: the scene's turn the homed start does not see


def _uniform(rng, r) -> float:
    return float(rng.uniform(r[0], r[1]))


def _arrangement(rng, heading: float, shift: float, extrap: bool = False) -> dict | None:
    poses = {}
    for name, reg in ARRANGEMENT.items():
        r = _uniform(rng, reg.r) + shift
        b = heading + _uniform(rng, reg.bearing)
        yaw = b + (_outside(rng, reg.yaw) if extrap and name == "bowl" else _uniform(rng, reg.yaw))
        poses[name] = (r * math.cos(b), r * math.sin(b), float(yaw))
    bx, by, _ = poses["bowl"]
    heading_s = math.atan2(by, bx) + (_outside(rng, SPOON_HEADING) if extrap
                                      else _uniform(rng, SPOON_HEADING))
    X_WS = ob.spoon_rest_pose(bx, by, heading_s)
    poses["spoon"] = (float(X_WS[0, 3]), float(X_WS[1, 3]), float(heading_s))
    return poses if _clear(poses) else None


def _outside(rng, r) -> float:
    """A value beyond one end of range ``r`` by YAW_EXTRAP."""
    m = _uniform(rng, YAW_EXTRAP)
    return r[1] + m if rng.random() < 0.5 else r[0] - m


def sample_layout(layout: str, rng: np.random.Generator, mobile_base: bool = False) -> Layout:
    if layout not in LAYOUTS:
        raise ValueError(f"layout must be one of {LAYOUTS}, got {layout!r}")
    if layout == "ood":
        heading_r, shift_r = OOD_PLACEMENTS[int(rng.integers(len(OOD_PLACEMENTS)))]
    else:
        heading_r, shift_r = IND_HEADING, IND_SHIFT
    for _ in range(1000):
        heading, shift = _uniform(rng, heading_r), _uniform(rng, shift_r)
        poses = _arrangement(rng, heading, shift, extrap=layout == "yaw_extrap")
        if poses is not None:
            break
    else:  # pragma: no cover - the regions are chosen so this cannot happen
        raise RuntimeError(f"no collision-free {layout} layout found")
    s = START_Q_SPREAD[layout]
    q_spread = rng.uniform(-s, s, size=7)
    b = START_BASE_SPREAD.get(layout, 0.0) if mobile_base else 0.0
    base = (float(rng.uniform(-b, b)), float(rng.uniform(-b, b)), 0.0)
    L = Layout(poses, q_spread, base, heading, shift)
    if layout == "sector":
        turn = _uniform(rng, SECTOR_TURN) * (1 if rng.random() < 0.5 else -1)
        L = turned_layout(L, turn, keep_home=True)
    return L


def turned_layout(L: Layout, turn: float, keep_home: bool = False) -> Layout:
    """``L`` with every object turned by ``turn`` (radians) about the robot base's
    vertical axis (the world origin). A rigid turn keeps the layout collision-free.
    ``keep_home``: the homed start still faces where the first object was."""
    c, s = np.cos(turn), np.sin(turn)
    # (the spoon's rest pose in the bowl turns with the bowl and its heading, so it turns too)
    poses = {n: (float(c * x - s * y), float(s * x + c * y), yaw + turn)
             for n, (x, y, yaw) in L.poses.items()}
    home_turn = L.home_turn + (turn if keep_home else 0.0)
    return Layout(poses, L.q_spread, L.base, L.heading + turn, L.shift, home_turn)


def home_q(L: Layout, first_object: str) -> np.ndarray:
    """The homed start facing ``first_object`` (its bearing from the robot base, less
    what a ``sector`` turn hid from the homing), plus the layout's joint spread."""
    if first_object not in L.poses:
        raise ValueError(f"no object {first_object!r} in the layout; expected one of {tuple(L.poses)}")
    x, y, _ = L.poses[first_object]
    bx, by, byaw = L.base
    q = HOME_JOINTS.copy()
    q[0] = (math.atan2(y - by, x - bx) - byaw - L.home_turn + np.pi) % (2 * np.pi) - np.pi
    return q + L.q_spread


def turned_yaw(L: Layout, name: str) -> float:
    """The body yaw an object has once T1/T3 turned its handle to ``TURNED_HANDLE``
    from the robot's bearing (for staging the later sub-tasks of an episode without
    running T1/T3). Nominal: they turn it from the gripper as they began, which from the
    homed start is up to ~20 deg (cup) and ~50 deg (teapot) off that bearing."""
    x, y, _ = L.poses[name]
    handle = math.atan2(y, x) + TURNED_HANDLE[name]
    return float(handle if name == "cup" else handle + np.pi)  # the teapot's handle is along -x


# The golden ratio's fractional part: demonstration k's yaw sits at k times it round the
# circle, so any first n of them (a recording of 10, the first 5 of a sample-efficiency
# sweep) leave no gap wider than 2 / n of it (Kronecker's sequence; 10 independent draws
# leave about 3 / n on average).
GOLDEN_STEP = (math.sqrt(5.0) - 1.0) / 2.0


def demo_fraction(k: int) -> float:
    """Where round the circle (a fraction in [0, 1)) the k-th demonstration's spread yaw sits."""
    if not isinstance(k, (int, np.integer)) or isinstance(k, bool) or k < 0:
        raise ValueError(f"demonstration index must be a non-negative int, got {k!r}")
    return float((int(k) * GOLDEN_STEP) % 1.0)


def spread_yaw(L: Layout, name: str, fraction: float) -> Layout:
    """``L`` with ``name``'s yaw relative to its bearing from the robot base at ``fraction``
    of the circle from -pi (``demo_fraction(k)`` for the k-th demonstration). Only the cup
    and the teapot take any yaw, and any yaw keeps the layout collision-free."""
    if name not in ("cup", "teapot"):
        raise ValueError(f"only the cup's and the teapot's yaws can be spread, got {name!r}")
    if not 0.0 <= fraction < 1.0:
        raise ValueError(f"fraction must be in [0, 1), got {fraction!r}")
    x, y, _ = L.poses[name]
    poses = dict(L.poses)
    poses[name] = (x, y, float(math.atan2(y, x) - np.pi + 2 * np.pi * fraction))
    return Layout(poses, L.q_spread, L.base, L.heading, L.shift, L.home_turn)


def relative_yaw(L: Layout, name: str) -> float:
    """An object's yaw relative to its bearing from the robot base (radians, wrapped)."""
    x, y, yaw = L.poses[name]
    return float((yaw - math.atan2(y, x) + np.pi) % (2 * np.pi) - np.pi)


def polar(L: Layout, name: str) -> tuple:
    """(distance, bearing relative to straight ahead) of an object, for region tests."""
    x, y, _ = L.poses[name]
    return float(math.hypot(x, y)), float(math.atan2(y, x))
