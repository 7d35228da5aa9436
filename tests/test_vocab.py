"""One vocabulary (igate.vocab): modes, gestures, RC axes, and one RC range check."""

from __future__ import annotations

import ast
import pickle
from pathlib import Path

import pytest

from igate import vocab
from igate.control.commands import RcCommand
from igate.control.modes import PRIORITY, Mode
from igate.analysis.metrics import view
from igate.drone.rc import RcSetpoint
from igate.gesture import labels
from igate.narrator import facts
from igate.runlog.schema import columns
from igate.runtime import protocols


def _mode_copies(source: str) -> list[tuple[int, str]]:
    """Where ``source`` lists the mode names itself instead of reading igate.vocab.

    A copy is a tuple/list/set literal naming four or more modes (a named subset, such as
    the three safety modes, is a statement about those modes, not a copy of the list), an
    enum-like class body assigning three or more mode names, or a dict keyed by three or
    more modes that does not cover all of them (a per-mode table gone stale).
    """
    names = set(vocab.MODES)

    def strs(nodes) -> set[str]:
        return {n.value for n in nodes if isinstance(n, ast.Constant) and n.value in names}

    out = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, (ast.Tuple, ast.List, ast.Set)) and len(strs(node.elts)) >= 4:
            out.append((node.lineno, "a list of the modes"))
        elif isinstance(node, ast.Dict) and len(keys := strs(k for k in node.keys if k is not None)) >= 3 \
                and keys != names:
            out.append((node.lineno, f"a per-mode table without {sorted(names - keys)}"))
        elif isinstance(node, ast.ClassDef) and len(strs(
                st.value for st in node.body if isinstance(st, ast.Assign))) >= 3:
            out.append((node.lineno, "an enum of the modes"))
    return out


def test_no_module_copies_the_mode_names() -> None:
    """One definition: every mode list in src/igate derives from igate.vocab.MODES."""
    src = Path(vocab.__file__).parent
    found = {str(p.relative_to(src)): c for p in sorted(src.rglob("*.py"))
             if p != Path(vocab.__file__) and (c := _mode_copies(p.read_text(encoding="utf-8")))}
    assert found == {}


def test_the_copy_detector_sees_the_old_copies() -> None:
    """The detector finds the shapes the copies had (issue 15): an enum, a tuple, a stale table."""
    enum_src = "class Mode(StrEnum):\n" + "".join(f"    {m} = {m!r}\n" for m in vocab.MODES)
    tuple_src = f"MODES = {vocab.MODES!r}\n_MODES = {vocab.MODES + ('*',)!r}\n"
    table_src = "T = {" + ", ".join(f"{m!r}: 'x'" for m in vocab.MODES[1:]) + "}\n"
    assert [k for _, k in _mode_copies(enum_src)] == ["an enum of the modes"]
    assert len(_mode_copies(tuple_src)) == 2
    assert _mode_copies(table_src) == [(1, "a per-mode table without ['BATTERY_FAILSAFE']")]
    assert _mode_copies("SAFE = ('BATTERY_FAILSAFE', 'LINK_LOST', 'VIDEO_STALE')\n") == []


def test_the_mode_enum_is_built_from_the_vocabulary() -> None:
    """Member names, values (the log's mode strings) and priority order are vocab.MODES."""
    assert [(m.name, m.value) for m in Mode] == [(n, n) for n in vocab.MODES]
    assert PRIORITY == tuple(Mode) and [m.rank for m in PRIORITY] == list(range(len(vocab.MODES)))
    assert pickle.loads(pickle.dumps(Mode.GESTURE)) is Mode.GESTURE  # the functional enum pickles
    assert facts.MODES is vocab.MODES and view.MODES is vocab.MODES  # narrator, metrics: the same object
    assert protocols._MODES == vocab.MODES + ("*",)  # trial scripts: a mode or any


def test_gesture_labels_re_export_the_vocabulary() -> None:
    assert labels.GESTURES is vocab.GESTURES and labels.NONE is vocab.NONE
    assert labels.check_label is vocab.check_label


def test_rc_axes_name_the_schema_columns() -> None:
    assert [a for a, *_ in vocab.RC_AXES] == list(RcCommand().to_dict())
    for _, _, decision_col, command_col in vocab.RC_AXES:
        assert decision_col in columns("decisions") and command_col in columns("commands")


@pytest.mark.parametrize("bad", [101, -101, 1.5, True, "3"])
def test_one_range_check_one_error_type(bad) -> None:
    with pytest.raises(vocab.RcRangeError, match="yaw must be an int in -100..100"):
        RcCommand(yaw=bad)
    with pytest.raises(vocab.RcRangeError, match="yaw must be an int in -100..100"):
        RcSetpoint(0, 0, 0, bad, 0.0)
    for v in (-100, 0, 100):
        assert vocab.check_rc_axis("yaw", v) == v


@pytest.mark.parametrize("bad", [101, -101, 150])
def test_the_wire_uses_the_one_range_check(bad) -> None:
    """The rc wire grammar, formatting and parsing, raises the one RC error type with the one
    check's message (and stays a CommandRangeError, so the protocol's contract holds)."""
    from igate.drone.protocol import CommandRangeError, format_command, parse_command

    expected = f"rc: yaw must be an int in -100..100, got {bad}"
    for call in (lambda: format_command("rc", 0, 0, 0, bad), lambda: parse_command(f"rc 0 0 0 {bad}")):
        with pytest.raises(vocab.RcRangeError) as err:
            call()
        assert str(err.value) == expected and isinstance(err.value, CommandRangeError)
    with pytest.raises(vocab.RcRangeError, match="yaw must be an int in -100..100"):
        RcCommand(yaw=bad)  # the same words from the arbiter's command
    assert parse_command("rc -100 0 0 100").args == (-100, 0, 0, 100)


def test_paper_constants_have_no_class_defaults() -> None:
    """SchmittGate, FollowLaw and SearchSweep take their constants from the config only."""
    import inspect

    from igate.control.follow import FollowLaw
    from igate.control.search import SearchSweep
    from igate.identity.gate import SchmittGate

    for cls in (FollowLaw, SearchSweep):
        with pytest.raises(TypeError):
            cls()
    params = inspect.signature(SchmittGate.__init__).parameters
    assert all(p.default is inspect.Parameter.empty for n, p in params.items() if n != "self")
    assert all(p.kind is inspect.Parameter.KEYWORD_ONLY for n, p in params.items() if n != "self")
