"""``afford bench start-states``: how new is each evaluation start, seen in each frame?

A policy generalises to a held-out layout when the state it starts from there looks
like a demonstrated one. This bench answers that without training anything: for
each representation it expresses the start of every evaluation episode in that
frame and measures how far it lies from the nearest demonstration start (the
``--demos`` in-distribution seeds that ``afford bench`` records), component by
component of the state: the tool's and the target affordance's rotations (degrees)
and positions (cm). A representation that makes a held-out layout look like the
demonstrations shows small numbers there.

The frames are the representations' own code (``Representation.anchor`` and
``reference``), so what is measured is what the policies are given.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from afford.bench.common import LAYOUTS, check_counts, check_fields
from afford.errors import InputError
from afford.frames import ALL_REPRESENTATIONS

NAME = "start-states"
HELP = "how far each evaluation start lies from the nearest demonstration start, in each frame"
DEFAULT_REPRS = ("oriented", "oriented_paper", "affordance", "end_effector", "global")


@dataclass(frozen=True)
class StartStatesConfig:
    """What is compared: ``task``'s first ``demos`` demonstration starts and ``episodes``
    evaluation starts of each layout, in each representation's frame. Nothing is trained."""

    task: str = "T1"
    reprs: tuple[str, ...] = DEFAULT_REPRS
    layouts: tuple[str, ...] = LAYOUTS
    demos: int = 10  # demonstration starts to compare with
    episodes: int = 20  # evaluation starts per layout
    out: str = "results"  # folder for start_states.md/.csv
    allow_dirty: bool = False  # write into the repository's results/ from a tree with uncommitted changes

    def __post_init__(self):
        from afford.sim.subtasks import SUBTASKS

        if self.task not in SUBTASKS:
            raise InputError(f"unknown sub-task {self.task!r}; choose from {sorted(SUBTASKS)}")
        check_fields(self, reprs=(ALL_REPRESENTATIONS, "representation"), layouts=(LAYOUTS, "layout"))
        check_counts(demos=self.demos, episodes=self.episodes)


def start_poses(task: str, layout: str, seeds) -> list[dict]:
    """World poses at the start of ``task`` for each seed: tool ``X_WT``, target ``X_WA``, ``X_WE``."""
    from afford.sim import SUBTASKS, TeaWorld

    spec = SUBTASKS[task]
    env = TeaWorld(layout=layout, markers=False)
    out = []
    for seed in seeds:
        obs = env.reset(seed=int(seed), tasks=(task,))
        out.append({"X_WT": obs.tools[spec.tool], "X_WA": obs.affordances[spec.affordance], "X_WE": obs.X_WE})
    return out


def in_frame(rep, poses: dict) -> tuple[np.ndarray, ...]:
    """(R_RT, R_RA, p_RT, p_RA): the tool's and target's rotations and positions in the
    reference frame of ``rep`` (an ``afford.frames.Representation``) at the sub-task's
    start (where it is anchored)."""
    from afford.frames import invert_pose

    X_WT, X_WA, X_WE = poses["X_WT"], poses["X_WA"], poses["X_WE"]
    X_RW = invert_pose(rep.reference(rep.anchor(X_WA, X_WT[:3, 3]), X_WA, X_WE))
    X_RT, X_RA = X_RW @ X_WT, X_RW @ X_WA
    return X_RT[:3, :3], X_RA[:3, :3], X_RT[:3, 3], X_RA[:3, 3]


def nearest_distances(starts: list, demos: list) -> np.ndarray:
    """(n, 4): per start, the distance to the nearest demonstration start in tool and target
    rotation (deg) and tool and target position (cm), each minimised on its own."""
    from afford.frames import rotation_angle

    out = np.empty((len(starts), 4))
    for i, (R_T, R_A, p_T, p_A) in enumerate(starts):
        out[i] = [min(np.degrees(rotation_angle(R_T, d[0])) for d in demos),
                  min(np.degrees(rotation_angle(R_A, d[1])) for d in demos),
                  min(100 * np.linalg.norm(p_T - d[2]) for d in demos),
                  min(100 * np.linalg.norm(p_A - d[3]) for d in demos)]
    return out


def _wrap(deg):
    return (np.asarray(deg) + 180.0) % 360.0 - 180.0


