"""The Tello's SDK behaviour, without sockets: commands in, replies and state out.

:class:`SdkDrone` is driven by the emulator server (``igate.emulator.server``)
with the clock's time; it can also be driven directly in unit tests with a
``ManualClock``.  It owns the :class:`~igate.emulator.flight.FlightModel`.

Behaviour (notes sections 1, 2 and the checklist; policies where the real
drone is undocumented are marked *policy*):

* Replies go to the source ip:port of each command.  ``command`` enters SDK
  mode and (re)targets state to ``<sender ip>:state_port``.  Before
  ``command`` every other datagram is ignored (*policy*, configurable).
* Grammar via :mod:`igate.drone.protocol`: unknown → ``unknown command: <text>``;
  out of range → ``range_error_reply`` (default ``out of range``).
* Motion commands reply at completion.  One manoeuvre at a time: a second
  motion command while one runs gets ``error`` and is logged ``rejected``
  with detail ``busy`` (*policy*: ``busy_policy='error'``; ``'ignore'``
  sends nothing).  Reads and settings are answered while a manoeuvre runs.
* ``stop`` works at any time: replies ``ok``, cancels a move / rotation /
  flip (not takeoff or land) and zeros rc; the interrupted command gets no
  ``ok``, and if ``forced_stop_on_interrupt`` a ``forced stop`` datagram goes
  to its source 50 ms after the ``ok`` (out of sequence).
* ``rc`` never replies; values are clamped to ±100 (the real drone does not
  reject them); it drives the aircraft only while hovering (ignored on the
  ground and during manoeuvres); it counts as activity.
* 15 s auto-land: hovering with no datagram for ``auto_land_s`` after the last
  manoeuvre ended → land (event ``auto_land``).
* ``takeoff`` at battery ≤ ``low_battery_takeoff_pct`` (10 %) → ``error Motor
  stop``; in flight at ≤ ``auto_land_battery_pct`` (5 %) the drone lands by
  itself (a pending motion gets ``error Auto land``).  ``flip`` below 50 %
  battery → ``error`` (the real Tello refuses flips on a low battery).
* ``emergency``: motors off at once; reply ``ok`` only if ``emergency_reply``.
* Mission pads are not modelled: ``go/curve ... mN`` and ``jump`` reply
  ``error Not valid marker``; state pad fields follow ``pad_profile``
  (``sdk2``: mid -1, x y z 0; ``sdk3``: -2/-200 with pads off, -1/-100 on).

State fields: h = height above take-off in cm; tof = h + 10 cm (10 on the
ground); baro = ``baro0_m`` + height (m); vgx/vgy/vgz = body-frame forward /
right / up speed in **dm/s** (the real units are undocumented); pitch/roll/yaw
in deg; time = motor-on seconds; ag* in 0.001 g.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from igate.drone.protocol import (
    CommandRangeError,
    ProtocolError,
    TelloState,
    UnknownCommandError,
    format_state,
    parse_command,
)
from igate.emulator.faults import FaultInjector
from igate.emulator.flight import FlightModel, Phase, _Manoeuvre
from igate.emulator.log import EmulatorLog

__all__ = ["DroneBehaviour", "Outgoing", "SdkDrone"]

Address = tuple[str, int]


@dataclass(frozen=True)
class DroneBehaviour:
    """The emulated drone's policies and identity (defaults: an EDU on SDK 2.0)."""

    edu_state: bool = True  # EDU state string (mid;x;y;z;mpry prefix) vs SDK 1.3 16 fields
    pad_profile: str = "sdk2"  # 'sdk2' | 'sdk3' pad-off values
    units_in_reads: bool = True  # 1.3 reads answered '15dm', '85~88C', '875mm', '11s'
    require_command_first: bool = True
    busy_policy: str = "error"  # 'error' | 'ignore' for a motion command during a manoeuvre
    range_error_reply: str = "out of range"
    emergency_reply: bool = True
    forced_stop_on_interrupt: bool = True
    auto_land_s: float = 15.0
    low_battery_takeoff_pct: float = 10.0
    auto_land_battery_pct: float = 5.0
    min_flip_battery_pct: float = 50.0
    serial: str = "0TQDG7BEDB0E9P"
    sdk_version: str = "20"
    wifi_snr: int = 90
    baro0_m: float = 17.84

    def __post_init__(self) -> None:
        if self.pad_profile not in ("sdk2", "sdk3"):
            raise ValueError(f"DroneBehaviour.pad_profile must be 'sdk2' or 'sdk3', got {self.pad_profile!r}")
        if self.busy_policy not in ("error", "ignore"):
            raise ValueError(f"DroneBehaviour.busy_policy must be 'error' or 'ignore', got {self.busy_policy!r}")
        if self.auto_land_s <= 0:
            raise ValueError(f"DroneBehaviour.auto_land_s must be > 0, got {self.auto_land_s}")


