"""``afford sim``: the simulated tea world.

``afford sim demo --task T1 --layout ood --episodes 20 --seed 0 [--video out.mp4] [--json]``
runs the scripted demonstrator and prints the success rate and outcome classes.
``--task`` takes one sub-task or consecutive ones joined by '+' or ',' (T1+T2, T3+T4+T5,
all); a composite starts each sub-task where the previous one ended.

``afford sim thresholds --tasks all --demos 10 [--write]`` derives each sub-task's
progress switch threshold from the demonstrations (when its success predicate
starts to hold, ``afford.sim.thresholds``) and, with ``--write``, writes them into
the shipped specs (or the ``--specs`` files given).

``afford sim layouts --out layouts.png [--samples 300]`` draws a top view of where each
layout puts the objects (docs/sim.md shows it).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

from afford.cli.args import nonnegative_int, positive_float, positive_int, seed_int, video_file
from afford.errors import InputError
from afford.sim.catalog import LAYOUTS, OUTCOMES
from afford.sim.subtasks import TASK_ORDER, check_tasks


def register(subparsers) -> None:
    p = subparsers.add_parser("sim", help="the simulated tea-serving world",
                              description=__doc__,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="sim_command", metavar="SIM_COMMAND")
    d = sub.add_parser("demo", help="run the scripted demonstrator and report outcomes")
    d.add_argument("--task", default="T1", help="T1..T7, 'T1+T2' style composites, or 'all'")
    d.add_argument("--layout", default="ind", choices=LAYOUTS,
                   help="ind (the demonstrations), ood (the paper's held-out set) or a robustness "
                        "set: start_noise, yaw_extrap, sector (default ind; see docs/sim.md)")
    d.add_argument("--episodes", type=positive_int, default=20, help="number of episodes (default 20)")
    d.add_argument("--seed", type=seed_int, default=0, help="first episode seed (default 0)")
    d.add_argument("--cup", type=nonnegative_int, default=0, help="cup variant index (default 0)")
    d.add_argument("--teapot", type=nonnegative_int, default=0, help="teapot variant index (default 0)")
    d.add_argument("--physics-dt", type=positive_float, default=0.002,
                   help="physics step in s (default 0.002; 0.004 runs about twice as fast)")
    d.add_argument("--video", default=None, help="write an mp4 of the episodes (front camera)")
    d.add_argument("--json", action="store_true", help="print one JSON object, per-episode")
    d.set_defaults(func=_demo)
    t = sub.add_parser("thresholds", help="derive per-sub-task switch thresholds from the demonstrations")
    t.add_argument("--tasks", default="all", help="sub-tasks, comma-separated, or 'all' (default all)")
    t.add_argument("--demos", type=positive_int, default=10,
                   help="demonstrations per sub-task, seeds from --seed on, as recorded for training (default 10)")
    t.add_argument("--seed", type=seed_int, default=0, help="first demonstration seed (default 0)")
    t.add_argument("--layout", default="ind", choices=LAYOUTS, help="layout (default ind)")
    t.add_argument("--write", action="store_true",
                   help="write the thresholds into the sub-task modules (afford.sim.subtasks) and the "
                        "shipped specs made from them, or into --specs")
    t.add_argument("--specs", nargs="*", default=None,
                   help="spec files of one's own to write into instead (their threshold lines, in place)")
    t.add_argument("--json", action="store_true", help="print one JSON object")
    t.set_defaults(func=_thresholds)
    lay = sub.add_parser("layouts", help="top view of every layout's object regions (PNG)")
    lay.add_argument("--out", default="layouts.png", help="output PNG (default layouts.png)")
    lay.add_argument("--samples", type=positive_int, default=300,
                     help="layouts drawn per panel (default 300)")
    lay.set_defaults(func=_layouts)
    p.set_defaults(func=lambda args: (p.print_help(), 0)[1])


def _layouts(args) -> int:
    from afford.sim.layout_figure import plot_layouts

    print(f"wrote {plot_layouts(args.out, samples=args.samples)}")
    return 0


def _parse_tasks(text: str):
    if text.strip().lower() == "all":
        return TASK_ORDER
    parts = [t.strip().upper() for t in text.replace(",", "+").split("+") if t.strip()]
    return tuple(parts)


def _holds_line(name: str, fractions: list) -> str:
    """When the predicate starts to hold, as a share of the demonstration: the lowest
    progress threshold that does not switch before the sub-task is done."""
    done = sorted(f for f in fractions if f is not None)
    if not done:
        return f"{name}: success never held before the demonstration ended"
    late = len(fractions) - len(done)
    tail = f"; {late} only after it ended" if late else ""
    return (f"{name}: success holds from {100 * statistics.median(done):.0f}% of the demonstration "
            f"(median; {100 * done[0]:.0f}-{100 * done[-1]:.0f}%{tail}): lower progress thresholds "
            "switch before it is done")


def _demo(args) -> int:
    import os
    import time

    os.environ.setdefault("MUJOCO_GL", "egl")
    from tqdm import tqdm

    from afford.sim import TeaWorld  # loads MuJoCo: not at CLI start-up
    from afford.sim.rollout import run_demo_episode

    try:
        tasks = check_tasks(_parse_tasks(args.task))
        if args.episodes < 1:
            raise ValueError(f"--episodes must be >= 1, got {args.episodes}")
        if args.seed < 0:
            raise ValueError(f"--seed must be >= 0, got {args.seed}")
        env = TeaWorld(layout=args.layout, cup=args.cup, teapot=args.teapot,
                       physics_dt=args.physics_dt)
    except ValueError as exc:
        print(f"afford sim demo: {exc}", file=sys.stderr)
        return 2
    writer = None
    if args.video:
        import imageio.v2 as imageio

        writer = imageio.get_writer(video_file(args.video), fps=10, macro_block_size=1)

    def hook(e, obs):
        writer.append_data(e.render("front")["front"])

    results = []
    t0 = time.time()
    ticks = 0
    bar = tqdm(range(args.episodes), desc=f"{'+'.join(tasks)} {args.layout}",
               file=sys.stderr, disable=None)
    for i in bar:
        r = run_demo_episode(env, tasks, seed=args.seed + i, frame_hook=hook if writer else None)
        results.append(r)
        ticks += sum(r.ticks.values())
        bar.set_postfix(success=f"{sum(x.success for x in results)}/{len(results)}")
    wall = time.time() - t0
    if writer:
        writer.close()
    n_ok = sum(r.success for r in results)
    classes = {o: 0 for o in OUTCOMES}
    for r in results:
        last = list(r.outcomes.values())[-1]
        classes[last] += 1
    summary = {"task": "+".join(tasks), "layout": args.layout, "cup": args.cup,
               "teapot": args.teapot, "episodes": len(results), "successes": n_ok,
               "success_rate": n_ok / len(results), "outcomes": classes,
               "wall_s": round(wall, 2), "control_ticks": ticks,
               "ticks_per_s": round(ticks / wall, 1) if wall > 0 else None}
    if args.json:
        summary["per_episode"] = [r.to_dict() for r in results]
        print(json.dumps(summary))
    else:
        print(f"{summary['task']} {args.layout}: {n_ok}/{len(results)} successful "
              f"({100 * summary['success_rate']:.1f}%)")
        print("outcomes: " + ", ".join(f"{k}={v}" for k, v in classes.items() if v))
        for name in tasks:
            print(_holds_line(name, [r.holds_from.get(name) for r in results if name in r.holds_from]))
        print(f"{ticks} control ticks in {wall:.1f} s ({summary['ticks_per_s']} ticks/s, "
              f"resets included)")
        if args.video:
            print(f"video: {args.video}")
    return 0


def _thresholds(args) -> int:
    import os

    os.environ.setdefault("MUJOCO_GL", "egl")
    from afford.sim.thresholds import derive_thresholds

    try:
        tasks = check_tasks(_parse_tasks(args.tasks))
    except ValueError as exc:
        raise InputError(f"--tasks: {exc}") from exc
    for spec in args.specs or ():  # found now, not after deriving
        if not Path(spec).is_file():
            raise InputError(f"--specs: {spec!r} is not a spec file")
    estimates = derive_thresholds(tasks, demos=args.demos, layout=args.layout, seed=args.seed,
                                  progress=not args.json)
    values = {k: e.threshold for k, e in estimates.items()}
    if args.json:
        print(json.dumps({k: {"threshold": e.threshold, "holds_from": list(e.holds_from), "demos": e.demos}
                          for k, e in estimates.items()}))
    else:
        for e in estimates.values():
            print(f"{e.task}: threshold {e.threshold:.2f} (success holds from at latest "
                  f"{100 * e.latest:.0f}% of {len(e.holds_from)}/{e.demos} successful demonstrations)")
    if args.write and args.specs:  # specs of one's own: their threshold values, in place
        from afford.compose.spec import write_thresholds

        note = f"derived: afford sim thresholds --demos {args.demos} --layout {args.layout}"
        for path in (Path(p) for p in args.specs):
            changed = write_thresholds(path, values, note=note)
            print(f"{path}: {', '.join(changed) or 'nothing to change'}", file=sys.stderr)
    elif args.write:  # the sub-tasks' own thresholds, and the shipped specs made from them
        from afford.sim.subtasks.specs import THRESHOLD_NOTE, write_thresholds

        changed = write_thresholds(values)
        print(f"sub-task modules and shipped specs: {', '.join(changed) or 'nothing to change'}",
              file=sys.stderr)
        if f"--demos {args.demos} --layout {args.layout}" not in THRESHOLD_NOTE:
            print(f"note: the shipped specs still say '{THRESHOLD_NOTE}'", file=sys.stderr)
    return 0
