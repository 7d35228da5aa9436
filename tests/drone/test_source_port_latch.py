"""Issue 18 item 4: state and video accept datagrams only from the Tello's IP *and* the
source port latched when the stream started (``command`` / ``streamon``); the rest is
dropped and counted.  A spoofed ``bat:10`` from the Tello's address but another port
never becomes telemetry; an encoder that restarts from a new source port is taken up
again at the watchdog's reconnect (judged over real UDP against the emulator)."""

from __future__ import annotations

import dataclasses
import socket
import time

import pytest

from drone_h264_helpers import encode_frames, packetize
from igate.clock import ManualClock
from igate.drone.protocol import TelloState, format_state
from igate.drone.state import StateListener
from igate.drone.video import VideoReceiver
from igate.emulator.faults import FaultConfig
from load_scale import scaled_clock_for
from test_link_integration import collect_frames, flight_rig, wait_until


def _st(**kw) -> TelloState:
    base = dict(mid=-1, x=0, y=0, z=0, mpry=(0, 0, 0), pitch=0, roll=0, yaw=0, vgx=0, vgy=0, vgz=0,
                templ=60, temph=62, tof=10, h=0, bat=90, baro=0.0, time=0, agx=0.0, agy=0.0, agz=-1000.0)
    base.update(kw)
    return TelloState(**base)


def test_state_latches_the_first_port_drops_the_rest_and_relatches_when_asked():
    sl = StateListener(local_ip="127.0.0.1", port=1, clock=ManualClock(), source_ip="192.168.10.1")
    got = []
    sl.on_sample = got.append
    assert sl.process(format_state(_st(bat=90)), 1.0, source_ip="192.168.10.1", source_port=8889)
    assert sl.source_port == 8889
    assert sl.process(format_state(_st(bat=10)), 1.1, source_ip="192.168.10.1", source_port=40000) is None
    assert sl.wrong_port_packets == 1 and sl.latest().state.bat == 90 and [s.state.bat for s in got] == [90]
    sl.latch()  # a re-handshake: the old port answering first keeps the latch
    assert sl.process(format_state(_st(bat=89)), 1.2, source_ip="192.168.10.1", source_port=8889)
    assert sl.process(format_state(_st(bat=10)), 1.3, source_ip="192.168.10.1", source_port=40000) is None
    sl.latch()  # ... and a new port is taken only when it comes first
    assert sl.process(format_state(_st(bat=88)), 1.4, source_ip="192.168.10.1", source_port=50000)
    assert sl.source_port == 50000 and sl.relatches == 1
    assert sl.process(format_state(_st(bat=87)), 1.5, source_ip="192.168.10.1", source_port=8889) is None
    assert sl.wrong_port_packets == 3


def test_video_latches_at_streamon_and_relatches_only_at_a_watchdog_reconnect():
    aus = encode_frames(40)
    clk = ManualClock(50.0)
    vr = VideoReceiver(local_ip="127.0.0.1", port=1, clock=clk, source_ip="127.0.0.2", watchdog_s=2.0)
    vr.arm(clk.now())

    def send(au: bytes, port: int) -> None:
        for dg in packetize(au):
            vr.process_datagram(dg, clk.now(), source_ip="127.0.0.2", source_port=port)
        clk.advance(1 / 30)

    for au in aus[:10]:
        send(au, 6038)
    n = vr.stats().frames_decoded
    assert n >= 9 and vr.source_port == 6038
    for au in aus[10:20]:  # the same stream replayed by a spoofer on another port: nothing gets in
        send(au, 7777)
    assert vr.stats().frames_decoded == n and vr.wrong_port_datagrams >= 10
    clk.advance(2.5)
    assert vr.check_watchdog(clk.now())  # the reconnect re-arms the latch
    for au in aus[:10]:  # a restarted encoder (a new IDR) from a new port
        send(au, 7777)
    assert vr.source_port == 7777 and vr.relatches == 1 and vr.stats().frames_decoded >= n + 9
    assert vr.stats().wrong_port_datagrams == vr.wrong_port_datagrams


def test_a_spoofed_low_battery_from_another_port_is_never_telemetry():
    with flight_rig() as (emu, link):
        rows = []
        link.state.on_sample = rows.append  # what the run log's telemetry rows are written from
        assert wait_until(lambda: len(rows) >= 3, 5.0)
        real = next(s for s in rows).state
        spoof = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        spoof.bind(("127.0.0.2", 0))  # the Tello's address, another port
        try:
            fake = format_state(dataclasses.replace(real, bat=10))
            for _ in range(20):
                spoof.sendto(fake, ("127.0.0.1", link.state_port))
                time.sleep(0.01)
            n = len(rows)
            assert wait_until(lambda: len(rows) >= n + 3, 5.0)  # the real stream goes on
        finally:
            spoof.close()
        assert all(s.state.bat != 10 for s in rows)
        assert link.state.latest().state.bat != 10
        assert wait_until(lambda: link.counters()["state_wrong_port"] == 20, 5.0)
        assert link.counters()["state_relatches"] == 0


@pytest.mark.parametrize("receiver", ["thread", "process"])
def test_video_survives_an_encoder_restart_from_a_new_source_port(receiver):
    faults = FaultConfig(encoder_restarts=(3.0,), new_port_after_restart=True)
    # Mostly waiting for the restart at 3 s and the 2 s watchdog: on a shared ScaledClock
    # (2x idle with video, never below real time; load_scale.scaled_clock_for).
    clock = scaled_clock_for(2.0)
    with flight_rig(faults=faults, link_kw=dict(video_watchdog_s=2.0, video_receiver=receiver),
                    clock=clock) as (emu, link):
        link.streamon()
        before = collect_frames(link, 5, timeout_s=10.0, clock=clock)
        assert len(before) == 5
        assert wait_until(lambda: emu.log.events("encoder_restart"), 10.0, clock=clock)
        ev = emu.log.events("encoder_restart")[0]
        assert ev["new_port"] is not None
        last_seq = collect_frames(link, 1, timeout_s=1.0, after_seq=before[-1][0], clock=clock)
        last_seq = last_seq[-1][0] if last_seq else before[-1][0]
        after = collect_frames(link, 10, timeout_s=15.0, after_seq=last_seq, clock=clock)
        assert len(after) == 10, link.counters()
        c = link.counters()
        if receiver == "thread":
            assert link.video.source_port == ev["new_port"]
        assert c["video_relatches"] == 1
        assert c["video_wrong_port"] >= 1 and link.video_reconnects >= 1
