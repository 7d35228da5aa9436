"""Guided capture on the real test video: cues, N frames per class, dropped frames counted,
abort and crash keep completed classes."""

from __future__ import annotations

import numpy as np
import pytest

from shared_testdata import MEDIAPIPE_WARNINGS, data_path
from igate.clock import ManualClock
from igate.gesture.capture import CaptureError, capture_session, video_frames
from igate.gesture.dataset import assemble_parts, load_session, parts_dir_for
from igate.perception.hands import HandDetector

pytestmark = MEDIAPIPE_WARNINGS

VIDEO = ("videos", "gesture_recognizer_test_video.mp4")


def paced(clock: ManualClock, frames, *, period_s=0.04, fail_at=None):
    """Advance the manual clock one frame period per frame (the video is 25 fps)."""
    for k, f in enumerate(frames):
        if fail_at is not None and k == fail_at:
            raise RuntimeError("simulated crash")
        clock.advance(period_s)
        yield f


def test_capture_records_and_counts_dropped_frames(tmp_path):
    clock = ManualClock()
    shown, progress = [], []
    # The video opens on a face without a hand (~25 frames): CENTER's frames are mostly dropped.
    with HandDetector(max_num_hands=1) as det:
        rep = capture_session(
            paced(clock, video_frames(data_path(*VIDEO), max_frames=120)), tmp_path / "s.npz",
            detector=det, clock=clock, classes=("CENTER", "UP"), n_per_class=30, cue_s=0.2,
            meta={"background": "office", "illumination": "daylight", "notes": "test"},
            show=lambda img: shown.append(img.shape) or True, progress=progress.append,
        )
    assert not rep.aborted and rep.completed_classes == ["CENTER", "UP"]
    assert rep.attempted == {"CENTER": 30, "UP": 30}
    assert rep.dropped_no_hand["CENTER"] >= 15 and rep.usable["UP"] >= 25
    s = load_session(tmp_path / "s.npz")
    assert s.class_counts()["CENTER"] == rep.usable["CENTER"] and s.n == rep.usable_total
    assert s.meta["background"] == "office" and s.meta["capture"]["dropped_no_hand"] == rep.dropped_no_hand
    assert s.image_wh_px == (1280, 720)
    assert np.all(np.diff(s.seq) > 0)  # frames in order, cue frames excluded
    assert not parts_dir_for(tmp_path / "s.npz").exists()
    phases = [p.phase for p in progress]
    assert phases.count("record") == 60 and phases[0] == "cue"  # 0.2 s cue = 4-5 frames at 25 fps
    assert len(shown) == len(progress)


def test_abort_keeps_completed_classes(tmp_path):
    clock = ManualClock()
    calls = {"n": 0}

    def show(img):
        calls["n"] += 1
        return calls["n"] < 60  # operator presses q during the second class

    frames = paced(clock, video_frames(data_path(*VIDEO), t0_s=0.0))
    frames = (f for f in frames if f.seq >= 40)  # hand visible
    with HandDetector(max_num_hands=1) as det:
        rep = capture_session(frames, tmp_path / "a.npz", detector=det, clock=clock, classes=("UP", "DOWN"),
                              n_per_class=40, cue_s=0.0, show=show)
    assert rep.aborted and "while recording DOWN" in rep.abort_reason
    s = load_session(tmp_path / "a.npz")
    assert set(s.labels.tolist()) == {"UP"} and s.n == rep.usable["UP"] > 30


def test_crash_loses_only_the_current_class(tmp_path):
    clock = ManualClock()
    out = tmp_path / "c.npz"
    frames = (f for f in video_frames(data_path(*VIDEO)) if f.seq >= 40)
    with HandDetector(max_num_hands=1) as det, pytest.raises(RuntimeError, match="simulated crash"):
        capture_session(paced(clock, frames, fail_at=30), out, detector=det, clock=clock,
                        classes=("UP", "DOWN"), n_per_class=20, cue_s=0.0)
    assert not out.exists()
    s = assemble_parts(parts_dir_for(out), out)  # recovery: UP survived, DOWN (in progress) lost
    assert set(s.labels.tolist()) == {"UP"} and s.n >= 15


def test_no_usable_sample_is_an_error(tmp_path):
    clock = ManualClock()
    blank = (f for f in video_frames(data_path(*VIDEO), max_frames=20))  # face only, no hand
    with HandDetector(max_num_hands=1) as det, pytest.raises(CaptureError, match="no usable sample"):
        capture_session(paced(clock, blank), tmp_path / "n.npz", detector=det, clock=clock,
                        classes=("UP",), n_per_class=10, cue_s=0.0)
    with pytest.raises(Exception, match="unknown gesture label"):
        capture_session(iter(()), tmp_path / "x.npz", detector=None, clock=clock, classes=("JUMP",))
