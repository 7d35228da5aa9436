"""One contract suite for every frame source (igate.frames.FrameSource, issue 15.3).

Run against a scripted source, the video file source (deterministic and real
time), and the drone's source on a real TelloLink to the emulator over loopback
UDP (real H.264).  Also: the driver protocols (Link, RcSink, VideoSource) hold for
the real classes.  ~10 s in all (the emulator's video starts in 0.5 s).
"""

from __future__ import annotations

import contextlib
import socket
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from igate.clock import SYSTEM_CLOCK, ManualClock
from igate.frames import Frame, FrameRead, FrameSource, ScriptedFrameSource

VIDEO = ("videos", "gesture_recognizer_test_video.mp4")


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _scripted() -> ScriptedFrameSource:
    img = np.zeros((36, 64, 3), np.uint8)
    return ScriptedFrameSource((Frame(seq=s, image_bgr=img, t_rx=s * 0.04, t_decoded=s * 0.04, decode_ms=0.0),
                                s * 0.04 + 0.005) for s in range(1, 31))


@contextlib.contextmanager
def _source(kind: str, shared_data: Path) -> Iterator[tuple[FrameSource, bool]]:
    """(a not yet started source, whether it ends by itself)."""
    if kind == "scripted":
        yield _scripted(), True
    elif kind == "file":
        from igate.camera.file import VideoFileSource

        yield VideoFileSource(shared_data.joinpath(*VIDEO), clock=ManualClock(start_s=0.0)), True
    elif kind == "file-realtime":
        from igate.camera.file import VideoFileSource

        from load_scale import scaled_clock_for

        # paced in real time: the 195-frame file takes 6.5 s at 1x; a ScaledClock at 4x idle
        # (never below real time) paces the same way in a quarter of that
        yield VideoFileSource(shared_data.joinpath(*VIDEO), clock=scaled_clock_for(4.0), realtime=True), True
    elif kind == "drone":
        from igate.drone.link import TelloLink
        from igate.drone.source import DroneFrameSource
        from igate.emulator import Emulator

        sp, vp = _free_port(), _free_port()
        with Emulator(ip="127.0.0.2", command_port=0, state_port=sp, video_port=vp) as emu:
            link = TelloLink(drone_ip="127.0.0.2", local_ip="127.0.0.1", command_port=emu.command_address[1],
                             state_port=sp, video_port=vp, rc_sender="thread")
            try:
                link.connect()
                link.streamon()
                yield DroneFrameSource(link), False
            finally:
                link.close()
    else:  # pragma: no cover
        raise AssertionError(kind)


KINDS = ["scripted", "file", "file-realtime", "drone"]


@pytest.mark.parametrize("kind", KINDS)
def test_the_frame_source_contract(kind: str, shared_data: Path) -> None:
    with _source(kind, shared_data) as (src, finite):
        assert isinstance(src, FrameSource)
        assert src.get(timeout_s=0.0) is None  # not started: nothing, at once
        reads: list[FrameRead] = []
        with src as same:
            assert same is src
            last = None
            for _ in range(400):
                if len(reads) >= 12 or src.exhausted:
                    break
                r = src.get(newer_than_seq=last, timeout_s=0.2)
                if r is None:
                    continue
                reads.append(r)
                # the rules of get()
                assert last is None or r.frame.seq > last
                assert r.frame.t_rx <= r.t_consumed + 1e-9
                assert r.age_s == pytest.approx(r.t_consumed - r.frame.t_rx, abs=1e-9)
                img = r.frame.image_bgr
                assert img.ndim == 3 and img.shape[2] == 3 and img.dtype == np.uint8
                last = r.frame.seq
            assert len(reads) >= 12, f"{kind}: only {len(reads)} frames"
            assert isinstance(src.exhausted, bool)
            if finite:
                while not src.exhausted:  # drain: a finite source ends, then hands out nothing
                    r = src.get(newer_than_seq=last, timeout_s=0.2)
                    last = r.frame.seq if r is not None else last
                assert src.get(newer_than_seq=last, timeout_s=0.0) is None
        # stopped: nothing more, without waiting; stop is idempotent
        assert src.get(timeout_s=0.0) is None
        src.stop()
        src.close()


def test_the_scripted_source_skips_what_the_caller_has_seen() -> None:
    src = _scripted()
    with src:
        r = src.get(newer_than_seq=10)
        assert r is not None and r.frame.seq == 11 and r.t_consumed == pytest.approx(11 * 0.04 + 0.005)


def test_the_driver_protocols_hold_for_the_real_classes() -> None:
    from igate.drone.drivers import Link, RcSink, VideoSource
    from igate.drone.link import TelloLink
    from igate.drone.rc import RcSender
    from igate.drone.rc_process import ProcessRcSender
    from igate.drone.video import VideoReceiver

    link = TelloLink(drone_ip="127.0.0.2", local_ip="127.0.0.1", rc_sender="thread")
    assert isinstance(link, Link)
    assert isinstance(link.rc, RcSink)
    assert isinstance(RcSender(lambda text: None, clock=ManualClock()), RcSink)
    assert isinstance(ProcessRcSender(lambda: None, ("127.0.0.2", 8889), clock=SYSTEM_CLOCK), RcSink)
    rx = VideoReceiver(local_ip="127.0.0.1", port=_free_port(), clock=SYSTEM_CLOCK, source_ip="127.0.0.2")
    assert isinstance(rx, VideoSource)
    seen = []
    sender = RcSender(lambda text: None, clock=ManualClock(start_s=0.0))
    sender.on_record = seen.append  # the public hook (was rc._on_record)
    sender.set_setpoint(roll=1, pitch=2, throttle=3, yaw=4, t_setpoint=0.0)
    sender.tick(0.0)
    assert [r.sent for r in seen] == [(1, 2, 3, 4)]
