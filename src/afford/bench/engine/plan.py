"""What a set of cells will cost before it runs: the plan and an estimate of its time.

:func:`make_plan` sorts the cells of one or more experiments the way
:func:`~afford.bench.engine.cells.run_cells` will: the cells already cached (and not
stale), the recordings, trainings and evaluation episodes still to do. :func:`estimate`
turns that into minutes from *timing references*:

* a training's optimiser steps are the preset's arithmetic (epochs x the windows of its
  demonstrations / the batch size); its seconds per step come from the complete
  checkpoints of the reference caches (their ``train_seconds`` and ``step``), scaled by
  the convolution and matmul GFLOP of one step (``afford.policy.network.train_step_gflop``)
  when the reference trained another network;
* an evaluation episode takes what the finished cells of the reference caches took per
  episode (their ``wall_s``): the same tasks in the same frame where there is one, the same
  tasks in another frame, else the sum of the sub-tasks' own rows;
* a demonstration takes :data:`RECORD_S_PER_DEMO`.

Where no reference cache has a number, :data:`FALLBACK` is used: what the cache of
``results/paper/`` recorded (commit 93206ce, the 2-core "AMD EPYC" VM, two workers of one
torch thread, the ``fast`` preset, every frame). Each
phase's wall time is a greedy schedule of its jobs, longest first, on ``workers`` cores.
The estimate says which of its numbers came from where.
"""

from __future__ import annotations

import json
import math
import statistics
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from afford.bench.engine import provenance
from afford.bench.engine.pipeline import (
    PolicyRecipe,
    current_checkpoint,
    demos_dir,
    read_stamp,
    recipe_config,
)

# What the cache of results/paper/ recorded (recordings, trainings and the first 216 cells at
# 93206ce, the rest at 3f8bfaa and 45f04b0, one code hash) on the 2-core AMD EPYC VM, two workers of one
# torch thread each, fast preset, 10 demonstrations with 5 noisy copies: per sub-task, the
# training windows per demonstration and copy and seconds per optimiser step (medians over
# its 61 trainings); per row and frame, seconds per evaluation episode (medians over its
# cells; single sub-task rows include the scripted staging of those before; frames that
# fail run on to their time limits, so their rows differ).
FALLBACK = {
    "windows_per_demo": {"T1": 161.0, "T2": 62.2, "T3": 169.8, "T4": 120.3, "T5": 78.7, "T6": 88.2, "T7": 177.5},
    "s_per_step": {"T1": 0.0162, "T2": 0.0169, "T3": 0.0156, "T4": 0.0184, "T5": 0.0203, "T6": 0.0212,
                   "T7": 0.0203},
    "preset": "fast",
    "network": {"action_dim": 11, "cond_dim": 32},
    "eval_s_per_episode": {  # row -> frame -> seconds
        "T1": {"affordance": 0.98, "end_effector": 1.09, "global": 1.74, "oriented": 1.01, "oriented_paper": 1.25},
        "T2": {"affordance": 1.4, "end_effector": 1.27, "global": 1.47, "oriented": 1.31, "oriented_paper": 1.38},
        "T3": {"affordance": 1.43, "end_effector": 1.64, "global": 2.06, "oriented": 1.25, "oriented_paper": 2.04},
        "T4": {"affordance": 1.59, "end_effector": 1.81, "global": 2.03, "oriented": 1.7, "oriented_paper": 1.9},
        "T5": {"affordance": 2.3, "end_effector": 2.05, "global": 2.39, "oriented": 1.92, "oriented_paper": 1.95},
        "T6": {"affordance": 0.73, "end_effector": 0.82, "global": 0.87, "oriented": 0.64, "oriented_paper": 0.73},
        "T7": {"affordance": 2.86, "end_effector": 2.66, "global": 4.12, "oriented": 1.8, "oriented_paper": 2.35},
        "T1+T2": {"affordance": 1.41, "end_effector": 2.08, "global": 2.33, "oriented": 1.47, "oriented_paper": 2.18},
        "T3+T4+T5": {"affordance": 2.33, "end_effector": 1.8, "global": 2.54, "oriented": 2.77,
                     "oriented_paper": 3.17},
        "T6+T7": {"affordance": 1.94, "end_effector": 1.88, "global": 2.06, "oriented": 1.63, "oriented_paper": 1.79},
        "T1+T2+T3+T4+T5+T6+T7": {"affordance": 4.86, "end_effector": 2.94, "global": 3.32, "oriented": 5.56,
                                 "oriented_paper": 4.1},
    },
}
# Seconds per episode guessed for a sub-task that neither the references nor FALLBACK have run.
UNSEEN_ROW_S = 1.5
FALLBACK_SOURCE = "afford.bench.engine.plan.FALLBACK (the results/paper/ run at 93206ce, 2-core AMD EPYC VM)"
RECORD_S_PER_DEMO = 1.0  # afford demo at cc8ff0e recorded 10 scripted T1+T2 demonstrations in 10 s


