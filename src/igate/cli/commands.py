"""Subcommands that wrap the system's parts.  Heavy imports happen inside each command."""

from __future__ import annotations

from igate.cli.main import app  # noqa: F401
