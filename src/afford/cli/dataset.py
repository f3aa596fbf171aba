"""``afford dataset check|info|import``: validate, summarise and import datasets."""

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

    m = sub.add_parser("import", help="convert per-step CSV / JSON-lines / npz recordings (see docs/data.md)")
    m.add_argument("sources", nargs="+", help="recording files")
    m.add_argument("--out", required=True, help="dataset directory (created or appended to)")
    m.add_argument("--fps", type=positive_float, required=True, help="control rate of the recordings (Hz)")
    m.add_argument("--subtask", action="append", required=True, metavar="LABEL=AFFORDANCE:TOOL",
                   help="declare a sub-task label and its affordance and tool frame names (repeatable)")
    m.add_argument("--format", choices=("csv", "jsonl", "npz"), help="default: from the file suffix")
    m.add_argument("--layout", default="imported", help="layout name stored with each episode")
    m.add_argument("--failed", action="store_true", help="mark the episodes as failures")
    m.set_defaults(func=_import)


def _check(args) -> int:
    from afford.data.check import check_dataset

    problems = check_dataset(args.dir, max_per_kind=args.max_per_kind)
    for p in problems:
        print(f"{args.dir}: {p}")
    if problems:
        print(f"afford dataset check: {len(problems)} problem(s) in {args.dir}", file=sys.stderr)
        return 1
    from afford.data.storage import Dataset

    ds = Dataset(args.dir)
    print(f"{args.dir}: OK ({len(ds)} episodes, {ds.info['total_frames']} steps)")
    return 0


def _info(args) -> int:
    from afford.data.summary import dataset_summary, format_summary, plot_funnel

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
    from afford.data.importer import import_recordings, parse_subtask_specs

    try:
        subtasks = parse_subtask_specs(args.subtask)
        idx = import_recordings(args.sources, args.out, fps=args.fps, subtasks=subtasks,
                                fmt=args.format, layout=args.layout,
                                outcome="failure" if args.failed else "success",
                                success=not args.failed)
    except ValueError as exc:
        print(f"afford dataset import: {exc}", file=sys.stderr)
        return 2
    print(f"imported {len(idx)} episode(s) into {args.out} (indices {idx[0]}..{idx[-1]})")
    return 0
