"""Evaluation cells and their parallel, resumable execution.

A :class:`Cell` is one entry of a results table: a (composite) task evaluated
with one representation, trained on ``demos`` demonstrations, on one layout.
:func:`run_cells` runs many in three phases -- record every needed dataset,
train every needed policy, evaluate every cell -- each a parallel map over the
unique jobs (so two cells never train the same policy at once). Each finished
cell is written to ``<cache>/cells/<key>.json`` with its provenance
(``afford.bench.engine.provenance``: commit, dirty flag and diff hash, machine, its own
evaluation time, the hash of its code inputs); an interrupted bench skips them when
rerun, and trained policies and recordings are reused as well. A cell whose code
inputs changed since is evaluated again unless ``reuse_stale``.
"""

from __future__ import annotations

import json
import math
import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path

from afford.bench.engine import provenance
from afford.bench.engine.hooks import BaseMotion, Disturbance
from afford.bench.engine.pipeline import (
    NOISE_COPIES,
    PolicyRecipe,
    current_checkpoint,
    read_stamp,
    write_json_atomic,
)
from afford.errors import InputError
from afford.evaluation import EVAL_SEED0, PERCEPTION_SOURCES

RAY_RETRIES = 3  # a job whose worker process dies is run again this many times



@dataclass(frozen=True)
class Cell:
    """Everything that decides a cell's numbers; all of it goes into :attr:`key`."""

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
    preset: str | None = None  # None: each sub-task's own (bench.engine.pipeline.default_preset)
    epochs: int | None = None
    # instead of epochs: this share of each sub-task's own (sample efficiency's equal-step
    # budget, where T1, T4 and the rest train different epochs)
    epochs_share: float | None = None
    overrides: tuple[tuple[str, object], ...] = ()  # extra TrainConfig fields, e.g. tiny test networks
    noise_copies: int = NOISE_COPIES
    train_seed: int = 0  # seed of the sub-policies' training: initial weights, batches, noisy copies
    seed0: int = EVAL_SEED0  # seed of the first evaluation episode
    perception: str = "truth"  # afford.evaluation.PERCEPTION_SOURCES
    disturbance: Disturbance | None = None  # move a sub-task's target object once
    base_motion: BaseMotion | None = None  # drive the mobile base during execution
    on_jump: str = "clamp"  # the safety filter's answer to far targets (compose.SafetyLimits' default)
    threshold: float | None = None  # progress switch threshold of every sub-task; None: the sim's own
    keep_steps: bool = False  # store every step's predicted progress in the record
    # (sub-task, seconds) it may run, replacing its spec's time limit (the disturbance bench's
    # --time-limit: a redo after a disturbance takes longer than one attempt)
    time_limits: tuple[tuple[str, float], ...] = ()
    # every k-th demonstration of a sub-task that has a redo (SubTask.redo_at: T1) shows one
    # (afford collect --redo-every); 0: none
    redo_every: int = 0

    def __post_init__(self):
        object.__setattr__(self, "tasks", tuple(self.tasks))
        object.__setattr__(self, "overrides", tuple((str(k), _frozen(v)) for k, v in self.overrides))
        if self.threshold is not None:  # 1 and 1.0 are one cell
            object.__setattr__(self, "threshold", float(self.threshold))
        if self.perception not in PERCEPTION_SOURCES:
            raise InputError(f"perception must be one of {PERCEPTION_SOURCES}, got {self.perception!r}")
        from afford.compose.spec import (
            ON_JUMP,  # here: building the CLI parser need not load compose
        )

        if self.on_jump not in ON_JUMP:
            raise InputError(f"on_jump must be one of {ON_JUMP}, got {self.on_jump!r}")
        if self.episodes < 1 or self.demos < 1:
            raise InputError(f"a cell needs >= 1 episode and demonstration, got {self.episodes}, {self.demos}")
        if self.train_seed < 0:
            raise InputError(f"a training seed is a whole number >= 0, got {self.train_seed}")
        if self.epochs_share is not None:
            if self.epochs is not None or not 0 < self.epochs_share <= 1:
                raise InputError(f"an epochs share lies in (0, 1] and goes without epochs, got {self.epochs_share} "
                                 f"with epochs {self.epochs}")
            object.__setattr__(self, "epochs_share", float(self.epochs_share))
        if int(self.redo_every) != self.redo_every or self.redo_every < 0:
            raise InputError(f"redo_every is a whole number >= 0, got {self.redo_every}")
        if self.base_motion is not None and not self.mobile_base:
            raise InputError("base_motion needs mobile_base=True")
        from afford.frames import IMAGE_REPRESENTATIONS
        from afford.policy.config import PRESETS

        if self.preset in PRESETS and (PRESETS[self.preset].vision is None) == (
                self.representation in IMAGE_REPRESENTATIONS):
            raise InputError(f"representation {self.representation!r} and preset {self.preset!r} do not go "
                             "together: an image-based policy trains with a preset that has an image encoder "
                             "(image, image_resnet), every other one without")
        if self.disturbance is not None and self.disturbance.subtask not in self.tasks:
            raise InputError(f"the disturbance of {self.disturbance.subtask} needs it among the tasks {self.tasks}")
        limits = tuple((str(t), float(v)) for t, v in self.time_limits)
        for t, v in limits:
            if t not in self.tasks or not (math.isfinite(v) and v > 0):
                raise InputError(f"a time limit is a sub-task among {self.tasks} and seconds > 0, got {t!r}: {v}")
        object.__setattr__(self, "time_limits", limits)

    def identity(self) -> dict:
        """The cell as plain JSON data (what its record stores and its key hashes)."""
        identity = json.loads(json.dumps(asdict(self)))
        # cells measured before these were selectable keep their keys
        if not self.train_seed:
            del identity["train_seed"]
        if not self.time_limits:
            del identity["time_limits"]
        if not self.redo_every:
            del identity["redo_every"]
        if self.epochs_share is None:
            del identity["epochs_share"]
        return identity

    @property
    def key(self) -> str:
        """A readable prefix and a hash of every field: two cells that could give different
        numbers never share a key, and a new field cannot be forgotten."""
        import hashlib

        digest = hashlib.sha256(json.dumps(self.identity(), sort_keys=True).encode()).hexdigest()[:12]
        return f"{'+'.join(self.tasks)}-{self.representation}-{self.demos}d-{self.layout}-{self.episodes}ep-{digest}"

    def recipes(self) -> dict[str, PolicyRecipe]:
        objects = "" if (self.train_cup, self.train_teapot) == (0, 0) else f"c{self.train_cup}p{self.train_teapot}"

        def tag(t):
            redo = self.redo(t)
            return "-".join(x for x in (objects, f"redo{redo}" if redo else "") if x)

        def epochs(t):
            if self.epochs_share is None:
                return self.epochs
            own = PolicyRecipe(t, self.representation, self.demos, self.preset).train_epochs
            return max(1, round(own * self.epochs_share))

        return {t: PolicyRecipe(t, self.representation, self.demos, self.preset, epochs(t),
                                seed=self.train_seed, noise_copies=self.noise_copies, overrides=self.overrides,
                                data_tag=tag(t))
                for t in self.tasks}

    def epochs_shown(self) -> int | str:
        """The epochs its sub-policies train, for a table: one number, or each distinct one
        in the order of its sub-tasks ("120/90")."""
        trains = list(dict.fromkeys(r.train_epochs for r in self.recipes().values()))
        return trains[0] if len(trains) == 1 else "/".join(map(str, trains))

    def redo(self, task: str) -> int:
        """``redo_every`` where ``task`` has a redo demonstration, else 0."""
        from afford.sim import SUBTASKS

        return self.redo_every if SUBTASKS[task].redo_at is not None else 0

    def datasets(self) -> dict[str, tuple]:
        """Sub-task -> (tasks, cup, teapot, image size, redo_every): the recording its policy
        learns from (with camera frames of that (height, width) for an image-based policy,
        else ``()``; every ``redo_every``-th demonstration a redo, 0: none)."""
        return {t: ((t,), self.train_cup, self.train_teapot, self.image_size, self.redo(t)) for t in self.tasks}

    @property
    def image_size(self) -> tuple[int, ...]:
        """(height, width) of the camera frames its policies see; ``()`` where they see none."""
        from afford.bench.engine.pipeline import recipe_config

        vision = recipe_config(next(iter(self.recipes().values()))).vision
        return () if vision is None else tuple(vision.image_size)

    def make_on_tick(self):
        """Builds each episode's per-tick world manipulation (disturbance, moving base), or None."""
        hooks = [h for h in (self.disturbance, self.base_motion) if h is not None]
        if not hooks:
            return None

        def make():
            ticks = [h() for h in hooks]

            def on_tick(env, obs):
                for tick in ticks:
                    tick(env, obs)
                    if getattr(tick, "disturbed_at", None) is not None:
                        on_tick.disturbed_at = tick.disturbed_at  # evaluate() records it

            on_tick.disturbed_at = None
            return on_tick

        return make


