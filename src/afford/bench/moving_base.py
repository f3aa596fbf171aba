"""``afford bench moving-base``: the arm's base drives around while the policies run.

The same trained cup-rearrangement policies run on a planar mobile base, once
standing still and once with the base moving during execution (paper section
on mobile manipulation). Affordance frames are tracked in the world frame and
targets are sent in the moving base frame, so the task frame is unaffected.
"""

from __future__ import annotations

import time
from pathlib import Path

from afford.bench.engine.hooks import BaseMotion

NAME = "moving-base"
HELP = "cup rearrangement with the robot base standing still vs moving during execution"


def add_arguments(p) -> None:
    from afford.bench.common import LAYOUTS, add_common_arguments

    p.add_argument("--repr", default="oriented", help="representation (default oriented)")
    p.add_argument("--demos", type=int, default=10, help="demonstrations per sub-task (default 10)")
    p.add_argument("--layout", default="ind", choices=LAYOUTS, help="layout (default ind)")
    add_common_arguments(p)


def run(args) -> int:
    from afford.bench.common import TASK_GROUPS, cell_options, check_output, rate
    from afford.bench.engine.cells import Cell, run_cells
    from afford.bench.engine.results import ResultTable

    t0 = time.time()
    check_output(args)
    tasks = TASK_GROUPS["cup_rearrangement"][1]
    opts = cell_options(args)
    motion = BaseMotion()
    still = Cell(tasks, args.repr, args.demos, args.layout, args.episodes, mobile_base=True, **opts)
    moving = Cell(tasks, args.repr, args.demos, args.layout, args.episodes, mobile_base=True,
                  base_motion=motion, **opts)
    rec_still, rec_moving = run_cells(args.cache, [still, moving], args.workers, reuse_stale=args.reuse_stale)
    table = ResultTable(NAME.replace("-", "_"), "Cup rearrangement on a mobile base",
                        ["Base", "Cup rearrangement", "Episodes"])
    table.rows.append(["standing still", rate(rec_still), rec_still["episodes"]])
    table.rows.append([f"moving (<= {motion.speed:.2f} m/s, {motion.turn:.2f} rad/s)", rate(rec_moving),
                       rec_moving["episodes"]])
    table.notes.append("Same policies (trained with a fixed base) and the same seeds in both rows. "
                       "Paper: task performance is maintained regardless of the moving base (qualitative).")
    print(table.write(Path(args.out), time.time() - t0, [rec_still, rec_moving],
                      allow_dirty=args.allow_dirty).read_text())
    return 0
