"""``afford demo``: the whole method on the simulated tea world, end to end.

Records 10 scripted demonstrations of cup rearrangement (T1 rotate and grasp: pinch
the cup's wall, turn it until the handle faces the robot, grasp the handle; T2 place
it on the saucer; recorded together and split by sub-task label) from the homed start,
trains one oriented-frame diffusion policy per sub-task with the default (``fast``) preset,
composes them by self-progress on in-distribution and out-of-distribution layouts and
writes a report folder. Every stage is cached, so an interrupted demo resumes where it
stopped.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from afford.cli.args import (
    add_allow_dirty,
    check_results_folder,
    nonnegative_int,
    output_dir,
    positive_int,
)
from afford.data.recipe import NOISE_COPIES
from afford.errors import InputError, did_you_mean
from afford.policy.config import DEFAULT_PRESET, PRESET_HELP, PRESETS

TASKS = ("T1", "T2")


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "demo",
        help="record, train and run cup rearrangement in simulation; write a report",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--out", default="report", help="report folder (default ./report)")
    p.add_argument("--cache", default=".cache/afford-demo",
                   help="recordings and trained policies, reused by later runs (default .cache/afford-demo)")
    p.add_argument("--demos", type=positive_int, default=10, help="demonstrations per sub-task (default 10)")
    p.add_argument("--episodes", type=positive_int, default=10, help="evaluation episodes per layout (default 10)")
    p.add_argument("--repr", default="oriented", help="state/action representation (default oriented)")
    p.add_argument("--preset", default=DEFAULT_PRESET,
                   help=f"training recipe: {PRESET_HELP} (default {DEFAULT_PRESET})")
    p.add_argument("--epochs", type=positive_int, default=None, help="override the preset's epochs")
    p.add_argument("--noise-copies", type=nonnegative_int, default=None,
                   help=f"noisy copies of every training window (default {NOISE_COPIES}, the data recipe's)")
    p.add_argument("--no-video", action="store_true", help="skip the rollout video")
    add_allow_dirty(p)
    p.set_defaults(func=_run)


def _run(args) -> int:
    from afford.bench.engine.cells import train_policies
    from afford.bench.engine.pipeline import PolicyRecipe, ensure_demos
    from afford.bench.engine.stats import format_rate
    from afford.compose.report import plot_progress
    from afford.data.summary import plot_funnel
    from afford.evaluation import evaluate, make_spec
    from afford.frames import ALL_REPRESENTATIONS

    if args.preset not in PRESETS:
        raise InputError(f"unknown --preset {args.preset!r}{did_you_mean(args.preset, PRESETS)}; "
                         f"choose from {sorted(PRESETS)}")
    if args.repr not in ALL_REPRESENTATIONS:  # refused now, not in a training worker later
        raise InputError(f"unknown --repr {args.repr!r}{did_you_mean(args.repr, ALL_REPRESENTATIONS)}; "
                         f"choose from {ALL_REPRESENTATIONS}")
    out, cache = output_dir(args.out), output_dir(args.cache, "--cache")
    check_results_folder(out, args)
    out.mkdir(parents=True, exist_ok=True)
    timings: dict[str, float] = {}
    t_start = time.time()

    def stage(name):
        print(f"\n== {name}", flush=True)
        return time.time()

    t = stage(f"1/3 record {args.demos} scripted demonstrations of {'+'.join(TASKS)} (ind layout)")
    data = ensure_demos(cache, TASKS, args.demos, layout="ind")
    timings["record"] = time.time() - t
    funnel = plot_funnel(data, out / "funnel.png", task="T1")

    t = stage(f"2/3 train one {args.repr} diffusion policy per sub-task ({args.preset} preset, in parallel)")
    noise = {} if args.noise_copies is None else {"noise_copies": args.noise_copies}
    recipes = {PolicyRecipe(task, args.repr, args.demos, args.preset, epochs=args.epochs, **noise): data
               for task in TASKS}
    trained = train_policies(cache, recipes)
    policies = {recipe.task: Path(path) for recipe, path in trained.items()}
    for task, path in policies.items():
        print(f"  {task}: {path}")
    timings["train"] = time.time() - t

    t = stage(f"3/3 compose by self-progress: {args.episodes} episodes on ind and ood layouts")
    spec = make_spec(TASKS, policies, args.repr, name="cup_rearrangement")
    rows, plots = [], []
    for layout in ("ind", "ood"):
        video = None if (args.no_video or layout != "ind") else out / "rollout_ind.mp4"
        outcomes, results = evaluate(spec, layout, args.episodes, video=video, keep_results=True)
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
    _write_report(out, args, rows, plots, funnel.name, timings, total, video_made=not args.no_video)
    print("\n| layout | cup rearrangement (T1+T2) | T1 grasped (in those episodes) | failures |")
    print("|---|---|---|---|")
    for layout, rate, t1, failures in rows:
        print(f"| {layout} | {rate} | {t1} | {_fmt_failures(failures)} |")
    print(f"\nreport: {out / 'README.md'}  ({total / 60:.1f} min)")
    return 0


def _fmt_failures(failures: dict) -> str:
    return ", ".join(f"{n}x {why}" for why, n in failures.items()) or "-"


def _write_report(out: Path, args, rows, plots, funnel, timings, total, video_made: bool) -> None:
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
        f"{args.demos} scripted demonstrations of T1 (pinch and turn the cup until its handle faces "
        f"the robot, grasp the handle) and T2 (place it on the saucer), one `{args.repr}` diffusion "
        f"policy per sub-task (`{args.preset}` preset), composed by self-progress. Success is judged by the "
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
