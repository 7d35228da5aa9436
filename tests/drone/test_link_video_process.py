"""The opt-in video receiver process (``link.video_receiver = "process"``) against the
emulator over loopback UDP: same frames and counters as the thread receiver, the
watchdog in the child, the raw-video tap, a killed child restarted, Ctrl-C ignored by
the child, a bind error named, nothing left behind.  Nothing asserts a duration."""

from __future__ import annotations

import os
import signal
import socket

import pytest

from drone_stub import free_udp_port
from load_scale import scaled_clock_for

from igate.clock import SYSTEM_CLOCK, ManualClock, ScaledClock, clock_from_spec, clock_spec
from igate.drone.link import TelloLink
from igate.drone.video import VideoError, VideoReceiver
from igate.drone.video_process import ProcessVideoReceiver
from igate.emulator import Emulator
from test_link_integration import collect_frames, flight_rig, wait_until


def _process_rig(*, clock=SYSTEM_CLOCK, **link_kw):
    return flight_rig(link_kw={"video_receiver": "process", **link_kw}, clock=clock)


def test_frames_counters_and_cleanup():
    with _process_rig() as (emu, link):
        link.streamon()
        assert isinstance(link.video, ProcessVideoReceiver)
        pid = link.video.pid
        assert pid is not None and pid != os.getpid()
        frames = collect_frames(link, 30, timeout_s=20.0)
        assert len(frames) == 30
        seqs = [s for s, _, _ in frames]
        counters = [c for _, c, _ in frames]
        assert seqs == sorted(seqs) and len(set(seqs)) == 30
        assert None not in counters and counters == sorted(counters)  # real, new pictures
        img = frames[-1][2].frame.image_bgr
        assert img.shape == (720, 960, 3) and img.flags.owndata  # a copy, not a view of the slot
        assert all(f.age_s >= 0 and f.frame.decode_ms > 0 for _, _, f in frames)
        assert wait_until(lambda: link.counters()["video_frames"] >= 30, 2.0)
        assert link.counters()["video_decode_errors"] == 0
        shm_name = link.video._shm.name
    # closed: the child has exited and the shared memory is gone
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)
    assert not os.path.exists(f"/dev/shm/{shm_name}")


def test_watchdog_in_the_child_reopens_and_asks_for_a_rehandshake():
    # Mostly the 6 s stall: on a ScaledClock shared with the child (2x idle with video,
    # never below real time; load_scale.scaled_clock_for), every wait in its seconds.
    clock = scaled_clock_for(2.0)
    with _process_rig(video_watchdog_s=2.0, clock=clock) as (emu, link):
        link.streamon()
        before = collect_frames(link, 10, timeout_s=20.0, clock=clock)
        assert len(before) == 10
        emu.stall_video(6.0)
        assert wait_until(lambda: link.video_reconnects >= 1, 6.0, clock=clock)
        after = collect_frames(link, 10, timeout_s=15.0, after_seq=before[-1][0], clock=clock)
        assert len(after) == 10 and after[-1][1] > before[-1][1]
        assert link.video_reconnects >= 2
        assert wait_until(lambda: link.link_rehandshakes >= 1, 3.0, clock=clock)


def test_raw_video_tap_gets_every_access_unit_with_its_frame_seqs():
    got = []
    sp, vp = free_udp_port("127.0.0.1"), free_udp_port("127.0.0.1")
    with Emulator(ip="127.0.0.2", command_port=0, state_port=sp, video_port=vp) as emu:
        link = TelloLink(drone_ip="127.0.0.2", local_ip="127.0.0.1", command_port=emu.command_address[1],
                         state_port=sp, video_port=vp, video_receiver="process")
        link.video_tap = lambda au, seqs, opens: got.append((au, seqs, opens))
        try:
            link.connect()
            link.streamon()
            frames = collect_frames(link, 20, timeout_s=20.0)
        finally:
            link.close()
    assert len(frames) == 20
    tapped_seqs = [s for _, seqs, _ in got for s in seqs]
    assert tapped_seqs == sorted(tapped_seqs) and set(s for s, _, _ in frames) <= set(tapped_seqs)
    assert any(au.is_idr for au, _, _ in got) and all(len(au.data) > 0 for au, _, _ in got)


def test_a_killed_child_is_restarted_and_frames_resume():
    with _process_rig() as (emu, link):
        link.streamon()
        before = collect_frames(link, 5, timeout_s=20.0)
        assert len(before) == 5
        old = link.video.pid
        os.kill(old, signal.SIGKILL)
        assert wait_until(lambda: link.video.receiver_restarts == 1 and link.video.pid != old, 30.0)
        after = collect_frames(link, 5, timeout_s=30.0, after_seq=before[-1][0])
        assert len(after) == 5 and after[0][0] > before[-1][0]  # seqs never reused


def test_the_child_ignores_ctrl_c():
    with _process_rig() as (emu, link):
        link.streamon()
        before = collect_frames(link, 3, timeout_s=20.0)
        os.kill(link.video.pid, signal.SIGINT)  # a terminal's Ctrl-C reaches the whole group
        after = collect_frames(link, 5, timeout_s=10.0, after_seq=before[-1][0])
        assert len(after) == 5 and link.video.receiver_restarts == 0


def test_a_busy_port_is_a_video_error_naming_it():
    busy = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    busy.bind(("127.0.0.1", 0))
    port = busy.getsockname()[1]
    try:
        rx = ProcessVideoReceiver(local_ip="127.0.0.1", port=port)
        with pytest.raises(VideoError, match=f"127.0.0.1:{port}"):
            rx.start()
        rx.stop()
    finally:
        busy.close()


def test_clocks_cross_the_process_boundary_or_fall_back_to_the_thread():
    assert clock_from_spec(clock_spec(SYSTEM_CLOCK)) is SYSTEM_CLOCK
    sc = ScaledClock(2.0)
    twin = clock_from_spec(clock_spec(sc))
    assert twin.speed == 2.0 and abs(twin.now() - sc.now()) < 0.05  # the same time base
    with pytest.raises(TypeError):
        clock_spec(ManualClock())
    # a ManualClock link keeps the in-process receiver even when 'process' is asked for
    link = TelloLink(drone_ip="127.0.0.2", local_ip="127.0.0.1", video_port=free_udp_port("127.0.0.1"),
                     clock=ManualClock(), video_receiver="process")
    link._connected = True  # streamon without a drone: only the receiver choice is under test
    link.send_command = lambda *a, **k: "ok"
    link._with_evidence = lambda *a, **k: "ok"  # streamon completes by its reply or by video evidence
    try:
        link.streamon()
        assert type(link.video) is VideoReceiver
    finally:
        link.video.stop()
