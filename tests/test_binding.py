"""Hand → person binding: the rule on constructed cases, and known answers on real photos.

Real part: MediaPipe face detection, Hands and Pose on real photos (one person each, so the
hand's owner is known) and on composites of them side by side.  MediaPipe outputs are cached
in module fixtures.  Cost: ~15 s (segmentation + detection of 4 photos, 3 composites, ~8 Pose calls).
"""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from igate.binding import (
    R_BOUND,
    R_NOT_BOUND,
    R_NOT_OPERATOR,
    FaceRef,
    HandRef,
    PoseEvidence,
    admit,
    bind_hands,
    geometry_score,
    pose_due,
)
from igate.config import BindingConfig, Config
from shared_testdata import MEDIAPIPE_WARNINGS, data_path, load_bgr

pytestmark = MEDIAPIPE_WARNINGS
CFG = Config()
BC = CFG.binding
NOBODY = {1: [], 2: []}  # the close-up face re-check around faces 1 and 2 found nobody else


def hand(tid, x, y, *, palm=40.0, label="Right", score=0.99, direction=(0.0, -1.0)):
    return HandRef(track_id=tid, wrist_px=(x, y), palm_px=palm, handedness=label, handedness_score=score,
                   direction=direction)


def face(tid, x, y, w=80.0):
    return FaceRef(track_id=tid, centre_px=(x, y), width_px=w)


def pose_at(fc, wrist, *, elbow_dy=60.0, vis=0.99):
    return PoseEvidence(face_track_id=fc.track_id, nose_px=fc.centre_px,
                        wrists=((wrist[0], wrist[1], vis), (-1e4, -1e4, vis)),
                        elbows=((wrist[0], wrist[1] + elbow_dy), (-1e4, -1e4 + 60)))


# --------------------------------------------------------------------------- the rule


def test_envelope_size_and_side() -> None:
    f = face(1, 500, 200)
    assert geometry_score(hand(1, 600, 220), f, BC) > 0.5  # 1.25 fw to the side, at shoulder height
    assert geometry_score(hand(1, 500 + 4.6 * 80, 280), f, BC) is None  # beyond the reach
    assert geometry_score(hand(1, 600, 220, palm=10.0), f, BC) is None  # far smaller: a farther person's
    assert geometry_score(hand(1, 600, 220, palm=120.0), f, BC) is None  # far larger: a nearer person's
    assert geometry_score(hand(1, 500 - 1.5 * 80, 220, label="Right"), f, BC) is None  # crosses the body
    assert geometry_score(hand(1, 500 - 1.5 * 80, 220, label="Right", score=0.6), f, BC) is not None  # unsure label


def test_one_face_in_reach_needs_body_evidence_by_default() -> None:
    f, h = face(1, 500, 200), hand(7, 600, 220)
    r = bind_hands([h], [f], cfg=BC)
    assert r.of(7).reason == R_NOT_BOUND and r.of(7).detail == "needs_body_evidence" and r.pose_needed == (1,)
    r2 = bind_hands([h], [f], cfg=BC, pose={1: pose_at(f, (605, 225))}, recheck=NOBODY)
    b = r2.of(7)
    assert b.reason == R_BOUND and b.face_track_id == 1 and b.detail == "pose" and b.margin > 0
    geo = replace(BC, require_body_evidence=False)
    assert bind_hands([h], [f], cfg=geo).of(7).detail == "geometry"


