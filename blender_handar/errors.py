"""User-facing errors.

Raise :class:`HandARError` for anything a user can cause (a bad path, a corrupt file, a wrong option). The command
line prints its message as one line and exits non-zero, without a traceback.
"""


class HandARError(Exception):
    """A user mistake or bad input, reported as one line ("handar: error: <message>")."""

    exit_code = 2
