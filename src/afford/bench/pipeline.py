"""Record -> train -> evaluate, cached on disk so interrupted experiments resume.

Every artefact lives under one cache folder and is named by what made it:

* ``demos/<tasks>-<layout>-s<seed>``: a scripted recording (``afford.data.record``
  resumes it episode by episode);
* ``policies/<task>-<repr>-<n>demos-<preset>[-<non-default options>]-s<seed>``
  (:attr:`PolicyRecipe.name`): a trained sub-policy (``train_policy(..., resume=True)``
  continues a killed run);
* finished evaluation cells are cached by the caller (``afford.bench.experiments``).

Evaluation episodes use seeds from ``EVAL_SEED0`` on, disjoint from the
demonstration seeds, and the same seeds for every representation.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

EVAL_SEED0 = 100_000
DEMO_SEED0 = 0
# Every training window also enters as 5 noisy copies (sigma 0.01 m / rad on the observed
# poses), as in the authors' code. Measured on T1 with the cpu preset (10 demos, 10 ind
# episodes): 3/10 grasps without the copies, 7/10 with them (docs/bench.md).
NOISE_COPIES = 5


def _tag(tasks: Sequence[str]) -> str:
    return "+".join(tasks)


def limit_threads(n: int = 1) -> None:
    """One BLAS/torch thread per worker process: cells run in parallel across cores."""
    import torch

    os.environ.setdefault("OMP_NUM_THREADS", str(n))
    torch.set_num_threads(n)


def ensure_demos(cache, tasks: Sequence[str], demos: int, layout: str = "ind", seed: int = DEMO_SEED0,
                 cup: int = 0, teapot: int = 0, progress: bool = True) -> Path:
    """A dataset of ``demos`` successful scripted episodes of ``tasks`` (recorded once)."""
    from afford.data.record import record_demonstrations
    from afford.data.storage import read_episodes_meta
    from afford.sim import CONTROL_DT, SUBTASKS, TeaWorld, make_demonstrator

    objects = "" if (cup, teapot) == (0, 0) else f"-c{cup}p{teapot}"
    out = Path(cache) / "demos" / f"{_tag(tasks)}-{layout}{objects}-s{seed}"
    # Complete already: answer without taking the writer's lock, so that benches
    # sharing one cache can read the same recording at the same time.
    rows = read_episodes_meta(out)
    if sum(bool(r["success"]) for r in rows if list(r.get("afford/tasks", r["tasks"])) == list(tasks)) >= demos:
        return out
    env = TeaWorld(layout=layout, cup=cup, teapot=teapot)
    record_demonstrations(out, env, make_demonstrator, SUBTASKS, list(tasks), demos,
                          fps=1.0 / CONTROL_DT, seed=seed, layout=layout, progress=progress)
    return out


@dataclass(frozen=True)
class PolicyRecipe:
    task: str
    representation: str
    demos: int
    preset: str = "cpu"
    epochs: int | None = None
    seed: int = 0
    noise_copies: int = NOISE_COPIES
    overrides: tuple = ()  # extra TrainConfig fields as (name, value) pairs, e.g. tiny test networks
    data_tag: str = ""  # names the recording when it is not the default one (object variants)

    @property
    def name(self) -> str:
        epochs = f"-e{self.epochs}" if self.epochs else ""
        noise = f"-n{self.noise_copies}" if self.noise_copies != NOISE_COPIES else ""
        extra = "".join(f"-{k}{_short(v)}" for k, v in self.overrides)
        data = f"-{self.data_tag}" if self.data_tag else ""
        return (f"{self.task}-{self.representation}-{self.demos}demos{data}-{self.preset}{epochs}{noise}"
                f"{extra}-s{self.seed}")


def _short(value) -> str:
    if isinstance(value, (tuple, list)):
        return "x".join(str(v) for v in value)
    return str(value)


def ensure_policy(cache, data_dir, recipe: PolicyRecipe, progress: bool = True) -> Path:
    """Train (or finish training) the sub-policy of ``recipe`` on ``data_dir``; returns its folder."""
    from dataclasses import replace

    from afford.data import load_training_windows
    from afford.policy import get_preset, train_policy
    from afford.policy.checkpoint import CheckpointError, read_config, resolve_checkpoint

    out = Path(cache) / "policies" / recipe.name
    config = get_preset(recipe.preset)
    if recipe.epochs:
        config = replace(config, epochs=int(recipe.epochs))
    if recipe.overrides:
        config = replace(config, **dict(recipe.overrides))
    try:
        if read_config(resolve_checkpoint(out)).get("complete"):
            return out
    except CheckpointError:
        pass
    # A recording may hold more episodes than this recipe asks for (sample-efficiency sweeps
    # extend one recording): train on its first ``demos`` episodes.
    windows = load_training_windows(data_dir, representation=recipe.representation, task=recipe.task,
                                    noise_copies=recipe.noise_copies, seed=recipe.seed,
                                    episodes=recipe.demos)
    train_policy(windows.obs, windows.actions, config, out, representation=recipe.representation,
                 data_hash=windows.data_hash, task=recipe.task, seed=recipe.seed,
                 resume=(out / "checkpoint").exists() or (out / "checkpoint.old").exists(),
                 progress=progress, cpu=True,
                 extra={"affordance": windows.affordance, "tool": windows.tool, "demos": recipe.demos})
    return out


def make_spec(tasks: Sequence[str], policy_dirs: dict[str, Path], representation: str,
              thresholds: dict[str, float] | None = None, name: str | None = None,
              safety: dict | None = None):
    """A :class:`TaskSpec` for consecutive sim sub-tasks with the sim's frame names."""
    from afford.compose import spec_from_dict
    from afford.sim import CONTROL_DT, SUBTASKS

    subtasks = []
    for t in tasks:
        s = SUBTASKS[t]
        subtasks.append({
            "name": t, "policy": str(policy_dirs[t]), "affordance": s.affordance, "tool": s.tool,
            "threshold": (thresholds or {}).get(t, s.progress_threshold),
            "time_limit": s.max_steps * CONTROL_DT,
        })
    return spec_from_dict({"name": name or _tag(tasks), "representation": representation,
                           "subtask": subtasks, "safety": safety or {}})


