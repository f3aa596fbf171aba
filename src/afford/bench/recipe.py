"""``afford bench recipe``: success against training minutes, to choose the ``cpu`` recipe.

Each sub-task (``--tasks``) is trained around the ``cpu`` preset, one factor at a
time: step budgets (``--budgets``, epochs), U-Net widths (``--widths``), the
observation history (``--obs-horizons``, 2 vs 3), the executed steps per chunk
(``--executes``, 8 vs 14) and the normaliser's position margin (``--margins``);
every variant is evaluated on the same seeds. The table
gives each variant's training wall time (``train_seconds`` of its checkpoint: with
``--workers`` > 1 policies train side by side, one core each) and success per
layout; the plot puts success against training minutes. The note names, per
sub-task, the cheapest variant whose pooled success reaches the lower 95% Wilson
bound of the best one: the candidate for the ``cpu`` preset.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

from afford.errors import InputError

NAME = "recipe"
HELP = "training recipe: success vs training minutes over step budgets, widths, history and executed steps"


def add_arguments(p) -> None:
    from afford.bench.common import add_common_arguments

    p.add_argument("--tasks", default="T1", help="sub-tasks, comma-separated (default T1)")
    p.add_argument("--repr", default="oriented", help="representation (default oriented)")
    p.add_argument("--demos", type=int, default=10, help="demonstrations per sub-task (default 10)")
    p.add_argument("--layouts", default="ind,ood", help="evaluation layouts (default ind,ood)")
    p.add_argument("--budgets", default="25,50,100,200", help="training epochs to try (default 25,50,100,200)")
    p.add_argument("--widths", default="32x64,64x128,128x256",
                   help="U-Net widths to try, levels joined by x (default 32x64,64x128,128x256)")
    p.add_argument("--obs-horizons", default="2,3", help="observation histories to try (default 2,3)")
    p.add_argument("--executes", default="8,14", help="executed steps per 16-step chunk to try (default 8,14)")
    p.add_argument("--margins", default="0.2,0.5",
                   help="normaliser position margins to try, share of the span per side (default 0.2,0.5)")
    add_common_arguments(p)


@dataclass(frozen=True)
class Variant:
    label: str
    epochs: int | None = None  # None: the preset's
    overrides: tuple = ()  # TrainConfig fields, "data.<field>" for the data recipe


def variants(preset: str, budgets, widths, obs_horizons, executes, margins=()) -> list[Variant]:
    """The preset, then one factor changed at a time; a value equal to the preset's is the preset."""
    from afford.data.recipe import DataRecipe
    from afford.policy import get_preset

    base, data = get_preset(preset), DataRecipe()
    out = [Variant(f"{preset} preset")]
    out += [Variant(f"{e} epochs", epochs=e) for e in budgets if e != base.epochs]
    out += [Variant(f"widths {'x'.join(map(str, w))}", overrides=(("down_dims", tuple(w)),))
            for w in widths if tuple(w) != base.down_dims]
    out += [Variant(f"obs history {h}", overrides=(("data.obs_horizon", h),))
            for h in obs_horizons if h != data.obs_horizon]
    out += [Variant(f"execute {k}", overrides=(("data.action_execute", k),))
            for k in executes if k != data.action_execute]
    out += [Variant(f"margin {m:g}", overrides=(("data.position_margin", float(m)),))
            for m in margins if float(m) != data.position_margin]
    return out


def cheapest_at_plateau(rows: list[dict]) -> dict:
    """The row with the least training time whose pooled success reaches the lower 95% Wilson
    bound of the best row's (``rows``: dicts with ``successes``, ``episodes``, ``train_s``)."""
    from afford.bench.stats import wilson_interval

    best = max(rows, key=lambda r: (r["successes"] / r["episodes"], -r["train_s"]))
    floor = wilson_interval(best["successes"], best["episodes"])[0]
    ok = [r for r in rows if r["successes"] / r["episodes"] >= floor]
    return min(ok, key=lambda r: r["train_s"])


def _numbers(value: str, what: str, cast=int):
    """A comma-separated list of whole numbers >= 1 (``cast=int``) or numbers >= 0 (``float``)."""
    from afford.bench.common import split_list

    kind, floor, bound = ("whole numbers", 1, "at least 1") if cast is int else ("numbers", 0, ">= 0")
    try:
        out = [cast(v) for v in split_list(value, what=what)]
    except ValueError as exc:
        raise InputError(f"{what} wants {kind} separated by commas (got {value!r})") from exc
    if min(out) < floor:
        raise InputError(f"{what} must be {bound} (got {value!r})")
    return out