def _frozen(value):
    return tuple(_frozen(v) for v in value) if isinstance(value, (list, tuple)) else value


def _demos_job(args):
    cache, (tasks, cup, teapot, images, redo_every), demos, reuse_stale = args
    from afford.bench.engine.pipeline import ensure_demos, limit_threads

    limit_threads(1)
    return str(ensure_demos(cache, tasks, demos, cup=cup, teapot=teapot, progress=False, reuse_stale=reuse_stale,
                            images=images, redo_every=redo_every))


def _train_job(args):
    cache, data_dir, recipe, reuse_stale = args
    from afford.bench.engine.pipeline import ensure_policy, limit_threads

    limit_threads(1)
    return str(ensure_policy(cache, data_dir, recipe, progress=False, reuse_stale=reuse_stale))


def _eval_job(args):
    cache, cell, policy_dirs, reuse_stale = args
    from afford.bench.engine.pipeline import limit_threads
    from afford.evaluation import evaluate

    # Another bench on the same cache may have evaluated this cell since this one made its
    # list (a second invocation using the core the last training left idle): take its record.
    done = usable_cell(cache, cell, reuse_stale)
    if done is not None:
        return done
    limit_threads(1)
    t0 = time.time()
    spec = cell_spec(cell, policy_dirs)

    def run(episodes, seed0, on_episode):
        evaluate(spec, cell.layout, episodes, seed0=seed0, cup=cell.cup, teapot=cell.teapot,
                 mobile_base=cell.mobile_base, progress=False, perception=cell.perception,
                 make_on_tick=cell.make_on_tick(), on_episode=on_episode)

    outcomes, results, unstaged = _evaluate_stageable(cell, run)
    wall_s = time.time() - t0
    record = {
        "cell": cell.identity(),
        "key": cell.key,
        "episodes": len(outcomes),
        "successes": sum(o.success for o in outcomes),
        "outcomes": [asdict(o) for o in outcomes],
        "wall_s": wall_s,
        "provenance": provenance.stamp("evaluation", wall_s=round(wall_s, 2), policies={
            t: read_stamp(Path(p) / "provenance.json") for t, p in policy_dirs.items()}),
    }
    if unstaged:
        record["unstaged"] = unstaged
    if cell.keep_steps:
        record["progress"] = [[(s.t, s.subtask, s.progress) for s in r.steps] for r in results]
    # complete on disk or absent, even with two benches finishing one cell
    write_json_atomic(Path(cache) / "cells" / f"{cell.key}.json", record)
    return record