@dataclass(frozen=True)
class Outgoing:
    """A reply to send: ``text`` to ``dest`` after ``delay_s``; ``raw`` overrides the bytes."""

    dest: Address
    text: str
    delay_s: float = 0.0
    raw: bytes | None = None
    unsolicited: bool = False  # not the answer to a command (forced stop, ...)

    @property
    def payload(self) -> bytes:
        return self.raw if self.raw is not None else self.text.encode("ascii")


_MOVE_AXES = {  # name -> (forward, right, up) unit
    "forward": (1, 0, 0), "back": (-1, 0, 0), "right": (0, 1, 0), "left": (0, -1, 0),
    "up": (0, 0, 1), "down": (0, 0, -1),
}
_FPS = {"low": 5.0, "middle": 15.0, "high": 30.0}


@dataclass
class _Pending:
    name: str
    source: Address
    text: str


@dataclass
class SdkDrone:
    """SDK state machine + flight model.  Not thread-safe: the server holds a lock."""

    log: EmulatorLog
    faults: FaultInjector
    behaviour: DroneBehaviour = field(default_factory=DroneBehaviour)
    state_port: int = 8890
    video_port: int = 11111
    flight: FlightModel = field(default_factory=FlightModel)
    sdk_mode: bool = False
    state_dest: Address | None = None
    video_dest: Address | None = None
    streaming: bool = False
    stream_started_t: float = 0.0
    fps_setting: float = 30.0
    bitrate_code: int = 0
    mission_pads_on: bool = False
    last_activity_t: float = 0.0
    _started: bool = False

    # ------------------------------------------------------------------ input

    def handle(self, data: bytes, source: Address, now: float) -> list[Outgoing]:
        """One command datagram from ``source`` at clock time ``now``."""
        self._sync(now)
        self.last_activity_t = max(self.last_activity_t, now)
        text = data.decode("ascii", errors="replace").strip("\x00 \r\n\t")
        is_rc = text.startswith("rc ") or text == "rc"
        try:
            cmd = parse_command(data)
            name, args = cmd.name, cmd.args
        except CommandRangeError as exc:
            if is_rc:
                name, args = "rc", tuple(max(-100, min(100, int(t))) for t in text.split()[1:])
            else:
                return self._reject(now, source, text, self.behaviour.range_error_reply, str(exc), name=text.split()[0])
        except ProtocolError as exc:
            if is_rc or not self._accepts(text):
                self._log_cmd(now, source, text, "rejected", None, str(exc), name=text.split()[0] if text else "")
                return []
            return self._reject(now, source, text, f"unknown command: {text}", str(exc), name=text.split()[0])
        if not self.sdk_mode and name != "command" and self.behaviour.require_command_first:
            self._log_cmd(now, source, text, "ignored", None, "not in SDK mode (send 'command' first)", name=name)
            return []
        scripted = self.faults.config.error_reply_for(name)
        if scripted is not None and name != "rc":
            return self._reject(now, source, text, scripted, "scripted error reply", name=name)
        handler = getattr(self, "_cmd_" + name.replace("?", "_q"), None)
        if handler is None:
            handler = self._cmd_generic_ok
        return handler(name, args, source, text, now)

    def _accepts(self, text: str) -> bool:
        # Binary or empty datagrams get no answer; printable junk gets 'unknown command'.
        return bool(text) and all(" " <= ch <= "~" for ch in text)

    # ------------------------------------------------------------------ time

    def _sync(self, now: float) -> list[_Manoeuvre]:
        if not self._started:
            self.flight.t_s = now
            self.last_activity_t = now
            self._started = True
            return []
        return self.flight.step(now)

    def tick(self, now: float) -> list[Outgoing]:
        """Advance the flight model to ``now``; returns completion replies."""
        out: list[Outgoing] = []
        for m in self._sync(now):
            pending: _Pending | None = m.tag  # type: ignore[assignment]
            self.last_activity_t = max(self.last_activity_t, now)
            self.log.add("events", t=now, kind="completed", name=m.kind, source=_fmt(pending.source) if pending else None)
            if pending is not None:
                out.append(Outgoing(pending.source, "ok"))
        f, b = self.flight, self.behaviour
        if f.flying and f.phase is not Phase.LANDING and f.battery_pct <= b.auto_land_battery_pct:
            out += self._auto_land(now, f"battery {f.battery_pct:.1f} % <= {b.auto_land_battery_pct} %")
        elif f.phase is Phase.HOVER and now - self.last_activity_t >= b.auto_land_s:
            out += self._auto_land(now, f"no command for {now - self.last_activity_t:.1f} s")
        return out

    def _auto_land(self, now: float, why: str) -> list[Outgoing]:
        out = []
        m = self.flight.manoeuvre
        if m is not None and m.tag is not None:
            out.append(Outgoing(m.tag.source, "error Auto land"))
        self.flight.manoeuvre = None
        self.flight.phase = Phase.HOVER
        self.flight.start_land(tag=None)
        self.log.add("events", t=now, kind="auto_land", reason=why)
        return out

    # ------------------------------------------------------------------ state

    def state(self) -> TelloState:
        f, b = self.flight, self.behaviour
        templ, temph = f.temperatures_c()
        agx, agy, agz = f.accel_mg()
        h_cm = int(round(f.z_m * 100.0))
        if b.pad_profile == "sdk3":
            mid, xyz = (-1, -100) if self.mission_pads_on else (-2, -200)
        else:
            mid, xyz = -1, 0
        return TelloState(
            mid=mid, x=xyz, y=xyz, z=xyz, mpry=(0, 0, 0),
            pitch=int(round(f.pitch_deg())), roll=int(round(f.roll_deg())), yaw=int(round(f.yaw_deg)),
            vgx=int(round(f.v_fwd * 10)), vgy=int(round(f.v_right * 10)), vgz=int(round(f.v_up * 10)),
            templ=int(round(templ)), temph=int(round(temph)),
            tof=10 if not f.flying else h_cm + 10, h=h_cm if f.flying else 0,
            bat=int(math.ceil(f.battery_pct)) if f.battery_pct > 0 else 0,
            baro=round(b.baro0_m + f.z_m, 2), time=int(f.motor_time_s + 1e-6),  # + eps: 8 s of 20 ms sub-steps sums to 7.999...
            agx=round(agx, 2), agy=round(agy, 2), agz=round(agz, 2),
        )

    def state_payload(self) -> bytes:
        return format_state(self.state(), edu=self.behaviour.edu_state)

    # ------------------------------------------------------------------ helpers

    def _log_cmd(self, now, source, text, outcome, reply, detail="", *, name="") -> None:
        self.log.add("commands", t=now, source=_fmt(source), name=name, text=text, outcome=outcome,
                     reply=reply, detail=detail, phase=self.flight.phase.value)

    def _reject(self, now, source, text, reply, detail, *, name) -> list[Outgoing]:
        self._log_cmd(now, source, text, "rejected", reply, detail, name=name)
        return [Outgoing(source, reply)]

    def _ok(self, now, name, source, text, detail="", reply="ok") -> list[Outgoing]:
        self._log_cmd(now, source, text, "executed", reply, detail, name=name)
        return [Outgoing(source, reply)]

    def _start_motion(self, now, name, source, text, start) -> list[Outgoing]:
        """Common gate for motion commands: busy policy, then start (reply at completion)."""
        f = self.flight
        if f.busy:
            detail = f"busy: {f.manoeuvre.kind} in progress"
            if self.behaviour.busy_policy == "ignore":
                self._log_cmd(now, source, text, "ignored", None, detail, name=name)
                return []
            return self._reject(now, source, text, "error", detail, name=name)
        if name not in ("takeoff",) and f.phase is not Phase.HOVER:
            return self._reject(now, source, text, "error", f"not flying ({f.phase.value})", name=name)
        start(_Pending(name, source, text))
        self._log_cmd(now, source, text, "executed", None, "reply at completion", name=name)
        return []

    # ------------------------------------------------------------------ commands

    def _cmd_command(self, name, args, source, text, now):
        self.sdk_mode = True
        self.state_dest = (source[0], self.state_port)
        return self._ok(now, name, source, text, f"state to {_fmt(self.state_dest)}")

    def _cmd_takeoff(self, name, args, source, text, now):
        f, b = self.flight, self.behaviour
        if f.busy:
            return self._start_motion(now, name, source, text, None)
        if f.flying:
            return self._reject(now, source, text, "error", "already flying", name=name)
        if f.battery_pct <= b.low_battery_takeoff_pct:
            return self._reject(now, source, text, "error Motor stop",
                                f"battery {f.battery_pct:.1f} % <= {b.low_battery_takeoff_pct} %", name=name)
        return self._start_motion(now, name, source, text, lambda p: f.start_takeoff(tag=p))

    def _cmd_land(self, name, args, source, text, now):
        f = self.flight
        if not f.flying:
            return self._reject(now, source, text, "error", "not flying", name=name)
        return self._start_motion(now, name, source, text, lambda p: f.start_land(tag=p))

    def _move(self, name, args, source, text, now):
        fwd, right, up = _MOVE_AXES[name]
        d = args[0] / 100.0
        return self._start_motion(now, name, source, text,
                                  lambda p: self.flight.start_move(name, fwd * d, right * d, up * d, tag=p))

    _cmd_forward = _cmd_back = _cmd_left = _cmd_right = _cmd_up = _cmd_down = _move

    def _cmd_cw(self, name, args, source, text, now):
        sign = 1.0 if name == "cw" else -1.0
        return self._start_motion(now, name, source, text,
                                  lambda p: self.flight.start_rotate(name, sign * args[0], tag=p))

    _cmd_ccw = _cmd_cw

    def _cmd_flip(self, name, args, source, text, now):
        if self.flight.phase is Phase.HOVER and not self.flight.busy and \
                self.flight.battery_pct < self.behaviour.min_flip_battery_pct:
            return self._reject(now, source, text, "error", "battery too low to flip", name=name)
        return self._start_motion(now, name, source, text, lambda p: self.flight.start_flip(tag=p))

    def _cmd_go(self, name, args, source, text, now):
        if len(args) == 5:
            return self._reject(now, source, text, "error Not valid marker", "mission pads not modelled", name=name)
        # go x y z speed: x forward, y left, z up (cm, body frame at the start of the move).
        x, y, z, speed = args
        return self._start_motion(now, name, source, text, lambda p: self.flight.start_move(
            name, x / 100.0, -y / 100.0, z / 100.0, speed_m_s=speed / 100.0, tag=p))

    def _cmd_curve(self, name, args, source, text, now):
        if len(args) == 8:
            return self._reject(now, source, text, "error Not valid marker", "mission pads not modelled", name=name)
        x1, y1, z1, x2, y2, z2, speed = args
        # Kinematic simplification: the arc is flown as two straight legs via the middle point.
        pts = [(x1 / 100.0, -y1 / 100.0, z1 / 100.0), (x2 / 100.0, -y2 / 100.0, z2 / 100.0)]
        return self._start_motion(now, name, source, text,
                                  lambda p: self.flight.start_path(name, pts, speed_m_s=speed / 100.0, tag=p))

    def _cmd_jump(self, name, args, source, text, now):
        return self._reject(now, source, text, "error Not valid marker", "mission pads not modelled", name=name)

    def _cmd_throwfly(self, name, args, source, text, now):
        return self._reject(now, source, text, "error", "throw-and-go not modelled", name=name)

    def _cmd_stop(self, name, args, source, text, now):
        interrupted = self.flight.stop()
        out = self._ok(now, name, source, text, f"interrupted {interrupted.kind}" if interrupted else "hover")
        if interrupted is not None:
            self.log.add("events", t=now, kind="interrupted", name=interrupted.kind)
            if self.behaviour.forced_stop_on_interrupt and interrupted.tag is not None:
                out.append(Outgoing(interrupted.tag.source, "forced stop", delay_s=0.05, unsolicited=True))
        return out

    def _cmd_emergency(self, name, args, source, text, now):
        cancelled = self.flight.emergency()
        self.log.add("events", t=now, kind="emergency", cancelled=cancelled.kind if cancelled else None)
        reply = "ok" if self.behaviour.emergency_reply else None
        self._log_cmd(now, source, text, "executed", reply, "motors off", name=name)
        return [Outgoing(source, reply)] if reply else []

    def _cmd_rc(self, name, args, source, text, now):
        f = self.flight
        airborne = f.flying
        applied = f.set_rc(*args)
        if airborne:
            self.log.add("rc", t=now, source=_fmt(source), a=args[0], b=args[1], c=args[2], d=args[3],
                         applied=applied, phase=f.phase.value)
        if applied:
            self._log_cmd(now, source, text, "executed", None, "", name=name)
        else:
            self._log_cmd(now, source, text, "ignored", None, f"rc ignored while {f.phase.value}", name=name)
        return []

    def _cmd_speed(self, name, args, source, text, now):
        self.flight.speed_cm_s = float(args[0])
        return self._ok(now, name, source, text)

    def _cmd_streamon(self, name, args, source, text, now):
        if not self.streaming:
            self.streaming = True
            self.stream_started_t = now
        self.video_dest = (source[0], self.video_port)
        return self._ok(now, name, source, text, f"video to {_fmt(self.video_dest)}")

    def _cmd_streamoff(self, name, args, source, text, now):
        self.streaming = False
        return self._ok(now, name, source, text)

    def _cmd_mon(self, name, args, source, text, now):
        self.mission_pads_on = name == "mon"
        return self._ok(now, name, source, text)

    _cmd_moff = _cmd_mon

    def _cmd_setfps(self, name, args, source, text, now):
        self.fps_setting = _FPS[args[0]]
        return self._ok(now, name, source, text, f"{self.fps_setting:g} fps")

    def _cmd_setbitrate(self, name, args, source, text, now):
        self.bitrate_code = args[0]
        return self._ok(now, name, source, text, "recorded (the encoder keeps its bitrate)")

    def _cmd_setresolution(self, name, args, source, text, now):
        return self._ok(now, name, source, text, "recorded (the stream stays 960x720)")

    def _cmd_port(self, name, args, source, text, now):
        self.state_port, self.video_port = args
        if self.state_dest:
            self.state_dest = (self.state_dest[0], self.state_port)
        if self.video_dest:
            self.video_dest = (self.video_dest[0], self.video_port)
        return self._ok(now, name, source, text)

    def _reboot(self, name, args, source, text, now):
        out = self._ok(now, name, source, text, "reboot: SDK mode and streams end")
        self.sdk_mode = False
        self.streaming = False
        self.state_dest = None
        return out

    _cmd_wifi = _cmd_ap = _cmd_reboot = _reboot

    def _cmd_generic_ok(self, name, args, source, text, now):
        if name.endswith("?"):
            return self._ok(now, name, source, text, reply=self._read(name))
        return self._ok(now, name, source, text)

    def _read(self, name: str) -> str:
        f, units = self.flight, self.behaviour.units_in_reads
        s = self.state()
        if name == "battery?":
            return str(s.bat)
        if name == "speed?":
            return f"{f.speed_cm_s:.1f}"
        if name == "time?":
            return f"{s.time}s" if units else str(s.time)
        if name == "wifi?":
            return str(self.behaviour.wifi_snr)
        if name == "sdk?":
            return self.behaviour.sdk_version
        if name == "sn?":
            return self.behaviour.serial
        if name == "active?":
            return "1"  # undocumented; a value (not 'ok') so every read answers with a value
        if name == "height?":
            dm = int(round(s.h / 10.0))
            return f"{dm}dm" if units else str(dm)
        if name == "temp?":
            return f"{s.templ}~{s.temph}C" if units else str((s.templ + s.temph) // 2)
        if name == "attitude?":
            return f"pitch:{s.pitch};roll:{s.roll};yaw:{s.yaw};"
        if name == "baro?":
            return f"{s.baro:.6f}"
        if name == "acceleration?":
            return f"agx:{s.agx:.2f};agy:{s.agy:.2f};agz:{s.agz:.2f};"
        if name == "tof?":
            return f"{s.tof * 10}mm" if units else str(s.tof * 10)
        raise UnknownCommandError(f"no read handler for {name!r}")


def _fmt(addr: Address | None) -> str | None:
    return None if addr is None else f"{addr[0]}:{addr[1]}"
