"""Builds ``nonvocab_hands.npz``: MediaPipe landmarks of real public photos of hands that are
NOT gestures of IGate's vocabulary (issue 17's false-command evaluation set).

Run ``IGATE_SHARED_DATA=/work/shared/data python tests/gesture/data/make_nonvocab.py``.

``--hagrid-raw DIR --out FILE`` instead builds the **blind test set** of session 6 (not
shipped: its photos are not in ``../shared/data``): every photo under ``DIR/none`` and
``DIR/rock`` — HaGRID's "no gesture" and "rock" (horns) samples as kept in
google-ai-edge/mediapipe ``mediapipe/model_maker/python/vision/gesture_recognizer/testdata/raw_data/``
(CC BY-SA 4.0) — cropped around the hand like the HaGRID photos below, in 4 rotations x 3
positions on the canvas.  Nothing in IGate was chosen or trained on these photos; they
were first read after the reject rule, the OTHER data and the demo's training were fixed.
Three of the ten ``none`` photos (``POINTING_IN_NONE``) show a person holding the index finger
up, the others curled (seen when the first blind run read them UP): that is the vocabulary's
UP gesture, not a non-vocabulary hand, so they are left out of the set and, with
``--pointing-out FILE``, written as a vocabulary session instead (0 deg UP, 90 LEFT, 180 DOWN,
270 RIGHT: the rotation convention of ``igate.gesture.photos``).
Each photo is placed on a 960x720 canvas (half its height) in 4 rotations (0/90/180/270);
MediaPipe Hands (legacy, static mode) gives the landmarks.  Labels: ``OTHER`` for every
row; ``meta["rows"]`` names each row's photo, rotation, pose and licence, and
``meta["pose"]`` lists the poses.  Disjoint from what the rule's constants were chosen on
(the bundled pointing photo, Google's victory/thumbs_up/thumbs_down) and from the demo
SVM's training photos (the bundled assets).  Open palms ("four", relaxed open hands) are
in the set: the rule's vocabulary reads them CENTER (a hover, never motion); the
false-command rate counts motion commands only.

Sources and licences (see README.md beside this file):
- HaGRID samples (CC BY-SA 4.0) as kept in google-ai-edge/mediapipe model_maker testdata:
  ``call`` and ``four`` photos not bundled with the product.
- google-ai-edge/mediapipe-samples test images (Apache-2.0; photos from Pixabay):
  two thumbs-up photos, the pose-landmarker (relaxed open hands) and face-detector photos.
- google-ai-edge/mediapipe testdata (Apache-2.0): ``fist`` (MediaPipe's own expected landmarks,
  image-normalised, 1 row, no rotation).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1]))  # tests/ for shared_testdata

from shared_testdata import data_path, golden_rows  # noqa: E402

HAGRID_CALL = ["0413d5c5-f5ba-476f-a921-ea5e967692a9", "17d804b5-7118-462d-8191-58d764f591b8",
               "1d65a858-623a-4984-9420-958c7e870c3e", "1f5fb137-c7a9-435b-85dd-6d7b63ea233a",
               "21de0cfe-af9f-42c2-95d4-aa3d852e7dad", "143f8b21-1dc3-4383-bf36-0a54244dfbc0",
               "172ba7f6-c6ba-4398-89a2-25375dccfefa"]
HAGRID_FOUR = ["077fa4bf-a99e-496b-b895-709afc614eec", "07fdea90-1102-4419-a3af-b394cb29531b",
               "116292ef-5947-4d6c-a479-630ebb8a1050", "15a73593-b13e-4a1b-99bb-51775cfdfc42",
               "249c5023-6106-447a-84ac-17eb4713731b", "07a5a144-c635-4441-aedb-5c8e9da79aac",
               "25bb4c45-e40b-482c-b588-04db60b7e450"]
CC_BY_SA = "HaGRID sample, CC BY-SA 4.0 (hukenovs/hagrid via google-ai-edge/mediapipe testdata)"
APACHE = "google-ai-edge/mediapipe-samples test image, Apache-2.0 (Pixabay photo)"


def _other_session(lms: list, rows: list[dict], *, session_id: str, source: str, notes: str) -> Any:
    """A ``Session``: every row OTHER, one independent still per row, on the 960x720 canvas."""
    from igate.gesture.dataset import Session

    n = len(rows)
    return Session(landmarks=np.asarray(lms), labels=np.full(n, "OTHER"), seq=np.arange(n), t_s=np.arange(n) / 15.0,
                   image_w_px=960, image_h_px=720, handedness=np.array([r["handedness"] for r in rows]),
                   meta={"session_id": session_id, "source": source, "background": "various",
                         "illumination": "various", "rows": rows, "pose": sorted({r["pose"] for r in rows}),
                         "notes": notes})


def _crop_hand(path: Path):
    """The hand region (landmark box + 40% margin) of a small HaGRID photo, so that a
    hand a few tens of pixels tall becomes a detectable hand on the canvas."""
    import cv2

    from igate.perception.hands import HandDetector

    img = cv2.imread(str(path))
    h, w = img.shape[:2]
    with HandDetector(static_image_mode=True, max_num_hands=1) as det:
        hands = det.detect_image(img)
    if not hands:
        return None
    lm = hands[0].landmarks_norm
    x0, y0, x1, y1 = lm[:, 0].min() * w, lm[:, 1].min() * h, lm[:, 0].max() * w, lm[:, 1].max() * h
    m = 0.4 * max(x1 - x0, y1 - y0)
    return img[int(max(0, y0 - m)):int(min(h, y1 + m)), int(max(0, x0 - m)):int(min(w, x1 + m))].copy()


POINTING_IN_NONE = ("0a0ef3d2-2560-4a93-904d-437189fffbf2", "0a4bc2da-f5b3-48cd-8f0d-c61dbd08ba53",
                    "0a71a6e8-bb06-4ed0-a60b-c2a602fce261")
POINTING_BY_ROTATION = {0.0: "UP", 90.0: "LEFT", 180.0: "DOWN", 270.0: "RIGHT"}


def blind_hagrid(raw_dir: Path, out: Path, pointing_out: Path | None = None) -> None:
    from igate.gesture.dataset import Session, save_session
    from igate.gesture.photos import landmarks_from_images

    lms, rows, plms, prows = [], [], [], []
    for cls, pose in (("none", "no gesture (relaxed hand)"), ("rock", "rock (horns)")):
        for path in sorted((raw_dir / cls).glob("*.jpg")):
            pointing = cls == "none" and path.stem in POINTING_IN_NONE
            if pointing and pointing_out is None:
                continue
            crop = _crop_hand(path)
            if crop is None:
                continue
            for v in landmarks_from_images([crop], rotations_deg=(0.0, 90.0, 180.0, 270.0), scales=(0.5,),
                                           canvas_wh_px=(960, 720), positions_norm=((0.35, 0.5), (0.5, 0.5), (0.65, 0.5))):
                row = {"source": f"hagrid {cls} {path.stem}", "rotation_deg": v.rotation_deg,
                       "position_norm": list(v.position_norm), "pose": "pointing (index up)" if pointing else pose,
                       "licence": CC_BY_SA, "handedness": v.handedness}
                (plms if pointing else lms).append(v.landmarks_norm)
                (prows if pointing else rows).append(row)
    sess = _other_session(lms, rows, session_id="nonvocab-blind-hagrid",
                          source="HaGRID none/rock samples (make_nonvocab.py)",
                          notes="blind test set: hands that are not vocabulary gestures; every row is OTHER; "
                                "each row an independent still")
    save_session(out, sess)
    counts: dict[str, int] = {}
    for r in rows:
        counts[r["source"].split()[1]] = counts.get(r["source"].split()[1], 0) + 1
    print(out, len(rows), len({r["source"] for r in rows}), "photos", json.dumps(counts))
    if pointing_out is not None and prows:
        labels = np.array([POINTING_BY_ROTATION[r["rotation_deg"]] for r in prows])
        ps = Session(landmarks=np.asarray(plms), labels=labels, seq=np.arange(len(prows)), t_s=np.arange(len(prows)) / 15.0,
                     image_w_px=960, image_h_px=720, handedness=np.array([r["handedness"] for r in prows]),
                     meta={"session_id": "blind-hagrid-pointing", "source": "HaGRID none samples that show pointing",
                           "background": "various", "illumination": "various", "rows": prows,
                           "notes": "three strangers pointing up, in 4 rotations: vocabulary acceptance; each row a still"})
        save_session(pointing_out, ps)
        print(pointing_out, len(prows), json.dumps({k: int(v) for k, v in zip(*np.unique(labels, return_counts=True))}))


def main() -> None:
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hagrid-raw", type=Path, help="a raw_data folder with none/ and rock/ (the blind test set)")
    ap.add_argument("--out", type=Path, help="where the blind test set goes (with --hagrid-raw)")
    ap.add_argument("--pointing-out", type=Path, help="where the none photos that show pointing go (vocabulary rows)")
    a = ap.parse_args()
    if a.hagrid_raw is not None:
        if a.out is None:
            raise SystemExit("make_nonvocab.py: --hagrid-raw needs --out FILE")
        return blind_hagrid(a.hagrid_raw, a.out, a.pointing_out)
    from igate.gesture.dataset import save_session
    from igate.gesture.photos import landmarks_from_images

    import cv2

    items = []  # (image or path, pose, source, licence)
    for i in HAGRID_CALL:
        items.append((_crop_hand(data_path("images", "hagrid_sample", "call", f"{i}.jpg")), "call", f"hagrid call {i}", CC_BY_SA))
    for i in HAGRID_FOUR:
        items.append((_crop_hand(data_path("images", "hagrid_sample", "four", f"{i}.jpg")), "four (open palm)", f"hagrid four {i}", CC_BY_SA))
    for name, pose in (("gesture_recognizer_hand_thumb_up.jpg", "thumbs-up"), ("hand_landmarker_test_image.jpg", "thumbs-up"),
                       ("pose_landmarker_test_image.jpg", "relaxed open hands"), ("face_detector_testImg.jpeg", "relaxed hand")):
        items.append((cv2.imread(str(data_path("images", "mediapipe_samples", name))), pose, f"mediapipe-samples {name}", APACHE))
    lms, rows = [], []
    for img, pose, source, lic in items:
        if img is None:
            continue
        for v in landmarks_from_images([img], rotations_deg=(0.0, 90.0, 180.0, 270.0), scales=(0.5,),
                                       canvas_wh_px=(960, 720), positions_norm=((0.5, 0.5),)):
            lms.append(v.landmarks_norm)
            rows.append({"source": source, "rotation_deg": v.rotation_deg, "pose": pose, "licence": lic,
                         "handedness": v.handedness})
    fist = next(r for r in golden_rows() if r["image"].startswith("fist.jpg"))["landmarks"].copy()
    fist[:, 2] = np.where(np.isfinite(fist[:, 2]), fist[:, 2], 0.0)
    lms.append(fist)
    rows.append({"source": "mediapipe testdata fist.jpg (expected landmarks)", "rotation_deg": 0.0, "pose": "fist",
                 "licence": "google-ai-edge/mediapipe testdata, Apache-2.0", "handedness": "Right"})
    sess = _other_session(lms, rows, session_id="nonvocab-public-photos", source="public photos (see make_nonvocab.py)",
                          notes="hands that are not vocabulary gestures; every row is OTHER; each row is an "
                                "independent still (rows are not consecutive frames)")
    out = save_session(HERE / "nonvocab_hands.npz", sess)
    counts: dict[str, int] = {}
    for r in rows:
        counts[r["pose"]] = counts.get(r["pose"], 0) + 1
    print(out, len(rows), json.dumps(counts))


if __name__ == "__main__":
    main()
