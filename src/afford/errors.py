"""The one exception class for bad input, and the exit code it gets on the command line.

A user error -- a bad argument, spec, checkpoint or dataset file -- raises
:class:`InputError` (or a subclass: ``afford.compose.spec.SpecError``,
``afford.policy.checkpoint.CheckpointError``) with a message that names the input
and what is wrong. ``afford`` prints it as one line on stderr and exits with
:data:`EXIT_USAGE`; any other exception is a bug and keeps its traceback.
"""

from __future__ import annotations

import difflib

EXIT_USAGE = 2  # argparse uses 2 for bad arguments too: one code for every user error


class InputError(ValueError):
    """Bad input from the user (argument, file, spec), not a bug in afford."""


def did_you_mean(word, choices) -> str:
    """`` (did you mean 'x'?)`` for the nearest of ``choices`` to ``word``, or ``""``."""
    word, choices = str(word), [str(c) for c in choices]
    # a known name the word begins with ("oriented_gravity": the gravity-aligned "oriented")
    # before the nearest spelling ("oriented_paper")
    prefixes = sorted((c for c in choices if c and word.startswith(c) and c != word), key=len, reverse=True)
    close = prefixes[:1] or difflib.get_close_matches(word, choices, n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""
