"""The flight session: perception → gate → arbiter → RC, once per consumed frame.

Contract (issue 6):

* Perception, gate and arbiter run **once per consumed frame**; when no new frame
  arrives the arbiter still ticks at the RC rate (10 Hz) so its timeouts fire.
* The RC sender transmits the latest setpoint at 10 Hz with the link's TTL
  (``igate.drone.rc``).  With a drone it is the link's own thread; without one
  (``--drone none``) the loop ticks a sender whose transmit goes nowhere, so the
  ``commands`` table still shows what would have been sent, on the same grid.
* Nothing in the loop waits on the embedder: faces are offered to the embedder
  process and finished scores are applied when they arrive (``sync_identity`` —
  used for deterministic file replays only — waits for each result instead, so a
  replay is reproducible; the clock does not move while it waits).
* Safety: the setpoint handed to the sender is the arbiter's command, and the
  arbiter's GESTURE command is non-zero only when a_t = 1 on that tick.  Hover lock
  sits at the transmit boundary (the sender's suppressor) and nothing upstream
  reads it.  A landing decision (battery failsafe, link lost) lands at once on a
  separate thread so the loop keeps logging, ``land`` retried until acknowledged or
  telemetry shows the ground (``igate.drone.landing.land_until_down``, bounded by
  ``link.land_retry_bound_s``); after a failsafe landing nothing in this session
  takes off again.

Every consumed frame writes a ``frames`` row and a ``decisions`` row; every
arbiter tick without a frame writes a ``decisions`` row; every RC transmission
and SDK command a ``commands`` row; every received telemetry packet a
``telemetry`` row (written by :class:`TelemetryLogger` from the listener's own
thread, so two packets arriving between two loop iterations both appear); every
embedding score applied to the gate an ``embeds`` row (scores only), keyed by the
identity step it was applied on, so ``igate replay`` can apply it on the same step.

Operator actions (keys, :mod:`igate.runtime.keys`) go through :meth:`request_land`,
:meth:`emergency`, :meth:`rearm_failsafe`, :meth:`request_takeoff` and :meth:`stop`;
none of them blocks the loop (land/takeoff run on their own thread; emergency is
two datagrams).
"""

from __future__ import annotations

import logging
import threading
from dataclasses import dataclass, field
from typing import Any, Callable, cast

from igate.clock import Clock
from igate.config import Config
from igate.control.arbiter import ArbiterState, Decision
from igate.drone.drivers import DrivenRcSink, Link, RcSink
from igate.drone.landing import GROUND, NO_LINK, LandingOutcome, LandingPolicy, land_until_down
from igate.drone.rc import RcSendRecord
from igate.frames import FrameRead, FrameSource
from igate.gesture.labels import NONE as NO_GESTURE
from igate.gesture.prediction import GestureClassifier
from igate.identity.gate import GateState
from igate.identity.live import IdentityStepper
from igate.perception.pipeline import Perception
from igate.runlog.writer import RunWriter
from igate.runtime.step import FlightStep, StepRecords, Telemetry

log = logging.getLogger(__name__)


def telemetry_row(sample: Any) -> dict[str, Any]:
    """The ``telemetry`` row of one StateSample."""
    s = sample.state
    return {
        "t_rx": sample.t_rx, "battery_pct": s.bat, "height_cm": s.h, "tof_cm": s.tof,
        "baro_m": s.baro, "yaw_deg": s.yaw, "pitch_deg": s.pitch, "roll_deg": s.roll,
        "vgx": s.vgx, "vgy": s.vgy, "vgz": s.vgz, "templ_c": s.templ, "temph_c": s.temph,
        "motor_time_s": s.time, "agx": s.agx, "agy": s.agy, "agz": s.agz, "mid": s.mid,
    }


class TelemetryLogger:
    """One ``telemetry`` row per received state packet (the StateListener's ``on_sample``).

    Installed as ``TelloLink.state_tap`` before ``connect()`` so even the first packet
    (the one ``connect`` waits for) is logged; called from the listener thread
    (``RunWriter`` is thread-safe).
    """

    def __init__(self, run: RunWriter) -> None:
        self.run = run
        self.rows = 0
        self._lock = threading.Lock()

    def __call__(self, sample: Any) -> None:
        self.run.write("telemetry", telemetry_row(sample))
        with self._lock:
            self.rows += 1


