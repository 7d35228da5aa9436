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
  separate thread so the loop keeps logging; after a failsafe landing nothing in
  this session takes off again.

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
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Protocol

import numpy as np

from igate.clock import Clock
from igate.config import Config
from igate.control.arbiter import ArbiterState, Decision, arbitrate
from igate.control.inputs import ArbiterInputs, FaceTarget
from igate.drone.rc import RcSender, RcSendRecord
from igate.drone.drivers import Link, RcSink
from igate.frames import FrameRead, FrameSource
from igate.gesture.labels import NONE as NO_GESTURE
from igate.gesture.prediction import GestureClassifier, GesturePrediction
from igate.identity.gate import GateState, SchmittGate, ScoredCrop
from igate.perception.color import bgr_to_rgb
from igate.perception.pipeline import Perception, PerceptionResult
from igate.perception.types import FaceDetection
from igate.runlog.writer import RunWriter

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


class FlightSession:
    """One armed session.  Build with :func:`igate.runtime.build.build_session`."""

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
        identity: "IdentityStep | None",
        rc: RcSink,
        drive_rc: bool,
        link: Link | None = None,
        narrator: Any = None,
        on_frame: Callable[[FrameRead, PerceptionResult, GestureStepInfo, GateState, Decision], None] | None = None,
        expect_telemetry: bool = True,
        telemetry_logger: TelemetryLogger | None = None,
        telemetry_fn: Callable[[], tuple[float | None, float | None, bool]] | None = None,
        setpoint_time: Callable[[], float] | None = None,
        on_step: Callable[["FlightSession", float], None] | None = None,
    ) -> None:
        self.cfg = cfg
        self.clock = clock
        self.source = source
        self.perception = perception
        self.classifier = classifier
        self.classifier_name = classifier_name
        self.run = run
        self.identity = identity
        self.rc = rc
        self.drive_rc = drive_rc  # True: this loop ticks the sender (no drone / deterministic)
        self.link = link
        self.narrator = narrator
        self.on_frame = on_frame
        # on_step(session, now): called once per loop iteration (keys, window, protocols).
        self.on_step = on_step
        self.counters = SessionCounters()
        self.period_s = 1.0 / cfg.control.rc_rate_hz
        # Per-packet telemetry (TelemetryLogger) when given; else the loop polls latest().
        self.telemetry_logger = telemetry_logger
        # Replay substitutes the recorded (battery, telemetry t_rx, airborne) and setpoint times.
        self._telemetry_fn = telemetry_fn
        self._setpoint_time = setpoint_time or clock.now
        self.t_start = clock.now()
        self._state = ArbiterState.from_config(self.t_start, cfg.control, expect_telemetry=expect_telemetry)
        # The arming time is what a replay must start its arbiter at.
        run.write("events", {"t": self.t_start, "kind": "session_start",
                             "detail": f"expect_telemetry={int(bool(expect_telemetry))}"})
        self._step_index = 0
        self._airborne_seen: bool = False
        self._tel_used: float | None = None
        self._action_lock = threading.Lock()
        self._action_thread: threading.Thread | None = None
        self.quit_requested = False
        self._last_seq: int | None = None
        self._last_pred: GesturePrediction | None = None
        self._hand_seen_t: float | None = None
        self._face_seen_t: float | None = None
        self._face_count = 0
        self._follow: FaceTarget | None = None
        self._video_t: float | None = None
        self._last_telemetry_t: float | None = None
        self._landing_thread: threading.Thread | None = None
        self._landed_after_failsafe = False
        self._stop = threading.Event()
        self._next_tick = clock.now() + self.period_s
        self._last_reconnects = 0
        self._last_rehandshakes = 0
        self.last_decision: Decision | None = None
        self.last_gate: GateState | None = None

    # ------------------------------------------------------------------ records

    def on_rc_record(self, rec: RcSendRecord) -> None:
        """RC sender callback (any thread): one ``commands`` row per transmission."""
        self.counters.rc_sends += 1
        # Jitter is measured against the sender's 100 ms deadline grid t_0 + i * period:
        # i is the grid slot of this send (slots skipped while the sender is paused for a
        # blocking takeoff/land are not sent, and do not shift later sends' jitter).
        deadline = rec.t_sent - rec.late_s
        t0 = getattr(self, "_rc_t0", None)
        if t0 is None:
            self._rc_t0 = t0 = deadline
        i = int(round((deadline - t0) / self.period_s))
        jitter_ms = abs(rec.t_sent - (t0 + i * self.period_s)) * 1000.0
        a, b, c, d = rec.sent
        la, lb, lc, ld = rec.commanded
        self.run.write("commands", {
            "t_sent": rec.t_sent, "channel": "rc", "text": f"rc {a} {b} {c} {d}", "rc_index": i,
            "t_setpoint": rec.t_setpoint,
            "transmit_wait_ms": None if rec.t_setpoint is None else _ms(rec.t_setpoint, rec.t_sent),
            "rc_jitter_ms": jitter_ms, "ttl_zeroed": rec.ttl_zeroed, "suppressed": rec.suppressed,
            "logged_lr": la, "logged_fb": lb, "logged_ud": lc, "logged_yaw": ld,
            "outcome": "no_reply_expected",
        })

    def _log_link(self, now: float) -> None:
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

    def _telemetry(self) -> tuple[float | None, float | None, bool]:
        if self._telemetry_fn is not None:
            return self._telemetry_fn()
        link = self.link
        if link is None or link.state is None:
            return None, None, False
        st = link.state.latest()
        if st is None:
            return None, None, bool(getattr(link, "flying", False))
        return float(st.state.bat), st.t_rx, st.state.h > 0 or st.state.tof > 30

    def _inputs(self, gate: GateState) -> ArbiterInputs:
        battery, t_tel, airborne = self._telemetry()
        self._tel_used = t_tel
        self._airborne_seen = bool(airborne)
        p = self._last_pred
        gesture = NO_GESTURE
        gesture_t = None
        if p is not None and p.label != NO_GESTURE:
            gesture, gesture_t = p.label, p.t_s
        return ArbiterInputs(
            battery_pct=None if battery is None else max(0.0, min(100.0, battery)),
            telemetry_t_s=t_tel,
            video_t_s=self._video_t,
            airborne=airborne,
            gesture=gesture,
            gesture_t_s=gesture_t,
            authorized_now=bool(gate.authorized),
            hand_seen_t_s=self._hand_seen_t,
            face_seen_t_s=self._face_seen_t,
            face_count=self._face_count,
            follow_face=self._follow if gate.authorized else None,
        )

    def _decide(self, gate: GateState, now: float, *, source: str, frame_read: FrameRead | None) -> Decision:
        inputs = self._inputs(gate)
        with self._action_lock:  # an operator re-arm replaces the state between ticks only
            decision, self._state = arbitrate(inputs, self._state, now, self.cfg.control)
        # A tick's setpoint time is its evaluation time (no perception precedes it; the
        # arbiter takes microseconds), so the logged t is the arbiter's now and a replay
        # re-evaluates the tick at exactly that time.
        t_setpoint = now if source == "tick" else self._setpoint_time()
        cmd = decision.command
        self.rc.set_setpoint(roll=cmd.roll, pitch=cmd.pitch, throttle=cmd.throttle, yaw=cmd.yaw,
                             t_setpoint=t_setpoint)
        self.counters.decisions += 1
        self.counters.mode_counts[str(decision.mode)] = self.counters.mode_counts.get(str(decision.mode), 0) + 1
        f = frame_read.frame if frame_read is not None else None
        self.run.write("decisions", {
            "t": t_setpoint, "source": source,
            "seq": f.seq if f is not None else None,
            "t_rx": f.t_rx if f is not None else None,
            "camera_to_command_ms": _ms(f.t_rx, t_setpoint) if f is not None else None,
            "mode": str(decision.mode), "prev_mode": str(decision.previous_mode),
            "candidate_mode": str(decision.candidate), "reason": decision.reason_code,
            "reason_text": decision.reason_text,
            "cmd_lr": cmd.roll, "cmd_fb": cmd.pitch, "cmd_ud": cmd.throttle, "cmd_yaw": cmd.yaw,
            "authorized": decision.authorized_now, "gesture": decision.gesture,
            "battery_pct": decision.battery_pct, "failsafe_threshold_pct": decision.battery_failsafe_pct,
            "telemetry_t_rx": self._tel_used, "airborne": self._airborne_seen,
        })
        if decision.land:
            self._land(decision, now)
        if self.narrator is not None:
            self._narrate(decision, gate)
        self.last_decision = decision
        return decision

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
        if self._landing_thread is not None or self.link is None:
            return
        self.run.write("events", {"t": now, "kind": "failsafe_land", "detail": f"{decision.mode}: {decision.reason_code}"})
        self.counters.landings += 1

        def land() -> None:
            try:
                self.link.land()
                self.run.write("events", {"t": self.clock.now(), "kind": "landed", "detail": str(decision.mode)})
            except Exception as e:
                log.error("failsafe land failed: %s; sending emergency", e)
                self.run.write("events", {"t": self.clock.now(), "kind": "error", "detail": f"land failed: {e}"})
            self._landed_after_failsafe = True

        self._landing_thread = threading.Thread(target=land, name="igate-failsafe-land", daemon=True)
        self._landing_thread.start()

    # ------------------------------------------------------------------ frames

    def process_frame(self, read: FrameRead) -> Decision:
        frame = read.frame
        now = read.t_consumed
        dropped = 0 if self._last_seq is None else max(0, frame.seq - self._last_seq - 1)
        self._last_seq = frame.seq
        self._video_t = frame.t_rx
        self.counters.frames += 1
        pr = self.perception.process(frame)
        row: dict[str, Any] = {
            "seq": frame.seq, "consumed_index": pr.index, "t_rx": frame.t_rx, "t_consume": now,
            "frame_age_ms": read.age_s * 1000.0, "decode_ms": frame.decode_ms, "dropped_before": dropped,
            "hands_ran": pr.hands.ran, "faces_ran": pr.faces.ran,
        }
        info = GestureStepInfo()
        if pr.hands.ran:
            hand = pr.hand
            row["hand_ms"] = pr.hands.cost_ms
            row["n_hands"] = len(pr.hands.hands)
            t0 = time.perf_counter()
            pred = self.classifier.update(hand, t_s=frame.t_rx)
            cost_ms = (time.perf_counter() - t0) * 1000.0
            self._last_pred = pred
            info.prediction = pred
            row[f"{self.classifier_name}_ms"] = cost_ms
            row["gesture"] = pred.label
            row["gesture_confidence"] = pred.confidence
            if hand is not None:
                self._hand_seen_t = frame.t_rx
                row["handedness"] = hand.handedness
                from igate.gesture.features import palm_length

                row["hand_scale"] = float(palm_length(hand.landmarks_norm))
        faces: tuple[FaceDetection, ...] = ()
        if pr.faces.ran:
            faces = pr.face_list
            row["face_ms"] = pr.faces.cost_ms
            row["n_faces"] = len(faces)
            self._face_count = len(faces)
            if faces:
                self._face_seen_t = frame.t_rx
                big = max(faces, key=lambda f: f.area_frac)
                row["face_area_frac"] = big.area_frac
                row["face_cx"], row["face_cy"] = big.centre_norm
        gate = self._identity_step(frame.image_bgr if faces else None, faces, row, now)
        row["authorized"] = gate.authorized
        row["gate_reason"] = gate.reason
        decision = self._decide(gate, now, source="frame", frame_read=read)
        submit_deferred = getattr(self.identity, "submit_deferred", None)
        if submit_deferred is not None:
            late = submit_deferred()  # after the setpoint (see IdentityStep.step)
            if late:
                row["embed_submitted"] = late
                self.counters.embed_submissions += 1
        self.run.write("frames", row)
        if self.on_frame is not None:
            self.on_frame(read, pr, info, gate, decision)
        return decision

    def _identity_step(self, image_bgr: np.ndarray | None, faces: tuple[FaceDetection, ...],
                       row: dict[str, Any], now: float) -> GateState:
        ident = self.identity
        if ident is None:
            self._step_index += 1
            gate = GateState(authorized=False, score=None, n_faces=len(faces), n_fresh=0,
                             detection_age_s=None, reason="no_identity", below_run=0,
                             last_scored_t_rx=None, changed=False)
            self.last_gate = gate
            return gate
        step = self._step_index
        self._step_index += 1
        gate, info = ident.step(image_bgr, faces, now=now, step_index=step,
                                seq=row.get("seq"))
        if info.submitted:
            self.counters.embed_submissions += 1
        self.counters.embed_results += info.results
        row["embed_submitted"] = info.submitted
        if gate.score is not None:
            row["similarity"] = gate.score
        if gate.detection_age_s is not None and gate.score is not None:
            row["detection_age_ms"] = gate.detection_age_s * 1000.0
        if info.embed_ms is not None:
            row["embed_ms"] = info.embed_ms
        # The follow target: the embedding decides whether to follow, the box where.
        target = ident.follow_target(faces, now=now) if faces else None
        if target is not None:
            self._follow = FaceTarget.from_detection(target)
        elif faces == () and self._follow is not None and not gate.authorized:
            self._follow = None
        self.last_gate = gate
        return gate

    def tick(self, now: float) -> Decision:
        """An arbiter tick without a new frame (so timeouts fire at 10 Hz)."""
        self.counters.ticks_without_frame += 1
        gate = self._identity_step(None, (), {}, now)
        return self._decide(gate, now, source="tick", frame_read=None)

    # ------------------------------------------------------------------ operator actions

    @property
    def arbiter_state(self) -> ArbiterState:
        return self._state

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
        if self.link is None:
            return False

        def land() -> None:
            self.link.land()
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
        from igate.control.arbiter import rearm_failsafe

        now = self.clock.now()
        with self._action_lock:
            old = self._state.battery_failsafe_pct
            self._state = rearm_failsafe(self._state, new_threshold_pct=new_threshold_pct,
                                         now_s=max(now, self._state.last_tick_s or now))
        if self._landing_thread is not None and not self._landing_thread.is_alive():
            self._landing_thread = None
            self._landed_after_failsafe = False
        self.run.write("events", {"t": now, "kind": "failsafe_rearm",
                                  "detail": f"battery threshold {old:g}% -> {new_threshold_pct:g}%"})
        return float(new_threshold_pct)

    def request_takeoff(self) -> bool:
        """Take off again (operator key), only when no failsafe is latched."""
        st = self._state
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
            if self.drive_rc and getattr(self, "_rc_deadline", None) is not None:
                wake = min(wake, self._rc_deadline)
            wait = max(0.0, wake - now)
            read = self.source.get(newer_than_seq=self._last_seq, timeout_s=wait)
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
            self._log_link(now)
            if self.on_step is not None:
                self.on_step(self, now)

    def _drive_rc(self, now: float) -> None:
        pacer = getattr(self, "_rc_deadline", None)
        if pacer is None:
            self._rc_deadline = now
        while self._rc_deadline <= now + 1e-9:
            self.rc.tick(now, deadline_s=self._rc_deadline)
            self._rc_deadline += self.period_s

    def landing_done(self, *, timeout_s: float) -> bool:
        t = self._landing_thread
        if t is None:
            return True
        t.join(timeout=timeout_s)
        return not t.is_alive()


