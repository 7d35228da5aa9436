"""``igate demo --classifier svm``: train the RBF-SVM on real hand photos first.

Training data are MediaPipe landmarks extracted from the bundled real photographs
(``igate/assets/hands``) — the pointing hand cut out of ``pointing_up.jpg`` and the
V-sign of ``victory.jpg`` — under rotations, scales and positions on a 960×720
canvas (views of real photos; no coordinate is jittered synthetically).

Vocabulary: the pointing hand rotated gives UP / LEFT / DOWN / RIGHT (what the demo's
scene shows), the V-sign upright and upside down gives FORWARD / BACK (the notbowen
convention), three open palms (HaGRID "four" crops, four rotations: a palm is a palm
at any tilt) give CENTER, and OTHER — hands that are not gestures — comes from the
thumbs-down photo in four rotations (so also thumbs-up and sideways thumbs) and three
HaGRID "call" crops in four rotations (see the assets' ATTRIBUTION.md).  Issue 17 adds
real landmark rows of two more public photos, stored as landmarks only
(``assets/hands/demo_extra_hands.npz``, built by ``tests/gesture/data/make_other_train.py``
with the same views), both OTHER: Google's thumbs-up and the relaxed hands of
``google_sample_woman_hands.jpg``.  The false-command rate on the shipped non-vocabulary
set, and the alternatives tried, are in docs/reliability.md.  Eight classes; the open-set reject threshold is chosen by
``igate train``'s leave-one-block-out over these views.

``python -m igate.demo.training OUT.npz`` writes this training session (for
``igate eval gesture OUT.npz --blocks 4 --nonvocab ...``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

# rotation (deg, counter-clockwise on screen) -> label, per photo
POINTING = {0.0: "UP", 90.0: "LEFT", 180.0: "DOWN", 270.0: "RIGHT"}
VICTORY = {0.0: "FORWARD", 180.0: "BACK"}
PALM_CENTER = {0.0: "CENTER", 90.0: "CENTER", 180.0: "CENTER", 270.0: "CENTER"}  # a palm is a palm at any tilt
THUMB_OTHER = {0.0: "OTHER", 90.0: "OTHER", 180.0: "OTHER", 270.0: "OTHER"}
CALL_OTHER = {0.0: "OTHER", 90.0: "OTHER", 180.0: "OTHER", 270.0: "OTHER"}
JITTER_DEG = (-12.0, 0.0, 12.0)  # small real rotations of the same photos
SCALES = (0.45, 0.55)  # photo height / canvas height
POSITIONS = ((0.35, 0.5), (0.65, 0.5))


def demo_training_session():
    """A :class:`igate.gesture.dataset.Session` of landmarks from the bundled photos."""
    from igate.demo.scene import hand_cutout
    from igate.gesture.dataset import Session
    from igate.gesture.photos import bundled_hand_photos, landmarks_from_images

    import cv2

    photos = bundled_hand_photos()
    read = lambda name: cv2.imread(str(photos[name]), cv2.IMREAD_COLOR)  # noqa: E731
    sources = [(hand_cutout(), POINTING), (read("victory"), VICTORY), (read("thumbs_down"), THUMB_OTHER)]
    sources += [(read(n), PALM_CENTER) for n in sorted(photos) if n.startswith("hagrid_four_")]
    sources += [(read(n), CALL_OTHER) for n in sorted(photos) if n.startswith("hagrid_call_")]
    lms, labels, hands = [], [], []
    for image, table in sources:
        for base, label in table.items():
            views = landmarks_from_images([image], rotations_deg=[base + j for j in JITTER_DEG], scales=SCALES,
                                          canvas_wh_px=(960, 720), positions_norm=POSITIONS)
            for v in views:
                lms.append(v.landmarks_norm)
                labels.append(label)
                hands.append(v.handedness)
    extra = _extra_rows()
    lms += list(extra.landmarks)
    labels += [str(x) for x in extra.labels]
    hands += [str(x) for x in extra.handedness]
    n = len(labels)
    return Session(landmarks=np.asarray(lms, dtype=float), labels=np.asarray(labels), seq=np.arange(n),
                   t_s=np.arange(n, dtype=float), image_w_px=960, image_h_px=720, handedness=np.asarray(hands),
                   meta={"background": "plain canvas", "illumination": "photo", "session_id": "demo-photos",
                         "notes": "MediaPipe landmarks of the bundled real hand photos (rotations, scales, "
                                  "positions); CENTER = open palms, OTHER = thumbs and 'call' hands; plus "
                                  "assets/hands/demo_extra_hands.npz (landmarks of two public photos)"})


EXTRA_ROWS = Path(__file__).resolve().parent.parent / "assets" / "hands" / "demo_extra_hands.npz"


def _extra_rows():
    """The bundled landmark rows of public photos the demo does not ship as images (labels inside)."""
    from igate.gesture.dataset import load_session

    s = load_session(EXTRA_ROWS)
    if s.image_wh_px != (960, 720) or not s.has_depth:
        raise ValueError(f"{EXTRA_ROWS}: expected 3-D landmarks on a 960x720 canvas, got {s.image_wh_px}")
    return s


def train_demo_svm(out_path: str | Path):
    """Train and save the demo SVM; returns the artifact path."""
    from igate.gesture.train import train_from_sessions

    res = train_from_sessions([demo_training_session()], out_path, feature_variant="image")
    return res.path


if __name__ == "__main__":
    import sys

    from igate.gesture.dataset import save_session

    if len(sys.argv) != 2:
        raise SystemExit("usage: python -m igate.demo.training OUT.npz")
    print(save_session(sys.argv[1], demo_training_session()))