def _evaluate_stageable(cell: Cell, run) -> tuple[list, list, list[dict]]:
    """``(outcomes, run results, unstaged starts)`` of the cell's episodes, run through
    ``run(episodes, seed0, on_episode)``.

    A start the simulator cannot stage (every layout its seed draws defeats the earlier
    sub-tasks' demonstrators in the warm-up) says nothing about the policy under test: it
    is left out of the cell and listed, with the simulator's reason, so one such seed does
    not cost the cell and the run. Every other episode is the one a single call would give
    (an episode is a pure function of its seed)."""
    from afford.sim.episode import StagingError  # the simulator loads where cells run

    outcomes, results, unstaged = [], [], []

    def keep(outcome, result):
        outcomes.append(outcome)
        if cell.keep_steps:
            results.append(result)

    seed, end = cell.seed0, cell.seed0 + cell.episodes
    while seed < end:
        ran = len(outcomes)
        try:
            run(end - seed, seed, keep)
            break
        except StagingError as exc:
            failed = seed + len(outcomes) - ran
            if exc.seed != failed:  # not this cell's next start: something else went wrong
                raise
            unstaged.append({"seed": failed, "reason": str(exc)})
            seed = failed + 1
    if not outcomes:
        raise RuntimeError(f"none of the {cell.episodes} starts of cell {cell.key} could be staged: "
                           f"{unstaged[0]['reason']}")
    return outcomes, results, unstaged


