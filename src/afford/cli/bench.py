"""``afford bench <name>``: the command group of experiments and micro-benchmarks.

Add a bench by writing a module with ``NAME``, ``HELP``, ``add_arguments(parser)`` and
``run(args) -> int`` (heavy imports inside ``run``) and listing it here.
"""

from __future__ import annotations

import argparse
import importlib
import math

from afford.errors import InputError

# One line per bench module, in the order they appear in --help.
BENCH_MODULES = [
    "afford.bench.table1",
    "afford.bench.seeds",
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


# Counts every bench that has them must get at least this; checked before any work starts.
AT_LEAST = {"episodes": 1, "demos": 1, "workers": 1, "epochs": 1, "batch_size": 1, "repeats": 1,
            "state_dim": 1, "threads": 1, "noise_copies": 0}
NONNEGATIVE_SECONDS = ("min_time",)


def check_counts(args) -> None:
    """Refuse a count below its minimum (``--episodes 0``, ``--batch-size 0``) or an output
    folder that is a file, as an InputError."""
    from afford.cli.args import output_dir

    for flag in ("cache", "out"):
        if isinstance(getattr(args, flag, None), str):
            output_dir(getattr(args, flag), f"--{flag}")
    for name, low in AT_LEAST.items():
        value = getattr(args, name, None)
        if isinstance(value, int) and value < low:
            raise InputError(f"--{name.replace('_', '-')} must be >= {low}, got {value}")
    for name in NONNEGATIVE_SECONDS:
        value = getattr(args, name, None)
        if value is not None and not (math.isfinite(value) and value >= 0):
            raise InputError(f"--{name.replace('_', '-')} must be a finite number >= 0, got {value}")


def _guarded(module):
    """Bad counts are refused up front; a bench's own argument checks raise InputError,
    which ``afford`` prints as one line (exit 2). Any other exception is a bug and keeps
    its traceback."""

    def run(args) -> int:
        check_counts(args)
        return module.run(args)

    return run
