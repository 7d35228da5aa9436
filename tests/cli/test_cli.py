"""The console script: help for every command, user errors without tracebacks."""

from __future__ import annotations

import subprocess
import sys

import pytest


def run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "igate", *args], capture_output=True, text=True, timeout=120
    )


def test_help_lists_commands() -> None:
    r = run("--help")
    assert r.returncode == 0
    for cmd in ("config", "version"):
        assert cmd in r.stdout


def test_every_command_has_help() -> None:
    from igate.cli.main import _register_optional_commands, app
    import typer.main

    _register_optional_commands()
    group = typer.main.get_command(app)
    names = list(group.commands)  # type: ignore[attr-defined]
    assert names
    for name in names:
        r = run(name, "--help")
        assert r.returncode == 0, (name, r.stderr)
        assert "Usage" in r.stdout


def test_usage_errors_are_clean() -> None:
    r = run("no-such-command")
    assert r.returncode == 2
    assert "Traceback" not in r.stderr and "No such command" in r.stderr
    r = run("fly", "--bogus-option")
    assert r.returncode == 2 and "Traceback" not in r.stderr


def test_config_show_prints_resolved_toml() -> None:
    r = run("config", "show", "--set", "identity.k=4")
    assert r.returncode == 0
    assert "[identity]" in r.stdout and "k = 4" in r.stdout


@pytest.mark.parametrize(
    "args, fragment",
    [
        (("config", "show", "--set", "identity.k=zero"), "identity.k"),
        (("config", "show", "--config", "/nonexistent/c.toml"), "/nonexistent/c.toml"),
        (("config", "show", "--set", "nokey"), "section.key=value"),
    ],
)
def test_user_errors_are_one_line_without_traceback(args, fragment) -> None:
    r = run(*args)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    assert fragment in r.stderr
    assert r.stderr.startswith("igate: error:")
