"""The issue-16 chain end to end, pure: face/hand tracks -> identity per track -> binding -> admit.

Detections are built from real data: the hand is MediaPipe's own expected landmarks for
``pointing_up`` (shared golden landmarks), placed and scaled on a 960x720 frame; faces are
boxes at the same depth (80 px).  Time advances by hand at the deployed cadence (30 fps,
hands every 2nd frame, faces every 4th).  Pose evidence is given as Pose would report it
for the person whose wrist it is.  Cost: < 1 s.
"""

from __future__ import annotations

import numpy as np

from igate.binding import R_NOT_BOUND, R_NOT_OPERATOR, FaceRef, HandRef, PoseEvidence, admit, bind_hands
from igate.config import Config
from igate.identity.tracks import TrackIdentity, TrackScore
from igate.perception.tracks import face_tracker, hand_tracker
from igate.perception.types import FaceDetection
from shared_testdata import hand_at

W, H = 960, 720
FW = 80.0
OPERATOR_FACE, BYSTANDER_FACE = (300.0, 200.0), (700.0, 200.0)


def face_at(c, *, seq, t) -> FaceDetection:
    x, y = (c[0] - FW / 2) / W, (c[1] - FW / 2) / H
    return FaceDetection(box_norm=(x, y, FW / W, FW / H), keypoints_norm=np.full((6, 2), 0.5), score=0.9, seq=seq,
                         t_rx=t, image_w_px=W, image_h_px=H)


def pose_for(face: FaceRef, wrist_px) -> PoseEvidence:
    """What Pose reports for this person: her head at her face, her left wrist (15) at ``wrist_px``."""
    c = face.centre_px
    return PoseEvidence(face.track_id, nose_px=c, wrists=((wrist_px[0], wrist_px[1], 0.99), (c[0] - 200, c[1] + 300, 0.9)),
                        elbows=((wrist_px[0], wrist_px[1] + 80), (c[0] - 200, c[1] + 380)),
                        head_px=(c, (c[0] + 15, c[1] - 10), (c[0] - 15, c[1] - 10), (c[0] + 10, c[1] + 20), (c[0] - 10, c[1] + 20)))


class Scene:
    """One frame loop: the deployed cadence, real trackers, identity and binding."""

    def __init__(self) -> None:
        self.cfg = Config()
        self.faces, self.hands = face_tracker(self.cfg.tracking), hand_tracker(self.cfg.tracking, image_wh_px=(W, H))
        self.ident = TrackIdentity.from_config(self.cfg)
        self.face_up = None
        self.bound: dict[int, int] = {}
        self.seq = 0

    def step(self, t, *, people, hands, score_of):
        """people: [(centre, is_operator)], hands: [(reading builder, owner centre or None)] -> admitted reasons."""
        self.seq += 1
        scores = []
        if self.seq % 4 == 1:
            dets = [face_at(c, seq=self.seq, t=t) for c, _ in people]
            self.face_up = self.faces.update(dets, now=t)
            for (c, is_op), tid in zip(people, self.face_up.assignment):
                scores.append(TrackScore(tid, score_of(is_op), t))
        else:
            self.faces.expire(t)
        live = [tr.id for tr in self.faces.tracks]
        st = self.ident.update(live_track_ids=live, scores=scores, now=t)
        if self.seq % 2 == 0:
            return None
        hu = self.hands.update([mk(self.seq, t) for mk, _ in hands], now=t)
        seen = [FaceRef.from_track(tr) for tr in self.face_up.seen if tr.id in set(live)] if self.face_up else []
        hrefs = [HandRef.from_track(tr, (W, H)) for tr in hu.seen]
        res = bind_hands(hrefs, seen, cfg=self.cfg.binding, previous=self.bound)
        if res.pose_needed:
            ev = {}
            for f in seen:
                if f.track_id in res.pose_needed:
                    own = [h.wrist_px for h, (_, owner) in zip(hrefs, hands) if owner is not None and
                           np.hypot(owner[0] - f.centre_px[0], owner[1] - f.centre_px[1]) < 0.5 * FW]
                    ev[f.track_id] = pose_for(f, own[0] if own else (f.centre_px[0] - 200, f.centre_px[1] + 300))
            # no other face in these scenes, so the close-up re-check would find nobody new
            res = bind_hands(hrefs, seen, cfg=self.cfg.binding, pose=ev, recheck={f.track_id: [] for f in seen})
        self.bound = res.as_previous()
        return [admit(res.of(h.track_id), st.operator_track_id) for h in hrefs]


