"""MediaPipe Hands with several hands in view (max_num_hands 1, 2, 4) on real photos.

Cost: ~5 s (three static graphs, four photos).
"""

from __future__ import annotations

import numpy as np
import pytest

from igate.perception.hands import HandDetector, PerceptionError
from shared_testdata import MEDIAPIPE_WARNINGS, load_bgr

pytestmark = MEDIAPIPE_WARNINGS


@pytest.fixture(scope="module")
def detectors():
    dets = {k: HandDetector(static_image_mode=True, max_num_hands=k) for k in (1, 2, 4)}
    yield dets
    for d in dets.values():
        d.close()


@pytest.mark.parametrize("photo", [("mediapipe_samples", "pose_landmarker_test_image.jpg"),
                                   ("google_samples", "google_sample_woman_hands.jpg")])
def test_two_hands_of_one_person(detectors, photo) -> None:
    img = load_bgr("images", *photo)
    assert len(detectors[1].detect_image(img)) == 1
    two = detectors[2].detect_image(img, seq=3, t_rx=1.5)
    assert len(two) == 2 and {h.handedness for h in two} == {"Left", "Right"}
    assert all(h.seq == 3 and h.t_rx == 1.5 and h.landmarks_norm.shape == (21, 3) for h in two)
    w0, w1 = (h.landmarks_norm[0, :2] for h in two)
    assert np.linalg.norm(w0 - w1) > 0.1  # two different hands, not one twice


def test_four_hands_of_two_people_side_by_side(detectors) -> None:
    a = load_bgr("images", "google_samples", "google_sample_woman_hands.jpg")  # 640 x 960 portrait, two hands
    img = np.ascontiguousarray(np.hstack([a, a[:, ::-1]]))  # near-square: the palm detector's letterbox keeps them large
    hands = detectors[4].detect_image(img)
    assert len(hands) >= 3 and len(detectors[2].detect_image(img)) == 2
    xs = sorted(h.landmarks_norm[0, 0] for h in hands)
    assert xs[0] < 0.5 < xs[-1]  # hands on both people


def test_more_than_four_hands_is_refused() -> None:
    with pytest.raises(PerceptionError, match="max_num_hands"):
        HandDetector(max_num_hands=5)
