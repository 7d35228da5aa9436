"""The emulator's network side: UDP sockets, threads, pacing, video pipeline.

``Emulator`` binds ``ip`` (e.g. 127.0.0.2 for tests, 192.168.10.1 inside a
network namespace) and sends **every** datagram — replies, state and video —
from sockets bound to that address, so clients that filter by source IP
(djitellopy) see the drone's address:

* commands on ``ip:command_port`` (8889; 0 = ephemeral for parallel tests,
  read the bound port from :attr:`Emulator.command_address`); replies are
  sent from that socket to the source ip:port of each command;
* state from ``ip:<ephemeral>`` to ``<client ip>:state_port`` at
  ``state_rate_hz`` (10 Hz), the first packet right after ``command``;
* video from ``ip:<ephemeral>`` to ``<client ip>:video_port`` (+ every
  ``video_fanout`` destination, identical datagrams) after ``streamon`` and
  a ``video_startup_s`` delay, paced on the clock at ``min(setfps, fps,
  fps_cap)``.

Two driving modes:

* ``autostep=True`` (default): a control thread steps the flight model every
  ``tick_s`` (10 ms) and a video thread renders/encodes frames, both paced
  with ``clock.sleep``.  Use the system clock.
* ``autostep=False``: no pacing threads; the test calls :meth:`advance`,
  which moves a :class:`~igate.clock.ManualClock` forward in ``tick_s`` steps
  and does everything that falls due (motion replies, state packets, auto
  land, video frames).  Commands still arrive over real UDP.  This keeps a
  15 s auto-land test instant and deterministic.

Everything is logged to :attr:`Emulator.log` (see ``igate.emulator.log``).
"""

from __future__ import annotations

import heapq
import itertools
import socket
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

from igate.clock import SYSTEM_CLOCK, Clock
from igate.emulator.camera import CameraPose, PinholeCamera, Renderer, Scene, default_scene, CAMERA_ABOVE_BODY_M
from igate.emulator.counter import COUNTER_MODULUS, draw_counter
from igate.emulator.drone import DroneBehaviour, Outgoing, SdkDrone
from igate.emulator.encoder import TELLO_VIDEO_MTU, H264Encoder, packetise
from igate.emulator.faults import FaultConfig, FaultInjector
from igate.emulator.flight import FlightModel, Pose
from igate.emulator.log import EmulatorLog

__all__ = ["Emulator", "run_emulator", "BOOT_PACKET"]

Address = tuple[str, int]

# A binary packet of the Tello's internal 0xCC protocol, as a freshly booted
# drone has been seen sending on 8889 before it answers `command` (notes s.1).
BOOT_PACKET = bytes.fromhex("cc58007c680100000000e90b")


@dataclass(order=True)
class _Queued:
    t_send: float
    seq: int
    dest: Address
    payload: bytes
    text: str
    unsolicited: bool = False


