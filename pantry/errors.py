"""The one exception type the command line turns into a one-line message."""

from __future__ import annotations


class PantryError(Exception):
    """A problem with the user's input (config value, path, file) rather than a bug.

    The message must be one line that names the bad value and what was expected;
    `pantry` prints it as `pantry <stage>: error: <message>` and exits non-zero.
    """


class OutputBusy(PantryError):
    """Another live process is writing the output folder asked for (its staging folder's
    owner lock is held). A retried cluster task meets it when the attempt it replaces is
    still running somewhere (a node cut off, not dead); it may wait for the lock to go."""
