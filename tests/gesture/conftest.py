"""Fixtures shared by this area's tests: real MediaPipe detectors (slow to build, so shared)."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def static_hands():
    """One static-image MediaPipe Hands graph shared by tests on unrelated photos."""
    from igate.perception.hands import HandDetector

    with HandDetector(static_image_mode=True, max_num_hands=1, model_complexity=1) as det:
        yield det


# Real photos → real MediaPipe landmarks on a Tello-sized canvas: the 63-feature
# training data for SVM/artifact/train tests.  Rotations turn pointing_up into the four
# directions; victory upright/upside-down is the V-sign FORWARD/BACK pair; thumbs_up is
# CENTER.  Small extra rotations and two placements give several distinct views each.
PHOTO_CLASSES = {
    "UP": ("pointing_up.jpg", 0.0),
    "LEFT": ("pointing_up.jpg", 90.0),
    "DOWN": ("pointing_up.jpg", 180.0),
    "RIGHT": ("pointing_up.jpg", 270.0),
    "FORWARD": ("victory.jpg", 0.0),
    "BACK": ("victory.jpg", 180.0),
    "CENTER": ("thumbs_up.jpg", 0.0),
}


@pytest.fixture(scope="session")
def photo_session():
    from shared_testdata import data_path

    from igate.gesture.photos import landmarks_from_images, session_from_photos

    samples, labels = [], []
    for label, (name, rot) in PHOTO_CLASSES.items():
        got = landmarks_from_images(
            [data_path("images", "google_samples", name)],
            rotations_deg=[rot + d for d in (-12.0, -6.0, 0.0, 6.0, 12.0)],
            scales=(0.8,),
            canvas_wh_px=(960, 720),
            positions_norm=((0.35, 0.5), (0.65, 0.5)),
        )
        samples += got
        labels += [label] * len(got)
    return session_from_photos(samples, labels, session_id="photos-test")
