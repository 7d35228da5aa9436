"""The host side of the Tello link: command channel, lifecycle, and the parts it owns.

``TelloLink`` owns three UDP sockets, all bound to one configurable local address
(``local_ip``; ``'auto'`` asks the kernel which local address routes to the drone —
a ``connect()``-ed UDP socket, no packet sent — and a wildcard is refused):

* commands/replies: ``local_ip:local_command_port`` ⇄ ``drone_ip:command_port``;
* telemetry in on ``local_ip:state_port`` (:class:`~igate.drone.state.StateListener`);
* video in on ``local_ip:video_port`` (:class:`~igate.drone.video.VideoReceiver`),
  bound before ``streamon`` is sent.

Command-channel contract (the djitellopy failures we do not repeat, notes §4):

* **One command in flight** (a lock), each with an explicit timeout; replies are
  accepted only from ``drone_ip:command_port``.
* **Stale replies are drained before each send**, and a reply whose form does not
  fit the command (an ``ok`` to a read, a number to an action, a ``forced stop``)
  is counted as stale and skipped, so a late ``ok`` can never shift onto the next
  command.  (Left over: a late ``error`` cannot be told from a fresh one.)
* **Only idempotent commands are retried** (``command``, ``streamon``,
  ``streamoff``, reads — they are answered at once, so they use
  ``read_timeout_s`` per attempt).
* **A motion command is never re-sent blindly.**  ``takeoff`` and ``land`` wait for
  their reply *and* watch telemetry: a lost reply is replaced by the state's
  verdict (takeoff done when h ≥ ``takeoff_done_height_cm`` and stable for
  ``motion_settle_s``; land done when h == 0 and tof is at ground level, stable);
  a re-send happens only when the state *proves* the command was not executed (no
  height change, no vertical speed and no motor time for ``motion_not_started_s``
  after the send).  Other motions (``up``, ``cw`` …) raise
  :class:`MotionUnverified` when their reply is lost — never re-sent.
* **Connect completes from evidence** (issue 18, "also measured": under 50 % reply
  loss 3 of 5 sessions refused to arm although video already flowed).  The set-up
  commands ``command``, ``battery?`` and ``streamon`` get ``connect_attempts``
  attempts (default 8: at 50 % loss 0.5^8 = 0.4 % per command, against 12.5 % for
  3), and between attempts the evidence the Tello gives anyway completes them:
  telemetry received after ``command`` was sent (the Tello streams state only in
  SDK mode) completes ``command``; a fresh state packet's ``bat`` answers
  ``battery?``; video datagrams from the Tello after ``streamon`` was sent complete
  ``streamon``.  Each completion by evidence is logged and counted
  (``completed_by_evidence``).
* ``emergency()`` never waits: it sends the datagram twice and returns.
* The RC sender (:class:`~igate.drone.rc.RcSender`) runs from ``connect()`` and
  is paused while a blocking motion command runs (an ``rc`` during a manoeuvre
  would cut it short on a real Tello); it is the keep-alive against the 15 s
  auto-land.
* **Heartbeat**: the RC sender transmits only while the pipeline's last setpoint (or
  ``heartbeat()``) is younger than ``rc_heartbeat_timeout_s``; a hung host then goes
  silent and the Tello auto-lands 15 s later (see :mod:`igate.drone.rc` for why).
* A supervisor re-handshakes (``command``, plus ``streamon`` when streaming) when
  telemetry has been silent for ``rehandshake_after_s`` or the video watchdog
  tripped; counted in ``link_rehandshakes``.

Lifecycle: ``connect()`` / ``close()`` or ``with TelloLink(...) as link``.  ``close()``
sends one ``rc 0 0 0 0`` (hover; it does not land — that is the caller's decision),
stops every thread with bounded joins and closes the sockets; it never hangs and
is idempotent.  Nothing happens in ``__del__``.
"""

from __future__ import annotations

from igate.config import Config
from igate.errors import UserError

import collections
import ipaddress
import logging
import socket
import threading
from dataclasses import dataclass
from typing import Any, Callable

from igate.clock import SYSTEM_CLOCK, Clock, is_real_time, real_seconds
from igate.drone.protocol import (
    ProtocolError,
    Reply,
    TelloState,
    expects_reply,
    format_command,
    is_idempotent,
    is_motion,
    is_read,
    parse_reply,
)
from igate.drone.rc import RcSender
from igate.drone.state import StateListener, StateSample
from igate.drone.video import FrameRead, VideoReceiver

log = logging.getLogger(__name__)

