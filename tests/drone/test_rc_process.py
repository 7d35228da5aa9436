"""The RC sender in a child process (``link.rc_sender = "process"``, the deployed default)
over loopback UDP: the latest setpoint on the wire from the link's own socket, one record
per datagram, the TTL evaluated in the child, pause/resume and the hover lock, a killed
child restarted, Ctrl-C ignored by the child, a dead parent never leaving a sender
behind, and the seqlock never handing out a torn setpoint.  Nothing asserts a duration."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import textwrap
import threading
import time

import pytest

from drone_stub import free_udp_port
from load_scale import scaled_clock_for

from igate.clock import ManualClock, ScaledClock
from igate.drone.link import TelloLink
from igate.drone.rc import RcSender
from igate.drone.rc_process import _N_FIELDS, ProcessRcSender, _SharedState
from test_link_integration import flight_rig, wait_until


class _Wire:
    """A UDP socket standing in for the Tello's command port; collects every datagram."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.2)
        self.got: list[tuple[bytes, tuple[str, int]]] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()

    @property
    def address(self) -> tuple[str, int]:
        return self.sock.getsockname()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                data, addr = self.sock.recvfrom(256)
            except socket.timeout:
                continue
            except OSError:
                return
            with self._lock:
                self.got.append((data, addr))

    def datagrams(self) -> list[bytes]:
        with self._lock:
            return [d for d, _ in self.got]

    def sources(self) -> set[tuple[str, int]]:
        with self._lock:
            return {a for _, a in self.got}

    def close(self) -> None:
        self._stop.set()
        self._t.join(1.0)
        self.sock.close()


@pytest.fixture
def rig():
    wire = _Wire()
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    tx.bind(("127.0.0.1", 0))
    sender = ProcessRcSender(lambda: tx, wire.address)
    try:
        yield sender, wire, tx
    finally:
        sender.stop()
        tx.close()
        wire.close()


