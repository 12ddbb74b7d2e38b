"""Errors that the command line shows as one line (no traceback)."""


class UserError(Exception):
    """A problem with the user's input: a path, a run directory, an option."""
