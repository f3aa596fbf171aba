"""``afford run``: execute a composed task spec on the simulated tea world."""

from __future__ import annotations

import json
import sys
from dataclasses import replace
from pathlib import Path

from afford.cli.args import (
    MAX_SEED,
    add_allow_dirty,
    check_results_folder,
    nonnegative_int,
    output_dir,
    positive_int,
    seed_int,
    video_file,
)
from afford.errors import InputError
from afford.sim.catalog import LAYOUTS


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "run",
        help="run a composed task (sub-policies switched by self-progress) in simulation",
        description=(
            "Run the sub-policies of a task spec one after another on the simulated tea world, "
            "switching when each policy's predicted progress crosses its threshold. Prints the "
            "success rate, outcome classes and switch times; writes per-step logs and the "
            "self-progress plot to --out."
        ),
    )
    p.add_argument("--spec", required=True,
                   help="a spec file, or a built-in spec name (cup_rearrangement, utilise_teapot, "
                        "add_sugar, serve_tea)")
    p.add_argument("--runs", default="runs", help="folder replacing {runs} in the spec's policy paths")
    p.add_argument("--layout", default="ind", choices=LAYOUTS,
                   help="ind (the demonstrations), ood (the paper's held-out set: the tea set in other "
                        "parts of the workspace) or a robustness set: start_noise, yaw_extrap, sector "
                        "(default ind; see docs/sim.md)")
    p.add_argument("--episodes", type=positive_int, default=20, help="evaluation episodes (default 20)")
    p.add_argument("--seed", type=seed_int, default=100_000, help="seed of the first episode")
    p.add_argument("--cup", type=nonnegative_int, default=0, help="cup variant (intra-category experiments)")
    p.add_argument("--teapot", type=nonnegative_int, default=0, help="teapot variant")
    p.add_argument("--mobile-base", action="store_true", help="put the arm on a planar mobile base")
    p.add_argument("--out", default=None,
                   help="folder for step logs and plots (default RUNS/run-<spec name>-<layout>)")
    p.add_argument("--video", default=None, help="write an MP4 of the first episode")
    p.add_argument("--json", action="store_true", help="print one machine-readable JSON object")
    p.add_argument("--robot", default="sim",
                   help="sim (default), or franka:HOST to run once on a Franka arm (docs/robot.md)")
    p.add_argument("--robot-config", default=None, help="Franka config TOML (with --robot franka:HOST)")
    p.add_argument("--view", nargs="?", const="spawn", default=None, metavar="RRD",
                   help="stream frames, action chunks and progress to the rerun viewer, or save "
                        "them to RRD (one episode; needs afford[viz])")
    add_allow_dirty(p)
    p.set_defaults(func=_run)


