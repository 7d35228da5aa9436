"""State listener units (ManualClock, no sockets) plus one bounded loopback check."""

from __future__ import annotations

import math
import socket
import threading

from hypothesis import given, settings
from hypothesis import strategies as st

from igate.clock import ManualClock, SystemClock
from igate.drone.protocol import TelloState, format_state
from igate.drone.state import StateListener


def state(**kw) -> TelloState:
    base = dict(mid=-1, x=0, y=0, z=0, mpry=(0, 0, 0), pitch=0, roll=0, yaw=0, vgx=0, vgy=0, vgz=0,
                templ=40, temph=42, tof=10, h=0, bat=87, baro=17.84, time=0, agx=0.0, agy=0.0, agz=-1000.0)
    base.update(kw)
    return TelloState(**base)


def test_latest_and_age_follow_packets():
    clk = ManualClock(10.0)
    sl = StateListener(local_ip="127.0.0.1", port=1, clock=clk, source_ip="127.0.0.2")
    assert sl.latest() is None and math.isinf(sl.age_s())
    sl.process(format_state(state(h=0)), 10.0, source_ip="127.0.0.2")
    sl.process(format_state(state(h=55, bat=80)), 10.1, source_ip="127.0.0.2")
    s = sl.latest()
    assert s.state.h == 55 and s.state.bat == 80 and s.t_rx == 10.1
    clk.set(10.6)
    assert abs(sl.age_s() - 0.5) < 1e-9
    assert sl.packets == 2 and sl.parse_errors == 0


def test_malformed_packets_are_counted_not_raised():
    sl = StateListener(local_ip="127.0.0.1", port=1, clock=ManualClock())
    good = format_state(state(h=30))
    sl.process(good, 1.0)
    for bad in (b"", b"\xcc\x58\x00\x7c", b"pitch:0;roll:", b"mid:-1;x:0;" + b"garbage" * 10, b"h:abc;"):
        assert sl.process(bad, 2.0) is None
    assert sl.parse_errors == 5 and sl.packets == 1
    assert sl.latest().state.h == 30 and sl.latest().t_rx == 1.0  # the last GOOD packet stays


def test_foreign_source_is_ignored():
    sl = StateListener(local_ip="127.0.0.1", port=1, clock=ManualClock(), source_ip="192.168.10.1")
    sl.process(format_state(state(h=99)), 1.0, source_ip="192.168.10.77")
    assert sl.latest() is None and sl.foreign_packets == 1


@settings(max_examples=100, deadline=None)
@given(st.binary(max_size=400))
def test_any_bytes_never_crash(data):
    sl = StateListener(local_ip="127.0.0.1", port=1, clock=ManualClock())
    sl.process(data, 1.0)
    assert sl.packets + sl.parse_errors == 1


def test_loopback_listener_receives_and_waits():
    sl = StateListener(local_ip="127.0.0.1", port=0, clock=SystemClock())
    # port 0: bind an ephemeral port, then read it back
    sl.start()
    try:
        port = sl._sock.getsockname()[1]
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        t0 = SystemClock().now()

        def send():
            for h in (0, 10, 25, 40):
                tx.sendto(format_state(state(h=h)), ("127.0.0.1", port))

        threading.Timer(0.05, send).start()
        got = sl.wait_for(lambda s: s.h >= 25, after_s=t0, timeout_s=5.0)
        assert got is not None and got.state.h >= 25
        tx.close()
    finally:
        sl.stop()
    assert sl._sock is None
