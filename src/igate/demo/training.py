"""``igate demo --classifier svm``: train the RBF-SVM on real hand photos first.

Training data are MediaPipe landmarks extracted from the bundled real photographs
(``igate/assets/hands``) — the pointing hand cut out of ``pointing_up.jpg`` and the
V-sign of ``victory.jpg`` — under rotations, on a 960×720 canvas (views of real photos;
no coordinate is jittered synthetically).

Where the views are (session 6).  The SVM's features are the paper's Eq. 1 (variant
``image``): absolute image coordinates, on purpose invariant to nothing
(``igate.gesture.features``; the paper's scale-dependence finding is about exactly these
features), so the SVM reads a hand only where training views put hands.  The views are
therefore placed where the demo scene shows the operator's hand, derived from the scene's
own staging (:func:`igate.demo.scene.operator_hand_views`: the people catalogue, the arm
poses, the 0.94 m standoff, the emulator's focal length): each gesture's hand centre and
the bystander's raised hand side by side, with every jitter rotation, and each gesture's
centre moved by the first ``DRIFT_M`` of the motion the gesture commands.  The pointing,
victory and thumbs photos are also used mirrored (a left hand: the scene's RIGHT is the
operator's left hand, and without it the obeyed RIGHT's drifting hand read DOWN).  **Every class is placed at every one of these positions** (else the
position alone would tell a pointing hand from a thumb), and every photo is resized so
that its palm is the operator's at the standoff (the palm length, MediaPipe's, not the
photo's height: a rotated photo keeps its hand's size).  Before session 6 the views sat at
y 0.5 of the frame at two x positions and the restaged scene (her own arm: the wrist at y
0.82 for LEFT/RIGHT) read OTHER on every hand.  Those views are kept beside the scene's
(the union, :data:`FRAME_POSITIONS` x :data:`FRAME_SCALES`, base rotation): a user may
hold a hand anywhere in view, and with the scene's views alone an open palm at the
frame's centre read BACK (docs/reliability.md).  The bystander's hand alone (step 5) is a
centre too, and the open palms are also mirrored (her left-hand palm read FORWARD there).

Vocabulary: the pointing hand rotated gives UP / LEFT / DOWN / RIGHT (what the demo's
scene shows), the V-sign upright and upside down gives FORWARD / BACK (the notbowen
convention), three open palms (HaGRID "four" crops, four rotations: a palm is a palm
at any tilt) give CENTER, and OTHER — hands that are not gestures — comes from the
thumbs-down photo in four rotations (so also thumbs-up and sideways thumbs) and three
HaGRID "call" crops in four rotations (see the assets' ATTRIBUTION.md).  Issue 17 adds
real landmark rows of public photos and a public video, stored as landmarks only
(``assets/hands/demo_extra_hands.npz``, built by ``tests/gesture/data/make_other_train.py
--demo-only`` with :func:`render_views`, the same views), all OTHER: Google's thumbs-up,
the relaxed hands of ``google_sample_woman_hands.jpg`` and the shared test video's
thumbs-up hand.  The false-command rate on the shipped non-vocabulary set, and the
alternatives tried, are in docs/reliability.md.  Eight classes; the open-set reject
threshold is chosen by ``igate train``'s leave-one-block-out over these views.

``python -m igate.demo.training OUT.npz`` writes this training session (for
``igate eval gesture OUT.npz --blocks 4 --nonvocab ...``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

# rotation (deg, counter-clockwise on screen) -> label, per photo
POINTING = {0.0: "UP", 90.0: "LEFT", 180.0: "DOWN", 270.0: "RIGHT"}
VICTORY = {0.0: "FORWARD", 180.0: "BACK"}
PALM_CENTER = {0.0: "CENTER", 90.0: "CENTER", 180.0: "CENTER", 270.0: "CENTER"}  # a palm is a palm at any tilt
THUMB_OTHER = {0.0: "OTHER", 90.0: "OTHER", 180.0: "OTHER", 270.0: "OTHER"}
CALL_OTHER = {0.0: "OTHER", 90.0: "OTHER", 180.0: "OTHER", 270.0: "OTHER"}
JITTER_DEG = (-12.0, 0.0, 12.0)  # small real rotations of the same photos
CANVAS_WH_PX = (960, 720)
#: Which way each pointing gesture points in the picture (x right, y down): obeyed, the
#: aircraft moves that way, so the scene (her hand with it) moves the other way.
GESTURE_IMAGE_DIR = {"UP": (0.0, -1.0), "DOWN": (0.0, 1.0), "LEFT": (-1.0, 0.0), "RIGHT": (1.0, 0.0)}
#: The second view position per gesture: her hand once the aircraft has moved this far
#: obeying it (0.05 m, the demo claims' least displacement per gesture, is 71 px at the
#: 0.94 m standoff: 0.07 of the width, 0.10 of the height), so a reading does not fall off
#: the trained region on the first frames of the motion.
DRIFT_M = 0.05
#: Palm length (wrist -> middle MCP) of a photo's hand: the median of MediaPipe's reading on
#: the photo itself and placed at these scales of the canvas height (one reading is noisy:
#: the pointing cut-out reads 36-51 px over scales 0.40-0.60; the small HaGRID crops need
#: the canvas, the 640-px thumbs-down photo is found only at its own size or >= 0.9).
_MEASURE_SCALES = (0.45, 0.55)
_MEASURE_SCALES_MORE = (0.35, 0.65, 0.8, 1.0)  # only if none of the above finds the hand
#: The views of before session 6, kept beside the scene's (the union): the rotated photo's
#: height at these fractions of the frame's, centred at these positions.  A user of the demo
#: SVM may hold a hand anywhere in view, and the evaluation stills sit there
#: (``nonvocab_hands.npz``: x 0.35/0.5/0.65, y 0.5, height 0.5): with the scene's views
#: alone the shipped SVM's false commands on that set rose from 3 / 138 to 18 / 138
#: (docs/reliability.md).
FRAME_SCALES = (0.45, 0.55)
FRAME_POSITIONS = ((0.35, 0.5), (0.65, 0.5))
#: The frame views' rotations: the base rotation only (before session 6 also the jitters;
#: with them the render cost rose by 12 views per base rotation, and the demo-SVM test past
#: its 31 s budget).
FRAME_JITTER_DEG = (0.0,)


@dataclass(frozen=True)
class DemoViews:
    """Where every training view is placed: ``centres`` (x, y as fractions of the 960x720
    frame) with every jitter rotation, ``drifted`` (one per leading centre: the operator's
    gestures) with the base rotation only; each hand at ``palm_px`` (palm length in picture
    pixels: the operator's at the standoff); and ``frame_positions`` x ``frame_scales`` (the
    views of before session 6: the rotated photo's height as a fraction of the frame's) with
    the base rotation (:data:`FRAME_JITTER_DEG`)."""

    centres: tuple[tuple[float, float], ...]
    drifted: tuple[tuple[float, float], ...]
    palm_px: float
    frame_positions: tuple[tuple[float, float], ...] = FRAME_POSITIONS
    frame_scales: tuple[float, ...] = FRAME_SCALES


def demo_views() -> DemoViews:
    """The view positions (:func:`demo_view_positions`) and the hand size: the operator's
    palm at the standoff (the cut-out's palm, measured by MediaPipe, times the scene's
    life-size scale)."""
    from igate.demo.scene import hand_cutout, operator_hand_views

    centres, drifted = demo_view_positions()
    k = {v.px_per_photo_px for v in operator_hand_views().values()}
    if len(k) != 1:
        raise ValueError(f"operator_hand_views: expected one life-size scale, got {sorted(k)}")
    palm = _palm_px_of(hand_cutout())  # the cut-out keeps the photo's pixels
    return DemoViews(centres, drifted, palm * k.pop())


def demo_view_positions() -> tuple[tuple[tuple[float, float], ...], tuple[tuple[float, float], ...]]:
    """(centres, drifted), derived from the demo scene's own staging
    (:func:`igate.demo.scene.operator_hand_views`, :func:`~igate.demo.scene.bystander_side_hand_view`):
    the image features (the paper's Eq. 1) are absolute coordinates, so a hand is read only
    where training views put hands.  The bystander's raised hand side by side is a centre
    too (no drift: she is never obeyed), so that her open palm reads CENTER there, the
    vocabulary gesture the binding claims need her to show; and her hand alone (step 5),
    where with the frame views (:data:`FRAME_POSITIONS`) but not this one her open palm
    read FORWARD (kernel 0.88: an open palm of a bystander as a motion)."""
    from igate.demo.scene import STANDOFF_M, bystander_alone_hand_view, bystander_side_hand_view, operator_hand_views
    from igate.emulator.camera import EFFECTIVE_FOCAL_PX

    w, h = CANVAS_WH_PX
    shift_px = EFFECTIVE_FOCAL_PX * DRIFT_M / STANDOFF_M
    centres, drifted = [], []
    for g, v in operator_hand_views().items():
        dx, dy = GESTURE_IMAGE_DIR[g]
        centres.append(v.centre_norm)
        drifted.append((v.centre_norm[0] - dx * shift_px / w, v.centre_norm[1] - dy * shift_px / h))
    centres.append(bystander_side_hand_view().centre_norm)
    centres.append(bystander_alone_hand_view().centre_norm)
    return tuple(centres), tuple(drifted)


_DETECTOR: list[Any] = []


def _detect(image: np.ndarray):
    from igate.perception.types import Frame

    det = _DETECTOR[0]
    return det.detect(Frame(seq=0, image_bgr=image, t_rx=0.0, t_decoded=0.0, decode_ms=0.0))


def _palm_px_of(image: np.ndarray) -> float:
    """Palm length of the hand in ``image``, in the image's own pixels (MediaPipe; see _MEASURE_SCALES)."""
    from igate.gesture.photos import place_on_canvas

    found = []
    with _hands():
        for scales in ((None, *_MEASURE_SCALES), _MEASURE_SCALES_MORE):
            for sc in scales:
                s = 1.0 if sc is None else sc * CANVAS_WH_PX[1] / image.shape[0]
                view = image if sc is None else place_on_canvas(image, canvas_wh_px=CANVAS_WH_PX, scale=sc,
                                                                centre_norm=(0.5, 0.5))
                hands = _detect(view)
                if hands:
                    lm = hands[0].landmarks_norm[:, :2] * np.array([view.shape[1], view.shape[0]], dtype=float)
                    found.append(float(np.hypot(*(lm[9] - lm[0]))) / s)
            if found:
                break
    if not found:
        raise ValueError("demo training photo: MediaPipe finds no hand to measure its palm")
    return float(np.median(found))


class _hands:
    """One static-mode MediaPipe Hands for all views (re-entrant)."""

    def __enter__(self):
        from igate.perception.hands import HandDetector

        self.own = not _DETECTOR
        if self.own:
            _DETECTOR.append(HandDetector(static_image_mode=True, max_num_hands=1))
        return self

    def __exit__(self, *exc):
        if self.own:
            _DETECTOR.pop().close()


def render_views(sources: Sequence[tuple[Any, ...]], views: DemoViews | None = None) -> list[dict[str, Any]]:
    """MediaPipe landmarks of every view of each ``(image, {base rotation: label})`` source
    (or ``(image, table, palm_px)`` when the hand's palm length in the image is known, e.g.
    from tracking-mode landmarks): each photo rotated to each base rotation, resized so
    that its palm is ``views.palm_px`` whatever the rotation, pasted on a plain 960x720
    canvas at every centre (with each jitter rotation) and every drifted position (base
    rotation).  Views with no hand are skipped.  Returns rows ``{landmarks, label,
    handedness, rotation_deg, position, resize}``."""
    from igate.gesture.photos import place_on_canvas, rotate_image

    views = views or demo_views()
    out: list[dict[str, Any]] = []
    with _hands():
        for image, table, *known in sources:
            resize = views.palm_px / (float(known[0]) if known else _palm_px_of(image))
            for base, label in table.items():
                # Row order (the blocked protocols hold out contiguous blocks of a class): jitter
                # by jitter, each drifted view beside its centre's, so a held-out block is
                # mostly one jitter rotation whose positions stay trained at the other jitters.
                # The frame views (None: the scene's palm size) follow each jitter's scene views.
                plan = []
                for j in JITTER_DEG:
                    mid = j not in (JITTER_DEG[0], JITTER_DEG[-1])
                    plan += [(base + j, pos, None) for i, c in enumerate(views.centres)
                             for pos in ((c, views.drifted[i]) if mid and i < len(views.drifted) else (c,))]
                    if j in FRAME_JITTER_DEG:
                        plan += [(base + j, pos, sc) for sc in views.frame_scales for pos in views.frame_positions]
                for rot, pos, sc in plan:
                    rimg = rotate_image(image, rot)
                    scale = resize * rimg.shape[0] / CANVAS_WH_PX[1] if sc is None else sc
                    canvas = place_on_canvas(rimg, canvas_wh_px=CANVAS_WH_PX, scale=scale, centre_norm=pos)
                    hands = _detect(canvas)
                    if hands:
                        out.append({"landmarks": hands[0].landmarks_norm, "label": label, "handedness": hands[0].handedness,
                                    "rotation_deg": float(rot), "position": [round(float(c), 4) for c in pos],
                                    "resize": round(float(scale * CANVAS_WH_PX[1] / rimg.shape[0]), 4)})
    return out


def demo_training_session():
    """A :class:`igate.gesture.dataset.Session` of landmarks from the bundled photos."""
    from igate.demo.scene import hand_cutout
    from igate.gesture.dataset import Session
    from igate.gesture.photos import bundled_hand_photos

    import cv2

    photos = bundled_hand_photos()
    read = lambda name: cv2.imread(str(photos[name]), cv2.IMREAD_COLOR)  # noqa: E731
    # Each of these also mirrored: the same hand as a left hand (the scene's RIGHT is the
    # operator's left hand: her photo flipped), so handedness is no cue for any class.
    sources = []
    for image, table in ((hand_cutout(), POINTING), (read("victory"), VICTORY), (read("thumbs_down"), THUMB_OTHER)):
        sources += [(image, table), (cv2.flip(image, 1), table)]
    # The open palms too (session 6, with the frame views): the bystander is staged mirrored
    # (her right hand, a left hand in the picture) and alone her open palm read FORWARD
    # (kernel 0.88, nearest the mirrored V-signs) while only right-hand palms were CENTER.
    for n in sorted(photos):
        if n.startswith("hagrid_four_"):
            sources += [(read(n), PALM_CENTER), (cv2.flip(read(n), 1), PALM_CENTER)]
    sources += [(read(n), CALL_OTHER) for n in sorted(photos) if n.startswith("hagrid_call_")]
    rows = render_views(sources)
    lms = [r["landmarks"] for r in rows]
    labels = [r["label"] for r in rows]
    hands = [r["handedness"] for r in rows]
    extra = _extra_rows()
    lms += list(extra.landmarks)
    labels += [str(x) for x in extra.labels]
    hands += [str(x) for x in extra.handedness]
    n = len(labels)
    return Session(landmarks=np.asarray(lms, dtype=float), labels=np.asarray(labels), seq=np.arange(n),
                   t_s=np.arange(n, dtype=float), image_w_px=960, image_h_px=720, handedness=np.asarray(hands),
                   meta={"background": "plain canvas", "illumination": "photo", "session_id": "demo-photos",
                         "notes": "MediaPipe landmarks of the bundled real hand photos (rotations, placed where the "
                                  "demo scene shows the operator's hand, at her hand's size); CENTER = open palms, "
                                  "OTHER = thumbs and 'call' hands; plus assets/hands/demo_extra_hands.npz "
                                  "(landmarks of two public photos and a public video, the same views)"})


EXTRA_ROWS = Path(__file__).resolve().parent.parent / "assets" / "hands" / "demo_extra_hands.npz"


def _extra_rows():
    """The bundled landmark rows of public photos the demo does not ship as images (labels inside)."""
    from igate.gesture.dataset import load_session

    s = load_session(EXTRA_ROWS)
    if s.image_wh_px != (960, 720) or not s.has_depth:
        raise ValueError(f"{EXTRA_ROWS}: expected 3-D landmarks on a 960x720 canvas, got {s.image_wh_px}")
    return s


def train_demo_svm(out_path: str | Path, *, session: Any = None):
    """Train and save the demo SVM (on ``session``, default :func:`demo_training_session`); returns the artifact path."""
    from igate.gesture.train import train_from_sessions

    res = train_from_sessions([session if session is not None else demo_training_session()], out_path,
                              feature_variant="image")
    return res.path


if __name__ == "__main__":
    import sys

    from igate.gesture.dataset import save_session

    if len(sys.argv) != 2:
        raise SystemExit("usage: python -m igate.demo.training OUT.npz")
    print(save_session(sys.argv[1], demo_training_session()))