def cell_spec(cell: Cell, policy_dirs: dict):
    """The task spec a cell runs: its sub-tasks, policies, switch thresholds, time limits and
    safety mode."""
    from afford.evaluation import make_spec

    thresholds = None if cell.threshold is None else dict.fromkeys(cell.tasks, cell.threshold)
    return make_spec(cell.tasks, {t: Path(p) for t, p in policy_dirs.items()}, cell.representation,
                     thresholds=thresholds, safety={"on_jump": cell.on_jump}, time_limits=dict(cell.time_limits))


def _ray():
    try:
        import ray
    except ImportError as exc:
        raise InputError("the ray backend needs Ray: pip install 'afford[ray]'") from exc
    if not ray.is_initialized():
        # RAY_ADDRESS, else a cluster started on this machine with `ray start`, else a local one
        ray.init(log_to_driver=False)
    return ray


def _call(fn, job):
    return fn(job)


def _map(fn, jobs, workers: int, desc: str, progress: bool, backend: str = "local"):
    """``[fn(j) for j in jobs]`` in parallel. On Ray every job is a task with one CPU that is
    run again (up to :data:`RAY_RETRIES` times) when its worker process dies. A Python error
    in a job is not retried, and it does not stop the others: every job runs (each finished
    cell is on disk), then the first error is raised, with a note of how many jobs failed."""
    from concurrent.futures import as_completed

    from tqdm import tqdm

    if not jobs:
        return []
    bar = tqdm(total=len(jobs), desc=desc, unit="job", disable=not progress)
    out, errors = [None] * len(jobs), {}

    def settle(i, get):
        try:
            out[i] = get()
        except Exception as exc:  # noqa: BLE001 -- kept, and raised once the other jobs are done
            errors[i] = exc
        bar.update(1)

    if backend == "ray":
        ray = _ray()
        task = ray.remote(num_cpus=1, max_retries=RAY_RETRIES, retry_exceptions=False)(_call)
        fn_ref = ray.put(fn)
        refs = [task.remote(fn_ref, j) for j in jobs]
        index = {ref: i for i, ref in enumerate(refs)}
        pending = list(refs)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                settle(index[ref], lambda ref=ref: ray.get(ref))
    elif workers <= 1:
        for i, j in enumerate(jobs):
            settle(i, lambda j=j: fn(j))
    else:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            futures = {pool.submit(fn, j): i for i, j in enumerate(jobs)}
            for f in as_completed(futures):
                settle(futures[f], f.result)
    bar.close()
    if errors:
        first = errors[min(errors)]  # raised as it is, so that the CLI still tells bad input apart
        first.add_note(f"{len(errors)} of {len(jobs)} {desc} jobs failed; the others finished")
        raise first
    return out


