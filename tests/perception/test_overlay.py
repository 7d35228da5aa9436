"""Overlay drawing: the skeleton lands on the landmarks, face boxes and text are drawn."""

from __future__ import annotations

import numpy as np
import pytest

from igate.perception import overlay
from igate.perception.hands import hand_reading_from_landmarks
from igate.perception.types import FaceDetection
from shared_testdata import golden_rows


def test_skeleton_drawn_at_landmark_pixels():
    lm = next(r for r in golden_rows() if r["image"].startswith("victory.jpg"))["landmarks"]
    r = hand_reading_from_landmarks(lm, handedness="Right", score=0.9, seq=1, t_rx=0)
    img = np.zeros((480, 640, 3), np.uint8)
    out = overlay.draw_hand(img, r)
    assert out is img
    for i in (0, 5, 8, 20):
        x, y = int(round(lm[i, 0] * 640)), int(round(lm[i, 1] * 480))
        assert img[y, x].any(), i
    assert len(overlay.HAND_CONNECTIONS) == 21
    # rule joints highlighted red (BGR)
    x, y = int(round(lm[8, 0] * 640)), int(round(lm[8, 1] * 480))
    assert tuple(img[y, x]) == (0, 0, 255)


def test_faces_text_progress():
    img = np.zeros((200, 300, 3), np.uint8)
    f = FaceDetection(box_norm=(0.1, 0.2, 0.3, 0.4), keypoints_norm=np.full((6, 2), 0.25), score=0.93, seq=1, t_rx=0,
                      image_w_px=300, image_h_px=200)
    overlay.draw_faces(img, [f], labels=["S=0.97"])
    assert img[40, 30:120].any()  # top edge of the box at y = 0.2 * 200
    blank = np.zeros_like(img)
    overlay.draw_text_lines(blank, ["GATE OPEN", "mode GESTURE"])
    assert blank[:60].any()
    bar = np.zeros_like(img)
    overlay.draw_progress(bar, 0.5)
    assert bar[-2, 100].tolist() == [0, 200, 0] and bar[-2, 250].tolist() == [40, 40, 40]
    with pytest.raises(ValueError, match="uint8 BGR"):
        overlay.draw_progress(np.zeros((10, 10)), 0.1)