def test_operator_alone_is_obeyed_and_a_bystander_hand_is_not(pointing_up) -> None:
    sc = Scene()
    op_hand = (OPERATOR_FACE[0] + 100, OPERATOR_FACE[1] + 60)
    by_hand = (BYSTANDER_FACE[0] + 100, BYSTANDER_FACE[1] + 60)
    out = []
    for k in range(60):  # 2 s at 30 fps, both people in view, both hands up
        t = k / 30
        r = sc.step(t, people=[(OPERATOR_FACE, True), (BYSTANDER_FACE, False)],
                    hands=[(lambda s, t: hand_at(pointing_up, op_hand, seq=s, t=t), OPERATOR_FACE),
                           (lambda s, t: hand_at(pointing_up, by_hand, seq=s, t=t), BYSTANDER_FACE)],
                    score_of=lambda is_op: 0.97 if is_op else 0.5)
        if r is not None:
            out.append(r)
    assert all(r[1] == R_NOT_OPERATOR for r in out)  # the bystander's hand: never
    assert sum(r[0] is None for r in out) >= len(out) - 2  # the operator's: admitted (from the first bound frame)


def test_the_operator_leaves_and_a_hand_within_2_s_commands_nothing(pointing_up) -> None:
    sc = Scene()
    op_hand = (OPERATOR_FACE[0] + 100, OPERATOR_FACE[1] + 60)
    for k in range(30):  # 1 s: she is there and verified
        sc.step(k / 30, people=[(OPERATOR_FACE, True)], hands=[], score_of=lambda _: 0.97)
    out = []
    for k in range(30, 90):  # she is gone; from 1.5 s a hand (someone else's) appears where hers was
        t = k / 30
        hands = [(lambda s, t: hand_at(pointing_up, op_hand, seq=s, t=t), None)] if t >= 1.5 else []
        r = sc.step(t, people=[], hands=hands, score_of=lambda _: 0.97)
        if r:
            out.append((t, r[0]))
    assert out and all(reason in (R_NOT_BOUND, R_NOT_OPERATOR) for _, reason in out)


def test_a_hand_next_to_both_faces_commands_only_with_body_evidence(pointing_up) -> None:
    """Two people 2 face widths apart; her hand between them lies in both reach envelopes."""
    sc = Scene()
    a, b = (400.0, 200.0), (560.0, 200.0)
    mid = (490.0, 280.0)  # 1.1 fw right of her face, 0.9 fw left of his: inside both envelopes
    out = []
    for k in range(30):
        r = sc.step(k / 30, people=[(a, True), (b, False)],
                    hands=[(lambda s, t: hand_at(pointing_up, mid, seq=s, t=t), a)],
                    score_of=lambda is_op: 0.97 if is_op else 0.5)
        if r is not None:
            out.append(r[0])
    assert out and all(x is None for x in out[1:])  # Pose: her wrist meets the hand, his does not -> hers
    # the same geometry without body evidence: no command at all, Pose asked for both faces
    res = bind_hands([HandRef(1, mid, 40.0, "Right", 0.98, (0.0, -1.0))], [FaceRef(1, a, FW), FaceRef(2, b, FW)],
                     cfg=Config().binding)
    assert res.of(1).reason == R_NOT_BOUND and res.of(1).detail == "ambiguous_geometry" and res.pose_needed == (1, 2)
