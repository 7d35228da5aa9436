"""The RC sender: the latest setpoint on the wire at a fixed rate, with a TTL.

Contract
--------
* ``tick(now)`` is the whole per-send decision; the sender's thread calls it on a
  deadline grid (``DeadlinePacer``) and tests call it (or ``run_until``) on a
  ``ManualClock``.  Each tick transmits exactly one ``rc a b c d`` datagram unless
  the sender is paused (while a blocking motion command runs, or after emergency).
* **TTL.**  Every setpoint carries ``t_setpoint``, the time its inputs were
  computed.  Once ``now - t_setpoint > ttl_s`` (default 0.3 s = 3 periods at
  10 Hz) the sender transmits zeros: a stalled pipeline can never keep an old
  command flying.  A setpoint stamped in the future (more than 10 ms: a clock bug)
  is treated as expired too.
* **Keep-alive.**  The Tello auto-lands 15 s after the last command; 10 Hz rc
  (zeros included) keeps it flying, so the link needs no separate keep-alive.
* **Transmit suppression** (hover lock) sits at the transmit boundary only: while
  suppressed the datagram carries zeros but the record still holds the commanded
  values, so logs show what the controller asked for.
* **Heartbeat** (issue 18 item 2).  Zeros keep a Tello hovering for as long as
  they arrive, so a hung host (main process SIGSTOPped, deadlocked, swapping) whose
  sender still runs would keep it in the air forever.  Every ``set_setpoint`` /
  ``hover`` / ``heartbeat`` call is a heartbeat from the pipeline (the control loop
  sets a setpoint on every decision, >= 10 Hz).  Once the last one is older than
  ``heartbeat_timeout_s`` the sender **stops transmitting** (it does not send
  ``land``), so the Tello's own auto-land 15 s after the last command takes over,
  exactly as for a SIGKILLed host.  Why silence and not ``land``: (a) a ``land``
  sent by the sender could be neither verified nor logged by a host that is hung
  (the link's rule: a motion is never sent blind), and a later ``rc`` from a
  recovering host would cut that landing short on a real Tello; (b) a silence
  shorter than 15 s is invisible to the Tello, so a host that recovers (a 2 s swap
  storm) resumes control with nothing lost, where a ``land`` would end the flight;
  (c) one mechanism for "the host stopped", already verified for the dead host.
  Sending resumes at the next heartbeat.  The rule is armed by the first heartbeat
  after ``start()``: until the pipeline has produced a setpoint (connect, enrolment,
  all on the ground) zeros go out as before, and every airborne phase is covered
  because ``takeoff`` ends with the link's own ``hover()``.  Each silence is counted
  (``heartbeat_trips``) and reported through ``on_heartbeat(silent, t)``.
* **Records.**  Per send: t_sent, the values sent, the values commanded, the
  setpoint's t_setpoint, whether the TTL zeroed it, whether it was suppressed, and
  how late the send was against its deadline.

Pacing is deadline-based: deadlines sit on a fixed grid ``t0 + k·period``, so
there is no drift; a slow tick borrows from the next one (which then fires at
once), and after a stall longer than a period the missed ticks are skipped, not
burst.  GIL note: CPython's default switch interval is 5 ms, i.e. a woken sender
thread may wait up to 5 ms for a decoding or inference thread to yield the GIL — 5 %
of the 100 ms period and, thanks to the grid, never cumulative, but enough to miss a
5 ms p99 jitter target with the full pipeline running (bench/e2e.py: p99 4.5-5.8 ms,
single sends 20 ms late).  So the link runs this same decision in a child process by
default (``link.rc_sender = "process"``, :mod:`igate.drone.rc_process`; p99 3.0 ms in
the same bench); this class is the thread variant, the ManualClock path and the
decision both share.  ``gil_switch_interval_s`` on ``start()`` tightens the thread's
wait instead (process-global, costs the perception threads throughput).
"""

from __future__ import annotations

import collections
import logging
import sys
import threading
from dataclasses import dataclass
from typing import Callable

from igate.vocab import RcRangeError, check_rc_axis

from igate.threads import join_bounded
from igate.clock import SYSTEM_CLOCK, Clock, is_real_time, real_seconds
from igate.drone.protocol import format_command

log = logging.getLogger(__name__)

