"""Issue 18 item 2: a hung host must not keep the aircraft hovering forever.

The RC sender transmits only while the pipeline's heartbeat (every setpoint) is younger
than ``link.rc_heartbeat_timeout_s``; past it the sender goes silent and the Tello's own
15 s auto-land lands the aircraft.  Judged on the emulator's own log (the rc datagrams
it received, its ``auto_land`` event), with the host really SIGSTOPped (process
sender) or its control loop really blocked (thread sender).  The emulator and the host
share a 4x ScaledClock so the 15 s auto-land takes ~4 s of wall time; every bound
below is in the shared clock's seconds and judged from the emulator's timestamps.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time

import pytest

from drone_stub import free_udp_port
from igate.clock import ManualClock, ScaledClock, clock_spec
from igate.config import Config
from igate.drone.link import TelloLink
from igate.drone.rc import RcSender
from igate.emulator import Emulator
from test_link_integration import wait_until

SPEED = 4.0
AUTO_LAND_S = 15.0  # the Tello's (and the emulator's default) auto-land after the last command
BOUND_S = 1.0  # link.rc_heartbeat_timeout_s (asserted below)


def test_the_bound_is_in_config_with_a_documented_default():
    assert Config().link.rc_heartbeat_timeout_s == BOUND_S
    link = TelloLink.from_config(Config(), clock=ManualClock())
    assert link.rc.heartbeat_timeout_s == BOUND_S


def test_thread_sender_goes_silent_past_the_bound_and_resumes_on_the_next_heartbeat():
    clock = ManualClock(start_s=100.0)
    sent: list[tuple[float, str]] = []
    changes: list[tuple[bool, float]] = []
    s = RcSender(lambda text: sent.append((clock.now(), text)), clock=clock, heartbeat_timeout_s=1.0,
                 on_heartbeat=lambda silent, t: changes.append((silent, t)))
    s.set_setpoint(roll=0, pitch=0, throttle=0, yaw=0, t_setpoint=100.0)
    s.run_until(100.95)
    assert len(sent) == 10 and not changes  # 10 Hz while the heartbeat is fresh
    s.run_until(104.0)  # the pipeline stopped at t=100: nothing after t=101
    assert sent[-1][0] <= 101.0 + 1e-9
    assert changes == [(True, pytest.approx(101.1))] and s.silenced and s.heartbeat_trips == 1
    assert s.heartbeat_skipped >= 28
    s.set_setpoint(roll=0, pitch=10, throttle=0, yaw=0, t_setpoint=clock.now())  # the host is back
    n = len(sent)
    s.run_until(104.5)
    assert len(sent) >= n + 4 and sent[n][1] == "rc 0 10 0 0"  # (then TTL zeros: no newer setpoint)
    assert changes[-1][0] is False and not s.silenced


def test_the_rule_is_armed_by_the_first_heartbeat_not_by_start():
    """Connect and enrolment happen on the ground before the pipeline's first setpoint:
    zeros go on as before; takeoff ends with the link's own hover(), which arms the rule."""
    clock = ManualClock(start_s=0.0)
    sent: list[str] = []
    s = RcSender(sent.append, clock=clock, heartbeat_timeout_s=1.0)
    s.run_until(5.0)
    assert len(sent) == 50 and s.heartbeat_trips == 0
    s.hover()  # e.g. the end of takeoff
    s.run_until(8.0)
    assert s.heartbeat_trips == 1 and len(sent) == 50 + 11  # 5.0 .. 6.0 inclusive, then silence


def _emulator(clock):
    sp = free_udp_port("127.0.0.1")
    return Emulator(ip="127.0.0.2", command_port=0, state_port=sp, video_port=free_udp_port("127.0.0.1"),
                    clock=clock), sp


