"""Real MediaPipe landmarks from photo views (the demo's small training set)."""

from __future__ import annotations

import numpy as np
import pytest

from shared_testdata import MEDIAPIPE_WARNINGS, data_path
from igate.gesture.photos import (
    PhotoError,
    bundled_hand_photos,
    landmarks_from_images,
    place_on_canvas,
    rotate_image,
)
from igate.gesture.rule import RuleClassifier
from igate.perception.hands import hand_reading_from_landmarks


pytestmark = MEDIAPIPE_WARNINGS


def test_photo_session_covers_all_classes_with_real_landmarks(photo_session):
    counts = photo_session.class_counts()
    assert all(c >= 6 for c in counts.values()), counts  # up to 10 views each; a few may miss
    assert photo_session.image_wh_px == (960, 720)
    # Views differ: real detections on different images, not copies.
    up = photo_session.landmarks[photo_session.labels == "UP"]
    assert np.min(np.ptp(up[:, 8, 0])) > 0.05


def test_bundled_photos_give_rule_directions_by_rotation():
    photos = bundled_hand_photos()
    assert {"pointing_up", "victory"} <= set(photos)
    got = landmarks_from_images([photos["pointing_up"]], rotations_deg=(0, 90, 180, 270))
    assert [g.rotation_deg for g in got] == [0, 90, 180, 270]
    labels = []
    for g in got:
        r = hand_reading_from_landmarks(g.landmarks_norm, handedness=g.handedness, score=g.score, seq=0, t_rx=0)
        rule = RuleClassifier()
        rule.update(r, t_s=0.0)  # the pointing pose is entered on the 2nd consecutive reading
        labels.append(rule.update(r, t_s=0.0667).label)
    assert labels == ["UP", "LEFT", "DOWN", "RIGHT"]  # +90 is counter-clockwise on screen


def test_canvas_placement_moves_the_landmarks():
    photo = bundled_hand_photos()["pointing_up"]
    got = landmarks_from_images([photo], scales=(0.7,), canvas_wh_px=(960, 720), positions_norm=((0.3, 0.5), (0.7, 0.5)))
    assert len(got) == 2
    dx = got[1].landmarks_norm[:, 0].mean() - got[0].landmarks_norm[:, 0].mean()
    assert dx == pytest.approx(0.4, abs=0.03)


def test_no_hand_views_are_reported(tmp_path):
    misses = []
    blank = np.full((300, 300, 3), 127, np.uint8)
    assert landmarks_from_images([blank], on_miss=lambda *a: misses.append(a)) == []
    assert misses == [("<array>", 0.0, 1.0, None)]


def test_helpers_and_errors(tmp_path):
    img = np.zeros((10, 20, 3), np.uint8)
    assert rotate_image(img, 90).shape == (20, 10, 3)
    assert rotate_image(img, 45).shape[0] > 10
    c = place_on_canvas(np.full((100, 50, 3), 255, np.uint8), canvas_wh_px=(200, 100), scale=0.5, centre_norm=(0.0, 0.5))
    assert c.shape == (100, 200, 3) and c[50, 5].tolist() == [255, 255, 255] and c[50, 100].tolist() == [128, 128, 128]
    with pytest.raises(PhotoError, match="cannot read"):
        landmarks_from_images([tmp_path / "missing.jpg"])
    with pytest.raises(PhotoError, match="no images"):
        landmarks_from_images([])
    with pytest.raises(PhotoError, match="uint8"):
        landmarks_from_images([np.zeros((10, 10), np.uint8)])
    data_path("images")  # the shared folder is only needed by the session fixture