def sdk_row(rec: Any) -> dict[str, Any]:
    """The ``commands`` row of one SDK command attempt (a ``CommandRecord``)."""
    return {"t_sent": rec.t_sent, "channel": "sdk", "text": rec.text, "reply": rec.reply_text,
            "t_reply": rec.t_done, "outcome": rec.outcome}


class CommandLogger:
    """One ``commands`` row per SDK command attempt: ``TelloLink.command_tap``.

    Installed before ``connect()`` so ``command``/``battery?``/``streamon`` are logged;
    called from the thread that sent the command (``RunWriter`` is thread-safe).
    """

    def __init__(self, run: RunWriter) -> None:
        self.run = run

    def __call__(self, rec: Any) -> None:
        self.run.write("commands", sdk_row(rec))


@dataclass
class SessionCounters:
    frames: int = 0
    ticks_without_frame: int = 0
    decisions: int = 0
    rc_sends: int = 0
    telemetry_rows: int = 0
    embed_submissions: int = 0
    embed_results: int = 0
    landings: int = 0
    mode_counts: dict[str, int] = field(default_factory=dict)


def _ms(t0: float, t1: float) -> float:
    return (t1 - t0) * 1000.0


NO_TELEMETRY = Telemetry(battery_pct=None, t_rx=None, airborne=False)