def _gone(pid: int) -> bool:
    """The process has exited (a zombie not yet reaped by its new parent counts as gone)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    with open(f"/proc/{pid}/stat") as fh:
        return fh.read().split(")")[-1].split()[0] == "Z"


def _n_records(sender: ProcessRcSender, n: int, timeout_s: float = 10.0) -> bool:
    return bool(wait_until(lambda: len(sender.records) >= n, timeout_s))


def test_the_latest_setpoint_goes_out_from_the_links_socket_one_record_per_datagram():
    wire = _Wire()
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    tx.bind(("127.0.0.1", 0))
    sender = ProcessRcSender(lambda: tx, wire.address, ttl_s=30.0)  # no TTL zeros however slow the host
    try:
        sender.set_setpoint(roll=10, pitch=-20, throttle=30, yaw=-40, t_setpoint=time.monotonic())
        sender.start()
        assert sender.running and sender.pid != os.getpid()
        assert _n_records(sender, 2)
        sender.set_setpoint(roll=1, pitch=2, throttle=3, yaw=4, t_setpoint=time.monotonic())
        n0 = len(sender.records)
        assert _n_records(sender, n0 + 3)
        sender.stop()
        assert not sender.running
        time.sleep(0.2)  # the last datagram's way through loopback
        sent = wire.datagrams()
        recs = list(sender.records)
        assert sent[0] == b"rc 10 -20 30 -40" and sent[-1] == b"rc 1 2 3 4"
        assert set(sent) == {b"rc 10 -20 30 -40", b"rc 1 2 3 4"}  # never a mix of the two setpoints
        assert sent.index(b"rc 1 2 3 4") <= n0 + 1  # picked up at the next tick or the one in flight
        assert wire.sources() == {tx.getsockname()}  # the Tello sees one client: the link's port
        assert len(recs) == len(sent) == sender.sends  # no send without its record, none lost
        assert [f"rc {' '.join(map(str, r.sent))}".encode() for r in recs] == sent
        assert all(r.t_setpoint is not None and not r.ttl_zeroed for r in recs)
        assert all(b.t_sent > a.t_sent for a, b in zip(recs, recs[1:]))
    finally:
        sender.stop()
        tx.close()
        wire.close()


def test_ttl_is_applied_in_the_child_zeros_for_an_old_setpoint(rig):
    sender, wire, _ = rig
    sender.set_setpoint(roll=50, pitch=50, throttle=0, yaw=0, t_setpoint=time.monotonic() - 1.0)  # 1 s > 0.3 s TTL
    sender.start()
    assert _n_records(sender, 2)
    recs = list(sender.records)
    assert all(r.sent == (0, 0, 0, 0) and r.commanded == (50, 50, 0, 0) and r.ttl_zeroed for r in recs)
    assert sender.ttl_zeroed == len(recs)
    assert b"rc 50 50 0 0" not in wire.datagrams()


def test_hover_lock_sends_zeros_and_records_what_was_commanded(rig):
    sender, wire, _ = rig
    sender.suppress_transmit(True)
    sender.start()
    assert wait_until(lambda: (sender.set_setpoint(roll=0, pitch=30, throttle=0, yaw=0, t_setpoint=time.monotonic())
                               or sender.suppressed_sends >= 2), 10.0)
    assert b"rc 0 30 0 0" not in wire.datagrams()
    # records come back over a pipe: wait for the suppressed one rather than read them at once
    assert wait_until(lambda: any(r.commanded == (0, 30, 0, 0) and r.sent == (0, 0, 0, 0) and r.suppressed
                                  for r in list(sender.records)), 10.0)
    assert b"rc 0 30 0 0" not in wire.datagrams()


def test_pause_stops_the_wire_and_resume_restarts_it(rig):
    sender, wire, _ = rig
    sender.hover()
    sender.start()
    assert _n_records(sender, 1)
    sender.pause()
    assert sender.paused
    time.sleep(0.25)  # a tick already past its pause check may still land (as with the thread)
    n_paused = len(wire.datagrams())
    time.sleep(0.35)  # >= 3 periods at 10 Hz
    assert len(wire.datagrams()) == n_paused
    sender.resume()
    sender.hover()
    assert wait_until(lambda: len(wire.datagrams()) >= n_paused + 2, 10.0)


def test_a_killed_child_is_restarted_and_ctrl_c_is_ignored(rig):
    sender, wire, _ = rig
    sender.start()
    assert _n_records(sender, 1)
    pid = sender.pid
    os.kill(pid, signal.SIGINT)  # the terminal's Ctrl-C reaches the whole process group
    n = len(sender.records)
    assert _n_records(sender, n + 2)
    assert sender.pid == pid and sender.sender_restarts == 0
    os.kill(pid, signal.SIGKILL)
    assert wait_until(lambda: sender.sender_restarts == 1 and sender.pid != pid and sender.running, 20.0)
    n = len(sender.records)
    assert _n_records(sender, n + 2)


def test_the_child_exits_when_its_parent_dies(tmp_path):
    wire = _Wire()
    pid_file = tmp_path / "child.pid"
    code = textwrap.dedent(f"""
        import os, socket, time
        from igate.drone.rc_process import ProcessRcSender
        if __name__ == "__main__":
            tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            tx.bind(("127.0.0.1", 0))
            s = ProcessRcSender(lambda: tx, {wire.address!r})
            s.start()
            open({str(pid_file)!r}, "w").write(str(s.pid))
            time.sleep(0.3)
            os._exit(0)  # no stop(): a crashed host
    """)
    script = tmp_path / "parent.py"
    script.write_text(code)
    try:
        subprocess.run([sys.executable, str(script)], check=True, timeout=60)
        child = int(pid_file.read_text())

        assert wait_until(lambda: _gone(child), 10.0)
        n = len(wire.datagrams())
        time.sleep(0.3)
        assert len(wire.datagrams()) == n  # nothing keeps flying for a dead host
    finally:
        wire.close()


def test_the_seqlock_never_yields_a_torn_setpoint():
    import multiprocessing as mp

    state = _SharedState(mp.get_context("spawn").RawArray("d", _N_FIELDS))
    stop = threading.Event()

    def writer() -> None:
        k = 0
        while not stop.is_set():
            k = (k + 1) % 100
            state.write(roll=k, pitch=k, throttle=k, yaw=k, t_setpoint=float(k), has_setpoint=1.0)

    t = threading.Thread(target=writer, daemon=True)
    t.start()
    snaps = []
    try:
        sys.setswitchinterval(1e-5)  # force the threads to interleave mid-write
        for _ in range(20000):
            s = state.read()
            if s is not None:
                snaps.append(s)
    finally:
        sys.setswitchinterval(0.005)
        stop.set()
        t.join(1.0)
    assert len(snaps) > 1000
    assert all(s[1] == s[2] == s[3] == s[4] == s[5] for s in snaps)  # roll..t_setpoint from one write
    assert all(int(s[0]) % 2 == 0 for s in snaps)


def test_link_picks_the_process_sender_for_real_time_clocks_and_the_thread_otherwise():
    port = free_udp_port("127.0.0.1")
    assert isinstance(TelloLink(drone_ip="127.0.0.2", local_ip="127.0.0.1", video_port=port).rc, ProcessRcSender)
    assert isinstance(TelloLink(drone_ip="127.0.0.2", local_ip="127.0.0.1", clock=ScaledClock(2.0)).rc,
                      ProcessRcSender)
    assert type(TelloLink(drone_ip="127.0.0.2", local_ip="127.0.0.1", clock=ManualClock()).rc) is RcSender
    assert type(TelloLink(drone_ip="127.0.0.2", local_ip="127.0.0.1", rc_sender="thread").rc) is RcSender
    with pytest.raises(ValueError, match="rc_sender"):
        TelloLink(drone_ip="127.0.0.2", local_ip="127.0.0.1", rc_sender="fork")
    with pytest.raises(TypeError):
        ProcessRcSender(lambda: None, ("127.0.0.1", 1), clock=ManualClock())


@pytest.mark.parametrize("rc_sender", ["process", "thread"])
def test_emulator_flies_on_either_sender_from_the_links_port(rc_sender):
    # Mostly the flight model's takeoff and landing: on a shared ScaledClock (4x idle,
    # never below real time; the child sender rebuilds the same clock from its spec).
    clock = scaled_clock_for(4.0)
    with flight_rig(link_kw={"rc_sender": rc_sender}, clock=clock) as (emu, link):
        assert isinstance(link.rc, ProcessRcSender if rc_sender == "process" else RcSender)
        link.takeoff()
        yaw0 = link.state.latest().state.yaw
        t_end = clock.now() + 1.0
        while clock.now() < t_end:  # 1 s of yaw, the setpoint refreshed at ~20 Hz
            link.set_rc(roll=0, pitch=0, throttle=0, yaw=60, t_setpoint=clock.now())
            clock.sleep(0.05)
        link.rc.hover()
        assert wait_until(lambda: link.state.latest().state.yaw - yaw0 >= 10, 2.0, clock=clock)
        rcs = emu.log.rc_commands()
        assert sum(1 for r in rcs if r["d"] == 60) >= 5
        assert {r["source"] for r in rcs} == {f"127.0.0.1:{link._sock.getsockname()[1]}"}
        assert link.rc.sends >= len(rcs)
        link.land()


def _die_at_start(*args: object) -> None:
    raise SystemExit(3)  # the child dies before it reports ready


def test_a_sender_process_that_cannot_start_is_a_named_link_error(monkeypatch):
    import igate.drone.rc_process as rcp
    from igate.drone.link import LinkError

    monkeypatch.setattr(rcp, "_sender_main", _die_at_start)
    with pytest.raises(LinkError, match="cannot start the RC sender: the RC sender process exited at start-up"):
        with flight_rig():
            pass


def test_close_puts_only_zeros_on_the_wire_from_then_on():
    with flight_rig() as (emu, link):
        link.takeoff()
        assert wait_until(lambda: (link.set_rc(roll=0, pitch=0, throttle=0, yaw=50, t_setpoint=time.monotonic())
                                   or any(r["d"] == 50 for r in emu.log.rc_commands())), 5.0)
        link.set_rc(roll=0, pitch=0, throttle=0, yaw=50, t_setpoint=time.monotonic())  # fresh: TTL not near
        t_close = time.monotonic()
        link.close()
        time.sleep(0.3)
        after = [(r["a"], r["b"], r["c"], r["d"]) for r in emu.log.rc_commands() if r["t"] >= t_close]
        assert after and after[-1] == (0, 0, 0, 0)  # close()'s own hover datagram arrived last
        # 2 ms: a datagram already on its way when close() began may still carry the yaw
        late = [(r["a"], r["b"], r["c"], r["d"]) for r in emu.log.rc_commands() if r["t"] > t_close + 0.002]
        assert all(v == (0, 0, 0, 0) for v in late)


def test_a_child_started_by_a_restart_racing_stop_does_not_outlive_stop(rig):
    sender, wire, _ = rig
    sender.start()
    assert _n_records(sender, 1)
    real_spawn = sender._spawn
    release = threading.Event()
    started: list[int] = []

    def slow_spawn():
        release.wait(10.0)  # the restart's child starts only after stop() began
        proc, conn = real_spawn()
        started.append(proc.pid)
        return proc, conn

    sender._spawn = slow_spawn
    os.kill(sender.pid, signal.SIGKILL)
    assert wait_until(lambda: sender.sender_restarts == 1, 10.0)
    stopper = threading.Thread(target=sender.stop, kwargs={"join_timeout_s": 0.5})
    stopper.start()
    assert wait_until(lambda: sender._stopping.is_set(), 5.0)
    release.set()
    stopper.join(10.0)
    assert wait_until(lambda: bool(started), 10.0)
    reader = sender._reader
    assert wait_until(lambda: reader is None or not reader.is_alive(), 10.0) if reader else True

    assert wait_until(lambda: _gone(started[0]), 10.0)
    n = len(wire.datagrams())
    time.sleep(0.3)
    assert len(wire.datagrams()) == n  # nothing sends after stop()
