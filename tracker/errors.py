"""The tracker's one error type for bad input (files, arrays), kept apart from bench.

``TrackerInputError`` is a ``ValueError``; the bench's command-line code catches it where
it calls the tracker and re-raises it as ``bench.errors.InputError`` (one line, exit 2).
"""

__all__ = ["TrackerInputError"]


class TrackerInputError(ValueError):
    """Bad input handed to the tracker: the message says what was expected, what came, where."""
