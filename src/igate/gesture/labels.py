"""The gesture vocabulary, fixed once for the whole code base.

Seven commands (paper §IV) plus ``NONE`` for "no hand was read".  ``NONE`` is never a
training class and never commands motion.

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
NONE: str = "none"
ALL_LABELS: tuple[str, ...] = GESTURES + (NONE,)


class LabelError(UserError, ValueError):
    """A label outside the vocabulary."""


def check_label(label: str, *, where: str = "label") -> str:
    """Return ``label`` if it is one of :data:`GESTURES`, else raise :class:`LabelError`."""
    if label not in GESTURES:
        raise LabelError(f"{where}: unknown gesture label {label!r}; expected one of {', '.join(GESTURES)}")
    return label
