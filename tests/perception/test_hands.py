"""MediaPipe Hands on real photos and a real video, including irregular frame spacing."""

from __future__ import annotations

import numpy as np
import pytest

from igate.config import PerceptionConfig
from igate.perception.hands import HandDetector, PerceptionError
from igate.perception.types import Frame
from shared_testdata import MEDIAPIPE_WARNINGS, golden_rows, load_bgr, small_video_frames

pytestmark = MEDIAPIPE_WARNINGS


def _frame(img, seq=0, t=0.0):
    return Frame(seq=seq, image_bgr=img, t_rx=t, t_decoded=t, decode_ms=0.0)


def test_pointing_up_reading_is_typed_and_carries_seq(static_hands):
    img = load_bgr("images", "google_samples", "pointing_up.jpg")
    hands = static_hands.detect(_frame(img, seq=41, t=12.5))
    assert len(hands) == 1
    h = hands[0]
    assert h.landmarks_norm.shape == (21, 3) and h.seq == 41 and h.t_rx == 12.5
    assert h.handedness in ("Left", "Right") and 0.5 < h.score <= 1.0
    x0, y0, x1, y1 = h.box_norm
    assert x0 == h.landmarks_norm[:, 0].min() and y1 == h.landmarks_norm[:, 1].max()
    assert 0 < h.box_area_norm < 1
    v = h.landmarks_norm[8, :2] - h.landmarks_norm[5, :2]
    assert v[1] < -0.1 and abs(v[0]) < 0.05  # index finger up in the un-mirrored photo


def test_matches_mediapipe_golden_landmarks_on_ios_thumbs_up(static_hands):
    golden = next(r for r in golden_rows() if "gesture_recognizer_ios_thumbs-up.png" in r["image"])
    img = load_bgr("images", "mediapipe_samples", "gesture_recognizer_ios_thumbs-up.png")
    hands = static_hands.detect(_frame(img))
    assert len(hands) == 1
    dxy = np.abs(hands[0].landmarks_norm[:, :2] - golden["landmarks"][:, :2])
    # README: legacy Hands lies within mean |dxy| 0.007 of the Tasks API's expected points.
    assert dxy.mean() < 0.015 and dxy.max() < 0.05


# slow (6.2 s, suite budget): tracking mode stays in the quick set through
# test_irregular_spacing_and_dropped_frames_do_not_break_tracking.
@pytest.mark.slow
def test_tracking_mode_on_video_finds_hands():
    with HandDetector.from_config(PerceptionConfig()) as det:
        found = [len(det.detect(f)) for f in small_video_frames()]
    rate = np.mean(np.array(found[40:]) > 0)  # the hand is up from ~frame 25
    assert rate > 0.9
    assert sum(found[:20]) == 0  # only a face at the start: no false hand


def test_irregular_spacing_and_dropped_frames_do_not_break_tracking(static_hands):
    rng = np.random.default_rng(42)
    kept = set(int(s) for s in np.flatnonzero(rng.random(195) < 0.4))  # ~60% dropped, gaps up to ~0.3 s
    tracked, static_ref = [], []
    with HandDetector(max_num_hands=1, retrack_gap_s=0.5) as det:
        for f in small_video_frames(keep=lambda s: s in kept):
            if f.seq < 30:
                continue
            t = det.detect(f)
            s = static_hands.detect(f)
            tracked.append(t[0].landmarks_norm if t else None)
            static_ref.append(s[0].landmarks_norm if s else None)
        assert det.resets == 0  # no gap exceeded 0.5 s
    both = [(a, b) for a, b in zip(tracked, static_ref) if a is not None and b is not None]
    n_static = sum(b is not None for b in static_ref)
    assert n_static > 30
    assert sum(a is not None for a in tracked) >= 0.9 * n_static
    # Tracking on irregular input lands on the same hand as independent per-frame detection:
    # landmark centroids within a quarter of the hand's extent.  (Exact landmarks differ by
    # a few % of the frame: the landmark model's output depends on its crop, and tracking
    # crops from the previous landmarks instead of a palm detection.)
    # A hand rising fast between kept frames can leave the tracker one call behind (the
    # stale ROI still holds part of the hand), so allow a few frames, not a broken track.
    close = [
        np.hypot(*(a[:, :2].mean(0) - b[:, :2].mean(0))) < 0.25 * float(np.max(np.ptp(b[:, :2], axis=0)))
        for a, b in both
    ]
    assert np.mean(close) >= 0.9


