"""The flight step: one frame's path, pure of threads, sockets and files (issue 15.1).

A newcomer reads one frame's path here, top to bottom, in :meth:`FlightStep.on_frame`:

    source (a FrameRead, igate.frames)
      → perception   (hands every 2nd frame, faces every 4th: igate.perception.pipeline)
      → gesture      (the classifier's label for the hand: igate.gesture)
      → identity     (faces → embedder scores → Schmitt gate a_t: igate.identity.live)
      → binding      (which hand may command: igate.runtime.provenance — face and hand tracks,
                      identity per track, hand → person binding; issue 16)
      → arbiter      (mode, command, reason: igate.control.arbiter, a pure function)
      → setpoint     (the RC command for the sender, with its time)

and returns typed records (:class:`StepRecords`): the ``frames`` row
(:class:`FrameRecord`), the ``decisions`` row (:class:`DecisionRecord`), the setpoint,
and the identity update (the ``embeds`` rows).  :meth:`FlightStep.on_tick` is the same
without a frame (the 10 Hz arbiter tick, so timeouts fire).  Telemetry comes in as a
:class:`Telemetry` snapshot; the setpoint time is stamped from the injected clock
(or given: ``igate replay`` passes the recorded one).

The shell around it (:class:`igate.runtime.session.FlightSession`: the loop, the RC
sender, landing and operator threads, the run writer) hands the setpoint to the
sender, submits the frame's faces to the embedder *after* that (off the
camera-to-command path), and writes the rows from the records' ``to_record()``.
``igate fly``, ``igate demo`` and ``igate replay`` all drive this one class.

Command provenance (issue 16, ``provenance="track"``, every flight): all faces and
up to ``perception.max_num_hands`` hands per frame become face and hand tracks; each
hand track has its own classifier state; the embedder's scores go to the face track
they were cropped from and identity is per track (one operator track); each hand is
bound to at most one face track; the arbiter commands a gesture only from a hand
bound to the operator's track, and a_t = 1 ("hand_not_bound" otherwise).  The identity
stage's frame gate only scores crops; a_t is "one live track is the operator's".
``provenance="presence"`` (a_t alone, :class:`PresenceBinding`) exists only so that
``igate replay`` reproduces runs recorded before schema 3.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Any

from igate.clock import Clock
from igate.config import Config
from igate.control.arbiter import ArbiterState, Decision, arbitrate
from igate.control.inputs import ArbiterInputs, FaceTarget
from igate.frames import FrameRead
from igate.gesture.labels import NONE as NO_GESTURE
from igate.gesture.prediction import GestureClassifier, GesturePrediction
from igate.identity.gate import GateState
from igate.identity.live import EmbedScore, IdentityStepper, IdentityUpdate
from igate.perception.face_filter import FaceFilterParams, filter_faces
from igate.perception.pipeline import Perception, PerceptionResult
from igate.perception.types import FaceDetection, HandReading
from igate.runtime.provenance import HandView, ProvenanceReading, TrackProvenance


def _ms(t0: float, t1: float) -> float:
    return (t1 - t0) * 1000.0


@dataclass(frozen=True)
class Telemetry:
    """What the arbiter takes from the aircraft on one step (None: no telemetry)."""

    battery_pct: float | None
    t_rx: float | None
    airborne: bool


@dataclass(frozen=True)
class Setpoint:
    roll: int
    pitch: int
    throttle: int
    yaw: int
    t_setpoint: float


@dataclass
class FrameRecord:
    """The ``frames`` row of one consumed frame (columns: igate.runlog.schema)."""

    fields: dict[str, Any]

    def to_record(self) -> dict[str, Any]:
        return dict(self.fields)


# Decision field -> decisions column (the run schema names; Decision.to_record's names
# are the arbiter's own).
_DECISION_COLUMNS = (
    ("mode", "mode"), ("previous_mode", "prev_mode"), ("candidate", "candidate_mode"),
    ("reason_code", "reason"), ("reason_text", "reason_text"),
    ("rc_roll", "cmd_lr"), ("rc_pitch", "cmd_fb"), ("rc_throttle", "cmd_ud"), ("rc_yaw", "cmd_yaw"),
    ("authorized_now", "authorized"), ("gesture", "gesture"), ("battery_pct", "battery_pct"),
    ("battery_failsafe_pct", "failsafe_threshold_pct"),
)


@dataclass(frozen=True)
class DecisionRecord:
    """The ``decisions`` row of one arbiter evaluation."""

    decision: Decision
    t_setpoint: float
    source: str  # "frame" | "tick"
    seq: int | None
    t_rx: float | None
    telemetry: Telemetry
    provenance: ProvenanceReading | None = None  # None: a presence-era replay

    def to_record(self) -> dict[str, Any]:
        d = self.decision.to_record()
        row: dict[str, Any] = {
            "t": self.t_setpoint, "source": self.source, "seq": self.seq, "t_rx": self.t_rx,
            "camera_to_command_ms": _ms(self.t_rx, self.t_setpoint) if self.t_rx is not None else None,
        }
        row.update({col: d[f] for f, col in _DECISION_COLUMNS})
        row["telemetry_t_rx"] = self.telemetry.t_rx
        row["airborne"] = bool(self.telemetry.airborne)
        pv = self.provenance
        if pv is not None:  # issue 16: whose hand the decision's gesture reading came from
            row["gesture_hand_track"] = pv.hand_track_id
            row["gesture_face_track"] = pv.face_track_id
            row["hand_bound"] = pv.hand_bound if pv.hand_track_id is not None else None
            row["hand_detail"] = pv.detail or None
        return row


@dataclass(frozen=True)
class BindingResult:
    """Which hand may command on this step.  ``admitted``: a gesture from it may pass."""

    admitted: bool
    hand: HandReading | None
    reason: str


class PresenceBinding:
    """Today's rule (paper §III): operator *presence* — a hand is admitted while a_t = 1.

    The seam for issue 16: a binding of each hand track to a face track (geometry,
    body evidence, time) replaces this; it returns ``admitted`` for the hand bound to
    the operator's track with margin and a reason code (e.g. ``hand_not_bound``).
    """

    def bind(self, hand: HandReading | None, faces: tuple[FaceDetection, ...], gate: GateState) -> BindingResult:
        return BindingResult(admitted=bool(gate.authorized), hand=hand, reason="presence")


@dataclass
class StepRecords:
    """Everything one step produced (the shell writes and sends it)."""

    decision: Decision
    decision_record: DecisionRecord
    setpoint: Setpoint
    gate: GateState
    identity: IdentityUpdate
    frame_record: FrameRecord | None = None  # None on a tick
    read: FrameRead | None = None
    perception: PerceptionResult | None = None
    prediction: GesturePrediction | None = None
    embeds: list[EmbedScore] = field(default_factory=list)


class FlightStep:
    """Perception → gesture → identity → binding → arbiter → setpoint, once per step."""

    def __init__(self, cfg: Config, *, clock: Clock, perception: Perception, classifier: GestureClassifier,
                 classifier_name: str, identity: IdentityStepper | None, t_start: float,
                 expect_telemetry: bool, binding: PresenceBinding | None = None,
                 provenance: str = "track", pose_factory: Any | None = None,
                 recheck: Any | None = None, body: Any | None = None) -> None:
        self.control = cfg.control
        self.perception_cfg = cfg.perception
        self.face_filter = FaceFilterParams.from_config(cfg.perception)
        self._prev_auth = False
        self._recent_hands: tuple[HandReading, ...] = ()
        self.clock = clock
        self.perception = perception
        self.classifier = classifier
        self.classifier_name = classifier_name
        self.identity = identity
        self.binding = binding or PresenceBinding()
        # Issue 16: "track" (command provenance: tracks, identity per track, hand -> person
        # binding) in every flight; "presence" (paper §III, a_t alone) only to replay a run
        # recorded before binding existed (schema < 3), so its decisions reproduce exactly.
        if provenance not in ("track", "presence"):
            raise ValueError(f"FlightStep: provenance must be 'track' or 'presence', got {provenance!r}")
        self.provenance: TrackProvenance | None = None
        if provenance == "track":
            self.provenance = TrackProvenance(cfg, classifier=classifier,
                                              pose_factory=pose_factory if pose_factory is not None else _pose_probe,
                                              face_detector=getattr(perception, "face_detector", None),
                                              recheck=recheck, body=body)
        self.state = ArbiterState.from_config(t_start, cfg.control, expect_telemetry=expect_telemetry)
        self.step_index = 0
        self.last_seq: int | None = None
        self._last_pred: GesturePrediction | None = None
        self._hand_seen_t: float | None = None
        self._face_seen_t: float | None = None
        self._face_count = 0
        self._follow: FaceTarget | None = None
        self._video_t: float | None = None
        self._recent_hands: tuple[HandReading, ...] = ()  # the face-on-hand filter's hands (issue 17)

    # ------------------------------------------------------------------ the path of a frame

    def on_frame(self, read: FrameRead, telemetry: Telemetry, *, t_setpoint: float | None = None) -> StepRecords:
        frame = read.frame
        now = read.t_consumed
        dropped = 0 if self.last_seq is None else max(0, frame.seq - self.last_seq - 1)
        self.last_seq = frame.seq
        self._video_t = frame.t_rx
        # perception
        pr = self.perception.process(frame)
        row: dict[str, Any] = {
            "seq": frame.seq, "consumed_index": pr.index, "t_rx": frame.t_rx, "t_consume": now,
            "frame_age_ms": read.age_s * 1000.0, "decode_ms": frame.decode_ms, "dropped_before": dropped,
            "hands_ran": pr.hands.ran, "faces_ran": pr.faces.ran,
        }
        # gesture (per hand track when provenance runs; else the first hand, presence-era replay)
        pred = None
        prov = self.provenance
        if pr.hands.ran:
            hand = pr.hand
            row["hand_ms"] = pr.hands.cost_ms
            row["n_hands"] = len(pr.hands.hands)
            self._recent_hands = tuple(pr.hands.hands)  # issue 17: face-on-hand filter
            if prov is not None:
                h_img, w_img = frame.image_bgr.shape[:2]
                costs: list[float] = []
                prov.on_hands(pr.hands.hands, image_wh_px=(int(w_img), int(h_img)), t_rx=frame.t_rx,
                              classify_ms=costs)
                row[f"{self.classifier_name}_ms"] = sum(costs)
            else:
                t0 = time.perf_counter()
                pred = self.classifier.update(hand, t_s=frame.t_rx)
                row[f"{self.classifier_name}_ms"] = (time.perf_counter() - t0) * 1000.0
                self._last_pred = pred
                row["gesture"] = pred.label
                row["gesture_confidence"] = pred.confidence
                row["gesture_reason"] = pred.reason  # issue 17: why a hand read OTHER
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
            # issue 17: a face detection on a hand, or without face geometry, is not embedded
            kept = filter_faces(faces, self._recent_hands, params=self.face_filter)
            faces, row["faces_rejected"] = kept.kept, kept.n_rejected
            self._face_count = len(faces)
            if prov is not None:
                prov.on_faces(faces, seq=frame.seq, t_rx=frame.t_rx)
            if faces:
                self._face_seen_t = frame.t_rx
                big = max(faces, key=lambda f: f.area_frac)
                row["face_area_frac"] = big.area_frac
                row["face_cx"], row["face_cy"] = big.centre_norm
        # identity (the embedder's scores; per face track when provenance runs)
        gate, upd = self._identity(frame.image_bgr if faces else None, faces, now, seq=frame.seq)
        if self.identity is not None:
            row["embed_submitted"] = upd.submitted
            if gate.score is not None:
                row["similarity"] = gate.score
            if gate.detection_age_s is not None and gate.score is not None:
                row["detection_age_ms"] = gate.detection_age_s * 1000.0
            if upd.embed_ms is not None:
                row["embed_ms"] = upd.embed_ms
        # binding (every hand frame), then the arbiter and the setpoint
        if prov is not None:
            if pr.hands.ran:
                t0 = time.perf_counter()
                views = prov.bind(frame.image_bgr, t_rx=frame.t_rx)
                row["binding_ms"] = (time.perf_counter() - t0) * 1000.0
                _hand_columns(row, views, prov.state.operator_track_id)
                # The frame's gesture columns: the reading the arbiter takes (the operator's
                # hand first), else the first hand's; per-hand labels are in hand_gestures.
                rd = prov.reading()
                ids = [v.track_id for v in views]
                tid = rd.hand_track_id if rd.hand_track_id in ids else (ids[0] if ids else None)
                p0 = prov.prediction_of(tid) if tid is not None else None
                if p0 is not None:
                    pred = p0
                    row["gesture"] = p0.label
                    row["gesture_confidence"] = p0.confidence
                    row["gesture_reason"] = getattr(p0, "reason", None)
                else:
                    row["gesture"] = NO_GESTURE
            _face_columns(row, prov.state)
        row["authorized"] = gate.authorized
        row["gate_reason"] = gate.reason
        binding = self.binding.bind(pr.hand if pr.hands.ran else None, faces, gate)
        decision, rec, sp = self._decide(binding, telemetry, now, source="frame", read=read, t_setpoint=t_setpoint)
        return StepRecords(decision=decision, decision_record=rec, setpoint=sp, gate=gate, identity=upd,
                           frame_record=FrameRecord(row), read=read, perception=pr, prediction=pred,
                           embeds=list(upd.scores))

    def on_tick(self, now: float, telemetry: Telemetry) -> StepRecords:
        """An arbiter evaluation without a new frame (its setpoint time is ``now``)."""
        gate, upd = self._identity(None, (), now, seq=None)
        binding = self.binding.bind(None, (), gate)
        decision, rec, sp = self._decide(binding, telemetry, now, source="tick", read=None, t_setpoint=now)
        return StepRecords(decision=decision, decision_record=rec, setpoint=sp, gate=gate, identity=upd,
                           embeds=list(upd.scores))

    # ------------------------------------------------------------------ stages

    def _identity(self, image_bgr: Any, faces: tuple[FaceDetection, ...], now: float, *,
                  seq: int | None) -> tuple[GateState, IdentityUpdate]:
        ident = self.identity
        step = self.step_index
        self.step_index += 1
        if ident is None:
            if self.provenance is not None:
                self.provenance.on_scores((), now=now)  # tracks still end on gaps
            return GateState(authorized=False, score=None, n_faces=len(faces), n_fresh=0, detection_age_s=None,
                             reason="no_identity", below_run=0, last_scored_t_rx=None, changed=False), IdentityUpdate()
        gate, upd = ident.step(image_bgr, faces, now=now, step_index=step, seq=seq)
        prov = self.provenance
        if prov is not None:
            # Identity per face track: a_t is "one live track is the operator's"; the
            # frame-level gate above only scored the crops.
            st = prov.on_scores(upd.scores, now=now)
            auth = prov.follow_authorized(now)
            reason = st.reason if st.authorized or not auth else "operator_track_ended_hold"
            gate = replace(gate, authorized=auth, reason=reason, changed=auth != self._prev_auth)
            self._prev_auth = auth
            op = prov.follow_face(now)
            self._follow = FaceTarget.from_detection(op) if op is not None else None
            return gate, upd
        # The follow target: the embedding decides whether to follow, the box where.
        target = ident.follow_target(faces, now=now) if faces else None
        if target is not None:
            self._follow = FaceTarget.from_detection(target)
        elif faces == () and self._follow is not None and not gate.authorized:
            self._follow = None
        return gate, upd

    def _decide(self, binding: BindingResult, telemetry: Telemetry, now: float, *, source: str,
                read: FrameRead | None, t_setpoint: float | None) -> tuple[Decision, DecisionRecord, Setpoint]:
        p = self._last_pred
        gesture, gesture_t = NO_GESTURE, None
        hand_bound: bool | None = None
        reading: ProvenanceReading | None = None
        if self.provenance is not None:
            reading = self.provenance.reading()
            if reading.gesture != NO_GESTURE:
                gesture, gesture_t = reading.gesture, reading.gesture_t_s
            hand_bound = reading.hand_bound
        elif p is not None and p.label != NO_GESTURE:
            gesture, gesture_t = p.label, p.t_s
        battery = telemetry.battery_pct
        inputs = ArbiterInputs(
            battery_pct=None if battery is None else max(0.0, min(100.0, battery)),
            telemetry_t_s=telemetry.t_rx,
            video_t_s=self._video_t,
            airborne=telemetry.airborne,
            gesture=gesture,
            gesture_t_s=gesture_t,
            authorized_now=binding.admitted,
            hand_seen_t_s=self._hand_seen_t,
            face_seen_t_s=self._face_seen_t,
            face_count=self._face_count,
            follow_face=self._follow if binding.admitted else None,
            hand_bound=hand_bound,
        )
        decision, self.state = arbitrate(inputs, self.state, now, self.control)
        # A tick's setpoint time is its evaluation time; a frame's is when its command is
        # ready (after perception; the arbiter takes microseconds), or the recorded one.
        t = t_setpoint if t_setpoint is not None else self.clock.now()
        cmd = decision.command
        f = read.frame if read is not None else None
        rec = DecisionRecord(decision=decision, t_setpoint=t, source=source,
                             seq=f.seq if f is not None else None, t_rx=f.t_rx if f is not None else None,
                             telemetry=telemetry, provenance=reading)
        return decision, rec, Setpoint(roll=cmd.roll, pitch=cmd.pitch, throttle=cmd.throttle, yaw=cmd.yaw,
                                       t_setpoint=t)

    def close(self) -> None:
        """Release the MediaPipe Pose graph of binding, if one was built."""
        if self.provenance is not None:
            self.provenance.close()

    # ------------------------------------------------------------------ operator re-arm

    def rearm_failsafe(self, *, new_threshold_pct: float, now: float) -> float:
        """A new arming with a LOWER battery threshold; returns the old threshold."""
        from igate.control.arbiter import rearm_failsafe

        old = self.state.battery_failsafe_pct
        self.state = rearm_failsafe(self.state, new_threshold_pct=new_threshold_pct,
                                    now_s=max(now, self.state.last_tick_s or now))
        return float(old)


def _pose_probe() -> Any:
    """MediaPipe Pose for body evidence, built on the first hand that needs it."""
    from igate.perception.pose import PoseProbe

    return PoseProbe()


def _hand_columns(row: dict[str, Any], views: tuple[HandView, ...], operator: int | None) -> None:
    """The frames row's per-hand columns (issue 16): aligned ';'-separated lists, one entry per hand track."""
    row["hand_tracks"] = ";".join(str(v.track_id) for v in views)
    row["hand_face_tracks"] = ";".join("" if v.face_track_id is None else str(v.face_track_id) for v in views)
    row["hand_binding_scores"] = ";".join(f"{v.score:.3f}" for v in views)
    row["hand_binding_details"] = ";".join(v.detail for v in views)
    row["hand_gestures"] = ";".join(v.label for v in views)
    row["hands_bound"] = sum(v.face_track_id is not None for v in views)
    row["hands_unbound"] = sum(v.face_track_id is None for v in views)
    row["hands_operator"] = sum(operator is not None and v.face_track_id == operator for v in views)


def _face_columns(row: dict[str, Any], st: Any) -> None:
    """The frames row's per-face-track columns (issue 16): ids, this step's similarity, own gate."""
    row["face_tracks"] = ";".join(str(t.track_id) for t in st.tracks)
    row["face_track_similarity"] = ";".join("" if t.score is None else f"{t.score:.4f}" for t in st.tracks)
    row["face_track_authorized"] = ";".join("1" if t.authorized else "0" for t in st.tracks)
    row["operator_track"] = st.operator_track_id
