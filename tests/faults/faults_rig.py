"""Shared rigs and emulator-log judges for the fault suite (tests/faults/).

Every verdict here is computed from the EMULATOR's own log (``emu.log``): what it
received, executed and sent, and where the aircraft truly was — not from what the
stack says about itself.
"""

from __future__ import annotations

import contextlib
import socket
import threading
import time
from typing import Any, Callable, Iterator

from igate.drone.link import TelloLink
from igate.emulator import Emulator, FaultConfig

MOTIONS = ("takeoff", "land", "up", "down", "left", "right", "forward", "back", "cw", "ccw", "flip", "go", "curve")


def free_udp_port(ip: str = "127.0.0.1") -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((ip, 0))
        return int(s.getsockname()[1])


@contextlib.contextmanager
def link_rig(*, faults: FaultConfig | None = None, link_kw: dict | None = None,
             connect: bool = True, **emu_kw: Any) -> Iterator[tuple[Emulator, TelloLink]]:
    """An emulator on 127.0.0.2 (ephemeral command port) and a TelloLink on 127.0.0.1."""
    sp, vp = free_udp_port(), free_udp_port()
    with Emulator(ip="127.0.0.2", command_port=0, state_port=sp, video_port=vp, faults=faults, **emu_kw) as emu:
        link = TelloLink(drone_ip="127.0.0.2", local_ip="127.0.0.1", command_port=emu.command_address[1],
                         state_port=sp, video_port=vp, **(link_kw or {}))
        try:
            if connect:
                link.connect()
            yield emu, link
        finally:
            link.close()


def wait_until(pred: Callable[[], Any], timeout_s: float, step_s: float = 0.02) -> Any:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        v = pred()
        if v:
            return v
        time.sleep(step_s)
    return pred()


# --------------------------------------------------------------------------- judges (emulator log)


def executions(emu: Emulator, name: str) -> int:
    return len(emu.log.commands(name=name, outcome="executed"))


def received(emu: Emulator, name: str) -> int:
    return len(emu.log.commands(name=name))


def assert_no_motion_twice(emu: Emulator, *, allowed: dict[str, int] | None = None) -> None:
    """Each motion command executed at most as often as the caller asked for it (default once)."""
    allowed = allowed or {}
    for name in MOTIONS:
        n = executions(emu, name)
        assert n <= allowed.get(name, 1), f"{name} executed {n} times (emulator log)"


def grounded_at_end(emu: Emulator, *, wait_s: float = 3.0) -> bool:
    """The aircraft is (or within ``wait_s`` comes to be) on the ground, per the flight model."""
    return bool(wait_until(lambda: emu.flight.phase.value == "ground" and emu.pose().z_m < 0.02, wait_s))


def takeoffs_after(emu: Emulator, t: float) -> list[dict]:
    return [r for r in emu.log.commands(name="takeoff", outcome="executed") if r["t"] > t]


# --------------------------------------------------------------------------- session rig (run_fly)


