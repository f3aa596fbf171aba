"""Entry point of the ``afford`` command.

Every sub-command module exposes ``register(subparsers)``; heavy imports (torch,
MuJoCo) happen inside the handlers so that ``afford --help`` stays instant.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from afford import __version__

# One line per sub-command module, in the order they appear in --help.
COMMAND_MODULES = [
    "afford.cli.demo",
    "afford.cli.collect",
    "afford.cli.dataset",
    "afford.cli.sim",
    "afford.cli.perception",
    "afford.cli.train",
    "afford.cli.run",
    "afford.cli.robot",
    "afford.cli.record",
    "afford.cli.view",
    "afford.cli.bench",
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="afford",
        description=(
            "Teach a robot arm long-horizon tasks from ~10 demonstrations per sub-task "
            "with oriented affordance frames, diffusion sub-policies and self-progress "
            "composition."
        ),
    )
    parser.add_argument("--version", action="version", version=f"afford {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("afford: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
