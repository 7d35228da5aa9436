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

# The vocabulary lives in igate.vocab (outside control/ and drone/ so the narrator may
# import it); this module re-exports the gesture half so existing imports keep working.
from igate.vocab import ALL_LABELS, GESTURES, NONE, LabelError, check_label

__all__ = ["ALL_LABELS", "GESTURES", "NONE", "LabelError", "check_label"]
