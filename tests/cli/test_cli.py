"""The console script: help for every command, user errors without tracebacks."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest


def run(*args: str) -> subprocess.CompletedProcess[str]:
    # headless like CI, even on a developer's desktop (`demo --window` must be refused)
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    return subprocess.run(
        [sys.executable, "-m", "igate", *args], capture_output=True, text=True, timeout=120, env=env
    )


def test_help_lists_commands() -> None:
    r = run("--help")
    assert r.returncode == 0
    for cmd in ("config", "version"):
        assert cmd in r.stdout


def test_every_command_has_help(capsys: pytest.CaptureFixture[str]) -> None:
    """In process, through the console script's own ``main`` (a fresh interpreter per
    command cost ~0.3 s each, 6 s in all; the console script itself is run by
    test_help_lists_commands and test_usage_errors_are_clean)."""
    from igate.cli.main import _register_optional_commands, app, main
    import typer.main

    _register_optional_commands()
    group = typer.main.get_command(app)
    names = list(group.commands)  # type: ignore[attr-defined]
    assert len(names) >= 10
    for name in names:
        rc = main([name, "--help"])
        out, err = capsys.readouterr()
        assert rc == 0, (name, err)
        assert "Usage" in out and name in out, name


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
        # refused before the emulator starts: a time scale the pipeline cannot follow
        (("demo", "--speed", "9"), "--speed 9.0: expected a time scale from 0.1 to 4.0"),
        (("demo", "--speed", "0"), "--speed 0.0: expected a time scale"),
        (("demo", "--speed", "fast"), "--speed 'fast': expected a time scale from 0.1 to 4.0 (1.0 = real time), or 'auto'"),
        # OpenCV's Qt backend aborts the process without a display; we refuse first
        (("demo", "--window"), "cannot open the overlay window"),
    ],
)
def test_user_errors_are_one_line_without_traceback(args, fragment) -> None:
    r = run(*args)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    assert fragment in r.stderr
    assert r.stderr.startswith("igate: error:")
