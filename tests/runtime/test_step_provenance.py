"""The flight step with command provenance (issue 16), pure: FlightStep.on_frame end to end.

Perception is a stand-in that returns given detections (the camera would be hardware);
everything after it is the real code: face/hand tracks, per-track RuleClassifier,
RecordedIdentityStep scores routed per track, TrackIdentity, bind_hands, the arbiter.
The hands are MediaPipe's own expected landmarks for ``pointing_up`` (shared golden
landmarks) placed on a 960x720 frame; Pose evidence is what Pose reports for the person
whose wrist it is (the chain test's stand-in: MediaPipe Pose itself is tested in
tests/test_binding.py on real photos).  Time advances by hand.  Cost: < 2 s.
"""

from __future__ import annotations

import numpy as np
import pytest
from shared_testdata import hand_at

from igate.binding import PoseEvidence
from igate.clock import ManualClock
from igate.config import Config
from igate.frames import Frame, FrameRead
from igate.gesture.labels import GESTURES
from igate.gesture.rule import RuleClassifier
from igate.identity.gate import SchmittGate
from igate.identity.live import RecordedIdentityStep
from igate.perception.pipeline import PerceptionResult
from igate.perception.types import FaceDetection, StageResult
from igate.runtime.step import FlightStep, Telemetry

W, H = 960, 720
FW = 80.0
OP, BY = (300.0, 200.0), (700.0, 200.0)
TEL = Telemetry(battery_pct=90.0, t_rx=None, airborne=True)


def face_at(c, *, seq, t) -> FaceDetection:
    x, y = (c[0] - FW / 2) / W, (c[1] - FW / 2) / H
    return FaceDetection(box_norm=(x, y, FW / W, FW / H), keypoints_norm=np.array(
        [[c[0] / W - 0.012, c[1] / H - 0.02], [c[0] / W + 0.012, c[1] / H - 0.02], [c[0] / W, c[1] / H],
         [c[0] / W, c[1] / H + 0.03], [c[0] / W - 0.035, c[1] / H], [c[0] / W + 0.035, c[1] / H]]),
        score=0.9, seq=seq, t_rx=t, image_w_px=W, image_h_px=H)


class _Perception:
    """Given detections per frame (what MediaPipe would have returned)."""

    def __init__(self) -> None:
        self.next: tuple[tuple, tuple] = ((), ())
        self.i = 0

    def process(self, frame: Frame) -> PerceptionResult:
        hands, faces = self.next
        self.i += 1
        return PerceptionResult(index=self.i - 1, frame_seq=frame.seq, t_rx=frame.t_rx,
                                hands=StageResult(True, 1.0, hands=hands), faces=StageResult(True, 1.0, faces=faces))


class _Pose:
    """Pose as it reports the person of ``face``: her head at her face, her wrist where her hand is."""

    def __init__(self, wrists: dict) -> None:
        self.wrists = wrists  # face centre -> wrist px of that person's raised hand

    def probe(self, image_bgr, face, cfg, *, other_faces=()):
        c = face.centre_px
        w = min(self.wrists.items(), key=lambda kv: np.hypot(kv[0][0] - c[0], kv[0][1] - c[1]))[1]
        return PoseEvidence(face.track_id, nose_px=c, wrists=((w[0], w[1], 0.99), (c[0] - 200, c[1] + 300, 0.9)),
                            elbows=((w[0], w[1] + 80), (c[0] - 200, c[1] + 380)),
                            head_px=(c, (c[0] + 15, c[1] - 10), (c[0] - 15, c[1] - 10), (c[0] + 10, c[1] + 20),
                                     (c[0] - 10, c[1] + 20)))

    def close(self) -> None:
        pass


