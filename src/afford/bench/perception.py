"""``afford bench perception``: cup rearrangement with ArUco-tracked affordance frames
versus simulator ground truth.

The paper (Table "Ablation Study", 10 real trials) reports 80% with ArUco markers and 70%
with its marker-free pipeline (FoundationPose); it has no ground-truth row, since its
markers are its ground truth. Our ground-truth row is the simulator's poses."""

from __future__ import annotations

import time
from pathlib import Path

NAME = "perception"
HELP = "cup rearrangement with marker-tracked vs ground-truth affordance frames"


def add_arguments(p) -> None:
    from afford.bench.common import add_common_arguments

    p.add_argument("--repr", default="oriented", help="representation (default oriented)")
    p.add_argument("--demos", type=int, default=10, help="demonstrations per sub-task (default 10)")
    p.add_argument("--layouts", default="ind,ood", help="layouts (default ind,ood)")
    add_common_arguments(p)


def run(args) -> int:
    from afford.bench.common import (
        LAYOUTS,
        TASK_GROUPS,
        cell_options,
        check_output,
        failure_counts,
        rate,
        split_list,
    )
    from afford.bench.engine.cells import Cell, run_cells
    from afford.bench.engine.results import ResultTable

    t0 = time.time()
    layouts = split_list(args.layouts, LAYOUTS, "layout")
    check_output(args)  # after the arguments: a bad one is the first thing to hear of
    tasks = TASK_GROUPS["cup_rearrangement"][1]
    opts = cell_options(args)
    cells = {(src, lay): Cell(tasks, args.repr, args.demos, lay, args.episodes,
                              perception=src, **opts)
             for src in ("truth", "markers") for lay in layouts}
    records = dict(zip(cells, run_cells(args.cache, list(cells.values()), args.workers,
                                        reuse_stale=args.reuse_stale), strict=True))
    table = ResultTable(NAME, "Cup rearrangement: ArUco-tracked vs ground-truth affordance frames",
                        ["Affordance poses"] + [lay.upper() for lay in layouts] + ["failures", "Paper"])
    for src, label, paper in (("truth", "simulator ground truth", "-"),
                              ("markers", "ArUco markers, front+side+wrist cameras at 1280x960", "80% (ArUco)")):
        fails: dict[str, int] = {}
        for lay in layouts:
            for k, v in failure_counts(records[(src, lay)]).items():
                fails[k] = fails.get(k, 0) + v
        table.rows.append([label] + [rate(records[(src, lay)]) for lay in layouts]
                          + [", ".join(f"{k}: {v}" for k, v in fails.items()) or "-", paper])
    table.notes.append("Same policies (trained on ground-truth demonstrations) and seeds in both rows. "
                       "Paper, Table 'Ablation Study': ArUco markers 80%, its marker-free pipeline "
                       "(FoundationPose) 70%, 10 real trials each; it has no ground-truth row.")
    print(table.write(Path(args.out), time.time() - t0, records.values(), allow_dirty=args.allow_dirty).read_text())
    return 0
