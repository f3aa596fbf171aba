"""``afford bench intra-category``: policies trained on one cup and one teapot,
evaluated on the unseen variants (paper: cup rearrangement 8/10 cups, utilise
teapot 3/3 teapots)."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

from afford.bench.common import LAYOUTS, Settings, check_counts, check_fields
from afford.errors import InputError
from afford.frames import ALL_REPRESENTATIONS

NAME = "intra-category"
HELP = "train on cup 0 / teapot 0, evaluate on every unseen cup and teapot variant"


@dataclass(frozen=True)
class IntraCategoryConfig:
    cups: tuple[int, ...] = tuple(range(1, 11))  # unseen cup variants evaluated
    teapots: tuple[int, ...] = (1, 2, 3)  # unseen teapot variants evaluated
    repr: str = "oriented"
    layout: str = "ind"
    demos: int = 10  # demonstrations per sub-task (of cup 0 and teapot 0)
    settings: Settings = field(default_factory=lambda: Settings(episodes=5))

    def __post_init__(self):
        from afford.sim.objects import CUP_VARIANTS, TEAPOT_VARIANTS

        check_fields(self, repr=(ALL_REPRESENTATIONS, "representation"), layout=(LAYOUTS, "layout"))
        for what, variants, count in (("cup", self.cups, CUP_VARIANTS), ("teapot", self.teapots, TEAPOT_VARIANTS)):
            if not variants or any(not 0 <= v < count for v in variants):
                raise InputError(f"{what} variants must be in 0..{count - 1}, got {variants}")
            object.__setattr__(self, what + "s", tuple(int(v) for v in variants))
        check_counts(demos=self.demos)


def objects_solved(tasks: list[str], records: list[dict]) -> dict[str, tuple[int, int]]:
    """Per task: (objects solved in at least half their episodes, objects), one record per object."""
    out: dict[str, list[int]] = {}
    for task, rec in zip(tasks, records, strict=True):
        counts = out.setdefault(task, [0, 0])
        counts[0] += rec["successes"] * 2 >= rec["episodes"]
        counts[1] += 1
    return {t: (s, n) for t, (s, n) in out.items()}


def _rows(config: IntraCategoryConfig) -> list[tuple]:
    """``(task, object kind, variant, Cell)`` per row."""
    from afford.bench.common import TASK_GROUPS
    from afford.bench.engine.cells import Cell

    settings = config.settings
    opts = settings.cell_options()
    rows = [("cup_rearrangement", "cup", c, Cell(TASK_GROUPS["cup_rearrangement"][1], config.repr, config.demos,
                                                 config.layout, settings.episodes, cup=c, **opts))
            for c in config.cups]
    rows += [("utilise_teapot", "teapot", j, Cell(TASK_GROUPS["utilise_teapot"][1], config.repr, config.demos,
                                                  config.layout, settings.episodes, teapot=j, **opts))
             for j in config.teapots]
    return rows


def cells(config: IntraCategoryConfig) -> list:
    """The cells ``run(config)`` evaluates (what ``afford bench paper`` plans with)."""
    return [r[3] for r in _rows(config)]


def run(config: IntraCategoryConfig) -> Path:
    from afford.bench.common import TASK_GROUPS, check_output, failure_counts, pooled, rate
    from afford.bench.engine.results import ResultTable

    t0 = time.time()
    settings = config.settings
    check_output(settings.out, settings.allow_dirty)
    rows = _rows(config)
    records = settings.run_cells([r[3] for r in rows])
    table = ResultTable(NAME.replace("-", "_"), "Intra-category generalisation (trained on cup 0 and teapot 0)",
                        ["Task", "Object", "Success", "Failures (first failed sub-task)"])
    for (task, kind, k, _), rec in zip(rows, records, strict=True):
        fails = failure_counts(rec, by_subtask=True)
        table.rows.append([TASK_GROUPS[task][0], f"{kind} {k}", rate(rec),
                           ", ".join(f"{why} {n}" for why, n in sorted(fails.items())) or "-"])
    for task, kind in dict.fromkeys((r[0], r[1]) for r in rows):
        # every unseen object's episodes together: the count the README reports
        mine = [rec for row, rec in zip(rows, records, strict=True) if row[0] == task]
        table.rows.append([TASK_GROUPS[task][0], f"all unseen {kind}s", rate(pooled(mine)), "-"])
    for task, (solved, total) in objects_solved([r[0] for r in rows], records).items():
        paper = "8/10" if task == "cup_rearrangement" else "3/3"
        table.notes.append(f"{TASK_GROUPS[task][0]}: {solved}/{total} unseen objects solved in at least "
                           f"half their episodes (paper, one trial each: {paper}).")
    table.notes.append("Failures name the first sub-task that did not succeed and the simulator's outcome; "
                       "'succeeded but never switched' means that sub-task's predicate held but its progress "
                       "never passed the switch before the time limit.")
    table.notes.append("Affordance poses are the simulator's ground truth (no perception in the loop).")
    return table.write(Path(settings.out), time.time() - t0, records, allow_dirty=settings.allow_dirty)