class FlightSession:
    """One armed session: the shell around :class:`igate.runtime.step.FlightStep`.

    The loop, the RC pacing without a drone, landing and operator-action threads, the
    narrator, and the sinks live here; one frame's path lives in the step.
    """

    def __init__(
        self,
        cfg: Config,
        *,
        clock: Clock,
        source: FrameSource,
        perception: Perception,
        classifier: GestureClassifier,
        classifier_name: str,
        run: RunWriter,
        identity: IdentityStepper | None,
        rc: RcSink,
        drive_rc: bool,
        link: Link | None = None,
        narrator: Any = None,
        on_frame: Callable[[StepRecords], None] | None = None,
        expect_telemetry: bool = True,
        telemetry_logger: TelemetryLogger | None = None,
        on_step: Callable[["FlightSession", float], None] | None = None,
        body_evidence: Any = None,
    ) -> None:
        self.cfg = cfg
        self.clock = clock
        self.source = source
        self.run = run
        self.rc = rc
        self.drive_rc = drive_rc  # True: this loop ticks the sender (no drone / deterministic)
        self.link = link
        self.narrator = narrator
        # on_frame(records): after each consumed frame's rows are written (overlay, protocols).
        self.on_frame = on_frame
        # on_step(session, now): called once per loop iteration (keys, window, protocols).
        self.on_step = on_step
        self.counters = SessionCounters()
        self.period_s = 1.0 / cfg.control.rc_rate_hz
        # Per-packet telemetry (TelemetryLogger) when given; else the loop polls latest().
        self.telemetry_logger = telemetry_logger
        self.t_start = clock.now()
        self.step = FlightStep(cfg, clock=clock, perception=perception, classifier=classifier,
                               classifier_name=classifier_name, identity=identity, t_start=self.t_start,
                               expect_telemetry=expect_telemetry, body=body_evidence)
        # The arming time is what a replay must start its arbiter at.
        run.write("events", session_start_event(self.t_start, expect_telemetry))
        self._action_lock = threading.Lock()
        self._action_thread: threading.Thread | None = None
        self.quit_requested = False
        self._last_telemetry_t: float | None = None
        self._landing_thread: threading.Thread | None = None
        self._landed_after_failsafe = False
        # The outcome of the last failsafe landing (igate.drone.landing.LandingOutcome), once done.
        self.failsafe_landing: LandingOutcome | None = None
        self._stop = threading.Event()
        self._next_tick = clock.now() + self.period_s
        self._rc_deadline: float | None = None
        self._rc_t0: float | None = None
        self._last_reconnects = 0
        self._last_rehandshakes = 0
        self.last_decision: Decision | None = None
        self.last_gate: GateState | None = None

    # ------------------------------------------------------------------ records

    def on_rc_record(self, rec: RcSendRecord) -> None:
        """RC sender callback (any thread): one ``commands`` row per transmission."""
        self.counters.rc_sends += 1
        self.run.write("commands", self.rc_row(rec))

    def rc_row(self, rec: RcSendRecord) -> dict[str, Any]:
        # Jitter is measured against the sender's 100 ms deadline grid t_0 + i * period:
        # i is the grid slot of this send (slots skipped while the sender is paused for a
        # blocking takeoff/land are not sent, and do not shift later sends' jitter).
        deadline = rec.t_sent - rec.late_s
        if self._rc_t0 is None:
            self._rc_t0 = deadline
        t0 = self._rc_t0
        i = int(round((deadline - t0) / self.period_s))
        jitter_ms = abs(rec.t_sent - (t0 + i * self.period_s)) * 1000.0
        a, b, c, d = rec.sent
        la, lb, lc, ld = rec.commanded
        return {
            "t_sent": rec.t_sent, "channel": "rc", "text": f"rc {a} {b} {c} {d}", "rc_index": i,
            "t_setpoint": rec.t_setpoint,
            "transmit_wait_ms": None if rec.t_setpoint is None else _ms(rec.t_setpoint, rec.t_sent),
            "rc_jitter_ms": jitter_ms, "ttl_zeroed": rec.ttl_zeroed, "suppressed": rec.suppressed,
            "logged_lr": la, "logged_fb": lb, "logged_ud": lc, "logged_yaw": ld,
            "outcome": "no_reply_expected",
        }

    def log_link(self, now: float) -> None:
        """Telemetry (when not logged per packet) and the link's reconnect events."""
        link = self.link
        if link is None:
            return
        if self.telemetry_logger is not None:
            self.counters.telemetry_rows = self.telemetry_logger.rows
        else:
            st = link.state.latest() if link.state is not None else None
            if st is not None and st.t_rx != self._last_telemetry_t:
                self._last_telemetry_t = st.t_rx
                self.counters.telemetry_rows += 1
                self.run.write("telemetry", telemetry_row(st))
        if link.command_tap is None:  # a link built without igate fly's CommandLogger
            link.command_tap = CommandLogger(self.run)
        rc = link.video_reconnects
        if rc != self._last_reconnects:
            self.run.write("events", {"t": now, "kind": "video_reconnect", "detail": f"total {rc}"})
            self._last_reconnects = rc
        rh = link.link_rehandshakes
        if rh != self._last_rehandshakes:
            self.run.write("events", {"t": now, "kind": "link_rehandshake", "detail": f"total {rh}"})
            self._last_rehandshakes = rh

    # ------------------------------------------------------------------ one step

    def telemetry(self) -> Telemetry:
        """The aircraft's latest telemetry as the step takes it."""
        link = self.link
        if link is None or link.state is None:
            return NO_TELEMETRY
        st = link.state.latest()
        if st is None:
            return Telemetry(battery_pct=None, t_rx=None, airborne=bool(getattr(link, "flying", False)))
        return Telemetry(battery_pct=float(st.state.bat), t_rx=st.t_rx, airborne=st.state.h > 0 or st.state.tof > 30)

    def process_frame(self, read: FrameRead) -> Decision:
        self.counters.frames += 1
        with self._action_lock:  # an operator re-arm replaces the arbiter state between steps only
            recs = self.step.on_frame(read, self.telemetry())
        self._apply(recs)
        # After the setpoint: hand this frame's faces to the embedder (off the
        # camera-to-command path, see igate.identity.live).
        row = recs.frame_record.to_record() if recs.frame_record is not None else {}
        ident = self.step.identity
        if ident is not None:
            late = ident.submit_deferred()
            if late:
                row["embed_submitted"] = late
                self.counters.embed_submissions += 1
        self.run.write("frames", row)
        if self.on_frame is not None:
            self.on_frame(recs)
        return recs.decision

    def tick(self, now: float) -> Decision:
        """An arbiter tick without a new frame (so timeouts fire at 10 Hz)."""
        self.counters.ticks_without_frame += 1
        with self._action_lock:
            recs = self.step.on_tick(now, self.telemetry())
        self._apply(recs)
        return recs.decision

    def _apply(self, recs: StepRecords) -> None:
        """The shell's half of a step: setpoint to the sender, rows, landing, narrator."""
        sp = recs.setpoint
        self.rc.set_setpoint(roll=sp.roll, pitch=sp.pitch, throttle=sp.throttle, yaw=sp.yaw, t_setpoint=sp.t_setpoint)
        if recs.identity.submitted:
            self.counters.embed_submissions += 1
        self.counters.embed_results += recs.identity.results
        for e in recs.embeds:
            self.run.write("embeds", e.to_record())
        decision = recs.decision
        self.counters.decisions += 1
        self.counters.mode_counts[str(decision.mode)] = self.counters.mode_counts.get(str(decision.mode), 0) + 1
        self.run.write("decisions", recs.decision_record.to_record())
        if decision.land:
            self._land(decision, decision.t_s)
        if self.narrator is not None:
            self._narrate(decision, recs.gate)
        self.last_gate = recs.gate
        self.last_decision = decision

    def _narrate(self, decision: Decision, gate: GateState) -> None:
        from igate.narrator.facts import DecisionFacts

        try:
            self.narrator.observe(DecisionFacts(
                t_s=decision.t_s, mode=str(decision.mode), prev_mode=str(decision.previous_mode),
                reason=decision.reason_code, authorized=bool(decision.authorized_now),
                similarity=gate.score, gesture=None if decision.gesture == NO_GESTURE else decision.gesture,
                battery_pct=decision.battery_pct, failsafe_pct=decision.battery_failsafe_pct,
            ))
        except Exception as e:  # the narrator can never break control
            log.warning("narrator: observe failed: %s", e)

    def _land(self, decision: Decision, now: float) -> None:
        """A landing decision (battery failsafe, link lost): land on a thread, retried.

        The one landing rule (:func:`igate.drone.landing.land_until_down`, as at an
        interrupt or shutdown): ``land`` is retried until acknowledged or telemetry shows
        the ground, for at most ``link.land_retry_bound_s`` (a lost or refused reply —
        a takeoff still in progress refuses ``land`` — no longer ends the landing).
        ``watch_first`` is False: a failsafe sends ``land`` at once rather than first
        watching ~2.5 s of telemetry; on the ground the ``land`` is refused and the
        telemetry proves the ground.
        """
        link = self.link
        if self._landing_thread is not None or link is None:
            return
        self.run.write("events", {"t": now, "kind": "failsafe_land", "detail": f"{decision.mode}: {decision.reason_code}"})
        self.counters.landings += 1
        policy = LandingPolicy.from_config(self.cfg.link)
        why = str(decision.mode)

        def event(kind: str, detail: str) -> None:
            self.run.write("events", {"t": self.clock.now(), "kind": kind, "detail": f"{why}: {detail}"})

        def land() -> None:
            try:
                out = land_until_down(link, policy=policy, clock=self.clock, watch_first=False, event=event)
                self.failsafe_landing = out
                if out.outcome == GROUND:  # land_until_down writes the other outcomes' events
                    event("landed", out.detail)
                elif out.outcome == NO_LINK and out.attempts == 0:
                    event("error", f"land not sent: {out.detail}")
                if not out.landed:
                    log.error("failsafe landing %s after %d attempt(s): %s", out.outcome, out.attempts, out.detail)
            except Exception as e:  # land_until_down never raises for the link; the record may
                log.error("failsafe land failed: %s", e)
                try:
                    self.run.write("events", {"t": self.clock.now(), "kind": "error", "detail": f"land failed: {e}"})
                except Exception:
                    pass
            self._landed_after_failsafe = True

        self._landing_thread = threading.Thread(target=land, name="igate-failsafe-land", daemon=True)
        self._landing_thread.start()

    # ------------------------------------------------------------------ operator actions

    @property
    def arbiter_state(self) -> ArbiterState:
        return self.step.state

    @property
    def identity(self) -> IdentityStepper | None:
        return self.step.identity

    def _run_action(self, name: str, fn: Callable[[], None]) -> bool:
        """Run a blocking link action on its own thread (one at a time); False if busy."""
        t = self._action_thread
        if t is not None and t.is_alive():
            self.run.write("events", {"t": self.clock.now(), "kind": "key_ignored",
                                      "detail": f"{name}: another operator action is still running"})
            return False

        def go() -> None:
            try:
                fn()
            except Exception as e:
                log.error("operator %s failed: %s", name, e)
                self.run.write("events", {"t": self.clock.now(), "kind": "error", "detail": f"{name} failed: {e}"})

        self._action_thread = threading.Thread(target=go, name=f"igate-{name}", daemon=True)
        self._action_thread.start()
        return True

    def request_land(self, *, why: str = "operator") -> bool:
        """Land now (on a thread; the loop keeps logging).  No-op without a drone."""
        self.run.write("events", {"t": self.clock.now(), "kind": "land", "detail": why})
        link = self.link
        if link is None:
            return False

        def land() -> None:
            link.land()
            self.run.write("events", {"t": self.clock.now(), "kind": "landed", "detail": why})

        return self._run_action("land", land)

    def emergency(self) -> None:
        """Motors off: TelloLink.emergency never blocks (two datagrams, no reply awaited)."""
        self.run.write("events", {"t": self.clock.now(), "kind": "emergency", "detail": "operator"})
        if self.link is not None:
            try:
                self.link.emergency()
            except Exception as e:  # a closed link: nothing left to stop
                log.error("emergency failed: %s", e)
                self.run.write("events", {"t": self.clock.now(), "kind": "error", "detail": f"emergency failed: {e}"})

    def rearm_failsafe(self, *, new_threshold_pct: float) -> float:
        """Operator re-arm (never automatic): a new arming with a LOWER battery threshold.

        Raises ``FailsafeRearmError`` unless 0 <= new < current.  Afterwards a failsafe
        can land the aircraft again (the landing latch of this session is cleared).
        """
        now = self.clock.now()
        with self._action_lock:
            old = self.step.rearm_failsafe(new_threshold_pct=new_threshold_pct, now=now)
        if self._landing_thread is not None and not self._landing_thread.is_alive():
            self._landing_thread = None
            self._landed_after_failsafe = False
        self.run.write("events", {"t": now, "kind": "failsafe_rearm",
                                  "detail": f"battery threshold {old:g}% -> {new_threshold_pct:g}%"})
        return float(new_threshold_pct)

    def request_takeoff(self) -> bool:
        """Take off again (operator key), only when no failsafe is latched."""
        st = self.step.state
        if self.link is None:
            return False
        if st.battery_latched or st.link_lost_cause is not None:
            self.run.write("events", {"t": self.clock.now(), "kind": "key_ignored",
                                      "detail": "takeoff refused: a failsafe is latched (re-arm first)"})
            return False
        self.run.write("events", {"t": self.clock.now(), "kind": "takeoff", "detail": "operator"})
        return self._run_action("takeoff", self.link.takeoff)

    def request_quit(self) -> None:
        """End the loop; run_fly's shutdown lands the aircraft."""
        self.quit_requested = True
        self.run.write("events", {"t": self.clock.now(), "kind": "quit", "detail": "operator"})
        self._stop.set()

    def action_done(self, *, timeout_s: float) -> bool:
        t = self._action_thread
        if t is None:
            return True
        t.join(timeout=timeout_s)
        return not t.is_alive()

    # ------------------------------------------------------------------ the loop

    def stop(self) -> None:
        self._stop.set()

    def run_loop(self, *, max_duration_s: float | None = None, until: Callable[[], bool] | None = None) -> None:
        """Consume frames and tick until the source ends, ``stop()``, or the duration passes."""
        t_start = self.clock.now()
        self._next_tick = t_start + self.period_s
        while not self._stop.is_set():
            now = self.clock.now()
            if max_duration_s is not None and now - t_start >= max_duration_s:
                break
            if until is not None and until():
                break
            if self.source.exhausted:
                break
            wake = self._next_tick
            if self.drive_rc and self._rc_deadline is not None:
                wake = min(wake, self._rc_deadline)
            wait = max(0.0, wake - now)
            read = self.source.get(newer_than_seq=self.step.last_seq, timeout_s=wait)
            if read is not None:
                self.process_frame(read)
                # A frame is also an arbiter evaluation: push the next no-frame tick back.
                self._next_tick = max(self._next_tick, read.t_consumed + self.period_s)
            now = self.clock.now()
            if read is None and now >= self._next_tick - 1e-9:
                self.tick(now)
                self._next_tick += self.period_s
                if self._next_tick < now:  # a stall: skip missed ticks, don't burst
                    self._next_tick = now + self.period_s
            if self.drive_rc:
                self._drive_rc(now)
            self.log_link(now)
            if self.on_step is not None:
                self.on_step(self, now)

    def _drive_rc(self, now: float) -> None:
        rc = cast(DrivenRcSink, self.rc)  # drive_rc: an RcSender without a drone
        if self._rc_deadline is None:
            self._rc_deadline = now
        while self._rc_deadline <= now + 1e-9:
            rc.tick(now, deadline_s=self._rc_deadline)
            self._rc_deadline += self.period_s

    def landing_done(self, *, timeout_s: float) -> bool:
        t = self._landing_thread
        if t is None:
            return True
        t.join(timeout=timeout_s)
        return not t.is_alive()


def session_start_event(t_start: float, expect_telemetry: bool) -> dict[str, Any]:
    """The ``events`` row that marks arming (a replay starts its arbiter there)."""
    return {"t": t_start, "kind": "session_start", "detail": f"expect_telemetry={int(bool(expect_telemetry))}"}
