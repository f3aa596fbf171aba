"""``afford bench seeds``: how much success depends on the training seed.

Every sub-policy of the chosen rows is trained again with other seeds (initial
weights, batch order, noisy copies of the windows) on the same demonstrations and
evaluated on the same evaluation seeds. A cell's Wilson interval covers only the
episodes' chance; the spread across training seeds is the other half of the
story, and one training seed per cell (every other bench) hides it. Seed 0 is
the policy every other bench trains, so its cells are shared with Table 1.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

from afford.bench.common import LAYOUTS, TASK_GROUPS, Settings, check_counts, check_fields
from afford.errors import InputError
from afford.frames import ALL_REPRESENTATIONS

NAME = "seeds"
HELP = "success over training seeds: the base tasks' sub-policies retrained with several seeds in one frame"
DEFAULT_TASKS = ("T1", "T2", "T3", "T4", "T5", "T6", "T7")


@dataclass(frozen=True)
class SeedsConfig:
    tasks: tuple[str, ...] = DEFAULT_TASKS
    repr: str = "oriented"
    seeds: tuple[int, ...] = (0, 1, 2)  # training seeds; 0 is the policy every other bench trains
    demos: int = 10  # demonstrations per sub-task
    layouts: tuple[str, ...] = ("ind", "ood")
    settings: Settings = field(default_factory=Settings)

    def __post_init__(self):
        check_fields(self, tasks=(TASK_GROUPS, "task"), repr=(ALL_REPRESENTATIONS, "representation"),
                     layouts=(LAYOUTS, "layout"))
        seeds = tuple(dict.fromkeys(int(s) for s in self.seeds))
        if not seeds or min(seeds) < 0:
            raise InputError(f"training seeds are whole numbers >= 0, got {self.seeds}")
        object.__setattr__(self, "seeds", seeds)
        check_counts(demos=self.demos)


def _cells(config: SeedsConfig) -> dict:
    from afford.bench.engine.cells import Cell

    settings, opts = config.settings, config.settings.cell_options()
    return {(t, s, lay): Cell(TASK_GROUPS[t][1], config.repr, config.demos, lay, settings.episodes,
                              **{**opts, "train_seed": s})
            for t in config.tasks for s in config.seeds for lay in config.layouts}


def cells(config: SeedsConfig) -> list:
    """The cells ``run(config)`` evaluates (what ``afford bench paper`` plans with)."""
    return list(_cells(config).values())


def run(config: SeedsConfig) -> Path:
    from afford.bench.common import REPR_LABELS, bar_plot, check_output, pooled, rate
    from afford.bench.engine.results import ResultTable

    t0 = time.time()
    settings, tasks, seeds, layouts, representation = (config.settings, config.tasks, config.seeds,
                                                       config.layouts, config.repr)
    check_output(settings.out, settings.allow_dirty)
    cells = _cells(config)
    records = dict(zip(cells, settings.run_cells(list(cells.values())), strict=True))
    table = ResultTable(NAME, f"Training seeds: {REPR_LABELS[representation]}, success per training seed",
                        ["Task"] + [f"seed {s} {lay.upper()}" for s in seeds for lay in layouts]
                        + [f"all seeds {lay.upper()}" for lay in layouts]
                        + [f"seed range {lay.upper()}" for lay in layouts])
    rows = [(TASK_GROUPS[t][0], [t]) for t in tasks]
    if len(tasks) > 1:
        rows.append(("pooled over the rows", tasks))
    for label, group in rows:
        per_seed = {(s, lay): pooled([records[(t, s, lay)] for t in group]) for s in seeds for lay in layouts}
        table.rows.append([label] + [rate(per_seed[(s, lay)]) for s in seeds for lay in layouts]
                          + [rate(pooled([per_seed[(s, lay)] for s in seeds])) for lay in layouts]
                          + [seed_range([per_seed[(s, lay)] for s in seeds]) for lay in layouts])
    table.notes.append(
        f"{config.demos} demonstrations a sub-task, the same recording and the same {settings.episodes} evaluation "
        "seeds for every training seed; a composite row retrains all its sub-policies with the seed. "
        "'all seeds' pools the seeds' episodes; 'seed range' is the lowest and highest per-seed rate: "
        "when it is wider than a per-seed Wilson interval, the training seed matters more than the episodes' chance.")
    out = Path(settings.out)
    for lay in layouts:
        png = out / f"{NAME}_{lay}.png"
        bar_plot([TASK_GROUPS[t][0] for t in tasks],
                 {f"training seed {s}": [records[(t, s, lay)] for t in tasks] for s in seeds},
                 png, f"{REPR_LABELS[representation]} per training seed, {lay.upper()} layouts")
        table.plots.append(png.name)
    return table.write(out, time.time() - t0, records.values(), allow_dirty=settings.allow_dirty)


def seed_range(records: list[dict]) -> str:
    rates = [100.0 * r["successes"] / r["episodes"] for r in records]
    return f"{min(rates):.0f}-{max(rates):.0f}%"
