"""The emulator over loopback UDP, with plain sockets as the client.

The emulator binds 127.0.0.2 (works on Linux loopback without setup) on an
ephemeral command port; each test binds its own client sockets on 127.0.0.1
port 0, so tests never collide.  Real-time waits are bounded and generous
(a loaded 2-core machine); timing-sensitive behaviour is tested in manual
mode on a ManualClock instead.
"""

from __future__ import annotations

import json
import socket
import time

import av
import pytest

from igate.clock import ManualClock
from igate.drone.protocol import ProtocolError, parse_reply, parse_state
from igate.emulator import Emulator, FaultConfig, Phase, read_counter
from igate.emulator.encoder import NAL_IDR, NAL_PPS, NAL_SPS, TELLO_VIDEO_MTU, nal_type

EMU_IP = "127.0.0.2"


def wait_until(pred, timeout_s: float = 5.0, what: str = "condition"):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        v = pred()
        if v:
            return v
        time.sleep(0.005)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


class Client:
    def __init__(self):
        self.cmd = self._sock()
        self.state = self._sock()
        self.video = self._sock(rcvbuf=8 << 20)
        self.emu_addr = None

    @staticmethod
    def _sock(rcvbuf: int | None = None) -> socket.socket:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        if rcvbuf:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
        s.bind(("127.0.0.1", 0))
        s.settimeout(5.0)
        return s

    @property
    def ports(self) -> dict:
        return dict(state_port=self.state.getsockname()[1], video_port=self.video.getsockname()[1])

    def send(self, text: str) -> None:
        self.cmd.sendto(text.encode(), self.emu_addr)

    def recv(self, timeout_s: float = 5.0) -> tuple[bytes, tuple]:
        self.cmd.settimeout(timeout_s)
        return self.cmd.recvfrom(2048)

    def ask(self, text: str, timeout_s: float = 5.0) -> str:
        self.send(text)
        data, src = self.recv(timeout_s)
        assert src == self.emu_addr, f"reply from {src}, expected {self.emu_addr}"
        return data.decode()

    def close(self):
        for s in (self.cmd, self.state, self.video):
            s.close()


@pytest.fixture
def client():
    c = Client()
    yield c
    c.close()


def start(client: Client, **kw) -> Emulator:
    emu = Emulator(ip=EMU_IP, command_port=0, **client.ports, **kw).start()
    client.emu_addr = emu.command_address
    return emu


def n_commands(emu: Emulator) -> int:
    return len(emu.log.commands())


# ----------------------------------------------------------------- real time


def test_command_ok_and_state_within_1s_from_emulator_ip(client):
    with start(client) as emu:
        assert emu.command_address[0] == EMU_IP
        t_sent = time.monotonic()
        assert client.ask("command") == "ok"
        data, src = client.state.recvfrom(2048)
        assert time.monotonic() - t_sent < 1.0  # djitellopy's connect() gives up after 1 s
        assert src[0] == EMU_IP  # sent FROM the emulator's address, so source-IP filters match
        s = parse_state(data)
        assert (s.h, s.tof, s.bat, s.mid) == (0, 10, 100, -1) and data.endswith(b";\r\n")
        for _ in range(5):  # and it keeps coming
            parse_state(client.state.recvfrom(2048)[0])
        assert client.ask("battery?") == "100"
        assert client.ask("sdk?") == "20"


def test_grammar_errors_over_udp(client):
    with start(client) as emu:
        client.ask("command")
        assert client.ask("hover") == "unknown command: hover"
        assert client.ask("forward 10") == "out of range"
        client.send("rc 0 0 0")  # a malformed rc is dropped silently, like every rc ...
        client.send("rc 0 0 0 0")
        assert client.ask("speed?") == "100.0"  # ... so the next reply is the next command's
        outcomes = [(r["name"], r["outcome"]) for r in emu.log.commands()]
        assert ("hover", "rejected") in outcomes and ("forward", "rejected") in outcomes


