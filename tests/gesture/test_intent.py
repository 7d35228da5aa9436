"""Command intent (issue 17): the rule reads a direction only from a pointing hand.

Known answers on real MediaPipe landmarks of real photos: the bundled pointing photo in
its four rotations at the demo's hand distances reads its direction; thumbs-up,
thumbs-down, V-sign, "call", a fist and the horns-like index+little-finger hand read
OTHER; open palms read CENTER (the vocabulary's hover).
"""

from __future__ import annotations

import glob

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from shared_testdata import MEDIAPIPE_WARNINGS, data_path, golden_rows
from igate.config import GestureConfig
from igate.gesture.features import digit_flexion_deg
from igate.gesture.pose import NO_POSE, PALM, POINTING, PoseError, PoseHysteresis, PoseThresholds, classify_pose
from igate.gesture.rule import RuleClassifier
from igate.perception.hands import hand_reading_from_landmarks

pytestmark = MEDIAPIPE_WARNINGS

# The demo's hand: 0.20 m tall cut-out at 0.6-0.8 m before a 1344 px focal length
# (igate.demo.scene) = 336-448 px on the 720 px frame: photo height / canvas height.
DEMO_SCALES = (0.47, 0.53, 0.62)
ROT_TO_LABEL = {0.0: "UP", 90.0: "LEFT", 180.0: "DOWN", 270.0: "RIGHT"}


def _reading(lm, wh, seq=0, t=0.0):
    return hand_reading_from_landmarks(lm, handedness="Right", score=1.0, seq=seq, t_rx=t, image_wh_px=wh)


def _read_still(lm, wh, *, n=3, rule=None):
    """A still hand held for n readings at 15 Hz; returns the labels."""
    rule = rule or RuleClassifier.from_config(GestureConfig())
    return [rule.update(_reading(lm, wh, seq=k, t=k / 15), t_s=k / 15).label for k in range(n)]


@pytest.fixture(scope="module")
def pointing_views():
    from igate.demo.scene import hand_cutout
    from igate.gesture.photos import landmarks_from_images

    return landmarks_from_images([hand_cutout()], rotations_deg=tuple(ROT_TO_LABEL), scales=DEMO_SCALES,
                                 canvas_wh_px=(960, 720), positions_norm=((0.35, 0.5), (0.65, 0.5)))


@pytest.fixture(scope="module")
def photo_views():
    """name -> MediaPipe views (4 rotations) of real photos of non-pointing hands."""
    from igate.gesture.photos import landmarks_from_images

    rots = tuple(ROT_TO_LABEL)
    g = lambda *p: str(data_path("images", *p))  # noqa: E731
    return {
        "thumbs_down": landmarks_from_images([g("google_samples", "thumbs_down.jpg")], rotations_deg=rots),
        "thumbs_up": landmarks_from_images([g("google_samples", "thumbs_up.jpg"),
                                            g("mediapipe_samples", "gesture_recognizer_hand_thumb_up.jpg"),
                                            g("mediapipe_samples", "hand_landmarker_test_image.jpg")], rotations_deg=rots),
        "victory": landmarks_from_images([g("google_samples", "victory.jpg")], rotations_deg=rots),
        "call": landmarks_from_images(sorted(glob.glob(g("hagrid_sample", "call") + "/*.jpg"))),
        "open_palm": landmarks_from_images(sorted(glob.glob(g("hagrid_sample", "four") + "/*.jpg"))
                                           + [g("mediapipe_samples", "pose_landmarker_test_image.jpg"),
                                              g("google_samples", "google_sample_woman_hands.jpg")], rotations_deg=rots),
    }


def test_pointing_photo_reads_its_direction_in_4_rotations_at_demo_distances(pointing_views):
    assert len(pointing_views) == 4 * len(DEMO_SCALES) * 2  # every view detected
    for v in pointing_views:
        labels = _read_still(v.landmarks_norm, v.image_wh_px)
        want = ROT_TO_LABEL[v.rotation_deg]
        assert labels == ["OTHER", want, want], (v.rotation_deg, v.scale, labels)  # entered on reading 2


@pytest.mark.parametrize("name", ["thumbs_down", "thumbs_up", "victory", "call"])
def test_non_vocabulary_hands_read_other(photo_views, name):
    views = photo_views[name]
    assert len(views) >= 4, name
    for v in views:
        assert _read_still(v.landmarks_norm, v.image_wh_px, n=4) == ["OTHER"] * 4, (name, v.source, v.rotation_deg)