def _run(pointing_up, *, people, hands_of, score_of, n=60, score_at=None, pose=None, steps=None):
    """people(k) -> [(centre, is_operator)], hands_of(k) -> [wrist px]; embeds scored every 4th frame.

    ``score_at(k, is_op)`` (default ``score_of(is_op)``): the score of the crop of frame k;
    ``pose(perception)`` builds the Pose stand-in (default: every person's wrist at her hand);
    ``steps``: a list that receives the FlightStep (to read its provenance counters)."""
    cfg = Config()
    perception = _Perception()
    # the recorded identity rows: one score per face on every 4th step (the worker's cadence)
    rows = []
    for k in range(n):
        if k % 4 == 1:
            for c, is_op in people(k - 1):
                sc = score_at(k - 1, is_op) if score_at is not None else score_of(is_op)
                rows.append({"step_index": k, "score": sc, "det_t_rx": (k - 1) / 30, "det_seq": k - 1,
                             "det_cx": c[0] / W, "det_cy": c[1] / H, "det_area_frac": None, "compute_ms": 90.0})
    ident = RecordedIdentityStep(rows, SchmittGate.from_config(cfg.identity))
    wrists = {c: w for k in range(n) for (c, _), w in zip(people(k), hands_of(k))}
    step = FlightStep(cfg, clock=ManualClock(start_s=0.0), perception=perception,
                      classifier=RuleClassifier.from_config(cfg.gesture), classifier_name="rule", identity=ident,
                      t_start=0.0, expect_telemetry=False,
                      pose_factory=(lambda: pose(perception)) if pose is not None else (lambda: _Pose(wrists)),
                      recheck=lambda image_bgr, face: [])  # nobody else close up: no face the tracks miss
    if steps is not None:
        steps.append(step)
    out = []
    for k in range(n):
        t = k / 30
        faces = tuple(face_at(c, seq=k, t=t) for c, _ in people(k))
        hands = tuple(hand_at(pointing_up, w, seq=k, t=t) for w in hands_of(k))
        perception.next = (hands, faces)
        read = FrameRead(Frame(seq=k, image_bgr=np.zeros((H, W, 3), np.uint8), t_rx=t, t_decoded=t, decode_ms=1.0),
                         age_s=0.0, t_consumed=t)
        out.append(step.on_frame(read, TEL, t_setpoint=t))
    return out


def _gesture(recs):
    """GESTURE decisions (the rule reads this static pointing hand as CENTER: a hover command)."""
    return [r for r in recs if str(r.decision.mode) == "GESTURE"]


def test_the_operator_alone_commands(pointing_up) -> None:
    recs = _run(pointing_up, people=lambda k: [(OP, True)], hands_of=lambda k: [(OP[0] + 100, OP[1] + 60)],
                score_of=lambda is_op: 0.97)
    g = _gesture(recs)
    assert len(g) >= 10 and all(r.decision.reason_code == "gesture" for r in g)
    d = recs[-1].decision_record.to_record()
    assert d["hand_bound"] is True and d["gesture_face_track"] == 1 and d["gesture"] in GESTURES
    f = recs[-1].frame_record.to_record()
    assert f["operator_track"] == 1 and f["hands_operator"] == 1 and f["face_track_authorized"] == "1"


def test_a_bystanders_hand_beside_the_operator_commands_nothing(pointing_up) -> None:
    recs = _run(pointing_up, people=lambda k: [(OP, True), (BY, False)],
                hands_of=lambda k: [(BY[0] + 100, BY[1] + 60)], score_of=lambda is_op: 0.97 if is_op else 0.4)
    assert recs[-1].gate.authorized  # the operator is authorized beside her (not vacuous)
    assert not _gesture(recs)
    last = recs[-1]
    d = last.decision_record.to_record()
    assert d["gesture"] in GESTURES and d["hand_bound"] is False and d["hand_detail"] == "hand_not_operator"
    f = last.frame_record.to_record()
    assert f["hand_face_tracks"] == "2" and f["operator_track"] == 1 and f["hands_operator"] == 0


def test_both_hands_in_view_only_the_operators_commands(pointing_up) -> None:
    recs = _run(pointing_up, people=lambda k: [(OP, True), (BY, False)],
                hands_of=lambda k: [(OP[0] + 100, OP[1] + 60), (BY[0] + 100, BY[1] + 60)],
                score_of=lambda is_op: 0.97 if is_op else 0.4)
    g = _gesture(recs)
    assert len(g) >= 10 and all(r.decision_record.to_record()["gesture_face_track"] == 1 for r in g)
    assert recs[-1].frame_record.to_record()["hands_bound"] == 2


def test_a_hand_after_the_operator_left_commands_nothing(pointing_up) -> None:
    # she is verified for 1 s, leaves; 0.5 s later a hand appears where hers was (within 2 s)
    recs = _run(pointing_up, people=lambda k: [(OP, True)] if k < 30 else [],
                hands_of=lambda k: [(OP[0] + 100, OP[1] + 60)] if k >= 45 else [],
                score_of=lambda is_op: 0.97, n=90)
    after = recs[45:]
    assert any(r.frame_record.to_record().get("n_hands") for r in after)
    assert not _gesture(after)
    assert all(r.decision_record.to_record()["hand_bound"] is not True for r in after)
    # once her track has ended (0.6 s face gap) the hand is nobody's: no operator track, the
    # reading is not bound; only the follow may still steer to her last box (the 2 s hold)
    gone = recs[52:]
    assert all(r.frame_record.to_record()["operator_track"] is None for r in gone)
    assert all(r.decision_record.to_record()["hand_bound"] is False for r in gone)
    assert {r.decision.reason_code for r in gone} <= {"hover_not_authorized", "hand_not_bound", "hover_waiting",
                                                      "face_follow"}


