"""The one error type the CLI turns into a single line and exit status 2."""

__all__ = ["InputError"]


class InputError(ValueError):
    """Bad input from a user: a file, a key, a value. The message is one line that says
    what was expected, what came, and which file and key."""