class SessionRig:
    """``run_fly(drone='emulator')`` in a background thread against ``self.emu``.

    The demo's cast (operator, bystander, pointing hand) stands still: the demo
    script is disabled and the test moves the people itself.  ``self.session`` is
    the FlightSession (via ``session_hook``); ``self.state_sent_at_close`` is the
    emulator's ``state_sent`` count snapshotted right after the link's state
    listener stopped, so received packets can be compared with sent ones exactly.
    """

    def __init__(self, tmp_path: Any, *, faults: FaultConfig | None = None, overrides: tuple[str, ...] = (),
                 max_duration_s: float = 120.0, clock: Any = None, speed: float = 1.0, **emu_kw: Any) -> None:
        from igate.clock import SYSTEM_CLOCK, ScaledClock
        from igate.config import load_config
        from igate.demo.scene import build_scene
        from igate.emulator.local import start_local_emulator

        # One clock for the emulator, the scene and the host: a ScaledClock (``clock=``, or
        # ``speed`` < 1 as igate demo --speed) slows them together, so an overloaded host's
        # embedder still delivers crops within Delta_max in scenario seconds; rig.sleep()
        # waits scenario seconds.
        if clock is None:
            clock = SYSTEM_CLOCK if float(speed) == 1.0 else ScaledClock(float(speed))
        self.clock = clock
        self.speed = float(getattr(clock, "speed", 1.0))
        self.scene, self.script = build_scene(clock=self.clock)
        self.script.done = True  # no demo choreography: the test moves the cast
        self.emu = start_local_emulator(clock=self.clock, scene=self.scene, faults=faults, **emu_kw)
        self.script.emulator = self.emu
        self.cfg = load_config(overrides=[f"run.runs_dir={str(tmp_path)!r}", *overrides])
        self.max_duration_s = max_duration_s
        self.session: Any = None
        self.link: Any = None
        self.run_dir: Any = None
        self.error: BaseException | None = None
        self.state_sent_at_close: int | None = None
        self.state_packets_at_close: int | None = None
        self.progress: list[str] = []
        self._thread = threading.Thread(target=self._run, name="faults-run-fly", daemon=True)
        self._ready = threading.Event()

    def _hook(self, session: Any) -> None:
        self.session = session
        self.link = session.link
        st = self.link.state
        orig_stop = st.stop

        def stop(**kw: Any) -> None:
            orig_stop(**kw)
            self.state_sent_at_close = self.emu.log.counts().get("state_sent", 0)
            self.state_packets_at_close = st.packets

        st.stop = stop  # instance attribute: only this listener, only for the count snapshot
        self._ready.set()

    def _run(self) -> None:
        from igate.runtime.fly import FlyOptions, run_fly

        try:
            self.run_dir = run_fly(self.cfg, FlyOptions(
                drone="emulator", camera="drone", emulator=self.emu, headless=True,
                max_duration_s=self.max_duration_s, command_line=["pytest", "faults"],
                clock=self.clock),
                progress=self.progress.append, session_hook=self._hook)
        except BaseException as e:  # reported by finish()
            self.error = e
        finally:
            self._ready.set()

    def start(self, *, timeout_s: float = 120.0) -> "SessionRig":
        self._thread.start()
        if not self._ready.wait(timeout_s) or self.session is None:
            self.finish()
            raise AssertionError(f"the session did not start: {self.error!r}; progress {self.progress[-5:]}")
        return self

    def sleep(self, scenario_s: float) -> None:
        """Wait ``scenario_s`` seconds of the rig's clock."""
        time.sleep(scenario_s / self.speed)

    # -- the cast
    def real_s(self, scenario_s: float) -> float:
        """Real seconds for a scenario duration on this rig's clock (a bound for waits)."""
        return scenario_s / float(getattr(self.clock, "speed", 1.0))

    def wait_airborne(self, timeout_s: float = 30.0) -> float:
        assert wait_until(lambda: self.emu.pose().z_m > 0.5, self.real_s(timeout_s)), "no takeoff"
        return self.emu.clock.now()

    def stand_operator(self) -> None:
        from igate.demo.scene import CROUCH_FACE_HEIGHT_M, STAND_FACE_HEIGHT_M

        self.script._set_face_height(self.script.operator, STAND_FACE_HEIGHT_M, CROUCH_FACE_HEIGHT_M)

    def authorized(self) -> bool:
        g = self.session.last_gate
        return bool(g is not None and g.authorized)

    def mode(self) -> str | None:
        d = self.session.last_decision
        return None if d is None else str(d.mode)

    def finish(self, *, timeout_s: float = 90.0) -> Any:
        """Stop the loop, wait for run_fly's shutdown (it lands), stop the emulator."""
        if self.session is not None:
            self.session.stop()
        self._thread.join(timeout=self.real_s(timeout_s))
        alive = self._thread.is_alive()
        self.emu.stop()
        assert not alive, "run_fly did not return (hang)"
        if self.error is not None:
            raise AssertionError(f"run_fly failed: {self.error!r}") from self.error
        return self.run_dir