class _NobodyCloseUp:  # the close-up re-check's face detector: nobody else around her
    def detect(self, frame):
        return []


def _worker_flight(cfg, pose, hand_px, landmarks, *, scored_from_step):
    """A flight step whose body evidence runs on the real worker thread with ``pose`` (held on
    the test's latches), the operator's face scored 0.97 every 4th step from ``scored_from_step``:
    ``landmarks`` the hand's (the pointing photo's): (worker, step, frame(k) -> frame k's record)."""
    from igate.runtime.body_evidence import BodyEvidenceWorker

    worker = BodyEvidenceWorker(cfg, pose_factory=lambda: pose, face_detector_factory=_NobodyCloseUp)
    perception = _Perception()
    rows = [{"step_index": k, "score": 0.97, "det_t_rx": (k - 1) / 30, "det_seq": k - 1, "det_cx": OP[0] / W,
             "det_cy": OP[1] / H, "det_area_frac": None, "compute_ms": 90.0} for k in range(scored_from_step, 200, 4)]
    step = FlightStep(cfg, clock=ManualClock(start_s=0.0), perception=perception,
                      classifier=RuleClassifier.from_config(cfg.gesture), classifier_name="rule",
                      identity=RecordedIdentityStep(rows, SchmittGate.from_config(cfg.identity)), t_start=0.0,
                      expect_telemetry=False, recheck=lambda image_bgr, face: [], body=worker)

    def frame(k):
        t = k / 30
        perception.next = ((hand_at(landmarks, hand_px, seq=k, t=t),), (face_at(OP, seq=k, t=t),))
        read = FrameRead(Frame(seq=k, image_bgr=np.zeros((H, W, 3), np.uint8), t_rx=t, t_decoded=t, decode_ms=1.0),
                         age_s=0.0, t_consumed=t)
        return step.on_frame(read, TEL, t_setpoint=t)

    return worker, step, frame


def test_body_evidence_off_the_loop_binds_only_once_it_arrives(pointing_up) -> None:
    """Live flights run Pose on a worker thread (runtime/body_evidence.py): until its answer is
    back the operator's hand is unbound (no command); then the binding holds by the temporal
    rule.  The worker is held on a latch so the test decides when the evidence arrives."""
    import threading

    cfg = Config()
    release = threading.Event()
    hand_px = (OP[0] + 100, OP[1] + 60)

    class _HeldPose(_Pose):
        def probe(self, *a, **kw):
            assert release.wait(30.0), "the test never released the worker"
            return super().probe(*a, **kw)

    worker, step, frame = _worker_flight(cfg, _HeldPose({OP: hand_px}), hand_px, pointing_up, scored_from_step=1)

    try:
        before = [frame(k) for k in range(40)]
        assert worker.jobs_submitted >= 1
        assert not _gesture(before) and all(r.decision.mode != "GESTURE" for r in before)
        assert before[-1].gate.authorized  # she is authorized: only the missing evidence holds the command back
        release.set()
        assert worker.wait_idle(30.0)
        after = [frame(k) for k in range(40, 80)]
        g = _gesture(after)
        assert g and all(r.decision_record.to_record()["hand_bound"] is True for r in g)
        assert step.provenance.pose_calls >= 1
    finally:
        release.set()
        step.close()


def test_the_log_says_what_the_worker_judged_when_body_evidence_binds_nothing(pointing_up) -> None:
    """Live, a hand whose body evidence came back negative is logged with that verdict
    (here ``pose_no_match``: her Pose wrist hangs far from the hand), not with the frame's own
    geometry-only "needs body evidence" (the replay, binding inline, says the same); no command."""
    cfg = Config()
    hand_px = (OP[0] + 100, OP[1] + 60)
    worker, step, frame = _worker_flight(cfg, _Pose({OP: (OP[0] - 200, OP[1] + 300)}), hand_px, pointing_up,
                                         scored_from_step=1)
    try:
        first = [frame(k) for k in range(6)]
        assert worker.jobs_submitted >= 1 and worker.wait_idle(30.0)
        later = [frame(k) for k in range(6, 20)]
        details = [r.frame_record.to_record()["hand_binding_details"] for r in first + later]
        assert details[0] == "needs_body_evidence"  # before the worker answered
        assert details[-1] == "pose_no_match", details
        assert not _gesture(first + later)
    finally:
        step.close()


