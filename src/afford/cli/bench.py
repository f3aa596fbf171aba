"""``afford bench <name>``: the command group of experiments and micro-benchmarks.

Add a bench by writing a module with ``NAME``, ``HELP``, ``add_arguments(parser)`` and
``run(args) -> int`` (heavy imports inside ``run``) and listing it here.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# One line per bench module, in the order they appear in --help.
BENCH_MODULES = [
    "afford.bench.table1",
    "afford.bench.sample_efficiency",
    "afford.bench.failure_modes",
    "afford.bench.frame_variant",
    "afford.bench.intra_category",
    "afford.bench.start_states",
    "afford.bench.disturbance",
    "afford.bench.moving_base",
    "afford.bench.perception",
    "afford.bench.recipe",
    "afford.bench.policy",
]


def register(subparsers) -> None:
    p = subparsers.add_parser("bench", help="run an experiment or micro-benchmark")
    sub = p.add_subparsers(dest="bench_command", metavar="BENCH", required=True)
    for name in BENCH_MODULES:
        module = importlib.import_module(name)
        b = sub.add_parser(module.NAME, help=module.HELP, description=module.__doc__ or module.HELP,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        module.add_arguments(b)
        b.set_defaults(func=_guarded(module))


def _guarded(module):
    """Bad arguments (unknown task, representation, ...) become one clear line and exit 2."""

    def run(args) -> int:
        try:
            return module.run(args)
        except ValueError as exc:
            print(f"afford bench {module.NAME}: {exc}", file=sys.stderr)
            return 2

    return run
