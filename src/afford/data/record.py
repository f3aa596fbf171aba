"""Recording scripted demonstrations into a dataset, resumably.

The loop knows nothing about MuJoCo: it drives any world with the simulator's
interface (``reset(seed=, tasks=)``, ``step(X_WE_target, gripper_cmd)``,
``subtask_success(name)``, ``outcome(name)``, optionally ``begin_subtask(name)``; observations with ``t``, ``X_WE``,
``gripper``, ``q``, ``X_WB``, ``tools``, ``affordances``) and a demonstrator
factory ``make_demonstrator(name, rng)`` whose objects have ``act(obs)`` and
``done``. ``afford collect`` passes the simulator's.

Seeds: attempt k uses seed ``seed + k``; failed attempts are logged to
``meta/collect.json`` and retried with the next seed. A resumed recording
continues after the highest seed already tried, so an interrupted and resumed
run stores exactly the episodes (and seeds) an uninterrupted one would have.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from afford.data.episode import EpisodeBuilder
from afford.data.storage import DatasetWriter, collect_log_problem
from afford.sim.rollout import run_episode

COLLECT_LOG = "meta/collect.json"


@dataclass
class RecordResult:
    recorded: list[int] = field(default_factory=list)  # seeds stored this run
    failed: list[tuple[int, str]] = field(default_factory=list)  # (seed, outcome) this run
    existing: int = 0  # successful episodes already there
    total: int = 0  # successful episodes now


def _read_log(root: Path) -> dict | None:
    p = root / COLLECT_LOG
    if not p.exists():
        return None
    try:
        log = json.loads(p.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{p}: invalid JSON ({exc})") from exc
    except OSError as exc:
        raise ValueError(f"{p}: cannot read it ({exc.strerror or exc})") from exc
    problem = collect_log_problem(log)
    if problem:
        raise ValueError(f"{p}: {problem}")
    log.setdefault("attempts", [])
    return log


def _write_log(root: Path, log: dict) -> None:
    p = root / COLLECT_LOG
    tmp = p.with_name(p.name + ".tmp")
    tmp.write_text(json.dumps(log, indent=1))
    os.replace(tmp, p)


def _rgb(images) -> dict:
    """Colour frames only (uint8 H x W x 3); depth maps are not stored."""
    return {k: v for k, v in (images or {}).items()
            if getattr(v, "dtype", None) == np.uint8 and np.ndim(v) == 3 and np.shape(v)[-1] == 3}


def record_episode(env, make_demonstrator, subtask_specs: dict, tasks: Sequence[str], seed: int,
                   fps: float, layout: str = "", images: bool = False, demo: int | None = None,
                   step_budget: float = 1.0):
    """Run one scripted demonstration of ``tasks`` (in order) through the one rollout
    loop (``afford.sim.rollout``: its stopping rule, settle ticks and success);
    returns ``(episode, success)``. Every tick is stored, settle ticks included.

    ``subtask_specs[name]`` needs ``affordance``, ``tool`` and ``max_steps`` (its
    ``instruction``, where it has one, becomes the episode's task string). With ``images`` the
    world is asked to render (``render=True``) and its colour frames are stored as
    video. ``demo = k`` tells the world this is the recording's k-th demonstration
    (``reset(demo=k)``: the simulated world spreads a turned object's yaw over them).
    ``step_budget`` scales every sub-task's ``max_steps`` (a redo takes about twice one
    attempt). A demonstrator with a ``progress_knots(T)`` method labels its segment's
    progress itself (``extra["progress_knots"]``, read by ``Episode.progress``).
    """
    b = EpisodeBuilder(fps, {t: episode_subtask(subtask_specs[t]) for t in tasks})
    t0 = []  # the reset observation's time

    def add(name, obs, X_WE_target, gripper_cmd, _next_obs):
        b.add_step(
            timestamp=float(obs.t) - t0[0], X_WE=obs.X_WE, X_WE_target=X_WE_target,
            gripper=obs.gripper, gripper_cmd=gripper_cmd, tools=obs.tools,
            affordances=obs.affordances, subtask=name, q=getattr(obs, "q", None),
            X_WB=getattr(obs, "X_WB", None),
            images=_rgb(getattr(obs, "images", None)) if images else None,
        )

    actors = {}

    def make_actor(name, rng):
        actors[name] = make_demonstrator(name, rng)
        return actors[name]

    r = run_episode(env, tuple(tasks), seed, make_actor=make_actor,
                    on_reset=lambda obs: t0.append(float(obs.t)), on_step=add,
                    step_kwargs={"render": True} if images else None,
                    max_steps={t: int(subtask_specs[t].max_steps * step_budget) for t in tasks},
                    reset_kwargs=None if demo is None else {"demo": demo})
    if len(b) == 0:
        raise ValueError(f"seed {seed}: the demonstrator of {tasks} produced no steps")
    outcome = "success" if r.success else "; ".join(f"{t}: {o}" for t, o in r.outcomes.items())
    ep = b.finish(tasks=list(tasks), outcome=outcome, success=r.success, layout=layout, seed=seed,
                  extra={"outcomes": r.outcomes})
    # a demonstrator that knows its progress better than the clock (a redo) labels it itself
    knots = {}
    for label, s, e in ep.segments():
        own = getattr(actors.get(label), "progress_knots", None)
        if own is not None and (k := own(e - s)) is not None:
            knots[label] = k
    if knots:
        ep.extra["progress_knots"] = knots
    return ep, r.success


def record_demonstrations(
    out,
    env,
    make_demonstrator: Callable,
    subtask_specs: dict,
    tasks: Sequence[str],
    demos: int,
    fps: float,
    seed: int = 0,
    layout: str = "",
    max_attempts: int | None = None,
    progress: bool = True,
    on_attempt: Callable | None = None,
    images: bool = False,
    spread: bool = False,
    redo_every: int = 0,
    make_redo_demonstrator: Callable | None = None,
    slip: float = 0.0,
) -> RecordResult:
    """Record until ``out`` holds ``demos`` successful episodes of ``tasks`` (resuming).

    Raises ``ValueError`` if ``out`` holds a different recording (other tasks,
    layout or base seed) or when ``max_attempts`` (default ``3 * demos + 10``)
    new attempts did not suffice.

    ``spread``: the attempt for the k-th successful demonstration is reset with ``demo=k``
    (a failed attempt's retry keeps its k), so the world can spread the starts over the
    recording (``afford.sim.TeaWorld.reset``); the log records it, and a resumed recording
    must ask the same.

    ``redo_every = k``: every k-th successful demonstration (the k-th, 2k-th, ...) is recorded
    by ``make_redo_demonstrator(name, rng)`` for the first sub-task, one that shows a redo
    (``afford.sim.RedoDemonstrator``), with twice the step budget; 0, the default: none.

    ``slip``: the most degrees the demonstrators slip the first sub-task's object by
    (``afford.sim.SlipDemonstrator``; the caller's factory does it): logged, and a resumed
    recording must ask the same.
    """
    tasks = list(tasks)
    unknown = [t for t in tasks if t not in subtask_specs]
    if unknown:
        raise ValueError(f"unknown sub-task(s) {unknown}; known: {sorted(subtask_specs)}")
    if int(demos) != demos or demos < 1:
        raise ValueError(f"--demos must be a positive integer, got {demos!r}")
    if int(redo_every) != redo_every or redo_every < 0:
        raise ValueError(f"--redo-every must be a whole number >= 0, got {redo_every!r}")
    if redo_every and make_redo_demonstrator is None:
        raise ValueError("redo_every needs make_redo_demonstrator")
    root = Path(out)
    res = RecordResult()
    with DatasetWriter(root, fps=fps) as w:
        log = _read_log(root)
        # (recordings from before ``spread`` have no such key: read as None, not spread)
        want = {"tasks": tasks, "layout": layout, "seed": int(seed),
                "spread": True if spread else None, "redo_every": int(redo_every) or None,
                "slip": float(slip) or None}
        if log is not None:
            have = {k: log.get(k) for k in want}
            if have != want:
                raise ValueError(f"{root} holds a recording of {have}; asked for {want}: use another --out")
        elif w.episodes:
            prev = {(tuple(r.get("afford/tasks", r["tasks"])), r["layout"]) for r in w.episodes}
            if prev != {(tuple(tasks), layout)}:
                raise ValueError(f"{root} holds episodes of {sorted(prev)}; asked for {(tasks, layout)}")
        if log is None:
            log = dict(want, attempts=[])
        # An episode that landed just before a kill may be missing from the log.
        logged = {a["seed"] for a in log["attempts"]}
        for r in w.episodes:
            if r["seed"] is not None and r["seed"] not in logged:
                log["attempts"].append({"seed": r["seed"], "success": bool(r["success"]),
                                        "outcome": r["outcome"], "steps": r["length"]})
        log["attempts"].sort(key=lambda a: a["seed"])
        tried = [a["seed"] for a in log["attempts"]] + [r["seed"] for r in w.episodes if r["seed"] is not None]
        next_seed = max(tried) + 1 if tried else int(seed)
        res.existing = sum(bool(r["success"]) for r in w.episodes)
        have_n = res.existing
        budget = max_attempts if max_attempts is not None else 3 * demos + 10
        bar = tqdm(total=demos, initial=min(have_n, demos), desc="collect " + ",".join(tasks),
                   unit="demo", disable=not progress)
        attempts = 0
        try:
            while have_n < demos:
                if attempts >= budget:
                    raise ValueError(
                        f"only {have_n}/{demos} successful demos after {attempts} attempts this run "
                        f"(failures: {res.failed[-5:]}); rerun to resume or raise max_attempts"
                    )
                s = next_seed
                redo = bool(redo_every) and have_n % redo_every == redo_every - 1
                try:
                    ep, ok = record_episode(env, _redoing(make_demonstrator, make_redo_demonstrator, tasks[0])
                                            if redo else make_demonstrator, subtask_specs, tasks, s, fps,
                                            layout, images=images, demo=have_n if spread else None,
                                            step_budget=2.0 if redo else 1.0)
                except ValueError as exc:
                    raise ValueError(f"seed {s}: the recorded streams are invalid: {exc}") from exc
                attempts += 1
                next_seed += 1
                if ok:
                    w.add_episode(ep)
                    res.recorded.append(s)
                    have_n += 1
                    bar.update(1)
                else:
                    res.failed.append((s, ep.outcome))
                    bar.set_postfix(retries=len(res.failed))
                log["attempts"].append({"seed": s, "success": bool(ok), "outcome": ep.outcome,
                                        "steps": ep.length})
                _write_log(root, log)
                if on_attempt is not None:
                    on_attempt(s, ok, ep)
        finally:
            bar.close()
        res.total = have_n
    return res


def record_sim_demonstrations(out, env, tasks: Sequence[str], demos: int, spread: bool = True,
                              redo_every: int = 0, slip: float | None = None, **options) -> RecordResult:
    """:func:`record_demonstrations` with the simulator's scripted demonstrators and sub-task
    registry at its control rate: the starts spread where the first sub-task spreads them
    (and ``spread``), every ``redo_every``-th demonstration a redo, and with ``slip`` the first
    sub-task's object slipping as the hand takes it by up to that many degrees (where its
    ``SubTask.slip_at`` says; the sub-tasks it warms up with never slip); ``options`` as there."""
    from afford.sim import (
        CONTROL_DT,
        SUBTASKS,
        make_demonstrator,
        make_recording_demonstrator,
        make_redo_demonstrator,
        slip_degrees,
        spreads_demonstrations,
    )

    tasks = list(tasks)
    slip = slip_degrees(tasks[0], slip) if tasks and tasks[0] in SUBTASKS else 0.0

    def demonstrator(name, rng):
        return make_recording_demonstrator(env, name, rng, slip) if name == tasks[0] else make_demonstrator(name, rng)

    return record_demonstrations(out, env, demonstrator, SUBTASKS, tasks, demos, fps=1.0 / CONTROL_DT,
                                 spread=spread and spreads_demonstrations(tasks), redo_every=redo_every,
                                 make_redo_demonstrator=lambda name, rng: make_redo_demonstrator(env, name, rng, slip),
                                 slip=slip, **options)


def _redoing(make_demonstrator: Callable, make_redo_demonstrator: Callable, task: str) -> Callable:
    """``make_demonstrator``, but ``task`` demonstrated with a redo."""
    return lambda name, rng: (make_redo_demonstrator if name == task else make_demonstrator)(name, rng)


def episode_subtask(spec) -> dict:
    """An episode's sub-task entry from a sub-task spec (``affordance``, ``tool``, and its
    ``instruction`` where it has one: the dataset's task string for it, docs/data.md)."""
    entry = {"affordance": spec.affordance, "tool": spec.tool}
    if getattr(spec, "instruction", None):
        entry["instruction"] = str(spec.instruction)
    return entry
