"""``afford collect``: record scripted demonstrations from the simulated world."""

from __future__ import annotations

import sys

from afford.cli.args import image_size, nonnegative_float, output_dir, positive_int, seed_int


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "collect",
        help="record scripted demonstrations in simulation (resumes an interrupted recording)",
    )
    p.add_argument("--task", required=True,
                   help="sub-task, or comma-separated sub-tasks recorded in one episode (T1,T2)")
    p.add_argument("--demos", type=positive_int, default=10, help="successful demonstrations wanted (default 10)")
    p.add_argument("--layout", default="ind", help="world layout (default ind)")
    p.add_argument("--out", required=True, help="dataset directory (created, or resumed)")
    p.add_argument("--seed", type=seed_int, default=0, help="first seed; attempt k uses seed+k (default 0)")
    p.add_argument("--max-attempts", type=positive_int, default=None,
                   help="give up after this many attempts in this run (default 3*demos+10)")
    p.add_argument("--images", action="store_true",
                   help="also store the front and wrist cameras' colour frames (as MP4 per camera)")
    p.add_argument("--image-size", type=image_size, default=None, metavar="HxW",
                   help="height x width of the stored frames (default 240x320; the image preset takes 48x64)")
    p.add_argument("--no-spread", dest="spread", action="store_false",
                   help="draw every demonstration's start independently from its seed; by default "
                        "the turned object's yaw (T3's teapot) is spread evenly over them")
    p.add_argument("--redo-every", type=positive_int, default=None, metavar="K",
                   help="every K-th demonstration shows a redo: the object the sub-task turned is turned "
                        "back once the hand has let go of it, and the demonstrator does it again, its "
                        "progress labelled to drop there (T1; docs/data.md, \"Redo demonstrations\")")
    p.add_argument("--slip", type=nonnegative_float, default=None, metavar="DEG",
                   help="each demonstration shows the object slipping as the hand takes it, turned about "
                        "its axis by a uniform draw within +/- DEG, and the demonstrator turning it the "
                        "further for it (T1; default 0: none; docs/data.md, \"Slip demonstrations\")")
    p.set_defaults(func=_run)


def _run(args) -> int:
    from afford.data.record import record_sim_demonstrations
    from afford.sim import SUBTASKS, TeaWorld, check_redoes, slip_degrees

    tasks = [t.strip() for t in args.task.split(",") if t.strip()]
    unknown = [t for t in tasks if t not in SUBTASKS]
    if not tasks or unknown:
        print(f"afford collect: unknown --task {args.task!r}; choose from {sorted(SUBTASKS)}",
              file=sys.stderr)
        return 2
    if args.redo_every:
        try:
            check_redoes(tasks[0])
        except ValueError as exc:
            print(f"afford collect: --redo-every: {exc}", file=sys.stderr)
            return 2
    try:
        slip = slip_degrees(tasks[0], args.slip)
    except ValueError as exc:
        print(f"afford collect: --slip: {exc}", file=sys.stderr)
        return 2
    output_dir(args.out)
    try:
        if args.image_size and not args.images:
            print("afford collect: --image-size needs --images", file=sys.stderr)
            return 2
        env = TeaWorld(layout=args.layout, **({"image_size": args.image_size} if args.image_size else {}))
        res = record_sim_demonstrations(
            args.out, env, tasks, args.demos, spread=args.spread, redo_every=args.redo_every or 0, slip=slip,
            seed=args.seed, layout=args.layout, max_attempts=args.max_attempts, images=args.images,
        )
    except ValueError as exc:
        print(f"afford collect: {exc}", file=sys.stderr)
        return 2
    if res.existing:
        print(f"{args.out}: {res.existing} demonstrations were already there (resumed)")
    print(f"{args.out}: recorded {len(res.recorded)} demonstrations (seeds {res.recorded}); "
          f"{res.total}/{args.demos} in total")
    if res.failed:
        print(f"{len(res.failed)} failed attempt(s) discarded and retried with new seeds:")
        for s, why in res.failed:
            print(f"  seed {s}: {why}")
    return 0
