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
from dataclasses import dataclass, field
from pathlib import Path

from afford.bench.common import LAYOUTS, TASK_GROUPS, Settings, check_counts, check_fields
from afford.errors import InputError
from afford.frames import ALL_REPRESENTATIONS

NAME = "recipe"
HELP = "training recipes side by side: success vs training minutes and arithmetic"


SUBTASK_ROWS = tuple(t for t, (_, tasks) in TASK_GROUPS.items() if len(tasks) == 1)


@dataclass(frozen=True)
class RecipeConfig:
    """Every preset of ``presets`` at every budget of ``budgets`` (epochs), then one factor at a
    time changed around the first preset; ``settings.preset`` is not used here."""

    tasks: tuple[str, ...] = ("T1", "T3", "T6", "T7")  # sub-tasks
    repr: str = "oriented"
    demos: int = 10  # demonstrations per sub-task
    layouts: tuple[str, ...] = ("ind", "ood")
    presets: tuple[str, ...] = ("fast", "cpu")  # the new recipe and the one it replaced
    budgets: tuple[int, ...] = (30, 60, 90, 120)  # training epochs tried with every preset
    widths: tuple[tuple[int, ...], ...] = ()  # U-Net widths tried around the first preset
    obs_horizons: tuple[int, ...] = ()  # observation histories tried around the first preset
    executes: tuple[int, ...] = ()  # executed steps per 16-step chunk tried around the first preset
    margins: tuple[float, ...] = ()  # normaliser position margins (share of the span per side)
    settings: Settings = field(default_factory=Settings)

    def __post_init__(self):
        from afford.policy.config import PRESETS

        check_fields(self, tasks=(SUBTASK_ROWS, "sub-task"), repr=(ALL_REPRESENTATIONS, "representation"),
                     layouts=(LAYOUTS, "layout"), presets=(PRESETS, "preset"))
        check_counts(demos=self.demos, budgets=tuple(self.budgets))
        for name in ("obs_horizons", "executes"):  # empty: not varied
            if any(int(v) < 1 for v in getattr(self, name)):
                raise InputError(f"{name} must be >= 1, got {getattr(self, name)}")
        widths = tuple(tuple(int(d) for d in w) for w in self.widths)
        if any(not w or min(w) < 1 for w in widths):
            raise InputError(f"U-Net widths are positive, got {self.widths}")
        if any(m < 0 for m in self.margins):
            raise InputError(f"position margins are >= 0, got {self.margins}")
        for name, value in (("budgets", tuple(self.budgets)), ("widths", widths),
                            ("obs_horizons", tuple(self.obs_horizons)), ("executes", tuple(self.executes)),
                            ("margins", tuple(float(m) for m in self.margins))):
            object.__setattr__(self, name, value)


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


def _training_cost(cache, recipe) -> dict:
    """A trained policy's wall time, optimiser steps and their arithmetic, from its checkpoint."""
    from afford.policy.network import train_step_gflop

    cfg = json.loads((Path(cache) / "policies" / recipe.name / "checkpoint" / "config.json").read_text())
    gflop = train_step_gflop(cfg["network"], int(cfg["train"]["batch_size"]))
    steps = int(cfg["step"])
    return {"train_s": float(cfg.get("train_seconds") or float("nan")), "steps": steps,
            "step_gflop": gflop, "tflop": steps * gflop / 1e3}


def run(config: RecipeConfig) -> Path:
    from afford.bench.common import check_output, pooled, rate
    from afford.bench.engine.cells import Cell
    from afford.bench.engine.results import ResultTable

    t0 = time.time()
    settings, tasks, rep, layouts = config.settings, config.tasks, config.repr, config.layouts
    check_output(settings.out, settings.allow_dirty)
    opts = settings.cell_options()
    found = variants(config.presets, config.budgets, config.widths, config.obs_horizons, config.executes,
                     config.margins)
    cells = {}
    for task in tasks:
        for v in found:
            # A variant's fields win over the common ones (the tests' tiny networks, --epochs).
            merged = dict(opts["overrides"])
            merged.update(dict(v.overrides))
            cell_opts = {**opts, "preset": v.preset, "overrides": tuple(merged.items()),
                         "epochs": v.epochs if v.epochs is not None else opts["epochs"]}
            for lay in layouts:
                cells[(task, v.label, lay)] = Cell((task,), rep, config.demos, lay, settings.episodes, **cell_opts)
    records = dict(zip(cells, settings.run_cells(list(cells.values())), strict=True))

    table = ResultTable(NAME, f"Training recipe: success vs training time ({rep}, {config.demos} demos)",
                        ["Sub-task", "Variant", "Train min", "Steps", "GFLOP a step", "Training TFLOP"]
                        + [f"Success ({lay})" for lay in layouts])
    summary: dict[str, list[dict]] = {}
    for task in tasks:
        for v in found:
            cell = cells[(task, v.label, layouts[0])]
            cost = _training_cost(settings.cache, cell.recipes()[task])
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
    out = Path(settings.out)
    for lay in layouts:
        png = out / f"recipe_{lay}.png"
        _plot(summary, lay, png, f"{rep}, {lay}")
        table.plots.append(png.name)
    return table.write(out, time.time() - t0, records.values(), allow_dirty=settings.allow_dirty)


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
