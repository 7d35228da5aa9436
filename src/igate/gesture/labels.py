"""The gesture vocabulary, fixed once for the whole code base.

Seven commands (paper §IV), plus two answers that are not commands:

``OTHER`` ("not a gesture", issue 17)
    A hand was read, but it is not a deliberate gesture of the vocabulary (a relaxed
    hand, a fist, horns, a thumbs-down, ...).  Distinct from ``CENTER``, which is a
    deliberate hover command, and from ``NONE``.  It never moves the aircraft: the
    arbiter treats it exactly like no reading (and logs the reason
    ``hover_not_a_gesture``).  Both classifiers can give it; it may be a training class
    of the SVM (:data:`TRAIN_LABELS`).
``NONE`` (``"none"``)
    No hand was read.  Never a training class; the evaluation treats it as missing.

Direction convention (the Tello camera is **not** mirrored): a label names where the
index finger points *in the camera's own image*.  A finger pointing to the image's left
reads ``LEFT``; the aircraft faces the operator, so moving to its own left moves it
toward where the finger points.  ``UP``/``DOWN`` are image up/down (y decreasing /
increasing).  ``FORWARD``/``BACK`` are depth: for the rule a growing / shrinking hand,
for the SVM whatever static pose the training data cued.
"""

from __future__ import annotations

from igate.errors import UserError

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