def test_two_envelopes_are_never_decided_by_geometry() -> None:
    a, b = face(1, 400, 200), face(2, 600, 200)
    h = hand(5, 520, 260)  # between them, a little closer to b: still both envelopes
    for cfg in (BC, replace(BC, require_body_evidence=False)):
        r = bind_hands([h], [a, b], cfg=cfg)
        assert r.of(5).detail == "ambiguous_geometry" and set(r.pose_needed) == {1, 2}
    # body evidence: b's wrist meets the hand, a's arms are elsewhere -> bound to b, once a's
    # whole-region pose rules her out too: the hand lies in b's cell, where a's cell pose is
    # blind (rivals_block_outside_cell, on by default since session 8)
    pose = {1: pose_at(a, (300, 400)), 2: pose_at(b, (522, 262))}
    r = bind_hands([h], [a, b], cfg=BC, pose=pose, recheck=NOBODY)
    assert r.of(5).detail == "pose_ambiguous" and r.pose_whole_needed == (1,)
    assert bind_hands([h], [a, b], cfg=BC, pose=pose, recheck=NOBODY,
                      pose_whole={1: pose_at(a, (300, 400))}).of(5).face_track_id == 2
    cells_only = replace(BC, rivals_block_outside_cell=False)
    assert bind_hands([h], [a, b], cfg=cells_only, pose=pose, recheck=NOBODY).of(5).face_track_id == 2
    # rivals_block_on_whole_region (off by default, docs/binding.md session 6b): every rival,
    # her cell holding the hand or not, must be ruled out by her whole-region pose too
    on = replace(cells_only, rivals_block_on_whole_region=True)
    r = bind_hands([h], [a, b], cfg=on, pose=pose, recheck=NOBODY)
    assert r.of(5).detail == "pose_ambiguous" and r.pose_whole_needed == (1,)
    assert bind_hands([h], [a, b], cfg=on, pose=pose, recheck=NOBODY,
                      pose_whole={1: pose_at(a, (300, 400))}).of(5).face_track_id == 2
    # her cell cut off her arm reaching to the hand; her whole region shows it: ambiguous
    assert bind_hands([h], [a, b], cfg=on, pose=pose, recheck=NOBODY,
                      pose_whole={1: pose_at(a, (525, 265))}).of(5).detail == "pose_ambiguous"
    # both wrists near the hand: ambiguous, no command
    pose2 = {1: pose_at(a, (530, 270)), 2: pose_at(b, (522, 262))}
    assert bind_hands([h], [a, b], cfg=BC, pose=pose2, recheck=NOBODY).of(5).detail == "pose_ambiguous"
    # a's pose is someone else's (its nose is not at a's face): unknown, so it blocks
    pose3 = {1: PoseEvidence(1, nose_px=(600, 200), wrists=((522, 262, 1.0),)), 2: pose_at(b, (522, 262))}
    assert bind_hands([h], [a, b], cfg=BC, pose=pose3, recheck=NOBODY).of(5).reason == R_NOT_BOUND


def test_a_rival_whose_cell_cannot_see_the_hand_is_ruled_out_only_by_her_whole_region() -> None:
    """binding.rivals_block_outside_cell (session 8, measured in docs/binding.md): a nearer,
    larger face owns more of the picture, so a hand can lie in her Pose cell though it is the
    smaller neighbour's; the neighbour's cell pose, blind there, then put her wrists anywhere and
    ruled her out of her own hand (the demo's bystander, bound to the operator)."""
    big, small = face(1, 600, 300, w=120.0), face(2, 400, 250, w=70.0)
    h = hand(5, 470, 390, label="Left")  # 1.1 of big's widths from big, 2.3 of small's from small: big's cell
    assert geometry_score(h, big, BC) is not None and geometry_score(h, small, BC) is not None
    # big's pose meets the hand; small's cell pose (blind there) puts her wrist far away
    pose = {1: PoseEvidence(1, nose_px=big.centre_px, wrists=((-1e4, -1e4, 0.99), (472, 392, 0.99)),
                            elbows=((-1e4, -1e4), (472, 452))),
            2: PoseEvidence(2, nose_px=small.centre_px, wrists=((-1e4, -1e4, 0.99), (400, 600, 0.99)),
                            elbows=((-1e4, -1e4), (400, 660)))}
    off = replace(BC, rivals_block_outside_cell=False)
    assert bind_hands([h], [big, small], cfg=off, pose=pose, recheck=NOBODY).of(5).face_track_id == 1
    on = replace(BC, rivals_block_outside_cell=True)  # the default
    assert BC.rivals_block_outside_cell
    r = bind_hands([h], [big, small], cfg=on, pose=pose, recheck=NOBODY)
    assert r.of(5).detail == "pose_ambiguous" and r.pose_whole_needed == (2,)
    # her whole region shows her arm reaching the hand: still ambiguous, no command
    whole_reach = {2: PoseEvidence(2, nose_px=small.centre_px, wrists=((-1e4, -1e4, 0.99), (468, 388, 0.99)),
                                   elbows=((-1e4, -1e4), (440, 440)))}
    assert bind_hands([h], [big, small], cfg=on, pose=pose, recheck=NOBODY,
                      pose_whole=whole_reach).of(5).detail == "pose_ambiguous"
    # her whole region rules her out too: bound to the face whose pose meets it
    assert bind_hands([h], [big, small], cfg=on, pose=pose, recheck=NOBODY,
                      pose_whole={2: pose[2]}).of(5).face_track_id == 1
    from igate.binding import in_cell

    assert in_cell(*h.wrist_px, big, [big, small]) and not in_cell(*h.wrist_px, small, [big, small])


