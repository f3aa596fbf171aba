"""``afford bench image-baseline``: how many demonstrations an image-based policy needs to
match the oriented affordance frame at 10.

The paper's sample-efficiency claim (Fig. "Ablation" c, d): an image-based policy like
UMI's failed with 10 demonstrations of cup rearrangement and needed 305 to match the
oriented policy's 81.8 %. Here: cup rearrangement (T1 then T2), the image-based policy
(representation ``image``, preset ``image``: the front and wrist cameras through a small
CNN each, actions relative to the end effector) trained on the first 10, 30, 100, ...
demonstrations of one recording with camera frames, against the oriented policy trained
on the first 10 of the same demonstrations (the same seeds and evaluation episodes; its
recording without frames holds the same episodes: their oriented windows have the same
data hash, checked on T1 and T2 at 18d317c).

Budget: by default (``--budget steps``) every image policy gets the same number of
optimiser steps (the smallest count trains the image preset's epochs, a count k times
larger 1/k of them), as ``afford bench sample-efficiency``; ``--budget epochs`` gives every
count the preset's epochs (k times the steps). The oriented policy trains its own preset.
The table states each point's optimiser steps and training time.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

from afford.bench.common import LAYOUTS, TASK_GROUPS, Settings, check_counts, check_fields
from afford.errors import InputError

NAME = "image-baseline"
HELP = "demonstrations an image-based policy needs to match the oriented frame at 10 (cup rearrangement)"
PAPER_NOTE = ("Paper (real robot, Fig. 'Ablation' c, d): the image-based policy failed completely with 10 "
              "demonstrations and needed 305 to match the oriented policy's 81.8% (a 30x increase).")


@dataclass(frozen=True)
class ImageBaselineConfig:
    demos: tuple[int, ...] = (10, 30, 100)  # the image policy's demonstration counts
    task: str = "cup_rearrangement"  # the row (a task group)
    layouts: tuple[str, ...] = ("ind", "ood")
    image_preset: str = "image"  # the image policy's preset (Settings.preset trains the oriented one)
    oriented_demos: int = 10  # the oriented policy's demonstrations, as in the paper's claim
    budget: str = "steps"  # steps: the same optimiser steps for every count; epochs: the preset's epochs
    settings: Settings = field(default_factory=Settings)

    def __post_init__(self):
        from afford.policy.config import PRESETS

        check_fields(self, task=(TASK_GROUPS, "task"), layouts=(LAYOUTS, "layout"))
        if self.image_preset not in PRESETS or PRESETS[self.image_preset].vision is None:
            raise InputError(f"--image-preset must be a preset with an image encoder "
                             f"({sorted(n for n, p in PRESETS.items() if p.vision)}), got {self.image_preset!r}")
        from afford.bench.sample_efficiency import BUDGETS

        if self.budget not in BUDGETS:
            raise InputError(f"unknown budget {self.budget!r}; choose from {BUDGETS}")
        counts = tuple(sorted({int(n) for n in self.demos}))
        check_counts(demos=counts + (self.oriented_demos,))
        object.__setattr__(self, "demos", counts)


def _cells(config: ImageBaselineConfig) -> tuple[dict, dict]:
    """``({(repr, demos, layout): Cell}, {demos: image epochs})``."""
    from afford.bench.engine.cells import Cell
    from afford.bench.sample_efficiency import equal_step_epochs
    from afford.policy import get_preset

    settings, counts = config.settings, config.demos
    opts = settings.cell_options()
    if config.budget == "steps":
        epochs = equal_step_epochs(counts, opts["epochs"], get_preset(config.image_preset).epochs)
    else:
        epochs = dict.fromkeys(counts, opts["epochs"])
    tasks = TASK_GROUPS[config.task][1]
    ref = config.oriented_demos
    cells = {("oriented", ref, lay): Cell(tasks, "oriented", ref, lay, settings.episodes, **opts)
             for lay in config.layouts}
    for n in counts:
        for lay in config.layouts:
            cells[("image", n, lay)] = Cell(tasks, "image", n, lay, settings.episodes,
                                            **{**opts, "preset": config.image_preset, "epochs": epochs[n]})
    return cells, epochs


def cells(config: ImageBaselineConfig) -> list:
    """The cells ``run(config)`` evaluates."""
    return list(_cells(config)[0].values())


def training_cost(cache, cell) -> tuple[int, float]:
    """Optimiser steps and training seconds of a cell's sub-policies, summed."""
    from afford.bench.engine.pipeline import current_checkpoint

    steps, seconds = 0, 0.0
    for recipe in cell.recipes().values():
        saved = current_checkpoint(Path(cache) / "policies" / recipe.name, reuse_stale=True)
        steps += int(saved.get("step") or 0)
        seconds += float(saved.get("train_seconds") or 0.0)
    return steps, seconds


