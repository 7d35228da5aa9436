"""MediaPipe Hands in a child process gives the same readings as in-process, on the
real test video; a killed child is an error for that call and a fresh child next;
closing leaves nothing behind."""

from __future__ import annotations

import os
import signal

import numpy as np
import pytest

from igate.perception._mp import PerceptionError
from igate.perception.hands import HandDetector
from igate.perception.hands_process import ProcessHandDetector
from shared_testdata import MEDIAPIPE_WARNINGS, small_video_frames

pytestmark = MEDIAPIPE_WARNINGS


def test_same_readings_as_in_process_on_the_real_video():
    frames = [f for f in small_video_frames() if f.seq % 2 == 0]  # hands on every 2nd frame
    with HandDetector() as local, ProcessHandDetector() as remote:
        assert remote.pid is not None and remote.pid != os.getpid()
        pairs = [(local.detect(f), remote.detect(f)) for f in frames]
    found = [bool(b) for _, b in pairs]
    assert [bool(a) for a, _ in pairs] == found and sum(found) > 0.5 * len(found)
    for a, b in pairs:
        for ra, rb in zip(a, b):
            assert rb.seq == ra.seq and rb.t_rx == ra.t_rx and rb.handedness == ra.handedness
            np.testing.assert_allclose(rb.landmarks_norm, ra.landmarks_norm, atol=1e-6)  # the same graph, the same input


def test_a_dead_child_fails_one_call_then_restarts():
    frames = [f for f in small_video_frames(keep=lambda s: s in (100, 102, 104))]
    det = ProcessHandDetector()
    try:
        assert det.detect(frames[0])
        os.kill(det.pid, signal.SIGKILL)
        with pytest.raises(PerceptionError, match="hand detector process"):
            det.detect(frames[1])
        assert det.detect(frames[2]) and det.restarts == 1  # a fresh graph finds the hand again
    finally:
        shm = det._shm.name
        det.close()
    assert not os.path.exists(f"/dev/shm/{shm}")
    with pytest.raises(PerceptionError, match="closed"):
        det.detect(frames[0])


def test_bad_options_fail_at_start_with_the_reason():
    with pytest.raises(PerceptionError, match="model_complexity"):
        ProcessHandDetector(model_complexity=3)
