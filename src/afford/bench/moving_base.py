"""``afford bench moving-base``: the arm's base drives around while the policies run.

The same trained cup-rearrangement policies run on a planar mobile base, once
standing still and once with the base moving during execution (paper section
on mobile manipulation). Affordance frames are tracked in the world frame and
targets are sent in the moving base frame, so the task frame is unaffected.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

from afford.bench.common import LAYOUTS, Settings, check_counts, check_fields
from afford.bench.engine.hooks import BaseMotion
from afford.frames import ALL_REPRESENTATIONS

NAME = "moving-base"
HELP = "cup rearrangement with the robot base standing still vs moving during execution"


@dataclass(frozen=True)
class MovingBaseConfig:
    repr: str = "oriented"
    demos: int = 10  # demonstrations per sub-task
    layout: str = "ind"
    motion: BaseMotion = field(default_factory=BaseMotion)  # how the base drives in the moving row
    settings: Settings = field(default_factory=Settings)

    def __post_init__(self):
        check_fields(self, repr=(ALL_REPRESENTATIONS, "representation"), layout=(LAYOUTS, "layout"))
        check_counts(demos=self.demos)


def cells(config: MovingBaseConfig) -> list:
    """The cells ``run(config)`` evaluates, standing still then moving."""
    from afford.bench.common import TASK_GROUPS
    from afford.bench.engine.cells import Cell

    settings, tasks = config.settings, TASK_GROUPS["cup_rearrangement"][1]
    opts = settings.cell_options()
    return [Cell(tasks, config.repr, config.demos, config.layout, settings.episodes, mobile_base=True,
                 base_motion=motion, **opts) for motion in (None, config.motion)]


def run(config: MovingBaseConfig) -> Path:
    from afford.bench.common import check_output, rate
    from afford.bench.engine.results import ResultTable

    t0 = time.time()
    settings, motion = config.settings, config.motion
    check_output(settings.out, settings.allow_dirty)
    rec_still, rec_moving = settings.run_cells(cells(config))
    table = ResultTable(NAME.replace("-", "_"), "Cup rearrangement on a mobile base",
                        ["Base", "Cup rearrangement", "Episodes"])
    table.rows.append(["standing still", rate(rec_still), rec_still["episodes"]])
    table.rows.append([f"moving (<= {motion.speed:.2f} m/s, {motion.turn:.2f} rad/s)", rate(rec_moving),
                       rec_moving["episodes"]])
    table.notes.append("Same policies (trained with a fixed base) and the same seeds in both rows. "
                       "Paper: task performance is maintained regardless of the moving base (qualitative).")
    return table.write(Path(settings.out), time.time() - t0, [rec_still, rec_moving],
                       allow_dirty=settings.allow_dirty)