# slow: 5.3 s of real manoeuvres.  The quick set still covers it: the durations on the flight
# model (test_emulator_flight.py::test_takeoff_climbs_to_80cm_in_about_3s) and a real-clock
# takeoff and landing over UDP judged on height and pose
# (test_link_integration.py::test_connect_battery_video_takeoff_rc_land).
@pytest.mark.slow
def test_takeoff_and_land_take_seconds_and_state_follows(client):
    with start(client) as emu:
        client.ask("command")
        t0 = time.monotonic()
        assert client.ask("takeoff", timeout_s=15) == "ok"
        assert time.monotonic() - t0 >= 3.0  # 1 s spin-up + 1.6 s climb + 0.5 s settle
        drain(client.state, 0.05)
        client.state.settimeout(2.0)
        s = parse_state(client.state.recvfrom(2048)[0])
        assert s.h == 80 and s.tof == 90
        t0 = time.monotonic()
        assert client.ask("land", timeout_s=15) == "ok"
        assert time.monotonic() - t0 >= 2.0
        assert emu.pose().z_m == 0.0 and emu.flight.phase is Phase.GROUND


def test_video_decodes_with_counters_and_packet_rules(client):
    fan = Client._sock(rcvbuf=8 << 20)
    try:
        with start(client, video_fanout=[fan.getsockname()], video_startup_s=0.2) as emu:
            client.ask("command")
            assert client.ask("streamon") == "ok"
            datagrams = []
            t_end = time.monotonic() + 2.5
            while time.monotonic() < t_end:
                data, src = client.video.recvfrom(4096)
                assert src[0] == EMU_IP
                datagrams.append(data)
            assert client.ask("streamoff") == "ok"
            frames_log = emu.log.frames()
        # The fan-out destination received the very same datagrams.
        fan.settimeout(1.0)
        fan_dgs = []
        try:
            while len(fan_dgs) < len(datagrams):
                fan_dgs.append(fan.recvfrom(4096)[0])
        except socket.timeout:
            pass
        assert fan_dgs[: len(datagrams)] == datagrams
    finally:
        fan.close()
    # Packet rules: SPS and PPS alone before every IDR; only the last datagram of a frame is short.
    for i, d in enumerate(datagrams):
        if d.startswith(b"\x00\x00\x00\x01") and nal_type(d[4:]) == NAL_IDR:
            assert nal_type(datagrams[i - 2][4:]) == NAL_SPS and nal_type(datagrams[i - 1][4:]) == NAL_PPS
    assert nal_type(datagrams[0][4:]) == NAL_SPS  # a stream starts decodable
    # Decode exactly as a Tello client does: close access units at the short datagram.
    dec = av.CodecContext.create("h264", "r")
    counters, buf = [], b""
    for d in datagrams:
        buf += d
        if len(d) < TELLO_VIDEO_MTU:
            for pkt in dec.parse(buf):
                for f in dec.decode(pkt):
                    assert (f.height, f.width) == (720, 960)
                    counters.append(read_counter(f.to_ndarray(format="bgr24")))
            buf = b""
    assert len(counters) >= 20
    assert None not in counters and counters == sorted(counters) and len(set(counters)) == len(counters)
    logged = {r["counter"]: r for r in frames_log}
    assert all(c in logged and logged[c]["t_encode_start"] <= logged[c]["t_sent"] for c in counters)
    assert logged[0]["idr"] and logged[0]["parameter_sets"]


def test_boot_packet_and_bind_errors(client):
    with start(client, faults=FaultConfig(boot_packet=True)):
        client.send("command")
        first, _ = client.recv()
        with pytest.raises(ProtocolError):
            parse_reply(first)
        assert client.recv()[0] == b"ok"
    with pytest.raises(OSError, match="cannot bind 192.0.2.77"):
        Emulator(ip="192.0.2.77", command_port=0).start()


