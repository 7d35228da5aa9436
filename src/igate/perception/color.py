"""BGR -> RGB for MediaPipe and the face croppers (the video path delivers BGR)."""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["bgr_to_rgb"]


def bgr_to_rgb(image_bgr: np.ndarray) -> np.ndarray:
    """A new contiguous RGB copy of a BGR uint8 image.

    cv2.cvtColor, not ``np.ascontiguousarray(img[:, :, ::-1])``: on a 960x720 frame the
    numpy strided copy takes 2.3 ms and cvtColor 0.07 ms (medians of 200 calls each,
    side by side on this 2-core host).  The hand stage, the face stage and the identity
    hand-over each convert once, so the numpy copy put ~2.3 ms on every hand or face
    frame's camera-to-command time.
    """
    return cv2.cvtColor(np.asarray(image_bgr), cv2.COLOR_BGR2RGB)
