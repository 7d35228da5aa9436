"""Every received state packet becomes a telemetry row, even two between loop iterations."""

from __future__ import annotations

import socket
import time
from pathlib import Path

from igate.clock import SYSTEM_CLOCK
from igate.drone.protocol import TelloState, format_state, parse_state
from igate.drone.state import StateListener
from igate.runlog import load_run
from igate.runlog.manifest import build_manifest
from igate.runlog.writer import RunWriter
from igate.runtime.session import TelemetryLogger

BASE = parse_state(b"mid:-1;x:0;y:0;z:0;mpry:0,0,0;pitch:0;roll:0;yaw:0;vgx:0;vgy:0;vgz:0;templ:60;temph:62;"
                   b"tof:10;h:0;bat:90;baro:100.00;time:0;agx:0.00;agy:0.00;agz:-1000.00;\r\n")


def _packet(bat: int) -> bytes:
    from dataclasses import replace

    return format_state(replace(BASE, bat=bat))


def _run(tmp_path: Path) -> RunWriter:
    w = RunWriter.create(tmp_path, name="tel")
    w.write_manifest(build_manifest(config={}, command_line=["test"]))
    return w


def test_two_packets_between_polls_both_logged(tmp_path: Path) -> None:
    run = _run(tmp_path)
    tel = TelemetryLogger(run)
    lst = StateListener(local_ip="127.0.0.1", port=0)
    lst.on_sample = tel
    lst.process(_packet(90), 1.0)
    lst.process(b"garbage", 1.02)  # a malformed packet is no row
    lst.process(_packet(89), 1.05)  # latest() now only shows this one
    assert lst.latest().t_rx == 1.05
    run.close()
    rows = load_run(run.path).tables["telemetry"]
    assert [(r["t_rx"], r["battery_pct"]) for r in rows] == [(1.0, 90), (1.05, 89)]
    assert tel.rows == 2


def test_a_burst_over_udp_is_logged_packet_for_packet(tmp_path: Path) -> None:
    run = _run(tmp_path)
    tel = TelemetryLogger(run)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    lst = StateListener(local_ip="127.0.0.1", port=port, clock=SYSTEM_CLOCK)
    lst.on_sample = tel
    lst.start()
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
            for k in range(50):  # far faster than any control loop polls
                tx.sendto(_packet(100 - k), ("127.0.0.1", port))
        deadline = time.monotonic() + 10.0
        while tel.rows < 50 and time.monotonic() < deadline:
            time.sleep(0.01)
    finally:
        lst.stop()
    run.close()
    rows = load_run(run.path).tables["telemetry"]
    assert [r["battery_pct"] for r in rows] == list(range(100, 50, -1))
