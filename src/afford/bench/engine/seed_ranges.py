"""The named ranges of evaluation seeds: development seeds and reporting seeds.

Every bench, ``afford run`` and ``afford demo`` evaluate on seeds from
:data:`afford.evaluation.EVAL_SEED0` (100000) on: the *development* seeds, on which every
choice of the simulator, the recipe and the runner was measured and kept or dropped, so
they are no test set any more. The *reporting* seeds, from :data:`REPORT_SEED0` on, are
used by ``afford bench paper`` alone, the command that makes the numbers the README
reports (docs/bench.md, "Seeds"). Every results file states the range its cells used
(``afford.bench.engine.results``).

The constants live here, not in ``afford.evaluation``: that module is a code input of
every evaluated cell (``provenance.CODE_INPUTS``), and naming a range changes no episode.
"""

from __future__ import annotations

from afford.evaluation import EVAL_SEED0

REPORT_SEED0 = 500_000  # reporting seeds: afford bench paper only, never iterated on
# [first, end) of each named range; other seeds (the tests' 200000+, the learning test's
# 700000+, the 300000+ that picked the fast preset) are "other"
SEED_RANGES = {"development": (EVAL_SEED0, 200_000), "reporting": (REPORT_SEED0, 600_000)}


def seed_range_name(seed: int) -> str:
    """``"development"``, ``"reporting"`` (:data:`SEED_RANGES`) or ``"other"``."""
    for name, (lo, hi) in SEED_RANGES.items():
        if lo <= seed < hi:
            return name
    return "other"


def describe_seeds(records) -> str | None:
    """``"100000-100019 (development seeds, 22 cells)"`` for the episodes of cell
    ``records`` (their outcomes' seeds, or the cell's ``seed0`` and episode count), one
    entry per distinct range; None without records."""
    ranges: dict[tuple[int, int], int] = {}
    for r in records:
        seeds = [o["seed"] for o in r.get("outcomes", ()) if "seed" in o]
        if not seeds:
            cell = r.get("cell") or {}
            if "seed0" not in cell:
                continue
            seeds = [cell["seed0"], cell["seed0"] + r.get("episodes", cell.get("episodes", 1)) - 1]
        span = (min(seeds), max(seeds))
        ranges[span] = ranges.get(span, 0) + 1
    if not ranges:
        return None
    return ", ".join(f"{lo}-{hi} ({seed_range_name(lo)} seeds, {n} cell{'s' * (n != 1)})"
                     for (lo, hi), n in sorted(ranges.items()))
