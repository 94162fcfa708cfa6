"""The error a user can fix: a bad path, preset, value or file.

``splatsearch``'s entry point prints a :class:`UserError` as one line naming the thing and the fix, and
exits with status 2; any other exception is a bug and keeps its traceback. It is a ``ValueError``, so
callers of the library that catch ``ValueError`` keep working.
"""

from __future__ import annotations


class UserError(ValueError):
    """Bad input from the user, with the message saying what to do about it."""
