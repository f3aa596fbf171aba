"""Evaluation cells and their parallel, resumable execution.

A :class:`Cell` is one entry of a results table: a (composite) task evaluated
with one representation, trained on ``demos`` demonstrations, on one layout.
:func:`run_cells` runs many in three phases -- record every needed dataset,
train every needed policy, evaluate every cell -- each a parallel map over the
unique jobs (so two cells never train the same policy at once). Each finished
cell is written to ``<cache>/cells/<key>.json``; an interrupted bench skips
them when rerun, and trained policies and recordings are reused as well.
"""

from __future__ import annotations

import json
import math
import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path

from afford.bench.pipeline import EVAL_SEED0, NOISE_COPIES, PolicyRecipe
from afford.errors import InputError


@dataclass(frozen=True)
class Cell:
    tasks: tuple[str, ...]
    representation: str
    demos: int = 10
    layout: str = "ind"
    episodes: int = 20
    cup: int = 0  # object variants seen at evaluation
    teapot: int = 0
    train_cup: int = 0  # object variants of the demonstrations
    train_teapot: int = 0
    mobile_base: bool = False
    preset: str = "cpu"
    epochs: int | None = None
    overrides: tuple = ()
    noise_copies: int = NOISE_COPIES
    seed0: int = EVAL_SEED0
    tags: tuple = field(default=(), compare=True)  # free-form labels, e.g. ("keep_steps",)
    # move a sub-task's target object once (afford.bench.disturbance):
    # (at_s, dx_m, dy_m, turn_rad, shift_frame, subtask); () for none
    disturbance: tuple = ()
    on_jump: str = "refuse"  # the safety filter's answer to far targets (compose.SafetyLimits)
    threshold: float | None = None  # progress switch threshold of every sub-task; None: the sim's own

    @property
    def key(self) -> str:
        parts = ["+".join(self.tasks), self.representation, f"{self.demos}d", self.layout,
                 f"{self.episodes}ep", f"c{self.cup}p{self.teapot}", f"tc{self.train_cup}p{self.train_teapot}",
                 self.preset]
        if self.mobile_base:
            parts.append("base")
        if self.epochs:
            parts.append(f"e{self.epochs}")
        if self.noise_copies != NOISE_COPIES:
            parts.append(f"n{self.noise_copies}")
        if self.disturbance:
            at, dx, dy, turn, frame, sub = self.disturbance
            frame = "" if frame == "world" else frame
            sub = "" if sub == "T1" else sub  # T1 was the only one at first: its keys stay
            parts.append(f"dist{sub}{at:g}s{dx * 100:g}x{dy * 100:g}cm{math.degrees(turn):.0f}deg{frame}")
        if self.on_jump != "refuse":
            parts.append(self.on_jump)
        if self.threshold is not None:
            parts.append(f"th{self.threshold:g}")
        parts += [f"{k}{v}" for k, v in self.overrides] + list(self.tags)
        return "-".join(str(p).replace(" ", "").replace("(", "").replace(")", "").replace(",", "x")
                        for p in parts)

    def recipes(self) -> dict[str, PolicyRecipe]:
        tag = "" if (self.train_cup, self.train_teapot) == (0, 0) else f"c{self.train_cup}p{self.train_teapot}"
        return {t: PolicyRecipe(t, self.representation, self.demos, self.preset, self.epochs,
                                noise_copies=self.noise_copies, overrides=self.overrides, data_tag=tag)
                for t in self.tasks}

    def datasets(self) -> dict[str, tuple]:
        """Sub-task -> (tasks, cup, teapot): the recording its policy learns from."""
        return {t: ((t,), self.train_cup, self.train_teapot) for t in self.tasks}


def _demos_job(args):
    cache, (tasks, cup, teapot), demos = args
    from afford.bench.pipeline import ensure_demos, limit_threads

    limit_threads(1)
    return str(ensure_demos(cache, tasks, demos, cup=cup, teapot=teapot, progress=False))


def _train_job(args):
    cache, data_dir, recipe = args
    from afford.bench.pipeline import ensure_policy, limit_threads

    limit_threads(1)
    return str(ensure_policy(cache, data_dir, recipe, progress=False))


def _eval_job(args):
    cache, cell, policy_dirs = args
    from afford.bench.pipeline import evaluate, limit_threads

    limit_threads(1)
    t0 = time.time()
    spec = cell_spec(cell, policy_dirs)
    outcomes, results = evaluate(spec, cell.layout, cell.episodes, seed0=cell.seed0, cup=cell.cup,
                                 teapot=cell.teapot, mobile_base=cell.mobile_base, progress=False,
                                 keep_results="keep_steps" in cell.tags,
                                 perception="markers" if "markers" in cell.tags else "truth",
                                 make_on_tick=tick_hook_factory(cell))
    record = {
        "cell": asdict(cell),
        "key": cell.key,
        "episodes": len(outcomes),
        "successes": sum(o.success for o in outcomes),
        "outcomes": [asdict(o) for o in outcomes],
        "wall_s": time.time() - t0,
    }
    if results:
        record["progress"] = [[(s.t, s.subtask, s.progress) for s in r.steps] for r in results]
    path = Path(cache) / "cells" / f"{cell.key}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(record))
    os.replace(tmp, path)  # a cell is either complete on disk or absent
    return record


