"""Builds the auxiliary training sets of hands that are NOT gestures (issue 17: an SVM's OTHER class).

Run ``IGATE_SHARED_DATA=/work/shared/data python tests/gesture/data/make_other_train.py`` (``--demo-only``:
only ``demo_extra_hands.npz``).
Writes two test sessions, both marked ``meta["auxiliary"] = True`` (``igate.gesture.train``: in
every fold's training, never held out when the reject threshold is calibrated):

``other_train_photos.npz`` (3-D, 960x720 canvas)
    MediaPipe Hands (legacy, static mode) landmarks of real photos, each in 4 base
    rotations (0/90/180/270) x jitter (-12/0/+12 deg) x 2 scales x 2 positions, like the
    demo's training views (``igate.demo.training``):

    * ``thumbs_down.jpg`` (bundled, Apache-2.0: so also thumbs-up and sideways thumbs),
      Google's ``thumbs_up.jpg`` and ``google_sample_woman_hands.jpg`` (two relaxed open
      hands held sideways, fingers to the upper left, not upright; MediaPipe returns one)
      from ``../shared/data/images/google_samples`` (WasmEdge/mediapipe-rs
      ``assets/testdata/img/``, Apache-2.0) -> ``OTHER`` (notbowen's Stop is an upright palm);
    * the three bundled HaGRID ``call`` crops (CC BY-SA 4.0) -> ``OTHER``;
    * the three bundled HaGRID ``four`` crops (open palms, CC BY-SA 4.0): upright (0 deg
      base) -> ``CENTER`` (an upright open palm is notbowen's Stop), tilted 90/180/270 ->
      ``OTHER`` (notbowen's vocabulary is orientation-dependent: a palm pointing down is
      not Stop).  Only for SVMs of the notbowen vocabulary; the demo keeps its own
      convention (a palm is CENTER at any tilt).

``other_train_fists_kazuhito00.npz`` (2-D kinivi rows)
    The ``Close`` (fist) rows of the Kazuhito00 subset shipped beside this file
    (``kazuhito00/``, Apache-2.0) -> ``OTHER``.

``other_train_video.npz`` (3-D, 960x720 canvas; session 6)
    The hand of ``../shared/data/videos/gesture_recognizer_test_video.mp4`` (a second
    person's thumbs-up, google-ai-edge/mediapipe-samples test media, Pixabay video 44639,
    Apache-2.0 repository): ``VIDEO_CROPS`` hand crops evenly spaced over the video's hand
    frames (MediaPipe tracking mode gives the hand box, + 40% margin), each in the views
    above -> ``OTHER`` (thumbs up, sideways and down).

``src/igate/assets/hands/demo_extra_hands.npz`` (3-D, 960x720; for the demo's SVM)
    The demo's own views (``igate.demo.training.render_views``; session 6: where the demo
    scene shows the operator's hand, at her hand's size, and the frame views of before:
    ``FRAME_POSITIONS`` x ``FRAME_SCALES``) of the two photos the demo does
    not bundle as images, both ``OTHER``:
    Google's ``thumbs_up.jpg`` and the relaxed hands of ``google_sample_woman_hands.jpg``.
    Chosen over three alternatives (none; thumbs-up only; the woman's hands as CENTER) by
    leave-one-photo-out on the demo's own training photos and the blocked protocol of
    ``igate eval gesture``; docs/reliability.md gives every alternative's numbers.
    Session 6 adds the video's rows above (``OTHER``): the demo's OTHER class had one
    person's thumbs; the video is another person, hand and camera.

Disjoint from the evaluation set ``nonvocab_hands.npz`` (``make_nonvocab.py``: other HaGRID
photos, the mediapipe-samples photos, MediaPipe's expected fist): no photo is in both.
Only landmarks are stored, no pixels.  Not used for the rule (its constants are angles).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1]))  # tests/ for shared_testdata

from shared_testdata import data_path  # noqa: E402

APACHE_GOOGLE = "Google MediaPipe sample image via WasmEdge/mediapipe-rs assets/testdata/img, Apache-2.0"
CC_BY_SA = "HaGRID sample crop, CC BY-SA 4.0 (hukenovs/hagrid via google-ai-edge/mediapipe testdata; bundled in igate/assets/hands)"
APACHE_VIDEO = ("google-ai-edge/mediapipe-samples test media (Pixabay video 44639), Apache-2.0 repository; "
                "via ../shared/data/videos")
JITTER_DEG = (-12.0, 0.0, 12.0)
VIDEO_CROPS = 6  # 6 crops x 48 views: about as many rows as the other sources together
SCALES = (0.45, 0.55)
POSITIONS = ((0.35, 0.5), (0.65, 0.5))


def _video_hand_crops(n: int, *, with_palm: bool = False) -> list[tuple]:
    """``n`` hand crops (frame number, BGR crop[, palm length in px by the tracking-mode
    landmarks]) evenly spaced over the test video's hand frames."""
    from igate.gesture.capture import video_frames
    from igate.perception.hands import HandDetector

    found = []
    with HandDetector(max_num_hands=1) as det:  # tracking mode, as deployed
        for f in video_frames(data_path("videos", "gesture_recognizer_test_video.mp4")):
            hands = det.detect(f)
            if hands:
                found.append((f.seq, f.image_bgr, hands[0].landmarks_norm))
    picks = [found[int(round(i))] for i in np.linspace(0, len(found) - 1, n)]
    out = []
    for seq, img, lm in picks:
        h, w = img.shape[:2]
        x0, y0, x1, y1 = lm[:, 0].min() * w, lm[:, 1].min() * h, lm[:, 0].max() * w, lm[:, 1].max() * h
        m = 0.4 * max(x1 - x0, y1 - y0)
        crop = img[int(max(0, y0 - m)):int(min(h, y1 + m)), int(max(0, x0 - m)):int(min(w, x1 + m))].copy()
        palm = float(np.hypot((lm[9, 0] - lm[0, 0]) * w, (lm[9, 1] - lm[0, 1]) * h))
        out.append((seq, crop, palm) if with_palm else (seq, crop))
    return out