def test_binding_cells_are_the_pixels_pose_cells_see() -> None:
    """binding's cell test on single points and Pose's cell mask (perception.pose.cell_mask) agree."""
    import numpy as np

    from igate.binding import in_cell
    from igate.perception.pose import cell_mask

    faces = [face(1, 600, 300, w=120.0), face(2, 400, 250, w=70.0), face(3, 800, 200, w=90.0)]
    box = (300, 150, 900, 600)
    for f in faces:
        mask = cell_mask(box, f, faces)
        ys, xs = np.mgrid[box[1]:box[3]:37, box[0]:box[2]:41]
        for x, y in zip(xs.ravel(), ys.ravel()):
            assert in_cell(float(x), float(y), f, faces) == bool(mask[y - box[1], x - box[0]]), (f.track_id, x, y)


def test_pose_alone_is_not_enough_without_the_close_up_face_recheck() -> None:
    f, h = face(1, 500, 200), hand(7, 600, 220)
    r = bind_hands([h], [f], cfg=BC, pose={1: pose_at(f, (605, 225))})
    assert r.of(7).detail == "needs_body_evidence" and r.recheck_needed == (1,)


def test_a_face_no_track_has_in_reach_of_the_hand_unbinds_it() -> None:
    f, h = face(1, 500, 200), hand(7, 600, 220)
    pose = {1: pose_at(f, (605, 225))}
    stranger = FaceRef(-1, (640.0, 190.0), 80.0)  # found close up; the frame-wide pass missed it
    assert bind_hands([h], [f], cfg=BC, pose=pose, recheck={1: [stranger]}).of(7).detail == "unseen_face_in_reach"
    again = FaceRef(-1, (505.0, 198.0), 82.0)  # the same face found again: not a stranger
    assert bind_hands([h], [f], cfg=BC, pose=pose, recheck={1: [again]}).of(7).face_track_id == 1
    assert bind_hands([h], [f], cfg=replace(BC, face_recheck_fw=0.0), pose=pose).of(7).face_track_id == 1


def test_a_forearm_pointing_elsewhere_is_another_arm() -> None:
    f, h = face(1, 500, 200), hand(7, 600, 220, direction=(0.0, -1.0))  # hand points up
    sideways = PoseEvidence(1, nose_px=f.centre_px, wrists=((600, 220, 1.0),), elbows=((600, 160),))  # forearm points down
    assert bind_hands([h], [f], cfg=BC, pose={1: sideways}, recheck=NOBODY).of(7).detail == "pose_no_match"


