"""Argument types and output-path checks shared by the commands.

A bad value is refused while the arguments are parsed (one line, exit 2), before any
work starts; an output folder that cannot be one is an :class:`afford.errors.InputError`.
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path

from afford.errors import InputError


def int_at_least(low: int):
    """An argparse ``type``: a whole number >= ``low``."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a whole number >= {low}, got {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"must be >= {low}, got {value}")
        return value

    parse.__name__ = f"int>={low}"
    return parse


positive_int = int_at_least(1)
nonnegative_int = int_at_least(0)
MAX_SEED = 2**32 - 1  # what every random generator afford seeds (numpy, torch, MuJoCo's) takes


def image_size(text: str) -> tuple[int, int]:
    """An argparse ``type`` for an image size ``HxW`` (``48x64``), each side 16 pixels or more."""
    try:
        h, w = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be HEIGHTxWIDTH in pixels, e.g. 48x64, got {text!r}") from None
    if min(h, w) < 16:
        raise argparse.ArgumentTypeError(f"each side must be >= 16 pixels, got {text!r}")
    return h, w


def seed_int(text: str) -> int:
    """An argparse ``type`` for ``--seed``: a whole number in [0, MAX_SEED]."""
    value = nonnegative_int(text)
    if value > MAX_SEED:
        raise argparse.ArgumentTypeError(f"must be <= {MAX_SEED}, got {value}")
    return value


def nonnegative_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0, got {text!r}")
    return value


def positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return value


def output_dir(path, flag: str = "--out") -> Path:
    """``path`` as an output folder: refused if something other than a folder is there, if
    it cannot be resolved (a symlink loop), or if the nearest folder that exists is not
    writable (a read-only mount, no permission) -- before any work starts."""
    path = Path(path)
    try:
        path.resolve()
    except (RuntimeError, OSError) as exc:  # RuntimeError: "Symlink loop from ..."
        raise InputError(f"{flag} {str(path)!r} cannot be resolved ({exc})") from None
    if path.is_symlink() and not path.exists():
        raise InputError(f"{flag} {str(path)!r} is a broken symbolic link")
    if path.exists() and not path.is_dir():
        raise InputError(f"{flag} {str(path)!r} is a file, not a folder")
    for parent in path.parents:
        if parent.exists() and not parent.is_dir():
            raise InputError(f"{flag} {str(path)!r}: {str(parent)!r} is a file, not a folder")
    existing = next((p for p in (path, *path.parents) if p.exists()), None)
    if existing is not None and not os.access(existing, os.W_OK | os.X_OK):
        raise InputError(f"{flag} {str(path)!r}: {str(existing)!r} is not writable (read-only, or no permission)")
    return path


def output_file(path, flag: str) -> Path:
    """``path`` as an output file whose folder is created if missing."""
    path = Path(path)
    if path.is_dir():
        raise InputError(f"{flag} {str(path)!r} is a folder, not a file")
    output_dir(path.parent, flag).mkdir(parents=True, exist_ok=True)
    return path


VIDEO_SUFFIXES = (".mp4", ".mkv", ".mov", ".avi")  # what ffmpeg writes with libx264


def video_file(path, flag: str = "--video") -> Path:
    """``path`` as an output video (see :func:`output_file`) whose suffix names a container
    the H.264 writer knows: refused now, not after the first episode."""
    path = Path(path)
    if path.suffix.lower() not in VIDEO_SUFFIXES:
        raise InputError(f"{flag} {str(path)!r}: cannot write a video as {path.suffix or 'a file without a suffix'!r}; "
                         f"use one of {', '.join(VIDEO_SUFFIXES)}")
    return output_file(path, flag)


def add_allow_dirty(p) -> None:
    """``--allow-dirty``, as the benches have it (afford.bench.engine.provenance.check_clean_results)."""
    p.add_argument("--allow-dirty", action="store_true",
                   help="write into the repository's results/ although the tree has uncommitted changes "
                        "or git cannot tell (the files say so); default: refuse")


def check_results_folder(out, args) -> None:
    """Refuse an output folder in the repository's ``results/`` from a tree with uncommitted
    changes, or one git cannot read, unless ``--allow-dirty``."""
    from afford.bench.engine.provenance import check_clean_results

    check_clean_results(out, getattr(args, "allow_dirty", False))


def add_preset(p, also: str = "") -> None:
    """``--preset``, whose default is each sub-task's own (``SubTask.preset``) over the
    default preset; ``also`` adds to the help what else decides the default."""
    from afford.policy.config import DEFAULT_PRESET, PRESET_HELP
    from afford.sim.subtasks import SUBTASK_PRESETS

    own = ", ".join(f"{t} {name}" for t, name in SUBTASK_PRESETS.items())
    p.add_argument("--preset", default=None,
                   help=f"training recipe: {PRESET_HELP} (default {DEFAULT_PRESET}, where a sub-task has none "
                        f"of its own: {own}{also}; a preset named here holds for every sub-task)")
