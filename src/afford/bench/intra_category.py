"""``afford bench intra-category``: policies trained on one cup and one teapot,
evaluated on the unseen variants (paper: cup rearrangement 8/10 cups, utilise
teapot 3/3 teapots)."""

from __future__ import annotations

import time
from pathlib import Path

from afford.errors import InputError

NAME = "intra-category"
HELP = "train on cup 0 / teapot 0, evaluate on every unseen cup and teapot variant"


def add_arguments(p) -> None:
    from afford.bench.common import LAYOUTS, add_common_arguments

    p.add_argument("--cups", default="1-10", help="unseen cup variants, a range or list (default 1-10)")
    p.add_argument("--teapots", default="1-3", help="unseen teapot variants (default 1-3)")
    p.add_argument("--repr", default="oriented", help="representation (default oriented)")
    p.add_argument("--layout", default="ind", choices=LAYOUTS, help="layout (default ind)")
    p.add_argument("--demos", type=int, default=10, help="demonstrations per sub-task (default 10)")
    add_common_arguments(p, episodes=5)


def parse_variants(text: str, count: int, what: str) -> list[int]:
    out = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        lo, _, hi = part.partition("-")
        try:
            rng = range(int(lo), int(hi or lo) + 1)
        except ValueError as exc:
            raise InputError(f"bad {what} variant list {text!r}") from exc
        out += list(rng)
    bad = [v for v in out if not 0 <= v < count]
    if bad or not out:
        raise InputError(f"{what} variants must be in 0..{count - 1}, got {text!r}")
    return out


def objects_solved(tasks: list[str], records: list[dict]) -> dict[str, tuple[int, int]]:
    """Per task: (objects solved in at least half their episodes, objects), one record per object."""
    out: dict[str, list[int]] = {}
    for task, rec in zip(tasks, records, strict=True):
        counts = out.setdefault(task, [0, 0])
        counts[0] += rec["successes"] * 2 >= rec["episodes"]
        counts[1] += 1
    return {t: (s, n) for t, (s, n) in out.items()}


def run(args) -> int:
    from afford.bench.common import TASK_GROUPS, cell_options, check_output, failure_counts, rate
    from afford.bench.engine.cells import Cell, run_cells
    from afford.bench.engine.results import ResultTable
    from afford.sim import CUP_VARIANTS, TEAPOT_VARIANTS

    t0 = time.time()
    cups = parse_variants(args.cups, CUP_VARIANTS, "cup")
    teapots = parse_variants(args.teapots, TEAPOT_VARIANTS, "teapot")
    check_output(args)  # after the arguments: a bad one is the first thing to hear of
    opts = cell_options(args)
    rows = [("cup_rearrangement", "cup", c, Cell(TASK_GROUPS["cup_rearrangement"][1], args.repr, args.demos,
                                                 args.layout, args.episodes, cup=c, **opts)) for c in cups]
    rows += [("utilise_teapot", "teapot", j, Cell(TASK_GROUPS["utilise_teapot"][1], args.repr, args.demos,
                                                  args.layout, args.episodes, teapot=j, **opts)) for j in teapots]
    records = run_cells(args.cache, [r[3] for r in rows], args.workers, reuse_stale=args.reuse_stale)
    table = ResultTable(NAME.replace("-", "_"), "Intra-category generalisation (trained on cup 0 and teapot 0)",
                        ["Task", "Object", "Success", "Failures (first failed sub-task)"])
    for (task, kind, k, _), rec in zip(rows, records, strict=True):
        fails = failure_counts(rec, by_subtask=True)
        table.rows.append([TASK_GROUPS[task][0], f"{kind} {k}", rate(rec),
                           ", ".join(f"{why} {n}" for why, n in sorted(fails.items())) or "-"])
    for task, (solved, total) in objects_solved([r[0] for r in rows], records).items():
        paper = "8/10" if task == "cup_rearrangement" else "3/3"
        table.notes.append(f"{TASK_GROUPS[task][0]}: {solved}/{total} unseen objects solved in at least "
                           f"half their episodes (paper, one trial each: {paper}).")
    table.notes.append("Failures name the first sub-task that did not succeed and the simulator's outcome; "
                       "'succeeded but never switched' means that sub-task's predicate held but its progress "
                       "never passed the switch before the time limit.")
    table.notes.append("Affordance poses are the simulator's ground truth (no perception in the loop).")
    print(table.write(Path(args.out), time.time() - t0, records, allow_dirty=args.allow_dirty).read_text())
    return 0
