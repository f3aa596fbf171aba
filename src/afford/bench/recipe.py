"""``afford bench recipe``: success against training minutes, old recipe and new side by side.

Each sub-task (``--tasks``) is trained with every preset of ``--presets`` (default: the
``fast`` recipe, a U-Net at half the widths predicting the clean chunk, and the ``cpu``
U-Net it replaced) at every step budget of ``--budgets`` (epochs), so that a reader sees
where each recipe's success levels off and what reaching it costs. Around the first preset, one factor at a time can be changed as
well: U-Net widths (``--widths``), the observation history (``--obs-horizons``), the
executed steps per chunk (``--executes``) and the normaliser's position margin
(``--margins``). Every variant is evaluated on the same seeds. The table gives each
variant's training wall time (``train_seconds`` of its checkpoint: with ``--workers`` > 1
policies train side by side, one core each), its optimiser steps and their arithmetic
(steps x the convolution and matmul GFLOP of one training step, forward and backward),
and success per layout; the plot puts success against training minutes, a line per
sub-task and preset. The note names, per sub-task, the cheapest variant whose pooled
success reaches the lower 95% Wilson bound of the best one.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

from afford.errors import InputError

NAME = "recipe"
HELP = "training recipes side by side: success vs training minutes and arithmetic"


def add_arguments(p) -> None:
    from afford.bench.common import add_common_arguments

    p.add_argument("--tasks", default="T1,T3,T6,T7", help="sub-tasks, comma-separated (default T1,T3,T6,T7)")
    p.add_argument("--repr", default="oriented", help="representation (default oriented)")
    p.add_argument("--demos", type=int, default=10, help="demonstrations per sub-task (default 10)")
    p.add_argument("--layouts", default="ind,ood", help="evaluation layouts (default ind,ood)")
    p.add_argument("--presets", default="fast,cpu",
                   help="training presets side by side, comma-separated (default fast,cpu: the new "
                        "recipe and the one it replaced); --preset is ignored here")
    p.add_argument("--budgets", default="30,60,90,120",
                   help="training epochs to try with every preset (default 30,60,90,120)")
    p.add_argument("--widths", default="",
                   help="U-Net widths to try around the first preset, levels joined by x (e.g. 32x64,128x256)")
    p.add_argument("--obs-horizons", default="", help="observation histories to try around the first preset (e.g. 3)")
    p.add_argument("--executes", default="",
                   help="executed steps per 16-step chunk to try around the first preset (e.g. 14)")
    p.add_argument("--margins", default="",
                   help="normaliser position margins to try around the first preset, share of the span per side "
                        "(e.g. 0.5)")
    add_common_arguments(p)


@dataclass(frozen=True)
class Variant:
    label: str
    preset: str
    epochs: int | None = None  # None: the preset's
    overrides: tuple = ()  # TrainConfig fields, "data.<field>" for the data recipe


def variants(presets, budgets, widths=(), obs_horizons=(), executes=(), margins=()) -> list[Variant]:
    """Every preset at every budget (a budget equal to a preset's own is that preset), then one
    factor changed at a time around the first preset."""
    from afford.data.recipe import DataRecipe
    from afford.policy import get_preset

    out = []
    for name in presets:
        base = get_preset(name)
        out.append(Variant(f"{name} preset", name))
        out += [Variant(f"{name} {e} epochs", name, epochs=e) for e in budgets if e != base.epochs]
    first, base, data = presets[0], get_preset(presets[0]), DataRecipe()
    out += [Variant(f"{first} widths {'x'.join(map(str, w))}", first, overrides=(("down_dims", tuple(w)),))
            for w in widths if tuple(w) != base.down_dims]
    out += [Variant(f"{first} obs history {h}", first, overrides=(("data.obs_horizon", h),))
            for h in obs_horizons if h != data.obs_horizon]
    out += [Variant(f"{first} execute {k}", first, overrides=(("data.action_execute", k),))
            for k in executes if k != data.action_execute]
    out += [Variant(f"{first} margin {m:g}", first, overrides=(("data.position_margin", float(m)),))
            for m in margins if float(m) != data.position_margin]
    return out


def cheapest_at_plateau(rows: list[dict]) -> dict:
    """The row with the least training time whose pooled success reaches the lower 95% Wilson
    bound of the best row's (``rows``: dicts with ``successes``, ``episodes``, ``train_s``)."""
    from afford.bench.engine.stats import wilson_interval

    best = max(rows, key=lambda r: (r["successes"] / r["episodes"], -r["train_s"]))
    floor = wilson_interval(best["successes"], best["episodes"])[0]
    ok = [r for r in rows if r["successes"] / r["episodes"] >= floor]
    return min(ok, key=lambda r: r["train_s"])


def _numbers(value: str, what: str, cast=int, empty_ok: bool = False):
    """A comma-separated list of whole numbers >= 1 (``cast=int``) or numbers >= 0 (``float``);
    with ``empty_ok``, an empty string is the empty list."""
    from afford.bench.common import split_list

    if empty_ok and not value.strip():
        return []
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

    if not value.strip():
        return []
    try:
        out = [tuple(int(d) for d in w.split("x")) for w in split_list(value, what="width")]
    except ValueError as exc:
        raise InputError(f"--widths wants levels joined by x, e.g. 64x128 (got {value!r})") from exc
    if any(d < 1 for w in out for d in w):
        raise InputError(f"--widths must be positive (got {value!r})")
    return out


def _training_cost(cache, recipe) -> dict:
    """A trained policy's wall time, optimiser steps and their arithmetic, from its checkpoint."""
    from afford.bench.policy import train_step_gflop

    cfg = json.loads((Path(cache) / "policies" / recipe.name / "checkpoint" / "config.json").read_text())
    gflop = train_step_gflop(cfg["network"], int(cfg["train"]["batch_size"]))
    steps = int(cfg["step"])
    return {"train_s": float(cfg.get("train_seconds") or float("nan")), "steps": steps,
            "step_gflop": gflop, "tflop": steps * gflop / 1e3}


def run(args) -> int:
    from afford.bench.common import LAYOUTS, TASK_GROUPS, cell_options, pooled, rate, split_list
    from afford.bench.engine.cells import Cell, run_cells
    from afford.bench.engine.results import ResultTable
    from afford.frames import ALL_REPRESENTATIONS
    from afford.policy.config import PRESETS

    t0 = time.time()
    tasks = split_list(args.tasks, [t for t in TASK_GROUPS if len(TASK_GROUPS[t][1]) == 1], "sub-task")
    rep = split_list(args.repr, ALL_REPRESENTATIONS, "representation")[0]
    layouts = split_list(args.layouts, LAYOUTS, "layout")
    opts = cell_options(args)
    presets = split_list(args.presets, PRESETS, "preset")
    found = variants(presets, _numbers(args.budgets, "--budgets"), _widths(args.widths),
                     _numbers(args.obs_horizons, "--obs-horizons", empty_ok=True),
                     _numbers(args.executes, "--executes", empty_ok=True),
                     _numbers(args.margins, "--margins", float, empty_ok=True))
    cells = {}
    for task in tasks:
        for v in found:
            # A variant's fields win over the common ones (--tiny's small networks, --epochs).
            merged = dict(opts["overrides"] if "overrides" in opts else ())
            merged.update(dict(v.overrides))
            cell_opts = {**opts, "preset": v.preset, "overrides": tuple(merged.items()),
                         "epochs": v.epochs if v.epochs is not None else opts["epochs"]}
            for lay in layouts:
                cells[(task, v.label, lay)] = Cell((task,), rep, args.demos, lay, args.episodes, **cell_opts)
    records = dict(zip(cells, run_cells(args.cache, list(cells.values()), args.workers), strict=True))

    table = ResultTable(NAME, f"Training recipe: success vs training time ({rep}, {args.demos} demos)",
                        ["Sub-task", "Variant", "Train min", "Steps", "GFLOP a step", "Training TFLOP"]
                        + [f"Success ({lay})" for lay in layouts])
    summary: dict[str, list[dict]] = {}
    for task in tasks:
        for v in found:
            cell = cells[(task, v.label, layouts[0])]
            cost = _training_cost(args.cache, cell.recipes()[task])
            recs = [records[(task, v.label, lay)] for lay in layouts]
            table.rows.append([task, v.label, f"{cost['train_s'] / 60:.1f}", str(cost["steps"]),
                               f"{cost['step_gflop']:.2f}", f"{cost['tflop']:.1f}"] + [rate(r) for r in recs])
            summary.setdefault(task, []).append({
                "variant": v.label, "preset": v.preset, "epochs": cell.epochs, **cost,
                **pooled(recs),
                "by_layout": {lay: r for lay, r in zip(layouts, recs, strict=True)}})
    for task, rows in summary.items():
        pick = cheapest_at_plateau(rows)
        table.notes.append(f"{task}: cheapest variant at the plateau (pooled success at or above the best's lower "
                           f"95% bound): {pick['variant']}, {pick['train_s'] / 60:.1f} min, "
                           f"{pick['successes']}/{pick['episodes']}, {pick['tflop']:.1f} TFLOP.")
    table.notes.append("Every preset at every budget, then one factor changed at a time around the first preset; "
                       "train minutes are wall time of the training itself, with the policies of a call training "
                       "side by side, one core each; TFLOP = optimiser steps x the convolution and matmul "
                       "arithmetic of one training step (forward and backward, torch.utils.flop_counter).")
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

    fig, ax = plt.subplots(figsize=(6.0, 3.8))
    for task, rows in summary.items():
        for preset in dict.fromkeys(r["preset"] for r in rows):
            mine = sorted((r for r in rows if r["preset"] == preset), key=lambda r: r["train_s"])
            x = [r["train_s"] / 60 for r in mine]
            vals = [rate_interval(r["by_layout"][layout]) for r in mine]
            mean = [v[0] for v in vals]
            ax.errorbar(x, mean, yerr=[[v[0] - v[1] for v in vals], [v[2] - v[0] for v in vals]],
                        fmt="o-", capsize=3, label=f"{task} {preset}")
            for xi, yi, r in zip(x, mean, mine, strict=True):
                ax.annotate(r["variant"].removeprefix(f"{preset} "), (xi, yi), fontsize=6,
                            xytext=(3, 3), textcoords="offset points")
    save_rate_figure(fig, ax, path, title, "training wall time (min)")
