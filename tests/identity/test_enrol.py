"""Enrolment quality rules and the in-memory-only Template, on real images."""

from __future__ import annotations

import copy
import json
import pickle

import cv2
import numpy as np
import pytest

from igate.clock import ManualClock
from igate.config import IdentityConfig
from igate.identity.enrol import EnrolmentError, Template, check_crop_quality, enrol, enrol_from_config

from face_helpers import load_bgr, to_frame


def _unit(rng, n, d=128):
    v = rng.normal(size=(n, d))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def test_template_is_the_renormalised_mean_of_unit_embeddings():
    rng = np.random.default_rng(1)
    raw = rng.normal(size=(5, 128)) * rng.uniform(0.5, 3.0, size=(5, 1))  # not unit norm
    tpl = Template.from_embeddings(raw, embedder_id="x")
    unit = raw / np.linalg.norm(raw, axis=1, keepdims=True)
    want = unit.mean(0) / np.linalg.norm(unit.mean(0))
    np.testing.assert_allclose(tpl.vector, want, atol=1e-6)
    assert tpl.cosine(want.astype(np.float32)) == pytest.approx(1.0, abs=1e-6)
    assert tpl.cosine(unit).shape == (5,)
    with pytest.raises(ValueError, match="dim"):
        tpl.cosine(np.ones(64))
    assert not tpl.vector.flags.writeable


def test_template_refuses_pickle_copy_and_json_and_prints_no_components():
    rng = np.random.default_rng(2)
    tpl = Template.from_embeddings(_unit(rng, 3), embedder_id="dlib_resnet_v1/aligned5")
    for proto in range(pickle.HIGHEST_PROTOCOL + 1):
        with pytest.raises(TypeError, match="memory only"):
            pickle.dumps(tpl, protocol=proto)
    with pytest.raises(TypeError):
        copy.deepcopy(tpl)
    with pytest.raises(TypeError):
        json.dumps(tpl)
    with pytest.raises(TypeError):  # np.save of an object falls back to pickle
        import io

        np.save(io.BytesIO(), np.array([tpl], dtype=object), allow_pickle=True)
    text = repr(tpl) + str(tpl) + f"{tpl}"
    assert "dlib_resnet_v1/aligned5" in text and "n_samples=3" in text
    for c in tpl.vector[:8]:
        assert f"{c:.4f}" not in text


def test_check_crop_quality_reasons(shared_data, face_detector):
    img = load_bgr(shared_data / "images" / "mediapipe_samples" / "face_detector_testImg.jpeg")
    dets = face_detector.detect(to_frame(img))
    assert len(dets) >= 2
    assert check_crop_quality(dets, min_face_px=10, min_score=0.1) == "several_faces"
    assert check_crop_quality([], min_face_px=10, min_score=0.1) == "no_face"
    one = dets[:1]
    assert check_crop_quality(one, min_face_px=10_000, min_score=0.1) == "too_small"
    assert check_crop_quality(one, min_face_px=1, min_score=1.01) == "low_score"
    assert check_crop_quality(one, min_face_px=1, min_score=0.1) is None


def test_enrol_rejects_bad_frames_and_counts_why(shared_data, face_detector, dlib_embedder):
    g = shared_data / "images" / "google_samples"
    face = load_bgr(g / "pointing_up.jpg")
    no_face = load_bgr(g / "thumbs_down.jpg")
    two = load_bgr(shared_data / "images" / "mediapipe_samples" / "face_detector_testImg.jpeg")
    blurred = cv2.GaussianBlur(face, (0, 0), 6)
    tiny = cv2.resize(face, None, fx=0.3, fy=0.3)
    frames = [no_face, two, blurred, tiny, face, face]
    tpl = enrol(frames, face_detector, dlib_embedder, n=2, min_face_px=40, min_score=0.6, min_sharpness=10.0, clock=ManualClock())
    r = tpl.stats.rejected
    assert tpl.n_samples == 2 and tpl.stats.frames_seen == 6
    assert r["no_face"] == 1 and r["several_faces"] == 1
    # the blurred face is detected (MediaPipe is blur-tolerant) but fails the sharpness check
    assert r["blurred"] + r["no_face"] + r["too_small"] + r["low_score"] >= 3
    assert r["blurred"] >= 1 and r["too_small"] >= 1
    assert tpl.stats.min_sample_cosine == pytest.approx(1.0, abs=1e-5)  # the same image twice


def test_enrol_runs_out_of_frames_with_a_clear_error(shared_data, face_detector, dlib_embedder):
    no_face = load_bgr(shared_data / "images" / "google_samples" / "thumbs_down.jpg")
    with pytest.raises(EnrolmentError, match=r"ran out of frames: 0/3 .*no_face"):
        enrol([no_face] * 2, face_detector, dlib_embedder, n=3, clock=ManualClock())


def test_enrol_times_out_on_the_injected_clock(shared_data, face_detector, dlib_embedder):
    clock = ManualClock()
    no_face = load_bgr(shared_data / "images" / "google_samples" / "thumbs_down.jpg")

    def camera():  # a 10 fps camera that never shows a face
        while True:
            clock.advance(0.1)
            yield no_face

    with pytest.raises(EnrolmentError, match="timed out"):
        enrol(camera(), face_detector, dlib_embedder, n=1, timeout_s=1.0, clock=clock)
    assert clock.now() - 1000.0 < 2.0


def test_enrol_rejects_non_images(face_detector, dlib_embedder):
    with pytest.raises(EnrolmentError, match="uint8 BGR"):
        enrol([np.zeros((4, 4))], face_detector, dlib_embedder, n=1, clock=ManualClock())


def test_enrol_from_config_uses_the_sections_values(shared_data, face_detector, dlib_embedder):
    face = load_bgr(shared_data / "images" / "google_samples" / "pointing_up.jpg")
    tpl = enrol_from_config([face] * 3, face_detector, dlib_embedder, IdentityConfig(enrol_n=2), clock=ManualClock())
    assert tpl.n_samples == 2 and tpl.embedder_id == dlib_embedder.embedder_id