def bearings(poses: list[dict]) -> np.ndarray:
    """(n, 2) degrees per start, world frame: the horizontal bearing from the target
    affordance to the tool (what the oriented frame turns toward), and the affordance's own
    yaw (its x axis) relative to that bearing (what the oriented frame then sees)."""
    out = np.empty((len(poses), 2))
    for i, p in enumerate(poses):
        d = p["X_WT"][:2, 3] - p["X_WA"][:2, 3]
        bearing = np.degrees(np.arctan2(d[1], d[0]))
        yaw = np.degrees(np.arctan2(p["X_WA"][1, 0], p["X_WA"][0, 0]))
        out[i] = bearing, _wrap(yaw - bearing)
    return out


def angle_span(deg) -> tuple[float, float]:
    """(lo, hi) of angles, unwrapped around their circular mean so that a span across
    +-180 degrees reads as one interval."""
    rad = np.radians(deg)
    mean = np.degrees(np.arctan2(np.sin(rad).mean(), np.cos(rad).mean()))
    v = mean + _wrap(np.asarray(deg) - mean)
    return float(v.min()), float(v.max())


def run(config: StartStatesConfig) -> tuple[Path, Path]:
    """Write ``start_states.md/.csv`` (distances in each frame) and ``start_states_bearing.md/.csv``
    (the world-frame bearings); both paths."""
    from afford.bench.common import REPR_LABELS, check_output
    from afford.bench.engine.results import ResultTable
    from afford.evaluation import DEMO_SEED0, EVAL_SEED0
    from afford.frames import make_representation
    from afford.sim import SUBTASKS

    t0 = time.time()
    reprs, layouts, task, n_demos, episodes = config.reprs, config.layouts, config.task, config.demos, config.episodes
    check_output(config.out, config.allow_dirty)
    demo_poses = start_poses(task, "ind", range(DEMO_SEED0, DEMO_SEED0 + n_demos))
    eval_poses = {lay: start_poses(task, lay, range(EVAL_SEED0, EVAL_SEED0 + episodes))
                  for lay in layouts}
    spec = SUBTASKS[task]
    table = ResultTable(NAME.replace("-", "_"),
                        f"Start states of {task} against the nearest demonstration start "
                        "(median [max] over evaluation episodes)",
                        ["Frame", "Layout", f"{spec.tool} rotation (deg)", f"{spec.affordance} rotation (deg)",
                         f"{spec.tool} position (cm)", f"{spec.affordance} position (cm)"])
    for r in reprs:
        rep = make_representation(r)
        demos = [in_frame(rep, p) for p in demo_poses]
        for lay in layouts:
            d = nearest_distances([in_frame(rep, p) for p in eval_poses[lay]], demos)
            table.rows.append([REPR_LABELS[r], lay, *[f"{np.median(c):.1f} [{c.max():.1f}]" for c in d.T]])
    table.notes.append(
        f"Demonstration starts: ind seeds {DEMO_SEED0}-{DEMO_SEED0 + n_demos - 1}, as `afford bench` records "
        f"them; evaluation starts: seeds {EVAL_SEED0}-{EVAL_SEED0 + episodes - 1} of each layout, as it "
        "evaluates them. Each component's distance is to its own nearest demonstration start. The oriented "
        "frames leave the target's position out of the state (it is their origin), the baselines include it.")
    distances = table.write(Path(config.out), time.time() - t0, allow_dirty=config.allow_dirty)
    world = ResultTable(f"{NAME.replace('-', '_')}_bearing",
                        f"Start of {task} in the world frame: bearing from {spec.affordance} to {spec.tool} "
                        f"and the {spec.affordance}'s yaw relative to it (degrees, min..max)",
                        ["Starts", "Bearing", f"{spec.affordance} yaw relative to the bearing"])
    groups = [(f"demonstrations (ind seeds {DEMO_SEED0}-{DEMO_SEED0 + n_demos - 1})", demo_poses)]
    groups += [(f"{lay} (seeds {EVAL_SEED0}-{EVAL_SEED0 + episodes - 1})", eval_poses[lay]) for lay in layouts]
    for label, poses in groups:
        b = bearings(poses)
        world.rows.append([label, *["{:.0f}..{:.0f}".format(*angle_span(c)) for c in b.T]])
    world.notes.append("The oriented frame turns its x axis toward the bearing, so it sees the affordance's "
                       "yaw relative to the bearing; the non-oriented affordance frame sees neither (it turns "
                       "with the object).")
    return distances, world.write(Path(config.out), time.time() - t0, allow_dirty=config.allow_dirty)
