"""``afford bench paper``: every table the README reports about the paper, in one run, on
the reporting seeds.

It composes the other experiments' configs (one *part* each) and runs all their cells
through the engine at once, so that the recordings, the trainings and the evaluations of
every part share the machine's cores and no cell is evaluated twice (Table 1's oriented
base rows are the training-seed table's seed 0, its cup-rearrangement rows the failure
modes' and sample efficiency's 10-demonstration points):

* ``table1``: Table 1, every row x every frame (oriented, minimal rotation, end effector,
  global, non-oriented), ``ind`` and ``ood``;
* ``seeds``: the oriented frame's base rows T1-T7 with training seeds 0, 1, 2;
* ``sample_efficiency``: cup rearrangement, oriented and non-oriented, 10/20/30/50
  demonstrations;
* ``failure_modes``: the failure classes of cup rearrangement, oriented and non-oriented;
* ``robustness``: Table 1's rows and frames on the robustness sets (``start_noise``,
  ``yaw_extrap``, ``sector``), which have no paper column, beside Table 1's ``ind`` cells;
* ``intra_category``: trained on cup 0 and teapot 0, evaluated on the unseen cups and teapots;
* ``disturbance``: T1's cup turned back and T2's saucer pushed (as ``afford bench disturbance
  --subtask T1`` and ``T2``);
* ``moving_base``: cup rearrangement standing and on a moving base;
* on request (``--parts``): ``perception`` (marker tracking renders three cameras at
  1280x960: slow).

Every cell is evaluated on the *reporting* seeds (from
``afford.bench.engine.seed_ranges.REPORT_SEED0``, 500000), which nothing else uses; the
development seeds (100000+) measured every choice that made the code what it is. Before
any work it prints the plan (cells, recordings, trainings, episodes) and an estimate of
its wall time (``afford.bench.engine.plan``); ``--dry-run`` stops there. Like every bench it
resumes from its cache. Each part writes its own folder under ``--out`` (default
``results/paper``) with its cells' records; ``paper.md`` there lists them with the plan,
the estimate and the time it took.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

from afford.bench.common import TASK_GROUPS, Settings, check_counts, check_fields
from afford.bench.engine.seed_ranges import REPORT_SEED0
from afford.errors import InputError
from afford.frames import ALL_REPRESENTATIONS

NAME = "paper"
HELP = ("the README's tables about the paper (Table 1, training seeds, sample efficiency, failure modes, "
        "robustness sets, unseen objects, disturbances, a moving base) in one run on the reporting seeds; "
        "prints the plan and its time first")
# every part the README's results section reports
DEFAULT_PARTS = ("table1", "seeds", "sample_efficiency", "failure_modes", "robustness", "intra_category",
                 "disturbance", "moving_base")
EXTRA_PARTS = ("perception",)
PARTS = DEFAULT_PARTS + EXTRA_PARTS
BASE_ROWS = ("T1", "T2", "T3", "T4", "T5", "T6", "T7")


def _default_reprs() -> tuple[str, ...]:
    from afford.bench.table1 import DEFAULT_REPRS

    return DEFAULT_REPRS


@dataclass(frozen=True)
class PaperConfig:
    parts: tuple[str, ...] = DEFAULT_PARTS
    tasks: tuple[str, ...] = tuple(TASK_GROUPS)  # Table 1's and the robustness sets' rows
    reprs: tuple[str, ...] = field(default_factory=_default_reprs)  # Table 1's columns
    robustness_reprs: tuple[str, ...] = field(default_factory=_default_reprs)
    seeds: tuple[int, ...] = (0, 1, 2)  # training seeds of the oriented base rows
    sample_demos: tuple[int, ...] = (10, 20, 30, 50)
    demos: int = 10  # demonstrations per sub-task (every part but sample efficiency)
    settings: Settings = field(default_factory=lambda: Settings(out="results/paper", seed0=REPORT_SEED0))
    dry_run: bool = False  # print the plan and the estimate, run nothing
    timings_from: tuple[str, ...] = ()  # more caches whose checkpoints and cells time the estimate

    def __post_init__(self):
        check_fields(self, parts=(PARTS, "part"), tasks=(TASK_GROUPS, "task"),
                     reprs=(ALL_REPRESENTATIONS, "representation"),
                     robustness_reprs=(ALL_REPRESENTATIONS, "representation"))
        check_counts(demos=self.demos, sample_demos=tuple(self.sample_demos))
        object.__setattr__(self, "sample_demos", tuple(sorted({int(n) for n in self.sample_demos})))
        seeds = tuple(dict.fromkeys(int(s) for s in self.seeds))
        if not seeds or min(seeds) < 0:
            raise InputError(f"training seeds are whole numbers >= 0, got {self.seeds}")
        object.__setattr__(self, "seeds", seeds)
        object.__setattr__(self, "timings_from", tuple(str(p) for p in self.timings_from))
        if self.settings.seed0 != REPORT_SEED0:
            raise InputError(f"afford bench paper evaluates on the reporting seeds (seed0 {REPORT_SEED0}), "
                             f"got seed0 {self.settings.seed0}; iterate with the other benches, on the "
                             "development seeds")


@dataclass(frozen=True)
class Part:
    name: str
    cells: list  # the cells it evaluates
    run: Callable[[], object]  # writes its results files (every cell cached by then), returns their paths


def parts(config: PaperConfig) -> list[Part]:
    """The parts of ``config``, each with its own results folder under ``settings.out``."""
    from afford.bench import (
        disturbance,
        failure_modes,
        intra_category,
        moving_base,
        perception,
        sample_efficiency,
        seeds,
        table1,
    )
    from afford.sim.catalog import ROBUSTNESS

    def settings(name: str, **changes) -> Settings:
        return replace(config.settings, out=str(Path(config.settings.out) / name), **changes)

    base_rows = tuple(t for t in config.tasks if t in BASE_ROWS) or BASE_ROWS
    configs = {
        "table1": (table1, table1.Table1Config(config.tasks, config.reprs, config.demos, ("ind", "ood"),
                                               settings("table1"))),
        "seeds": (seeds, seeds.SeedsConfig(base_rows, "oriented", config.seeds, config.demos, ("ind", "ood"),
                                           settings("seeds"))),
        "sample_efficiency": (sample_efficiency, sample_efficiency.SampleEfficiencyConfig(
            config.sample_demos, ("oriented", "affordance"), "cup_rearrangement", ("ind", "ood"), "steps",
            settings("sample_efficiency"))),
        "failure_modes": (failure_modes, failure_modes.FailureModesConfig(
            ("oriented", "affordance"), ("ind", "ood"), config.demos, settings("failure_modes"))),
        "intra_category": (intra_category, intra_category.IntraCategoryConfig(
            demos=config.demos, settings=settings("intra_category", episodes=5))),
        "moving_base": (moving_base, moving_base.MovingBaseConfig(demos=config.demos,
                                                                  settings=settings("moving_base"))),
        "perception": (perception, perception.PerceptionConfig(demos=config.demos, settings=settings("perception"))),
    }
    out = []
    for name in config.parts:
        if name == "disturbance":  # both of the paper's kinds: T1's cup turned back, T2's saucer pushed
            from afford.bench.engine.hooks import Disturbance

            kinds = [disturbance.DisturbanceConfig(Disturbance.default(sub), demos=config.demos,
                                                   settings=settings("disturbance")) for sub in ("T1", "T2")]
            out.append(Part(name, [c for k in kinds for c in disturbance.cells(k)],
                            lambda kinds=kinds: tuple(disturbance.run(k) for k in kinds)))
        elif name == "robustness":
            s = settings("robustness")
            # each row's ind cell (Table 1's, shared) beside the sets, so each set reads against it
            layouts = ("ind", *ROBUSTNESS)
            out.append(Part(name, list(table1.representation_cells(s, config.demos, config.tasks,
                                                                   config.robustness_reprs, layouts).values()),
                            lambda s=s, layouts=layouts: table1.representation_table(
                                s, config.demos, "robustness",
                                "Robustness sets: success rates (95% Wilson intervals)", config.tasks,
                                config.robustness_reprs, layouts, paper=None,
                                note="The ind columns are Table 1's cells. "
                                     "The robustness sets have no column in the paper: start_noise perturbs "
                                     "every joint of the homed start, yaw_extrap turns the sugar bowl and the "
                                     "spoon past their demonstrated headings, sector turns the scene about the "
                                     "base (docs/sim.md).")))
        else:
            module, part_config = configs[name]
            out.append(Part(name, module.cells(part_config), lambda m=module, c=part_config: m.run(c)))
    return out


def plan(config: PaperConfig):
    """``(parts, Plan, Estimate)`` of ``config`` in its cache, nothing run."""
    import os

    from afford.bench.engine.plan import estimate, make_plan, read_references

    settings = config.settings
    todo = parts(config)
    the_plan = make_plan(settings.cache, [c for p in todo for c in p.cells], settings.reuse_stale)
    refs = read_references((settings.cache, *config.timings_from))
    workers = settings.workers or max(1, os.cpu_count() or 1)
    return todo, the_plan, estimate(the_plan, refs, workers)


def describe(todo, the_plan, the_estimate, config: PaperConfig) -> list[str]:
    from afford.bench.engine.pipeline import preset_label
    from afford.bench.engine.seed_ranges import seed_range_name

    s = config.settings
    lines = [f"afford bench paper: {len(todo)} parts, evaluation seeds {s.seed0}-{s.seed0 + s.episodes - 1} "
             f"({seed_range_name(s.seed0)} seeds), {s.episodes} episodes a cell, preset {preset_label(s.preset)}, "
             f"cache {s.cache}"]
    lines += [f"  {p.name}: {len(p.cells)} cells -> {Path(s.out) / p.name}" for p in todo]
    lines += the_plan.describe() + the_estimate.describe()
    return lines


def run(config: PaperConfig, say: Callable[[str], None] = print):
    """Print the plan and its estimate; unless ``dry_run``, run every part's cells at once and
    write each part's results and ``paper.md``. Returns the paths written (none for a dry run)."""
    from afford.bench.common import check_output

    t0 = time.time()
    todo, the_plan, the_estimate = plan(config)
    lines = describe(todo, the_plan, the_estimate, config)
    for line in lines:
        say(line)
    if config.dry_run:
        return ()
    settings = config.settings
    check_output(settings.out, settings.allow_dirty)
    records = settings.run_cells(the_plan.cells)
    written = []
    for p in todo:
        paths = p.run()
        written += list(paths) if isinstance(paths, tuple) else [paths]
    return (*written, _summary(config, todo, lines, records, written, time.time() - t0))


def _summary(config: PaperConfig, todo, lines, records, written, wall_s: float) -> Path:
    from afford.bench.engine.results import ResultTable

    out = Path(config.settings.out)
    table = ResultTable("paper", "afford bench paper: the README's tables on the reporting seeds",
                        ["Part", "Cells", "Results file"], keep_cells=False)
    by_part: dict[str, list[Path]] = {}
    for path in written:
        name = Path(path).resolve().relative_to(out.resolve()).parts[0]
        by_part.setdefault(name, []).append(Path(path))
    for p in todo:
        files = ", ".join(f"[{f.relative_to(out)}]({f.relative_to(out)})" for f in by_part.get(p.name, []))
        table.rows.append([p.name, len({c.key for c in p.cells}), files])
    table.notes.append("The plan and the estimate printed before the run began:\n\n```\n" + "\n".join(lines)
                       + "\n```")
    return table.write(out, wall_s, records, allow_dirty=config.settings.allow_dirty)