class Emulator:
    """A protocol-faithful Tello EDU on UDP.  Use as a context manager or start()/stop().

    Key arguments (all keyword-only):
      ip: address to bind and send from.  command_port: 8889 (0 = ephemeral).
      state_port / video_port: client-side destination ports (8890 / 11111).
      clock: injected clock; autostep: see module docstring.
      scene: what the camera sees (default: :func:`default_scene`).
      faults: :class:`FaultConfig`; behaviour: :class:`DroneBehaviour`.
      fps (cap 4..30), idr_interval_s (1.0), video_startup_s (0.5),
      video_fanout (extra (ip, port) destinations), exact_multiple ('pad'|'none'),
      battery_pct (start), log_dir (JSONL mirror of the log).
    """

    def __init__(
        self,
        *,
        ip: str = "127.0.0.2",
        command_port: int = 8889,
        state_port: int = 8890,
        video_port: int = 11111,
        clock: Clock | None = None,
        autostep: bool = True,
        tick_s: float = 0.01,
        state_rate_hz: float = 10.0,
        scene: Scene | None = None,
        faults: FaultConfig | None = None,
        behaviour: DroneBehaviour | None = None,
        fps: float = 30.0,
        idr_interval_s: float = 1.0,
        video_startup_s: float = 0.5,
        video_fanout: Iterable[Address] = (),
        exact_multiple: str = "pad",
        bitrate_kbps: int | None = 3000,
        battery_pct: float = 100.0,
        log_dir: str | Path | None = None,
    ) -> None:
        if not 4.0 <= fps <= 30.0:
            raise ValueError(f"Emulator: fps must be within 4..30, got {fps}")
        if not 0 < state_rate_hz <= 100:
            raise ValueError(f"Emulator: state_rate_hz must be in (0, 100], got {state_rate_hz}")
        if not 0 <= battery_pct <= 100:
            raise ValueError(f"Emulator: battery_pct must be 0..100, got {battery_pct}")
        if exact_multiple not in ("pad", "none"):
            raise ValueError(f"Emulator: exact_multiple must be 'pad' or 'none', got {exact_multiple!r}")
        if autostep and hasattr(clock, "advance"):
            # Pacing threads sleeping on a ManualClock would each advance it: time would run away.
            raise ValueError("Emulator: a ManualClock needs autostep=False (drive it with advance())")
        self.ip = ip
        self.clock: Clock = clock or SYSTEM_CLOCK
        self.autostep = autostep
        self.tick_s = tick_s
        self.state_interval_s = 1.0 / state_rate_hz
        self.scene = scene if scene is not None else default_scene()
        self.fps = float(fps)
        self.idr_interval_s = idr_interval_s
        self.video_startup_s = video_startup_s
        self.video_fanout: list[Address] = list(video_fanout)
        self.exact_multiple = exact_multiple
        self.bitrate_kbps = bitrate_kbps
        self.log = EmulatorLog(jsonl_dir=log_dir)
        self._faults = FaultInjector(faults or FaultConfig())
        self._lock = threading.RLock()
        self._send_lock = threading.Lock()
        self.drone = SdkDrone(
            log=self.log, faults=self._faults, behaviour=behaviour or DroneBehaviour(),
            state_port=state_port, video_port=video_port, flight=FlightModel(battery_pct=battery_pct),
        )
        self._renderer = Renderer(PinholeCamera())
        self._requested_command_port = command_port
        self._cmd_sock: socket.socket | None = None
        self._state_sock: socket.socket | None = None
        self._video_sock: socket.socket | None = None
        self._threads: list[threading.Thread] = []
        self._running = threading.Event()
        self._outbox: list[_Queued] = []
        self._seq = itertools.count()
        self._held: list[tuple[float, _Queued]] = []
        self._boot_sent = False
        self._last_cmd_source: Address | None = None
        self._t0 = 0.0
        self._next_state_t = 0.0
        self._last_state_payload: bytes | None = None
        self._manual_freezes: list[tuple[float, float]] = []
        self._manual_stalls: list[tuple[float, float]] = []
        self._battery_jumps_done: set[int] = set()
        self._restarts_done: set[int] = set()
        # video
        self._vlock = threading.Lock()
        self._encoder: H264Encoder | None = None
        self._omit_parameter_sets = False
        self._restart_requested: bool | None = None  # value = send_parameter_sets after restart
        self._frame_counter = 0
        self._next_frame_t: float | None = None
        self._was_streaming = False
        self._stalled = False

    # ------------------------------------------------------------------ lifecycle

    @property
    def command_address(self) -> Address:
        """The bound (ip, port) of the command socket (valid after start())."""
        if self._cmd_sock is None:
            raise RuntimeError("Emulator.command_address: not started")
        return self._cmd_sock.getsockname()[:2]

    @property
    def t0(self) -> float:
        """Clock time of start(); fault schedules count from here."""
        return self._t0

    def start(self) -> "Emulator":
        if self._running.is_set():
            return self
        try:
            self._cmd_sock = self._bind(self._requested_command_port)
            self._state_sock = self._bind(0)
            self._video_sock = self._bind(0)
            self._video_sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 4 * 1024 * 1024)
        except OSError as exc:
            self._close_sockets()
            raise OSError(
                exc.errno, f"Emulator: cannot bind {self.ip}:{self._requested_command_port}: {exc.strerror}"
            ) from exc
        self._cmd_sock.settimeout(0.05)
        self._renderer.warm(self.scene)
        self._t0 = self.clock.now()
        self._next_state_t = self._t0
        with self._lock:
            self.drone.tick(self._t0)
        self._running.set()
        self._threads = [threading.Thread(target=self._command_loop, name="emu-cmd", daemon=True)]
        if self.autostep:
            self._threads += [
                threading.Thread(target=self._control_loop, name="emu-ctl", daemon=True),
                threading.Thread(target=self._video_loop, name="emu-video", daemon=True),
            ]
        for t in self._threads:
            t.start()
        self.log.add("events", t=self._t0, kind="start", ip=self.ip, command_port=self.command_address[1])
        return self

    def stop(self) -> None:
        """Stop threads and close sockets (idempotent; never sends anything)."""
        self._running.clear()
        for t in self._threads:
            t.join(timeout=5.0)
        self._threads = []
        with self._vlock:
            if self._encoder is not None:
                self._encoder.close()
                self._encoder = None
        self._close_sockets()
        self.log.close()

    def __enter__(self) -> "Emulator":
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _bind(self, port: int) -> socket.socket:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind((self.ip, port))
        return s

    def _close_sockets(self) -> None:
        for name in ("_cmd_sock", "_state_sock", "_video_sock"):
            s = getattr(self, name)
            if s is not None:
                s.close()
                setattr(self, name, None)

    # ------------------------------------------------------------------ run-time control

    def set_faults(self, **changes: Any) -> FaultConfig:
        """Change fault parameters now (e.g. ``set_faults(reply_loss=0.3)``)."""
        with self._lock:
            cfg = self._faults.config.replace(**changes)
            self._faults.reconfigure(cfg)
            self.log.add("events", t=self.clock.now(), kind="faults", changes={k: str(v) for k, v in changes.items()})
            return cfg

    @property
    def faults(self) -> FaultConfig:
        return self._faults.config

    def set_battery(self, pct: float) -> None:
        if not 0 <= pct <= 100:
            raise ValueError(f"set_battery: pct must be 0..100, got {pct}")
        with self._lock:
            self.drone.flight.battery_pct = float(pct)
            self.log.add("events", t=self.clock.now(), kind="battery_set", pct=pct)

    def freeze_state(self, duration_s: float) -> None:
        """Repeat the last state packet unchanged for ``duration_s`` (frozen telemetry)."""
        with self._lock:
            t = self.clock.now() - self._t0
            self._manual_freezes.append((t, duration_s))
            self.log.add("events", t=self.clock.now(), kind="state_freeze", duration_s=duration_s)

    def stall_video(self, duration_s: float) -> None:
        """Send no video for ``duration_s`` (the encoder keeps its state)."""
        with self._lock:
            t = self.clock.now() - self._t0
            self._manual_stalls.append((t, duration_s))
            self.log.add("events", t=self.clock.now(), kind="stall", duration_s=duration_s)

    def restart_encoder(self, *, send_parameter_sets: bool = True) -> None:
        """Replace the encoder before the next frame.  With ``send_parameter_sets=False``
        SPS/PPS are not sent again until a restart with True or a new ``streamon``
        (a decoder that joins later can then never start: notes section 3 (b))."""
        self._restart_requested = send_parameter_sets

    def send_forced_stop(self, dest: Address | None = None) -> None:
        """Send an unsolicited ``forced stop`` to ``dest`` (default: the SDK client)."""
        with self._lock:
            if dest is None and self._last_cmd_source is not None:
                dest = self._last_cmd_source
        if dest is None:
            raise RuntimeError("send_forced_stop: no client has sent a command yet")
        now = self.clock.now()
        self._queue_reply(Outgoing(dest, "forced stop", unsolicited=True), now, apply_faults=False)
        self._flush_outbox(now)

    # ------------------------------------------------------------------ observation

    def pose(self) -> Pose:
        with self._lock:
            return self.drone.flight.pose()

    @property
    def flight(self) -> FlightModel:
        """The live flight model (read it under no assumptions of atomicity; prefer pose())."""
        return self.drone.flight

    def state(self):
        with self._lock:
            return self.drone.state()

    # ------------------------------------------------------------------ manual stepping

    def advance(self, duration_s: float) -> None:
        """autostep=False only: move the (fake) clock forward and do what falls due."""
        if self.autostep:
            raise RuntimeError("Emulator.advance: only with autostep=False")
        adv = getattr(self.clock, "advance", None)
        if adv is None:
            raise RuntimeError("Emulator.advance needs a clock with advance() (ManualClock)")
        end = self.clock.now() + duration_s
        while True:
            now = self.clock.now()
            if now >= end - 1e-9:
                break
            adv(min(self.tick_s, end - now))
            now = self.clock.now()
            self._control_tick(now)
            self._video_tick(now)

    # ------------------------------------------------------------------ threads

    def _command_loop(self) -> None:
        sock = self._cmd_sock
        assert sock is not None
        while self._running.is_set():
            try:
                data, src = sock.recvfrom(4096)
            except socket.timeout:
                continue
            except OSError:
                if not self._running.is_set():
                    return
                continue
            now = self.clock.now()
            with self._lock:
                self._last_cmd_source = (src[0], src[1])
                was_sdk = self.drone.sdk_mode
                out = self.drone.handle(data, (src[0], src[1]), now)
                if self.drone.sdk_mode and not was_sdk:
                    self._next_state_t = now  # first state packet right away, not a period later
            self._send_replies(out, now)

    def _control_loop(self) -> None:
        while self._running.is_set():
            try:
                self._control_tick(self.clock.now())
            except Exception as exc:  # noqa: BLE001 - keep the drone alive; the log says what broke
                self._thread_error("control", exc)
            self.clock.sleep(self.tick_s)

    def _video_loop(self) -> None:
        while self._running.is_set():
            try:
                wait = self._video_tick(self.clock.now())
            except Exception as exc:  # noqa: BLE001 - a bad frame must not kill the stream for good
                self._thread_error("video", exc)
                wait = 0.1
            self.clock.sleep(min(max(wait, 0.001), 0.02))

    def _thread_error(self, where: str, exc: Exception) -> None:
        import traceback

        self.log.count(f"{where}_errors")
        self.log.add("events", t=self.clock.now(), kind=f"{where}_error", error=repr(exc),
                     traceback=traceback.format_exc(limit=8))

    # ------------------------------------------------------------------ control tick

    def _control_tick(self, now: float) -> None:
        t_rel = now - self._t0
        with self._lock:
            f = self.drone.flight
            for i, (t, pct) in enumerate(self._faults.config.battery_jumps):
                if i not in self._battery_jumps_done and t_rel >= t:
                    self._battery_jumps_done.add(i)
                    f.battery_pct = float(pct)
                    self.log.add("events", t=now, kind="battery_jump", pct=pct)
            out = self.drone.tick(now)
            state_due = now >= self._next_state_t
            if state_due:
                self._next_state_t += self.state_interval_s
                if self._next_state_t < now:  # fell behind (loaded machine): do not burst
                    self._next_state_t = now + self.state_interval_s
                p = f.pose()
                self.log.add("pose", t=now, x_m=p.x_m, y_m=p.y_m, z_m=p.z_m, yaw_deg=p.yaw_deg,
                             phase=f.phase.value, battery_pct=round(f.battery_pct, 3))
                state_dest = self.drone.state_dest if self.drone.sdk_mode else None
                frozen = self._faults.state_frozen(t_rel) or any(
                    t0 <= t_rel < t0 + d for t0, d in self._manual_freezes)
                if frozen and self._last_state_payload is not None:
                    payload = self._last_state_payload
                else:
                    payload = self.drone.state_payload()
                    self._last_state_payload = payload
                drop = self._faults.drop_state() if state_dest else False
        self._send_replies(out, now)
        if state_due and state_dest is not None:
            if drop:
                self.log.count("state_dropped")
            else:
                self._sendto(self._state_sock, payload, state_dest)
                self.log.count("state_sent")

    # ------------------------------------------------------------------ replies

    def _send_replies(self, outs: list[Outgoing], now: float) -> None:
        """Queue all replies of one event first, then send what is due, so a
        client that sees the first one can rely on the rest being scheduled."""
        for o in outs:
            self._queue_reply(o, now)
        self._flush_outbox(now)

    def _queue_reply(self, o: Outgoing, now: float, *, apply_faults: bool = True) -> None:
        """Queue one reply under the reply-channel faults (loss, delay, duplication, reordering)."""
        if not self._boot_sent and self._faults.config.boot_packet:
            self._boot_sent = True
            self._sendto(self._cmd_sock, BOOT_PACKET, o.dest)
            self.log.add("sent", t=now, dest=_fmt(o.dest), text=BOOT_PACKET.hex(), kind="boot_packet")
        item = _Queued(now + o.delay_s, next(self._seq), o.dest, o.payload, o.text, o.unsolicited)
        with self._lock:
            plan = self._faults.plan_reply() if apply_faults else None
            previously_held = [q for _, q in self._held]
            self._held = []
        t_after = item.t_send
        if plan is None:
            self._enqueue(item)
        elif not plan.delays_s:
            self.log.count("replies_dropped")
            self.log.add("sent", t=now, dest=_fmt(o.dest), text=o.text, kind="dropped")
        elif plan.hold:
            with self._lock:
                self._held.append((now + self._faults.config.reply_reorder_max_s, item))
            self.log.add("sent", t=now, dest=_fmt(o.dest), text=o.text, kind="held")
        else:
            for d in plan.delays_s:
                self._enqueue(_Queued(item.t_send + d, next(self._seq), item.dest, item.payload, item.text,
                                      item.unsolicited))
            t_after = item.t_send + plan.delays_s[0]
            if plan.forced_stop_after_s is not None:
                self._enqueue(_Queued(item.t_send + plan.forced_stop_after_s, next(self._seq), item.dest,
                                      b"forced stop", "forced stop", True))
        # Replies held back earlier (reordering) go out right after this one: it overtook them.
        for q in previously_held:
            q.t_send = max(q.t_send, t_after) + 0.001
            self._enqueue(q)

    def _enqueue(self, q: _Queued) -> None:
        with self._lock:
            heapq.heappush(self._outbox, q)

    def _flush_outbox(self, now: float) -> None:
        # One sender at a time (command and control threads both flush): items
        # leave in t_send order, never overtaking each other across threads.
        with self._send_lock:
            due: list[_Queued] = []
            with self._lock:
                keep = []
                for deadline, q in self._held:
                    if now >= deadline:
                        q.t_send = now
                        heapq.heappush(self._outbox, q)
                    else:
                        keep.append((deadline, q))
                self._held = keep
                while self._outbox and self._outbox[0].t_send <= now + 1e-9:
                    due.append(heapq.heappop(self._outbox))
            for q in due:
                self._sendto(self._cmd_sock, q.payload, q.dest)
                self.log.count("replies_sent")
                self.log.add("sent", t=self.clock.now(), dest=_fmt(q.dest), text=q.text,
                             kind="unsolicited" if q.unsolicited else "reply")

    def _sendto(self, sock: socket.socket | None, payload: bytes, dest: Address) -> None:
        if sock is None:
            return
        try:
            sock.sendto(payload, dest)
        except OSError as exc:  # e.g. ENOBUFS / unreachable: the radio lost it
            self.log.count("send_errors")
            self.log.add("events", t=self.clock.now(), kind="send_error", dest=_fmt(dest), error=str(exc))

    # ------------------------------------------------------------------ video

    def _video_tick(self, now: float) -> float:
        """Render/encode/send a frame if one is due; returns seconds until the next is due."""
        with self._lock:
            d = self.drone
            streaming = d.streaming and d.video_dest is not None
            dests = ([d.video_dest] if d.video_dest else []) + self.video_fanout
            start_t = d.stream_started_t
            # setfps / the fps argument set the encoder's rate; a fault's fps_cap only
            # drops frames (pacing), like a degraded radio, without restarting the encoder.
            encoder_fps = min(self.fps, d.fps_setting)
            fps = min(encoder_fps, self._faults.config.fps_cap or 30.0)
            f = d.flight
            pose = CameraPose(f.x_m, f.y_m, f.z_m + CAMERA_ABOVE_BODY_M, f.yaw_deg)
            t_rel = now - self._t0
            stalled = self._faults.video_stalled(t_rel) or any(
                t0 <= t_rel < t0 + dur for t0, dur in self._manual_stalls)
            scheduled_restart = None
            for i, t in enumerate(self._faults.config.encoder_restarts):
                if i not in self._restarts_done and t_rel >= t:
                    self._restarts_done.add(i)
                    scheduled_restart = self._faults.config.parameter_sets_after_restart
        period = 1.0 / fps
        if not streaming:
            if self._was_streaming:
                self._was_streaming = False
                self._next_frame_t = None
                with self._vlock:
                    if self._encoder is not None:
                        self._encoder.close()
                        self._encoder = None
                self.log.add("events", t=now, kind="stream_stop")
            return 0.02
        if not self._was_streaming:
            self._was_streaming = True
            self._next_frame_t = start_t + self.video_startup_s
            self._omit_parameter_sets = False  # a new streamon session starts with a healthy encoder
        if scheduled_restart is not None and self._restart_requested is None:
            self._restart_requested = scheduled_restart
        assert self._next_frame_t is not None
        if now < self._next_frame_t:
            return self._next_frame_t - now
        self._next_frame_t += period
        if self._next_frame_t < now - period:  # more than a frame behind (loaded machine): skip, do not burst
            self._next_frame_t = now + period
        if stalled:
            if not self._stalled:
                self._stalled = True
                self.log.add("events", t=now, kind="stall_start")
            return self._next_frame_t - now
        if self._stalled:
            self._stalled = False
            self.log.add("events", t=now, kind="stall_end")
        self._encode_and_send(now, pose, dests, encoder_fps, t_rel)
        return self._next_frame_t - self.clock.now()

    def _encode_and_send(self, now: float, pose: CameraPose, dests: list[Address], fps: float, t_rel: float) -> None:
        """Render, stamp the counter, encode (``fps`` = the encoder's nominal rate), send."""
        if self.scene.script is not None:
            self.scene.script(self.scene, t_rel)
        image = self._renderer.render(self.scene, pose)
        counter = self._frame_counter % COUNTER_MODULUS
        self._frame_counter += 1
        draw_counter(image, counter)
        with self._vlock:
            restart = self._restart_requested
            if restart is not None or (self._encoder is not None and abs(self._encoder.fps - fps) > 1e-6):
                self._restart_requested = None
                if self._encoder is not None:
                    self._encoder.close()
                    self._encoder = None
                if restart is not None:
                    self._omit_parameter_sets = not restart
                    new_port = None
                    if self._faults.config.new_port_after_restart and self._video_sock is not None:
                        old = self._video_sock
                        self._video_sock = self._bind(0)  # a new ephemeral source port, same address
                        self._video_sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 4 * 1024 * 1024)
                        old.close()
                        new_port = self._video_sock.getsockname()[1]
                    self.log.add("events", t=now, kind="encoder_restart", parameter_sets=restart,
                                 new_port=new_port)
            if self._encoder is None:
                self._encoder = H264Encoder(fps=fps, idr_interval_s=self.idr_interval_s, bitrate_kbps=self.bitrate_kbps)
            t_encode_start = self.clock.now()
            frame = self._encoder.encode(image)
        datagrams = packetise(frame, mtu=TELLO_VIDEO_MTU, send_parameter_sets=not self._omit_parameter_sets,
                              exact_multiple=self.exact_multiple)
        dropped = 0
        with self._lock:
            keep = [not self._faults.drop_video_datagram() for _ in datagrams]
        for dg, k in zip(datagrams, keep):
            if not k:
                dropped += 1
                continue
            for dest in dests:
                self._sendto(self._video_sock, dg, dest)
        t_sent = self.clock.now()
        self.log.count("video_frames")
        self.log.count("video_datagrams", len(datagrams) - dropped)
        if dropped:
            self.log.count("video_dropped", dropped)
        self.log.add("frames", counter=counter, t_encode_start=t_encode_start, t_sent=t_sent,
                     datagrams=len(datagrams), bytes=sum(map(len, datagrams)), idr=frame.is_idr,
                     parameter_sets=frame.has_parameter_sets and not self._omit_parameter_sets,
                     dropped=dropped, sizes=[len(d) for d in datagrams[-2:]])


def _fmt(addr: Address | None) -> str | None:
    return None if addr is None else f"{addr[0]}:{addr[1]}"


def run_emulator(
    *,
    ip: str = "192.168.10.1",
    command_port: int = 8889,
    duration_s: float | None = None,
    ready: threading.Event | None = None,
    stop_event: threading.Event | None = None,
    **kwargs: Any,
) -> EmulatorLog:
    """Run an emulator in the foreground until ``duration_s`` elapses, ``stop_event``
    is set or KeyboardInterrupt; returns its log.  ``kwargs`` go to :class:`Emulator`.
    (The lead's ``igate emulator`` CLI command wraps this.)"""
    emu = Emulator(ip=ip, command_port=command_port, **kwargs)
    stop_event = stop_event or threading.Event()
    with emu:
        if ready is not None:
            ready.set()
        try:
            stop_event.wait(timeout=duration_s)
        except KeyboardInterrupt:
            pass
    return emu.log
