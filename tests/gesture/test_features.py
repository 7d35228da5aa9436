"""Feature variants against MediaPipe's own golden landmarks, plus their invariances."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shared_testdata import golden_rows
from igate.gesture.features import (
    FEATURE_DIMS,
    FeatureError,
    features_for,
    features_matrix,
    image_features,
    kinivi2d_features,
    palm_length,
    scale_invariant_features,
)


@pytest.fixture(scope="module")
def golden3d():
    rows = [r for r in golden_rows() if np.all(np.isfinite(r["landmarks"]))]
    assert len(rows) >= 6  # fist, pointing_up(+rotated), thumb_up(+rotated), victory, iOS thumbs-up
    return rows


def test_image_features_is_eq1_flattening_of_golden_rows(golden3d):
    import csv

    from shared_testdata import data_path

    with open(data_path("landmarks", "mediapipe_golden_landmarks.csv"), newline="") as f:
        raw = [r for r in csv.DictReader(f) if r["coord_space"] == "image_normalized" and r["z0"] != ""]
    for r, g in zip(raw, golden3d):
        expected = np.array([float(r[f"{a}{i}"]) for i in range(21) for a in "xyz"])
        f_t = image_features(g["landmarks"])
        assert f_t.shape == (63,)
        np.testing.assert_array_equal(f_t, expected)  # x1, y1, z1, ..., x21, y21, z21
        assert f_t[3 * 8 + 1] == g["landmarks"][8, 1]  # y of the index tip


def test_palm_length_on_golden_pointing_up(golden3d):
    g = next(r for r in golden3d if r["image"].startswith("pointing_up.jpg"))
    lm = g["landmarks"]
    assert palm_length(lm) == pytest.approx(float(np.hypot(*(lm[9, :2] - lm[0, :2]))))
    # A real hand filling part of the photo: palm between 2% and 60% of the frame.
    assert 0.02 < palm_length(lm) < 0.6


def test_scale_invariant_features_on_golden_rows(golden3d):
    for g in golden3d:
        f = scale_invariant_features(g["landmarks"], handedness="Right", mirror_left=True)
        assert f.shape == (63,)
        pts = f.reshape(21, 3)
        np.testing.assert_allclose(pts[0], 0.0, atol=1e-12)  # wrist-relative
        assert np.hypot(*pts[9, :2]) == pytest.approx(1.0)  # divided by the palm length


def test_scale_invariant_is_invariant_to_translation_and_scale(golden3d):
    lm = golden3d[1]["landmarks"]
    moved = lm.copy()
    moved[:, :2] = 0.2 + 0.5 * (lm[:, :2] - lm[0, :2]) + lm[0, :2] * 0.1
    moved[:, 2] = 0.5 * lm[:, 2]
    a = scale_invariant_features(lm, handedness="Right", mirror_left=False)
    b = scale_invariant_features(moved, handedness="Right", mirror_left=False)
    np.testing.assert_allclose(a, b, atol=1e-9)
    # ... while the paper's image features change with hand scale (its cross-session weakness).
    assert np.max(np.abs(image_features(lm) - image_features(moved))) > 0.05


def test_mirror_left_maps_a_mirrored_hand_onto_the_original(golden3d):
    lm = golden3d[2]["landmarks"]
    mirrored = lm.copy()
    mirrored[:, 0] = 1.0 - lm[:, 0]  # the same hand seen in a mirror: MediaPipe calls it the other hand
    right = scale_invariant_features(lm, handedness="Right", mirror_left=True)
    left_mirrored = scale_invariant_features(mirrored, handedness="Left", mirror_left=True)
    np.testing.assert_allclose(right, left_mirrored, atol=1e-12)
    left_plain = scale_invariant_features(mirrored, handedness="Left", mirror_left=False)
    assert np.max(np.abs(right - left_plain)) > 0.5


def test_kinivi2d_matches_the_kinivi_recipe_on_golden(golden3d):
    lm = golden3d[0]["landmarks"]
    w, h = 960, 720
    # Kinivi's own recipe on a mirrored frame, then undo the mirror (negate x) as IGate does.
    px = np.stack([(1.0 - lm[:, 0]) * w, lm[:, 1] * h], axis=1)
    rel = px - px[0]
    rel = rel / np.max(np.abs(rel))
    rel[:, 0] *= -1
    np.testing.assert_allclose(kinivi2d_features(lm, image_wh_px=(w, h)), rel.reshape(-1), atol=1e-12)
    assert features_for("kinivi2d", lm, "Right", False, image_wh_px=(w, h)).shape == (42,)


def test_features_matrix_and_dims(golden3d):
    lms = np.stack([g["landmarks"] for g in golden3d])
    for variant, dim in FEATURE_DIMS.items():
        X = features_matrix(variant, lms, "Right", True, image_wh_px=(640, 480))
        assert X.shape == (len(golden3d), dim)
        assert np.all(np.isfinite(X))


def test_bad_inputs_raise_typed_errors(golden3d):
    lm = golden3d[0]["landmarks"]
    with pytest.raises(FeatureError, match=r"\(21, 3\)"):
        image_features(lm[:20])
    with pytest.raises(FeatureError, match="unknown feature variant"):
        features_for("depth", lm, "Right", False)
    with pytest.raises(FeatureError, match="image_wh_px"):
        features_for("kinivi2d", lm, "Right", False)
    with pytest.raises(FeatureError, match="handedness"):
        scale_invariant_features(lm, handedness="left", mirror_left=True)
    flat = np.zeros((21, 3))
    with pytest.raises(FeatureError, match="degenerate"):
        scale_invariant_features(flat, handedness="Right", mirror_left=False)
    two_d = lm.copy()
    two_d[:, 2] = np.nan
    with pytest.raises(FeatureError, match="kinivi2d"):
        image_features(two_d)


@settings(max_examples=60, deadline=None)
@given(
    scale=st.floats(0.2, 3.0),
    dx=st.floats(-0.3, 0.3),
    dy=st.floats(-0.3, 0.3),
    seed=st.integers(0, 2**16),
)
def test_property_scale_invariant_and_kinivi_ignore_similarity_transforms(scale, dx, dy, seed):
    rng = np.random.default_rng(seed)
    lm = rng.uniform(0.2, 0.8, size=(21, 3))
    lm[9, :2] = lm[0, :2] + rng.uniform(0.05, 0.2, size=2)  # a non-degenerate palm
    t = lm.copy()
    t[:, :2] = (lm[:, :2] - 0.5) * scale + 0.5 + (dx, dy)
    t[:, 2] = lm[:, 2] * scale
    np.testing.assert_allclose(
        scale_invariant_features(lm, handedness="Right", mirror_left=False),
        scale_invariant_features(t, handedness="Right", mirror_left=False),
        rtol=1e-7, atol=1e-9,
    )
    np.testing.assert_allclose(
        kinivi2d_features(lm, image_wh_px=(960, 720)), kinivi2d_features(t, image_wh_px=(960, 720)), atol=1e-9
    )
    assert np.max(np.abs(kinivi2d_features(t, image_wh_px=(960, 720)))) == pytest.approx(1.0)
