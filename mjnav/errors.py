"""The one error type mjnav raises for bad user input."""


class MjnavError(ValueError):
    """A user-facing error: the CLI prints its message on one line and exits non-zero."""
