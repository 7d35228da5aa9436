"""The issue's real-face checks with the default embedder (dlib, 5-point aligned, 0.95/0.93)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from igate.clock import ManualClock
from igate.config import IdentityConfig
from igate.identity.enrol import Template, enrol
from igate.identity.gate import SchmittGate, ScoredCrop

from face_helpers import embed_image, largest_face, load_bgr, to_frame

TAU_ON, TAU_OFF = IdentityConfig().thresholds()


def test_default_thresholds_are_dlibs():
    assert (TAU_ON, TAU_OFF) == (0.95, 0.93)


def test_same_woman_in_two_google_samples_scores_above_tau_on(shared_data, face_detector, dlib_embedder):
    g = shared_data / "images" / "google_samples"
    a = embed_image(face_detector, dlib_embedder, load_bgr(g / "pointing_up.jpg"))
    b = embed_image(face_detector, dlib_embedder, load_bgr(g / "thumbs_up.jpg"))
    assert a is not None and b is not None
    assert a.shape == (128,) and a.dtype == np.float32
    assert np.linalg.norm(a) == pytest.approx(1.0, abs=1e-5)
    cos = float(a @ b)
    assert cos >= TAU_ON, cos  # measured 0.969


@pytest.fixture(scope="module")
def video_template(video_frames, face_detector, dlib_embedder):
    clock = ManualClock()
    frames = (to_frame(img, seq=i, t_rx=clock.now()) for i, img in enumerate(video_frames[:40]))
    tpl = enrol(frames, face_detector, dlib_embedder, n=20, clock=clock, keep_samples=True)
    return tpl


def test_enrolled_on_first_video_frames_the_gate_is_open_on_later_frames(video_frames, video_template, face_detector, dlib_embedder):
    tpl = video_template
    assert tpl.n_samples == 20 and tpl.stats.accepted == 20
    assert tpl.stats.frames_seen <= 40
    start = tpl.stats.frames_seen  # frames after the enrolment ones
    later = video_frames[start:][::2]  # every 4th original frame (the paper's faces-every-4th)
    assert len(later) >= 15
    gate = SchmittGate.from_config(IdentityConfig())
    t = 500.0
    scored = opened = 0
    scores = []
    for i, img in enumerate(later):
        t += 4 / 25.0  # 4 frames at 25 fps
        det = largest_face(face_detector, img, seq=i, t_rx=t)
        crops = []
        if det is not None:
            s = tpl.cosine(dlib_embedder.embed(cv2.cvtColor(img, cv2.COLOR_BGR2RGB), det))
            scores.append(s)
            crops = [ScoredCrop(s, t)]
        state = gate.update(crops, now=t + 0.12)  # ~one dlib descriptor later: fresh
        if crops:
            scored += 1
            opened += state.authorized
    assert scored >= 15
    assert opened / scored >= 0.80, (opened, scored, np.round(scores, 3))


def test_hagrid_impostors_are_scored_and_none_opens_the_gate(shared_data, video_template, face_detector, dlib_embedder):
    paths = sorted((shared_data / "images" / "hagrid_sample").glob("*/*.jpg"))
    assert len(paths) >= 15
    scored = []
    fta = 0
    for p in paths:
        e = embed_image(face_detector, dlib_embedder, load_bgr(p))
        if e is None:
            fta += 1
            continue
        scored.append(video_template.cosine(e))
    assert len(scored) >= 15, (len(scored), fta)
    gate = SchmittGate.from_config(IdentityConfig())
    t = 0.0
    for s in scored:
        t += 0.2
        assert not gate.update([ScoredCrop(s, t)], now=t).authorized, s
    assert max(scored) < TAU_ON


def test_grace_hopper_enrolled_does_not_admit_astronaut(face_detector, dlib_embedder, grace_hopper_bgr, astronaut_bgr):
    # one still repeated N=3 times: the template of that single image
    tpl = enrol([grace_hopper_bgr] * 3, face_detector, dlib_embedder, n=3, clock=ManualClock())
    e = embed_image(face_detector, dlib_embedder, astronaut_bgr)
    assert e is not None
    s = tpl.cosine(e)
    gate = SchmittGate.from_config(IdentityConfig())
    assert not gate.update([ScoredCrop(s, 1.0)], now=1.0).authorized
    assert s < TAU_OFF, s
    # and she admits herself
    own = embed_image(face_detector, dlib_embedder, grace_hopper_bgr)
    assert tpl.cosine(own) >= TAU_ON
