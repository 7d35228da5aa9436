"""The telemetry listener: the latest ``TelloState`` with its receive time.

Contract: ``process(data, now)`` parses one datagram; a malformed packet is
counted (``parse_errors``) and logged (first few at WARNING, then DEBUG), never
raised.  Datagrams from any address other than ``source_ip`` are counted as
``foreign_packets`` and ignored.

**Source-port latch** (issue 18 item 4): the protocol fixes only the host's ports,
not the Tello's source port, so filtering by IP alone accepted a spoofed ``bat:10``
from the Tello's address but another port (logged as telemetry, it forced a
failsafe landing).  The listener starts *armed*: the first well-formed packet from
``source_ip`` latches its source port (the link arms it just before ``command``);
from then on packets from any other port are dropped and counted
(``wrong_port_packets``).  ``latch()`` re-arms it (the link's re-handshake after
telemetry went silent): a packet from the old port cancels the re-arm, one from a
new port latches that port (``relatches``).  Left over: a spoofer who sends before
the Tello's first packet after ``command`` (or during a silent re-handshake) wins
the latch.  ``latest()`` returns (state, t_rx) or None,
``age_s(now)`` the staleness (inf before the first packet).  ``wait_for`` blocks
until a predicate on a state *received after* a given time holds.
"""

from __future__ import annotations

import logging
import math
import socket
import threading
from dataclasses import dataclass
from typing import Callable

from igate.threads import join_bounded
from igate.clock import SYSTEM_CLOCK, Clock
from igate.drone.protocol import ProtocolError, TelloState, parse_state

log = logging.getLogger(__name__)
_LOUD_ERRORS = 5  # log the first few malformed packets loudly, the rest at DEBUG


class StateError(RuntimeError):
    """The state listener could not be set up (e.g. the port cannot be bound)."""


@dataclass(frozen=True, slots=True)
class StateSample:
    state: TelloState
    t_rx: float


class StateListener:
    def __init__(self, *, local_ip: str, port: int, clock: Clock = SYSTEM_CLOCK,
                 source_ip: str | None = None) -> None:
        self.local_ip = local_ip
        self.port = port
        self.source_ip = source_ip
        self._clock = clock
        self._cond = threading.Condition()
        self._latest: StateSample | None = None
        self.packets = 0
        self.parse_errors = 0
        self.foreign_packets = 0
        self.wrong_port_packets = 0
        self.relatches = 0
        self.source_port: int | None = None  # latched by the first good packet (see the module docstring)
        self._latch_armed = True
        self._sock: socket.socket | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        # Called with every good sample from the receive path (the listener's thread), after
        # it is stored: the run log writes one telemetry row per packet this way, where
        # polling latest() would miss a packet whenever two arrive between two polls.
        self.on_sample: Callable[[StateSample], None] | None = None

    # ---- logic

    def latch(self) -> None:
        """Re-arm the source-port latch: the next good packet from ``source_ip`` sets the port."""
        with self._cond:
            self._latch_armed = True

    def process(self, data: bytes, now: float, *, source_ip: str | None = None,
                source_port: int | None = None) -> StateSample | None:
        if self.source_ip is not None and source_ip is not None and source_ip != self.source_ip:
            self.foreign_packets += 1
            return None
        if source_port is not None and not self._latch_armed and source_port != self.source_port:
            self.wrong_port_packets += 1
            level = logging.WARNING if self.wrong_port_packets <= _LOUD_ERRORS else logging.DEBUG
            log.log(level, "state: packet #%d from port %d dropped (the stream is latched to port %s)",
                    self.wrong_port_packets, source_port, self.source_port)
            return None
        try:
            st = parse_state(data)
        except ProtocolError as e:
            self.parse_errors += 1
            level = logging.WARNING if self.parse_errors <= _LOUD_ERRORS else logging.DEBUG
            log.log(level, "state: malformed packet #%d ignored: %s", self.parse_errors, e)
            return None
        sample = StateSample(st, now)
        if source_port is not None and self._latch_armed:
            with self._cond:
                if self.source_port is not None and source_port != self.source_port:
                    self.relatches += 1
                    log.warning("state: stream re-latched from port %d to %d", self.source_port, source_port)
                self.source_port, self._latch_armed = source_port, False
        with self._cond:
            self._latest = sample
            self.packets += 1
            self._cond.notify_all()
        cb = self.on_sample
        if cb is not None:
            try:
                cb(sample)
            except Exception:  # a logging callback must never kill telemetry
                log.exception("state: on_sample callback failed")
        return sample

    def latest(self) -> StateSample | None:
        with self._cond:
            return self._latest

    def age_s(self, now: float | None = None) -> float:
        """Seconds since the last good packet (inf if none yet)."""
        s = self.latest()
        if s is None:
            return math.inf
        return (self._clock.now() if now is None else now) - s.t_rx

    def wait_for(self, predicate: Callable[[TelloState], bool], *, after_s: float,
                 timeout_s: float) -> StateSample | None:
        """The first sample received after ``after_s`` satisfying ``predicate``.

        Waits up to ``timeout_s`` of real time (Condition wait); None on timeout.
        """

        def ok() -> bool:
            s = self._latest
            return s is not None and s.t_rx > after_s and predicate(s.state)

        with self._cond:
            if self._cond.wait_for(ok, timeout=timeout_s):
                return self._latest
            return None

    # ---- socket and thread

    def start(self) -> None:
        if self._sock is None:
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            try:
                s.bind((self.local_ip, self.port))
            except OSError as e:
                s.close()
                raise StateError(
                    f"cannot bind the state port {self.local_ip}:{self.port}: {e.strerror or e}"
                ) from None
            s.settimeout(0.1)  # bounds stop() latency
            self._sock = s
        if self._thread is None:
            self._stop.clear()
            self._thread = threading.Thread(target=self._run, name="igate-state-rx", daemon=True)
            self._thread.start()

    def _run(self) -> None:
        sock = self._sock
        assert sock is not None
        while not self._stop.is_set():
            try:
                data, addr = sock.recvfrom(4096)
            except socket.timeout:
                continue
            except OSError:
                if self._stop.is_set():
                    break
                log.exception("state: socket error")
                self._stop.wait(0.05)
                continue
            try:
                self.process(data, self._clock.now(), source_ip=addr[0], source_port=addr[1])
            except Exception:
                log.exception("state: unexpected error")

    def stop(self, *, join_timeout_s: float = 1.0) -> None:
        self._stop.set()
        join_bounded(self._thread, timeout_s=join_timeout_s, what="state: listener thread")
        self._thread = None
        if self._sock is not None:
            self._sock.close()
            self._sock = None