def test_long_gap_resets_tracking_and_still_detects():
    frames = [f for f in small_video_frames(keep=lambda s: s in (100, 101, 102, 103))]
    with HandDetector(max_num_hands=1, retrack_gap_s=0.5) as det:
        assert det.detect(frames[0]) and det.detect(frames[1])
        late = Frame(seq=frames[2].seq, image_bgr=frames[2].image_bgr, t_rx=frames[2].t_rx + 2.0, t_decoded=0, decode_ms=0)
        assert det.detect(late) and det.resets == 1
        # time going backwards (a new stream) also resets rather than trusting the old ROI
        back = Frame(seq=frames[3].seq, image_bgr=frames[3].image_bgr, t_rx=0.0, t_decoded=0, decode_ms=0)
        assert det.detect(back) and det.resets == 2


def test_bad_input_errors(static_hands):
    with pytest.raises(PerceptionError, match="H x W x 3 uint8"):
        static_hands.detect(_frame(np.zeros((100, 100), np.uint8)))
    with pytest.raises(PerceptionError, match="H x W x 3 uint8"):
        static_hands.detect(_frame(np.zeros((100, 100, 3), np.float32)))
    with pytest.raises(PerceptionError, match="expected an igate Frame"):
        static_hands.detect(np.zeros((100, 100, 3), np.uint8))
    det = HandDetector(max_num_hands=1)
    det.close()
    with pytest.raises(PerceptionError, match="closed"):
        det.detect(_frame(np.zeros((64, 64, 3), np.uint8)))
    with pytest.raises(PerceptionError, match="model_complexity"):
        HandDetector(max_num_hands=1, model_complexity=2)


def test_settings_come_from_the_config_in_one_place():
    """HandDetector repeats no config default: a setting left out is the config's (CONFIG_FIELDS),
    from_config takes every one of a given section's, and max_num_hands is each caller's choice.
    Cost: two graph builds, 0.12 s at load 1.5."""
    import inspect
    from dataclasses import fields, replace

    from igate.config import Config
    from igate.perception.hands import CONFIG_FIELDS

    settings = set(inspect.signature(HandDetector).parameters) - {"max_num_hands", "static_image_mode", "config"}
    assert set(CONFIG_FIELDS) == settings
    assert set(CONFIG_FIELDS.values()) <= {f.name for f in fields(PerceptionConfig)}
    base = PerceptionConfig()
    cfg = replace(base, max_num_hands=3, hand_retrack_gap_s=0.8, hand_palm_redetect_every_calls=3,
                  hand_palm_redetect_after_s=0.2)
    with HandDetector(max_num_hands=1) as d0, HandDetector.from_config(cfg) as d1:
        assert (d0.max_num_hands, d0.retrack_gap_s, d0.graph, d0.palm_gate.every_calls, d0.palm_gate.after_s) == (
            1, base.hand_retrack_gap_s, base.hand_graph, base.hand_palm_redetect_every_calls,
            base.hand_palm_redetect_after_s)
        assert (d1.max_num_hands, d1.retrack_gap_s, d1.palm_gate.every_calls, d1.palm_gate.after_s) == (3, 0.8, 3, 0.2)
    with pytest.raises(TypeError, match="PerceptionConfig"):
        HandDetector.from_config(Config())
    with pytest.raises(TypeError, match="max_num_hands"):
        HandDetector()
