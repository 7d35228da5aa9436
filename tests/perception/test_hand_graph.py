"""IGate's hand graph (igate.perception.hand_graph) against stock MediaPipe Hands on the shared video.

Cost: 6.7 s at load 4, 8.8 s at load 7.7 (five tracking graphs over 46 one-hand and 26 two-hand
frames; the gate test is pure); without the slow exact-equality test 5.7 s at load 7.6.
"""

from __future__ import annotations

import numpy as np
import pytest
from shared_testdata import MEDIAPIPE_WARNINGS, small_video_frames

from igate.config import PerceptionConfig
from igate.perception.hands import HandDetector, PalmGate, PerceptionError
from igate.perception.types import Frame

pytestmark = MEDIAPIPE_WARNINGS


@pytest.fixture(scope="module")
def one_hand():
    return [f for f in small_video_frames() if 20 <= f.seq < 66]  # the hand comes up from ~frame 25


@pytest.fixture(scope="module")
def two_hands(one_hand):
    # Each frame beside its mirror image: two hands on one canvas.
    return [Frame(seq=f.seq, image_bgr=np.ascontiguousarray(np.hstack([f.image_bgr, f.image_bgr[:, ::-1]])),
                  t_rx=f.t_rx, t_decoded=f.t_rx, decode_ms=0.0) for f in one_hand if f.seq >= 40]
    # (palm detection finds both on this canvas from ~frame 44; tracking keeps them after)


@pytest.fixture(scope="module")
def stock_one(one_hand):
    return _run(HandDetector(max_num_hands=2, graph="stock"), one_hand)[0]


def _run(det: HandDetector, frames):
    with det:
        return [det.detect(f) for f in frames], det


def _same(a, b, tol=1e-5) -> bool:
    return len(a) == len(b) and all(
        x.handedness == y.handedness and np.abs(x.landmarks_norm - y.landmarks_norm).max() <= tol for x, y in zip(a, b))


# slow (2.5-4 s of the file's 6.7-8.8 s, suite budget): the quick set still runs the igate graph
# against stock through test_gated_palm_detection_keeps_the_tracked_hand_and_skips_palm_runs.
@pytest.mark.slow
def test_ungated_igate_graph_equals_stock_with_one_and_two_hands(one_hand, stock_one, two_hands) -> None:
    with HandDetector(max_num_hands=2, graph="igate", palm_redetect_every_calls=1) as det:
        for frames, want in ((one_hand, 1), (two_hands, 2)):  # (the time jump between them resets it)
            stock = stock_one if frames is one_hand else _run(HandDetector(max_num_hands=2, graph="stock"), frames)[0]
            ours = [det.detect(f) for f in frames]
        assert all(_same(a, b) for a, b in zip(stock, ours))
        assert np.mean([len(a) >= want for a in stock[-16:]]) >= 0.9  # the hands are found at all


def test_gated_palm_detection_keeps_the_tracked_hand_and_skips_palm_runs(one_hand, stock_one) -> None:
    stock = stock_one
    ours, det = _run(HandDetector.from_config(PerceptionConfig()), one_hand)  # the deployed default
    assert det.graph == "igate" and det.max_num_hands == 2
    # The tracked hand is the stock graph's, within tracking noise: stock re-runs palm detection
    # every call and keeps a palm rect beside the tracked one when they overlap < 0.5 IoU (the
    # next call's association drops one), so its ROI sometimes restarts from the palm: measured
    # max |d| 0.017 (just after acquisition), median 0.002 of the frame.
    d = [min(np.abs(h.landmarks_norm - g.landmarks_norm).max() for g in a) for a, b in zip(stock, ours) if a and b
         for h in b]
    assert len(d) >= 40 and max(d) < 0.03 and float(np.median(d)) < 0.005
    # A tracked hand lost to the landmark model is re-detected on the next call (nothing tracked:
    # palm detection every call), as with stock max_num_hands = 1; stock at 2 may find it on the
    # same call.  Measured: 42 frames with a hand against stock's 43.
    assert sum(bool(b) for b in ours) >= sum(bool(a) for a in stock) - 2
    tracked_calls = sum(1 for b in ours[:-1] if len(b) == 1)
    assert det.palm_gate.palm_runs <= det.palm_gate.calls - 0.7 * tracked_calls  # ~4 of 5 skipped


def test_palm_gate_rule() -> None:
    g = PalmGate(max_num_hands=2, every_calls=5, after_s=0.3)
    runs = []
    for i in range(12):  # 25 fps frame time: 0.3 s = 7.5 frames, so the 5-call rule decides
        t = i * 0.04
        ran = g.decide(t)
        runs.append(ran)
        g.update(ran=ran, n_tracked=1, t_rx=t)
    assert runs == [True, False, False, False, False, True, False, False, False, False, True, False]
    g.update(ran=False, n_tracked=0, t_rx=0.5)
    assert g.decide(0.52)  # nothing tracked: every call, as stock
    g.update(ran=True, n_tracked=2, t_rx=0.52)
    assert not g.decide(5.0)  # all hands tracked: never, as stock
    g.update(ran=False, n_tracked=1, t_rx=5.0)
    assert g.decide(5.0)  # 4.48 s since the last palm run >= 0.3 s
    slow = PalmGate(max_num_hands=2, every_calls=5, after_s=0.3)
    slow.update(ran=True, n_tracked=1, t_rx=0.0)
    assert [slow.decide(t) for t in (0.2, 0.29, 0.3)] == [False, False, True]  # 5 Hz: time decides
    assert PalmGate(max_num_hands=2, every_calls=1, after_s=9.0).decide(0.0)
    assert PalmGate(max_num_hands=2, every_calls=5, after_s=0.3, static=True).decide(0.0)
    with pytest.raises(PerceptionError, match="every_calls"):
        PalmGate(max_num_hands=2, every_calls=0, after_s=0.3)
    with pytest.raises(PerceptionError, match="hand graph"):
        HandDetector(max_num_hands=1, graph="tasks")
