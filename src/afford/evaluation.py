"""Evaluating a composed task on the simulated tea world: seeded episodes, outcome classes.

This is the loop behind ``afford run``, ``afford demo`` and every ``afford bench`` cell:
it loads a spec's sub-policies, runs them through :class:`afford.compose.TaskRunner` on
:class:`afford.robots.SimRobot`, and classes each episode by the simulator's predicates.
It sits above compose, robots, sim and perception and below bench and cli, so that the
application's run loop does not live inside the experiments.

Evaluation episodes use seeds from :data:`EVAL_SEED0` on, disjoint from the
demonstration seeds (from ``DEMO_SEED0``), and the same seeds for every representation.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from afford.compose.robot import PolicyWrapper  # numpy only: the runner loads where it runs

EVAL_SEED0 = 100_000
DEMO_SEED0 = 0
PERCEPTION_SOURCES = ("truth", "markers")
MARKER_CAMERAS = ("front", "side", "wrist")
MARKER_IMAGE_SIZE = (960, 1280)


def make_spec(tasks: Sequence[str], policy_dirs: dict[str, Path], representation: str,
              thresholds: dict[str, float] | None = None, name: str | None = None,
              safety: dict | None = None, time_limits: dict[str, float] | None = None):
    """A :class:`TaskSpec` for consecutive sim sub-tasks with the sim's frame names.

    The fields are the sub-task registry's, as in the shipped specs
    (``afford.sim.subtasks.specs.subtask_fields``): each sub-task switches at
    ``thresholds[t]`` if given, else at its own threshold (``SubTask.threshold``, derived
    from the demonstrations by ``afford sim thresholds``), and may run ``time_limits[t]``
    seconds if given, else its own ``max_steps``. A later sub-task whose
    demonstrations began at the homed arm (T3, T6) starts there (``home_first``)."""
    from afford.compose import spec_from_dict
    from afford.sim.subtasks.specs import subtask_fields

    subtasks = []
    for i, t in enumerate(tasks):
        fields = subtask_fields(t, first=i == 0)
        if thresholds and t in thresholds:
            fields["threshold"] = thresholds[t]
        if time_limits and t in time_limits:
            fields["time_limit"] = time_limits[t]
        subtasks.append({"name": t, "policy": str(policy_dirs[t]), **fields})
    return spec_from_dict({"name": name or "+".join(tasks), "representation": representation,
                           "subtask": subtasks, "safety": safety or {}})


def marker_tracker(env):
    """A fresh ArUco tracker on the world's cameras, as a ``SimRobot`` tracker callable.

    Affordances without a marker (the table spot for the teapot) keep their
    simulator pose; a lost object reports its affordances as lost, and one never seen
    yet (all its markers occluded or facing away from every camera; the cup and the
    teapot carry markers round their walls, so at any yaw one of them faces a camera)
    is lost with no pose (NaN), so the runner holds instead of taking the name for a
    misspelling.
    """
    from afford.perception.sim_adapter import SimMarkerPerception, affordances_and_lost

    # Settings measured in docs/perception.md: the sim's 2-3 cm markers need about
    # 1280x960 images and a small minimum side to be found reliably.
    perception = SimMarkerPerception(env, MARKER_CAMERAS, min_side_px=6.0, upright_prior=True)

    def track(env, obs):
        poses, lost = affordances_and_lost(perception.update(float(obs.t)))
        merged = {k: v for k, v in obs.affordances.items() if k not in perception.layout.affordances}
        merged.update(poses)
        unseen = {k for k in perception.layout.affordances if k not in poses}
        merged.update({k: np.full((4, 4), np.nan) for k in unseen})
        return merged, lost | unseen

    return track


class SeededPolicy(PolicyWrapper):
    """A policy whose sampling noise is seeded per episode, so evaluations repeat exactly."""

    def __init__(self, policy, seed: int):
        import torch

        super().__init__(policy)
        self.generator = torch.Generator().manual_seed(int(seed))

    def act(self, obs_history, images=None):
        if images is None:
            return self.policy.act(obs_history, generator=self.generator)
        return self.policy.act(obs_history, generator=self.generator, images=images)


def failure_reason(outcomes: dict, stop_reason: str) -> str | None:
    """Why an episode failed: the first failed sub-task and its simulator outcome class.

    ``outcomes`` maps sub-task -> outcome class (``"success"``, ``"timeout"``,
    ``"joint_limit"``, ...); a run the safety filter stopped says so.
    """
    failed = [(k, v) for k, v in outcomes.items() if v != "success"]
    if not failed and stop_reason == "completed":
        return None
    if failed:
        name, outcome = failed[0]
    else:
        name, _, why = stop_reason.partition(":")
        # judged a success at its end, but its progress never crossed the threshold
        outcome = (f"succeeded but never switched ({why.strip() or 'stopped'})" if outcomes.get(name) == "success"
                   else "not reached")
    if "refused" in stop_reason:
        return f"{name}: {outcome} (stopped after refused actions)"
    return f"{name}: {outcome}"


@dataclass
class EpisodeOutcome:
    seed: int
    success: bool
    stop_reason: str
    outcomes: dict  # sub-task -> sim outcome class
    switch_times: dict  # sub-task -> seconds from start when it switched
    events: dict  # sim event counts (joint limits, collisions, ...)
    refusals: int
    disturbed_at: float | None = None  # seconds from the start when an on_tick hook moved an object
    restarts: int = 0  # sub-tasks begun again from the homed arm (a spec's restart_drop)

    @property
    def failure(self) -> str | None:
        return None if self.success else failure_reason(self.outcomes, self.stop_reason)


def check_sim_spec(spec) -> None:
    """Refuse (:class:`afford.compose.SpecError`) a spec the simulator cannot run, before any
    policy loads: sub-tasks it does not know or out of its order, or a ``rate_hz`` whose
    period is not a whole number of its control ticks."""
    from afford.compose.spec import SpecError
    from afford.sim.catalog import CONTROL_DT
    from afford.sim.subtasks import TASK_ORDER, check_tasks

    where = f"{spec.source}: " if getattr(spec, "source", None) else ""
    try:
        check_tasks(spec.subtask_names)
    except ValueError as exc:
        raise SpecError(f"{where}the simulator cannot run sub-tasks {list(spec.subtask_names)}: {exc}") from None
    from afford.policy.checkpoint import CheckpointError, read_config, resolve_checkpoint

    for step in spec.subtasks:  # the world stages and judges a sub-task by its name
        try:
            trained = read_config(resolve_checkpoint(step.policy)).get("task")
        except CheckpointError:
            continue  # refused, naming the file, where the policy loads
        if isinstance(trained, str) and trained in TASK_ORDER and trained != step.name:
            raise SpecError(f"{where}sub-task {step.name!r}: checkpoint {step.policy} was trained on "
                            f"sub-task {trained!r}")
    ticks = 1.0 / (spec.rate_hz * CONTROL_DT)
    if round(ticks) < 1 or abs(ticks - round(ticks)) > 1e-6:
        rates = ", ".join(f"{1.0 / (k * CONTROL_DT):g}" for k in (1, 2, 3, 4, 5, 10))
        raise SpecError(f"{where}rate_hz = {spec.rate_hz:g} is not a whole number of the simulator's "
                        f"{CONTROL_DT:g} s ticks per control period; use one of {rates}, ...")


def policy_cameras(policies) -> tuple[tuple[str, ...], set]:
    """The cameras any of ``policies`` sees (in order) and the image sizes they take."""
    cameras = tuple(dict.fromkeys(c for p in policies for c in getattr(p, "cameras", ())))
    sizes = {tuple(p.image_size) for p in policies if getattr(p, "cameras", ())}
    return cameras, sizes


class EvaluationInterrupted(KeyboardInterrupt):
    """Ctrl-C during :func:`evaluate`: the outcomes (and kept results) of the episodes run,
    the interrupted one last (its ``stop_reason`` says so; ``on_episode`` got it too)."""

    def __init__(self, outcomes: list, results: list):
        super().__init__(f"interrupted after {len(outcomes)} episode(s)")
        self.outcomes, self.results = outcomes, results


def evaluate(spec, layout: str, episodes: int, seed0: int = EVAL_SEED0, cup: int = 0, teapot: int = 0,
             video: Path | None = None, keep_results: bool = False, progress: bool = True,
             mobile_base: bool = False, make_on_tick=None, perception: str = "truth", on_episode=None):
    """Run ``spec`` on ``episodes`` seeded layouts; returns ``(outcomes, run_results)``.

    ``run_results`` (the full per-step logs) are kept only with ``keep_results``;
    ``video`` records the first episode from the front camera. ``perception`` is
    ``"truth"`` (simulator poses, the paper's marker-based setup idealised) or
    ``"markers"`` (ArUco markers tracked in the rendered front and side cameras).
    ``make_on_tick()``, when given, builds each episode's own ``on_tick(env, obs)``
    hook (a disturbance, a moving base), so hooks may keep per-episode state; a hook's
    ``disturbed_at`` attribute (when it moved an object) goes into the outcome.
    ``on_episode(outcome, run_result)``, when given, gets each episode as it ends (to
    write its logs then, instead of keeping every episode's in memory).
    """
    if perception not in PERCEPTION_SOURCES:
        raise ValueError(f"perception must be one of {PERCEPTION_SOURCES}, got {perception!r}")
    check_sim_spec(spec)
    from tqdm import tqdm

    from afford.compose import TaskRunner
    from afford.compose.runner import RunResult
    from afford.policy import Policy
    from afford.robots import SimRobot
    from afford.sim import TeaWorld

    loaded = {s.name: Policy.load(s.policy, expect_representation=spec.representation)
              for s in spec.subtasks}
    size = {"image_size": MARKER_IMAGE_SIZE} if perception == "markers" else {}
    cameras, image_sizes = policy_cameras(loaded.values())
    if image_sizes:
        if size or len(image_sizes) > 1:
            raise ValueError(f"the image-based policies take images of {sorted(image_sizes)} pixels"
                             + (" and markers need 960x1280" if size else "") + ": the world renders one size")
        size = {"image_size": next(iter(image_sizes))}
    env = TeaWorld(layout=layout, cup=cup, teapot=teapot, mobile_base=mobile_base, **size)
    outcomes, results = [], []
    bar = tqdm(range(episodes), desc=f"eval {spec.name} {layout}", unit="ep", disable=not progress,
               leave=False)
    for i in bar:
        seed = seed0 + i
        obs = env.reset(seed=seed, tasks=spec.subtask_names)
        tracker = marker_tracker(env) if perception == "markers" else None
        on_tick = make_on_tick() if make_on_tick else None
        robot = SimRobot(env, obs, tracker=tracker, video_camera="front" if (video and i == 0) else None,
                         on_tick=on_tick, cameras=cameras)
        policies = {name: SeededPolicy(pol, seed) for name, pol in loaded.items()}
        outcome_classes = {}

        def judge(name, env=env, robot=robot, outcome_classes=outcome_classes):
            # classed when the runner judges it, at its switch: a teapot that settles on the
            # table while the next sub-task runs was still a failed placement when judged
            ok = robot.evaluate(name)
            outcome_classes[name] = "success" if ok else env.outcome(name)
            return ok

        result = RunResult(spec=spec.name)
        try:
            TaskRunner(spec, policies, evaluate=judge).run(robot, result=result)
        except KeyboardInterrupt:  # Ctrl-C: the episode under way is reported as interrupted
            interrupted = True
        else:
            interrupted = False
        if video and i == 0:
            robot.save_video(video)
        outcomes.append(EpisodeOutcome(
            seed=seed, success=bool(result.success), stop_reason=result.stop_reason,
            outcomes=outcome_classes,
            switch_times={s.name: round(s.end_time, 2) for s in result.subtasks if s.switched},
            events=dict(robot.events), refusals=sum(e["event"] == "refused" for e in result.events),
            disturbed_at=getattr(on_tick, "disturbed_at", None),
            restarts=sum(s.restarts for s in result.subtasks),
        ))
        if on_episode is not None:
            on_episode(outcomes[-1], result)
        if keep_results:
            results.append(result)
        if interrupted:
            raise EvaluationInterrupted(outcomes, results)
        bar.set_postfix(success=f"{sum(o.success for o in outcomes)}/{len(outcomes)}")
    return outcomes, results
