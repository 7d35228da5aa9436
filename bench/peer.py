"""Our perception loop against the kinivi / Kazuhito00-style one, on the same frames (not a test).

The peer, as in Kazuhito00's hand-gesture-recognition-using-mediapipe ``app.py`` (and
kinivi's / notbowen's Tello forks of it), per frame: ``cv2.flip(image, 1)`` (mirror),
BGR -> RGB, MediaPipe Hands on **every** frame (``max_num_hands=1``,
``min_detection_confidence=0.7``, ``min_tracking_confidence=0.5``, tracking mode),
``calc_landmark_list`` (int pixel coordinates), ``pre_process_landmark`` (wrist-relative,
flattened, divided by the max |value|: the keypoint.csv format), and a small MLP
(their TFLite model is 42 -> 20 -> 10 -> classes; here scikit-learn's
``MLPClassifier(hidden_layer_sizes=(20, 10))`` trained on notbowen's 1201 real
keypoint.csv rows) with a one-sample ``predict_proba``.  Its point-history classifier
and drawing are left out (they only add cost).  It has no face detection and no
identity: anyone's hand commands.

Ours, per frame: MediaPipe Hands every 2nd frame + the rule classifier, MediaPipe face
detection every 4th frame (phase 1) + the dlib alignment of the face handed to the
embedder (the embedding itself runs in the embedder process: reported separately, as
CPU per frame = per-face cost x faces embedded / frames).

Both pipelines run back to back over the same decoded frames (``bench/_frames.py``), in
alternating blocks of 30 frames so machine-load drift hits both alike; cost per frame
is wall time of the pipeline's per-frame work (decode excluded: it is the same for both).

    python -m bench.peer [--quick] [--json-out PATH]
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any

import numpy as np

from bench._common import host_info, stats_ms, write_json

BLOCK = 30


class KiniviPipeline:
    def __init__(self, mlp: Any) -> None:
        import mediapipe as mp

        self.hands = mp.solutions.hands.Hands(static_image_mode=False, max_num_hands=1,
                                              min_detection_confidence=0.7, min_tracking_confidence=0.5)
        self.mlp = mlp
        self.labels: list[str] = []

    @staticmethod
    def pre_process_landmark(landmark_list: list[list[int]]) -> np.ndarray:
        pts = np.asarray(landmark_list, dtype=np.float64)
        rel = (pts - pts[0]).reshape(-1)
        peak = np.max(np.abs(rel))
        return rel / peak if peak > 0 else rel

    def step(self, image_bgr: np.ndarray) -> None:
        import cv2

        image = cv2.flip(image_bgr, 1)
        rgb = cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
        rgb.flags.writeable = False
        results = self.hands.process(rgb)
        if results.multi_hand_landmarks:
            h, w = image.shape[:2]
            for hand_landmarks in results.multi_hand_landmarks:
                landmark_list = [[min(int(lm.x * w), w - 1), min(int(lm.y * h), h - 1)]
                                 for lm in hand_landmarks.landmark]
                x = self.pre_process_landmark(landmark_list)
                proba = self.mlp.predict_proba(x[None, :])[0]
                self.labels.append(str(self.mlp.classes_[int(np.argmax(proba))]))

    def close(self) -> None:
        self.hands.close()


class OursPipeline:
    def __init__(self, cfg: Any) -> None:
        from igate.gesture.rule import RuleClassifier
        from igate.identity.dlib_embedder import DlibCropper
        from igate.perception.color import bgr_to_rgb
        from igate.runtime.fly import build_perception

        self.perception = build_perception(cfg)
        self.rule = RuleClassifier.from_config(cfg.gesture)
        self.cropper = DlibCropper()
        self.max_faces = cfg.identity.max_faces_embedded
        self.faces_embedded = 0
        self.labels: list[str] = []
        self._bgr_to_rgb = bgr_to_rgb

    def step(self, frame: Any) -> None:
        pr = self.perception.process(frame)
        if pr.hands.ran:
            self.labels.append(self.rule.update(pr.hand, t_s=frame.t_rx).label)
        if pr.faces.ran and pr.face_list:
            rgb = self._bgr_to_rgb(frame.image_bgr)
            for d in sorted(pr.face_list, key=lambda f: f.area_frac, reverse=True)[: self.max_faces]:
                self.cropper.prepare(rgb, d)
                self.faces_embedded += 1

    def close(self) -> None:
        self.perception.close()


def train_peer_mlp(seed: int = 0) -> tuple[Any, float]:
    """MLP (20, 10) on notbowen keypoint.csv rows; returns (model, held-out accuracy on a
    contiguous last-25% split per class: the rows are consecutive frames, random splits leak)."""
    from sklearn.neural_network import MLPClassifier

    from bench.stages import DATA
    from igate.gesture.features import features_matrix
    from igate.gesture.importers import import_kinivi_csv

    s = import_kinivi_csv(DATA / "landmarks" / "notbowen_tello7" / "keypoint.csv")
    X = features_matrix("kinivi2d", s.landmarks, s.handedness, False, image_wh_px=(1, 1))
    y = np.asarray(s.labels)
    train, test = [], []
    for c in np.unique(y):
        idx = np.flatnonzero(y == c)
        cut = int(0.75 * idx.size)
        train += list(idx[:cut])
        test += list(idx[cut:])
    mlp = MLPClassifier(hidden_layer_sizes=(20, 10), max_iter=1000, random_state=seed)
    mlp.fit(X[train], y[train])
    acc = float(np.mean(mlp.predict(X[test]) == y[test]))
    mlp.fit(X, y)
    return mlp, acc


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    ap = argparse.ArgumentParser(prog="python -m bench.peer")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--frames", type=int, default=None)
    ap.add_argument("--json-out", default=None)
    args = ap.parse_args(argv)
    n_frames = args.frames or (120 if args.quick else 480)

    from igate.config import load_config
    from igate.perception.types import Frame

    from bench._frames import make_frames
    from bench.stages import notbowen_svm

    t_start = time.monotonic()
    cfg = load_config()
    fr = make_frames(n_frames)
    frames = [Frame(seq=i, image_bgr=img, t_rx=t, t_decoded=t, decode_ms=d)
              for i, (img, t, d) in enumerate(zip(fr.images_bgr, fr.t_rx, fr.decode_ms))]
    mlp, mlp_acc = train_peer_mlp()
    peer = KiniviPipeline(mlp)
    ours = OursPipeline(cfg)
    peer_ms = np.zeros(len(frames))
    ours_ms = np.zeros(len(frames))
    try:
        for b in range(0, len(frames), BLOCK):
            block = range(b, min(len(frames), b + BLOCK))
            order = ((peer, peer_ms), (ours, ours_ms)) if (b // BLOCK) % 2 == 0 else ((ours, ours_ms), (peer, peer_ms))
            for pipe, out in order:
                for i in block:
                    t0 = time.perf_counter()
                    pipe.step(frames[i].image_bgr if pipe is peer else frames[i])
                    out[i] = (time.perf_counter() - t0) * 1e3
    finally:
        peer.close()
        ours.close()

    # one-sample classifier cost, side by side on the same real rows
    svm_clf, pipe, model, X, _ = notbowen_svm()
    from bench._common import per_call_ms

    xs = [X[i] for i in range(len(X))]
    mlp_one = per_call_ms(lambda x: mlp.predict_proba(x[None, :]), xs, repeats=2000)
    svm_one = per_call_ms(model.predict_one, xs, repeats=2000)

    warm = min(BLOCK, len(frames) // 4)  # skip the graphs' first frames (allocation, first palm detection)
    p, o = peer_ms[warm:], ours_ms[warm:]

    result = {
        "bench": "peer", "quick": args.quick, "frames": len(frames), "warmup_frames": warm,
        "wall_s": round(time.monotonic() - t_start, 1), "host": host_info(),
        "peer": {"what": "kinivi/Kazuhito00: mirror + MediaPipe Hands every frame + keypoint.csv normalisation + MLP(20,10)",
                 "cost_per_frame": stats_ms(p), "mean_ms": round(float(p.mean()), 3),
                 "mlp_heldout_accuracy_notbowen": round(mlp_acc, 3),
                 "predictions": {k: peer.labels.count(k) for k in set(peer.labels)}},
        "ours": {"what": "IGate: Hands every 2nd + rule, faces every 4th + dlib alignment of the embedded face",
                 "cost_per_frame": stats_ms(o), "mean_ms": round(float(o.mean()), 3),
                 "faces_aligned_per_frame": round(ours.faces_embedded / len(frames), 3),
                 "predictions": {k: ours.labels.count(k) for k in set(ours.labels)}},
        "ratio_mean_ours_over_peer": round(float(o.mean() / p.mean()), 3),
        "ratio_median_ours_over_peer": round(float(np.median(o) / np.median(p)), 3),
        "classifier_one_sample": {
            "sklearn_mlp_predict_proba": stats_ms(mlp_one),
            "igate_numpy_svm_predict_one": stats_ms(svm_one),
            "ratio_median_svm_over_mlp": round(float(np.median(svm_one) / np.median(mlp_one)), 3),
        },
    }
    write_json(args.json_out, result)
    print(f"peer  cost/frame mean {result['peer']['mean_ms']} ms median {result['peer']['cost_per_frame']['median_ms']} ms")
    print(f"ours  cost/frame mean {result['ours']['mean_ms']} ms median {result['ours']['cost_per_frame']['median_ms']} ms")
    print(f"ratio mean {result['ratio_mean_ours_over_peer']}, one-sample MLP vs SVM {result['classifier_one_sample']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
