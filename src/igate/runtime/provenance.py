"""Command provenance in the flight step (issue 16): who is in view, who is the operator, whose hand.

:class:`TrackProvenance` is the stateful stage :class:`igate.runtime.step.FlightStep`
drives once per frame (and once per 10 Hz tick).  It only assembles the pure parts:

* face tracks and hand tracks (:mod:`igate.perception.tracks`, scipy's
  ``linear_sum_assignment``), updated on the frames where their detector ran;
* one classifier per hand track (a copy of the armed classifier, reset: the rule's EMA,
  its :class:`~igate.gesture.pose.PoseHysteresis` and hold timers never blend two
  hands), fed that track's readings; a coasting track gets ``None`` like a frame
  without a hand did before;
* the embedder's scores (:class:`igate.identity.live.EmbedScore`) routed to the face
  track whose detection was cropped — matched by the detection's frame ``seq`` and its
  box centre — and applied per track (:class:`igate.identity.tracks.TrackIdentity`:
  per-track Schmitt gates, Δmax 0.35 s, one operator track, re-verification bound);
* hand → person binding (:func:`igate.binding.bind_hands`) on every hand frame, with
  MediaPipe Pose run only for hand tracks not yet bound (:func:`igate.binding.pose_due`);
* the arbiter's reading: :meth:`TrackProvenance.reading` picks the gesture the arbiter
  sees and whether its hand is bound to the operator's track *now* (``hand_bound``).

Choices where the issue is silent (fail closed):

* Two of the operator's hands with *different* vocabulary readings at once is
  ambiguous: no command (``hand_bound = False``, detail ``conflicting_operator_hands``).
* When no hand is admitted, the arbiter still sees the freshest vocabulary reading of
  any hand, with ``hand_bound = False``: it never commands, and the decision says
  ``hand_not_bound`` when nothing else acts.
* A score whose detection cannot be matched to a face track (its track ended, or its
  frame is older than the last 16 face updates) authorizes nothing.

**A binding does not survive a change of who its face track is.**  Binding's temporal rule
(:mod:`igate.binding`, rule 2) keeps a hand's binding while both tracks live; identity rides
on the face track separately (:mod:`igate.identity.tracks`).  So a hand bound to a face track
while that track was not the operator's (a bystander's, before a tracker merge or a slow
Schmitt rise made it hers) would keep that binding and command.  Here a hand's binding to a
face track is kept only while that track's operator status (``operator_track_id == it``) is
what it was when the binding was made: when a face track becomes, or stops being, the
operator's, every binding to it is dropped at once (the arbiter's next reading included, on a
tick too) and must be re-derived from fresh evidence, geometry and body evidence (Pose due at
once on the next hand frame): until then no command (``hand_not_bound``, the hand's binding
detail ``rebind_after_identity_change``).  Evidence from the body-evidence worker computed on a
frame submitted before the change binds nothing to that face after it (an epoch count of
status changes travels with the job).  The state lives here, in the shell:
:func:`igate.binding.bind_hands` stays pure.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

from igate.binding import (
    D_AMBIGUOUS,
    D_NEEDS_BODY,
    R_NOT_BOUND,
    BindResult,
    FaceRef,
    HandRef,
    admit,
    bind_hands,
    pose_due,
)
from igate.gesture.labels import GESTURES, NONE
from igate.gesture.prediction import GestureClassifier, GesturePrediction
from igate.identity.tracks import IdentityState, TrackIdentity, TrackScore
from igate.perception.evidence import gather_evidence
from igate.perception.tracks import Track, Tracker, face_tracker, hand_tracker
from igate.perception.types import FaceDetection, HandReading

__all__ = ["HandView", "ProvenanceReading", "TrackProvenance"]

# Face updates whose detection -> track assignment is kept for routing scores: faces run
# every 4th frame, so 16 updates are ~2 s at 30 fps, longer than any embedder latency
# that still passes Δmax = 0.35 s.
_ASSIGNMENT_HISTORY = 16

# The binding detail of a hand whose binding an identity change dropped, while it waits for
# fresh body evidence (module docstring).
D_REBIND = "rebind_after_identity_change"


@dataclass(frozen=True)
class HandView:
    """One hand track on the latest hand frame (record-ready)."""

    track_id: int
    label: str
    face_track_id: int | None
    score: float
    reason: str  # R_BOUND | R_NOT_BOUND (binding's own reasons)
    detail: str


@dataclass(frozen=True)
class ProvenanceReading:
    """What the arbiter takes from provenance on one step."""

    gesture: str  # a vocabulary label, OTHER, or none
    gesture_t_s: float | None
    hand_bound: bool  # the reading's hand is bound to the operator's track now
    hand_track_id: int | None
    face_track_id: int | None
    detail: str  # "" when admitted; else why not (hand_not_bound, hand_not_operator, ...)


class TrackProvenance:
    """Face/hand tracks, per-track identity, per-track classifiers and binding (module docstring)."""

    def __init__(self, cfg: Any, *, classifier: GestureClassifier, pose: Any | None = None,
                 pose_factory: Any | None = None, face_detector: Any | None = None,
                 recheck: Any | None = None, body: Any | None = None) -> None:
        self.cfg = cfg
        self._prototype = classifier
        self.faces: Tracker[FaceDetection] = face_tracker(cfg.tracking)
        self.hands: Tracker[HandReading] | None = None
        self._hands_wh: tuple[int, int] | None = None
        self.identity = TrackIdentity.from_config(cfg)
        self.state: IdentityState = IdentityState(operator_track_id=None, reason="no_operator", tracks=(),
                                                  changed=False)
        self._seen_faces: tuple[Track[FaceDetection], ...] = ()
        self._assign: list[tuple[int, list[tuple[float, float, int]]]] = []  # (seq, [(cx, cy, track id)])
        self._bound: dict[int, int] = {}
        # Operator-status changes of face tracks (module docstring): a count, the count at each
        # face track's latest change, and the hand tracks whose binding a change dropped.
        self._status_epoch = 0
        self._face_status_epoch: dict[int, int] = {}
        self._rebind: set[int] = set()
        self._views: tuple[HandView, ...] = ()
        self._preds: dict[int, tuple[GesturePrediction, int | None]] = {}  # hand track -> (latest, bound face)
        self._pose = pose
        self._pose_factory = pose_factory
        self.pose_calls = 0
        # The close-up face re-check of binding (igate.perception.pose.faces_near): faces
        # around each candidate face that no track has.  ``recheck(image_bgr, face) ->
        # [FaceRef]`` overrides it (tests); without either, no re-check evidence exists and
        # (binding.face_recheck_fw > 0) no new binding forms: fail closed.
        # The follow hold (see follow_authorized): when the operator's track ENDS (a detection
        # gap, e.g. the aircraft climbed past her face), the follow may keep its last box.
        self._op_face: FaceDetection | None = None
        self._op_lost_t: float | None = None
        self._face_detector = face_detector
        self._hidden_detector: Any = None  # built at the first re-check (perception.pose.hidden_face_detector)
        self._recheck = recheck
        self.recheck_calls = 0
        # Live flights: body evidence off the loop (igate.runtime.body_evidence); None: inline
        # (replays and tests, reproducible frame by frame).
        self._body = body
        self.body_errors: list[str] = []
        # Live: the worker's latest verdict on a hand track it did not bind (pose_ambiguous,
        # pose_no_match, unseen_face_in_reach, ...).  Logged as the hand's binding detail while
        # the frame's own (geometry-only) answer is still "needs body evidence": without it the
        # log said ambiguous_geometry on every frame of an operator's gesture that Pose had in
        # fact judged ambiguous (2026-12-18 demo), where a replay binding inline says why.
        self._verdict: dict[int, str] = {}

    # ------------------------------------------------------------------ hands

    def on_hands(self, hands: Sequence[HandReading], *, image_wh_px: tuple[int, int], t_rx: float,
                 classify_ms: list[float]) -> None:
        """Update hand tracks and their classifiers on a frame where Hands ran."""
        if self.hands is None or self._hands_wh != image_wh_px:
            self.hands, self._hands_wh = hand_tracker(self.cfg.tracking, image_wh_px=image_wh_px), image_wh_px
            self._preds.clear()
        up = self.hands.update(list(hands), now=t_rx)
        for tid, _ in up.ended:
            self._preds.pop(tid, None)
            self._bound.pop(tid, None)
            self._rebind.discard(tid)
        seen = {t.id for t in up.seen}
        for tr in up.tracks:
            clf = tr.state.get("classifier")
            if clf is None:
                clf = copy.deepcopy(self._prototype)  # a fresh state per hand track, never blended
                clf.reset()
                tr.state["classifier"] = clf
            t0 = time.perf_counter()
            pred = clf.update(tr.last if tr.id in seen else None, t_s=t_rx)
            classify_ms.append((time.perf_counter() - t0) * 1000.0)
            tr.state["prediction"] = pred

    def bind(self, image_bgr: Any, *, t_rx: float) -> tuple[HandView, ...]:
        """Bind the hand tracks seen on this hand frame to the faces seen on the latest face update."""
        if self.hands is None or self._hands_wh is None:
            self._views = ()
            return ()
        live_faces = {t.id for t in self.faces.tracks}
        faces = [FaceRef.from_track(t) for t in self._seen_faces if t.id in live_faces]
        seen_hands = [t for t in self.hands.tracks if t.last_t == t_rx]
        hrefs = [HandRef.from_track(t, self._hands_wh) for t in seen_hands]
        self._absorb_body_evidence()
        res = bind_hands(hrefs, faces, cfg=self.cfg.binding, previous=self._bound)
        if res.pose_needed and image_bgr is not None:
            res = self._with_pose(res, hrefs, faces, seen_hands, image_bgr, t_rx)
        self._bound = res.as_previous()
        views = []
        by_id = {t.id: t for t in seen_hands}
        live_hands = {t.id for t in self.hands.tracks}
        for tid in [t for t in self._verdict if t not in live_hands]:
            del self._verdict[tid]
        for h in hrefs:
            b = res.of(h.track_id)
            pred: GesturePrediction | None = by_id[h.track_id].state.get("prediction")
            face = b.face_track_id if b is not None else None
            detail = b.detail if b is not None else "no_binding"
            if face is not None:
                self._rebind.discard(h.track_id)
                self._verdict.pop(h.track_id, None)
            elif h.track_id in self._rebind and detail in (D_NEEDS_BODY, D_AMBIGUOUS):
                detail = D_REBIND  # still waiting for the evidence an identity change asked for
            elif detail in (D_NEEDS_BODY, D_AMBIGUOUS) and h.track_id in self._verdict:
                detail = self._verdict[h.track_id]  # what body evidence said last (worker)
            views.append(HandView(track_id=h.track_id, label=pred.label if pred is not None else NONE,
                                  face_track_id=face, score=b.score if b is not None else 0.0,
                                  reason=b.reason if b is not None else R_NOT_BOUND, detail=detail))
            if pred is not None:
                self._preds[h.track_id] = (pred, face)
        for tid in [t for t in self._preds if t not in by_id]:
            # coasting hand tracks: their classifier read "none" this frame (on_hands)
            tr = next((t for t in self.hands.tracks if t.id == tid), None)
            p = tr.state.get("prediction") if tr is not None else None
            if p is None:
                del self._preds[tid]
            else:
                self._preds[tid] = (p, None)
        self._views = tuple(views)
        return self._views

    def _with_pose(self, res: BindResult, hrefs: list[HandRef], faces: list[FaceRef], seen_hands: list[Track[Any]],
                   image_bgr: Any, t_rx: float) -> BindResult:
        due = False
        for tr in seen_hands:
            b = res.of(tr.id)
            if b is not None and not b.bound and pose_due(tr.state.get("pose_try_t"), now=t_rx, cfg=self.cfg.binding):
                tr.state["pose_try_t"] = t_rx
                due = True
        if not due:
            return res
        if self._body is not None:
            from igate.runtime.body_evidence import BodyJob  # noqa: PLC0415

            # Off the loop: the hand stays unbound (no command) until the evidence is back.
            self._body.submit(BodyJob(t_rx=t_rx, image_bgr=image_bgr.copy(), hands=tuple(hrefs), faces=tuple(faces),
                                      pose_faces=tuple(res.pose_needed),
                                      recheck_faces=tuple(res.recheck_needed),
                                      status_epoch=self._status_epoch))
            return res
        probe = self._pose_probe()
        if probe is None:
            return res
        need_recheck = res.recheck_needed
        got = gather_evidence(image_bgr, hrefs, faces, cfg=self.cfg.binding, probe=probe,
                              recheck=self._recheck_fn(faces) if need_recheck else None,
                              pose_faces=res.pose_needed, recheck_faces=need_recheck, previous=self._bound)
        self.pose_calls += got.pose_calls
        self.recheck_calls += got.recheck_calls
        return got.result

    def _absorb_body_evidence(self) -> None:
        """Adopt the worker's pose bindings as the hand tracks' previous bindings.

        Only while both tracks still live: the next :func:`bind_hands` keeps a binding only
        when its face is still a candidate for the hand (the temporal rule), so evidence from
        a frame ~0.1-0.5 s old binds nothing the present frame contradicts.  And only when the
        face track's operator status has not changed since the job was submitted: evidence
        from before a change binds nothing after it (module docstring).
        """
        if self._body is None:
            return
        live_hands = {t.id for t in self.hands.tracks} if self.hands is not None else set()
        live_faces = {t.id for t in self.faces.tracks}
        for r in self._body.poll():
            self.pose_calls += r.pose_calls
            self.recheck_calls += r.recheck_calls
            if r.error is not None:
                self.body_errors.append(r.error)
                continue
            for b in r.result.bindings:
                if not b.bound and b.hand_track_id in live_hands:
                    self._verdict[b.hand_track_id] = b.detail
                    continue
                if not (b.bound and b.hand_track_id in live_hands and b.face_track_id in live_faces):
                    continue
                self._verdict.pop(b.hand_track_id, None)
                if r.job.status_epoch is None or self._face_status_epoch.get(b.face_track_id, 0) > r.job.status_epoch:
                    self._rebind.add(b.hand_track_id)  # evidence from before the change: the next job decides
                    continue
                self._bound.setdefault(b.hand_track_id, b.face_track_id)

    def _recheck_fn(self, faces: Sequence[FaceRef]) -> Any | None:
        if self._recheck is not None:
            return self._recheck
        if self._face_detector is None:
            return None
        from igate.perception.pose import faces_near, recheck_geometry

        det = self._face_detector
        if self._hidden_detector is None and self.cfg.binding.face_recheck_hidden_fw > 0:
            from igate.perception.pose import hidden_face_detector  # noqa: PLC0415

            self._hidden_detector = hidden_face_detector()
        hid = self._hidden_detector
        geo = recheck_geometry(self.cfg)
        return lambda image_bgr, face: faces_near(det, image_bgr, face, self.cfg.binding, tracked=faces, hidden_detector=hid,
                                                  geometry=geo)

    def _pose_probe(self) -> Any | None:
        if self._pose is None and self._pose_factory is not None and self.cfg.binding.pose_enabled:
            self._pose = self._pose_factory()
        return self._pose

    # ------------------------------------------------------------------ faces and identity

    def on_faces(self, faces: Sequence[FaceDetection], *, seq: int, t_rx: float) -> None:
        """Update face tracks on a frame where face detection ran (after the face filter)."""
        up = self.faces.update(list(faces), now=t_rx)
        self._seen_faces = up.seen
        self._assign.append((seq, [(f.centre_norm[0], f.centre_norm[1], tid) for f, tid in zip(faces, up.assignment)]))
        del self._assign[:-_ASSIGNMENT_HISTORY]

    def on_scores(self, scores: Iterable[Any], *, now: float) -> IdentityState:
        """Apply the embedder's scores (EmbedScore-like: det_seq, det_cx, det_cy, det_t_rx, score) per track."""
        prev_op = self.identity.operator_track_id
        self.faces.expire(now)
        ts: list[TrackScore] = []
        for s in scores:
            tid = self.track_of(int(s.det_seq), float(s.det_cx), float(s.det_cy))
            if tid is not None:
                ts.append(TrackScore(tid, float(s.score), float(s.det_t_rx), int(s.det_seq)))
        live = [t.id for t in self.faces.tracks]
        self.state = self.identity.update(live_track_ids=live, scores=ts, now=now)
        op = self.state.operator_track_id
        if op != prev_op:
            self._operator_status_changed({f for f in (prev_op, op) if f is not None})
        if op is not None:
            self._op_face, self._op_lost_t = self.operator_face(), None
        elif prev_op is not None:
            # Her track ended (not closed by low scores, not ambiguous): the follow hold starts.
            self._op_lost_t = now if prev_op not in live and self.state.reason != "ambiguous_operator" else None
            if self._op_lost_t is None:
                self._op_face = None
        return self.state

    def _operator_status_changed(self, face_ids: set[int]) -> None:
        """These face tracks became, or stopped being, the operator's: drop every binding to them.

        The hands must be re-bound from fresh evidence (module docstring); their Pose is due at
        once (``pose_try_t`` cleared, also for every unbound hand: a worker job in flight from
        before the change will not be adopted), so the operator's own hand waits one
        body-evidence pass, not the retry interval (``binding.pose_retry_s``, 0.5 s).
        """
        self._status_epoch += 1
        for f in face_ids:
            self._face_status_epoch[f] = self._status_epoch
        bound_to = {h: f for h, (_, f) in self._preds.items() if f in face_ids}
        bound_to.update({h: f for h, f in self._bound.items() if f in face_ids})
        dropped = set(bound_to)
        for h in dropped:
            self._bound.pop(h, None)
            if h in self._preds:
                self._preds[h] = (self._preds[h][0], None)
        # The detail names the change only where the face track lives on: a binding to a track that
        # ended is gone anyway (binding's temporal rule), and says so (needs_body_evidence, ...).
        live = {t.id for t in self.faces.tracks}
        self._rebind |= {h for h, f in bound_to.items() if f in live}
        if self.hands is not None:
            # Dropped hands, and unbound ones whose evidence (a worker job) may still be on its
            # way from before the change and will not be adopted: Pose is due at once.
            for tr in self.hands.tracks:
                if tr.id in dropped or tr.id not in self._bound:
                    tr.state["pose_try_t"] = None

    def follow_authorized(self, now: float) -> bool:
        """a_t for FACE_FOLLOW: the operator's track lives, or it ENDED at most
        ``identity.gate_absence_close_s`` (2.0 s, the paper's absence close) ago and no track
        is authorized since.  Never for gestures: a hand is admitted only while it is bound to
        the live operator track (:meth:`reading`), so nothing carries over to a hand that
        appears after she left.  The hold lets the follow bring the aircraft back to her last
        box (bounded again by ``control.face_hold_s``) after a climb took her out of view."""
        if self.state.operator_track_id is not None:
            return True
        if self._op_lost_t is None or self.state.reason == "ambiguous_operator":
            return False
        return now - self._op_lost_t <= self.cfg.identity.gate_absence_close_s

    def follow_face(self, now: float) -> FaceDetection | None:
        """The box the follow steers to: the operator track's latest, or its last during the hold."""
        if self.state.operator_track_id is not None:
            return self.operator_face()
        return self._op_face if self.follow_authorized(now) else None

    def track_of(self, seq: int, cx: float, cy: float) -> int | None:
        for s, dets in reversed(self._assign):
            if s == seq:
                best = min(dets, key=lambda d: (d[0] - cx) ** 2 + (d[1] - cy) ** 2, default=None)
                # the same detection: the centre is copied, so any real distance is another face
                if best is not None and (best[0] - cx) ** 2 + (best[1] - cy) ** 2 <= 1e-8:
                    return best[2]
                return None
        return None

    def operator_face(self) -> FaceDetection | None:
        """The operator track's latest detection (the follow target), None without an operator."""
        op = self.state.operator_track_id
        if op is None:
            return None
        for t in self.faces.tracks:
            if t.id == op:
                return t.last
        return None

    # ------------------------------------------------------------------ the arbiter's reading

    def reading(self) -> ProvenanceReading:
        op = self.state.operator_track_id
        admitted: list[tuple[GesturePrediction, int]] = []
        others: list[tuple[GesturePrediction, int, str]] = []
        any_pred: list[tuple[GesturePrediction, int]] = []
        for tid, (p, face) in self._preds.items():
            any_pred.append((p, tid))
            if p.label not in GESTURES:
                continue
            why = admit(_Bound(face), op)
            if why is None:
                admitted.append((p, tid))
            else:
                others.append((p, tid, why))
        if admitted:
            labels = {p.label for p, _ in admitted}
            p, tid = max(admitted, key=lambda x: x[0].t_s)
            if len(labels) > 1:
                return ProvenanceReading(p.label, p.t_s, False, tid, op, "conflicting_operator_hands")
            return ProvenanceReading(p.label, p.t_s, True, tid, op, "")
        if others:
            p, tid, why = max(others, key=lambda x: x[0].t_s)
            return ProvenanceReading(p.label, p.t_s, False, tid, self._preds[tid][1], why)
        if any_pred:
            p, tid = max(any_pred, key=lambda x: x[0].t_s)
            if p.label != NONE:
                return ProvenanceReading(p.label, p.t_s, False, tid, self._preds[tid][1], "not_a_gesture")
        return ProvenanceReading(NONE, None, False, None, None, "no_hand")

    def prediction_of(self, hand_track_id: int) -> GesturePrediction | None:
        got = self._preds.get(hand_track_id)
        return got[0] if got is not None else None

    @property
    def views(self) -> tuple[HandView, ...]:
        return self._views

    def close(self) -> None:
        if self._pose is not None and hasattr(self._pose, "close"):
            self._pose.close()
        self._pose = None
        if self._hidden_detector is not None:
            self._hidden_detector.close()
            self._hidden_detector = None
        if self._body is not None:
            self._body.close()
            self._body = None


@dataclass(frozen=True)
class _Bound:
    """The minimum of a Binding that :func:`igate.binding.admit` reads."""

    face_track_id: int | None

    @property
    def bound(self) -> bool:
        return self.face_track_id is not None