def _judge_silence_and_auto_land(emu: Emulator, t_hang: float, source: str) -> None:
    """On the emulator's log: no rc from ``source`` later than the bound after the hang, then the auto-land."""
    assert wait_until(lambda: emu.log.events("auto_land"), (BOUND_S + AUTO_LAND_S + 10) / SPEED + 10.0), \
        "the Tello never auto-landed: the hung host kept it in the air"
    rcs = [r for r in emu.log.rc_commands() if r["source"] == source]
    last = max(r["t"] for r in rcs)
    # 0.25 s: a send already past its heartbeat check, plus scheduling slack on a loaded host (scaled)
    assert last <= t_hang + BOUND_S + 0.25 * SPEED, (last - t_hang)
    t_land = emu.log.events("auto_land")[0]["t"]
    assert t_land >= last + AUTO_LAND_S - 0.1  # landed by the firmware rule, 15 s after the last command


def test_a_sigstopped_host_stops_the_process_sender_and_the_tello_auto_lands(tmp_path):
    clock = ScaledClock(SPEED)
    emu, state_port = _emulator(clock)
    ready = tmp_path / "flying"
    host = tmp_path / "host.py"
    host.write_text(textwrap.dedent(f"""
        import json, time
        from igate.clock import clock_from_spec
        from igate.drone.link import TelloLink
        if __name__ == "__main__":
            clock = clock_from_spec(tuple(json.loads({json.dumps(json.dumps(clock_spec(clock)))})))
            link = TelloLink(drone_ip="127.0.0.2", local_ip="127.0.0.1", command_port=%d,
                             state_port={state_port}, video_port=%d, clock=clock)
            link.connect()
            link.takeoff()
            open({str(ready)!r}, "w").write(str(link._sock.getsockname()[1]))
            while True:  # the control loop: a setpoint (heartbeat) every 50 ms
                link.set_rc(roll=0, pitch=0, throttle=0, yaw=0, t_setpoint=clock.now())
                time.sleep(0.05)
    """))
    with emu:
        script = host.read_text() % (emu.command_address[1], free_udp_port("127.0.0.1"))
        host.write_text(script)
        proc = subprocess.Popen([sys.executable, str(host)], start_new_session=True)
        try:
            assert wait_until(lambda: ready.exists() and ready.read_text(), 60.0), "the host never took off"
            port = int(ready.read_text())
            time.sleep(0.5)
            t_hang = clock.now()
            os.kill(proc.pid, signal.SIGSTOP)  # a hung host: the RC child is alive and well
            _judge_silence_and_auto_land(emu, t_hang, f"127.0.0.1:{port}")
        finally:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(10)


# slow (5.3 s, suite budget): the thread sender's silence past the bound stays quick in
# test_thread_sender_goes_silent_past_the_bound_and_resumes_on_the_next_heartbeat, and the
# deployed process sender's end-to-end auto-land in the SIGSTOP test above.
@pytest.mark.slow
def test_a_blocked_control_loop_stops_the_thread_sender_and_the_tello_auto_lands():
    clock = ScaledClock(SPEED)
    emu, state_port = _emulator(clock)
    with emu:
        link = TelloLink(drone_ip="127.0.0.2", local_ip="127.0.0.1", command_port=emu.command_address[1],
                         state_port=state_port, video_port=free_udp_port("127.0.0.1"), clock=clock,
                         rc_sender="thread")
        try:
            link.connect()
            link.takeoff()
            deadlock = threading.Lock()
            deadlock.acquire()

            def control_loop() -> None:
                for _ in range(10):
                    link.set_rc(roll=0, pitch=0, throttle=0, yaw=0, t_setpoint=clock.now())
                    time.sleep(0.05)
                hang[0] = clock.now()
                deadlock.acquire(timeout=60.0)  # a deadlock: the sender thread keeps running

            hang = [0.0]
            t = threading.Thread(target=control_loop, daemon=True)
            t.start()
            assert wait_until(lambda: hang[0] > 0, 10.0)
            assert link.rc.running
            _judge_silence_and_auto_land(emu, hang[0], f"127.0.0.1:{link._sock.getsockname()[1]}")
            assert link.counters()["rc_heartbeat_trips"] == 1
            deadlock.release()
        finally:
            link.close()
