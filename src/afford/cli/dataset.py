"""``afford dataset check|info|import|upgrade``: validate, summarise, import and upgrade datasets."""

from __future__ import annotations

import json
import sys

from afford.cli.args import nonnegative_int, positive_float


def register(subparsers) -> None:
    p = subparsers.add_parser("dataset", help="check, summarise or import demonstration datasets")
    sub = p.add_subparsers(dest="dataset_command", metavar="ACTION", required=True)

    c = sub.add_parser("check", help="validate a dataset; one line per problem, non-zero exit if any")
    c.add_argument("dir", help="dataset directory")
    c.add_argument("--max-per-kind", type=nonnegative_int, default=5,
                   help="per-step problems printed per episode/field/kind before summarising (default 5)")
    c.set_defaults(func=_check)

    i = sub.add_parser("info", help="counts, durations and per-sub-task statistics")
    i.add_argument("dir", help="dataset directory")
    i.add_argument("--plot", metavar="OUT.png", help="write the funnel figure (world vs oriented frame)")
    i.add_argument("--task", help="only this sub-task label in the figure")
    i.add_argument("--representation", default="oriented",
                   help="frame for the right-hand plot (default oriented)")
    i.add_argument("--json", action="store_true", help="print the statistics as JSON")
    i.set_defaults(func=_info)

    m = sub.add_parser("import", help="bring in a LeRobot v3.0 dataset or per-step CSV / JSON-lines / npz "
                                      "recordings (see docs/data.md)")
    m.add_argument("sources", nargs="+", help="recording files, or one LeRobot dataset directory")
    m.add_argument("--out", required=True, help="dataset directory (created or appended to)")
    m.add_argument("--fps", type=positive_float, help="control rate of the recordings (Hz; a LeRobot dataset says its own)")
    m.add_argument("--subtask", action="append", required=True, metavar="LABEL=AFFORDANCE:TOOL",
                   help="declare a sub-task label and its affordance and tool frame names (repeatable)")
    m.add_argument("--format", choices=("csv", "jsonl", "npz", "lerobot"),
                   help="default: lerobot for a directory, else from the file suffix")
    m.add_argument("--map", action="append", metavar="TARGET=SOURCE",
                   help="LeRobot: where an afford stream comes from, e.g. ee=observation.state[0:7], "
                        "affordance.cup=const:x,y,z,qx,qy,qz,qw, =episodes:FILE.json or "
                        "=perception:VIDEO,camera=CAM.json,markers=LAYOUT.toml (marker tracking over the "
                        "episode's video; docs/data.md) (repeatable)")
    m.add_argument("--task-label", action="append", metavar="'TASK TEXT=LABEL'",
                   help="LeRobot: the sub-task label of a LeRobot task string (repeatable)")
    m.add_argument("--rotation", default="quat_xyzw", choices=("quat_xyzw", "quat_wxyz", "rotvec", "rpy"),
                   help="LeRobot: how a 7- or 6-value pose gives its rotation (default quat_xyzw)")
    m.add_argument("--images", action="store_true", help="LeRobot: also import the camera videos")
    m.add_argument("--timestamps", default="check", choices=("check", "accept", "regrid"),
                   help="timestamps off the 1/fps grid (LeRobot's tolerance, 1e-4 s) or not starting at 0: "
                        "refuse them (check, default), keep them (accept) or replace them by step / fps (regrid)")
    m.add_argument("--layout", default="imported", help="layout name stored with each episode")
    m.add_argument("--failed", action="store_true", help="mark the episodes as failures")
    m.set_defaults(func=_import)

    u = sub.add_parser("upgrade", help="convert an afford dataset of the first layout into LeRobot's v3.0 layout")
    u.add_argument("dir", help="dataset directory")
    u.add_argument("--out", help="write the upgraded dataset here (default: in place, the original kept as "
                                 "DIR.format1)")
    u.set_defaults(func=_upgrade)


def _check(args) -> int:
    from pathlib import Path

    from afford.data.check import check_dataset

    problems = check_dataset(args.dir, max_per_kind=args.max_per_kind)
    for p in problems:
        print(f"{args.dir}: {p}")
    if problems:
        print(f"afford dataset check: {len(problems)} problem(s) in {args.dir}", file=sys.stderr)
        return 1
    from afford.data.storage import AFFORD_PATH, Dataset, read_info

    if not (Path(args.dir) / AFFORD_PATH).exists():
        info = read_info(args.dir)
        print(f"{args.dir}: OK ({info['total_episodes']} episodes, {info['total_frames']} steps; a LeRobot "
              "dataset, not an afford one: `afford dataset import` brings it in)")
        return 0
    ds = Dataset(args.dir)
    print(f"{args.dir}: OK ({len(ds)} episodes, {ds.info['total_frames']} steps)")
    return 0


def _info(args) -> int:
    from afford.data.summary import dataset_summary, format_summary, plot_funnel

    if args.plot:  # a --plot that cannot be written is refused before the work
        from afford.cli.args import output_file

        output_file(args.plot, "--plot")
    try:
        s = dataset_summary(args.dir, representation=args.representation)
        print(json.dumps(s, indent=2) if args.json else format_summary(s))
        if args.plot:
            out = plot_funnel(args.dir, args.plot, task=args.task, representation=args.representation)
            print(f"wrote {out}")
    except ValueError as exc:
        print(f"afford dataset info: {exc}", file=sys.stderr)
        return 2
    return 0


def _import(args) -> int:
    from pathlib import Path

    from afford.cli.args import output_dir
    from afford.data.importer import import_recordings, parse_subtask_specs

    output_dir(args.out)  # a file, a symlink loop, a read-only folder: refused before reading
    try:
        subtasks = parse_subtask_specs(args.subtask)
        fmt = args.format or ("lerobot" if len(args.sources) == 1 and Path(args.sources[0]).is_dir() else None)
        if fmt == "lerobot":
            from afford.data.lerobot import import_lerobot, parse_mapping, parse_task_labels

            if len(args.sources) != 1:
                raise ValueError(f"give one LeRobot dataset directory, got {len(args.sources)} sources")
            idx = import_lerobot(args.sources[0], args.out, parse_mapping(args.map), subtasks,
                                 task_labels=parse_task_labels(args.task_label), rotation=args.rotation,
                                 images=args.images, layout=args.layout, timestamps=args.timestamps,
                                 outcome="failure" if args.failed else "success", success=not args.failed)
        else:
            if args.fps is None:
                raise ValueError("--fps is required for CSV / JSON-lines / npz recordings")
            idx = import_recordings(args.sources, args.out, fps=args.fps, subtasks=subtasks,
                                    fmt=fmt, layout=args.layout, timestamps=args.timestamps,
                                    outcome="failure" if args.failed else "success",
                                    success=not args.failed)
    except ValueError as exc:
        print(f"afford dataset import: {exc}", file=sys.stderr)
        return 2
    if not idx:
        print(f"afford dataset import: no episodes in {args.sources}", file=sys.stderr)
        return 2
    print(f"imported {len(idx)} episode(s) into {args.out} (indices {idx[0]}..{idx[-1]})")
    return 0


def _upgrade(args) -> int:
    from afford.data.lerobot import upgrade_dataset

    try:
        out = upgrade_dataset(args.dir, args.out)
    except ValueError as exc:
        print(f"afford dataset upgrade: {exc}", file=sys.stderr)
        return 2
    kept = "" if args.out else f" (the original is kept as {args.dir.rstrip('/')}.format1)"
    print(f"upgraded {args.dir} to LeRobot v3.0 layout in {out}{kept}")
    return 0