def demonstrations_to_match(counts, image_rates, reference: float, reference_demos: int) -> str:
    """The first count whose image success reaches ``reference`` (the oriented policy's, from
    ``reference_demos``), with the ratio of demonstrations, or the lower bound the largest
    count gives."""
    for n, rate in zip(counts, image_rates, strict=True):
        if rate >= reference:
            return f"{n} ({n / reference_demos:g}x)"
    return f"> {counts[-1]} (> {counts[-1] / reference_demos:g}x; {image_rates[-1]:.0%} at {counts[-1]})"


def run(config: ImageBaselineConfig) -> Path:
    from afford.bench.common import check_output, rate, rate_interval
    from afford.bench.engine.pipeline import preset_label
    from afford.bench.engine.results import ResultTable
    from afford.policy import get_preset

    t0 = time.time()
    settings, counts, layouts = config.settings, config.demos, config.layouts
    check_output(settings.out, settings.allow_dirty)
    cells, epochs = _cells(config)
    records = dict(zip(cells, settings.run_cells(list(cells.values())), strict=True))

    def success(key) -> float:
        r = records[key]
        return r["successes"] / r["episodes"]

    table = ResultTable(NAME.replace("-", "_"), f"Image-based policy vs oriented frame: {config.task}",
                        ["Policy", "Demos", "Epochs", "Steps", "Train min"] + [f"success ({lay})" for lay in layouts])
    ref = config.oriented_demos
    for rep, n in [("oriented", ref)] + [("image", n) for n in counts]:
        steps, seconds = training_cost(settings.cache, cells[(rep, n, layouts[0])])
        # one label per row, so that `afford bench report` can name a row
        label = f"{'Oriented affordance (ours)' if rep == 'oriented' else 'Image-based'}, {n} demo{'s' * (n != 1)}"
        table.rows.append([label, n, (epochs[n] or get_preset(config.image_preset).epochs) if rep == "image"
                           else cells[(rep, n, layouts[0])].epochs_shown(), steps,
                           f"{seconds / 60:.1f}"] + [rate(records[(rep, n, lay)]) for lay in layouts])
    for lay in layouts:
        reference = success(("oriented", ref, lay))
        match = demonstrations_to_match(counts, [success(("image", n, lay)) for n in counts], reference, ref)
        table.notes.append(f"{lay}: the image-based policy matches the oriented policy's {reference:.0%} at {ref} "
                           f"demonstrations with {match} demonstrations.")
    budget = ("every image policy trains the same optimiser steps (the smallest count the preset's epochs, a "
              "count k times larger 1/k of them)" if config.budget == "steps" else
              "every image policy trains the preset's epochs (a count k times larger k times the steps)")
    table.notes.append(f"Budget: {budget}, preset {config.image_preset!r}; the oriented policy trains preset "
                       f"{preset_label(settings.preset, TASK_GROUPS[config.task][1])!r}. Steps and minutes are "
                       "summed over the task's sub-policies.")
    table.notes.append(PAPER_NOTE)
    out = Path(settings.out)
    for lay in layouts:
        png = out / f"image_baseline_{lay}.png"
        _plot(counts, [rate_interval(records[("image", n, lay)]) for n in counts],
              rate_interval(records[("oriented", ref, lay)]), ref, png, f"{config.task}, {lay}")
        table.plots.append(png.name)
    return table.write(out, time.time() - t0, records.values(), allow_dirty=settings.allow_dirty)


def _plot(counts, image, oriented, oriented_demos: int, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from afford.bench.common import save_rate_figure

    fig, ax = plt.subplots(figsize=(4.5, 3.2))
    ax.errorbar(counts, [v[0] for v in image], yerr=[[v[0] - v[1] for v in image], [v[2] - v[0] for v in image]],
                marker="o", capsize=3, label="Image-based")
    ax.axhspan(oriented[1], oriented[2], color="C1", alpha=0.15)
    ax.axhline(oriented[0], color="C1", label=f"Oriented at {oriented_demos} demos")
    ax.set_xscale("log")
    save_rate_figure(fig, ax, path, title, "demonstrations per sub-task (image-based)")
