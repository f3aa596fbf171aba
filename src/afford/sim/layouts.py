"""Seeded object layouts: the demonstration region ("ind"), held-out regions,
yaws and robot start poses ("ood"), and the demonstration scene moved to another
part of the robot's workspace ("sector").

"ood" keeps every object within about 10 cm of its demonstration region and
mostly changes object yaws. "sector" is the paper's kind of held-out set
("we ... place the objects in different parts of the robot workspace"): the
episode's "ind" scene, drawn from the same seed, turned as a whole about the
robot base by 25-35 degrees either way, so every object keeps its pose relative to
the others and only where the scene lies relative to the robot changes.

World frame: table top at z = 0, robot base at the origin facing +x. Every entry is
(x range, y range, yaw range) in metres / radians; yaws are the object body's yaw
(the cup's handle points along its body +x, the teapot's spout along its +x and
its handle along -x). The teaspoon stands in the sugar bowl: only its heading
(the yaw of its scoop) is drawn, and its entry in a layout is the grasp point's
(x, y) with that heading.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from afford.sim import objects as ob
from afford.sim import panda
from afford.sim.catalog import LAYOUTS

D = np.radians


@dataclass(frozen=True)
class Region:
    x: tuple
    y: tuple
    yaw: tuple  # one range, or a tuple of ranges to choose from


REGIONS = {
    "ind": {
        "cup": Region((0.44, 0.52), (0.08, 0.16), (D(135), D(225))),
        "saucer": Region((0.50, 0.57), (-0.08, 0.0), (-np.pi, np.pi)),
        "teapot": Region((0.42, 0.48), (-0.36, -0.30), (D(75), D(105))),
        "place": Region((0.38, 0.44), (-0.34, -0.28), (0.0, 0.0)),
        "bowl": Region((0.56, 0.62), (0.26, 0.32), (D(150), D(210))),
    },
    "ood": {
        "cup": Region((0.38, 0.44), (0.14, 0.20),
                      ((D(95), D(130)), (D(230), D(265)))),
        "saucer": Region((0.43, 0.49), (-0.14, -0.08), (-np.pi, np.pi)),
        "teapot": Region((0.48, 0.53), (-0.40, -0.36), ((D(55), D(72)), (D(108), D(120)))),
        "place": Region((0.46, 0.52), (-0.38, -0.34), (0.0, 0.0)),
        "bowl": Region((0.50, 0.55), (0.32, 0.36), (D(130), D(230))),
    },
}
# heading of the teaspoon standing in the bowl (scoop toward the far side of the bowl)
SPOON_HEADING = {"ind": (D(80), D(100)), "ood": ((D(65), D(78)), (D(102), D(115)))}
# joint-space perturbation of the robot's start pose (uniform, radians)
START_Q_SPREAD = {"ind": 0.04, "ood": 0.22}
START_BASE_SPREAD = {"ind": 0.0, "ood": 0.03}  # metres, only with a mobile base
SECTOR_TURN = (D(25), D(35))  # "sector": the ind scene turned about the base, either way


# footprint circles: (object, offset along its yaw, radius); pairs that may overlap
# (the teapot's start and its place spot are never occupied at the same time)
FOOTPRINT = {"cup": (0.02, 0.075), "saucer": (0.0, 0.092), "teapot": (0.0, 0.105),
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
    q0: np.ndarray
    base: tuple  # (x, y, yaw) of the robot base


def _uniform(rng, r):
    return float(rng.uniform(r[0], r[1]))


def _yaw(rng, spec):
    if isinstance(spec[0], tuple):
        spec = spec[int(rng.integers(len(spec)))]
    return _uniform(rng, spec)


def sample_layout(layout: str, rng: np.random.Generator, mobile_base: bool = False) -> Layout:
    if layout not in LAYOUTS:
        raise ValueError(f"layout must be one of {LAYOUTS}, got {layout!r}")
    if layout == "sector":
        L = sample_layout("ind", rng, mobile_base)  # same seed: the episode's ind twin ...
        turn = _uniform(rng, SECTOR_TURN) * (1 if rng.random() < 0.5 else -1)
        return turned_layout(L, turn)  # ... turned about the robot base
    reg = REGIONS[layout]
    for _ in range(1000):
        poses = {}
        for name, r in reg.items():
            poses[name] = (_uniform(rng, r.x), _uniform(rng, r.y), _yaw(rng, r.yaw))
        heading = _yaw(rng, SPOON_HEADING[layout])
        X_WS = ob.spoon_rest_pose(poses["bowl"][0], poses["bowl"][1], heading)
        poses["spoon"] = (float(X_WS[0, 3]), float(X_WS[1, 3]), heading)
        if _clear(poses):
            break
    else:  # pragma: no cover - the regions are chosen so this cannot happen
        raise RuntimeError(f"no collision-free {layout} layout found")
    s = START_Q_SPREAD[layout]
    q0 = panda.Q_HOME + rng.uniform(-s, s, size=7)
    q0[5] = max(q0[5], 1.3)  # keep the wrist clear of its lower limit region
    b = START_BASE_SPREAD[layout] if mobile_base else 0.0
    base = (float(rng.uniform(-b, b)), float(rng.uniform(-b, b)), 0.0)
    return Layout(poses, q0, base)


def turned_layout(L: Layout, turn: float) -> Layout:
    """``L`` with every object turned by ``turn`` (radians) about the robot base's vertical
    axis (the world origin); the robot's start pose is kept. A rigid turn keeps the
    layout collision-free."""
    c, s = np.cos(turn), np.sin(turn)
    # (the spoon's rest pose in the bowl turns with the bowl and its heading, so it turns too)
    poses = {n: (float(c * x - s * y), float(s * x + c * y), yaw + turn) for n, (x, y, yaw) in L.poses.items()}
    return Layout(poses, L.q0, L.base)
