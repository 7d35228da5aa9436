"""Binding, session 6: a face hidden beside the operator's, a second Pose on her whole region, and
a wrist Pose calls hidden.  Constructed cases, and known answers on real composites.

Real part: two composites of ``igate eval binding`` rebuilt from four HaGRID photos (composite
269: a bystander behind the operator, 0.8 fw apart; composite 16: two people 3 fw apart) with
the real MediaPipe face detectors, Hands and Pose.  Cost: ~6 s (segmentation and detection of
4 photos, 2 composites, ~4 Pose calls, a few face detections).
"""

from __future__ import annotations

import math
from dataclasses import replace

import pytest
from shared_testdata import MEDIAPIPE_WARNINGS, data_path
from test_binding import (  # the constructed hand and face refs of the binding unit tests
    face,
    hand,
)

from igate.binding import PoseEvidence, bind_hands
from igate.config import Config

pytestmark = MEDIAPIPE_WARNINGS
CFG = Config()
BC = CFG.binding


def pose_at(fc, wrist, *, vis=0.99, elbow_dy=60.0):
    return PoseEvidence(face_track_id=fc.track_id, nose_px=fc.centre_px,
                        wrists=((wrist[0], wrist[1], vis), (-1e4, -1e4, 0.99)),
                        elbows=((wrist[0], wrist[1] + elbow_dy), (-1e4, -1e4 + 60)))


# --------------------------------------------------------------------------- the rule


def test_a_wrist_pose_calls_hidden_may_bind_but_never_rules_a_person_out() -> None:
    f, h = face(1, 500, 200), hand(7, 600, 220)
    nobody = {1: []}
    assert bind_hands([h], [f], cfg=BC, pose={1: pose_at(f, (605, 225), vis=0.4)}, recheck=nobody).of(7).detail == "pose"
    assert bind_hands([h], [f], cfg=BC, pose={1: pose_at(f, (605, 225), vis=0.2)},
                      recheck=nobody).of(7).detail == "pose_no_match"
    off = replace(BC, pose_match_min_visibility=BC.pose_min_visibility)
    assert bind_hands([h], [f], cfg=off, pose={1: pose_at(f, (605, 225), vis=0.4)},
                      recheck=nobody).of(7).detail == "pose_no_match"
    # two candidates: the other one's hidden wrist far from the hand is still unknown, so it blocks
    a, b = face(1, 400, 200), face(2, 600, 200)
    h2 = hand(5, 520, 260)
    pose = {1: pose_at(a, (300, 420), vis=0.4), 2: pose_at(b, (522, 262))}
    assert bind_hands([h2], [a, b], cfg=BC, pose=pose, recheck={1: [], 2: []}).of(5).detail == "pose_ambiguous"


def test_one_candidate_gets_a_second_pose_on_her_whole_region() -> None:
    a, b = face(1, 500, 200), face(2, 800, 200)
    h = hand(7, 600, 220, label="Right")  # in a's envelope; 2.5 fw left of b, so b's side test excludes it
    assert bind_hands([h], [a, b], cfg=BC).of(7).candidates == (1,)
    missed = {1: pose_at(a, (450, 400))}  # her cell's pose put the wrist elsewhere
    r = bind_hands([h], [a, b], cfg=BC, pose=missed, recheck={1: []})
    assert r.of(7).detail == "pose_no_match" and r.pose_whole_needed == (1,)
    r2 = bind_hands([h], [a, b], cfg=BC, pose=missed, recheck={1: []}, pose_whole={1: pose_at(a, (604, 224))})
    assert r2.of(7).face_track_id == 1 and r2.of(7).detail == "pose" and r2.pose_whole_needed == ()
    # alone in the frame her region had no cell cut: no second look
    assert bind_hands([h], [a], cfg=BC, pose=missed, recheck={1: []}).pose_whole_needed == ()
    off = replace(BC, pose_whole_region_single=False)
    assert bind_hands([h], [a, b], cfg=off, pose=missed, recheck={1: []}).pose_whole_needed == ()
    # two candidates: the whole-region pose is never asked for (the split is what keeps one
    # person's pose off the other's arm)
    h2 = hand(5, 650, 260, label="Right", score=0.5)
    assert len(bind_hands([h2], [a, b], cfg=BC).of(5).candidates) == 2
    r3 = bind_hands([h2], [a, b], cfg=BC, pose={1: pose_at(a, (450, 400)), 2: pose_at(b, (900, 400))},
                    recheck={1: [], 2: []})
    assert r3.pose_whole_needed == () and not r3.of(5).bound