def test_reply_loss_is_seeded_and_deterministic(client):
    patterns = []
    for _ in range(2):
        with start(client, faults=FaultConfig(seed=5, reply_loss=0.5)) as emu:
            for text in ["command"] + ["battery?"] * 30:
                client.send(text)
            wait_until(lambda: len([r for r in emu.log.sent_replies() if r["kind"] in ("reply", "dropped")]) >= 31,
                       what="31 replies decided")
            patterns.append([r["kind"] for r in emu.log.sent_replies()])
            received = 0
            client.cmd.settimeout(0.3)
            try:
                while True:
                    client.cmd.recvfrom(100)
                    received += 1
            except socket.timeout:
                pass
            assert received == patterns[-1].count("reply")
    assert patterns[0] == patterns[1]
    assert 5 < patterns[0].count("dropped") < 25


def test_jsonl_log(client, tmp_path):
    with start(client, log_dir=tmp_path):
        client.ask("command")
        client.ask("battery?")
    rows = [json.loads(line) for line in (tmp_path / "commands.jsonl").read_text().splitlines()]
    assert [r["text"] for r in rows] == ["command", "battery?"]
    assert all(r["source"].startswith("127.0.0.1:") for r in rows)


# ----------------------------------------------------------------- manual mode (ManualClock)


@pytest.fixture
def manual(client):
    clock = ManualClock()
    emu = Emulator(ip=EMU_IP, command_port=0, clock=clock, autostep=False, **client.ports).start()
    client.emu_addr = emu.command_address
    yield emu
    emu.stop()


def send_and_wait(client: Client, emu: Emulator, text: str) -> None:
    """Send a command and wait (real time, bounded) until the emulator has handled it."""
    n = n_commands(emu)
    client.send(text)
    wait_until(lambda: n_commands(emu) > n, what=f"emulator to receive {text!r}")


def take_off(client: Client, emu: Emulator) -> None:
    assert client.ask("command") == "ok"
    send_and_wait(client, emu, "takeoff")
    emu.advance(3.0)
    client.cmd.settimeout(0.2)
    with pytest.raises(socket.timeout):
        client.cmd.recvfrom(100)  # not done at 3.0 s
    emu.advance(0.2)
    assert client.recv()[0] == b"ok"


def drain(sock: socket.socket, timeout_s: float = 0.2) -> list[bytes]:
    out = []
    sock.settimeout(timeout_s)
    try:
        while True:
            out.append(sock.recvfrom(4096)[0])
    except socket.timeout:
        return out


def test_rc_yaw_13_is_13_deg_per_s_over_udp(client, manual):
    take_off(client, manual)
    send_and_wait(client, manual, "rc 0 0 0 13")
    manual.advance(1.0)
    y1 = manual.pose().yaw_deg
    manual.advance(2.0)
    assert (manual.pose().yaw_deg - y1) / 2.0 == pytest.approx(13.0, rel=0.01)
    states = [parse_state(d) for d in drain(client.state)]
    assert states and states[-1].yaw in (36, 37)  # ~13 deg/s * 3 s minus the 0.1 s yaw lag
    wire = manual.log.rc_commands()
    assert [(w["a"], w["b"], w["c"], w["d"]) for w in wire] == [(0, 0, 0, 13)]
    send_and_wait(client, manual, "rc 0 100 0 0")
    manual.advance(3.0)
    p = manual.pose()
    assert p.z_m == pytest.approx(0.8) and (p.x_m ** 2 + p.y_m ** 2) ** 0.5 > 2.0


def test_auto_land_after_15_s_over_udp(client, manual):
    take_off(client, manual)
    drain(client.state, 0.05)
    manual.advance(14.8)
    assert manual.flight.phase is Phase.HOVER
    manual.advance(0.4)
    assert manual.log.events("auto_land")
    manual.advance(3.0)
    assert manual.flight.phase is Phase.GROUND
    hs = [parse_state(d).h for d in drain(client.state)]
    assert hs[0] == 80 and hs[-1] == 0


