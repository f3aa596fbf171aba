"""``afford bench table1``: the paper's Table 1 in simulation.

The seven base tasks, the three composites and full serve-tea, for each
representation, 10 demonstrations per sub-task, ind and ood layouts, the same
evaluation seeds for every representation. Composites reuse the base tasks'
sub-policies, switched by self-progress.
"""

from __future__ import annotations

import time
from pathlib import Path

from afford.sim.subtasks import task_groups

NAME = "table1"
HELP = "Table 1: base tasks, composites and serve-tea for each representation (ind and ood)"

# Paper Table 1 (real robot, 10 demos): (IND, OOD) success in percent.
PAPER = {
    "oriented": {"T1": (81.8, 81.8), "T2": (100, 100), "T3": (90.9, 81.8), "T4": (100, 81.8),
                 "T5": (90.9, 72.7), "T6": (81.8, 81.8), "T7": (90.9, 81.8),
                 "cup_rearrangement": (81.8, 81.8), "utilise_teapot": (81.8, 63.6),
                 "add_sugar": (72.2, 72.2), "serve_tea": (81.8, 63.6)},
    "end_effector": {"T1": (45.5, 45.5), "T2": (100, 100), "T3": (27.3, 27.3), "T4": (45.5, 27.3),
                     "T5": (54.5, 54.5), "T6": (45.5, 27.3), "T7": (18.2, 9.1),
                     "cup_rearrangement": (45.5, 0.0), "utilise_teapot": (18.2, 9.1),
                     "add_sugar": (9.1, 9.1), "serve_tea": (9.1, 9.1)},
    "global": {"T1": (45.5, 0.0), "T2": (9.1, 0.0), "T3": (81.8, 0.0), "T4": (54.5, 0.0),
               "T5": (90.9, 0.0), "T6": (72.7, 0.0), "T7": (72.7, 0.0),
               "cup_rearrangement": (36.4, 0.0), "utilise_teapot": (45.5, 0.0),
               "add_sugar": (63.6, 0.0), "serve_tea": (0.0, 0.0)},
}
# The paper's held-out set moves the objects to other parts of the workspace: our "ood" layout.
# The robustness sets (start_noise, yaw_extrap, sector) have no column in the paper.
PAPER_LAYOUT = {"ind": "IND", "ood": "OOD", "start_noise": None, "yaw_extrap": None, "sector": None}
DEFAULT_TASKS = ",".join(task_groups())  # every sub-task, then the composites
DEFAULT_REPRS = "oriented,oriented_paper,end_effector,global,affordance"


def add_arguments(p) -> None:
    from afford.bench.common import add_common_arguments

    p.add_argument("--tasks", default=DEFAULT_TASKS, help=f"rows (default {DEFAULT_TASKS})")
    p.add_argument("--reprs", default=DEFAULT_REPRS, help=f"representations (default {DEFAULT_REPRS})")
    p.add_argument("--demos", type=int, default=10, help="demonstrations per sub-task (default 10)")
    p.add_argument("--layouts", default="ind,ood", help="layouts (default ind,ood)")
    add_common_arguments(p)


def run(args) -> int:
    from afford.bench.common import LAYOUTS, TASK_GROUPS, split_list
    from afford.frames import ALL_REPRESENTATIONS

    note = ("Paper numbers are the real-robot results of Rana et al. (CoRL 2025), Table 1, for the oriented "
            "affordance frame; the paper's end-effector and global numbers are in `afford.bench.table1.PAPER`. "
            "Baselines also receive the target object's position.")
    path = representation_table(
        args, NAME, "Table 1 in simulation: success rates (95% Wilson intervals)",
        tasks=split_list(args.tasks, TASK_GROUPS, "task"),
        reprs=split_list(args.reprs, ALL_REPRESENTATIONS, "representation"),
        layouts=split_list(args.layouts, LAYOUTS, "layout"),
        paper=PAPER["oriented"], note=note)
    print(path.read_text())
    return 0


def representation_table(args, name: str, title: str, tasks, reprs, layouts, paper: dict | None,
                         note: str) -> Path:
    """Rows of tasks x columns of representation and layout, with per-layout bar plots."""
    from afford.bench.common import (
        REPR_LABELS,
        TASK_GROUPS,
        bar_plot,
        cell_options,
        check_output,
        rate,
    )
    from afford.bench.engine.cells import Cell, run_cells
    from afford.bench.engine.results import ResultTable

    t0 = time.time()
    check_output(args)
    opts = cell_options(args)
    cells = {(t, r, lay): Cell(TASK_GROUPS[t][1], r, args.demos, lay, args.episodes, **opts)
             for t in tasks for r in reprs for lay in layouts}
    records = dict(zip(cells, run_cells(args.cache, list(cells.values()), args.workers,
                                        reuse_stale=args.reuse_stale), strict=True))
    columns = ["Task", "Demos"] + [f"{REPR_LABELS[r]} {lay.upper()}" for r in reprs for lay in layouts]
    paper_columns = [c for c in dict.fromkeys(PAPER_LAYOUT[lay] for lay in layouts) if c]
    if paper:
        columns += [f"Paper ours {lay}" for lay in paper_columns]
    table = ResultTable(name, title, columns)
    for t in tasks:
        row = [TASK_GROUPS[t][0], args.demos] + [rate(records[(t, r, lay)]) for r in reprs for lay in layouts]
        if paper:
            row += [f"{paper[t][('IND', 'OOD').index(lay)]:.1f}%" if t in paper else "-" for lay in paper_columns]
        table.rows.append(row)
    table.notes.append(f"{note} Success is judged by the simulator's predicates; {args.episodes} episodes "
                       "per cell, evaluation seeds shared by every representation.")
    out = Path(args.out)
    for lay in layouts:
        png = out / f"{name}_{lay}.png"
        bar_plot(list(tasks), {REPR_LABELS[r]: [records[(t, r, lay)] for t in tasks] for r in reprs},
                 png, f"{title.split(':')[0]}, {lay.upper()} layouts")
        table.plots.append(png.name)
    return table.write(out, time.time() - t0, records.values(), allow_dirty=args.allow_dirty)