def _widths(value: str) -> list[tuple[int, ...]]:
    from afford.bench.common import split_list

    try:
        out = [tuple(int(d) for d in w.split("x")) for w in split_list(value, what="width")]
    except ValueError as exc:
        raise InputError(f"--widths wants levels joined by x, e.g. 64x128 (got {value!r})") from exc
    if any(d < 1 for w in out for d in w):
        raise InputError(f"--widths must be positive (got {value!r})")
    return out


def _train_seconds(cache, recipe) -> float:
    cfg = json.loads((Path(cache) / "policies" / recipe.name / "checkpoint" / "config.json").read_text())
    return float(cfg.get("train_seconds") or float("nan"))


def run(args) -> int:
    from afford.bench.common import LAYOUTS, TASK_GROUPS, cell_options, pooled, rate, split_list
    from afford.bench.experiments import Cell, run_cells
    from afford.bench.results import ResultTable
    from afford.frames import ALL_REPRESENTATIONS

    t0 = time.time()
    tasks = split_list(args.tasks, [t for t in TASK_GROUPS if len(TASK_GROUPS[t][1]) == 1], "sub-task")
    rep = split_list(args.repr, ALL_REPRESENTATIONS, "representation")[0]
    layouts = split_list(args.layouts, LAYOUTS, "layout")
    opts = cell_options(args)
    found = variants(args.preset, _numbers(args.budgets, "--budgets"), _widths(args.widths),
                     _numbers(args.obs_horizons, "--obs-horizons"), _numbers(args.executes, "--executes"),
                     _numbers(args.margins, "--margins", float))
    cells = {}
    for task in tasks:
        for v in found:
            # A variant's fields win over the common ones (--tiny's small networks, --epochs).
            merged = dict(opts["overrides"] if "overrides" in opts else ())
            merged.update(dict(v.overrides))
            cell_opts = {**opts, "overrides": tuple(merged.items()),
                         "epochs": v.epochs if v.epochs is not None else opts["epochs"]}
            for lay in layouts:
                cells[(task, v.label, lay)] = Cell((task,), rep, args.demos, lay, args.episodes, **cell_opts)
    records = dict(zip(cells, run_cells(args.cache, list(cells.values()), args.workers), strict=True))

    table = ResultTable(NAME, f"Training recipe: success vs training time ({rep}, {args.demos} demos)",
                        ["Sub-task", "Variant", "Train min"] + [f"Success ({lay})" for lay in layouts])
    summary: dict[str, list[dict]] = {}
    for task in tasks:
        for v in found:
            cell = cells[(task, v.label, layouts[0])]
            seconds = _train_seconds(args.cache, cell.recipes()[task])
            recs = [records[(task, v.label, lay)] for lay in layouts]
            table.rows.append([task, v.label, f"{seconds / 60:.1f}"] + [rate(r) for r in recs])
            summary.setdefault(task, []).append({
                "variant": v.label, "train_s": seconds,
                **pooled(recs),
                "by_layout": {lay: r for lay, r in zip(layouts, recs, strict=True)}})
    for task, rows in summary.items():
        pick = cheapest_at_plateau(rows)
        table.notes.append(f"{task}: cheapest variant at the plateau (pooled success at or above the best's lower "
                           f"95% bound): {pick['variant']}, {pick['train_s'] / 60:.1f} min, "
                           f"{pick['successes']}/{pick['episodes']}.")
    table.notes.append("One factor changed at a time around the preset; train minutes are wall time of the "
                       "training itself, with the policies of a call training side by side, one core each.")
    out = Path(args.out)
    for lay in layouts:
        png = out / f"recipe_{lay}.png"
        _plot(summary, lay, png, f"{rep}, {lay}")
        table.plots.append(png.name)
    print(table.write(out, time.time() - t0, records.values()).read_text())
    return 0


def _plot(summary: dict, layout: str, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from afford.bench.common import rate_interval, save_rate_figure

    fig, ax = plt.subplots(figsize=(5.5, 3.6))
    for task, rows in summary.items():
        x = [r["train_s"] / 60 for r in rows]
        vals = [rate_interval(r["by_layout"][layout]) for r in rows]
        mean = [v[0] for v in vals]
        ax.errorbar(x, mean, yerr=[[v[0] - v[1] for v in vals], [v[2] - v[0] for v in vals]],
                    fmt="o", capsize=3, label=task)
        for xi, yi, r in zip(x, mean, rows, strict=True):
            ax.annotate(r["variant"], (xi, yi), fontsize=6, xytext=(3, 3), textcoords="offset points")
    save_rate_figure(fig, ax, path, title, "training wall time (min)")