def test_open_palms_read_center_never_motion(photo_views):
    views = photo_views["open_palm"]
    assert len(views) >= 12
    for v in views:
        labels = _read_still(v.landmarks_norm, v.image_wh_px, n=4)
        assert labels[1:] == ["CENTER"] * 3, (v.source, v.rotation_deg, labels)


def test_fist_golden_landmarks_read_other():
    fist = next(r for r in golden_rows() if r["image"].startswith("fist.jpg"))["landmarks"]
    assert _read_still(fist, None, n=4) == ["OTHER"] * 4
    # The paper's rule as deployed read the same fist as a command-capable CENTER.
    assert RuleClassifier(intent=False).update(_reading(fist, None), t_s=0).label == "CENTER"


def test_horns_like_index_and_little_finger_reads_other():
    """notbowen's Left/Right rows are index AND little finger extended sideways (real rows):
    a horns-like hand, not the pointing pose, so the rule never reads a direction from them."""
    from igate.gesture.importers import import_kinivi_csv

    s = import_kinivi_csv(data_path("landmarks", "notbowen_tello7", "keypoint.csv"))
    rows = np.flatnonzero(np.isin(s.labels, ["LEFT", "RIGHT"]))
    fl = np.array([digit_flexion_deg(s.landmarks[i], image_wh_px=None) for i in rows])
    assert np.median(fl[:, 4]) < 40 and np.median(fl[:, 1]) < 40  # little finger and index extended
    rule = RuleClassifier.from_config(GestureConfig())
    got = [rule.update(_reading(s.landmarks[i], None, seq=k, t=k / 30), t_s=k / 30).label for k, i in enumerate(rows)]
    assert set(got) == {"OTHER"}


def test_growing_non_pointing_hand_is_not_forward():
    """Depth needs the pointing pose too: a fist growing 50% per reading stays OTHER."""
    fist = next(r for r in golden_rows() if r["image"].startswith("fist.jpg"))["landmarks"]
    rule = RuleClassifier.from_config(GestureConfig())
    c = fist[:, :2].mean(axis=0)
    for k in range(6):
        lm = fist.copy()
        lm[:, :2] = c + (1.5 ** k) * 0.3 * (fist[:, :2] - c)
        p = rule.update(_reading(lm, None, seq=k, t=k / 15), t_s=k / 15)
        assert p.label == "OTHER" and p.reason == "not_pointing"
    assert p.delta_s > 0.18  # the paper's rule would have read FORWARD


def test_pointing_hand_growing_reads_forward(pointing_views):
    up = next(v for v in pointing_views if v.rotation_deg == 0.0 and v.scale == DEMO_SCALES[0])
    lm0 = up.landmarks_norm
    c = lm0[:, :2].mean(axis=0)
    rule = RuleClassifier.from_config(GestureConfig())
    labels = []
    for k in range(4):
        lm = lm0.copy()
        lm[:, :2] = c + (1.4 ** k) * (lm0[:, :2] - c) * 0.5
        labels.append(rule.update(_reading(lm, up.image_wh_px, seq=k, t=k / 15), t_s=k / 15).label)
    assert labels[0] == "OTHER" and labels[1:] == ["FORWARD"] * 3


# --------------------------------------------------------------------------- hysteresis


def _flex(index, others, *, mcp=None):
    """Joint angles (5, 3): the index's ``index`` flexion split MCP / PIP / DIP (MCP ``mcp``, or
    half of it; the rest on PIP and DIP), the other fingers ``others`` in thirds."""
    m = index / 2 if mcp is None else mcp
    rest = (index - m) / 2
    return np.array([[20.0, 20.0, 20.0], [m, rest, rest]] + [[others / 3] * 3] * 3)