RcValues = tuple[int, int, int, int]  # (roll, pitch, throttle, yaw), each -100..100
ZERO_RC: RcValues = (0, 0, 0, 0)
_FUTURE_TOLERANCE_S = 0.01  # setpoints stamped by another thread a hair after our now()


#: The one error type of an RC axis (igate.vocab.RcRangeError).
RcError = RcRangeError


def _check_axis(name: str, v: object) -> int:
    return check_rc_axis(name, v, where="rc ")


@dataclass(frozen=True, slots=True)
class RcSetpoint:
    """One commanded RC vector and the time its inputs were computed."""

    roll: int
    pitch: int
    throttle: int
    yaw: int
    t_setpoint: float

    def __post_init__(self) -> None:
        for name in ("roll", "pitch", "throttle", "yaw"):
            _check_axis(name, getattr(self, name))

    @property
    def values(self) -> RcValues:
        return (self.roll, self.pitch, self.throttle, self.yaw)


@dataclass(frozen=True, slots=True)
class RcSendRecord:
    t_sent: float
    sent: RcValues  # what went on the wire
    commanded: RcValues  # the setpoint's values (unchanged by TTL or suppression)
    t_setpoint: float | None  # None: no setpoint was ever given
    ttl_zeroed: bool
    suppressed: bool
    late_s: float  # t_sent - its deadline (0 for a direct tick())


class DeadlinePacer:
    """Deadlines on a fixed grid ``start_s + k·period_s`` (no drift, no bursts)."""

    def __init__(self, period_s: float, *, start_s: float) -> None:
        if period_s <= 0:
            raise ValueError(f"DeadlinePacer: period_s must be > 0, got {period_s}")
        self.period_s = period_s
        self.start_s = start_s
        self._k = 0  # deadline = start_s + k * period_s (computed, never accumulated: no float drift)
        self.skipped = 0  # grid slots skipped after stalls longer than a period

    @property
    def deadline_s(self) -> float:
        return self.start_s + self._k * self.period_s

    def due(self, now: float) -> bool:
        return now >= self.deadline_s

    def wait_s(self, now: float) -> float:
        return max(0.0, self.deadline_s - now)

    def advance(self, now: float) -> None:
        """Call after the tick of the current deadline; ``now`` = when it finished."""
        self._k += 1
        if self.deadline_s < now:
            # More than a whole period late: one immediate tick, then back on the grid.
            missed = int((now - self.deadline_s) / self.period_s)
            self._k += missed
            self.skipped += missed