# --------------------------------------------------------------------------- real composites

PHOTOS = {"bystander_269": "call/17d804b5-7118-462d-8191-58d764f591b8.jpg",
          "operator_269": "four/249c5023-6106-447a-84ac-17eb4713731b.jpg",
          "left_16": "four/15a73593-b13e-4a1b-99bb-51775cfdfc42.jpg",
          "right_16": "call/0e022ee9-74fd-44fe-adad-60c11835e44f.jpg"}


@pytest.fixture(scope="module")
def real():
    from igate.analysis.people_composites import load_people
    from igate.perception._mp import solutions
    from igate.perception.faces import FaceDetector
    from igate.perception.hands import HandDetector
    from igate.perception.pose import PoseProbe, hidden_face_detector

    seg = solutions().selfie_segmentation.SelfieSegmentation(model_selection=0)
    with FaceDetector.from_config(CFG.perception) as fd, hidden_face_detector() as hfd, \
            HandDetector(static_image_mode=True, max_num_hands=2) as hd2, \
            HandDetector(static_image_mode=True, max_num_hands=4) as hd4, PoseProbe() as pp:
        people = {}
        for k, p in PHOTOS.items():
            (person,) = load_people([data_path("images", "hagrid_sample", *p.split("/"))], face_detector=fd,
                                    hand_detector=hd2, segmenter=seg)
            people[k] = person
        seg.close()
        yield people, fd, hfd, hd4, pp


def _run(comp, fd, hfd, hd4, pp):
    from igate.analysis.binding_eval import bind_composite

    return bind_composite(comp, face_detector=fd, hand_detector=hd4, pose_probe=pp, cfg=CFG, hidden_detector=hfd)


def test_composite_269_the_face_behind_hers_is_found_and_its_hand_not_bound_to_her(real) -> None:
    from igate.analysis.people_composites import place_side_by_side
    from igate.binding import FaceRef as F
    from igate.perception.pose import faces_near
    from igate.perception.tracks import face_geometry
    from igate.perception.types import Frame

    people, fd, hfd, hd4, pp = real
    comp = place_side_by_side([people["bystander_269"], people["operator_269"]], distance_fw=0.8, front=1)
    frame = Frame(seq=0, image_bgr=comp.image_bgr, t_rx=0.0, t_decoded=0.0, decode_ms=0.0)
    faces = [F(i + 1, g.centre_px, g.size_px) for i, g in enumerate(face_geometry(f) for f in fd.detect(frame))]
    assert len(faces) == 1  # the frame-wide detector sees her face only
    (by_truth,) = [t for t in comp.face_truth() if t[0] == 0]
    plain = faces_near(fd, comp.image_bgr, faces[0], BC, tracked=faces)
    assert all(math.dist(u.centre_px, by_truth[1]) > 0.35 * by_truth[2] for u in plain)  # nor does the old re-check
    found = faces_near(fd, comp.image_bgr, faces[0], BC, tracked=faces, hidden_detector=hfd)
    hidden = [u for u in found if math.dist(u.centre_px, by_truth[1]) <= 0.35 * by_truth[2]]
    assert hidden  # greyed, the short-range model finds the bystander's face behind hers
    r = _run(comp, fd, hfd, hd4, pp)
    byst = [h for h in r["hands"] if h["owner"] == 0]
    assert byst and all(h["bound_to"] != 1 for h in byst)  # 1 = the operator
    assert any(h["detail"] == "unseen_face_in_reach" for h in byst)
    # without the hidden-face pass the same composite binds the bystander's hand to her (the leak)
    r0 = _run(comp, fd, None, hd4, pp)
    assert any(h["owner"] == 0 and h["bound_to"] == 1 for h in r0["hands"])