def cell_spec(cell: Cell, policy_dirs: dict):
    """The task spec a cell runs: its sub-tasks, policies, switch thresholds and safety mode."""
    from afford.bench.pipeline import make_spec

    thresholds = None if cell.threshold is None else dict.fromkeys(cell.tasks, cell.threshold)
    return make_spec(cell.tasks, {t: Path(p) for t, p in policy_dirs.items()}, cell.representation,
                     thresholds=thresholds, safety={"on_jump": cell.on_jump})


def tick_hook_factory(cell: Cell):
    """Builds each episode's per-tick world manipulation (disturbance, moving base), or None."""
    from functools import partial

    if cell.disturbance:  # move the target object back part-way through a sub-task
        from afford.bench.disturbance import make_disturbance

        at, dx, dy, turn, frame, sub = cell.disturbance
        return partial(make_disturbance, at_s=at, shift=(dx, dy), turn=turn, frame=frame, subtask=sub)
    if "base_motion" in cell.tags:  # drive the mobile base during execution
        from afford.bench.moving_base import make_base_motion

        return make_base_motion
    return None


def _pool(workers: int, backend: str):
    if backend == "ray":
        try:
            from ray.util.multiprocessing import Pool
        except ImportError as exc:
            raise InputError("the ray backend needs Ray: pip install 'afford[ray]'") from exc
        return Pool(processes=workers)  # a Ray cluster if one is configured, else local
    return ProcessPoolExecutor(max_workers=workers)


def _map(fn, jobs, workers: int, desc: str, progress: bool, backend: str = "local"):
    from tqdm import tqdm

    if not jobs:
        return []
    bar = tqdm(total=len(jobs), desc=desc, unit="job", disable=not progress)
    out = []
    if workers <= 1 and backend == "local":
        for j in jobs:
            out.append(fn(j))
            bar.update(1)
    else:
        with _pool(workers, backend) as pool:
            results = pool.imap(fn, jobs) if backend == "ray" else pool.map(fn, jobs)
            for r in results:
                out.append(r)
                bar.update(1)
    bar.close()
    return out


def train_policies(cache, recipes: dict, workers: int | None = None, progress: bool = True,
                   backend: str = "local") -> dict:
    """Train ``{recipe: data_dir}`` in parallel (one torch thread each); ``{recipe: policy_dir}``.

    Worker processes train silently; the bar here follows their epochs through
    the checkpoints they write.
    """
    workers = workers or max(1, (os.cpu_count() or 1))
    jobs = [(str(cache), str(d), r) for r, d in recipes.items()]
    if backend != "local" or workers <= 1 or len(jobs) <= 1:
        return dict(zip(recipes, _map(_train_job, jobs, workers, "train", progress, backend), strict=True))
    from tqdm import tqdm

    from afford.policy import get_preset

    total = sum(r.epochs or get_preset(r.preset).epochs for r in recipes)
    bar = tqdm(total=total, desc=f"train {len(jobs)} policies", unit="epoch", disable=not progress)
    with ProcessPoolExecutor(max_workers=min(workers, len(jobs))) as pool:
        futures = [pool.submit(_train_job, j) for j in jobs]
        while not all(f.done() for f in futures):
            time.sleep(2.0)
            bar.n = sum(_epochs_done(Path(cache) / "policies" / r.name) for r in recipes)
            bar.refresh()
        out = [f.result() for f in futures]
    bar.n = total
    bar.close()
    return dict(zip(recipes, out, strict=True))


def _epochs_done(policy_dir: Path) -> int:
    for name in ("checkpoint", "checkpoint.old"):
        try:
            return int(json.loads((policy_dir / name / "config.json").read_text()).get("epoch", 0))
        except (OSError, ValueError):
            continue
    return 0


def load_cell(cache, cell: Cell) -> dict | None:
    path = Path(cache) / "cells" / f"{cell.key}.json"
    if path.is_file():
        return json.loads(path.read_text())
    return None


def run_cells(cache, cells: list[Cell], workers: int | None = None, progress: bool = True,
              backend: str | None = None) -> list[dict]:
    """Results of ``cells`` in order, computing only those not cached yet.

    ``backend`` is ``"local"`` (processes on this machine) or ``"ray"`` (Ray's
    multiprocessing pool: a cluster when ``RAY_ADDRESS`` points at one; every node
    must see the same ``cache`` folder). Default: ``$AFFORD_BENCH_BACKEND`` or local.
    """
    cache = str(cache)
    backend = backend or os.environ.get("AFFORD_BENCH_BACKEND", "local")
    if backend not in ("local", "ray"):
        raise InputError(f"unknown bench backend {backend!r}; choose 'local' or 'ray'")
    workers = workers or max(1, (os.cpu_count() or 1))
    todo = [c for c in cells if load_cell(cache, c) is None]
    # One recording per (tasks, objects), as long as the largest demo count asks for;
    # each policy then trains on the first ``demos`` episodes of it.
    need: dict[tuple, int] = {}
    for c in todo:
        for d in c.datasets().values():
            need[d] = max(need.get(d, 0), c.demos)
    datasets = sorted(need)
    data_dirs = dict(zip(datasets, _map(_demos_job, [(cache, d, need[d]) for d in datasets], workers,
                                        "record", progress, backend), strict=True))
    recipes = {}
    for c in todo:
        for t, r in c.recipes().items():
            recipes[r] = data_dirs[c.datasets()[t]]
    policy_dirs = train_policies(cache, recipes, workers, progress, backend)
    eval_jobs = [(cache, c, {t: policy_dirs[r] for t, r in c.recipes().items()}) for c in todo]
    _map(_eval_job, eval_jobs, workers, "evaluate", progress, backend)
    return [load_cell(cache, c) for c in cells]