def test_temporal_binding_holds_while_tracked_and_in_reach() -> None:
    a, b = face(1, 400, 200), face(2, 600, 200)
    h = hand(5, 520, 260)
    r = bind_hands([h], [a, b], cfg=BC, previous={5: 2})
    assert r.of(5).face_track_id == 2 and r.of(5).detail == "temporal" and r.pose_needed == ()
    # the face track it was bound to ended: no carry-over to the other face
    r2 = bind_hands([h], [a], cfg=BC, previous={5: 2})
    assert r2.of(5).reason == R_NOT_BOUND


def test_three_hands_on_one_person_unbind_them_all() -> None:
    f = face(1, 500, 200)
    hs = [hand(i, 560 + 10 * i, 240) for i in range(3)]
    pose = {1: PoseEvidence(1, nose_px=f.centre_px, wrists=tuple((560 + 10 * i, 240, 1.0) for i in range(3)),
                            elbows=tuple((560 + 10 * i, 300) for i in range(3)))}
    r = bind_hands(hs, [f], cfg=BC, pose=pose, recheck=NOBODY)
    assert all(b.detail == "too_many_hands" for b in r.bindings)


def test_admit_only_the_operators_bound_hand() -> None:
    f, h = face(1, 500, 200), hand(7, 600, 220)
    b = bind_hands([h], [f], cfg=BC, pose={1: pose_at(f, (600, 220))}, recheck=NOBODY).of(7)
    assert admit(b, 1) is None
    assert admit(b, 2) == R_NOT_OPERATOR and admit(b, None) == R_NOT_OPERATOR
    assert admit(bind_hands([h], [f], cfg=BC).of(7), 1) == R_NOT_BOUND and admit(None, 1) == R_NOT_BOUND


def test_pose_is_retried_at_most_every_retry_interval() -> None:
    assert pose_due(None, now=3.0, cfg=BC)
    assert not pose_due(3.0, now=3.0 + BC.pose_retry_s - 0.01, cfg=BC)
    assert pose_due(3.0, now=3.0 + BC.pose_retry_s, cfg=BC)
    assert pose_due(3.0, now=1.0, cfg=BC)  # time went backwards: a new stream
    assert not pose_due(None, now=3.0, cfg=replace(BC, pose_enabled=False))


def test_config_refuses_inverted_ranges() -> None:
    from igate.config import ConfigError, load_config

    with pytest.raises(ConfigError, match="palm_face_ratio_min"):
        load_config(overrides=["binding.palm_face_ratio_min=2.0"])
    with pytest.raises(ConfigError, match="pose_wrist_match_fw"):
        load_config(overrides=["binding.pose_wrist_match_fw=3.0"])
    assert isinstance(CFG.binding, BindingConfig)


def test_binding_takes_the_typed_binding_section_only() -> None:
    """One source of truth: the binding section itself, never the whole Config or a look-alike
    (no getattr fallback), as the trackers since session 6."""
    import numpy as np

    from igate.perception.pose import PoseProbe, faces_near, pose_region_px

    f, h = FaceRef(1, (500.0, 200.0), 80.0), hand(7, 600, 220)
    for wrong in (CFG, object()):
        with pytest.raises(TypeError, match="BindingConfig"):
            bind_hands([h], [f], cfg=wrong)
        with pytest.raises(TypeError, match="BindingConfig"):
            pose_due(None, now=0.0, cfg=wrong)
        with pytest.raises(TypeError, match="BindingConfig"):
            pose_region_px(f, (960, 720), wrong)
        with pytest.raises(TypeError, match="BindingConfig"):
            faces_near(None, np.zeros((720, 960, 3), np.uint8), f, wrong)
        with pytest.raises(TypeError, match="BindingConfig"):
            PoseProbe.probe(None, np.zeros((720, 960, 3), np.uint8), f, wrong)  # before any graph is needed
    m = BC.reach_x_fw + BC.pose_region_margin_fw  # the section itself is taken: (4.5 + 1.0) fw each side
    assert pose_region_px(f, (960, 720), BC)[::2] == (int(500 - m * 80), int(500 + m * 80))


# --------------------------------------------------------------------------- real photos