def test_stop_interrupts_with_forced_stop_over_udp(client, manual):
    take_off(client, manual)
    send_and_wait(client, manual, "forward 300")
    manual.advance(1.0)
    client.send("stop")
    assert client.recv()[0] == b"ok"
    manual.advance(0.1)
    assert client.recv()[0] == b"forced stop"
    manual.advance(5.0)
    assert drain(client.cmd) == []  # the interrupted move never replies ok
    assert manual.pose().y_m == pytest.approx(1.0, abs=0.05)


def test_video_stall_and_restart_without_parameter_sets(client, manual):
    manual.video_startup_s = 0.0
    assert client.ask("command") == "ok"
    assert client.ask("streamon") == "ok"
    manual.advance(1.0)
    before = drain(client.video)
    assert before and nal_type(before[0][4:]) == NAL_SPS
    manual.stall_video(2.0)
    manual.advance(2.0)
    assert drain(client.video) == []  # nothing during the stall
    manual.advance(0.5)
    after = drain(client.video)
    assert after  # resumes with the same encoder
    events = [e["kind"] for e in manual.log.events()]
    assert "stall_start" in events and "stall_end" in events
    manual.restart_encoder(send_parameter_sets=False)
    manual.advance(1.5)
    restarted = drain(client.video)
    types = {nal_type(d[4:]) for d in restarted if d.startswith(b"\x00\x00\x00\x01")}
    assert NAL_IDR in types and NAL_SPS not in types and NAL_PPS not in types
    assert manual.log.events("encoder_restart")[0]["parameter_sets"] is False


def test_fps_cap_and_setfps(client, manual):
    manual.video_startup_s = 0.0
    client.ask("command")
    client.ask("streamon")
    manual.advance(1.0)
    n30 = len(manual.log.frames())
    manual.set_faults(fps_cap=10)
    manual.advance(1.0)
    n10 = len(manual.log.frames()) - n30
    assert client.ask("setfps low") == "ok"
    manual.advance(2.0)
    n5 = len(manual.log.frames()) - n30 - n10
    assert 29 <= n30 <= 31 and 9 <= n10 <= 11 and 9 <= n5 <= 11  # 5 fps for 2 s


def test_state_faults_freeze_and_battery_jump(client, manual):
    manual.set_faults(battery_jumps=((0.5, 20.0),))
    client.ask("command")
    manual.advance(1.0)
    assert parse_state(drain(client.state)[-1]).bat == 20
    take_off(client, manual)
    drain(client.state)
    manual.freeze_state(1.0)
    manual.advance(1.0)
    frozen = drain(client.state)
    assert len(frozen) >= 8 and len(set(frozen)) == 1  # the same bytes again and again
    manual.advance(1.0)
    assert len(set(drain(client.state))) > 1
    manual.set_battery(10.0)
    manual.advance(0.2)
    assert parse_state(drain(client.state)[-1]).bat == 10


# ----------------------------------------------------------------- reply faults, scene script, runner

READS = ["battery?", "sdk?", "sn?", "wifi?", "speed?", "time?", "height?", "tof?", "temp?", "attitude?"]


def collect(client: Client, n: int, timeout_s: float = 6.0) -> list[str]:
    out = []
    deadline = time.monotonic() + timeout_s
    while len(out) < n and time.monotonic() < deadline:
        try:
            out.append(client.recv(timeout_s=max(0.05, deadline - time.monotonic()))[0].decode())
        except socket.timeout:
            break
    return out


def test_reply_reordering_duplication_and_spurious_forced_stop(client):
    with start(client) as emu:
        assert client.ask("command") == "ok"
        expected = [client.ask(q) for q in READS]  # distinct answers, in order
        assert len(set(expected)) == len(expected)
        emu.set_faults(seed=2, reply_reorder=0.5, reply_reorder_max_s=0.5)
        for q in READS:
            client.send(q)
        got = collect(client, len(READS))
        assert sorted(got) == sorted(expected) and got != expected  # all delivered, some overtaken
        emu.set_faults(reply_reorder=0.0, reply_duplicate=1.0, spurious_forced_stop=1.0)
        client.send("battery?")
        assert collect(client, 3) == ["100", "forced stop", "100"]  # forced stop 20 ms, duplicate 50 ms later
        emu.set_faults(reply_duplicate=0.0, spurious_forced_stop=0.0, reply_delay=1.0, reply_delay_s=(0.3, 0.3))
        t0 = time.monotonic()
        assert client.ask("sdk?") == "20"
        assert time.monotonic() - t0 >= 0.29


