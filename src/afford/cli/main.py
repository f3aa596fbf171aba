"""Entry point of the ``afford`` command.

Every sub-command module exposes ``register(subparsers)``; heavy imports (torch,
MuJoCo) happen inside the handlers so that ``afford --help`` stays instant.

Exit codes: 0 success; 2 (``afford.errors.EXIT_USAGE``) a user error -- a bad
argument, spec, checkpoint or dataset, or an output the machine refuses (full disk,
read-only mount, symlink loop) -- printed as one line on stderr; 1 a check
that ran and found problems (``afford dataset check``) or an internal error, which
keeps its traceback; 130 interrupted.
"""

from __future__ import annotations

import argparse
import errno
import importlib
import sys

from afford import __version__
from afford.errors import EXIT_USAGE, InputError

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


class OneLineParser(argparse.ArgumentParser):
    """argparse, but a bad argument is one line (``afford run: error: ...``), exit 2."""

    def error(self, message):
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        sys.exit(EXIT_USAGE)


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(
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
    except InputError as exc:  # bad input, not a bug: one line, no traceback
        print(f"{_command_name(args)}: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as exc:
        if not _environment_error(exc):
            raise  # a bug keeps its traceback
        where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
        print(f"{_command_name(args)}: {where}{exc.strerror or exc}".splitlines()[0], file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("afford: interrupted", file=sys.stderr)
        return 130


# What the machine, not afford, refused: a full disk, a read-only mount, no permission, a
# symlink loop. Each is one line naming the file (exit 2); nothing written is corrupt, every
# writer replaces its files atomically.
ENVIRONMENT_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EPERM, errno.ELOOP,
                                errno.ENAMETOOLONG, errno.ENOTDIR, errno.EISDIR, errno.EMFILE, errno.EFBIG})


def _environment_error(exc: OSError) -> bool:
    # pyarrow's and safetensors' I/O errors carry the OS's words, not always an errno
    text = str(exc)
    return exc.errno in ENVIRONMENT_ERRNOS or "No space left on device" in text or "Read-only file system" in text


def _command_name(args) -> str:
    words = ["afford", getattr(args, "command", None)]
    for key in ("bench_command", "dataset_command", "sim_command", "perception_command"):
        words.append(getattr(args, key, None))
    return " ".join(w for w in words if w)


if __name__ == "__main__":
    sys.exit(main())