HAGRID = ["call/0413d5c5-f5ba-476f-a921-ea5e967692a9.jpg", "call/044768ad-1709-44ba-b041-c2f8cbe4c166.jpg",
          "four/07fdea90-1102-4419-a3af-b394cb29531b.jpg", "four/15a73593-b13e-4a1b-99bb-51775cfdfc42.jpg"]


@pytest.fixture(scope="module")
def detectors():
    from igate.perception.faces import FaceDetector
    from igate.perception.hands import HandDetector
    from igate.perception.pose import PoseProbe

    with FaceDetector() as fd, HandDetector(static_image_mode=True, max_num_hands=4) as hd, PoseProbe() as pp:
        yield fd, hd, pp


@pytest.fixture(scope="module")
def people(detectors):
    from igate.analysis.people_composites import load_people
    from igate.perception._mp import solutions

    fd, _, _ = detectors
    from igate.perception.hands import HandDetector

    seg = solutions().selfie_segmentation.SelfieSegmentation(model_selection=0)
    with HandDetector(static_image_mode=True, max_num_hands=2) as hd2:
        ppl = load_people([data_path("images", "hagrid_sample", *p.split("/")) for p in HAGRID],
                          face_detector=fd, hand_detector=hd2, segmenter=seg)
    seg.close()
    assert len(ppl) == 4  # each: one face, its hand found on its own cut-out
    return ppl


def _refs(image, detectors):
    from igate.perception.tracks import face_geometry
    from igate.perception.types import Frame

    fd, hd, _ = detectors
    fr = Frame(seq=0, image_bgr=image, t_rx=0.0, t_decoded=0.0, decode_ms=0.0)
    faces = [FaceRef(i + 1, g.centre_px, g.size_px) for i, g in enumerate(face_geometry(f) for f in fd.detect(fr))]
    hands = [HandRef.from_reading(i + 1, h, (fr.width_px, fr.height_px)) for i, h in enumerate(hd.detect(fr))]
    return faces, hands


def _bind_with_pose(image, faces, hands, detectors):
    from igate.perception.pose import faces_near

    fd, _, pp = detectors
    r = bind_hands(hands, faces, cfg=BC)
    if r.pose_needed:
        ev = {f.track_id: pp.probe(image, f, BC, other_faces=faces) for f in faces if f.track_id in r.pose_needed}
        rc = {f.track_id: faces_near(fd, image, f, BC) for f in faces if f.track_id in r.recheck_needed}
        r = bind_hands(hands, faces, cfg=BC, pose=ev, recheck=rc)
    return r


def test_a_single_persons_hand_is_bound_to_her_face(detectors) -> None:
    img = load_bgr("images", "google_samples", "pointing_up.jpg")
    faces, hands = _refs(img, detectors)
    assert len(faces) == 1 and len(hands) == 1
    r = _bind_with_pose(img, faces, hands, detectors)
    b = r.bindings[0]
    assert b.reason == R_BOUND and b.face_track_id == faces[0].track_id and b.detail == "pose"


def test_people_far_apart_each_hand_to_its_owner(detectors, people) -> None:
    from igate.analysis.people_composites import place_side_by_side
    from igate.analysis.binding_eval import _match

    comp = place_side_by_side([people[0], people[2]], distance_fw=6.0)
    faces, hands = _refs(comp.image_bgr, detectors)
    assert len(faces) == 2 and hands  # MediaPipe may miss a hand at 80 px faces; those found are judged
    r = _bind_with_pose(comp.image_bgr, faces, hands, detectors)
    face_owner = {f.track_id: comp.face_truth()[i][0] for f, i in
                  zip(faces, _match([f.centre_px for f in faces], comp.face_truth(), radius_units=0.5))}
    hand_owner = [comp.hand_truth()[i][0] if i is not None else None
                  for i in _match([h.wrist_px for h in hands], comp.hand_truth(), radius_units=1.0)]
    bound = [(hand_owner[k], face_owner[b.face_track_id]) for k, b in enumerate(r.bindings) if b.bound]
    assert len(bound) >= 1 and all(o == f for o, f in bound)  # each bound hand is its owner's


