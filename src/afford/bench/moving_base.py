"""``afford bench moving-base``: the arm's base drives around while the policies run.

The same trained cup-rearrangement policies run on a planar mobile base, once
standing still and once with the base moving during execution (paper section
on mobile manipulation). Affordance frames are tracked in the world frame and
targets are sent in the moving base frame, so the task frame is unaffected.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

NAME = "moving-base"
HELP = "cup rearrangement with the robot base standing still vs moving during execution"
SPEED = 0.04  # m/s
TURN = 0.08  # rad/s


def make_base_motion(speed: float = SPEED, turn: float = TURN, period_s: float = 4.0):
    """An ``on_tick`` hook that drives the base back and forth and turns it slowly."""

    def on_tick(env, obs):
        phase = np.sin(2 * np.pi * obs.t / period_s)
        env.set_base_velocity(speed * phase, 0.5 * speed * np.cos(2 * np.pi * obs.t / period_s), turn * phase)

    return on_tick


def add_arguments(p) -> None:
    from afford.bench.common import LAYOUTS, add_common_arguments

    p.add_argument("--repr", default="oriented", help="representation (default oriented)")
    p.add_argument("--demos", type=int, default=10, help="demonstrations per sub-task (default 10)")
    p.add_argument("--layout", default="ind", choices=LAYOUTS, help="layout (default ind)")
    add_common_arguments(p)


def run(args) -> int:
    from afford.bench.common import TASK_GROUPS, cell_options, rate
    from afford.bench.experiments import Cell, run_cells
    from afford.bench.results import ResultTable

    t0 = time.time()
    tasks = TASK_GROUPS["cup_rearrangement"][1]
    opts = cell_options(args)
    still = Cell(tasks, args.repr, args.demos, args.layout, args.episodes, mobile_base=True, **opts)
    moving = Cell(tasks, args.repr, args.demos, args.layout, args.episodes, mobile_base=True,
                  tags=("base_motion",), **opts)
    rec_still, rec_moving = run_cells(args.cache, [still, moving], args.workers)
    table = ResultTable(NAME.replace("-", "_"), "Cup rearrangement on a mobile base",
                        ["Base", "Cup rearrangement", "Episodes"])
    table.rows.append(["standing still", rate(rec_still), rec_still["episodes"]])
    table.rows.append([f"moving (<= {SPEED:.2f} m/s, {TURN:.2f} rad/s)", rate(rec_moving), rec_moving["episodes"]])
    table.notes.append("Same policies (trained with a fixed base) and the same seeds in both rows. "
                       "Paper: task performance is maintained regardless of the moving base (qualitative).")
    print(table.write(Path(args.out), time.time() - t0, [rec_still, rec_moving]).read_text())
    return 0