_POLL_S = 0.05  # reply-wait granularity while a motion verifier watches telemetry (2 state packets)
_GROUND_TOF_CM = 30  # a landed Tello reports tof 10 cm; 30 leaves room for a soft floor
_HEIGHT_TOL_CM = 5  # "h unchanged": the Tello reports h in 10 cm steps on some firmware, ours in cm
# A duplicated reply follows its original within tens of ms (the emulator's fault: 50 ms);
# the next command waits out this guard after the previous reply, draining, so a
# duplicate cannot be taken for its answer (found by tests/faults: a duplicated
# takeoff 'ok' completed the following 'land' while the aircraft was at 0.77 m).
_DUPLICATE_GUARD_S = 0.1
# A takeoff/land 'ok' must be matched by telemetry: state received more than this
# after the ok (3 packets at 10 Hz) that still contradicts it marks the ok as stale.
_OK_CONFIRM_S = 0.3
# ... unless telemetry is silent: after this long with no state after the ok, the ok stands.
_OK_TRUST_S = 1.0


# --------------------------------------------------------------------------- errors


class LinkError(UserError, RuntimeError):
    """The link failed (setup, socket, protocol); the message says what and why."""


class NotConnected(LinkError):
    pass


class CommandTimeout(LinkError):
    def __init__(self, command: str, timeout_s: float, attempts: int, detail: str = "") -> None:
        self.command, self.timeout_s, self.attempts = command, timeout_s, attempts
        super().__init__(
            f"no reply to {command!r} within {timeout_s:.1f} s after {attempts} attempt(s)"
            + (f"; {detail}" if detail else "")
        )


class MotionUnverified(CommandTimeout):
    """A motion command's reply was lost and telemetry could not decide; it was NOT re-sent."""


class CommandRefused(LinkError):
    def __init__(self, command: str, reply_text: str) -> None:
        self.command, self.reply_text = command, reply_text
        super().__init__(f"the drone refused {command!r}: {reply_text!r}")


# --------------------------------------------------------------------------- helpers


def resolve_local_ip(local_ip: str, drone_ip: str, *, drone_port: int = 8889) -> str:
    """The local IPv4 address to bind.  ``'auto'``: the kernel's route to ``drone_ip``.

    A UDP ``connect()`` only selects a route and source address; no packet is sent.
    The wildcard ``0.0.0.0`` is refused: it collides with an emulator on the same
    host and accepts datagrams from anywhere (notes §5).
    """
    try:
        ipaddress.IPv4Address(drone_ip)
    except ValueError:
        raise LinkError(f"drone_ip {drone_ip!r} is not an IPv4 literal; expected e.g. '192.168.10.1'") from None
    if local_ip != "auto":
        try:
            addr = ipaddress.IPv4Address(local_ip)
        except ValueError:
            raise LinkError(f"local_ip {local_ip!r} is not an IPv4 literal or 'auto'") from None
        if addr.is_unspecified:
            raise LinkError("local_ip '0.0.0.0' (wildcard) is not allowed; give a specific address or 'auto'")
        return local_ip
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s.connect((drone_ip, drone_port))
        ip = s.getsockname()[0]
    except OSError as e:
        raise LinkError(
            f"local_ip 'auto': no route to the drone at {drone_ip} ({e.strerror or e}); "
            "join the Tello's Wi-Fi or set link.local_ip"
        ) from None
    finally:
        s.close()
    return ip


@dataclass(frozen=True, slots=True)
class CommandRecord:
    """One attempt on the command channel, for the run log."""

    t_sent: float
    text: str
    attempt: int
    outcome: str  # ok | error | value | timeout | state_done | state_not_started | sent (no reply expected)
    reply_text: str | None
    t_done: float


class _MotionVerifier:
    """Decides a motion's outcome from telemetry received after the send."""

    def __init__(self, kind: str, *, t_send: float, before: TelloState | None, done_height_cm: float,
                 settle_s: float, not_started_s: float) -> None:
        self.kind, self.t_send = kind, t_send
        self.done_height_cm, self.settle_s, self.not_started_s = done_height_cm, settle_s, not_started_s
        self.h0 = before.h if before is not None else None
        self.time0 = before.time if before is not None else None
        self._t_stable: float | None = None
        self._h_ref: int | None = None
        self._moved = False
        self._t_first: float | None = None
        self._t_last_seen = -1.0

    def _done_now(self, st: TelloState) -> bool:
        if self.kind == "takeoff":
            return st.h >= self.done_height_cm
        return st.h <= 0 and st.tof <= _GROUND_TOF_CM and st.vgz == 0

    def update(self, sample: StateSample | None) -> str | None:
        if sample is None or sample.t_rx <= self.t_send or sample.t_rx == self._t_last_seen:
            return None
        self._t_last_seen = sample.t_rx
        st, t = sample.state, sample.t_rx
        if self._t_first is None:
            self._t_first = t
        if (self.h0 is not None and abs(st.h - self.h0) > _HEIGHT_TOL_CM) or st.vgz != 0 or (
            self.kind == "takeoff" and self.time0 is not None and st.time != self.time0
        ):
            self._moved = True
        if self._done_now(st):
            if self._t_stable is None or self._h_ref is None or abs(st.h - self._h_ref) > _HEIGHT_TOL_CM:
                self._t_stable, self._h_ref = t, st.h
            elif t - self._t_stable >= self.settle_s and (self._moved or self.kind == "land"):
                return "done"
        else:
            self._t_stable = None
        if not self._moved and self.h0 is not None and t - self.t_send >= self.not_started_s:
            return "not_started"
        return None