def test_hysteresis_enter_needs_consecutive_readings_leave_is_immediate():
    h = PoseHysteresis(PoseThresholds(enter_readings=2))
    assert h.update_angles(_flex(20, 180)) == NO_POSE and h.candidate == POINTING
    assert h.update_angles(_flex(20, 180)) == POINTING
    # Between the strict and the hold thresholds: held.
    assert h.update_angles(_flex(70, 105)) == POINTING
    # Outside the hold thresholds: left at once, and re-entering needs 2 readings again.
    assert h.update_angles(_flex(100, 180)) == NO_POSE  # PIP + DIP 50 deg > the 45 deg hold
    assert h.update_angles(_flex(20, 180)) == NO_POSE
    assert h.update_angles(_flex(20, 180)) == POINTING
    # Reaching the band from outside is not entering it.
    h.reset()
    assert h.update_angles(_flex(70, 105)) == NO_POSE and h.update_angles(_flex(70, 105)) == NO_POSE
    # One transitional frame between two other poses never commands.
    h.reset()
    seq = [_flex(150, 180), _flex(20, 180), _flex(150, 180), _flex(20, 180)]
    assert [h.update_angles(f) for f in seq] == [NO_POSE] * 4


def test_one_hysteresis_per_track_hands_do_not_blend():
    """Two hands, interleaved: each track's own object keeps its own history."""
    a, b = PoseHysteresis(), PoseHysteresis()
    for _ in range(3):
        pa = a.update_angles(_flex(20, 180))
        pb = b.update_angles(_flex(150, 180))
    assert (pa, pb) == (POINTING, NO_POSE)
    # One shared object fed both hands would never enter: the reason it lives per track.
    shared = PoseHysteresis()
    got = [shared.update_angles(f) for f in [_flex(20, 180), _flex(150, 180)] * 3]
    assert set(got) == {NO_POSE}


def test_classify_pose_and_threshold_validation():
    th = PoseThresholds()
    assert classify_pose(_flex(20, 180), th) == POINTING
    digits = lambda *t: np.array([[x / 3] * 3 for x in t])  # noqa: E731  (totals in thirds)
    assert classify_pose(digits(90, 10, 10, 10, 10), th) == PALM
    assert classify_pose(digits(90, 10, 10, 150, 150), th) == NO_POSE  # V-sign
    assert classify_pose(digits(90, 10, 150, 150, 10), th) == NO_POSE  # horns
    # The index is judged at the knuckle and along the finger apart: a straight finger bent
    # 70 deg at the MCP points (notbowen's Down rows); the same 70 deg at PIP/DIP is curling.
    assert classify_pose(_flex(74, 180, mcp=70), th) == POINTING
    assert classify_pose(_flex(74, 180, mcp=4), th) == NO_POSE
    assert classify_pose(_flex(80, 180, mcp=78), th) == NO_POSE  # knuckle past 75 deg
    with pytest.raises(PoseError, match="shape"):
        classify_pose(np.zeros(5), th)
    with pytest.raises(PoseError, match="index_mcp_max_deg"):
        PoseThresholds(index_mcp_max_deg=100.0, index_mcp_hold_max_deg=90.0)
    with pytest.raises(PoseError, match="enter_readings"):
        PoseThresholds(enter_readings=0)
    with pytest.raises(PoseError, match="extended"):
        PoseThresholds(extended_max_deg=80.0, extended_hold_max_deg=70.0)
    cfg = GestureConfig()
    t = PoseThresholds.from_config(cfg)
    assert (t.extended_max_deg, t.extended_hold_max_deg, t.flexed_min_deg, t.flexed_hold_min_deg,
            t.enter_readings) == (60.0, 75.0, 120.0, 100.0, 2)
    assert (t.index_mcp_max_deg, t.index_mcp_hold_max_deg, t.index_distal_max_deg,
            t.index_distal_hold_max_deg) == (75.0, 90.0, 30.0, 45.0)


@settings(max_examples=60, deadline=None)
@given(angle=st.floats(-np.pi, np.pi), scale=st.floats(0.2, 3.0), dx=st.floats(-0.3, 0.3), dy=st.floats(-0.3, 0.3))
def test_digit_flexion_is_rotation_and_scale_invariant(angle, scale, dx, dy):
    """On MediaPipe's golden pointing_up landmarks (a square frame, so x and y share a unit)."""
    lm = next(r for r in golden_rows() if r["image"].startswith("pointing_up.jpg"))["landmarks"].copy()
    base = digit_flexion_deg(lm, image_wh_px=None)
    c, s = np.cos(angle), np.sin(angle)
    xy = lm[:, :2] - lm[0, :2]
    moved = lm.copy()
    moved[:, :2] = scale * xy @ np.array([[c, s], [-s, c]]) + lm[0, :2] + (dx, dy)
    moved[:, 2] = scale * lm[:, 2]
    np.testing.assert_allclose(digit_flexion_deg(moved, image_wh_px=None), base, atol=1e-6)
