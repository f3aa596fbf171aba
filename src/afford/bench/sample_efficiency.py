"""``afford bench sample-efficiency``: success versus number of demonstrations.

Cup rearrangement (T1+T2) with the oriented and the non-oriented affordance
frame trained on 10, 20, 30 and 50 demonstrations per sub-task (paper Fig.
"Additional Comparisons" b). Every count trains on the first N episodes of one
recording, so the data sets are nested.

By default every policy gets the same number of optimiser steps (``--budget
steps``): the smallest count trains for the preset's epochs and a count k times
larger for 1/k of them, so the sweep compares data, not compute, and its cost
stays at one policy per point. ``--budget epochs`` keeps the preset's epochs for
every count (the paper's setting), at k times the training time.
"""

from __future__ import annotations

import time
from pathlib import Path

from afford.errors import InputError

NAME = "sample-efficiency"
HELP = "success vs number of demonstrations, oriented vs non-oriented frame (cup rearrangement)"
PAPER_NOTE = (
    "Paper (real robot, Fig. 'Additional Comparisons' b): the non-oriented frame nearly halves success "
    "at 10 demos and stays below 80% at 50; the oriented frame reaches 100% with 30 demos."
)


def add_arguments(p) -> None:
    from afford.bench.common import add_common_arguments

    p.add_argument("--demos", default="10,20,30,50", help="demonstration counts (default 10,20,30,50)")
    p.add_argument("--reprs", default="oriented,affordance", help="representations (default oriented,affordance)")
    p.add_argument("--task", default="cup_rearrangement", help="task row (default cup_rearrangement)")
    p.add_argument("--layouts", default="ind,ood", help="evaluation layouts (default ind,ood)")
    p.add_argument("--budget", choices=("steps", "epochs"), default="steps",
                   help="steps: every count trains for the same number of optimiser steps (default); "
                        "epochs: every count trains for the preset's epochs")
    add_common_arguments(p)


def run(args) -> int:
    from afford.bench.common import (
        LAYOUTS,
        REPR_LABELS,
        TASK_GROUPS,
        cell_options,
        check_output,
        rate,
        rate_interval,
        split_list,
    )
    from afford.bench.engine.cells import Cell, run_cells
    from afford.bench.engine.results import ResultTable
    from afford.frames import ALL_REPRESENTATIONS
    from afford.policy import get_preset

    t0 = time.time()
    counts = demo_counts(args.demos)
    reprs = split_list(args.reprs, ALL_REPRESENTATIONS, "representation")
    layouts = split_list(args.layouts, LAYOUTS, "layout")
    tasks = TASK_GROUPS[split_list(args.task, TASK_GROUPS, "task")[0]][1]
    check_output(args)  # after the arguments: a bad one is the first thing to hear of
    opts = cell_options(args)
    preset_epochs = get_preset(args.preset).epochs
    if args.budget == "steps":
        epochs = equal_step_epochs(counts, opts["epochs"], preset_epochs)
    else:
        epochs = dict.fromkeys(counts, opts["epochs"])
    cells = {(r, n, lay): Cell(tasks, r, n, lay, args.episodes, **{**opts, "epochs": epochs[n]})
             for r in reprs for n in counts for lay in layouts}
    records = dict(zip(cells, run_cells(args.cache, list(cells.values()), args.workers,
                                        reuse_stale=args.reuse_stale), strict=True))
    table = ResultTable(NAME.replace("-", "_"), f"Sample efficiency: {args.task} vs demonstrations",
                        ["Demos", "Epochs"] + [f"{REPR_LABELS[r]} ({lay})" for r in reprs for lay in layouts])
    for n in counts:
        table.rows.append([n, epochs[n] or preset_epochs]
                          + [rate(records[(r, n, lay)]) for r in reprs for lay in layouts])
    table.notes.append(f"Training budget: {BUDGET_NOTES[args.budget]}")
    table.notes.append(PAPER_NOTE)
    out = Path(args.out)
    for lay in layouts:
        png = out / f"sample_efficiency_{lay}.png"
        _plot(counts, {REPR_LABELS[r]: [rate_interval(records[(r, n, lay)]) for n in counts] for r in reprs},
              png, f"{args.task}, {lay}")
        table.plots.append(png.name)
    print(table.write(out, time.time() - t0, records.values(), allow_dirty=args.allow_dirty).read_text())
    return 0


BUDGET_NOTES = {
    "steps": "the same number of optimiser steps for every count (the smallest count trains for the "
             "preset's epochs, a count k times larger for 1/k of them).",
    "epochs": "the preset's epochs for every count, so larger counts train for proportionally longer.",
}


def demo_counts(value: str) -> list[int]:
    from afford.bench.common import split_list

    try:
        counts = sorted({int(n) for n in split_list(value, what="demo count")})
    except ValueError as exc:
        raise InputError(f"--demos wants whole numbers like 10,20,30,50 (got {value!r})") from exc
    if counts[0] < 1:
        raise InputError(f"--demos counts must be at least 1 (got {value!r})")
    return counts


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