# ---------------------------------------------------------------- a binding does not survive an identity change

HAND = (OP[0] + 100, OP[1] + 60)  # her raised hand, right of her face
DOWN = (OP[0] - 200, OP[1] + 300)  # a wrist hanging at her side, nowhere near HAND


class _PoseByFrame(_Pose):
    """Pose whose answer depends on the frame: ``wrist_at(k)`` is where the person at OP has
    her wrist on frame k (``perception.i - 1``, the frame being processed)."""

    def __init__(self, perception, wrist_at) -> None:
        super().__init__({})
        self.perception, self.wrist_at, self.calls = perception, wrist_at, []

    def probe(self, image_bgr, face, cfg, *, other_faces=(), **kw):
        k = self.perception.i - 1
        self.calls.append(k)
        self.wrists = {face.centre_px: self.wrist_at(k)}
        return super().probe(image_bgr, face, cfg, other_faces=other_faces)


def _authorized_from(recs) -> int:
    return next(i for i, r in enumerate(recs) if r.frame_record.to_record()["operator_track"] is not None)


def test_a_hand_bound_before_its_face_track_became_the_operators_must_rebind(pointing_up) -> None:
    """A tracker merge: face track 1 held a bystander (her hand bound to it by Pose), then the
    operator takes the track over (its scores rise to tau_on) while the hand stays.  The temporal
    rule alone would keep the bystander's hand bound to what is now the operator's track and
    obey it; the fresh evidence (the person at that face now has her wrist at her side) does
    not bind it, so nothing commands.  Fails on the session-6 code (GESTURE from frame ~33)."""
    posed = []
    recs = _run(pointing_up, people=lambda k: [(OP, True)], hands_of=lambda k: [HAND], score_of=None,
                score_at=lambda k, is_op: 0.4 if k < 30 else 0.97, n=70,
                pose=lambda perc: posed.append(_PoseByFrame(perc, lambda k: HAND if k < 30 else DOWN)) or posed[-1])
    a = _authorized_from(recs)
    assert 30 <= a <= 36
    before = [r.frame_record.to_record() for r in recs[5:a]]
    assert all(f["hand_face_tracks"] == "1" for f in before)  # bound (to a track not yet the operator's)
    assert all(r.decision_record.to_record()["hand_detail"] == "hand_not_operator" for r in recs[5:a])
    after = recs[a:]
    assert all(r.gate.authorized for r in after)
    assert not _gesture(after)
    assert all(r.decision_record.to_record()["hand_bound"] is False for r in after)
    # her face is authorized, so the arbiter holds and then follows it; the gesture is refused as unbound
    assert all(r.decision_record.to_record()["hand_detail"] == "hand_not_bound" for r in after)
    details = {r.frame_record.to_record()["hand_binding_details"] for r in after}
    assert details <= {"pose_no_match", "rebind_after_identity_change"} and "rebind_after_identity_change" in details
    assert posed[0].calls[-1] >= a  # re-derived on frames after the change: Pose ran again


def test_the_operator_alone_rebinds_on_the_frame_she_is_authorized(pointing_up) -> None:
    """Her own hand, bound by Pose while her track was still closed (scores below tau_on), is
    re-bound from fresh evidence when the track becomes hers: inline (replays, manual clock) the
    Pose pass runs on that very frame, so her hand is admitted from it: no frame lost."""
    posed = []
    recs = _run(pointing_up, people=lambda k: [(OP, True)], hands_of=lambda k: [HAND], score_of=None,
                score_at=lambda k, is_op: 0.4 if k < 12 else 0.97, n=40,
                pose=lambda perc: posed.append(_PoseByFrame(perc, lambda k: HAND)) or posed[-1])
    a = _authorized_from(recs)
    assert 12 <= a <= 18
    assert recs[a - 1].frame_record.to_record()["hand_face_tracks"] == "1"  # bound before, not the operator's
    assert a in posed[0].calls  # the change asked for fresh evidence at once (not after pose_retry_s)
    assert recs[a].frame_record.to_record()["hand_binding_details"] == "pose"  # re-derived, not "temporal"
    # admitted from that frame on (the arbiter's own hold after authorization decides when it flies)
    assert all(r.decision_record.to_record()["hand_bound"] is True for r in recs[a:])
    assert _gesture(recs[a:])


