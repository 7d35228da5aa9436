"""Face detections on hands are not embedded (issue 17): known answers on real photos."""

from __future__ import annotations

import glob
from dataclasses import replace

import cv2
import numpy as np
import pytest

from shared_testdata import MEDIAPIPE_WARNINGS, data_path
from igate.config import PerceptionConfig
from igate.gesture.photos import place_on_canvas, rotate_image
from igate.perception.face_filter import (GEOMETRY, ON_HAND, FaceFilterParams, centre_in_hand, filter_faces,
                                          plausible_face_geometry)
from igate.perception.faces import FaceDetector
from igate.perception.hands import HandDetector

pytestmark = MEDIAPIPE_WARNINGS


@pytest.fixture(scope="module")
def detectors():
    with FaceDetector(min_detection_confidence=0.5) as fd, HandDetector(static_image_mode=True, max_num_hands=2) as hd:
        yield fd, hd


def _real_face_photos():
    out = [data_path("images", "google_samples", n) for n in ("pointing_up.jpg", "thumbs_up.jpg", "google_sample_woman_hands.jpg")]
    out += sorted(glob.glob(str(data_path("images", "hagrid_sample", "call")) + "/*.jpg"))
    out += sorted(glob.glob(str(data_path("images", "hagrid_sample", "four")) + "/*.jpg"))
    return out


def test_real_faces_beside_or_touching_hands_are_kept(detectors):
    """HaGRID "call" puts the hand against the cheek, the Google sample woman has her hands on
    her forehead and face: those faces touch hands but must still be embedded (re-verified)."""
    fd, hd = detectors
    n_faces = n_touching = 0
    for p in _real_face_photos():
        img = cv2.imread(str(p))
        faces, hands = fd.detect_image(img), hd.detect_image(img)
        res = filter_faces(faces, hands)
        assert res.kept == tuple(faces), (p, res.rejected)
        n_faces += len(faces)
        for f in faces:
            x, y, w, h = f.box_norm
            n_touching += any(hx0 < x + w and x < hx1 and hy0 < y + h and y < hy1 for hx0, hy0, hx1, hy1 in
                              (hh.box_norm for hh in hands))
    assert n_faces >= 20 and n_touching >= 5, (n_faces, n_touching)


def test_a_face_detected_on_a_hand_is_not_embedded(detectors):
    """thumbs_down.jpg has no face; on a 960x720 frame at 90% height MediaPipe's face detector
    (default 0.5 confidence) still reports one, centred inside the hand's landmark box."""
    fd, hd = detectors
    img = cv2.imread(str(data_path("images", "google_samples", "thumbs_down.jpg")))
    view = place_on_canvas(img, canvas_wh_px=(960, 720), scale=0.9, centre_norm=(0.5, 0.5))
    faces = fd.detect_image(view, seq=5, t_rx=1.0)
    hands = HandDetector(static_image_mode=True, max_num_hands=1).detect_image(view, seq=4, t_rx=1.0 - 0.033)  # the previous frame
    assert len(faces) == 1 and len(hands) == 1 and centre_in_hand(faces[0], hands[0])
    res = filter_faces(faces, hands, params=FaceFilterParams.from_config(PerceptionConfig()))
    assert res.kept == () and res.rejected == {ON_HAND: 1} and res.n_rejected == 1
    # The same hand seen too long ago (it may have moved away) no longer vetoes the face.
    old = replace(hands[0], t_rx=1.0 - 0.5)
    assert filter_faces(faces, [old]).rejected == {}


def test_implausible_face_geometry_is_not_embedded(detectors):
    """A HaGRID palm crop rotated 90 deg at 30% height draws a low-confidence (0.2) face
    detection whose keypoints are no face (eyes 0.10 of the box apart, nose 1.8 eye
    distances away); every real face above passes the same test."""
    with FaceDetector(min_detection_confidence=0.2) as low:
        img = cv2.imread(str(data_path("images", "hagrid_sample", "four", "105f8f8e-ccd6-45a0-b22a-e314930bc13e.jpg")))
        h, w = img.shape[:2]
        crop = img[66:213, 178:303]  # the hand's landmark box + 40% (as bundled in igate/assets/hands)
        view = place_on_canvas(rotate_image(crop, 90.0), canvas_wh_px=(960, 720), scale=0.3, centre_norm=(0.5, 0.5))
        faces = low.detect_image(view)
    bad = [f for f in faces if not plausible_face_geometry(f)]
    assert len(bad) >= 1
    assert filter_faces(bad, []).rejected == {GEOMETRY: len(bad)}
    fd, _ = detectors
    for p in _real_face_photos():
        assert all(plausible_face_geometry(f) for f in fd.detect_image(cv2.imread(str(p)))), p