def demo_extra(video_crops: list[tuple] | None = None) -> None:
    """``demo_extra_hands.npz``: thumbs_up.jpg, the woman's relaxed hands and the video's crops,
    all OTHER, in the demo's own views (``igate.demo.training.render_views``: placed where the
    demo scene shows the operator's hand, at her hand's size), not the views above."""
    import cv2

    from igate.demo.training import render_views
    from igate.gesture.dataset import Session, save_session

    all_rot = {0.0: "OTHER", 90.0: "OTHER", 180.0: "OTHER", 270.0: "OTHER"}
    named = [(f"{n}", (cv2.imread(str(data_path("images", "google_samples", n))), all_rot)) for n in
             ("thumbs_up.jpg", "google_sample_woman_hands.jpg")]
    # The video's crops: static-mode palm readings on them scatter 25-136 px, so their hand
    # size is the tracking-mode landmarks' palm on the frame (the crop keeps its pixels).
    named += [(f"gesture_recognizer_test_video.mp4 frame {seq}", (crop, all_rot, palm)) for seq, crop, palm in
              (video_crops if video_crops is not None else _video_hand_crops(VIDEO_CROPS, with_palm=True))]
    drows, dlms = [], []
    for source, src in named:
        video = "frame" in source
        for r in render_views([src]):
            dlms.append(r.pop("landmarks"))
            drows.append(dict(r, source=source, pose="thumbs-up (video)" if video else
                              ("thumbs-up" if source.startswith("thumbs") else "relaxed open hand"),
                              licence=APACHE_VIDEO if video else APACHE_GOOGLE))
    demo = Session(landmarks=np.asarray(dlms), labels=np.array([r["label"] for r in drows]), seq=np.arange(len(drows)),
                   t_s=np.arange(len(drows)) / 15.0, image_w_px=960, image_h_px=720,
                   handedness=np.array([r["handedness"] for r in drows]),
                   meta={"session_id": "demo-extra-hands", "source": "public photos (tests/gesture/data/make_other_train.py)",
                         "background": "plain canvas", "illumination": "photo", "rows": drows,
                         "notes": "MediaPipe landmarks (no pixels) of Google's thumbs_up.jpg and "
                                  "google_sample_woman_hands.jpg and of the shared test video's thumbs-up hand, "
                                  "all OTHER, for the demo SVM, in its own views; Apache-2.0"})
    out = save_session(HERE.parents[2] / "src" / "igate" / "assets" / "hands" / "demo_extra_hands.npz", demo)
    print(out, demo.n, json.dumps({k: int(v) for k, v in zip(*np.unique(demo.labels, return_counts=True))}))


