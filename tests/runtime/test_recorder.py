"""--record-video: the access units as received, indexed, decode again to the same frames."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "drone"))
from drone_h264_helpers import encode_frames, packetize  # noqa: E402

from igate.clock import ManualClock  # noqa: E402
from igate.drone.video import VideoReceiver  # noqa: E402
from igate.runlog import load_run  # noqa: E402
from igate.runlog.manifest import build_manifest  # noqa: E402
from igate.runlog.writer import RunWriter  # noqa: E402
from igate.runtime.recorder import RecordingError, iter_recorded_frames, VideoRecorder  # noqa: E402


def test_round_trip_through_a_decoder_reopen(tmp_path: Path) -> None:
    run = RunWriter.create(tmp_path, name="rec")
    run.write_manifest(build_manifest(config={}, command_line=["t"], biometric_video=True))
    rec = VideoRecorder(run)
    clock = ManualClock(start_s=0.0)
    rx = VideoReceiver(local_ip="127.0.0.1", port=0, watchdog_s=1.0, clock=clock)
    rx.on_access_unit = rec
    live: dict[int, np.ndarray] = {}
    aus = encode_frames(24, gop=8)
    t = 0.0
    rx.arm(t)
    for k, au in enumerate(aus):
        if k == 12:  # a stall: the watchdog reopens the decoder mid-GOP (frames until the next IDR are lost)
            t += 2.0
            clock.set(t)
            assert rx.check_watchdog(t)
        for dg in packetize(au):
            t += 0.001
            clock.set(t)
            rx.process_datagram(dg, t)
        f = rx.buffer.get()
        if f is not None and f.frame.seq not in live:
            live[f.frame.seq] = f.frame.image_bgr
        t += 0.03
    rec.close()
    run.close()
    r = load_run(run.path)
    idx = r.tables["video_index"]
    assert len(idx) == 24 and sum(x["size_b"] for x in idx) == (run.path / "video.h264").stat().st_size
    assert {x["decoder_open"] for x in idx} == {1, 2}
    replayed = dict(iter_recorded_frames(run.path, idx))
    assert set(replayed) == set(live) and len(live) == 24 - 4  # 4 P-frames dropped until the next IDR
    for s in live:
        assert np.array_equal(replayed[s], live[s]), s


def test_missing_video_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(RecordingError, match="--record-video"):
        list(iter_recorded_frames(tmp_path, [{"au_index": 0, "offset_b": 0, "size_b": 10}]))
