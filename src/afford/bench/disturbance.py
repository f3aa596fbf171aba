"""``afford bench disturbance``: the cup is moved and turned back mid-task.

Part-way through T1 (rotate and grasp the cup) the cup is pushed a few
centimetres and turned back by a sizeable yaw, as the human does in the paper's
disturbance figure. Predicted self-progress should drop and recover as the
robot redoes the task. Reports success with and without the disturbance on the
same seeds, how often progress dropped, and plots progress over time.

The push is given in the world frame (``--shift-frame world``) or along the
gripper's approach (``--shift-frame approach``: x away from the gripper, y to
its left), which undoes part of the approach without changing which side of the
cup the gripper is on -- the plainest "partial reset" of T1.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

NAME = "disturbance"
HELP = "move and turn the cup back during T1: progress should drop and recover"
DISTURB_AT_S = 3.0  # seconds into the episode
SHIFT_M = (0.03, -0.03)
TURN_RAD = np.radians(50.0)
SHIFT_FRAMES = ("world", "approach")


def make_disturbance(at_s: float = DISTURB_AT_S, shift=SHIFT_M, turn: float = TURN_RAD, frame: str = "world"):
    """An ``on_tick(env, obs)`` hook for one episode: at ``at_s`` it pushes the cup by
    ``shift`` (in ``frame``) and turns it by ``turn``, unless the cup is already held."""
    if frame not in SHIFT_FRAMES:
        raise ValueError(f"unknown shift frame {frame!r}; choose from {SHIFT_FRAMES}")
    done = False

    def on_tick(env, obs):
        nonlocal done
        if done or obs.t < at_s:
            return
        done = True
        if obs.gripper > 0.5:  # already grasped: a human would not yank it out of the hand
            return
        X = env.body_pose("cup")
        dx, dy = shift
        if frame == "approach":  # x: from the gripper toward the cup, horizontally
            away = X[:2, 3] - obs.X_WE[:2, 3]
            away /= max(np.linalg.norm(away), 1e-9)
            dx, dy = dx * away + dy * np.array([-away[1], away[0]])
        yaw = float(np.arctan2(X[1, 0], X[0, 0]))
        env.place_object("cup", X[0, 3] + dx, X[1, 3] + dy, yaw + turn)

    return on_tick


def add_arguments(p) -> None:
    from afford.bench.common import add_common_arguments

    p.add_argument("--repr", default="oriented", help="representation (default oriented)")
    p.add_argument("--demos", type=int, default=10, help="demonstrations per sub-task (default 10)")
    p.add_argument("--at", type=float, default=DISTURB_AT_S,
                   help=f"seconds into T1 when the cup is moved (default {DISTURB_AT_S:g})")
    p.add_argument("--shift", default=",".join(f"{v * 100:g}" for v in SHIFT_M),
                   help="how far the cup is pushed, 'dx,dy' in centimetres, world frame "
                        f"(default {','.join(f'{v * 100:g}' for v in SHIFT_M)})")
    p.add_argument("--shift-frame", choices=SHIFT_FRAMES, default="world",
                   help="frame of --shift: world, or approach (x away from the gripper, y to its left)")
    p.add_argument("--turn", type=float, default=float(np.degrees(TURN_RAD)),
                   help=f"how far the cup is turned back, degrees (default {np.degrees(TURN_RAD):.0f})")
    add_common_arguments(p)


def _disturbance(args) -> tuple:
    try:
        dx, dy = (float(v) / 100 for v in args.shift.split(","))
    except ValueError as exc:
        raise ValueError(f"--shift must be 'dx,dy' in centimetres, got {args.shift!r}") from exc
    if args.at < 0:
        raise ValueError(f"--at must be >= 0 seconds, got {args.at}")
    return (float(args.at), dx, dy, float(np.radians(args.turn)), args.shift_frame)


def progress_dropped(trace, at_s: float, window: float = 2.0, drop: float = 0.1) -> bool:
    """Did T1's predicted progress fall by ``drop`` within ``window`` s after the disturbance?"""
    before = [p for t, s, p in trace if s == "T1" and at_s - 1.0 <= t < at_s]
    after = [p for t, s, p in trace if s == "T1" and at_s <= t < at_s + window]
    return bool(before and after and min(after) < np.mean(before) - drop)