def test_scene_script_runs_per_frame(client):
    calls = []
    clock = ManualClock()
    emu = Emulator(ip=EMU_IP, command_port=0, clock=clock, autostep=False, video_startup_s=0.0, **client.ports)
    board = emu.scene.billboards[0]
    y0 = board.center_m[1]

    def script(scene, t_s):
        calls.append(t_s)
        b = scene.billboards[0]
        b.center_m = (b.center_m[0], y0 + 0.5 * t_s, b.center_m[2])  # walks away at 0.5 m/s

    emu.scene.script = script
    with emu:
        client.emu_addr = emu.command_address
        client.ask("command")
        client.ask("streamon")
        emu.advance(1.0)
    assert 28 <= len(calls) <= 31 and calls == sorted(calls)
    assert board.center_m[1] == pytest.approx(y0 + 0.5 * calls[-1])


def test_manual_clock_requires_manual_mode():
    with pytest.raises(ValueError, match="autostep=False"):
        Emulator(ip=EMU_IP, command_port=0, clock=ManualClock())


def test_run_emulator_foreground_runner(client):
    import threading

    from igate.emulator import run_emulator

    ready, stop = threading.Event(), threading.Event()
    result = {}
    port_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    port_sock.bind((EMU_IP, 0))
    port = port_sock.getsockname()[1]
    port_sock.close()  # a free port for the runner (it binds a fixed port like the real CLI)
    th = threading.Thread(target=lambda: result.setdefault("log", run_emulator(
        ip=EMU_IP, command_port=port, ready=ready, stop_event=stop, **client.ports)), daemon=True)
    th.start()
    assert ready.wait(10.0)
    client.emu_addr = (EMU_IP, port)
    assert client.ask("command") == "ok"
    stop.set()
    th.join(10.0)
    assert not th.is_alive()
    assert [r["text"] for r in result["log"].commands()] == ["command"]


def test_video_and_state_loss_are_deterministic_per_seed(client):
    runs = []
    for _ in range(2):
        clock = ManualClock()
        faults = FaultConfig(seed=9, video_burst=0.03, video_burst_len=(3, 10), state_loss=0.3)
        with Emulator(ip=EMU_IP, command_port=0, clock=clock, autostep=False, video_startup_s=0.0,
                      faults=faults, **client.ports) as emu:
            client.emu_addr = emu.command_address
            client.ask("command")
            client.ask("streamon")
            emu.advance(1.5)
            received_states = len(drain(client.state, 0.1))
            received_video = len(drain(client.video, 0.1))
            counts = emu.log.counts()
            runs.append(([f["dropped"] for f in emu.log.frames()], counts["state_dropped"]))
            assert received_states == counts["state_sent"]
            assert received_video == counts["video_datagrams"]
    assert runs[0] == runs[1]
    assert sum(runs[0][0]) > 0 and runs[0][1] > 0


def test_module_entry_point_runs_and_reports_bind_errors(tmp_path):
    import subprocess
    import sys

    ok = subprocess.run([sys.executable, "-m", "igate.emulator", "--ip", EMU_IP, "--command-port", "0",
                         "--duration", "0.3", "--log-dir", str(tmp_path)],
                        capture_output=True, text=True, timeout=60)
    assert ok.returncode == 0, ok.stderr
    assert (tmp_path / "events.jsonl").read_text().count('"start"') == 1
    bad = subprocess.run([sys.executable, "-m", "igate.emulator", "--ip", "192.0.2.77", "--duration", "0.1"],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "cannot bind 192.0.2.77" in bad.stderr and "Traceback" not in bad.stderr