def train_policies(cache, recipes: dict, workers: int | None = None, progress: bool = True,
                   backend: str = "local", reuse_stale: bool = False) -> dict:
    """Train ``{recipe: data_dir}`` in parallel (one torch thread each); ``{recipe: policy_dir}``.

    Worker processes train silently; the bar here follows their epochs through
    the checkpoints they write.
    """
    workers = workers or max(1, (os.cpu_count() or 1))
    jobs = [(str(cache), str(d), r, reuse_stale) for r, d in recipes.items()]
    if backend != "local" or workers <= 1 or len(jobs) <= 1:
        return dict(zip(recipes, _map(_train_job, jobs, workers, "train", progress, backend), strict=True))
    from tqdm import tqdm

    total = sum(r.train_epochs for r in recipes)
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
    return int(current_checkpoint(policy_dir).get("epoch", 0))


def load_cell(cache, cell: Cell) -> dict | None:
    """The cached record of ``cell``, or None (absent, unreadable, or made for another cell)."""
    path = Path(cache) / "cells" / f"{cell.key}.json"
    try:
        record = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return record if record.get("cell") == cell.identity() else None


def usable_cell(cache, cell: Cell, reuse_stale: bool = False) -> dict | None:
    """The cached record of ``cell`` if it stands as it is: evaluated by today's code (by any
    code, with ``reuse_stale``); None if the cell must be evaluated (again)."""
    record = load_cell(cache, cell)
    if record is None or (not reuse_stale and provenance.is_stale(record.get("provenance"), "evaluation")):
        return None
    return record


def run_cells(cache, cells: list[Cell], workers: int | None = None, progress: bool = True,
              backend: str | None = None, reuse_stale: bool = False) -> list[dict]:
    """Results of ``cells`` in order, computing only those not cached yet.

    A cached cell whose code inputs changed since it was evaluated (its stamp's
    ``source_sha256``) is evaluated again -- and stale recordings and policies are
    made again -- unless ``reuse_stale``; a stale record that is reused comes back
    with ``"reused_stale": True`` so that the results file says so.

    ``backend`` is ``"local"`` (processes on this machine) or ``"ray"`` (one Ray task per
    job: a cluster when ``RAY_ADDRESS`` points at one or ``ray start`` started one here;
    every node must see the same ``cache`` folder and the same afford source). Default:
    ``$AFFORD_BENCH_BACKEND`` or local.
    """
    cache = str(cache)
    backend = backend or os.environ.get("AFFORD_BENCH_BACKEND", "local")
    if backend not in ("local", "ray"):
        raise InputError(f"unknown bench backend {backend!r}; choose 'local' or 'ray'")
    workers = workers or max(1, (os.cpu_count() or 1))
    todo_cells = list({c.key: c for c in cells if usable_cell(cache, c, reuse_stale) is None}.values())
    # One recording per (tasks, objects), as long as the largest demo count asks for;
    # each policy then trains on the first ``demos`` episodes of it.
    need: dict[tuple, int] = {}
    for c in todo_cells:
        for d in c.datasets().values():
            need[d] = max(need.get(d, 0), c.demos)
    datasets = sorted(need)
    data_dirs = dict(zip(datasets, _map(_demos_job, [(cache, d, need[d], reuse_stale) for d in datasets], workers,
                                        "record", progress, backend), strict=True))
    recipes = {}
    for c in todo_cells:
        for t, r in c.recipes().items():
            recipes[r] = data_dirs[c.datasets()[t]]
    policy_dirs = train_policies(cache, recipes, workers, progress, backend, reuse_stale)
    eval_jobs = [(cache, c, {t: policy_dirs[r] for t, r in c.recipes().items()}, reuse_stale) for c in todo_cells]
    _map(_eval_job, eval_jobs, workers, "evaluate", progress, backend)
    records = []
    for c in cells:
        record = load_cell(cache, c)
        if record is None:
            raise RuntimeError(f"cell {c.key} was evaluated but its record is missing from {cache}/cells")
        if provenance.is_stale(record.get("provenance"), "evaluation"):
            record["reused_stale"] = True
        records.append(record)
    return records
