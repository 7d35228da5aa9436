"""Binding, session 7: arm proportions (``binding.pose_forearm_min_ratio``, measured, off by default).

A pose wrist at the end of a forearm foreshortened below a fraction of its upper arm in the image
cannot match the hand; it still blocks its person.  Constructed cases, and a known answer on a real
composite: validation set B's composite 907 (``igate eval binding --split 1 --pairs 100``), the
person of ``pose_landmarker_test_image.jpg`` 0.74 fw behind the person of a HaGRID ``call`` photo,
whose Pose bends its arm to the hidden person's hand at her chin (forearm / upper arm 0.39).
Cost: ~3 s (segmentation and detection of 2 photos, 1 composite bound twice, ~4 Pose calls).
"""

from __future__ import annotations

from dataclasses import replace

from binding_people import composite_binder, people_fixture
from shared_testdata import MEDIAPIPE_WARNINGS
from test_binding import face, hand

from igate.binding import PoseEvidence, bind_hands
from igate.config import Config

pytestmark = MEDIAPIPE_WARNINGS
CFG = Config()
ON = replace(CFG.binding, pose_forearm_min_ratio=0.45)  # the measured value
OFF = CFG.binding


def pose_arm(fc, shoulder, elbow, wrist, *, vis=0.99):
    """Her pose with the arm of the hand's side (a 'Right' label = her anatomical left, index 0)."""
    far = (-1e4, -1e4)
    return PoseEvidence(face_track_id=fc.track_id, nose_px=fc.centre_px, wrists=((*wrist, vis), (*far, 0.99)),
                        elbows=(elbow, (far[0], far[1] + 60)), shoulders=(shoulder, (far[0], far[1] - 60)))


def test_off_by_default() -> None:
    assert Config().binding.pose_forearm_min_ratio == 0.0


def test_a_forearm_foreshortened_below_the_ratio_cannot_match_the_hand() -> None:
    f, h = face(1, 500, 200, w=100.0), hand(7, 600, 180, label="Right")  # the hand points up
    nobody = {1: []}
    # upper arm 99 px (~1 fw), forearm 35 px straight up to the hand: ratio 0.35
    short = {1: pose_arm(f, (550, 300), (600, 215), (600, 180))}
    assert bind_hands([h], [f], cfg=OFF, pose=short, recheck=nobody).of(7).detail == "pose"
    assert bind_hands([h], [f], cfg=ON, pose=short, recheck=nobody).of(7).detail == "pose_no_match"
    # the same wrist on a forearm of 0.5 of the upper arm binds with the rule on
    ok = {1: pose_arm(f, (550, 300), (600, 230), (600, 180))}
    upper = ((600 - 550) ** 2 + (230 - 300) ** 2) ** 0.5
    assert 50 / upper > 0.45
    assert bind_hands([h], [f], cfg=ON, pose=ok, recheck=nobody).of(7).face_track_id == 1
    # without shoulders (older evidence) the rule cannot judge: unchanged
    no_sh = {1: replace(short[1], shoulders=())}
    assert bind_hands([h], [f], cfg=ON, pose=no_sh, recheck=nobody).of(7).detail == "pose"


def test_a_short_forearm_still_blocks_its_person() -> None:
    a, b = face(1, 400, 200), face(2, 600, 200)
    h = hand(5, 520, 260, label="Right", score=0.5)  # unsided: both are candidates
    assert len(bind_hands([h], [a, b], cfg=ON).of(5).candidates) == 2
    pose = {1: pose_arm(a, (470, 350), (521, 280), (522, 262)),  # a's wrist on the hand, forearm 0.18 of upper
            2: pose_arm(b, (640, 300), (610, 330), (523, 262))}  # b's wrist on it, a full forearm
    r = bind_hands([h], [a, b], cfg=ON, pose=pose, recheck={1: [], 2: []})
    # a's wrist cannot be the hand's, but it lies on it: a is not ruled out, so no binding
    assert not r.of(5).bound and r.of(5).detail == "pose_ambiguous"


# --------------------------------------------------------------------------- a real composite


real = people_fixture(("images", "mediapipe_samples", "pose_landmarker_test_image.jpg"),
                      ("images", "hagrid_sample", "call", "1d65a858-623a-4984-9420-958c7e870c3e.jpg"), cfg=CFG)


def test_composite_b907_the_bent_arm_to_the_hidden_persons_hand_is_refused_with_the_rule_on(real) -> None:
    from igate.analysis.binding_eval import CompositeSpec

    # set B's composite 907 (its placement drawn by composite_plan), persons renumbered 0, 1
    spec = CompositeSpec((0, 1), "side_by_side", 0.7419092493679849, front=1, face_width_px=105.00604313400132,
                         rise_fw=(0.0, 0.039288266858969134))
    run = composite_binder(real, spec, CFG)
    faces, off = run(OFF)
    assert faces == [1]  # the person behind (0) is found by no detector
    assert (0, 1) in off  # the leak: her hand bound to the person in front
    assert (1, 1) in off
    faces, on = run(ON)
    assert (0, 1) not in on and (0, None) in on  # refused
    assert (1, 1) in on  # and the operator's own hand is still bound