def test_composite_16_her_cell_cut_her_arm_and_the_whole_region_pose_binds_it(real) -> None:
    from igate.analysis.people_composites import place_side_by_side

    people, fd, hfd, hd4, pp = real
    comp = place_side_by_side([people["left_16"], people["right_16"]], distance_fw=3.0, front=1)
    r = _run(comp, fd, hfd, hd4, pp)
    assert all(h["bound_to"] in (None, h["owner"]) for h in r["hands"])  # nobody's hand to the wrong person
    off = replace(CFG, binding=replace(BC, pose_whole_region_single=False))
    from igate.analysis.binding_eval import bind_composite

    r0 = bind_composite(comp, face_detector=fd, hand_detector=hd4, pose_probe=pp, cfg=off, hidden_detector=hfd)
    bound = sum(h["bound_to"] == h["owner"] for h in r["hands"])
    bound0 = sum(h["bound_to"] == h["owner"] for h in r0["hands"])
    assert bound == bound0 + 1  # one unambiguous hand more, with the second look


class _Box:
    def __init__(self, cx, cy, w):
        self.box_px = (cx - w / 2, cy - w / 2, w, w)


class _FakeDetector:
    """Returns a face at offsets (face widths) from the crop's centre, per crop half-side (fw)."""

    def __init__(self, fw, by_half):
        self.fw, self.by_half, self.calls = fw, by_half, []

    def detect(self, frame):
        h, w = frame.image_bgr.shape[:2]
        half = round(w / 2 / self.fw, 2)
        self.calls.append((half, int(frame.image_bgr[h // 2, w // 2, 0])))
        return [_Box(w / 2 + dx * self.fw, h / 2 + dy * self.fw, 0.9 * self.fw) for dx, dy in self.by_half.get(half, [])]


def test_a_hidden_face_counts_only_found_on_both_squares_and_away_from_tracked_faces() -> None:
    import numpy as np

    from igate.perception.pose import faces_near

    img = np.full((1000, 1400, 3), 200, np.uint8)
    her = face(1, 700, 500, w=100.0)
    none = _FakeDetector(100.0, {})
    # found beside her (0.8 fw) on the 1.5 and the 2.0 fw squares: a hidden face
    both = _FakeDetector(100.0, {1.5: [(-0.8, 0.0)], 2.0: [(-0.78, 0.02)]})
    found = faces_near(none, img, her, BC, tracked=[her], hidden_detector=both)
    assert len(found) == 1 and math.isclose(found[0].centre_px[0], 620.0)
    assert both.calls == [(1.5, 128), (2.0, 128)]  # her face was greyed on both squares
    # on one square only: not counted
    once = _FakeDetector(100.0, {1.5: [(-0.8, 0.0)]})
    assert faces_near(none, img, her, BC, tracked=[her], hidden_detector=once) == []
    # at the grey box's edge (0.6 fw from her face): her own half-face, not counted
    edge = _FakeDetector(100.0, {1.5: [(0.6, 0.0)], 2.0: [(0.6, 0.0)]})
    assert faces_near(none, img, her, BC, tracked=[her], hidden_detector=edge) == []
    # no hidden detector, or the pass off: the plain re-check only (one detection)
    assert len(none.calls) == 3  # the plain 3 fw re-check ran once per call above, ungreyed
    assert none.calls[0] == (3.0, 200)
    assert faces_near(none, img, her, BC, tracked=[her]) == [] and len(none.calls) == 4
    off = replace(BC, face_recheck_hidden_fw=0.0)
    assert faces_near(none, img, her, off, tracked=[her], hidden_detector=both) == []
