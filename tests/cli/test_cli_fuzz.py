"""Issue 18 item 10: a fuzz test of the CLI itself.

Every command is enumerated from the typer app (and ``igate emulator``'s own argparse
options), so a new command or option is covered without editing this file.  Each
Hypothesis example runs one command in-process through ``igate.cli.main.main`` with
generated bad values: a malformed number (text, NaN, infinities, negatives, huge) for a
numeric option, a word outside the choices, and for a path a missing file, a directory,
an empty file, binary bytes or a non-UTF-8 text, a path below a regular file (for an
output).  Every input given is bad, so the command must refuse before it starts anything:

- a non-zero exit status;
- exactly one ``error:`` line, naming one of the inputs given (option name, value or path);
- no traceback, and no exception out of ``main`` (an unexpected type fails the example:
  ``main`` has no catch-all);
- within a per-example deadline (``SIGALRM``; long-running commands -- ``fly``, ``demo``,
  ``emulator``, ``capture`` -- must refuse before connecting, binding or starting).

Cost (2-core VM, measured): ~0.03 s per example at load average 5, ~0.3 s at load 20; the
quick suite's ``QUICK_EXAMPLES`` (fixed by ``derandomize``) took 2.2 s at load 6 and 22 s at
load 20; the slow-marked ``FULL_EXAMPLES`` (new examples every run) 32 s at load 5.
"""

from __future__ import annotations

import os
import signal
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from igate.cli.main import _register_optional_commands, app, main

QUICK_EXAMPLES = 60
FULL_EXAMPLES = 1000
DEADLINE_S = 30  # an example that starts something long-running instead of refusing

# Outputs: a bad value is one that cannot be written (below a regular file) or an existing file
# where a directory is wanted.  Everything else that takes text is read as an input.
_OUTPUT_OPTIONS = {"out", "runs_dir", "cache_dir", "log_dir"}


def _leaf_commands() -> list[tuple[tuple[str, ...], Any]]:
    """(name path, command) of every leaf command of the typer app (typer's own command
    objects: typer >= 0.23 vendors click, so the installed click's classes do not apply)."""
    import typer.main

    _register_optional_commands()
    out: list[tuple[tuple[str, ...], Any]] = []

    def walk(prefix: tuple[str, ...], cmd: Any) -> None:
        if hasattr(cmd, "commands"):  # a group
            for name, sub in cmd.commands.items():
                walk(prefix + (name,), sub)
        else:
            out.append((prefix, cmd))

    walk((), typer.main.get_command(app))
    return out


COMMANDS = _leaf_commands()


class _Deadline(BaseException):
    pass


def _alarm(signum, frame):  # pragma: no cover - only when an example hangs
    raise _Deadline(f"no refusal within {DEADLINE_S} s: the command started something")


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("fuzzfiles")
    (d / "a_dir").mkdir()
    (d / "empty.csv").write_bytes(b"")
    (d / "binary.npz").write_bytes(bytes(range(256)) * 16)
    (d / "latin1.yaml").write_bytes("caf\xe9: [\n".encode("latin-1"))
    (d / "regular_file").write_text("x")
    return {"missing": d / "no_such_file.mp4", "dir": d / "a_dir", "empty": d / "empty.csv",
            "binary": d / "binary.npz", "latin1": d / "latin1.yaml", "below_file": d / "regular_file" / "out",
            "existing_file": d / "regular_file"}


_BAD_INTS = st.sampled_from(["x", "1.5", "", "-1", "0", "-99999999999", "1e400", "nan"])
_BAD_FLOATS = st.sampled_from(["nan", "inf", "-inf", "-1", "0", "x", "1e400", "-1e-300"])
_BAD_WORDS = st.sampled_from(["cnn", "", "ROOT", "\u00e9", "--", "-1"])


_BAD_OVERRIDES = st.sampled_from(["nokey", "identity.k=zero", "identity.k=0", "nosuch.key=1", "gate.tau_on=nan",
                                   "link.drone_ip=3"])
# options naming a choice among words (free text otherwise: a bad word for them is a bad path below)
_WORD_OPTIONS = {"drone", "classifier", "variant", "protocol"}


def _annotation(param: Any) -> Any:
    return param.type_descriptor.annotation


def _bad_value(draw, param: Any, files: dict[str, Path]) -> str:
    ann = _annotation(param)
    if param.name == "set_":
        return draw(_BAD_OVERRIDES)
    if param.name in _WORD_OPTIONS:
        return draw(_BAD_WORDS)
    if ann is int and param.name == "seed":  # any integer is a seed: only non-integers are bad
        return draw(st.sampled_from(["x", "1.5", "", "1e400", "nan"]))
    if ann is int:
        return draw(_BAD_INTS)
    if ann is float:
        return draw(_BAD_FLOATS)
    if (param.name or "") in _OUTPUT_OPTIONS:
        return str(files[draw(st.sampled_from(["below_file", "existing_file"]))])
    kinds = ["missing", "dir", "binary", "latin1"] + ([] if param.name == "config" else ["empty"])  # "" is valid TOML
    return str(files[draw(st.sampled_from(kinds))])


