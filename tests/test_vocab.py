"""One vocabulary (igate.vocab): modes, gestures, RC axes, and one RC range check."""

from __future__ import annotations

import pytest

from igate import vocab
from igate.control.commands import RcCommand
from igate.control.modes import PRIORITY, Mode
from igate.drone.rc import RcSetpoint
from igate.gesture import labels
from igate.narrator import facts
from igate.runlog.schema import columns


def test_modes_are_the_enums_values_in_priority_order() -> None:
    assert tuple(m.value for m in PRIORITY) == vocab.MODES
    assert set(vocab.MODES) == {m.value for m in Mode}
    assert facts.MODES is vocab.MODES  # the narrator reads the same names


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
