"""``afford bench sample-efficiency``: success versus number of demonstrations.

Cup rearrangement (T1+T2) with the oriented and the non-oriented affordance
frame trained on 10, 20, 30 and 50 demonstrations per sub-task (paper Fig.
"Additional Comparisons" b). Every count trains on the first N episodes of one
recording, so the data sets are nested.

By default every policy gets the same number of optimiser steps (``--budget
steps``): the smallest count trains for the preset's epochs and a count k times
larger for 1/k of them, so the sweep compares data, not compute, and its cost
stays at one policy per point. ``--budget epochs`` keeps the preset's epochs for
every count (the paper's setting), at k times the training time. Each sub-task's
epochs are its own (T1 trains ``cpu``'s 120 where ``fast``'s 90 train T2, T4 twice its
preset's), so a larger count trains a share of each (``Cell.epochs_share``); epochs
named (``--epochs``) are every sub-task's, as before.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

from afford.bench.common import LAYOUTS, TASK_GROUPS, Settings, check_counts, check_fields
from afford.errors import InputError
from afford.frames import ALL_REPRESENTATIONS

NAME = "sample-efficiency"
HELP = "success vs number of demonstrations, oriented vs non-oriented frame (cup rearrangement)"
PAPER_NOTE = (
    "Paper (real robot, Fig. 'Additional Comparisons' b): the non-oriented frame nearly halves success "
    "at 10 demos and stays below 80% at 50; the oriented frame reaches 100% with 30 demos."
)
BUDGETS = ("steps", "epochs")


@dataclass(frozen=True)
class SampleEfficiencyConfig:
    demos: tuple[int, ...] = (10, 20, 30, 50)  # demonstration counts (sorted, each once)
    reprs: tuple[str, ...] = ("oriented", "affordance")
    task: str = "cup_rearrangement"  # the row (a task group)
    layouts: tuple[str, ...] = ("ind", "ood")
    budget: str = "steps"  # steps: the same optimiser steps for every count; epochs: the preset's epochs
    settings: Settings = field(default_factory=Settings)

    def __post_init__(self):
        check_fields(self, reprs=(ALL_REPRESENTATIONS, "representation"), task=(TASK_GROUPS, "task"),
                     layouts=(LAYOUTS, "layout"))
        if self.budget not in BUDGETS:
            raise InputError(f"unknown budget {self.budget!r}; choose from {BUDGETS}")
        counts = tuple(sorted({int(n) for n in self.demos}))
        check_counts(demos=counts)
        object.__setattr__(self, "demos", counts)


def _cells(config: SampleEfficiencyConfig) -> tuple[dict, dict]:
    """``{(repr, demos, layout): Cell}``."""
    from afford.bench.engine.cells import Cell

    settings, counts = config.settings, config.demos
    opts = settings.cell_options()
    budget = dict.fromkeys(counts, {})
    if config.budget == "steps" and opts["epochs"]:
        budget = {n: {"epochs": e} for n, e in equal_step_epochs(counts, opts["epochs"], opts["epochs"]).items()}
    elif config.budget == "steps":  # a share of each sub-task's own epochs, none at the smallest count
        budget = {n: {"epochs_share": min(counts) / n} if n != min(counts) else {} for n in counts}
    tasks = TASK_GROUPS[config.task][1]
    return {(r, n, lay): Cell(tasks, r, n, lay, settings.episodes, **{**opts, **budget[n]})
            for r in config.reprs for n in counts for lay in config.layouts}


def cells(config: SampleEfficiencyConfig) -> list:
    """The cells ``run(config)`` evaluates (what ``afford bench paper`` plans with)."""
    return list(_cells(config).values())


def run(config: SampleEfficiencyConfig) -> Path:
    from afford.bench.common import REPR_LABELS, check_output, rate, rate_interval
    from afford.bench.engine.results import ResultTable

    t0 = time.time()
    settings, counts, reprs, layouts = config.settings, config.demos, config.reprs, config.layouts
    check_output(settings.out, settings.allow_dirty)
    cells = _cells(config)
    records = dict(zip(cells, settings.run_cells(list(cells.values())), strict=True))
    table = ResultTable(NAME.replace("-", "_"), f"Sample efficiency: {config.task} vs demonstrations",
                        ["Demos", "Epochs"] + [f"{REPR_LABELS[r]} ({lay})" for r in reprs for lay in layouts])
    for n in counts:
        table.rows.append([n, cells[(reprs[0], n, layouts[0])].epochs_shown()]
                          + [rate(records[(r, n, lay)]) for r in reprs for lay in layouts])
    table.notes.append(f"Training budget: {BUDGET_NOTES[config.budget]}")
    table.notes.append(PAPER_NOTE)
    out = Path(settings.out)
    for lay in layouts:
        png = out / f"sample_efficiency_{lay}.png"
        _plot(counts, {REPR_LABELS[r]: [rate_interval(records[(r, n, lay)]) for n in counts] for r in reprs},
              png, f"{config.task}, {lay}")
        table.plots.append(png.name)
    return table.write(out, time.time() - t0, records.values(), allow_dirty=settings.allow_dirty)


BUDGET_NOTES = {
    "steps": "the same number of optimiser steps for every count (the smallest count trains each "
             "sub-task's own epochs, a count k times larger 1/k of them).",
    "epochs": "the preset's epochs for every count, so larger counts train for proportionally longer.",
}


def equal_step_epochs(counts: list[int], epochs: int | None, preset_epochs: int) -> dict[int, int | None]:
    """Epochs per count giving every count about the smallest count's optimiser steps.

    The smallest count keeps ``epochs`` (``None``: the preset's, so its cached policy
    is shared with the other benches); a count k times larger trains 1/k of them.
    """
    smallest = min(counts)
    base = epochs or preset_epochs
    return {n: epochs if n == smallest else max(1, round(base * smallest / n)) for n in counts}


def _plot(counts, series, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from afford.bench.common import save_rate_figure

    fig, ax = plt.subplots(figsize=(4.5, 3.2))
    for label, vals in series.items():
        mean = [v[0] for v in vals]
        ax.errorbar(counts, mean, yerr=[[v[0] - v[1] for v in vals], [v[2] - v[0] for v in vals]],
                    marker="o", capsize=3, label=label)
    save_rate_figure(fig, ax, path, title, "demonstrations per sub-task")
