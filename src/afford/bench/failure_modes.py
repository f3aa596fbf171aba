"""``afford bench failure-modes``: why policies fail, oriented vs non-oriented frame.

Cup rearrangement, 10 demos; each failed episode is classed by the outcome of
the sub-task that failed: joint-limit violation, out-of-distribution
stagnation (the policy never reached its progress threshold before the time
limit) or tracking error (only with perception in the loop), plus whatever else
the simulator reports (dropped, knocked over, table collision). An episode the
safety filter stopped after consecutive refused targets is a class of its own
(safety stop): the policy may have been heading somewhere sensible, it was not
allowed to go there. Paper table "Ablation Study" (top) beside ours; the paper
has no safety-stop class.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

from afford.bench.common import LAYOUTS, Settings, check_counts, check_fields
from afford.frames import ALL_REPRESENTATIONS

NAME = "failure-modes"
HELP = "failure classes of oriented vs non-oriented frames on cup rearrangement"
PAPER = {"oriented": ("82%", "0.0%", "100%", "0.0%"), "affordance": ("46%", "36.4%", "63.6%", "0.0%")}
SAFETY_STOP = "safety stop"
CLASSES = {"joint_limit": "joint limit", "timeout": "out of distribution", "time_limit": "out of distribution",
           "tracking": "tracking error"}
LABELS = ["joint limit", "out of distribution", "tracking error", SAFETY_STOP]


@dataclass(frozen=True)
class FailureModesConfig:
    reprs: tuple[str, ...] = ("oriented", "affordance")
    layouts: tuple[str, ...] = ("ind", "ood")  # pooled together
    demos: int = 10  # demonstrations per sub-task
    settings: Settings = field(default_factory=Settings)

    def __post_init__(self):
        check_fields(self, reprs=(ALL_REPRESENTATIONS, "representation"), layouts=(LAYOUTS, "layout"))
        check_counts(demos=self.demos)


def classify(reason: str) -> str:
    """The class of a failure reason (``afford.evaluation.failure_reason``): a run the safety
    filter stopped is a safety stop whatever its sub-task's outcome was then."""
    if "stopped after refused actions" in reason:
        return SAFETY_STOP
    for key, label in CLASSES.items():
        if key in reason:
            return label
    return reason


def failure_shares(records) -> tuple[int, int, dict[str, int]]:
    """(successes, episodes, failures per class) pooled over ``records`` (cell records)."""
    from afford.bench.common import failure_counts

    classes: dict[str, int] = {}
    for rec in records:
        for why, k in failure_counts(rec).items():
            classes[classify(why)] = classes.get(classify(why), 0) + k
    return sum(rec["successes"] for rec in records), sum(rec["episodes"] for rec in records), classes


def share_cells(wins: int, n: int, classes: dict[str, int]) -> list[str]:
    """Each class of :data:`LABELS` as a share of the failed episodes, then the others by count."""
    fails = max(1, n - wins)
    other = {k: v for k, v in classes.items() if k not in LABELS}
    return ([f"{100 * classes.get(lab, 0) / fails:.1f}%" for lab in LABELS]
            + [", ".join(f"{k}: {v}" for k, v in other.items()) or "-"])


def cells(config: FailureModesConfig) -> list:
    """The cells ``run(config)`` evaluates (what ``afford bench paper`` plans with)."""
    from afford.bench.common import TASK_GROUPS
    from afford.bench.engine.cells import Cell

    tasks, settings = TASK_GROUPS["cup_rearrangement"][1], config.settings
    return [Cell(tasks, r, config.demos, lay, settings.episodes, **settings.cell_options())
            for r in config.reprs for lay in config.layouts]


def run(config: FailureModesConfig) -> Path:
    from afford.bench.common import REPR_LABELS, check_output
    from afford.bench.engine.results import ResultTable
    from afford.bench.engine.stats import format_rate

    t0 = time.time()
    settings, reprs, layouts = config.settings, config.reprs, config.layouts
    check_output(settings.out, settings.allow_dirty)
    planned = cells(config)
    records = settings.run_cells(planned)
    paper_labels = LABELS[:3]
    table = ResultTable(NAME.replace("-", "_"), "Failure modes on cup rearrangement (share of failures)",
                        ["Frame", "Success", *LABELS, "other failures",
                         "Paper success", *[f"Paper {lab}" for lab in paper_labels]])
    for r in reprs:
        wins, n, classes = failure_shares([rec for rec, c in zip(records, planned, strict=True)
                                           if c.representation == r])
        paper = PAPER.get(r, ("-",) * 4)
        table.rows.append([REPR_LABELS[r], format_rate(wins, n), *share_cells(wins, n, classes), *paper])
    table.notes.append(
        f"Pooled over layouts {', '.join(layouts)} ({settings.episodes} episodes each). Shares are of the failed "
        "episodes. Safety stop: the safety filter refused consecutive far targets and stopped the run "
        "(`--on-jump`); the other classes are the simulator's outcome of the sub-task that failed. "
        "Ground-truth affordance poses, so no tracking errors can occur here."
    )
    return table.write(Path(settings.out), time.time() - t0, records, allow_dirty=settings.allow_dirty)
