"""The throttled runner on a real video: schedule on consumed frames, costs only when run."""

from __future__ import annotations

import itertools

import pytest

from igate.config import PerceptionConfig
from igate.perception.faces import FaceDetector
from igate.perception.hands import HandDetector
from igate.perception.pipeline import Perception, PerceptionConfigError
from shared_testdata import MEDIAPIPE_WARNINGS, small_video_frames

pytestmark = MEDIAPIPE_WARNINGS


class Counting:
    """Wraps a real detector and records which frame seqs it saw."""

    def __init__(self, inner):
        self.inner = inner
        self.seqs = []

    def detect(self, frame):
        self.seqs.append(frame.seq)
        return self.inner.detect(frame)

    def close(self):
        self.inner.close()


def test_every_2nd_and_4th_consumed_frame_with_real_detectors():
    hands, faces = Counting(HandDetector(max_num_hands=1)), Counting(FaceDetector())
    # Consume frames 40..79 of the video, skipping some (a slow consumer drops frames):
    frames = [f for f in itertools.islice(small_video_frames(keep=lambda s: 40 <= s < 80 and s % 5 != 0), 24)]
    with Perception(hands=hands, faces=faces, hands_every_n=2, faces_every_n=4) as p:
        results = [p.process(f) for f in frames]
    assert [r.index for r in results] == list(range(24))
    assert [r.frame_seq for r in results] == [f.seq for f in frames]
    # Throttle counts consumed frames, not seq numbers.
    assert hands.seqs == [frames[i].seq for i in range(0, 24, 2)]
    assert faces.seqs == [frames[i].seq for i in range(1, 24, 4)]  # phase 1: never with hands
    for r in results:
        assert r.hands.ran == (r.index % 2 == 0) and r.faces.ran == (r.index % 4 == 1)
        assert (r.hands.cost_ms is None) != r.hands.ran and (r.faces.cost_ms is None) != r.faces.ran
        if r.hands.ran:
            assert r.hands.cost_ms > 0
        if r.faces.ran:
            assert r.faces.cost_ms > 0 and len(r.face_list) == 1  # the woman's face is in every frame
            assert r.face_list[0].seq == r.frame_seq
    assert sum(r.hand is not None for r in results if r.hands.ran) >= 10  # thumbs-up held in these frames


def test_schedule_options():
    p = Perception(hands=None, faces=None, hands_every_n=1, faces_every_n=3)
    assert p.faces_phase == 0
    p = Perception(hands=object(), faces=object(), hands_every_n=2, faces_every_n=4, faces_phase=2)
    assert [p.will_run(i) for i in range(4)] == [(True, False), (False, False), (True, True), (False, False)]
    with pytest.raises(PerceptionConfigError, match="hands_every_n"):
        Perception(hands=None, faces=None, hands_every_n=0)
    with pytest.raises(PerceptionConfigError, match="faces_phase"):
        Perception(hands=None, faces=None, faces_every_n=4, faces_phase=4)


def test_from_config():
    with Perception.from_config(PerceptionConfig()) as p:
        assert (p.hands_every_n, p.faces_every_n) == (2, 4)
        assert isinstance(p.hand_detector, HandDetector) and isinstance(p.face_detector, FaceDetector)