@pytest.mark.parametrize("d_fw", [1.5, 2.5])
def test_close_people_never_bind_a_hand_to_the_wrong_person(detectors, people, d_fw) -> None:
    from igate.analysis.people_composites import place_side_by_side
    from igate.analysis.binding_eval import _match

    comp = place_side_by_side([people[1], people[3]], distance_fw=d_fw)
    faces, hands = _refs(comp.image_bgr, detectors)
    r = _bind_with_pose(comp.image_bgr, faces, hands, detectors)
    fidx = _match([f.centre_px for f in faces], comp.face_truth(), radius_units=0.5)
    face_owner = {f.track_id: (comp.face_truth()[i][0] if i is not None else None) for f, i in zip(faces, fidx)}
    hidx = _match([h.wrist_px for h in hands], comp.hand_truth(), radius_units=1.0)
    for b, i in zip(r.bindings, hidx):
        if b.bound and i is not None:
            assert face_owner[b.face_track_id] == comp.hand_truth()[i][0]
    assert math.isfinite(sum(b.score for b in r.bindings))


# --------------------------------------------------------------------------- body evidence, session 5


def _pose(fc, wrists, elbows, *, frame=(960, 720), hands_px=()):
    return PoseEvidence(face_track_id=fc.track_id, nose_px=fc.centre_px, wrists=tuple(wrists),
                        elbows=tuple(elbows), frame_wh_px=frame, hands_px=tuple(hands_px))


def test_a_hand_folded_down_over_a_rising_forearm_is_on_it() -> None:
    # The demo's DOWN at face height (live frame of 2026-12-18): the Hands wrist at the fold,
    # Pose's wrist 0.74 fw further down the forearm, the back of Pose's hand at the fold.
    f = face(1, 482, 366, w=230.0)
    h = hand(7, 585, 512, palm=114.0, direction=(0.26, 0.97))  # points down
    wrist, elbow = (687, 649, 0.99), (814, 762)  # forearm rising up-left to the wrist
    back_of_hand = ((660, 600), (614, 556), (602, 578))
    pose = {1: _pose(f, [wrist, (267, 1070, 0.49)], [elbow, (234, 855)], hands_px=[back_of_hand, ()])}
    b = bind_hands([h], [f], cfg=BC, pose=pose, recheck=NOBODY).of(7)
    assert b.face_track_id == 1 and b.detail == "pose"
    # without the back of the hand the wrist is beyond the match radius (0.74 > 0.6 fw)
    pose_nohand = {1: _pose(f, [wrist, (267, 1070, 0.49)], [elbow, (234, 855)])}
    assert bind_hands([h], [f], cfg=BC, pose=pose_nohand, recheck=NOBODY).of(7).detail == "pose_no_match"
    # folding is off: the 150 deg bend is another arm's
    off = replace(BC, pose_folded_wrist_min_deg=180.0)
    assert bind_hands([h], [f], cfg=off, pose=pose, recheck=NOBODY).of(7).detail == "pose_no_match"
    # a hand pointing UP on a forearm coming DOWN to it is not a fold (and the back of the
    # hand only counts for folded hands)
    up = hand(7, 585, 512, palm=114.0, direction=(0.0, -1.0))
    falling = {1: _pose(f, [(600, 560, 0.99), (267, 1070, 0.49)], [(600, 420), (234, 855)], hands_px=[back_of_hand, ()])}
    assert bind_hands([up], [f], cfg=BC, pose=falling, recheck=NOBODY).of(7).detail == "pose_no_match"


