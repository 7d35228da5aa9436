"""The root of IGate's user-facing errors.

Anything a user can cause (a bad config value, a malformed file, a wrong model,
an unreachable drone) raises a subclass of :class:`UserError` whose message names
the input and what was expected.  The CLI prints such errors as one line and
exits non-zero; it never shows a traceback for them.
"""


class UserError(Exception):
    """An error caused by input the user controls; printed without a traceback."""

    exit_code = 2
