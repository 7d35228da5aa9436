"""Crops: the similarity fit, the dlib 5-point chip on MediaPipe boxes, the padded crop."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from igate.identity import align
from igate.identity.embedder import CropError
from igate.perception.types import FaceDetection

from face_helpers import largest_face, load_bgr


@settings(max_examples=200, deadline=None)
@given(
    st.floats(-np.pi, np.pi),
    st.floats(0.2, 5.0),
    st.floats(-500, 500),
    st.floats(-500, 500),
)
def test_similarity_transform_recovers_a_known_transform(theta, scale, tx, ty):
    src = align.MEDIAPIPE_TO_ARCFACE_112
    R = scale * np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])
    dst = src @ R.T + [tx, ty]
    M = align.similarity_transform(src, dst)
    np.testing.assert_allclose(M[:, :2], R, atol=1e-6 * max(1.0, scale))
    np.testing.assert_allclose(M[:, 2], [tx, ty], atol=1e-4)


def test_similarity_transform_never_reflects():
    src = align.MEDIAPIPE_TO_ARCFACE_112
    mirrored = src * [-1, 1]
    M = align.similarity_transform(src, mirrored)
    assert np.linalg.det(M[:, :2]) > 0


@pytest.mark.parametrize("bad", [np.zeros((4, 2)), np.full((4, 2), np.nan), np.zeros((1, 2))])
def test_similarity_transform_rejects_degenerate_points(bad):
    with pytest.raises(CropError):
        align.similarity_transform(bad, align.MEDIAPIPE_TO_ARCFACE_112[: len(bad)])


def test_dlib_chip_on_a_real_face_is_aligned_and_sharp(shared_data, face_detector, dlib_embedder):
    img = load_bgr(shared_data / "images" / "google_samples" / "pointing_up.jpg")
    det = largest_face(face_detector, img)
    rgb = cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
    chip = dlib_embedder.prepare(rgb, det)
    assert chip.shape == (150, 150, 3) and chip.dtype == np.uint8
    assert align.sharpness_laplacian_var(chip) > 10.0
    # the chip from the MediaPipe box equals dlib's own descriptor input: embed both ways
    rect = align.dlib_rectangle_for_box(det.box_px)
    shape = dlib_embedder._cropper._shape_predictor(rgb, rect)
    direct = np.asarray(dlib_embedder._net.compute_face_descriptor(rgb, shape))
    via_chip = dlib_embedder.embed_chips(chip[None])[0]
    assert float(via_chip @ (direct / np.linalg.norm(direct))) > 0.9999
    # the MediaPipe box is shrunk by 1/1.1 around its centre for the predictor
    x, y, w, h = det.box_px
    assert rect.width() == pytest.approx(w / 1.1, abs=1.5) and rect.center().x == pytest.approx(x + w / 2, abs=1.0)


def test_rotated_face_still_matches_after_alignment(shared_data, face_detector, dlib_embedder):
    img = load_bgr(shared_data / "images" / "google_samples" / "pointing_up.jpg")
    h, w = img.shape[:2]
    M = cv2.getRotationMatrix2D((w / 2, h / 2), 25, 1.0)
    rot = cv2.warpAffine(img, M, (w, h), borderMode=cv2.BORDER_REFLECT)
    a = dlib_embedder.embed(cv2.cvtColor(img, cv2.COLOR_BGR2RGB), largest_face(face_detector, img))
    b = dlib_embedder.embed(cv2.cvtColor(rot, cv2.COLOR_BGR2RGB), largest_face(face_detector, rot))
    assert float(a @ b) >= 0.95


def test_padded_crop_geometry_and_clipping():
    img = np.zeros((100, 200, 3), np.uint8)
    img[:, 100:] = 255
    chip = align.padded_crop(img, (80, 20, 40, 40), margin=0.5, size_px=112)
    assert chip.shape == (112, 112, 3)
    # crop spans x 60..140: the white half starts in the middle
    assert chip[56, 10, 0] == 0 and chip[56, 100, 0] == 255
    # a box hanging off the frame is clipped, not an error
    assert align.padded_crop(img, (180, 80, 40, 40), margin=0.2, size_px=50).shape == (50, 50, 3)
    with pytest.raises(CropError, match="outside"):
        align.padded_crop(img, (300, 20, 40, 40), margin=0.2, size_px=50)
    with pytest.raises(CropError, match="w, h > 1"):
        align.padded_crop(img, (10, 20, 0, 40), margin=0.2, size_px=50)
    with pytest.raises(CropError, match="uint8"):
        align.padded_crop(img.astype(np.float32), (10, 20, 30, 40), margin=0.2, size_px=50)


def test_padded_dlib_crop_is_an_option(shared_data, face_detector):
    from igate.identity.dlib_embedder import DlibCropper

    img = load_bgr(shared_data / "images" / "google_samples" / "thumbs_up.jpg")
    det = largest_face(face_detector, img)
    chip = DlibCropper(crop="padded", padded_margin=0.2).prepare(cv2.cvtColor(img, cv2.COLOR_BGR2RGB), det)
    assert chip.shape == (150, 150, 3)
