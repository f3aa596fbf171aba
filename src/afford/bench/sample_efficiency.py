"""``afford bench sample-efficiency``: success versus number of demonstrations.

Cup rearrangement (T1+T2) with the oriented and the non-oriented affordance
frame trained on 10, 20, 30 and 50 demonstrations per sub-task (paper Fig.
"Additional Comparisons" b). Every count trains on the first N episodes of one
recording, so the data sets are nested.
"""

from __future__ import annotations

import time
from pathlib import Path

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
    p.add_argument("--layout", default="ood", choices=["ind", "ood"], help="evaluation layout (default ood)")
    add_common_arguments(p)


def run(args) -> int:
    from afford.bench.common import (
        REPR_LABELS,
        TASK_GROUPS,
        cell_options,
        rate,
        rate_interval,
        split_list,
    )
    from afford.bench.experiments import Cell, run_cells
    from afford.bench.results import ResultTable
    from afford.frames import ALL_REPRESENTATIONS

    t0 = time.time()
    counts = [int(n) for n in split_list(args.demos, what="demo count")]
    reprs = split_list(args.reprs, ALL_REPRESENTATIONS, "representation")
    tasks = TASK_GROUPS[split_list(args.task, TASK_GROUPS, "task")[0]][1]
    opts = cell_options(args)
    cells = {(r, n): Cell(tasks, r, n, args.layout, args.episodes, **opts) for r in reprs for n in counts}
    records = dict(zip(cells, run_cells(args.cache, list(cells.values()), args.workers), strict=True))
    table = ResultTable(NAME.replace("-", "_"), f"Sample efficiency: {args.task} ({args.layout}) vs demonstrations",
                        ["Demos"] + [REPR_LABELS[r] for r in reprs])
    for n in counts:
        table.rows.append([n] + [rate(records[(r, n)]) for r in reprs])
    table.notes.append(PAPER_NOTE)
    out = Path(args.out)
    png = out / "sample_efficiency.png"
    _plot(counts, {REPR_LABELS[r]: [rate_interval(records[(r, n)]) for n in counts] for r in reprs}, png,
          f"{args.task}, {args.layout}")
    table.plots.append(png.name)
    print(table.write(out, time.time() - t0).read_text())
    return 0


def _plot(counts, series, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(4.5, 3.2))
    for label, vals in series.items():
        mean = [v[0] for v in vals]
        ax.errorbar(counts, mean, yerr=[[v[0] - v[1] for v in vals], [v[2] - v[0] for v in vals]],
                    marker="o", capsize=3, label=label)
    ax.set_xlabel("demonstrations per sub-task")
    ax.set_ylabel("success rate")
    ax.set_ylim(0, 1.05)
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