MARKER_CAMERAS = ("front", "side", "wrist")
MARKER_IMAGE_SIZE = (960, 1280)


def marker_tracker(env):
    """A fresh ArUco tracker on the world's cameras, as a ``SimRobot`` tracker callable.

    Affordances without a marker (the table spot for the teapot) keep their
    simulator pose; a lost marker reports its affordance as lost.
    """
    from afford.perception.sim_adapter import SimMarkerPerception, affordances_and_lost

    # Settings measured in docs/perception.md: the sim's 2-3 cm markers need about
    # 1280x960 images and a small minimum side to be found reliably.
    perception = SimMarkerPerception(env, MARKER_CAMERAS, min_side_px=6.0, upright_prior=True)

    def track(env, obs):
        poses, lost = affordances_and_lost(perception.update(float(obs.t)))
        merged = {k: v for k, v in obs.affordances.items() if k not in perception.layout.affordances}
        merged.update(poses)
        return merged, lost

    return track


class SeededPolicy:
    """A policy whose sampling noise is seeded per episode, so evaluations repeat exactly."""

    def __init__(self, policy, seed: int):
        import torch

        self.policy = policy
        self.representation = policy.representation
        self.state_dim = policy.state_dim
        self.generator = torch.Generator().manual_seed(int(seed))

    def act(self, obs_history):
        return self.policy.act(obs_history, generator=self.generator)


def failure_reason(outcomes: dict, stop_reason: str) -> str | None:
    """Why an episode failed: the first failed sub-task and its simulator outcome class.

    ``outcomes`` maps sub-task -> outcome class (``"success"``, ``"timeout"``,
    ``"joint_limit"``, ...); a run the safety filter stopped says so.
    """
    failed = [(k, v) for k, v in outcomes.items() if v != "success"]
    if not failed and stop_reason == "completed":
        return None
    name, outcome = failed[0] if failed else (stop_reason.split(":")[0], "not reached")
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

    @property
    def failure(self) -> str | None:
        return None if self.success else failure_reason(self.outcomes, self.stop_reason)


def evaluate(spec, layout: str, episodes: int, seed0: int = EVAL_SEED0, cup: int = 0, teapot: int = 0,
             video: Path | None = None, keep_results: bool = False, progress: bool = True,
             mobile_base: bool = False, make_on_tick=None, perception: str = "truth"):
    """Run ``spec`` on ``episodes`` seeded layouts; returns ``(outcomes, run_results)``.

    ``run_results`` (the full per-step logs) are kept only with ``keep_results``;
    ``video`` records the first episode from the front camera. ``perception`` is
    ``"truth"`` (simulator poses, the paper's marker-based setup idealised) or
    ``"markers"`` (ArUco markers tracked in the rendered front and side cameras).
    ``make_on_tick()``, when given, builds each episode's own ``on_tick(env, obs)``
    hook (a disturbance, a moving base), so hooks may keep per-episode state.
    """
    if perception not in ("truth", "markers"):
        raise ValueError(f"perception must be 'truth' or 'markers', got {perception!r}")
    from tqdm import tqdm

    from afford.compose import TaskRunner
    from afford.policy import Policy
    from afford.robots import SimRobot
    from afford.sim import TeaWorld

    loaded = {s.name: Policy.load(s.policy, expect_representation=spec.representation)
              for s in spec.subtasks}
    size = {"image_size": MARKER_IMAGE_SIZE} if perception == "markers" else {}
    env = TeaWorld(layout=layout, cup=cup, teapot=teapot, mobile_base=mobile_base, **size)
    outcomes, results = [], []
    bar = tqdm(range(episodes), desc=f"eval {spec.name} {layout}", unit="ep", disable=not progress,
               leave=False)
    for i in bar:
        seed = seed0 + i
        obs = env.reset(seed=seed, tasks=spec.subtask_names)
        tracker = marker_tracker(env) if perception == "markers" else None
        robot = SimRobot(env, obs, tracker=tracker, video_camera="front" if (video and i == 0) else None,
                         on_tick=make_on_tick() if make_on_tick else None)
        policies = {name: SeededPolicy(pol, seed) for name, pol in loaded.items()}
        runner = TaskRunner(spec, policies, evaluate=robot.evaluate)
        result = runner.run(robot)
        if video and i == 0:
            robot.save_video(video)
        outcome_classes = {s.name: ("success" if s.success else env.outcome(s.name)) for s in result.subtasks}
        outcomes.append(EpisodeOutcome(
            seed=seed, success=bool(result.success), stop_reason=result.stop_reason,
            outcomes=outcome_classes,
            switch_times={s.name: round(s.end_time, 2) for s in result.subtasks if s.switched},
            events=dict(robot.events), refusals=sum(e["event"] == "refused" for e in result.events),
        ))
        if keep_results:
            results.append(result)
        bar.set_postfix(success=f"{sum(o.success for o in outcomes)}/{len(outcomes)}")
    return outcomes, results
