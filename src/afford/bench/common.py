"""What the experiments share: their common settings, their rows and labels, summaries and plots."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from afford.bench.engine.pipeline import NOISE_COPIES
from afford.bench.engine.stats import format_rate, wilson_interval
from afford.compose.spec import ON_JUMP
from afford.errors import InputError
from afford.evaluation import EVAL_SEED0
from afford.files import save_figure
from afford.policy.config import PRESETS
from afford.sim.catalog import LAYOUTS  # noqa: F401  (the benches read the layout names from here)
from afford.sim.subtasks import task_groups

# the rows: every sub-task on its own, then the composites (afford.sim.subtasks)
TASK_GROUPS = task_groups()  # name: (label, sub-tasks)
REPR_LABELS = {
    "oriented": "Oriented affordance (ours)",  # gravity-aligned
    "oriented_paper": "Oriented, paper's minimal rotation",
    "affordance": "Non-oriented affordance",
    "end_effector": "End effector",
    "global": "Global",
    "image": "Image-based",
}


@dataclass(frozen=True)
class Settings:
    """What every experiment that runs cells shares: how many episodes a cell has, how its
    policies are trained and switched, and where the cache and the results files are."""

    episodes: int = 20  # evaluation episodes per cell
    cache: str = ".cache/afford-bench"  # recordings, policies and finished cells; a rerun resumes
    out: str = "results"  # folder for <name>.md/.csv/.png
    workers: int | None = None  # parallel processes; None: all cores
    preset: str | None = None  # policy preset (afford.policy.config.PRESETS); None: each sub-task's own
    epochs: int | None = None  # None: the preset's
    noise_copies: int = NOISE_COPIES  # noisy copies of every training window
    overrides: tuple[tuple[str, object], ...] = ()  # extra TrainConfig fields (the tests' tiny networks)
    on_jump: str = "clamp"  # the safety filter's answer to a far target (afford.compose.spec.ON_JUMP)
    threshold: float | None = None  # progress threshold of every sub-task; None: each sub-task's own
    allow_dirty: bool = False  # write into the repository's results/ from a tree with uncommitted changes
    reuse_stale: bool = False  # reuse cached artefacts made by other code than today's
    seed0: int = EVAL_SEED0  # first evaluation seed of every cell (afford.bench.engine.seed_ranges)
    train_seed: int = 0  # seed of every sub-policy's training (the seeds bench sets its own per cell)

    def __post_init__(self):
        if self.preset is not None and self.preset not in PRESETS:
            raise InputError(f"unknown preset {self.preset!r}; choose from {sorted(PRESETS)}")
        if self.on_jump not in ON_JUMP:
            raise InputError(f"on_jump must be one of {ON_JUMP}, got {self.on_jump!r}")
        if self.threshold is not None and not 0.0 < self.threshold < 1.0:
            raise InputError(f"a switch threshold lies between 0 and 1, got {self.threshold}")
        if isinstance(self.seed0, bool) or not isinstance(self.seed0, int) or self.seed0 < 0:
            raise InputError(f"the first evaluation seed is a whole number >= 0, got {self.seed0!r}")
        if isinstance(self.train_seed, bool) or not isinstance(self.train_seed, int) or self.train_seed < 0:
            raise InputError(f"a training seed is a whole number >= 0, got {self.train_seed!r}")
        object.__setattr__(self, "overrides", tuple((str(k), v) for k, v in self.overrides))

    def cell_options(self) -> dict:
        """The :class:`~afford.bench.engine.cells.Cell` fields these settings decide."""
        return {"preset": self.preset, "epochs": self.epochs, "noise_copies": self.noise_copies,
                "overrides": self.overrides, "on_jump": self.on_jump, "threshold": self.threshold,
                "seed0": self.seed0, "train_seed": self.train_seed}

    def run_cells(self, cells):
        """The records of ``cells`` (:func:`~afford.bench.engine.cells.run_cells`) in this cache."""
        from afford.bench.engine.cells import run_cells

        return run_cells(self.cache, cells, self.workers, reuse_stale=self.reuse_stale)


def check_output(out, allow_dirty: bool) -> None:
    """Refuse, before any work, a bench that could not write its results (afford.bench.engine.provenance)."""
    from afford.bench.engine.provenance import check_clean_results

    check_clean_results(out, allow_dirty)


def known(items, choices, what: str) -> tuple:
    """``items`` as a tuple, each one of ``choices``; an :class:`InputError` names the others."""
    items = (items,) if isinstance(items, str) else tuple(items)
    if not items:
        raise InputError(f"empty {what} list")
    bad = [v for v in items if v not in choices]
    if bad:
        raise InputError(f"unknown {what} {bad}; choose from {sorted(choices)}")
    return items


def check_fields(config, **choices) -> None:
    """Check every field named in ``choices`` of a frozen config against its ``(choices, what)``
    with :func:`known`, storing it back as a tuple (a list from Python becomes one)."""
    for name, (options, what) in choices.items():
        value = getattr(config, name)
        items = known(value, options, what)
        object.__setattr__(config, name, value if isinstance(value, str) else items)


def check_counts(**counts) -> None:
    """Each of ``counts`` (a whole number, or a tuple of them) is at least 1."""
    for name, value in counts.items():
        values = value if isinstance(value, tuple) else (value,)
        if not values or any(int(v) < 1 for v in values):
            raise InputError(f"{name} must be >= 1, got {value}")


def rate(record: dict) -> str:
    return format_rate(record["successes"], record["episodes"])


def pooled(records: list[dict]) -> dict:
    """One record holding the episodes of ``records`` (cells, or pooled records)."""
    return {"successes": sum(r["successes"] for r in records), "episodes": sum(r["episodes"] for r in records)}


def rate_interval(record: dict) -> tuple[float, float, float]:
    k, n = record["successes"], record["episodes"]
    lo, hi = wilson_interval(k, n)
    p = k / n
    return p, min(lo, p), max(hi, p)  # rounding can put a bound a hair past p at 0/n or n/n


def save_rate_figure(fig, ax, path: Path, title: str, xlabel: str) -> Path:
    """Finish a success-rate plot (0-1 axis, grid, legend) and write it to ``path``."""

    ax.set_xlabel(xlabel)
    ax.set_ylabel("success rate")
    ax.set_ylim(0, 1.05)
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return save_figure(fig, path, dpi=110)


def bar_plot(groups: list[str], series: dict[str, list[dict]], path: Path, title: str,
             ylabel: str = "success rate") -> Path:
    """Grouped bars with Wilson 95% error bars: ``series[label][i]`` is the record for ``groups[i]``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, ax = plt.subplots(figsize=(max(5.0, 1.1 * len(groups) * max(1, len(series)) / 2 + 2), 3.4))
    width = 0.8 / max(1, len(series))
    x = np.arange(len(groups))
    for i, (label, records) in enumerate(series.items()):
        vals = [rate_interval(r) if r else (np.nan, np.nan, np.nan) for r in records]
        mean = np.array([v[0] for v in vals])
        err = np.array([[v[0] - v[1] for v in vals], [v[2] - v[0] for v in vals]])
        ax.bar(x + (i - (len(series) - 1) / 2) * width, mean, width, yerr=err, capsize=2, label=label)
    ax.set_xticks(x, groups, rotation=20, ha="right", fontsize=8)
    ax.set_ylim(0, 1.05)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=7)
    ax.grid(axis="y", alpha=0.3)
    return save_figure(fig, path, dpi=110)


def failure_counts(record: dict, by_subtask: bool = False) -> dict[str, int]:
    """Failure classes of a cell: the sim outcome of the sub-task that failed
    (``"timeout"``), or with ``by_subtask`` that sub-task and its outcome (``"T4: timeout"``)."""
    from afford.evaluation import failure_reason

    counts: dict[str, int] = {}
    for o in record["outcomes"]:
        if o["success"]:
            continue
        why = failure_reason(o["outcomes"], o["stop_reason"])
        if not by_subtask:
            why = why.split(": ", 1)[1]
        counts[why] = counts.get(why, 0) + 1
    return counts