@dataclass(frozen=True)
class _Best:
    """The best recently scored face (for the follow target): its box centre and score."""

    t_rx: float
    score: float
    cx: float
    cy: float


@dataclass
class GestureStepInfo:
    prediction: GesturePrediction | None = None


@dataclass
class IdentityStepInfo:
    submitted: int = 0
    results: int = 0
    embed_ms: float | None = None


class IdentityStep:
    """Worker + in-memory template + Schmitt gate, applied once per consumed frame.

    The template never leaves this object; only scalar scores are returned.  With
    ``sync=True`` (deterministic file replay) each submission is waited for in
    wall time while the injected clock stands still, so results are reproducible.
    """

    def __init__(self, worker: Any, template: Any, gate: SchmittGate, *, clock: Clock,
                 sync: bool = False, sync_timeout_s: float = 10.0,
                 sink: Callable[[dict[str, Any]], None] | None = None) -> None:
        self.worker = worker
        self.template = template
        self.gate = gate
        self.clock = clock
        self.sync = sync
        self.sync_timeout_s = sync_timeout_s
        self._deferred: tuple[np.ndarray, tuple[FaceDetection, ...]] | None = None
        self.sink = sink  # embeds rows (scores and boxes only)
        self._best: _Best | None = None
        self.tau_on = gate.tau_on if hasattr(gate, "tau_on") else None
        self._step: tuple[int, float, int | None] = (0, 0.0, None)

    def _collect(self) -> tuple[list[ScoredCrop], int, float | None]:
        scored: list[ScoredCrop] = []
        n = 0
        embed_ms = None
        step, now, seq = self._step
        for res in self.worker.poll():
            n += 1
            embed_ms = res.compute_ms
            if len(res.embeddings) == 0:
                continue
            cos = np.atleast_1d(self.template.cosine(res.embeddings))
            for det, s in zip(res.detections, cos):
                cx, cy = det.centre_norm
                self._apply(scored, score=float(s), t_rx=det.t_rx, seq=det.seq, cx=cx, cy=cy)
                if self.sink is not None:
                    self.sink({"step_index": step, "t_apply": now, "seq_applied": seq, "det_seq": det.seq,
                               "det_t_rx": det.t_rx, "det_cx": cx, "det_cy": cy,
                               "det_area_frac": det.area_frac, "score": float(s),
                               "compute_ms": res.compute_ms})
        return scored, n, embed_ms

    def _apply(self, scored: list[ScoredCrop], *, score: float, t_rx: float, seq: int, cx: float, cy: float) -> None:
        scored.append(ScoredCrop(score=score, t_rx=t_rx, seq=seq))
        b = self._best
        if b is None or t_rx > b.t_rx or score > b.score:
            self._best = _Best(t_rx=t_rx, score=score, cx=cx, cy=cy)

    def step(self, image_bgr: np.ndarray | None, faces: tuple[FaceDetection, ...], *, now: float,
             step_index: int = 0, seq: int | None = None) -> tuple[GateState, IdentityStepInfo]:
        self._step = (step_index, now, seq)
        info = IdentityStepInfo()
        self._deferred = None
        if faces and image_bgr is not None:
            if self.sync:
                info.submitted = self._submit(image_bgr, faces)
            else:
                # Live: hand the faces over only after this frame's setpoint is out
                # (submit_deferred); cropping and the shared-memory copy (~1.5 ms) then
                # stay off the camera-to-command path.  This frame's faces cannot be
                # scored in time for its own decision anyway (~100 ms per dlib face).
                self._deferred = (image_bgr, faces)
        scored, n, embed_ms = self._collect()
        if self.sync and info.submitted:
            deadline = time.monotonic() + self.sync_timeout_s
            while time.monotonic() < deadline and (self.worker.busy or getattr(self.worker, "_pending", None)):
                time.sleep(0.002)
                more, m, e = self._collect()
                scored += more
                n += m
                embed_ms = e if e is not None else embed_ms
            more, m, e = self._collect()
            scored += more
            n += m
        info.results = n
        info.embed_ms = embed_ms
        gate = self.gate.update(scored, now=now, n_faces=len(faces))
        return gate, info

    def _submit(self, image_bgr: np.ndarray, faces: tuple[FaceDetection, ...]) -> int:
        rgb = bgr_to_rgb(image_bgr)
        what = self.worker.submit(rgb, faces)
        return min(len(faces), self.worker.max_faces) if what in ("dispatched", "pending") else 0

    def submit_deferred(self) -> int:
        """Submit the faces of the last live step (after its decision); returns how many."""
        pending, self._deferred = self._deferred, None
        if pending is None:
            return 0
        return self._submit(*pending)

    def follow_target(self, faces: tuple[FaceDetection, ...], *, now: float) -> FaceDetection | None:
        """The detection to follow: nearest to the best-scoring embedded face.

        Only while the gate is open (the caller drops the target otherwise).  With one
        face in view that face is the target.
        """
        if not faces or not self.gate.authorized:
            return None
        if self._best is None:
            return max(faces, key=lambda f: f.area_frac) if len(faces) == 1 else None
        bx, by = self._best.cx, self._best.cy
        best = min(faces, key=lambda f: (f.centre_norm[0] - bx) ** 2 + (f.centre_norm[1] - by) ** 2)
        dx = best.centre_norm[0] - bx
        dy = best.centre_norm[1] - by
        # 0.25 of the frame: a face cannot cross a quarter of the image between two face
        # detections (133 ms apart at 30 fps) unless it is a different face.
        if dx * dx + dy * dy > 0.25 ** 2:
            return None
        return best