def test_wrists_outside_the_frame_rule_a_neighbour_out_but_unseen_ones_inside_do_not() -> None:
    a, b = face(1, 250, 215, w=205.0), face(2, 485, 353, w=219.0)  # the demo's side-by-side faces
    h = hand(5, 440, 599, palm=112.0, label="Left", direction=(0.98, 0.22))
    her = _pose(b, [(793, 1105, 0.23), (404, 616, 0.98)], [(776, 873), (151, 711)])
    # the bystander at rest: her wrists hang below the picture
    rest = _pose(a, [(300, 900, 0.2), (120, 950, 0.3)], [(330, 700), (100, 720)])
    # (the hand lies in b's cell: a's whole-region pose must rule her out too, and at rest it
    # does the same, rivals_block_outside_cell)
    assert bind_hands([h], [a, b], cfg=BC, pose={1: rest, 2: her}, pose_whole={1: rest},
                      recheck={1: [], 2: []}).of(5).face_track_id == 2
    old = replace(BC, pose_outside_is_absent=False)
    assert bind_hands([h], [a, b], cfg=old, pose={1: rest, 2: her}, recheck={1: [], 2: []}).of(5).detail == "pose_ambiguous"
    # her wrist on the hand's side unseen INSIDE the frame: it could be the hand
    hidden = _pose(a, [(300, 900, 0.2), (361, 370, 0.12)], [(330, 700), (368, 468)])
    assert bind_hands([h], [a, b], cfg=BC, pose={1: hidden, 2: her}, recheck={1: [], 2: []}).of(5).detail == "pose_ambiguous"
    # a visible wrist of hers near the hand blocks even when its forearm points elsewhere
    near = _pose(a, [(300, 900, 0.2), (470, 640, 0.9)], [(330, 700), (470, 500)])
    assert bind_hands([h], [a, b], cfg=BC, pose={1: near, 2: her}, recheck={1: [], 2: []}).of(5).detail == "pose_ambiguous"


def test_each_persons_pose_region_is_her_own_cell() -> None:
    from igate.perception.pose import cell_mask

    a, b = face(1, 100, 100, w=50.0), face(2, 300, 100, w=150.0)  # b nearer the camera (larger)
    m = cell_mask((0, 0, 400, 200), a, [a, b])
    assert m[100, 100] and not m[100, 300]
    # the boundary lies nearer the smaller face: at x = 150 a is 1.0 fw away, b 1.0 fw
    assert m[100, 140] and not m[100, 160]
    mb = cell_mask((0, 0, 400, 200), b, [a, b])
    assert not (m & mb)[:, :].any() or (m & mb).sum() < 400  # cells meet only on the boundary
    assert (m | mb).all()


def test_a_partly_hidden_face_the_recheck_finds_is_judged_as_wide_as_the_candidate() -> None:
    """Validation composite 210 of ``igate eval binding --split 1 --pairs 100`` (real detections,
    rounded): the hidden-face pass found the bystander's face at 0.71 of the operator's width, so its
    envelope missed the bystander's hand and the operator's pose bound it.  Cost: < 1 ms."""
    f = FaceRef(1, (675.6, 192.0), 96.6)
    h = HandRef(2, (897.5, 446.0), 44.9, "Right", 0.99, direction=(0.19, 0.98))
    found = [FaceRef(-1, (681.9, 188.8), 103.4), FaceRef(-101, (597.1, 210.2), 68.9)]
    pose = {1: PoseEvidence(1, nose_px=(688.8, 194.9), wrists=((879.8, 429.4, 0.90), (755.3, 369.9, 0.98)),
                            elbows=((802.6, 385.7), (649.5, 453.9)), frame_wh_px=(1280, 720))}
    assert bind_hands([h], [f], cfg=BC, pose=pose, recheck={1: found}).of(2).detail == "unseen_face_in_reach"
    old = replace(BC, unseen_face_as_wide_as_candidate=False)
    assert bind_hands([h], [f], cfg=old, pose=pose, recheck={1: found}).of(2).face_track_id == 1  # the session-6 leak
    assert bind_hands([h], [f], cfg=BC, pose=pose, recheck={1: found[:1]}).of(2).face_track_id == 1  # her own face only