# --------------------------------------------------------------------------- the link


class TelloLink:
    """See the module docstring for the contract."""

    def __init__(
        self,
        *,
        drone_ip: str,
        local_ip: str = "auto",
        command_port: int = 8889,
        local_command_port: int = 0,
        state_port: int = 8890,
        video_port: int = 11111,
        command_timeout_s: float = 7.0,
        read_timeout_s: float = 1.0,
        takeoff_timeout_s: float = 20.0,
        idempotent_retries: int = 3,
        rc_rate_hz: float = 10.0,
        rc_ttl_s: float = 0.3,
        first_state_timeout_s: float = 3.0,
        video_watchdog_s: float = 2.0,
        video_idle_close_s: float = 0.02,
        video_receiver: str = "thread",
        rc_sender: str = "process",
        takeoff_done_height_cm: float = 20.0,
        motion_settle_s: float = 1.0,
        motion_not_started_s: float = 3.0,
        rehandshake_after_s: float = 2.0,
        rc_heartbeat_timeout_s: float = 1.0,
        connect_attempts: int = 8,
        clock: Clock = SYSTEM_CLOCK,
    ) -> None:
        if idempotent_retries < 1:
            raise ValueError(f"TelloLink: idempotent_retries must be >= 1, got {idempotent_retries}")
        if connect_attempts < 1:
            raise ValueError(f"TelloLink: connect_attempts must be >= 1, got {connect_attempts}")
        self.connect_attempts = connect_attempts
        self.drone_ip = drone_ip
        self.local_ip_setting = local_ip
        self.local_ip: str | None = None
        self.command_port = command_port
        self.local_command_port = local_command_port
        self.state_port = state_port
        self.video_port = video_port
        self.command_timeout_s = command_timeout_s
        self.read_timeout_s = read_timeout_s
        self.takeoff_timeout_s = takeoff_timeout_s
        self.idempotent_retries = idempotent_retries
        self.first_state_timeout_s = first_state_timeout_s
        self.video_watchdog_s = video_watchdog_s
        self.video_idle_close_s = video_idle_close_s
        if video_receiver not in ("process", "thread"):
            raise ValueError(f"video_receiver {video_receiver!r}: expected 'process' or 'thread'")
        self.video_receiver = video_receiver
        if rc_sender not in ("process", "thread"):
            raise ValueError(f"rc_sender {rc_sender!r}: expected 'process' or 'thread'")
        self.rc_sender = rc_sender
        self.takeoff_done_height_cm = takeoff_done_height_cm
        self.motion_settle_s = motion_settle_s
        self.motion_not_started_s = motion_not_started_s
        self.rehandshake_after_s = rehandshake_after_s
        self._clock = clock
        self._cmd_lock = threading.Lock()
        self._sock: socket.socket | None = None
        self.state: StateListener | None = None
        self.video: Any = None  # VideoReceiver or ProcessVideoReceiver (same interface)
        self.rc: Any  # RcSender or ProcessRcSender (same interface)
        if rc_sender == "process" and is_real_time(clock):
            from igate.drone.rc_process import ProcessRcSender  # noqa: PLC0415

            self.rc = ProcessRcSender(lambda: self._sock, (drone_ip, command_port), clock=clock,
                                      rate_hz=rc_rate_hz, ttl_s=rc_ttl_s,
                                      heartbeat_timeout_s=rc_heartbeat_timeout_s)
        else:
            self.rc = RcSender(self._transmit_rc, clock=clock, rate_hz=rc_rate_hz, ttl_s=rc_ttl_s,
                               heartbeat_timeout_s=rc_heartbeat_timeout_s)
        self._streaming = False
        self._connected = False
        self._closed = False
        self._supervisor: threading.Thread | None = None
        self._stop = threading.Event()
        self._rehandshake_requested = threading.Event()
        self._t_last_rehandshake = -1e9
        self._t_last_reply = -1e9
        self.commands: collections.deque[CommandRecord] = collections.deque(maxlen=100_000)
        # The last takeoff/land/emergency sent and when: a landing at shutdown looks for the
        # ground first only when no takeoff can be in progress (igate.drone.landing).
        self.last_motion: tuple[str, float] | None = None
        # Taps set before connect()/streamon() (igate fly): every telemetry sample, and every
        # video access unit (``VideoReceiver.on_access_unit``), from the receive threads.
        self.state_tap: Callable[[StateSample], None] | None = None
        self.video_tap: Callable[..., None] | None = None
        # Every CommandRecord as it is made (igate fly's commands table), from the calling thread.
        self.command_tap: Callable[[CommandRecord], None] | None = None
        # counters
        self.link_rehandshakes = 0
        self.stale_replies = 0
        self.malformed_replies = 0
        self.foreign_replies = 0
        self.command_retries = 0
        self.motion_resends = 0
        self.lost_motion_replies = 0
        self.completed_by_evidence = 0

    @classmethod
    def from_config(cls, cfg: Config, *, clock: Clock = SYSTEM_CLOCK, **overrides: Any) -> "TelloLink":
        """Build from the top-level ``Config`` (link section + control.rc_rate_hz)."""
        lc = cfg.link
        kw: dict[str, Any] = dict(
            drone_ip=lc.drone_ip, local_ip=lc.local_ip, command_port=lc.command_port,
            local_command_port=lc.local_command_port, state_port=lc.state_port,
            video_port=lc.video_port, command_timeout_s=lc.command_timeout_s,
            read_timeout_s=lc.read_timeout_s, takeoff_timeout_s=lc.takeoff_timeout_s,
            idempotent_retries=lc.idempotent_retries, rc_rate_hz=cfg.control.rc_rate_hz,
            rc_ttl_s=lc.rc_ttl_s, first_state_timeout_s=lc.first_state_timeout_s,
            video_watchdog_s=lc.video_watchdog_s, video_idle_close_s=lc.video_idle_close_s,
            video_receiver=lc.video_receiver, rc_sender=lc.rc_sender,
            takeoff_done_height_cm=lc.takeoff_done_height_cm, motion_settle_s=lc.motion_settle_s,
            motion_not_started_s=lc.motion_not_started_s, rehandshake_after_s=lc.rehandshake_after_s,
            rc_heartbeat_timeout_s=lc.rc_heartbeat_timeout_s, connect_attempts=lc.connect_attempts,
        )
        kw.update(overrides)
        return cls(clock=clock, **kw)

    # ------------------------------------------------------------------ lifecycle

    def __enter__(self) -> "TelloLink":
        self.connect()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def connected(self) -> bool:
        return self._connected

    def connect(self) -> None:
        """Bind, enter SDK mode (``command``), wait for the first state packet, start RC."""
        if self._closed:
            raise LinkError("this TelloLink was closed; create a new one")
        if self._connected:
            return
        try:
            self.local_ip = resolve_local_ip(self.local_ip_setting, self.drone_ip, drone_port=self.command_port)
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            try:
                s.bind((self.local_ip, self.local_command_port))
            except OSError as e:
                s.close()
                raise LinkError(
                    f"cannot bind the command socket {self.local_ip}:{self.local_command_port}: {e.strerror or e}"
                ) from None
            self._sock = s
            self.state = StateListener(local_ip=self.local_ip, port=self.state_port, clock=self._clock,
                                       source_ip=self.drone_ip)
            self.state.on_sample = self.state_tap
            try:
                self.state.start()
            except Exception as e:
                raise LinkError(str(e)) from None
            t0 = self._clock.now()
            self.state.latch()  # the first state packet after 'command' fixes the stream's source port
            state = self.state
            self._with_evidence("command", lambda: (state.latest() is not None and state.latest().t_rx > t0)
                                and Reply("ok", "ok (reply lost; SDK mode per telemetry)"), what="telemetry")
            if self.state.wait_for(lambda st: True, after_s=t0 - 1e-9, timeout_s=self.first_state_timeout_s) is None:
                raise LinkError(
                    f"no telemetry on {self.local_ip}:{self.state_port} within {self.first_state_timeout_s:.1f} s "
                    f"of 'command' (is a firewall dropping UDP {self.state_port}?)"
                )
            self._connected = True
            try:
                self.rc.start()
            except (RuntimeError, OSError) as e:  # the sender process could not start
                raise LinkError(f"cannot start the RC sender: {e}") from None
            self._stop.clear()
            self._supervisor = threading.Thread(target=self._supervise, name="igate-link-supervisor", daemon=True)
            self._supervisor.start()
        except BaseException:
            self._teardown()
            raise
        log.info("link: connected to %s from %s", self.drone_ip, self.local_ip)

    def close(self) -> None:
        """Hover (one ``rc 0 0 0 0``), stop threads (bounded joins), close sockets.  Idempotent."""
        if self._closed:
            return
        self._closed = True
        # Zero the setpoint first: the sender keeps its 10 Hz grid until _teardown stops
        # it (the supervisor join may take up to 1 s), and must send only zeros meanwhile.
        self.rc.hover()
        if self._connected and self._sock is not None:
            try:
                self._sock.sendto(b"rc 0 0 0 0", (self.drone_ip, self.command_port))
            except OSError:
                pass
        self._teardown()

    def _teardown(self) -> None:
        self._connected = False
        self._stop.set()
        self._rehandshake_requested.set()
        if self._supervisor is not None:
            self._supervisor.join(timeout=1.0)
            self._supervisor = None
        self.rc.stop()
        if self.video is not None:
            self.video.stop()
        if self.state is not None:
            self.state.stop()
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    # ------------------------------------------------------------------ low level

    def _record(self, rec: CommandRecord) -> None:
        self.commands.append(rec)
        tap = self.command_tap
        if tap is not None:
            try:
                tap(rec)
            except Exception:  # a logging callback must never break the command channel
                log.exception("link: command_tap failed")

    def _require_sock(self) -> socket.socket:
        if self._sock is None:
            raise NotConnected("the link is not connected; call connect() first")
        return self._sock

    def _transmit_rc(self, text: str) -> None:
        s = self._sock
        if s is not None:
            s.sendto(text.encode("ascii"), (self.drone_ip, self.command_port))

    def _drain(self, sock: socket.socket, *, for_s: float = 0.0) -> None:
        """Discard what is queued; with ``for_s`` > 0 also what arrives within ``for_s``."""
        end = self._clock.now() + for_s
        sock.setblocking(False)
        try:
            while True:
                try:
                    wait = end - self._clock.now()
                    if wait > 0:
                        sock.settimeout(real_seconds(self._clock, wait))
                    else:
                        sock.setblocking(False)
                    data, addr = sock.recvfrom(2048)
                except (BlockingIOError, InterruptedError, socket.timeout):
                    break
                if addr != (self.drone_ip, self.command_port):
                    self.foreign_replies += 1
                    continue
                self.stale_replies += 1
                log.info("link: drained a stale reply %r", data[:60])
        finally:
            sock.setblocking(True)

    @staticmethod
    def _fits(name: str, reply: Reply) -> bool:
        if reply.kind == "error":
            return True
        if reply.kind == "forced_stop":
            return False  # arrives out of sequence after 'stop'; never a command's own answer
        return reply.kind == ("value" if is_read(name) else "ok")

    def _exchange(self, name: str, text: str, timeout_s: float, attempt: int,
                  verifier: _MotionVerifier | None = None) -> tuple[Reply | None, str | None]:
        """Drain, send once, wait for a fitting reply (or a telemetry verdict).  Caller holds the lock."""
        sock = self._require_sock()
        self._drain(sock, for_s=self._t_last_reply + _DUPLICATE_GUARD_S - self._clock.now())
        t_sent = self._clock.now()
        if verifier is not None:
            verifier.t_send = t_sent
        try:
            sock.sendto(text.encode("ascii"), (self.drone_ip, self.command_port))
        except OSError as e:
            raise LinkError(f"cannot send {text!r} to {self.drone_ip}:{self.command_port}: {e.strerror or e}") from None
        deadline = t_sent + timeout_s
        pending_ok: tuple[Reply, float] | None = None  # a takeoff/land 'ok' awaiting telemetry
        while True:
            now = self._clock.now()
            remaining = deadline - now
            if pending_ok is not None:
                ok_reply, t_ok = pending_ok
                sample = self.state.latest() if self.state is not None else None
                fresh = sample is not None and sample.t_rx > t_ok
                if fresh and verifier is not None and verifier._done_now(sample.state):  # type: ignore[union-attr]
                    self._t_last_reply = now
                    self._record(CommandRecord(t_sent, text, attempt, "ok", ok_reply.text, now))
                    return ok_reply, None
                if fresh and sample.t_rx > t_ok + _OK_CONFIRM_S:  # type: ignore[union-attr]
                    self.stale_replies += 1
                    log.warning("link: %r to %r contradicted by telemetry (h=%d cm); skipped as stale",
                                ok_reply.text, text, sample.state.h)  # type: ignore[union-attr]
                    pending_ok = None
                elif not fresh and (now - t_ok > _OK_TRUST_S or remaining <= 0):
                    self._t_last_reply = now
                    self._record(CommandRecord(t_sent, text, attempt, "ok", ok_reply.text, now))
                    return ok_reply, None
            if verifier is not None and self.state is not None:
                verdict = verifier.update(self.state.latest())
                if verdict is not None:
                    self._record(CommandRecord(t_sent, text, attempt, "state_" + verdict, None, now))
                    return None, verdict
            if remaining <= 0:
                self._record(CommandRecord(t_sent, text, attempt, "timeout", None, now))
                return None, None
            sock.settimeout(real_seconds(self._clock, min(remaining, _POLL_S) if verifier is not None else remaining))
            try:
                data, addr = sock.recvfrom(2048)
            except socket.timeout:
                continue
            except OSError as e:
                if self._sock is None:
                    raise NotConnected("the link was closed while waiting for a reply") from None
                raise LinkError(f"command socket error while waiting for {text!r}: {e.strerror or e}") from None
            if addr != (self.drone_ip, self.command_port):
                self.foreign_replies += 1
                continue
            try:
                reply = parse_reply(data)
            except ProtocolError as e:
                self.malformed_replies += 1
                log.warning("link: malformed reply ignored: %s", e)
                continue
            if not self._fits(name, reply):
                self.stale_replies += 1
                log.info("link: reply %r does not fit %r; skipped as stale", reply.text, text)
                continue
            if verifier is not None and reply.ok and pending_ok is None:
                pending_ok = (reply, self._clock.now())  # confirmed (or refuted) by telemetry above
                continue
            if verifier is not None and reply.ok:
                continue  # a second ok while one awaits telemetry: a duplicate
            self._t_last_reply = self._clock.now()
            self._record(CommandRecord(t_sent, text, attempt, reply.kind, reply.text, self._clock.now()))
            return reply, None

    # ------------------------------------------------------------------ commands

    def send_command(self, name: str, *args: Any, timeout_s: float | None = None) -> Reply:
        """Send one SDK command under the link's policies and return its reply.

        Raises :class:`CommandRefused` on an error reply, :class:`CommandTimeout`
        when an idempotent command exhausted its attempts or a one-shot command's
        reply was lost, :class:`MotionUnverified` for a motion whose reply was lost
        and whose outcome telemetry could not decide, ``ProtocolError`` for a
        malformed command.  ``rc``/``emergency`` have their own methods.
        """
        text = format_command(name, *args)
        if not expects_reply(name):
            raise LinkError(f"{name!r} has no reply; use link.rc / link.emergency()")
        if name in ("takeoff", "land"):
            return self._takeoff_or_land(name, timeout_s)
        idem = is_idempotent(name)
        motion = is_motion(name)
        attempts = self.idempotent_retries if idem else 1
        if timeout_s is None:
            timeout_s = self.read_timeout_s if idem else self.command_timeout_s
        with self._cmd_lock:
            if motion:
                self.rc.pause()
            try:
                for attempt in range(1, attempts + 1):
                    reply, _ = self._exchange(name, text, timeout_s, attempt)
                    if reply is not None:
                        if reply.is_error:
                            raise CommandRefused(text, reply.text)
                        return reply
                    if attempt < attempts:
                        self.command_retries += 1
                        log.info("link: no reply to %r in %.1f s; retrying (idempotent)", text, timeout_s)
            finally:
                if motion:
                    self.rc.hover()
                    self.rc.resume()
        if motion:
            self.lost_motion_replies += 1
            raise MotionUnverified(text, timeout_s, 1, "outcome unknown; NOT re-sent (motion commands never are)")
        raise CommandTimeout(text, timeout_s, attempts)

    def _takeoff_or_land(self, name: str, timeout_s: float | None) -> Reply:
        timeout_s = self.takeoff_timeout_s if timeout_s is None else timeout_s
        max_attempts = self.idempotent_retries  # re-sends only after proof of non-execution
        with self._cmd_lock:
            self.rc.pause()
            try:
                for attempt in range(1, max_attempts + 1):
                    self.last_motion = (name, self._clock.now())
                    before = self.state.latest() if self.state is not None else None
                    if before is not None and self.state is not None and self.state.age_s() > 1.0:
                        before = None  # stale telemetry cannot prove anything
                    verifier = _MotionVerifier(
                        name, t_send=self._clock.now(), before=before.state if before else None,
                        done_height_cm=self.takeoff_done_height_cm, settle_s=self.motion_settle_s,
                        not_started_s=self.motion_not_started_s,
                    )
                    reply, verdict = self._exchange(name, name, timeout_s, attempt, verifier)
                    if reply is not None:
                        if reply.is_error:
                            raise CommandRefused(name, reply.text)
                        return reply
                    if verdict == "done":
                        self.lost_motion_replies += 1
                        log.warning("link: %s reply lost; completed per telemetry", name)
                        return Reply("ok", f"{name} done (reply lost; verified by telemetry)")
                    if verdict == "not_started" and attempt < max_attempts:
                        self.motion_resends += 1
                        log.warning("link: %s not executed per telemetry (%.1f s without movement); re-sending",
                                    name, self.motion_not_started_s)
                        continue
                    self.lost_motion_replies += 1
                    raise MotionUnverified(name, timeout_s, attempt,
                                           "telemetry could not confirm completion; NOT re-sent")
                raise MotionUnverified(name, timeout_s, max_attempts, "never started per telemetry")
            finally:
                self.rc.hover()
                self.rc.resume()

    # convenience wrappers

    def takeoff(self) -> None:
        self.send_command("takeoff")

    def land(self) -> None:
        self.send_command("land")

    def battery_pct(self) -> int:
        """``battery?``; a lost reply is answered by fresh telemetry's ``bat`` (see the module docstring)."""
        def from_state() -> Reply | None:
            st = self.state
            if st is None or st.latest() is None or st.age_s() > 1.0:  # 10 packets at 10 Hz
                return None
            bat = st.latest().state.bat  # type: ignore[union-attr]
            return Reply("value", str(bat), value=float(bat))

        return self._with_evidence("battery?", from_state, what="telemetry").int_value()

    def _with_evidence(self, name: str, evidence: Callable[[], Reply | None | bool], *, what: str) -> Reply:
        """An idempotent set-up command: up to ``connect_attempts`` attempts, completed early by
        ``evidence()`` (a Reply) once an attempt's reply was lost."""
        text = format_command(name)
        with self._cmd_lock:
            for attempt in range(1, self.connect_attempts + 1):
                reply, _ = self._exchange(name, text, self.read_timeout_s, attempt)
                if reply is not None:
                    if reply.is_error:
                        raise CommandRefused(text, reply.text)
                    return reply
                got = evidence()
                if isinstance(got, Reply):
                    self.completed_by_evidence += 1
                    log.warning("link: no reply to %r (attempt %d); completed by %s: %s", text, attempt, what, got.text)
                    return got
                if attempt < self.connect_attempts:
                    self.command_retries += 1
                    log.info("link: no reply to %r in %.1f s; retrying (idempotent)", text, self.read_timeout_s)
        raise CommandTimeout(text, self.read_timeout_s, self.connect_attempts, f"and no {what} to complete it")

    def query(self, name: str) -> Reply:
        if not is_read(name):
            raise LinkError(f"{name!r} is not a read query (names end in '?')")
        return self.send_command(name)

    def emergency(self) -> None:
        """Motors off NOW.  Never waits for a reply or a lock: two datagrams, then return."""
        self.rc.pause()
        self.rc.hover()
        s = self._sock
        if s is None:
            raise NotConnected("emergency: the link is not connected")
        t = self._clock.now()
        self.last_motion = ("emergency", t)
        for _ in range(2):  # sent twice: one lost datagram must not keep the motors on
            try:
                s.sendto(b"emergency", (self.drone_ip, self.command_port))
            except OSError as e:
                log.error("link: emergency send failed: %s", e)
        self._record(CommandRecord(t, "emergency", 1, "sent", None, self._clock.now()))

    def heartbeat(self) -> None:
        """The pipeline is alive: keep the RC keep-alive going (setpoints count too; see rc.py)."""
        self.rc.heartbeat()

    def set_rc(self, *, roll: int, pitch: int, throttle: int, yaw: int, t_setpoint: float) -> None:
        """Hand a setpoint to the RC sender (transmitted at the next 10 Hz tick)."""
        self.rc.set_setpoint(roll=roll, pitch=pitch, throttle=throttle, yaw=yaw, t_setpoint=t_setpoint)

    # ------------------------------------------------------------------ video

    def streamon(self) -> None:
        """Bind the video port, start the receiver, then send ``streamon``."""
        if not self._connected:
            raise NotConnected("streamon: the link is not connected")
        if self.video is None:
            # A ManualClock cannot be shared with a child process: tests on one get the thread.
            cls: Any = VideoReceiver
            if self.video_receiver == "process" and is_real_time(self._clock):
                from igate.drone.video_process import ProcessVideoReceiver as cls
            self.video = cls(
                local_ip=self.local_ip or "127.0.0.1", port=self.video_port, clock=self._clock,
                source_ip=self.drone_ip, watchdog_s=self.video_watchdog_s,
                idle_close_s=self.video_idle_close_s, on_stall=self.request_rehandshake,
            )
            self.video.on_access_unit = self.video_tap
        try:
            self.video.start()
        except Exception as e:
            raise LinkError(str(e)) from None
        video = self.video
        d0 = video.stats().datagrams
        self._with_evidence("streamon", lambda: video.stats().datagrams > d0
                            and Reply("ok", "ok (reply lost; video datagrams arriving)"), what="video")
        self._streaming = True

    def streamoff(self) -> None:
        self._streaming = False
        try:
            self.send_command("streamoff")
        finally:
            if self.video is not None:
                self.video.stop()

    def get_frame(self, *, newer_than_seq: int | None = None, timeout_s: float = 0.0) -> FrameRead | None:
        """The newest decoded frame (and its age); None if none (newer) within ``timeout_s``."""
        if self.video is None:
            return None
        return self.video.buffer.get(newer_than_seq=newer_than_seq, timeout_s=timeout_s)

    # ------------------------------------------------------------------ supervision

    @property
    def video_reconnects(self) -> int:
        return 0 if self.video is None else self.video.video_reconnects

    def request_rehandshake(self) -> None:
        self._rehandshake_requested.set()

    def rehandshake(self, *, blocking: bool = False) -> bool:
        """Re-send ``command`` (+ ``streamon`` when streaming), one attempt each.

        Returns False without sending when a command is in flight (``blocking=False``):
        the supervisor must never delay a pilot's ``land`` by more than one
        ``read_timeout_s`` per name.
        """
        if not self._cmd_lock.acquire(blocking=blocking):
            return False
        try:
            if self._sock is None:
                return False
            self.link_rehandshakes += 1
            self._t_last_rehandshake = self._clock.now()
            log.warning("link: re-handshake #%d (command%s)", self.link_rehandshakes,
                        " + streamon" if self._streaming else "")
            if self.state is not None and self.state.age_s() > self.rehandshake_after_s:
                self.state.latch()  # telemetry silent: the Tello may send from a new port now
            for name in ("command", "streamon") if self._streaming else ("command",):
                reply, _ = self._exchange(name, name, self.read_timeout_s, 1)
                if reply is None or not reply.ok:
                    log.warning("link: re-handshake %r: %s", name, "no reply" if reply is None else reply.text)
        except LinkError as e:
            log.warning("link: re-handshake failed: %s", e)
        finally:
            self._cmd_lock.release()
        return True

    def _supervise(self) -> None:
        while not self._stop.is_set():
            requested = self._rehandshake_requested.wait(0.25)
            if self._stop.is_set():
                break
            now = self._clock.now()
            silent = self.state is not None and self.state.age_s(now) > self.rehandshake_after_s
            # At most one re-handshake per rehandshake_after_s: a dead radio must not flood.
            if (requested or silent) and now - self._t_last_rehandshake >= self.rehandshake_after_s:
                if self.rehandshake():
                    self._rehandshake_requested.clear()
            elif requested and now - self._t_last_rehandshake < self.rehandshake_after_s:
                self._rehandshake_requested.clear()

    def counters(self) -> dict[str, int]:
        out = dict(
            link_rehandshakes=self.link_rehandshakes, video_reconnects=self.video_reconnects,
            stale_replies=self.stale_replies, malformed_replies=self.malformed_replies,
            foreign_replies=self.foreign_replies, command_retries=self.command_retries,
            motion_resends=self.motion_resends, lost_motion_replies=self.lost_motion_replies,
            completed_by_evidence=self.completed_by_evidence,
            rc_sends=self.rc.sends, rc_ttl_zeroed=self.rc.ttl_zeroed,
            rc_heartbeat_trips=self.rc.heartbeat_trips,
        )
        if self.state is not None:
            out.update(state_packets=self.state.packets, state_parse_errors=self.state.parse_errors,
                       state_wrong_port=self.state.wrong_port_packets, state_relatches=self.state.relatches)
        if self.video is not None:
            st = self.video.stats()
            out.update(video_frames=st.frames_decoded, video_frames_dropped=st.frames_dropped,
                       video_decode_errors=st.decode_errors, video_wrong_port=st.wrong_port_datagrams,
                       video_relatches=st.relatches)
        return out
