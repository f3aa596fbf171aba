"""``afford bench frame-variant``: the paper's oriented frame vs the gravity-aligned one.

The paper turns the affordance frame by the minimal rotation toward the tool
(Algorithm 1); the authors' released code turns it about the world vertical
only. Same demonstrations, same seeds, both on ind and ood layouts.
"""

from __future__ import annotations

import time
from pathlib import Path

NAME = "frame-variant"
HELP = "paper (minimal rotation) vs gravity-aligned oriented frame"


def add_arguments(p) -> None:
    from afford.bench.common import add_common_arguments

    p.add_argument("--tasks", default="cup_rearrangement,utilise_teapot",
                   help="rows (default cup_rearrangement,utilise_teapot)")
    p.add_argument("--demos", type=int, default=10, help="demonstrations per sub-task (default 10)")
    add_common_arguments(p)


def run(args) -> int:
    from afford.bench.common import (
        REPR_LABELS,
        TASK_GROUPS,
        bar_plot,
        cell_options,
        rate,
        split_list,
    )
    from afford.bench.experiments import Cell, run_cells
    from afford.bench.results import ResultTable

    t0 = time.time()
    tasks = split_list(args.tasks, TASK_GROUPS, "task")
    reprs, layouts = ("oriented", "oriented_gravity"), ("ind", "ood")
    opts = cell_options(args)
    cells = {(t, r, lay): Cell(TASK_GROUPS[t][1], r, args.demos, lay, args.episodes, **opts)
             for t in tasks for r in reprs for lay in layouts}
    records = dict(zip(cells, run_cells(args.cache, list(cells.values()), args.workers), strict=True))
    table = ResultTable(NAME.replace("-", "_"), "Oriented frame variants: minimal rotation vs gravity-aligned",
                        ["Task"] + [f"{REPR_LABELS[r]} {lay.upper()}" for r in reprs for lay in layouts])
    for t in tasks:
        table.rows.append([TASK_GROUPS[t][0]] + [rate(records[(t, r, lay)]) for r in reprs for lay in layouts])
    table.notes.append("Not in the paper: its text uses the minimal rotation; its released code the yaw-only turn.")
    out = Path(args.out)
    png = bar_plot([f"{t} {lay}" for t in tasks for lay in layouts],
                   {REPR_LABELS[r]: [records[(t, r, lay)] for t in tasks for lay in layouts] for r in reprs},
                   out / "frame_variant.png", "Oriented frame variants")
    table.plots.append(png.name)
    print(table.write(out, time.time() - t0).read_text())
    return 0