class RcSender:
    """Transmits the latest RC setpoint at ``rate_hz`` through ``transmit(text)``."""

    def __init__(
        self,
        transmit: Callable[[str], None],
        *,
        clock: Clock = SYSTEM_CLOCK,
        rate_hz: float = 10.0,
        ttl_s: float = 0.3,
        suppressor: Callable[[], bool] | None = None,
        max_records: int = 200_000,  # ~5.5 h at 10 Hz
        on_record: Callable[[RcSendRecord], None] | None = None,
        heartbeat_timeout_s: float | None = None,
        on_heartbeat: Callable[[bool, float], None] | None = None,
    ) -> None:
        if rate_hz <= 0:
            raise ValueError(f"RcSender: rate_hz must be > 0, got {rate_hz}")
        if ttl_s <= 0:
            raise ValueError(f"RcSender: ttl_s must be > 0, got {ttl_s}")
        if heartbeat_timeout_s is not None and not heartbeat_timeout_s > 0:
            raise ValueError(f"RcSender: heartbeat_timeout_s must be > 0 or None, got {heartbeat_timeout_s}")
        self._transmit = transmit
        self._clock = clock
        self.rate_hz = rate_hz
        self.period_s = 1.0 / rate_hz
        self.ttl_s = ttl_s
        self._suppressor = suppressor
        self._suppress_flag = False
        self._on_record = on_record
        self._lock = threading.Lock()
        self._setpoint: RcSetpoint | None = None
        self._paused = False
        self.records: collections.deque[RcSendRecord] = collections.deque(maxlen=max_records)
        self.sends = 0
        self.ttl_zeroed = 0
        self.suppressed_sends = 0
        self.transmit_errors = 0
        self._pacer: DeadlinePacer | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._saved_switch_interval: float | None = None
        # None = no heartbeat rule (a bare sender); the link always sets one (link.rc_heartbeat_timeout_s).
        self.heartbeat_timeout_s = heartbeat_timeout_s
        self.on_heartbeat = on_heartbeat
        self._t_heartbeat = clock.now()
        self._hb_armed = False  # set by the first heartbeat (see the module docstring)
        self.silenced = False  # True while the heartbeat is older than heartbeat_timeout_s
        self.heartbeat_trips = 0  # silences begun
        self.heartbeat_skipped = 0  # grid slots not transmitted because of the heartbeat rule

    @classmethod
    def from_config(cls, cfg, transmit: Callable[[str], None], *, clock: Clock = SYSTEM_CLOCK,
                    **kw) -> "RcSender":
        """``cfg`` is the top-level ``Config``: rate from control, TTL from link."""
        # No heartbeat rule here: this path feeds no Tello (igate fly without a link); the
        # link sets link.rc_heartbeat_timeout_s on the sender it owns.
        return cls(transmit, clock=clock, rate_hz=cfg.control.rc_rate_hz, ttl_s=cfg.link.rc_ttl_s, **kw)

    # ---- inputs

    def set_setpoint(self, *, roll: int, pitch: int, throttle: int, yaw: int,
                     t_setpoint: float) -> None:
        """Replace the setpoint; ``t_setpoint`` = when its inputs were computed."""
        sp = RcSetpoint(roll, pitch, throttle, yaw, float(t_setpoint))
        with self._lock:
            self._setpoint = sp
            self._t_heartbeat = self._clock.now()
            self._hb_armed = True

    def hover(self) -> None:
        """Zero setpoint stamped now."""
        with self._lock:
            now = self._clock.now()
            self._setpoint = RcSetpoint(0, 0, 0, 0, now)
            self._t_heartbeat = now
            self._hb_armed = True

    def heartbeat(self, *, t_s: float | None = None) -> None:
        """The pipeline is alive (``t_s``: when; default now).  Setpoints count as heartbeats."""
        with self._lock:
            self._t_heartbeat = self._clock.now() if t_s is None else float(t_s)
            self._hb_armed = True

    def mirror_heartbeat(self, t_s: float | None) -> None:
        """Take another process's heartbeat state: its time, or None = none yet (rule not armed)."""
        with self._lock:
            if t_s is None:
                self._hb_armed = False
            else:
                self._t_heartbeat, self._hb_armed = float(t_s), True

    @property
    def t_heartbeat(self) -> float:
        return self._t_heartbeat

    @property
    def setpoint(self) -> RcSetpoint | None:
        with self._lock:
            return self._setpoint

    @property
    def on_record(self) -> Callable[[RcSendRecord], None] | None:
        """Called once per transmission with its record (any thread); settable."""
        return self._on_record

    @on_record.setter
    def on_record(self, cb: Callable[[RcSendRecord], None] | None) -> None:
        self._on_record = cb

    def suppress_transmit(self, on: bool) -> None:
        """Hover lock: transmit zeros while on; records keep the commanded values."""
        self._suppress_flag = bool(on)

    def pause(self) -> None:
        """Stop transmitting (e.g. while a blocking motion command runs)."""
        with self._lock:
            self._paused = True

    def resume(self) -> None:
        with self._lock:
            self._paused = False

    @property
    def paused(self) -> bool:
        return self._paused

    # ---- the decision

    def values_for(self, now: float) -> tuple[RcValues, RcValues, float | None, bool, bool]:
        """(sent, commanded, t_setpoint, ttl_zeroed, suppressed) at ``now`` (pure)."""
        with self._lock:
            sp = self._setpoint
        if sp is None:
            commanded, t_sp, expired = ZERO_RC, None, False
        else:
            commanded, t_sp = sp.values, sp.t_setpoint
            age_s = now - sp.t_setpoint
            expired = age_s > self.ttl_s or age_s < -_FUTURE_TOLERANCE_S
        ttl_zeroed = expired and commanded != ZERO_RC
        suppressed = self._suppress_flag or bool(self._suppressor and self._suppressor())
        sent = ZERO_RC if (expired or suppressed) else commanded
        return sent, commanded, t_sp, ttl_zeroed, suppressed

    def tick(self, now: float, *, deadline_s: float | None = None) -> RcSendRecord | None:
        """Transmit once (unless paused) and record it."""
        if self._paused:
            return None
        if not self._heartbeat_ok(now):
            return None
        sent, commanded, t_sp, ttl_zeroed, suppressed = self.values_for(now)
        text = format_command("rc", *sent)
        # Stamped just before the send: sendto() on loopback takes ~15 us, but the thread
        # re-acquires the GIL after the syscall, which may take a 5 ms switch interval
        # while another thread runs Python -- a stamp taken after it was up to 5.2 ms
        # later than the emulator's receive time of the same datagram (bench/e2e.py run,
        # emulator log vs commands.csv), i.e. it measured the GIL, not the wire.
        t_sent = self._clock.now()
        try:
            self._transmit(text)
        except OSError as e:
            self.transmit_errors += 1
            log.warning("rc: transmit failed (%d so far): %s", self.transmit_errors, e)
        rec = RcSendRecord(t_sent, sent, commanded, t_sp, ttl_zeroed, suppressed,
                           0.0 if deadline_s is None else now - deadline_s)
        self.sends += 1
        self.ttl_zeroed += ttl_zeroed
        self.suppressed_sends += suppressed
        self.records.append(rec)
        if self._on_record is not None:
            try:
                self._on_record(rec)
            except Exception:
                log.exception("rc: on_record callback failed")
        return rec

    def _heartbeat_ok(self, now: float) -> bool:
        """Apply the heartbeat rule at ``now``; False = stay silent this slot."""
        timeout = self.heartbeat_timeout_s
        if timeout is None or not self._hb_armed:
            return True
        stale = now - self._t_heartbeat > timeout
        if stale != self.silenced:
            self.silenced = stale
            if stale:
                self.heartbeat_trips += 1
                log.error("rc: no heartbeat from the pipeline for %.2f s (> %.2f s): sending stops so the "
                          "Tello auto-lands 15 s after the last command", now - self._t_heartbeat, timeout)
            else:
                log.warning("rc: the pipeline's heartbeat is back; sending resumes")
            cb = self.on_heartbeat
            if cb is not None:
                try:
                    cb(stale, now)
                except Exception:
                    log.exception("rc: on_heartbeat callback failed")
        if stale:
            self.heartbeat_skipped += 1
        return not stale

    # ---- pacing loop

    def _step(self, sleep: Callable[[float], None]) -> None:
        pacer = self._pacer
        assert pacer is not None
        now = self._clock.now()
        if pacer.due(now):
            self.tick(now, deadline_s=pacer.deadline_s)
            pacer.advance(self._clock.now())
        else:
            sleep(pacer.wait_s(now))

    def run_until(self, t_end_s: float) -> None:
        """Run the paced loop synchronously until ``clock.now() >= t_end_s`` (tests, ManualClock)."""
        if self._pacer is None:
            self._pacer = DeadlinePacer(self.period_s, start_s=self._clock.now())
        while self._clock.now() < t_end_s:
            self._step(lambda s: self._clock.sleep(min(s, t_end_s - self._clock.now()) or 1e-9))

    def start(self, *, gil_switch_interval_s: float | None = None) -> None:
        if self._thread is not None:
            return
        if gil_switch_interval_s is not None:
            self._saved_switch_interval = sys.getswitchinterval()
            sys.setswitchinterval(gil_switch_interval_s)
        self._pacer = DeadlinePacer(self.period_s, start_s=self._clock.now())
        with self._lock:  # starting is a sign of life (it does not arm the rule)
            self._t_heartbeat = max(self._t_heartbeat, self._clock.now())
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="igate-rc-sender", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        # Real (or scaled real) clock: wait on the stop event so stop() is immediate;
        # a manual clock advances.
        if is_real_time(self._clock):
            def sleep(duration_s: float) -> None:
                self._stop.wait(real_seconds(self._clock, duration_s))
        else:
            sleep = self._clock.sleep
        while not self._stop.is_set():
            try:
                self._step(sleep)
            except Exception:  # keep the keep-alive alive
                log.exception("rc: tick failed")
                self._stop.wait(self.period_s)

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    @property
    def pacer(self) -> DeadlinePacer | None:
        return self._pacer

    def stop(self, *, join_timeout_s: float = 1.0) -> None:
        """Stop the thread (bounded join).  Never hangs."""
        self._stop.set()
        join_bounded(self._thread, timeout_s=join_timeout_s, what="rc: sender thread")
        self._thread = None
        if self._saved_switch_interval is not None:
            sys.setswitchinterval(self._saved_switch_interval)
            self._saved_switch_interval = None
