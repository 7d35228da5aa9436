"""MediaPipe face detection on real photos: all faces, 6 keypoints, seq/t_rx carried."""

from __future__ import annotations

import numpy as np
import pytest

from igate.config import PerceptionConfig
from igate.perception.faces import FaceDetector, PerceptionError
from igate.perception.types import Frame
from shared_testdata import MEDIAPIPE_WARNINGS, load_bgr

pytestmark = MEDIAPIPE_WARNINGS


@pytest.fixture(scope="module")
def faces():
    with FaceDetector.from_config(PerceptionConfig()) as det:
        assert det.model_selection == 1  # full range
        yield det


def test_all_faces_with_keypoints(faces):
    img = load_bgr("images", "mediapipe_samples", "face_detector_testImg.jpeg")
    found = faces.detect(Frame(seq=9, image_bgr=img, t_rx=3.25, t_decoded=3.3, decode_ms=1.0))
    assert len(found) == 2  # README: two faces + a hand
    for f in found:
        assert f.keypoints_norm.shape == (6, 2) and 0.5 <= f.score <= 1.0
        assert (f.seq, f.t_rx, f.image_w_px, f.image_h_px) == (9, 3.25, img.shape[1], img.shape[0])
        x, y, w, h = f.box_norm
        # the eyes and nose tip lie inside the face box
        for kp in f.keypoints_norm[:3]:
            assert x <= kp[0] <= x + w and y <= kp[1] <= y + h
    assert found[0].area_frac >= found[1].area_frac  # largest first


def test_face_and_no_face_photos(faces):
    assert len(faces.detect_image(load_bgr("images", "google_samples", "thumbs_up.jpg"))) == 1
    assert faces.detect_image(load_bgr("images", "google_samples", "thumbs_down.jpg")) == []  # no face


def test_bad_input(faces):
    with pytest.raises(PerceptionError, match="H x W x 3 uint8"):
        faces.detect_image(np.zeros((50, 50, 4), np.uint8))
    with pytest.raises(PerceptionError, match="model_selection"):
        FaceDetector(model_selection=2)