def progress_change(trace, plain_trace, at_s: float, window: float = 2.0) -> float | None:
    """Mean T1 progress in the ``window`` s after the disturbance minus the same seed's
    undisturbed run over the same times (negative: the disturbance lowered progress).

    Both runs are identical up to ``at_s`` (same seed, same sampling noise), so this pairs
    out the episode-to-episode spread that an absolute drop detector has to fight.
    """
    def mean_after(tr):
        vals = [p for t, s, p in tr if s == "T1" and at_s <= t < at_s + window]
        return float(np.mean(vals)) if vals else None

    a, b = mean_after(trace), mean_after(plain_trace)
    return None if a is None or b is None else a - b


def run(args) -> int:
    from afford.bench.common import TASK_GROUPS, cell_options, rate
    from afford.bench.experiments import Cell, run_cells
    from afford.bench.results import ResultTable
    from afford.bench.stats import format_rate
    from afford.compose.report import plot_progress
    from afford.compose.runner import RunResult, StepLog

    t0 = time.time()
    tasks = TASK_GROUPS["cup_rearrangement"][1]
    opts = cell_options(args)
    at, dx, dy, turn, frame = disturbance = _disturbance(args)
    plain = Cell(tasks, args.repr, args.demos, "ind", args.episodes, tags=("keep_steps",), **opts)
    disturbed = Cell(tasks, args.repr, args.demos, "ind", args.episodes, tags=("keep_steps",),
                     disturbance=disturbance, **opts)
    rec_plain, rec_dist = run_cells(args.cache, [plain, disturbed], args.workers)
    dropped = [progress_dropped(tr, at) for tr in rec_dist.get("progress", [])]
    changes = [c for c in (progress_change(a, b, at) for a, b in zip(rec_dist.get("progress", []),
                                                                   rec_plain.get("progress", []), strict=True))
               if c is not None]
    t1_ok = sum(o["outcomes"].get("T1") == "success" for o in rec_dist["outcomes"])
    along = " away from the gripper" if frame == "approach" and dy == 0 else ""
    turned = f" and turned back {np.degrees(turn):.0f} degrees" if turn else ""
    what = f"cup moved {np.hypot(dx, dy) * 100:.0f} cm{along}{turned} at t = {at:g} s"
    table = ResultTable(NAME, f"Disturbance during T1 ({what})",
                        ["Condition", "Cup rearrangement", "T1 grasp", "Progress dropped",
                         "Progress vs undisturbed"])
    t1_plain = sum(o["outcomes"].get("T1") == "success" for o in rec_plain["outcomes"])
    table.rows.append(["undisturbed", rate(rec_plain), format_rate(t1_plain, rec_plain["episodes"]), "-", "-"])
    change = (f"{np.median(changes):+.3f} [{min(changes):+.3f}, {max(changes):+.3f}]" if changes else "-")
    table.rows.append(["disturbed", rate(rec_dist), format_rate(t1_ok, rec_dist["episodes"]),
                       format_rate(sum(dropped), max(1, len(dropped))), change])
    table.notes.append("Progress dropped: T1's predicted progress fell 0.1 below its mean over the second "
                       "before the disturbance within 2 s after it. Progress vs undisturbed: mean progress "
                       "over those 2 s minus the same seed's undisturbed run (median [min, max] over "
                       "episodes; the two runs are identical until the disturbance).")
    table.notes.append("Paper (real robot): progress 'immediately decreases as the task is partially reset and "
                       "gradually increases as the robot proceeds'; no success rate is reported.")
    out = Path(args.out)
    runs = []
    for trace in rec_dist.get("progress", []):
        r = RunResult(spec="cup_rearrangement")
        r.steps = [StepLog(t, s, p, 0.0, [0, 0, 0], [0, 0, 0], "ok") for t, s, p in trace if s == "T1"]
        runs.append(r)
    if runs:
        png = plot_progress(runs, out / "disturbance.png", title="T1 progress with a disturbance",
                            markers=[at],
                            successes=[o["outcomes"].get("T1") == "success" for o in rec_dist["outcomes"]])
        table.plots.append(png.name)
    print(table.write(out, time.time() - t0).read_text())
    return 0
