"""Binding, session 6b: a hand whose wrist lies over a face (any face, its own too) is not bound
(``binding.hand_over_face_refuse``, off by default: it refused the demo operator's own gestures).

Constructed cases for the zone, and a known answer on a real composite: validation composite
382 of ``igate eval binding --split 1 --pairs 50`` (set C), rebuilt from two photos: the owner of
``google_sample_woman_hands.jpg`` holds her hand at the chin of the person of ``pointing_up.jpg``,
and the rule before this one bound it to that person (Pose extended her arm to it).  Real
MediaPipe face detectors, Hands and Pose.  Cost: ~5 s (segmentation and detection of 2 photos, 2
composites bound, a few Pose calls).
"""

from __future__ import annotations

from dataclasses import replace

import pytest
from binding_people import people_and_detectors
from shared_testdata import MEDIAPIPE_WARNINGS, data_path

from igate.binding import FaceRef, HandRef, bind_hands, hand_over_face
from igate.config import Config

pytestmark = MEDIAPIPE_WARNINGS
BC = replace(Config().binding, hand_over_face_refuse=True)  # measured, off by default (the demo's gestures)
CFG = replace(Config(), binding=BC)
OFF = replace(BC, hand_over_face_refuse=False)


def hand(tid, x, y, box=None):
    return HandRef(track_id=tid, wrist_px=(x, y), palm_px=40.0, handedness="Right", handedness_score=0.99,
                   direction=(0.0, -1.0), box_px=box)


def test_a_wrist_over_a_face_or_its_chin_is_not_bound_beside_it_is_asked_for_pose() -> None:
    f = FaceRef(1, (500.0, 200.0), 100.0, box_px=(450.0, 150.0, 550.0, 250.0))
    for x, y in ((500, 200), (545, 160), (460, 300), (500, 309)):  # on the face; its chin; 1.09 fw below
        b = bind_hands([hand(7, x, y)], [f], cfg=BC).of(7)
        assert not b.bound and b.detail == "hand_over_face", (x, y)
        assert bind_hands([hand(7, x, y)], [f], cfg=OFF).of(7).detail == "needs_body_evidence"
    for x, y in ((560, 200), (500, 315), (620, 230)):  # beside the face (0.6 fw), below the zone, pointing beside it
        assert bind_hands([hand(7, x, y)], [f], cfg=BC).of(7).detail == "needs_body_evidence", (x, y)
    # its own face too: a hand bound on an earlier frame loses the binding over the face
    assert bind_hands([hand(7, 500, 280)], [f], cfg=BC, previous={7: 1}).of(7).detail == "hand_over_face"
    assert bind_hands([hand(7, 620, 230)], [f], cfg=BC, previous={7: 1}).of(7).detail == "temporal"
    # the box test is off by default; on, a hand box covering a quarter of the face box refuses
    h = hand(7, 620, 230, box=(530.0, 150.0, 640.0, 250.0))  # covers x 530-550 of 450-550: 0.2 of the box
    assert hand_over_face(h, f)[0] == pytest.approx(0.2)
    assert bind_hands([h], [f], cfg=replace(BC, hand_over_face_min_cover=0.2)).of(7).detail == "hand_over_face"
    assert bind_hands([h], [f], cfg=replace(BC, hand_over_face_min_cover=0.25)).of(7).detail == "needs_body_evidence"


#: composite_plan(..., max_pairs=50, split=1)[382]: people (pointing_up, woman_hands), her hand 1, face 105.18 px
SPEC_382 = dict(hand=1, face_width_px=105.17781823391316)


def test_composite_c382_the_hand_at_her_chin_is_refused_the_old_rule_bound_it() -> None:
    from igate.analysis.binding_eval import bind_composite
    from igate.analysis.people_composites import place_hand_on_face

    photos = [data_path("images", "google_samples", "pointing_up.jpg"),
              data_path("images", "google_samples", "google_sample_woman_hands.jpg")]
    with people_and_detectors(photos, CFG) as (people, fd, hfd, hd4, pp):
        comp = place_hand_on_face(people, **SPEC_382)  # person 1's hand at person 0's chin
        on = bind_composite(comp, face_detector=fd, hand_detector=hd4, pose_probe=pp, cfg=CFG, hidden_detector=hfd)
        off = bind_composite(comp, face_detector=fd, hand_detector=hd4, pose_probe=pp,
                             cfg=replace(CFG, binding=OFF), hidden_detector=hfd)
    # the rule before: person 1's hand bound to person 0 (the leak)
    assert any(h["owner"] == 1 and h["bound_to"] == 0 for h in off["hands"])
    # this rule: nobody's hand bound to the wrong person, and the held hand refused as over a face
    assert all(h["bound_to"] in (None, h["owner"]) for h in on["hands"])
    assert any(h["owner"] == 1 and h["detail"] == "hand_over_face" for h in on["hands"])
