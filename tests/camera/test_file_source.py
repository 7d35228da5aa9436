"""Video files as frame sources: every frame once, the file's clock, clear errors."""

from __future__ import annotations

from pathlib import Path

import pytest

from igate.camera.file import VideoFileError, VideoFileSource, iter_video_frames
from igate.clock import ManualClock, SystemClock


def _video(shared_data: Path) -> Path:
    return shared_data / "videos" / "gesture_recognizer_test_video.mp4"


def test_deterministic_replay_returns_every_frame_once(shared_data: Path) -> None:
    clock = ManualClock(start_s=100.0)
    src = VideoFileSource(_video(shared_data), clock=clock)
    src.start()
    seqs, t_rx, polls = [], [], 0
    last = None
    while not src.exhausted:
        polls += 1
        r = src.get(newer_than_seq=last, timeout_s=0.1)
        if r is not None:
            seqs.append(r.frame.seq)
            t_rx.append(r.frame.t_rx)
            assert r.age_s == 0.0
            assert r.frame.image_bgr.shape == (720, 1280, 3)
            last = r.frame.seq
    src.close()
    assert seqs == list(range(1, 196))  # 195 frames, none lost, none repeated
    # 25 fps: the manual clock ends at 194/25 s after the start
    assert clock.now() == pytest.approx(100.0 + 194 / 25, abs=1e-6)
    assert all(b > a for a, b in zip(t_rx, t_rx[1:]))


def test_waits_shorter_than_frame_spacing_advance_the_clock(shared_data: Path) -> None:
    clock = ManualClock(start_s=0.0)
    src = VideoFileSource(_video(shared_data), clock=clock)
    src.start()
    first = src.get(timeout_s=0.0)
    assert first is not None and first.frame.seq == 1
    # the next frame is 40 ms later: a 10 ms wait returns nothing and advances 10 ms
    assert src.get(newer_than_seq=1, timeout_s=0.01) is None
    assert clock.now() == pytest.approx(0.01)
    nxt = src.get(newer_than_seq=1, timeout_s=0.1)
    assert nxt is not None and nxt.frame.seq == 2
    assert clock.now() == pytest.approx(0.04)


def test_deterministic_mode_needs_a_manual_clock(shared_data: Path) -> None:
    with pytest.raises(ValueError, match="ManualClock"):
        VideoFileSource(_video(shared_data), clock=SystemClock())


@pytest.mark.parametrize(
    "content, fragment",
    [
        (None, "does not exist"),
        (b"", "cannot be opened"),
        (b"this is not a video at all" * 100, "cannot be opened"),
    ],
)
def test_bad_files_give_clear_errors(tmp_path: Path, content, fragment) -> None:
    p = tmp_path / "clip.mp4"
    if content is not None:
        p.write_bytes(content)
    with pytest.raises(VideoFileError) as ei:
        list(iter_video_frames(p))
    assert str(p) in str(ei.value) and fragment in str(ei.value)


def test_truncated_file_yields_its_good_frames(tmp_path: Path, shared_data: Path) -> None:
    data = _video(shared_data).read_bytes()
    p = tmp_path / "cut.mp4"
    p.write_bytes(data[: len(data) // 2])
    try:
        frames = list(iter_video_frames(p))
    except VideoFileError as e:  # an mp4 cut before its index cannot be opened at all
        assert "cut.mp4" in str(e)
    else:
        assert 0 < len(frames) <= 195
