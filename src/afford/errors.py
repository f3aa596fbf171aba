"""The one exception class for bad input, and the exit code it gets on the command line.

A user error -- a bad argument, spec, checkpoint or dataset file -- raises
:class:`InputError` (or a subclass: ``afford.compose.spec.SpecError``,
``afford.policy.checkpoint.CheckpointError``) with a message that names the input
and what is wrong. ``afford`` prints it as one line on stderr and exits with
:data:`EXIT_USAGE`; any other exception is a bug and keeps its traceback.
"""

from __future__ import annotations

EXIT_USAGE = 2  # argparse uses 2 for bad arguments too: one code for every user error


class InputError(ValueError):
    """Bad input from the user (argument, file, spec), not a bug in afford."""
