"""``afford bench table1``: the paper's Table 1 in simulation.

The seven base tasks, the three composites and full serve-tea, for each
representation, 10 demonstrations per sub-task, ind and ood layouts, the same
evaluation seeds for every representation. Composites reuse the base tasks'
sub-policies, switched by self-progress.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

from afford.bench.common import LAYOUTS, TASK_GROUPS, Settings, check_counts, check_fields
from afford.frames import ALL_REPRESENTATIONS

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
DEFAULT_TASKS = tuple(TASK_GROUPS)  # every sub-task, then the composites
DEFAULT_REPRS = ("oriented", "oriented_paper", "end_effector", "global", "affordance")


@dataclass(frozen=True)
class Table1Config:
    """Rows (tasks) x columns (representation and layout) of cells."""

    tasks: tuple[str, ...] = DEFAULT_TASKS
    reprs: tuple[str, ...] = DEFAULT_REPRS
    demos: int = 10  # demonstrations per sub-task
    layouts: tuple[str, ...] = ("ind", "ood")
    settings: Settings = field(default_factory=Settings)

    def __post_init__(self):
        check_fields(self, tasks=(TASK_GROUPS, "task"), reprs=(ALL_REPRESENTATIONS, "representation"),
                     layouts=(LAYOUTS, "layout"))
        check_counts(demos=self.demos)


def cells(config: Table1Config) -> list:
    """The cells ``run(config)`` evaluates (what ``afford bench paper`` plans with)."""
    return list(representation_cells(config.settings, config.demos, config.tasks, config.reprs,
                                      config.layouts).values())


def representation_cells(settings: Settings, demos: int, tasks, reprs, layouts) -> dict:
    """``{(task, repr, layout): Cell}`` of a rows-by-representations table."""
    from afford.bench.engine.cells import Cell

    opts = settings.cell_options()
    return {(t, r, lay): Cell(TASK_GROUPS[t][1], r, demos, lay, settings.episodes, **opts)
            for t in tasks for r in reprs for lay in layouts}


def run(config: Table1Config) -> Path:
    """Evaluate every cell of ``config`` (cached cells are reused) and write ``table1.md/.csv/.png``."""
    note = ("Paper numbers are the real-robot results of Rana et al. (CoRL 2025), Table 1, for the oriented "
            "affordance frame; the paper's end-effector and global numbers are in `afford.bench.table1.PAPER`. "
            "Baselines also receive the target object's position.")
    return representation_table(config.settings, config.demos, NAME,
                                "Table 1 in simulation: success rates (95% Wilson intervals)",
                                config.tasks, config.reprs, config.layouts, paper=PAPER["oriented"], note=note)


def representation_table(settings: Settings, demos: int, name: str, title: str, tasks, reprs, layouts,
                         paper: dict | None, note: str) -> Path:
    """Rows of tasks x columns of representation and layout, with per-layout bar plots."""
    from afford.bench.common import REPR_LABELS, bar_plot, check_output, rate
    from afford.bench.engine.results import ResultTable

    t0 = time.time()
    check_output(settings.out, settings.allow_dirty)
    cells = representation_cells(settings, demos, tasks, reprs, layouts)
    records = dict(zip(cells, settings.run_cells(list(cells.values())), strict=True))
    columns = ["Task", "Demos"] + [f"{REPR_LABELS[r]} {lay.upper()}" for r in reprs for lay in layouts]
    paper_columns = [c for c in dict.fromkeys(PAPER_LAYOUT[lay] for lay in layouts) if c]
    if paper:
        columns += [f"Paper ours {lay}" for lay in paper_columns]
    table = ResultTable(name, title, columns)
    for t in tasks:
        row = [TASK_GROUPS[t][0], demos] + [rate(records[(t, r, lay)]) for r in reprs for lay in layouts]
        if paper:
            row += [f"{paper[t][('IND', 'OOD').index(lay)]:.1f}%" if t in paper else "-" for lay in paper_columns]
        table.rows.append(row)
    table.notes.append(f"{note} Success is judged by the simulator's predicates; {settings.episodes} episodes "
                       "per cell, evaluation seeds shared by every representation.")
    out = Path(settings.out)
    for lay in layouts:
        png = out / f"{name}_{lay}.png"
        bar_plot(list(tasks), {REPR_LABELS[r]: [records[(t, r, lay)] for t in tasks] for r in reprs},
                 png, f"{title.split(':')[0]}, {lay.upper()} layouts")
        table.plots.append(png.name)
    return table.write(out, time.time() - t0, records.values(), allow_dirty=settings.allow_dirty)
