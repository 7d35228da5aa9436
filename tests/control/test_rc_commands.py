import pytest
from hypothesis import given, strategies as st

from igate.config import ControlConfig
from igate.control.commands import (
    GESTURE_DIRECTIONS, GESTURE_LABELS, NO_GESTURE, ZERO, RcCommand, RcCommandError, gesture_command,
)
from igate.gesture import labels


def test_axes_validate_and_name_the_axis():
    assert RcCommand(1, -2, 3, -100).as_sdk() == (1, -2, 3, -100)
    for bad in (101, -101, 1.5, True, "3"):
        with pytest.raises(RcCommandError, match="RcCommand.yaw"):
            RcCommand(yaw=bad)


@given(st.floats(-1e6, 1e6), st.floats(-1e6, 1e6), st.integers(0, 100))
def test_clamped_rounds_and_saturates(x, y, limit):
    c = RcCommand.clamped(roll=x, yaw=y, limit=limit)
    assert -limit <= c.roll <= limit and -limit <= c.yaw <= limit
    if abs(x) <= limit - 0.5:
        assert c.roll == round(x)
    assert c.pitch == 0 and c.throttle == 0


def test_clamped_refuses_non_finite():
    with pytest.raises(RcCommandError, match="pitch must be finite"):
        RcCommand.clamped(pitch=float("nan"))


def test_is_zero():
    assert ZERO.is_zero and RcCommand().is_zero
    assert not RcCommand(yaw=1).is_zero and not RcCommand(roll=-1).is_zero


def test_vocabulary_is_the_gesture_modules():
    assert GESTURE_LABELS == labels.GESTURES and NO_GESTURE == labels.NONE
    assert set(GESTURE_DIRECTIONS) == set(labels.GESTURES)


def test_gesture_mapping_signs_at_configured_speed():
    speed = ControlConfig().gesture_rc()
    assert speed == 65
    g = lambda lab: gesture_command(lab, speed_rc=speed)  # noqa: E731
    # Camera not mirrored, aircraft faces the operator: image-left = the aircraft's own left.
    assert g("LEFT") == RcCommand(roll=-65)
    assert g("RIGHT") == RcCommand(roll=65)
    assert g("UP") == RcCommand(throttle=65)
    assert g("DOWN") == RcCommand(throttle=-65)
    assert g("FORWARD") == RcCommand(pitch=65)  # toward the operator (camera direction)
    assert g("BACK") == RcCommand(pitch=-65)
    assert g("CENTER").is_zero and g(NO_GESTURE).is_zero
    assert all(g(lab).yaw == 0 for lab in GESTURE_LABELS)


def test_unknown_gesture_label_is_a_clear_error():
    with pytest.raises(RcCommandError, match="'SIDEWAYS' is not one of CENTER"):
        gesture_command("SIDEWAYS", speed_rc=65)


def test_other_maps_to_zero_not_a_command():
    from igate.control.commands import NOT_A_GESTURE
    from igate.gesture import labels

    assert NOT_A_GESTURE == labels.OTHER == "OTHER"
    assert NOT_A_GESTURE not in GESTURE_LABELS and NOT_A_GESTURE != NO_GESTURE
    assert gesture_command(NOT_A_GESTURE, speed_rc=65).is_zero
    assert labels.NOT_A_COMMAND == {labels.OTHER, labels.NONE}
