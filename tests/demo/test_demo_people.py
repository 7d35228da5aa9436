"""The restaged demo scene, frame by frame, judged by the real detectors.

``igate.demo.scene.step_frames`` runs the real demo script on a manual clock with the
aircraft pinned where the follow controller holds it and renders one frame per step
with the emulator's own renderer (no UDP server, no H.264: ~2.5 s).  On those frames:

- MediaPipe face detection and Hands (the project's detectors) find the people and
  hands each step stages, and the geometric rule reads the gesture each step intends;
- MediaPipe Pose, run on a region around each detected face (the legacy Pose model
  sees one person per image), puts that person's wrist on the hand's wrist: the hand
  belongs to the body it is drawn on;
- dlib (the gate's embedder) scores the operator's face in every step against a
  template enrolled from her enrolment frame at least tau_on, and the bystander's
  below tau_off.

Cost (2-core Xeon at load average 14, 8 helpers running): 71 s in all; the face/hand
checks (render + face detection + Hands, ~25 s there) run in the quick suite, the Pose
and dlib checks are marked slow.  Module-scoped fixtures share the work.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from igate.config import load_config
from igate.demo.scene import step_frames
from igate.perception.faces import FaceDetector
from igate.perception.hands import HandDetector
from igate.perception.types import Frame

#: What each step stages: (faces, hands, the rule's reading of the hand or None).
EXPECTED = {
    "enrol": (1, 0, None),
    "follow": (1, 0, None),
    "gesture-UP": (1, 1, "UP"),
    "gesture-LEFT": (1, 1, "LEFT"),
    "gesture-RIGHT": (1, 1, "RIGHT"),
    "gesture-DOWN": (1, 1, "DOWN"),
    "side-rest": (2, 0, None),
    # The bystander raises an open hand (HaGRID "four"): the paper's rule read it as UP (a
    # direction from any hand); with command intent (issue 17) an open palm is CENTER.
    "side-bystander": (2, 1, "CENTER"),
    "side-operator": (2, 1, "RIGHT"),
    "bystander": (1, 1, "CENTER"),
    "search": (0, 0, None),
}
#: Pose wrist to hand wrist (Hands landmark 0), in widths of the owner's face box:
#: measured 0.07-0.53 on these frames (Pose puts the wrist a few cm up the forearm
#: from the palm's base; DOWN, the anatomical stand-in, is the 0.53).
WRIST_MATCH_FACE_WIDTHS = 0.6


def _frame(img: np.ndarray, seq: int = 0) -> Frame:
    return Frame(seq=seq, image_bgr=img, t_rx=float(seq), t_decoded=float(seq), decode_ms=0.0)


@pytest.fixture(scope="module")
def frames() -> dict[str, np.ndarray]:
    return step_frames()


@pytest.fixture(scope="module")
def detections(frames):
    cfg = load_config()
    from igate.gesture.rule import RuleClassifier

    out = {}
    with FaceDetector.from_config(cfg.perception) as fd:
        hd = HandDetector(max_num_hands=4, static_image_mode=True)
        try:
            for i, (name, img) in enumerate(frames.items()):
                faces = fd.detect(_frame(img, i))
                hands = hd.detect(_frame(img, i))
                # the pointing pose enters after gesture.pose_enter_readings consecutive readings
                # (issue 17: one transitional frame never commands), as hands run at 15 Hz
                labels = []
                for h in hands:
                    rule = RuleClassifier.from_config(cfg.gesture)
                    for k in range(cfg.gesture.pose_enter_readings):
                        label = rule.update(h, t_s=k / 15.0).label
                    labels.append(label)
                out[name] = (faces, hands, labels)
        finally:
            hd.close()
    return out


def test_every_step_is_rendered(frames) -> None:
    assert set(frames) == set(EXPECTED)
    for img in frames.values():
        assert img.shape == (720, 960, 3) and img.dtype == np.uint8


@pytest.mark.parametrize("step", sorted(EXPECTED))
def test_faces_hands_and_the_rules_reading_per_step(detections, step) -> None:
    n_faces, n_hands, label = EXPECTED[step]
    faces, hands, labels = detections[step]
    assert len(faces) == n_faces, [f.box_norm for f in faces]
    assert len(hands) == n_hands, [h.box_norm for h in hands]
    if label is not None:
        assert labels == [label]


def test_the_bystanders_raised_hand_is_whole_in_the_picture(detections) -> None:
    """Side by side her raised hand is near the picture's left edge (at the standoff the field
    is 0.67 m wide): every landmark >= 0.03 of the width inside it (88 px measured; the
    pre-session-8 staging had her little finger at -23 px, and a demo read the cut hand OTHER
    on all its frames)."""
    (hand,) = detections["side-bystander"][1]
    assert hand.landmarks_norm[:, 0].min() >= 0.03, hand.landmarks_norm[:, 0].min()
    assert hand.landmarks_norm[:, 1].max() <= 0.97


def test_people_are_life_size_at_their_depth(detections) -> None:
    """The calibrated optics: a face box is ~214.5 px*m / d wide.  The operator's face is
    0.94 m from the camera at the standoff (228 px) and 1.3 m at enrolment (165 px); the
    bystander beside her stands 0.6 m further back (1.54 m: 139 px; session 8, was 0.15 m)."""
    def width_px(f):
        return f.box_norm[2] * 960

    (enrol,) = detections["enrol"][0]
    assert width_px(enrol) == pytest.approx(214.5 / 1.3, rel=0.1)
    (op,) = detections["gesture-UP"][0]
    assert width_px(op) == pytest.approx(214.5 / 0.94, rel=0.1)
    by, op2 = sorted(detections["side-rest"][0], key=lambda f: f.box_norm[0])
    assert width_px(op2) == pytest.approx(214.5 / 0.94, rel=0.1)
    assert width_px(by) == pytest.approx(214.5 / 1.54, rel=0.1)
    # The hand is hers at her depth: on a real adult hand the wrist to the tip of the
    # extended index finger is ~0.17 m (palm ~0.10 m + index ~0.08 m; landmarks, not skin).
    (hand,) = detections["gesture-UP"][1]
    lm = hand.landmarks_norm[:, :2] * np.array([960, 720])
    length_m = float(np.hypot(*(lm[8] - lm[0]))) * 0.94 / 1344.0
    assert 0.12 <= length_m <= 0.21, length_m


def test_the_staged_hand_positions_are_where_the_frames_show_the_hand(detections) -> None:
    """``operator_hand_views`` (the demo SVM's training positions) is computed from the staging
    alone; here it meets MediaPipe's hand on the rendered frames: the landmark box's centre
    within 0.01 of the frame, the hand's turn as the script's gesture says (no extra cost:
    the detections are the module's)."""
    from igate.demo.scene import operator_hand_views
    from igate.demo.training import POINTING

    views = operator_hand_views()
    assert {POINTING[v.rotation_deg] for v in views.values()} == set(views) == {"UP", "LEFT", "RIGHT", "DOWN"}
    assert {g: POINTING[v.rotation_deg] for g, v in views.items()} == {g: g for g in views}
    for step, gesture in (("gesture-UP", "UP"), ("gesture-LEFT", "LEFT"), ("gesture-RIGHT", "RIGHT"),
                          ("gesture-DOWN", "DOWN"), ("side-operator", "RIGHT")):
        (hand,) = detections[step][1]
        lm = hand.landmarks_norm[:, :2]
        centre = (lm.min(axis=0) + lm.max(axis=0)) / 2.0
        assert np.allclose(centre, views[gesture].centre_norm, atol=0.01), (step, centre, views[gesture])
    # the bystander's raised hand, side by side and alone (also training positions)
    from igate.demo.scene import bystander_alone_hand_view, bystander_side_hand_view

    for step, view in (("side-bystander", bystander_side_hand_view()), ("bystander", bystander_alone_hand_view())):
        (hand,) = detections[step][1]
        lm = hand.landmarks_norm[:, :2]
        centre = (lm.min(axis=0) + lm.max(axis=0)) / 2.0
        # Her hand is turned 20 deg (not a right angle): the box of the turned landmarks is
        # not the turned box of the photo's landmarks, whose centre the view computes (the
        # catalogue keeps the box, not the 21 points): 0.016 of the width here.
        tol = 0.01 if view.rotation_deg % 90.0 == 0.0 else 0.02
        assert np.allclose(centre, view.centre_norm, atol=tol), (step, centre, view)


def _pose_wrists(probe, img: np.ndarray, faces: list, i: int) -> list[tuple[float, float]]:
    """The product's body evidence (:class:`igate.perception.pose.PoseProbe`: the face's reach
    envelope, her own cell of the picture, other faces greyed; her whole region where the cell
    finds nobody) for face ``i`` of ``faces``.  A result counts as hers only if its nose lies on
    her face box; wrists with visibility < 0.5 or outside the frame are ignored.  Returns her
    visible wrists (px, full frame)."""
    from igate.binding import FaceRef

    h, w = img.shape[:2]
    refs = [FaceRef(track_id=k, centre_px=((f.box_norm[0] + f.box_norm[2] / 2) * w, (f.box_norm[1] + f.box_norm[3] / 2) * h),
                    width_px=f.box_norm[2] * w) for k, f in enumerate(faces)]
    f = faces[i]
    bx, by, bw, bh = f.box_norm[0] * w, f.box_norm[1] * h, f.box_norm[2] * w, f.box_norm[3] * h
    for split in (True, False):
        # Her cell first; where it finds nobody whose head is hers, her whole region (other
        # faces greyed), the product's own second look (binding.pose_whole_region_single): the
        # bystander 1.54 m away side by side (session 8) is found only there.
        ev = probe.probe(img, refs[i], load_config().binding, other_faces=refs, split_cells=split)
        if ev.nose_px is not None and bx <= ev.nose_px[0] <= bx + bw and by <= ev.nose_px[1] <= by + bh:
            return [(x, y) for x, y, vis in ev.wrists if vis >= 0.5 and 0.0 <= x < w and 0.0 <= y < h]
    return []


@pytest.fixture(scope="module")
def pose_model():
    from igate.perception.pose import PoseProbe

    with PoseProbe() as probe:
        yield probe


@pytest.mark.slow  # Pose on 7 frames and their regions: ~10 s idle, ~30 s at load 14
@pytest.mark.parametrize("step,owner", [
    ("gesture-UP", "operator"), ("gesture-LEFT", "operator"), ("gesture-RIGHT", "operator"),
    ("gesture-DOWN", "operator"), ("side-bystander", "bystander"), ("side-operator", "operator"),
    ("bystander", "bystander"),
])
def test_the_pose_wrist_of_the_hands_owner_meets_the_hand(frames, detections, pose_model, step, owner) -> None:
    img = frames[step]
    faces, (hand,), _ = detections[step]
    faces = sorted(faces, key=lambda f: f.box_norm[0])  # left to right
    # The operator is the nearer, larger face; alone, the one face is the owner.
    largest = max(range(len(faces)), key=lambda k: faces[k].box_norm[2])
    mine = largest if owner == "operator" or len(faces) == 1 else 1 - largest
    wrist = hand.landmarks_norm[0, :2] * np.array([960, 720])

    def distance(k: int) -> float:
        ws = _pose_wrists(pose_model, img, faces, k)
        fw = faces[k].box_norm[2] * 960
        return min((math.hypot(wx - wrist[0], wy - wrist[1]) / fw for wx, wy in ws), default=math.inf)

    d = distance(mine)
    assert d <= WRIST_MATCH_FACE_WIDTHS, f"{step}: the {owner}'s pose wrist is {d:.2f} face widths from the hand's wrist"
    for k in range(len(faces)):  # and the other person's body does not claim it
        if k != mine:
            assert distance(k) > WRIST_MATCH_FACE_WIDTHS, f"{step}: the other person's pose wrist is on the hand"


@pytest.fixture(scope="module")
def cosines(frames, detections):
    """dlib cosine of each step's faces to a template enrolled from the enrolment frame."""
    from igate.identity.embedder import EmbedderSpec

    emb = EmbedderSpec().build()

    def embed(name, face):
        return emb.embed(cv2.cvtColor(frames[name], cv2.COLOR_BGR2RGB), face)

    (enrol_face,) = detections["enrol"][0]
    template = embed("enrol", enrol_face)
    template = template / np.linalg.norm(template)
    out = {}
    for name, (faces, _, _) in detections.items():
        out[name] = sorted((float(embed(name, f) @ template), f.box_norm[2]) for f in faces)
    return out


@pytest.mark.slow  # the dlib model load and ~13 embeddings: ~8 s idle, ~24 s at load 14
def test_the_operator_scores_above_tau_on_in_every_step_and_the_bystander_below_tau_off(cosines) -> None:
    ident = load_config().identity
    tau_on, tau_off = ident.dlib.tau_on, ident.dlib.tau_off
    for step, (n_faces, _, _) in EXPECTED.items():
        scores = cosines[step]
        assert len(scores) == n_faces
        if step == "search":
            continue
        by_size = sorted(scores, key=lambda s: -s[1])
        if step == "bystander":
            assert by_size[0][0] < tau_off, (step, scores)
            continue
        assert by_size[0][0] >= tau_on, (step, scores)  # the operator: the nearest face
        if n_faces == 2:
            assert by_size[1][0] < tau_off, (step, scores)
