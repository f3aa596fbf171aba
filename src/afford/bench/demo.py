"""``afford demo``: the whole method on the simulated tea world, end to end.

Records 10 scripted demonstrations of cup rearrangement (T1 rotate and grasp: pinch
the cup's wall, turn it until the handle faces the robot, grasp the handle; T2 place
it on the saucer; recorded together and split by sub-task label) from the homed start,
trains one oriented-frame diffusion policy per sub-task with the ``fast`` preset (T1 too:
see ``DemoConfig.preset``),
composes them by self-progress on in-distribution and out-of-distribution layouts and
writes a report folder. Every stage is cached, so an interrupted demo resumes where it
stopped. ``run(DemoConfig())`` is what ``afford demo`` runs (``afford.cli.demo`` parses its
arguments into the config).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

from afford.errors import InputError, did_you_mean
from afford.policy.config import DEFAULT_PRESET, PRESETS

TASKS = ("T1", "T2")


@dataclass(frozen=True)
class DemoConfig:
    out: str = "report"  # the report folder
    cache: str = ".cache/afford-demo"  # recordings and trained policies, reused by later runs
    demos: int = 10  # demonstrations per sub-task
    episodes: int = 10  # evaluation episodes per layout
    repr: str = "oriented"  # state/action representation
    # The training recipe of both sub-tasks; None: each one's own, as the benches (T1 cpu).
    # fast for T1 too: on the default cup and the paper's layouts, all the demo measures,
    # fast and cpu tie (T1+T2 78/80 and 77/80 over four training seeds, docs/policy.md),
    # and cpu's T1 trains 17.6-19.3 minutes of one core here against fast's 7.0-7.8.
    preset: str | None = DEFAULT_PRESET
    epochs: int | None = None  # None: the preset's
    noise_copies: int | None = None  # None: the data recipe's
    video: bool = True  # write rollout_ind.mp4
    allow_dirty: bool = False  # write into the repository's results/ from a tree with uncommitted changes

    def __post_init__(self):
        from afford.frames import ALL_REPRESENTATIONS

        if self.preset is not None and self.preset not in PRESETS:
            raise InputError(f"unknown preset {self.preset!r}{did_you_mean(self.preset, PRESETS)}; "
                             f"choose from {sorted(PRESETS)}")
        if self.repr not in ALL_REPRESENTATIONS:
            raise InputError(f"unknown representation {self.repr!r}{did_you_mean(self.repr, ALL_REPRESENTATIONS)}; "
                             f"choose from {ALL_REPRESENTATIONS}")
        if self.demos < 1 or self.episodes < 1:
            raise InputError(f"the demo needs >= 1 demonstration and episode, got {self.demos}, {self.episodes}")


def run(config: DemoConfig) -> Path:
    """Record, train, evaluate on ind and ood, and write ``<out>/README.md`` (its path)."""
    from afford.bench.engine.cells import train_policies
    from afford.bench.engine.pipeline import PolicyRecipe, ensure_demos, preset_label
    from afford.bench.engine.provenance import check_clean_results
    from afford.bench.engine.stats import format_rate
    from afford.compose.report import plot_progress
    from afford.data.summary import plot_funnel
    from afford.evaluation import evaluate, make_spec

    out, cache = Path(config.out), Path(config.cache)
    check_clean_results(out, config.allow_dirty)
    out.mkdir(parents=True, exist_ok=True)
    timings: dict[str, float] = {}
    t_start = time.time()

    def stage(name):
        print(f"\n== {name}", flush=True)
        return time.time()

    t = stage(f"1/3 record {config.demos} scripted demonstrations of {'+'.join(TASKS)} (ind layout)")
    data = ensure_demos(cache, TASKS, config.demos, layout="ind")
    timings["record"] = time.time() - t
    funnel = plot_funnel(data, out / "funnel.png", task="T1")

    t = stage(f"2/3 train one {config.repr} diffusion policy per sub-task "
              f"({preset_label(config.preset, TASKS)} preset, in parallel)")
    noise = {} if config.noise_copies is None else {"noise_copies": config.noise_copies}
    recipes = {PolicyRecipe(task, config.repr, config.demos, config.preset, epochs=config.epochs, **noise): data
               for task in TASKS}
    trained = train_policies(cache, recipes)
    policies = {recipe.task: Path(path) for recipe, path in trained.items()}
    for task, path in policies.items():
        print(f"  {task}: {path}")
    timings["train"] = time.time() - t

    t = stage(f"3/3 compose by self-progress: {config.episodes} episodes on ind and ood layouts")
    spec = make_spec(TASKS, policies, config.repr, name="cup_rearrangement")
    rows, plots = [], []
    for layout in ("ind", "ood"):
        video = None if (not config.video or layout != "ind") else out / "rollout_ind.mp4"
        outcomes, results = evaluate(spec, layout, config.episodes, video=video, keep_results=True)
        wins = sum(o.success for o in outcomes)
        t1 = sum(o.outcomes.get("T1") == "success" for o in outcomes)
        plots.append(plot_progress(results, out / f"progress_{layout}.png",
                                   thresholds={s.name: s.threshold for s in spec.subtasks},
                                   title=f"cup rearrangement, {layout}").name)
        failures = {}
        for o in outcomes:
            if not o.success:
                failures[o.failure] = failures.get(o.failure, 0) + 1
        rows.append((layout, format_rate(wins, len(outcomes)), format_rate(t1, len(outcomes)), failures))
        print(f"  {layout}: cup rearrangement {format_rate(wins, len(outcomes))}")
    timings["evaluate"] = time.time() - t
    total = time.time() - t_start
    _write_report(out, config, rows, plots, funnel.name, timings, total, video_made=config.video)
    print("\n| layout | cup rearrangement (T1+T2) | T1 grasped (in those episodes) | failures |")
    print("|---|---|---|---|")
    for layout, rate, t1, failures in rows:
        print(f"| {layout} | {rate} | {t1} | {_fmt_failures(failures)} |")
    print(f"\nreport: {out / 'README.md'}  ({total / 60:.1f} min)")
    return out / "README.md"


def _fmt_failures(failures: dict) -> str:
    return ", ".join(f"{n}x {why}" for why, n in failures.items()) or "-"


def _write_report(out: Path, config: DemoConfig, rows, plots, funnel, timings, total, video_made: bool) -> None:
    from afford.bench.engine.pipeline import preset_label
    from afford.bench.engine.results import command_line, git_commit, machine_description

    lines = [
        "# afford demo: cup rearrangement from 10 demonstrations",
        "",
        f"- command: `{command_line()}`",
        f"- machine: {machine_description()}",
        f"- git commit: {git_commit()}",
        f"- wall time: {total / 60:.1f} min (record {timings['record']:.0f} s, train {timings['train']:.0f} s, "
        f"evaluate {timings['evaluate']:.0f} s; cached stages take ~0 s on a rerun)",
        "",
        f"{config.demos} scripted demonstrations of T1 (pinch and turn the cup until its handle faces "
        f"the robot, grasp the handle) and T2 (place it on the saucer), one `{config.repr}` diffusion "
        f"policy per sub-task (`{preset_label(config.preset, TASKS)}` preset), composed by self-progress. "
        "Success is judged by the "
        "simulator's predicates; 95% Wilson intervals.",
        "",
        "| layout | cup rearrangement (T1+T2) | T1 grasped (in those episodes) | failures |",
        "|---|---|---|---|",
    ]
    lines += [f"| {layout} | {rate} | {t1} | {_fmt_failures(f)} |" for layout, rate, t1, f in rows]
    lines += ["", "Paper (real robot, 10 demos, oriented frame): cup rearrangement 81.8% IND, 81.8% OOD.", ""]
    lines += ["## Predicted self-progress", ""] + [f"![{p}]({p})" for p in plots]
    lines += ["", "## Demonstrations in the world frame and in the oriented affordance frame", "",
              f"![{funnel}]({funnel})"]
    if video_made:
        lines += ["", "## Rollout", "", "[rollout_ind.mp4](rollout_ind.mp4): the first in-distribution episode."]
    (out / "README.md").write_text("\n".join(lines) + "\n")