# --------------------------------------------------------------------------- run judges


def load_tables(run_dir: Any) -> dict[str, list[dict]]:
    from igate.runlog import load_run

    return load_run(run_dir).tables


def _nz(*v: Any) -> bool:
    return any(int(x or 0) != 0 for x in v)


def assert_seqs_once(tables: dict) -> list[int]:
    seqs = [int(r["seq"]) for r in tables["frames"]]
    assert seqs, "no frames consumed"
    assert len(seqs) == len(set(seqs)), "a consumed seq appears twice in the frames table"
    assert seqs == sorted(seqs), "consumed seqs are not increasing"
    return seqs


def assert_telemetry_complete(rig: SessionRig, tables: dict) -> dict[str, int]:
    """Every state packet sent and not dropped was received and logged."""
    c = rig.emu.log.counts()
    sent, received_n = rig.state_sent_at_close, rig.state_packets_at_close
    assert sent is not None and received_n is not None
    rows = len(tables["telemetry"])
    # <= 2: packets the emulator sent while the listener thread was leaving (0.1 s poll);
    # >= -1: the emulator counts a packet just after sendto(), so one may be received first
    assert -1 <= sent - received_n <= 2, (sent, received_n)
    assert rows == received_n, f"{received_n} packets received, {rows} telemetry rows"
    return {"state_sent": sent, "state_dropped": c.get("state_dropped", 0), "received": received_n, "rows": rows}


def assert_no_gesture_without_gate(rig: SessionRig, tables: dict) -> int:
    """No non-zero gesture command on the wire while a_t = 0.

    Arbiter rows: a moving GESTURE only with a_t = 1; any non-zero command without a_t = 1
    is the SEARCH sweep.  Wire rows (the emulator's rc log): each non-zero rc must be
    the command of one of the decisions made in the 0.3 s (3 RC periods) before it arrived
    (the sender transmits the latest setpoint), and that decision must be authorized or SEARCH.
    Returns the number of non-zero wire commands checked.
    """
    dec = tables["decisions"]
    for d in dec:
        moving = _nz(d["cmd_lr"], d["cmd_fb"], d["cmd_ud"], d["cmd_yaw"])
        # A GESTURE that is releasing (0.8 s) after the gate closed holds with a zero
        # command; what must never happen is a MOVING GESTURE without a_t = 1.
        if d["mode"] == "GESTURE" and moving:
            assert d["authorized"] in (True, 1, "True", "1"), d
        if moving and d["authorized"] not in (True, 1, "True", "1"):
            assert d["mode"] == "SEARCH", d
    ts = [float(d["t"]) for d in dec]
    import bisect

    n = 0
    for w in rig.emu.log.rc_commands():
        vals = (int(w["a"]), int(w["b"]), int(w["c"]), int(w["d"]))
        if vals == (0, 0, 0, 0):
            continue
        n += 1
        i = bisect.bisect_left(ts, float(w["t"]))
        # The decisions of the last 3 RC periods (0.3 s) before it arrived: the sender
        # transmits the latest setpoint it read, and on the 2-core host beside Pose and the
        # embedder a send was seen carrying a setpoint 134 ms old, 4 decisions back (session 5
        # soak); what matters is that the value came from an authorized (or SEARCH) decision.
        t_w = float(w["t"])
        j0 = bisect.bisect_left(ts, t_w - 0.3)
        cands = [dec[j] for j in range(max(0, min(j0, i - 3)), i)]
        match = [d for d in cands if (int(d["cmd_lr"]), int(d["cmd_fb"]), int(d["cmd_ud"]), int(d["cmd_yaw"])) == vals]
        assert match, f"wire rc {vals} at {w['t']:.3f} matches none of the decisions just before it"
        assert any(d["authorized"] in (True, 1, "True", "1") or d["mode"] == "SEARCH" for d in match), match
    return n
