"""``afford demo``: the command line of :mod:`afford.bench.demo` (record, train and run cup
rearrangement in simulation; write a report). It only parses the arguments into a
:class:`afford.bench.demo.DemoConfig`."""

from __future__ import annotations

import argparse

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


def register(subparsers) -> None:
    from afford.bench import demo

    p = subparsers.add_parser(
        "demo",
        help="record, train and run cup rearrangement in simulation; write a report",
        description=demo.__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--out", default="report", help="report folder (default ./report)")
    p.add_argument("--cache", default=".cache/afford-demo",
                   help="recordings and trained policies, reused by later runs (default .cache/afford-demo)")
    p.add_argument("--demos", type=positive_int, default=10, help="demonstrations per sub-task (default 10)")
    p.add_argument("--episodes", type=positive_int, default=10, help="evaluation episodes per layout (default 10)")
    p.add_argument("--repr", default="oriented", help="state/action representation (default oriented)")
    p.add_argument("--preset", default=DEFAULT_PRESET,
                   help=f"training recipe of both sub-tasks: {PRESET_HELP} (default {DEFAULT_PRESET}, "
                        "T1 too, to stay in minutes: on the demo's cup and layouts fast and cpu tie)")
    p.add_argument("--epochs", type=positive_int, default=None, help="override the preset's epochs")
    p.add_argument("--noise-copies", type=nonnegative_int, default=None,
                   help=f"noisy copies of every training window (default {NOISE_COPIES}, the data recipe's)")
    p.add_argument("--no-video", action="store_true", help="skip the rollout video")
    add_allow_dirty(p)
    p.set_defaults(func=_run)


def _run(args) -> int:
    from afford.bench.demo import DemoConfig, run
    from afford.frames import ALL_REPRESENTATIONS

    if args.preset not in PRESETS:
        raise InputError(f"unknown --preset {args.preset!r}{did_you_mean(args.preset, PRESETS)}; "
                         f"choose from {sorted(PRESETS)}")
    if args.repr not in ALL_REPRESENTATIONS:  # refused now, not in a training worker later
        raise InputError(f"unknown --repr {args.repr!r}{did_you_mean(args.repr, ALL_REPRESENTATIONS)}; "
                         f"choose from {ALL_REPRESENTATIONS}")
    out, cache = output_dir(args.out), output_dir(args.cache, "--cache")
    check_results_folder(out, args)
    run(DemoConfig(out=str(out), cache=str(cache), demos=args.demos, episodes=args.episodes, repr=args.repr,
                   preset=args.preset, epochs=args.epochs, noise_copies=args.noise_copies, video=not args.no_video,
                   allow_dirty=args.allow_dirty))
    return 0