@dataclass
class Plan:
    """The unique cells of a run and what of them is still to do."""

    cells: list  # unique cells, in order
    cached: list  # of them, those with a usable record
    todo: list  # those to evaluate
    recordings: dict  # (tasks, cup, teapot, image size, redo_every) -> demonstrations, for those not complete yet
    trainings: list  # PolicyRecipe -> to train
    trained: int  # policies the todo cells need that are complete already

    @property
    def episodes(self) -> int:
        return sum(c.episodes for c in self.todo)

    def describe(self) -> list[str]:
        demos = sum(self.recordings.values())
        return [f"cells: {len(self.cells)} ({len(self.cached)} cached, {len(self.todo)} to evaluate: "
                f"{self.episodes} episodes)",
                f"recordings: {len(self.recordings)} to make ({demos} scripted demonstrations)",
                f"trainings: {len(self.trainings)} policies to train ({self.trained} the cells need are trained "
                "already)"]


def make_plan(cache, cells, reuse_stale: bool = False) -> Plan:
    """What :func:`~afford.bench.engine.cells.run_cells` would do with ``cells`` in ``cache``."""
    from afford.bench.engine.cells import usable_cell

    unique = list({c.key: c for c in cells}.values())
    cached = [c for c in unique if usable_cell(cache, c, reuse_stale) is not None]
    done = {c.key for c in cached}
    todo = [c for c in unique if c.key not in done]
    need: dict[tuple, int] = {}
    recipes: dict = {}
    for c in todo:
        for t, d in c.datasets().items():
            need[d] = max(need.get(d, 0), c.demos)
            recipes.setdefault(c.recipes()[t], d)
    recordings = {d: n for d, n in need.items() if not _recorded(cache, d, n, reuse_stale)}
    trainings = [r for r in recipes if not _trained(cache, r, reuse_stale)]
    return Plan(unique, cached, todo, recordings, trainings, len(recipes) - len(trainings))


def _recorded(cache, dataset, demos: int, reuse_stale: bool) -> bool:
    from afford.bench.engine.pipeline import demos_stamp_path
    from afford.data.storage import read_episodes_meta

    tasks, cup, teapot, images, redo_every = dataset
    out = demos_dir(cache, tasks, cup=cup, teapot=teapot, images=images, redo_every=redo_every)
    if not reuse_stale and provenance.is_stale(read_stamp(demos_stamp_path(out)), "recording"):
        return False
    try:
        rows = read_episodes_meta(out)
    except Exception:  # an unreadable recording is made again
        return False
    return sum(bool(r["success"]) for r in rows if list(r.get("afford/tasks", r["tasks"])) == list(tasks)) >= demos


def _trained(cache, recipe: PolicyRecipe, reuse_stale: bool) -> bool:
    return bool(current_checkpoint(Path(cache) / "policies" / recipe.name, reuse_stale).get("complete"))


# --- timing references ---------------------------------------------------------------------


@dataclass
class References:
    """Timings read from finished artefacts of one or more caches."""

    caches: list[str] = field(default_factory=list)
    windows_per_demo: dict = field(default_factory=dict)  # task -> [windows per demonstration and copy]
    s_per_gflop: dict = field(default_factory=dict)  # task -> [training seconds per step-GFLOP]
    network: dict = field(default_factory=dict)  # task -> a reference network's dims (action_dim, cond_dim)
    eval_s: dict = field(default_factory=dict)  # (tasks, representation) -> [seconds per episode]
    trainings: int = 0
    cells: int = 0