def main() -> None:
    import cv2

    from igate.gesture.dataset import Session, save_session
    from igate.gesture.importers import import_kinivi_csv
    from igate.gesture.photos import bundled_hand_photos, landmarks_from_images

    photos = bundled_hand_photos()
    all_rot = {0.0: "OTHER", 90.0: "OTHER", 180.0: "OTHER", 270.0: "OTHER"}
    palm = {0.0: "CENTER", 90.0: "OTHER", 180.0: "OTHER", 270.0: "OTHER"}
    items = [(photos["thumbs_down"], all_rot, "thumbs-down", APACHE_GOOGLE),
             (data_path("images", "google_samples", "thumbs_up.jpg"), all_rot, "thumbs-up", APACHE_GOOGLE),
             (data_path("images", "google_samples", "google_sample_woman_hands.jpg"), all_rot, "relaxed open hand",
              APACHE_GOOGLE)]
    items += [(photos[n], all_rot, "call", CC_BY_SA) for n in sorted(photos) if n.startswith("hagrid_call_")]
    items += [(photos[n], palm, "four (open palm)", CC_BY_SA) for n in sorted(photos) if n.startswith("hagrid_four_")]
    lms, labels, rows = [], [], []
    for path, table, pose, lic in items:
        img = cv2.imread(str(path))
        for base, label in table.items():
            for v in landmarks_from_images([img], rotations_deg=[base + j for j in JITTER_DEG], scales=SCALES,
                                           canvas_wh_px=(960, 720), positions_norm=POSITIONS):
                lms.append(v.landmarks_norm)
                labels.append(label)
                rows.append({"source": Path(path).name, "rotation_deg": v.rotation_deg, "scale": v.scale, "pose": pose,
                             "licence": lic, "handedness": v.handedness})
    n = len(rows)
    sess = Session(landmarks=np.asarray(lms), labels=np.asarray(labels), seq=np.arange(n), t_s=np.arange(n) / 15.0,
                   image_w_px=960, image_h_px=720, handedness=np.array([r["handedness"] for r in rows]),
                   meta={"session_id": "other-train-photos", "source": "public photos (see make_other_train.py)",
                         "background": "plain canvas", "illumination": "photo", "rows": rows, "auxiliary": True,
                         "pose": sorted({r["pose"] for r in rows}),
                         "notes": "auxiliary training rows: hands that are not notbowen-vocabulary gestures "
                                  "(OTHER) and upright open palms (CENTER); disjoint from nonvocab_hands.npz"})
    out = save_session(HERE / "other_train_photos.npz", sess)
    counts: dict[str, int] = {}
    for r, lab in zip(rows, labels):
        counts[f"{r['pose']}->{lab}"] = counts.get(f"{r['pose']}->{lab}", 0) + 1
    print(out, n, json.dumps(counts))

    vlms, vrows = [], []
    crops = _video_hand_crops(VIDEO_CROPS, with_palm=True)
    for seq, crop, _palm in crops:
        for base in (0.0, 90.0, 180.0, 270.0):
            for v in landmarks_from_images([crop], rotations_deg=[base + j for j in JITTER_DEG], scales=SCALES,
                                           canvas_wh_px=(960, 720), positions_norm=POSITIONS):
                vlms.append(v.landmarks_norm)
                vrows.append({"source": f"gesture_recognizer_test_video.mp4 frame {seq}", "rotation_deg": v.rotation_deg,
                              "scale": v.scale, "pose": "thumbs-up (video)", "licence": APACHE_VIDEO,
                              "handedness": v.handedness})
    nv = len(vrows)
    video = Session(landmarks=np.asarray(vlms), labels=np.full(nv, "OTHER"), seq=np.arange(nv), t_s=np.arange(nv) / 15.0,
                    image_w_px=960, image_h_px=720, handedness=np.array([r["handedness"] for r in vrows]),
                    meta={"session_id": "other-train-video", "source": "public test video (see make_other_train.py)",
                          "background": "plain canvas", "illumination": "video", "rows": vrows, "auxiliary": True,
                          "pose": ["thumbs-up (video)"],
                          "notes": "auxiliary training rows: a second person's thumbs-up hand (OTHER) in rotations; "
                                   "disjoint from nonvocab_hands.npz"})
    out = save_session(HERE / "other_train_video.npz", video)
    print(out, nv)

    demo_extra(crops)

    kz = import_kinivi_csv(HERE / "kazuhito00" / "keypoint.csv", label_names=HERE / "kazuhito00" / "keypoint_classifier_label.csv",
                           label_map="kazuhito00")
    fists = kz.subset(np.flatnonzero(kz.labels == "OTHER"), session_id="other-train-fists-kazuhito00")
    fists.meta.update({"auxiliary": True, "notes": "Close (fist) rows of the shipped Kazuhito00 subset (Apache-2.0): OTHER"})
    out = save_session(HERE / "other_train_fists_kazuhito00.npz", fists)
    print(out, fists.n)


if __name__ == "__main__":
    if sys.argv[1:] == ["--demo-only"]:  # only demo_extra_hands.npz (the other files unchanged)
        demo_extra()
    elif sys.argv[1:]:
        raise SystemExit("usage: make_other_train.py [--demo-only]")
    else:
        main()
