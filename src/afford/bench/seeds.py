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
from pathlib import Path

from afford.errors import InputError

NAME = "seeds"
HELP = "success over training seeds: the base tasks' sub-policies retrained with several seeds in one frame"
DEFAULT_TASKS = "T1,T2,T3,T4,T5,T6,T7"


def add_arguments(p) -> None:
    from afford.bench.common import add_common_arguments

    p.add_argument("--tasks", default=DEFAULT_TASKS, help=f"rows (default {DEFAULT_TASKS})")
    p.add_argument("--repr", default="oriented", help="representation (default oriented)")
    p.add_argument("--seeds", default="0,1,2",
                   help="training seeds (default 0,1,2; seed 0 is the policy every other bench trains)")
    p.add_argument("--demos", type=int, default=10, help="demonstrations per sub-task (default 10)")
    p.add_argument("--layouts", default="ind,ood", help="layouts (default ind,ood)")
    add_common_arguments(p)


def run(args) -> int:
    from afford.bench.common import (
        LAYOUTS,
        REPR_LABELS,
        TASK_GROUPS,
        bar_plot,
        cell_options,
        check_output,
        pooled,
        rate,
        split_list,
    )
    from afford.bench.engine.cells import Cell, run_cells
    from afford.bench.engine.results import ResultTable
    from afford.frames import ALL_REPRESENTATIONS

    t0 = time.time()
    tasks = split_list(args.tasks, TASK_GROUPS, "task")
    representation, *more = split_list(args.repr, ALL_REPRESENTATIONS, "representation")
    if more:
        raise InputError(f"--repr takes one representation (got {args.repr!r}); run the bench once for each")
    seeds = training_seeds(args.seeds)
    layouts = split_list(args.layouts, LAYOUTS, "layout")
    check_output(args)  # after the arguments: a bad one is the first thing to hear of
    opts = cell_options(args)
    cells = {(t, s, lay): Cell(TASK_GROUPS[t][1], representation, args.demos, lay, args.episodes,
                               train_seed=s, **opts)
             for t in tasks for s in seeds for lay in layouts}
    records = dict(zip(cells, run_cells(args.cache, list(cells.values()), args.workers,
                                        reuse_stale=args.reuse_stale), strict=True))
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
        f"{args.demos} demonstrations a sub-task, the same recording and the same {args.episodes} evaluation "
        "seeds for every training seed; a composite row retrains all its sub-policies with the seed. "
        "'all seeds' pools the seeds' episodes; 'seed range' is the lowest and highest per-seed rate: "
        "when it is wider than a per-seed Wilson interval, the training seed matters more than the episodes' chance.")
    out = Path(args.out)
    for lay in layouts:
        png = out / f"{NAME}_{lay}.png"
        bar_plot([TASK_GROUPS[t][0] for t in tasks],
                 {f"training seed {s}": [records[(t, s, lay)] for t in tasks] for s in seeds},
                 png, f"{REPR_LABELS[representation]} per training seed, {lay.upper()} layouts")
        table.plots.append(png.name)
    print(table.write(out, time.time() - t0, records.values(), allow_dirty=args.allow_dirty).read_text())
    return 0


def training_seeds(value: str) -> list[int]:
    from afford.bench.common import split_list

    try:
        seeds = list(dict.fromkeys(int(s) for s in split_list(value, what="training seed")))
    except ValueError as exc:
        raise InputError(f"--seeds wants whole numbers like 0,1,2 (got {value!r})") from exc
    if min(seeds) < 0:
        raise InputError(f"--seeds must be 0 or more (got {value!r})")
    return seeds


def seed_range(records: list[dict]) -> str:
    rates = [100.0 * r["successes"] / r["episodes"] for r in records]
    return f"{min(rates):.0f}-{max(rates):.0f}%"
