"""Binding, session 9: a re-check find whose keypoints do not look like a face is no face
(``binding.recheck_face_geometry``: issue 17's keypoint test, ``perception.face_filter``, applied to
the hidden-face pass of the close-up re-check).

A stand-in detector with known keypoints, and a known answer on a real composite: validation set
D's composite 266 (``igate eval binding --split 5 --pairs 40``), the person of
``google_sample_woman_hands.jpg`` 6.6 fw beside the person of a HaGRID ``call`` photo, where the
hidden-face pass finds a "face" in her raised hands and refuses her own hand
(``unseen_face_in_reach``).  Cost: ~3 s (2 photos segmented and detected, 1 composite bound twice).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from binding_people import composite_binder, people_fixture
from shared_testdata import MEDIAPIPE_WARNINGS

from igate.binding import FaceRef
from igate.config import Config
from igate.perception.pose import faces_near, recheck_geometry
from igate.perception.types import FaceDetection

pytestmark = MEDIAPIPE_WARNINGS
CFG = Config()
OFF = CFG.binding


def test_the_rule_is_on_by_default_for_the_hidden_pass_only() -> None:
    assert OFF.recheck_face_geometry and not OFF.recheck_face_geometry_all
    geo = recheck_geometry(CFG)
    assert geo is not None and geo.max_nose_eye_ratio == CFG.perception.face_max_nose_eye_ratio
    assert recheck_geometry(replace(CFG, binding=replace(OFF, recheck_face_geometry=False))) is None


class _Detector:
    """Finds one 60 px "face" at the frame point ``at_px`` on every square centred on ``centre_px``
    (the re-check's squares are), with the given keypoints (fractions of its box)."""

    def __init__(self, keypoints_frac: list[tuple[float, float]], *, at_px: tuple[float, float],
                 centre_px: tuple[float, float]) -> None:
        self.kp = np.asarray(keypoints_frac, dtype=np.float64)
        self.at, self.centre = at_px, centre_px

    def detect(self, frame):
        h, w = frame.image_bgr.shape[:2]
        cx, cy = self.at[0] - (self.centre[0] - w / 2), self.at[1] - (self.centre[1] - h / 2)  # in the crop
        bw, bh = 60.0 / w, 60.0 / h
        x0, y0 = cx / w - bw / 2, cy / h - bh / 2
        kp = np.column_stack([x0 + self.kp[:, 0] * bw, y0 + self.kp[:, 1] * bh])
        return [FaceDetection(box_norm=(x0, y0, bw, bh), keypoints_norm=kp, score=0.9, seq=0, t_rx=0.0,
                              image_w_px=w, image_h_px=h)]


FACE_KP = [(0.35, 0.4), (0.65, 0.4), (0.5, 0.6), (0.5, 0.78), (0.1, 0.45), (0.9, 0.45)]  # eyes, nose, mouth, ears
HAND_KP = [(0.45, 0.4), (0.55, 0.4), (0.5, 0.9), (0.5, 0.7), (0.1, 0.45), (0.9, 0.45)]  # eyes 0.10 apart, mouth above the nose


def test_a_hidden_find_that_is_no_face_by_its_keypoints_is_dropped() -> None:
    img = np.full((720, 960, 3), 128, np.uint8)
    her = FaceRef(1, (300.0, 300.0), 80.0)
    far = [FaceRef(2, (900.0, 650.0), 80.0)]  # the only other tracked face, far away
    geo = recheck_geometry(CFG)
    for kp, kept in ((FACE_KP, True), (HAND_KP, False)):
        det = _Detector(kp, at_px=(372.0, 300.0), centre_px=her.centre_px)  # 0.9 fw beside her face
        found = faces_near(det, img, her, OFF, tracked=far + [her], hidden_detector=det, geometry=geo)
        hidden = [f for f in found if f.track_id <= -101]
        plain = [f for f in found if f.track_id > -101]
        assert len(hidden) == (1 if kept else 0), kp
        assert len(plain) == 1  # the plain re-check's finds are not tested unless recheck_face_geometry_all
        assert abs(plain[0].centre_px[0] - 372.0) < 1 and abs(plain[0].centre_px[1] - 300.0) < 1
        every = faces_near(det, img, her, replace(OFF, recheck_face_geometry_all=True), tracked=far + [her],
                           hidden_detector=det, geometry=geo)
        assert len(every) == (2 if kept else 0)
        # without the geometry the "face" in the hands is a hidden face
        assert len(faces_near(det, img, her, OFF, tracked=far + [her], hidden_detector=det)) == 2


real = people_fixture(("images", "google_samples", "google_sample_woman_hands.jpg"),
                      ("images", "hagrid_sample", "call", "1d65a858-623a-4984-9420-958c7e870c3e.jpg"), cfg=CFG)


def test_composite_d266_her_own_hand_refused_for_a_face_in_her_hands_is_bound(real) -> None:
    from igate.analysis.binding_eval import CompositeSpec

    # set D's composite 266 (its placement drawn by composite_plan), persons renumbered 0, 1
    spec = CompositeSpec((0, 1), "side_by_side", 6.566793926051202, front=1, face_width_px=98.28257847899302,
                         rise_fw=(0.0, 0.24265729874258207))
    plain = replace(CFG, binding=replace(OFF, recheck_face_geometry=False))
    faces, off = composite_binder(real, spec, plain, fields=("owner", "bound_to", "detail"))(plain.binding)
    assert sorted(faces) == [0, 1]
    assert (0, None, "unseen_face_in_reach") in off and (0, 0, "pose") not in off
    faces, on = composite_binder(real, spec, CFG, fields=("owner", "bound_to", "detail"))(CFG.binding)
    assert (0, 0, "pose") in on  # her own hand bound
    assert all(b in (None, o) for o, b, _ in off + on)  # nobody's hand bound to another, either way