def read_references(caches) -> References:
    """The timings of every complete checkpoint (stale ones too: a stale policy took as long)
    and every finished cell in ``caches`` (folders that do not exist are skipped)."""
    refs = References()
    for cache in caches:
        root = Path(cache)
        if not root.is_dir():
            continue
        refs.caches.append(str(cache))
        for path in sorted(root.glob("policies/*/checkpoint/config.json")):
            try:
                c = json.loads(path.read_text())
                task, steps, seconds = c["task"], int(c["step"]), float(c["train_seconds"])
                copies = 1 + int(c["train"]["data"].get("noise_copies", 0))
                per_demo = c["num_windows"] / (int(c["demos"]) * copies)
                step_gflop = _gflop(c["network"], int(c["train"]["batch_size"]))
            except (OSError, ValueError, KeyError, TypeError):
                continue
            # an image policy's step is mostly its encoders', which the denoiser's GFLOP leave out
            if not c.get("complete") or steps < 1 or seconds <= 0 or c.get("vision"):
                continue
            refs.windows_per_demo.setdefault(task, []).append(per_demo)
            refs.s_per_gflop.setdefault(task, []).append(seconds / steps / step_gflop)
            refs.network.setdefault(task, {k: c["network"][k] for k in ("action_dim", "cond_dim")})
            refs.trainings += 1
        for path in sorted(root.glob("cells/*.json")):
            try:
                r = json.loads(path.read_text())
                key = ("+".join(r["cell"]["tasks"]), r["cell"]["representation"])
                per_episode = float(r["wall_s"]) / int(r["episodes"])
            except (OSError, ValueError, KeyError, TypeError, ZeroDivisionError):
                continue
            refs.eval_s.setdefault(key, []).append(per_episode)
            refs.cells += 1
    return refs


_GFLOP: dict = {}


def _gflop(network: dict, batch_size: int) -> float:
    from afford.policy.network import train_step_gflop

    key = (json.dumps(network, sort_keys=True), batch_size)
    if key not in _GFLOP:
        _GFLOP[key] = train_step_gflop(network, batch_size)
    return _GFLOP[key]


@dataclass
class Estimate:
    """Seconds of wall time per phase on ``workers`` cores, the core-seconds beneath them, and
    where each number came from."""

    workers: int
    wall_s: dict  # phase -> seconds
    core_s: dict  # phase -> seconds of one core
    sources: list[str]

    @property
    def total_s(self) -> float:
        return sum(self.wall_s.values())

    def describe(self) -> list[str]:
        phases = ", ".join(f"{p} {_minutes(self.wall_s[p])} ({_minutes(self.core_s[p])} of one core)"
                           for p in self.wall_s)
        return ([f"estimated wall time on {self.workers} worker{'s' * (self.workers != 1)}: "
                 f"{_minutes(self.total_s)} ({phases})"]
                + [f"  derived from: {s}" for s in self.sources])


def _minutes(seconds: float) -> str:
    return f"{seconds / 3600:.1f} h" if seconds >= 5400 else f"{seconds / 60:.1f} min"


def schedule(durations, workers: int) -> float:
    """The makespan of ``durations`` on ``workers`` cores, longest first onto the least loaded."""
    loads = [0.0] * max(1, workers)
    for d in sorted(durations, reverse=True):
        i = loads.index(min(loads))
        loads[i] += d
    return max(loads)


def training_seconds(recipe: PolicyRecipe, refs: References, notes: Counter) -> float:
    """Seconds of one core to train ``recipe``: steps from the preset's arithmetic, seconds per
    step-GFLOP from ``refs`` (else :data:`FALLBACK`)."""
    config = recipe_config(recipe)
    per_demo = refs.windows_per_demo.get(recipe.task)
    if per_demo:
        windows_per_demo = statistics.median(per_demo)
        notes.update(("windows",))
    else:
        windows_per_demo = FALLBACK["windows_per_demo"].get(recipe.task, max(FALLBACK["windows_per_demo"].values()))
        notes.update(("fallback windows",))
    windows = windows_per_demo * recipe.demos * (1 + recipe.noise_copies)
    steps = config.epochs * math.ceil(windows / config.batch_size)
    dims = refs.network.get(recipe.task) or FALLBACK["network"]
    step_gflop = _gflop(_network_dict(config, dims), config.batch_size)
    per_gflop = refs.s_per_gflop.get(recipe.task)
    if per_gflop:
        notes.update(("train speed",))
        return steps * step_gflop * statistics.median(per_gflop)
    notes.update(("fallback train speed",))
    base = _network_dict(recipe_config(PolicyRecipe(recipe.task, recipe.representation, 10, FALLBACK["preset"])),
                         FALLBACK["network"])
    s_per_step = FALLBACK["s_per_step"].get(recipe.task, max(FALLBACK["s_per_step"].values()))
    return steps * s_per_step * step_gflop / _gflop(base, get_batch(FALLBACK["preset"]))