def _run(args) -> int:
    from afford.bench.engine.results import git_commit
    from afford.bench.engine.stats import format_rate
    from afford.compose import StepLog, load_spec
    from afford.compose.report import plot_progress, write_result_json, write_step_log
    from afford.compose.spec import resolve_spec_path
    from afford.evaluation import EvaluationInterrupted, check_sim_spec, evaluate
    from afford.sim import CUP_VARIANTS, TEAPOT_VARIANTS

    if args.robot != "sim" or args.view is not None:  # one run on a robot, or one streamed episode
        from afford.cli.robot import run_on_robot

        return run_on_robot(args)
    if args.seed + args.episodes - 1 > MAX_SEED:
        raise InputError(f"--seed {args.seed} + --episodes {args.episodes}: the last episode's seed would exceed "
                         f"{MAX_SEED}")
    from afford.bench.engine.seed_ranges import SEED_RANGES

    lo, hi = SEED_RANGES["reporting"]
    if args.seed < hi and args.seed + args.episodes > lo:
        raise InputError(f"--seed {args.seed} + --episodes {args.episodes} reach into the reporting seeds "
                         f"{lo}-{hi - 1}, which only `afford bench paper` evaluates (docs/bench.md, \"Seeds\"); "
                         "iterate on the development seeds from 100000")
    for flag, value, count in (("--cup", args.cup, CUP_VARIANTS), ("--teapot", args.teapot, TEAPOT_VARIANTS)):
        if value >= count:
            raise InputError(f"{flag} must be a variant in 0..{count - 1}, got {value}")
    spec = load_spec(resolve_spec_path(args.spec), runs_dir=args.runs)  # SpecError/CheckpointError: one line
    check_sim_spec(spec)  # before anything is written or loaded
    # The spec's name is the user's text: only its sanitised form goes into a path.
    out = output_dir(args.out or Path(args.runs) / f"run-{spec.file_name}-{args.layout}")
    check_results_folder(out, args)
    video = video_file(args.video) if args.video else None
    results = []  # per episode only what the progress plot draws; the full logs go to disk as it ends

    def keep(o, r):
        write_step_log(r, out / "episodes" / f"seed{o.seed}.csv")
        write_result_json(r, out / "episodes" / f"seed{o.seed}.json")
        results.append(replace(r, steps=[StepLog(s.t, s.subtask, s.progress, 0.0, (), (), "") for s in r.steps],
                               events=[]))

    out.mkdir(parents=True, exist_ok=True)  # up front: an interrupted run still has its logs
    interrupted = None
    try:
        outcomes, _ = evaluate(
            spec, args.layout, args.episodes, seed0=args.seed, cup=args.cup, teapot=args.teapot,
            video=video, keep_results=False, progress=not args.json,
            mobile_base=args.mobile_base, on_episode=keep,
        )
    except EvaluationInterrupted as exc:  # Ctrl-C: the episodes so far, the interrupted one last
        outcomes = exc.outcomes
        interrupted = f"Ctrl-C in episode seed {outcomes[-1].seed}: {outcomes[-1].stop_reason}"
    wins = sum(o.success for o in outcomes)
    classes: dict[str, int] = {}
    for o in outcomes:
        key = "success" if o.success else o.failure
        classes[key] = classes.get(key, 0) + 1
    summary = {
        "spec": spec.name, "layout": args.layout, "commit": git_commit(), "episodes": len(outcomes),
        "successes": wins,
        "success_rate": wins / len(outcomes), "outcome_classes": classes,
        "episodes_detail": [o.__dict__ for o in outcomes], "logs": str(out), "progress_plot": None,
        "interrupted": interrupted,
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2))  # the results first, then the plot
    plot = None  # every episode may have stopped before its first executed step (max_refusals = 1)
    if any(r.steps for r in results):
        plot = plot_progress(results, out / "progress.png",
                             thresholds={s.name: s.threshold for s in spec.subtasks},
                             title=f"{spec.name} ({args.layout})")
        summary["progress_plot"] = str(plot)
        (out / "summary.json").write_text(json.dumps(summary, indent=2))
    if interrupted is not None:
        print(f"afford run: interrupted ({interrupted}); {len(outcomes)} episode(s) logged in {out}",
              file=sys.stderr)
    if args.json:
        print(json.dumps(summary))
        return 130 if interrupted else 0
    print(f"{spec.name} on {args.layout}: success {format_rate(wins, len(outcomes))}")
    for key, n in sorted(classes.items(), key=lambda kv: -kv[1]):
        print(f"  {n:3d} x {key}")
    for step in spec.subtasks:
        times = [o.switch_times[step.name] for o in outcomes if step.name in o.switch_times]
        if times:
            print(f"  {step.name} switched in {len(times)}/{len(outcomes)} episodes, "
                  f"median at {sorted(times)[len(times) // 2]:.1f} s")
    print(f"logs: {out}/episodes, progress plot: {plot or 'none (no executed steps)'}" + (f", video: {args.video}" if args.video else ""))
    return 130 if interrupted else 0