def _valued(cmd: Any) -> list[Any]:
    """Parameters that take a value (flags have nothing bad to give)."""
    out = []
    for p in cmd.params:
        if p.param_type_name == "option" and (p.is_flag or p.count):
            continue
        if p.name in ("help",):
            continue
        out.append(p)
    return out


@st.composite
def invocations(draw, files: dict[str, Path]) -> tuple[list[str], list[str]]:
    """(argv, the inputs given): every required parameter plus a drawn subset of the rest, all bad."""
    path, cmd = draw(st.sampled_from(COMMANDS))
    argv = list(path)
    given: list[str] = []
    if path == ("emulator",):
        from igate.emulator.__main__ import build_parser

        acts = [a for a in build_parser()._actions if a.option_strings and a.dest not in ("help", "ip")]
        # --ip last and always bad: when every drawn value happens to be valid (seed -1, port 0)
        # the emulator must still refuse instead of serving until the deadline
        ip = [a for a in build_parser()._actions if a.dest == "ip"]
        for a in draw(st.lists(st.sampled_from(acts), min_size=0, max_size=3, unique_by=lambda a: a.dest)) + ip:
            kind = {int: _BAD_INTS, float: _BAD_FLOATS}.get(a.type, None)
            if kind is None:
                v = draw(_BAD_FLOATS) if callable(a.type) else str(files[draw(st.sampled_from(["below_file", "existing_file"]))])
            else:
                v = draw(kind)
            if a.dest == "ip":
                v = draw(st.sampled_from(["999.1.1.1", "not-an-ip", ""]))
            argv += [a.option_strings[0], v]
            given += [a.option_strings[0], v]
        return argv, given
    params = _valued(cmd)
    if not params:  # `igate version`, `config keys`: nothing to fuzz; give an unknown option
        argv.append("--no-such-option")
        return argv, ["--no-such-option"]
    required = [p for p in params if p.required]
    optional = [p for p in params if not p.required]
    chosen = required + draw(st.lists(st.sampled_from(optional), min_size=0 if required else 1,
                                      max_size=min(3, len(optional)), unique_by=lambda p: p.name)) if optional else required
    if path == ("fly",):
        # never a real Tello: the drone and camera are always given, and bad
        names = {p.name for p in chosen}
        extra = [p for p in params if p.name in ("drone", "camera") and p.name not in names]
        chosen += extra
    for p in chosen:
        v = _bad_value(draw, p, files)
        if p.param_type_name == "option":
            argv += [p.opts[0], v]
            given.append(p.opts[0])
        else:
            argv.append(v)
        given.append(v)
    return argv, given


def _names_an_input(line: str, given: list[str]) -> bool:
    for g in given:
        if g and g in line:
            return True
        if "=" in g:  # a --set override is named by its key (or its unknown section)
            key = g.split("=", 1)[0]
            if f"'{key}'" in line or f"'{key.split('.')[0]}'" in line:
                return True
        if g.startswith("--") and g[2:].replace("-", "_") in line:  # typer's "'--x'" or config key
            return True
        try:  # a number echoed in canonical form (1e400 -> inf, 1.5 -> 1.5)
            if g and repr(float(g)) in line:
                return True
        except ValueError:
            pass
    return False


def _one(argv: list[str], given: list[str], capsys) -> None:
    old = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(DEADLINE_S)
    try:
        capsys.readouterr()
        rc = main(argv)  # an exception here (any type) fails the example: main has no catch-all
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
    out = capsys.readouterr()
    text = out.err + out.out
    assert rc != 0, (argv, text[-800:])
    assert "Traceback" not in text, (argv, text[-3000:])
    errors = [ln for ln in text.splitlines() if "error:" in ln.lower() or ln.startswith("Error")]
    assert len(errors) == 1, (argv, text[-1500:])
    assert _names_an_input(errors[0], given), (argv, errors[0])


def _run(n: int, files, capsys, tmp_path_factory, *, derandomize: bool):
    cwd = tmp_path_factory.mktemp("fuzzcwd")

    @settings(max_examples=n, deadline=None, database=None, derandomize=derandomize,
              suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow,
                                     HealthCheck.data_too_large])
    @given(inv=invocations(files))
    def prop(inv):
        argv, given_ = inv
        _one(argv, given_, capsys)

    old = os.getcwd()
    os.chdir(cwd)
    try:
        prop()
    finally:
        os.chdir(old)
    # nothing was written where the commands ran (no run directory, no cache, no report)
    assert not any(cwd.iterdir()), sorted(p.name for p in cwd.iterdir())


def test_every_command_is_enumerated() -> None:
    names = {" ".join(p) for p, _ in COMMANDS}
    assert {"fly", "demo", "emulator", "report", "check", "audit", "replay", "train", "capture",
            "calibrate-gate", "eval faces", "eval gesture", "dataset import", "config show"} <= names


def test_cli_fuzz_quick(files, capsys, tmp_path_factory) -> None:
    _run(QUICK_EXAMPLES, files, capsys, tmp_path_factory, derandomize=True)  # the same 40 every run


@pytest.mark.slow
def test_cli_fuzz_full(files, capsys, tmp_path_factory) -> None:
    _run(FULL_EXAMPLES, files, capsys, tmp_path_factory, derandomize=False)  # new ones each run
