"""Binding, session 7b: a re-check "face" whose centre lies in a hand's box is that hand
(``binding.unseen_face_not_on_hand``, issue 16's spurious hidden faces; issue 17's face-on-hand rule;
measured, off by default: it bound one more bystander hand on validation set C, docs/binding.md).

Constructed cases, and a known answer on a real composite: validation set B's composite 689
(``igate eval binding --split 1 --pairs 100``), the person of ``google_sample_woman_hands.jpg``
(forearms raised across her face) 4.9 fw beside a HaGRID person, where the hidden-face pass finds a
"face" in her raised hands and refuses her own hand (``unseen_face_in_reach``).
Cost: ~3 s (segmentation and detection of 2 photos, 1 composite bound twice, a few Pose calls).
"""

from __future__ import annotations

from dataclasses import replace

from binding_people import composite_binder, people_fixture
from shared_testdata import MEDIAPIPE_WARNINGS
from test_binding import face, hand, pose_at

from igate.binding import HIDDEN_FACE_FIRST_ID, FaceRef, HandRef, bind_hands
from igate.config import Config

pytestmark = MEDIAPIPE_WARNINGS
CFG = Config()
OFF = CFG.binding  # the default: off (it bound one more bystander hand on validation set C)
ON = replace(OFF, unseen_face_not_on_hand=True)  # the measured variant: the hidden pass's finds, box not grown
ALL = replace(ON, unseen_face_on_hand_hidden_only=False)  # every re-check find (measured, not the default)


def boxed(h: HandRef, box: tuple[float, float, float, float]) -> HandRef:
    return replace(h, box_px=box)


def scene():
    """Her face, her hand to its right; a second hand of the frame raised above her head."""
    f = face(1, 500, 300, w=100.0)
    mine = boxed(hand(7, 620, 300, label="Right"), (600.0, 220.0, 660.0, 300.0))
    other = boxed(hand(8, 520, 150, label="Left"), (470.0, 90.0, 570.0, 160.0))
    return f, mine, other


def test_off_by_default_with_the_measured_variant_documented() -> None:
    b = Config().binding
    assert not b.unseen_face_not_on_hand
    assert b.unseen_face_on_hand_hidden_only and b.unseen_face_on_hand_grow_frac == 0.0


def test_a_found_face_centred_on_a_hand_of_the_frame_does_not_unbind() -> None:
    f, mine, other = scene()
    pose = {1: pose_at(f, (620, 300))}
    on_hand = FaceRef(HIDDEN_FACE_FIRST_ID, (525.0, 130.0), 90.0)  # centre inside the raised hand's box
    rc = {1: [on_hand]}
    assert bind_hands([mine, other], [f], cfg=OFF, pose=pose, recheck=rc).of(7).detail == "unseen_face_in_reach"
    assert bind_hands([mine, other], [f], cfg=ON, pose=pose, recheck=rc).of(7).face_track_id == 1
    # the hand alone in the frame (no box holds that centre): the found face still unbinds
    assert bind_hands([mine], [f], cfg=ON, pose=pose, recheck=rc).of(7).detail == "unseen_face_in_reach"


def test_a_found_face_beside_a_hand_still_unbinds_and_the_margin_grows_the_box() -> None:
    f, mine, other = scene()
    pose = {1: pose_at(f, (620, 300))}
    beside = {1: [FaceRef(HIDDEN_FACE_FIRST_ID, (525.0, 175.0), 90.0)]}  # 15 px below the box (0.21 of its height)
    assert bind_hands([mine, other], [f], cfg=ON, pose=pose, recheck=beside).of(7).detail == "unseen_face_in_reach"
    grown = replace(ON, unseen_face_on_hand_grow_frac=0.25)
    assert bind_hands([mine, other], [f], cfg=grown, pose=pose, recheck=beside).of(7).face_track_id == 1


def test_hidden_only_keeps_the_plain_recheck_finds() -> None:
    f, mine, other = scene()
    pose = {1: pose_at(f, (620, 300))}
    plain = {1: [FaceRef(-1, (525.0, 130.0), 90.0)]}  # the 3 fw re-check's find, on the raised hand
    hidden = {1: [FaceRef(HIDDEN_FACE_FIRST_ID, (525.0, 130.0), 90.0)]}
    assert bind_hands([mine, other], [f], cfg=ON, pose=pose, recheck=plain).of(7).detail == "unseen_face_in_reach"
    assert bind_hands([mine, other], [f], cfg=ON, pose=pose, recheck=hidden).of(7).face_track_id == 1
    assert bind_hands([mine, other], [f], cfg=ALL, pose=pose, recheck=plain).of(7).face_track_id == 1


# --------------------------------------------------------------------------- a real composite


real = people_fixture(("images", "google_samples", "google_sample_woman_hands.jpg"),
                      ("images", "hagrid_sample", "call", "044768ad-1709-44ba-b041-c2f8cbe4c166.jpg"), cfg=CFG)


def test_composite_b689_her_own_hand_refused_for_a_face_in_her_hands_is_bound_with_the_rule_on(real) -> None:
    from igate.analysis.binding_eval import CompositeSpec

    # set B's composite 689 (its placement drawn by composite_plan), persons renumbered 0, 1
    spec = CompositeSpec((0, 1), "side_by_side", 4.947473535052577, front=1, face_width_px=99.43985449352824,
                         rise_fw=(0.0, 0.07362393612260532))
    run = composite_binder(real, spec, CFG, fields=("owner", "bound_to", "detail"))
    faces, off = run(OFF)
    assert sorted(faces) == [0, 1]
    mine_off = [(b, d) for o, b, d in off if o == 0]
    assert mine_off and all(b is None and d == "unseen_face_in_reach" for b, d in mine_off)
    faces, on = run(ON)
    assert (0, 0, "pose") in on  # her own hand bound
    assert all(b in (None, o) for o, b, _ in on)  # nobody's hand bound to another
