"""The vocabulary, one module for the whole code base (issue 15.5): modes, gestures, RC axes.

Outside ``control/`` and ``drone/`` so that anything — the narrator included (it may
import neither) — reads the same names.  ``igate.gesture.labels`` re-exports the
gesture half; ``igate.control.modes.Mode`` is the enum whose values are
:data:`MODES`; the RC check here is the one range check of an RC axis
(``RcCommand`` and the sender's ``RcSetpoint`` both call it).

Gestures: seven commands (paper §IV), plus two answers that are not commands: ``OTHER``
("a hand, but not a gesture of the vocabulary", issue 17; a possible SVM training class) and
``NONE`` ("no hand was read"; never a training class). Neither ever commands motion: the
arbiter treats both as no reading (:data:`NOT_A_COMMAND`).  Direction convention (the Tello
camera is **not** mirrored): a label names where the index finger points *in the
camera's own image*; ``UP``/``DOWN`` are image up/down; ``FORWARD``/``BACK`` are depth.
"""

from __future__ import annotations

from typing import Final

from igate.errors import UserError

# ---------------------------------------------------------------- gestures

GESTURES: tuple[str, ...] = ("CENTER", "LEFT", "RIGHT", "UP", "DOWN", "FORWARD", "BACK")
OTHER: str = "OTHER"
NONE: str = "none"
#: Labels a session / training set may carry: the commands and the "not a gesture" class.
TRAIN_LABELS: tuple[str, ...] = GESTURES + (OTHER,)
#: Labels a classifier may output.
ALL_LABELS: tuple[str, ...] = GESTURES + (OTHER, NONE)
#: Outputs that never command motion and that the arbiter treats as "no reading".
NOT_A_COMMAND: frozenset[str] = frozenset({OTHER, NONE})


class LabelError(UserError, ValueError):
    """A label outside the vocabulary."""


def check_label(label: str, *, where: str = "label") -> str:
    """Return ``label`` if it is one of :data:`GESTURES`, else raise :class:`LabelError`."""
    if label not in GESTURES:
        raise LabelError(f"{where}: unknown gesture label {label!r}; expected one of {', '.join(GESTURES)}")
    return label


def check_train_label(label: str, *, where: str = "label") -> str:
    """Return ``label`` if it is one of :data:`TRAIN_LABELS` (a gesture or ``OTHER``)."""
    if label not in TRAIN_LABELS:
        raise LabelError(f"{where}: unknown gesture label {label!r}; expected one of {', '.join(TRAIN_LABELS)}")
    return label


# ---------------------------------------------------------------- modes

#: The arbiter's modes, highest priority first (``igate.control.modes.PRIORITY``).
MODES: tuple[str, ...] = (
    "BATTERY_FAILSAFE", "LINK_LOST", "VIDEO_STALE", "GESTURE", "FACE_FOLLOW", "SEARCH", "HOVER",
)

# ---------------------------------------------------------------- RC axes

RC_LIMIT: Final[int] = 100  # the SDK's range for every rc axis: -100..100

#: One axis, its names: (arbiter/RcCommand field, SDK position in ``rc a b c d``,
#: decisions column, commands column).  The log columns are the run schema.
RC_AXES: tuple[tuple[str, str, str, str], ...] = (
    ("roll", "a", "cmd_lr", "logged_lr"),
    ("pitch", "b", "cmd_fb", "logged_fb"),
    ("throttle", "c", "cmd_ud", "logged_ud"),
    ("yaw", "d", "cmd_yaw", "logged_yaw"),
)


class RcRangeError(ValueError):
    """An RC axis that is not an int in -100..100 (the one error type for it)."""


def check_rc_axis(name: str, v: object, *, where: str = "rc ") -> int:
    """``v`` if it is an int (not a bool) in -RC_LIMIT..RC_LIMIT, else :class:`RcRangeError`."""
    if isinstance(v, bool) or not isinstance(v, int) or not -RC_LIMIT <= v <= RC_LIMIT:
        raise RcRangeError(f"{where}{name} must be an int in -{RC_LIMIT}..{RC_LIMIT}, got {v!r}")
    return v
