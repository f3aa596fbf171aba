"""``afford bench frame-variant``: the paper's oriented frame vs the gravity-aligned one.

The paper turns the affordance frame by the minimal rotation toward the tool
(Algorithm 1); the authors' released code turns it about the world vertical
only. Same demonstrations, same seeds, both on ind and ood layouts.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from afford.bench.common import TASK_GROUPS, Settings, check_counts, check_fields

NAME = "frame-variant"
HELP = "paper (minimal rotation) vs gravity-aligned oriented frame"


@dataclass(frozen=True)
class FrameVariantConfig:
    tasks: tuple[str, ...] = ("cup_rearrangement", "utilise_teapot")
    demos: int = 10  # demonstrations per sub-task
    settings: Settings = field(default_factory=Settings)

    def __post_init__(self):
        check_fields(self, tasks=(TASK_GROUPS, "task"))
        check_counts(demos=self.demos)


def run(config: FrameVariantConfig) -> Path:
    from afford.bench.table1 import representation_table

    return representation_table(
        config.settings, config.demos, NAME.replace("-", "_"),
        "Oriented frame variants: minimal rotation vs gravity-aligned",
        tasks=config.tasks, reprs=("oriented_paper", "oriented"), layouts=("ind", "ood"), paper=None,
        note="Not in the paper: its text uses the minimal rotation, its released code the yaw-only turn.")
