"""What the experiment benches share: arguments, summaries and plots."""

from __future__ import annotations

from pathlib import Path

from afford.bench.engine.pipeline import NOISE_COPIES
from afford.bench.engine.stats import format_rate, wilson_interval
from afford.compose.spec import ON_JUMP
from afford.errors import InputError
from afford.files import save_figure
from afford.policy.config import DEFAULT_PRESET, PRESET_HELP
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
}
# Tiny networks and training for the test suite's miniature benches.
TINY_OVERRIDES = (("down_dims", (16, 32)), ("step_embed_dim", 16), ("n_groups", 4), ("width", 32), ("blocks", 1),
                  ("checkpoint_every", 1))


def add_common_arguments(p, episodes: int = 20) -> None:
    p.add_argument("--episodes", type=int, default=episodes, help=f"evaluation episodes per cell (default {episodes})")
    p.add_argument("--cache", default=".cache/afford-bench",
                   help="recordings, policies and finished cells; rerunning resumes (default .cache/afford-bench)")
    p.add_argument("--out", default="results", help="folder for <name>.md/.csv/.png (default results)")
    p.add_argument("--workers", type=int, default=None, help="parallel processes (default: all cores)")
    p.add_argument("--epochs", type=int, default=None, help="override the training preset's epochs")
    p.add_argument("--preset", default=DEFAULT_PRESET, help=f"policy preset: {PRESET_HELP} (default {DEFAULT_PRESET})")
    p.add_argument("--noise-copies", type=int, default=NOISE_COPIES,
                   help=f"noisy copies of every training window (default {NOISE_COPIES}, as the authors)")
    p.add_argument("--on-jump", choices=ON_JUMP, default="clamp",
                   help="what the safety filter does with a target beyond max_step/max_turn: clamp it "
                        "(move at most max_step toward it, like an impedance controller; default, as "
                        "afford run) or refuse it (hold and re-plan)")
    p.add_argument("--threshold", type=_unit_interval, default=None,
                   help="progress threshold that switches every sub-task (default: each sub-task's own, "
                        "afford.sim.SUBTASKS)")
    p.add_argument("--tiny", action="store_true",
                   help="tiny networks and 2 training epochs: checks the machinery, not the method")
    add_provenance_arguments(p)
    p.add_argument("--reuse-stale", action="store_true",
                   help="reuse cached cells, policies and recordings made by other code than today's "
                        "(the results file says how many); default: make them again")


def add_provenance_arguments(p) -> None:
    p.add_argument("--allow-dirty", action="store_true",
                   help="write into the repository's results/ although the tree has uncommitted changes "
                        "(the file says so); default: refuse")


def check_output(args) -> None:
    """Refuse, before any work, a bench that could not write its results (afford.bench.engine.provenance)."""
    from afford.bench.engine.provenance import check_clean_results

    check_clean_results(args.out, args.allow_dirty)


def _unit_interval(value: str) -> float:
    import argparse

    try:
        x = float(value)
    except ValueError:
        x = float("nan")
    if not 0.0 < x < 1.0:
        raise argparse.ArgumentTypeError(f"must be a number between 0 and 1, got {value!r}")
    return x


def cell_options(args) -> dict:
    common = {"on_jump": args.on_jump, "threshold": args.threshold}
    if args.tiny:
        return {"preset": args.preset, "epochs": args.epochs or 2, "overrides": TINY_OVERRIDES, "noise_copies": 0,
                **common}
    return {"preset": args.preset, "epochs": args.epochs, "noise_copies": args.noise_copies, **common}


def split_list(value: str, known=None, what="value") -> list[str]:
    items = [v.strip() for v in value.split(",") if v.strip()]
    if not items:
        raise InputError(f"empty {what} list")
    if known is not None:
        bad = [v for v in items if v not in known]
        if bad:
            raise InputError(f"unknown {what} {bad}; choose from {sorted(known)}")
    return items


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
