"""``afford bench <name>``: the command group of experiments and micro-benchmarks.

Add a bench by writing a module with ``NAME``, ``HELP``, ``add_arguments(parser)`` and
``run(args) -> int`` (heavy imports inside ``run``) and listing it here.
"""

from __future__ import annotations

import importlib

# One line per bench module, in the order they appear in --help.
BENCH_MODULES = [
    "afford.bench.table1",
    "afford.bench.sample_efficiency",
    "afford.bench.failure_modes",
    "afford.bench.frame_variant",
    "afford.bench.intra_category",
    "afford.bench.disturbance",
    "afford.bench.moving_base",
    "afford.bench.perception",
    "afford.bench.policy",
]


def register(subparsers) -> None:
    p = subparsers.add_parser("bench", help="run an experiment or micro-benchmark")
    sub = p.add_subparsers(dest="bench_command", metavar="BENCH", required=True)
    for name in BENCH_MODULES:
        module = importlib.import_module(name)
        b = sub.add_parser(module.NAME, help=module.HELP, description=module.HELP)
        module.add_arguments(b)
        b.set_defaults(func=module.run)