def test_body_evidence_from_before_an_identity_change_binds_nothing_after_it(pointing_up) -> None:
    """Off the loop: a Pose job submitted while face track 1 was not yet the operator's comes back
    after it became hers.  Its binding is not adopted (its frame predates the change); the job
    submitted after the change binds her hand.  Each job's Pose is held on its own latch."""
    import threading
    import time as _time

    cfg = Config()
    latches = [threading.Event(), threading.Event()]
    calls = []

    class _LatchedPose(_Pose):
        def probe(self, *a, **kw):
            n = len(calls)
            calls.append(n)
            assert latches[min(n, 1)].wait(30.0), "the test never released the worker"
            return super().probe(*a, **kw)

    worker, step, frame = _worker_flight(cfg, _LatchedPose({OP: HAND}), HAND, pointing_up, scored_from_step=21)

    def wait_done(n):
        t_end = _time.monotonic() + 30.0
        while worker.jobs_done < n and _time.monotonic() < t_end:
            _time.sleep(0.01)
        assert worker.jobs_done >= n

    try:
        early = [frame(k) for k in range(30)]  # job 1 from frame 0 (not the operator's yet), held
        assert not any(r.gate.authorized for r in early[:20]) and early[-1].gate.authorized
        assert worker.jobs_submitted >= 2  # the change asked for fresh evidence at once: job 2 waits
        latches[0].set()
        wait_done(1)
        mid = [frame(k) for k in range(30, 45)]  # job 1's answer arrives: it binds nothing now
        assert not _gesture(mid) and all(r.decision_record.to_record()["hand_detail"] == "hand_not_bound" for r in mid)
        assert {r.frame_record.to_record()["hand_binding_details"] for r in mid} == {"rebind_after_identity_change"}
        latches[1].set()
        assert worker.wait_idle(30.0)
        late = [frame(k) for k in range(45, 90)]  # job 2's answer: bound, admitted at once
        assert all(r.decision_record.to_record()["hand_bound"] is True for r in late)
        assert _gesture(late)  # once the arbiter's mode hold (1.2 s) lets GESTURE take over
    finally:
        for e in latches:
            e.set()
        step.close()


def test_close_releases_the_hidden_face_detector_the_inline_recheck_built(pointing_up, monkeypatch) -> None:
    """The inline re-check (replays, manual clock) builds MediaPipe's short-range face detector
    lazily for hidden faces (perception.pose.hidden_face_detector); FlightStep.close() must close
    it.  The real detector runs here (on blank frames: it finds nobody).  Cost: 0.5 s at load 1.5 (its graph build)."""
    import igate.perception.pose as pose_mod
    from igate.perception._mp import PerceptionError

    built = []
    real = pose_mod.hidden_face_detector
    monkeypatch.setattr(pose_mod, "hidden_face_detector", lambda: built.append(real()) or built[-1])

    class _WithDetector(_Perception):
        class face_detector:  # noqa: N801 - the frame-wide detector the re-check reuses: nobody close up
            @staticmethod
            def detect(frame):
                return []

    cfg = Config()
    perception = _WithDetector()
    step = FlightStep(cfg, clock=ManualClock(start_s=0.0), perception=perception,
                      classifier=RuleClassifier.from_config(cfg.gesture), classifier_name="rule", identity=None,
                      t_start=0.0, expect_telemetry=False, pose_factory=lambda: _Pose({OP: HAND}))
    try:
        for k in range(3):
            t = k / 30
            perception.next = ((hand_at(pointing_up, HAND, seq=k, t=t),), (face_at(OP, seq=k, t=t),))
            step.on_frame(FrameRead(Frame(seq=k, image_bgr=np.zeros((H, W, 3), np.uint8), t_rx=t, t_decoded=t,
                                          decode_ms=1.0), age_s=0.0, t_consumed=t), TEL, t_setpoint=t)
        assert len(built) == 1 and step.provenance.recheck_calls >= 1  # built once, used
        assert built[0].detect_image(np.zeros((64, 64, 3), np.uint8)) == []  # open until close
    finally:
        step.close()
    with pytest.raises(PerceptionError, match="closed"):
        built[0].detect_image(np.zeros((64, 64, 3), np.uint8))
    step.close()  # twice: harmless
