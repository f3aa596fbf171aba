"""``afford view``: a dataset's frames and trajectories in the rerun viewer (or an .rrd)."""

from __future__ import annotations

import sys


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "view", help="show a dataset's tool/affordance frames and trajectories in rerun",
        description=(
            "Log every episode of a dataset to rerun: end-effector, tool and affordance frames, "
            "each sub-task's anchored reference frame (the oriented frame), the tool's path in "
            "the world and in that frame, gripper and progress. Spawns the rerun viewer, or "
            "with --save writes an .rrd file (no window; open it later with `rerun FILE.rrd`)."
        ),
    )
    p.add_argument("dataset", help="dataset directory")
    p.add_argument("--repr", default="oriented",
                   help="representation whose reference frame is drawn (default oriented)")
    p.add_argument("--episodes", default=None, help="comma-separated episode indices (default all)")
    p.add_argument("--save", default=None, metavar="RRD", help="write an .rrd file instead of spawning")
    p.set_defaults(func=_run)


def _run(args) -> int:
    from afford.frames import ALL_REPRESENTATIONS

    if args.repr not in ALL_REPRESENTATIONS:
        print(f"afford view: unknown --repr {args.repr!r}; choose one of {ALL_REPRESENTATIONS}",
              file=sys.stderr)
        return 2
    try:
        episodes = None if args.episodes is None else [int(v) for v in args.episodes.split(",") if v.strip()]
    except ValueError:
        print(f"afford view: --episodes must be comma-separated integers, got {args.episodes!r}",
              file=sys.stderr)
        return 2
    try:
        from afford.viz import log_dataset

        log_dataset(args.dataset, args.save or "spawn", args.repr, episodes)
    except (ValueError, FileNotFoundError, ImportError) as exc:  # bad input, or afford[viz] missing
        print(f"afford view: {exc}", file=sys.stderr)
        return 2
    if args.save:
        print(f"{args.save}: {args.dataset} logged (open with `rerun {args.save}`)")
    return 0
