"""The deployed geometric rule: on real photos, MediaPipe's golden landmarks and exact sequences."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from shared_testdata import MEDIAPIPE_WARNINGS, data_path, golden_rows
from igate.config import GestureConfig
from igate.gesture.rule import RuleClassifier, RuleError
from igate.perception.hands import hand_reading_from_landmarks
from igate.perception.types import HandReading


pytestmark = MEDIAPIPE_WARNINGS


def reading(lm: np.ndarray, seq: int = 0) -> HandReading:
    return hand_reading_from_landmarks(lm, handedness="Right", score=0.9, seq=seq, t_rx=0.0)


# --------------------------------------------------------------------------- real photos

# cv2's rotation codes name the direction as seen on screen.  pointing_up.jpg's index
# finger points up; turning the photo counter-clockwise turns it to the image's left.
ROTATIONS = {
    "UP": None,
    "LEFT": cv2.ROTATE_90_COUNTERCLOCKWISE,
    "RIGHT": cv2.ROTATE_90_CLOCKWISE,
    "DOWN": cv2.ROTATE_180,
}


@pytest.mark.parametrize("expected", list(ROTATIONS))
def test_rule_reads_pointing_up_photo_and_its_rotations(static_hands, expected):
    img = cv2.imread(str(data_path("images", "google_samples", "pointing_up.jpg")))
    code = ROTATIONS[expected]
    view = img if code is None else cv2.rotate(img, code)
    hands = static_hands.detect_image(view, seq=7, t_rx=1.5)
    assert len(hands) == 1
    rule = RuleClassifier()
    first = rule.update(hands[0], t_s=1.5 - 0.0667)  # the pose is entered on the 2nd reading
    assert (first.label, first.reason) == ("OTHER", "pose_entering")
    pred = rule.update(hands[0], t_s=1.5)
    assert pred.label == expected
    assert pred.seq == 7 and pred.source == "rule"
    assert pred.delta_s == 0.0  # a still hand: no area change
    assert 0.5 <= pred.confidence <= 1.0
    # Still hand, repeated: smoothing converges on the same landmarks, the reading is stable.
    for k in range(5):
        assert rule.update(hands[0], t_s=1.5 + 0.0667 * (k + 1)).label == expected


def test_rule_on_mediapipe_golden_landmarks():
    expected = {
        "pointing_up.jpg": "UP",
        "pointing_up_rotated.jpg": "RIGHT",  # MediaPipe's rotated sample points to the image's right
        "left_hands.jpg (up": "UP",
        "right_hands.jpg (up": "UP",
        "left_hands.jpg? (down": "DOWN",
        "right_hands.jpg (down": "DOWN",
        "fist.jpg": "CENTER",  # the paper's rule: a fist has no direction, so CENTER
    }
    seen = 0
    for g in golden_rows():
        for prefix, label in expected.items():
            if g["image"].startswith(prefix):
                lm = g["landmarks"].copy()
                lm[np.isnan(lm)] = 0.0  # the 2-D golden rows have no z; the rule reads x, y only
                assert RuleClassifier(intent=False).update(reading(lm), t_s=0.0).label == label, g["image"]
                seen += 1
    assert seen == len(expected)


# --------------------------------------------------------------------------- exact dynamics
# (intent=False: the paper's rule exactly as deployed; the intent gate is in test_intent.py)


@pytest.fixture(scope="module")
def fist() -> np.ndarray:
    g = next(r for r in golden_rows() if r["image"].startswith("fist.jpg"))
    return g["landmarks"]


def scaled(lm: np.ndarray, k: float) -> np.ndarray:
    out = lm.copy()
    c = lm[:, :2].mean(axis=0)
    out[:, :2] = c + k * (lm[:, :2] - c)
    return out


def box_area(lm: np.ndarray) -> float:
    return float(np.ptp(lm[:, 0]) * np.ptp(lm[:, 1]))


def test_ema_smoothing_and_reset_exact(fist):
    rule = RuleClassifier(alpha=0.35, intent=False)
    a, b = fist, scaled(fist, 1.1)
    rule.update(reading(a), t_s=0.0)
    rule.update(reading(b), t_s=0.1)
    np.testing.assert_allclose(rule.smoothed_landmarks, 0.35 * b + 0.65 * a, atol=1e-15)
    assert rule.update(None, t_s=0.2).label == "none"
    assert rule.smoothed_landmarks is None
    p = rule.update(reading(b), t_s=0.3)  # restarts from the new reading, no Δs across the loss
    np.testing.assert_allclose(rule.smoothed_landmarks, b)
    assert p.delta_s == 0.0


def test_delta_s_is_relative_area_change_of_smoothed_box(fist):
    rule = RuleClassifier(intent=False)
    rule.update(reading(fist), t_s=0.0)
    big = scaled(fist, 1.5)
    p = rule.update(reading(big), t_s=0.0667)
    s1 = 0.35 * big + 0.65 * fist
    assert p.delta_s == pytest.approx((box_area(s1) - box_area(fist)) / box_area(fist), rel=1e-12)
    assert p.box_area_norm == pytest.approx(box_area(s1))


def test_growing_hand_reads_forward_shrinking_back(fist):
    rule = RuleClassifier(intent=False)
    rule.update(reading(fist), t_s=0.0)
    p = rule.update(reading(scaled(fist, 1.5)), t_s=0.0667)
    assert p.delta_s > 0.18 and p.label == "FORWARD"
    rule.reset()
    rule.update(reading(fist), t_s=0.0)
    p = rule.update(reading(scaled(fist, 0.6)), t_s=0.0667)
    assert p.delta_s < -0.18 and p.label == "BACK"
    # A small change stays below θ_scale: the pose decides (the fist has no direction).
    rule.reset()
    rule.update(reading(fist), t_s=0.0)
    p = rule.update(reading(scaled(fist, 1.05)), t_s=0.0667)
    assert abs(p.delta_s) < 0.18 and p.label == "CENTER"


def test_threshold_edges_are_strict(fist):
    # v exactly at θ_dir is not a direction ("exceeds"); just above it is.
    lm = fist.copy()
    lm[5, :2] = (0.5, 0.5)
    lm[8, :2] = (0.5 - 0.10, 0.5)
    assert RuleClassifier(theta_dir=0.10, intent=False).update(reading(lm), t_s=0).label == "CENTER"
    lm[8, 0] = 0.5 - 0.1001
    assert RuleClassifier(theta_dir=0.10, intent=False).update(reading(lm), t_s=0).label == "LEFT"
    lm[8, :2] = (0.5 + 0.05, 0.5 + 0.2)  # y dominates: DOWN (image y grows downward)
    assert RuleClassifier(intent=False).update(reading(lm), t_s=0).label == "DOWN"


def test_delta_s_not_divided_by_dt_as_deployed_and_fixed_option(fist):
    big = scaled(fist, 1.3)
    deployed = []
    fixed = []
    for dt in (0.0667, 0.1334):
        r0 = RuleClassifier(intent=False)
        r0.update(reading(fist), t_s=0.0)
        deployed.append(r0.update(reading(big), t_s=dt).delta_s)
        r1 = RuleClassifier(divide_by_dt=True, ref_dt_s=0.0667, intent=False)
        r1.update(reading(fist), t_s=0.0)
        fixed.append(r1.update(reading(big), t_s=dt).delta_s)
    assert deployed[0] == deployed[1]  # the defect: the rate does not matter
    assert fixed[0] == pytest.approx(deployed[0])  # at the reference interval the fix is a no-op
    assert fixed[1] == pytest.approx(deployed[0] / 2)  # twice the interval, half the rate
    # The same motion spread over twice the time: deployed reads FORWARD, fixed does not.
    assert deployed[1] > 0.18 and fixed[1] < 0.18


def test_from_config_and_bad_arguments():
    cfg = GestureConfig()
    r = RuleClassifier.from_config(cfg)
    assert (r.alpha, r.theta_dir, r.theta_scale, r.divide_by_dt) == (0.35, 0.10, 0.18, False)
    with pytest.raises(RuleError, match="alpha"):
        RuleClassifier(alpha=0.0)
    bad = HandReading(landmarks_norm=np.zeros((20, 3)), handedness="Right", score=1, box_norm=(0, 0, 1, 1), seq=3, t_rx=0)
    with pytest.raises(RuleError, match="seq 3"):
        RuleClassifier(intent=False).update(bad, t_s=0.0)
