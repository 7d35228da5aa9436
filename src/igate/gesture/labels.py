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

# The vocabulary lives in igate.vocab (outside control/ and drone/ so the narrator may
# import it); this module re-exports the gesture half so existing imports keep working.
from igate.vocab import (ALL_LABELS, GESTURES, NONE, NOT_A_COMMAND, OTHER, TRAIN_LABELS, LabelError,
                         check_label, check_train_label)

__all__ = ["ALL_LABELS", "GESTURES", "NONE", "NOT_A_COMMAND", "OTHER", "TRAIN_LABELS", "LabelError",
           "check_label", "check_train_label"]
