"""``afford bench perception``: cup rearrangement with ArUco-tracked affordance frames
versus simulator ground truth.

The paper (Table "Ablation Study", 10 real trials) reports 80% with ArUco markers and 70%
with its marker-free pipeline (FoundationPose); it has no ground-truth row, since its
markers are its ground truth. Our ground-truth row is the simulator's poses."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

from afford.bench.common import LAYOUTS, Settings, check_counts, check_fields
from afford.frames import ALL_REPRESENTATIONS

NAME = "perception"
HELP = "cup rearrangement with marker-tracked vs ground-truth affordance frames"


@dataclass(frozen=True)
class PerceptionConfig:
    repr: str = "oriented"
    demos: int = 10  # demonstrations per sub-task
    layouts: tuple[str, ...] = ("ind", "ood")
    settings: Settings = field(default_factory=Settings)

    def __post_init__(self):
        check_fields(self, repr=(ALL_REPRESENTATIONS, "representation"), layouts=(LAYOUTS, "layout"))
        check_counts(demos=self.demos)


def _cells(config: PerceptionConfig) -> dict:
    from afford.bench.common import TASK_GROUPS
    from afford.bench.engine.cells import Cell

    settings, tasks = config.settings, TASK_GROUPS["cup_rearrangement"][1]
    opts = settings.cell_options()
    return {(src, lay): Cell(tasks, config.repr, config.demos, lay, settings.episodes, perception=src, **opts)
            for src in ("truth", "markers") for lay in config.layouts}


def cells(config: PerceptionConfig) -> list:
    """The cells ``run(config)`` evaluates (what ``afford bench paper`` plans with)."""
    return list(_cells(config).values())


def run(config: PerceptionConfig) -> Path:
    from afford.bench.common import check_output, failure_counts, rate
    from afford.bench.engine.results import ResultTable

    t0 = time.time()
    settings, layouts = config.settings, config.layouts
    check_output(settings.out, settings.allow_dirty)
    cells = _cells(config)
    records = dict(zip(cells, settings.run_cells(list(cells.values())), strict=True))
    table = ResultTable(NAME, "Cup rearrangement: ArUco-tracked vs ground-truth affordance frames",
                        ["Affordance poses"] + [lay.upper() for lay in layouts] + ["failures", "Paper"])
    for src, label, paper in (("truth", "simulator ground truth", "-"),
                              ("markers", "ArUco markers, front+side+wrist cameras at 1280x960", "80% (ArUco)")):
        fails: dict[str, int] = {}
        for lay in layouts:
            for k, v in failure_counts(records[(src, lay)]).items():
                fails[k] = fails.get(k, 0) + v
        table.rows.append([label] + [rate(records[(src, lay)]) for lay in layouts]
                          + [", ".join(f"{k}: {v}" for k, v in fails.items()) or "-", paper])
    table.notes.append("Same policies (trained on ground-truth demonstrations) and seeds in both rows. "
                       "Paper, Table 'Ablation Study': ArUco markers 80%, its marker-free pipeline "
                       "(FoundationPose) 70%, 10 real trials each; it has no ground-truth row.")
    return table.write(Path(settings.out), time.time() - t0, records.values(), allow_dirty=settings.allow_dirty)