def get_batch(preset: str) -> int:
    from afford.policy import get_preset

    return get_preset(preset).batch_size


def _network_dict(config, dims: dict) -> dict:
    from dataclasses import asdict

    net = config.network(action_dim=int(dims["action_dim"]), cond_dim=int(dims["cond_dim"]))
    return net if isinstance(net, dict) else asdict(net)


def evaluation_seconds(cell, refs: References, notes: Counter) -> float:
    """Seconds of one core to evaluate ``cell``."""
    tasks = "+".join(cell.tasks)
    per_episode, note = _episode_seconds(tasks, cell.representation, refs)
    if note is None:  # the sum of the sub-tasks' own rows (each staged on its own: an overestimate)
        note = "eval sum of rows"
        rows = (_episode_seconds(t, cell.representation, refs)[0] for t in cell.tasks)
        per_episode = sum(UNSEEN_ROW_S if s is None else s for s in rows)
    notes.update((note,))
    return per_episode * cell.episodes


def _episode_seconds(tasks: str, representation: str, refs: References) -> tuple[float | None, str | None]:
    """Seconds per episode of ``tasks`` in ``representation`` and the :data:`NOTES` key saying
    where the number came from: the references' same frame, their other frames, else
    :data:`FALLBACK`; ``(None, None)`` where none of them has the row."""
    same = refs.eval_s.get((tasks, representation))
    if same:
        return statistics.median(same), "eval same frame"
    other = [v for (t, _), vs in refs.eval_s.items() if t == tasks for v in vs]
    if other:
        return statistics.median(other), "eval other frame"
    per_frame = FALLBACK["eval_s_per_episode"].get(tasks)
    if per_frame is None:
        return None, None
    if representation in per_frame:
        return per_frame[representation], "fallback eval"
    return per_frame["oriented"], "fallback eval other frame"


NOTES = {
    "windows": "training windows per demonstration: the reference checkpoints' num_windows",
    "fallback windows": f"training windows per demonstration: {FALLBACK_SOURCE}",
    "train speed": "training seconds per step: the reference checkpoints' train_seconds / step, scaled by "
                   "each network's step GFLOP",
    "fallback train speed": f"training seconds per step: {FALLBACK_SOURCE}, scaled by each network's step GFLOP "
                            "against the fast preset's",
    "eval same frame": "evaluation seconds per episode: the reference cells of the same tasks and frame",
    "eval other frame": "evaluation seconds per episode: reference cells of the same tasks in ANOTHER frame "
                        "(frames that fail more run to their time limits: an underestimate for them)",
    "fallback eval": f"evaluation seconds per episode: {FALLBACK_SOURCE}, the same tasks and frame",
    "fallback eval other frame": f"evaluation seconds per episode: {FALLBACK_SOURCE}, the oriented frame's (frames "
                                 "that fail more run to their time limits: an underestimate for them)",
    "eval sum of rows": "evaluation seconds per episode: the sum of the sub-tasks' own rows (an overestimate)",
}


def estimate(plan: Plan, refs: References, workers: int) -> Estimate:
    """Wall time of ``plan`` on ``workers`` cores, from ``refs`` (and :data:`FALLBACK`)."""
    notes: Counter = Counter()
    record = [n * RECORD_S_PER_DEMO for n in plan.recordings.values()]
    train = [training_seconds(r, refs, notes) for r in plan.trainings]
    evaluate = [evaluation_seconds(c, refs, notes) for c in plan.todo]
    core = {"record": sum(record), "train": sum(train), "evaluate": sum(evaluate)}
    wall = {"record": schedule(record, workers), "train": schedule(train, workers),
            "evaluate": schedule(evaluate, workers)}
    where = (f"{refs.trainings} checkpoints and {refs.cells} cells in {', '.join(refs.caches)}" if refs.caches
             else "no reference cache")
    sources = [f"timing references: {where}"]
    sources += [f"{NOTES[n]} ({notes[n]} {'cells' if 'eval' in n else 'trainings'})" for n in NOTES if n in notes]
    if plan.recordings:
        sources.append(f"recording: {RECORD_S_PER_DEMO:g} s a demonstration (afford demo at cc8ff0e recorded "
                       "10 in 10 s)")
    sources.append("steps: epochs x ceil(windows / batch size) of each recipe's preset; each phase scheduled "
                   "longest job first on the workers; the machine is assumed otherwise idle")
    return Estimate(workers, wall, core, sources)
