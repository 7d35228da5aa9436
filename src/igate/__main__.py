"""``python -m igate`` = the ``igate`` console script."""

from igate.cli.main import entry

entry()
