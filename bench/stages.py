"""Per-stage costs, conditioned on execution (not a test).

On the shared frame sequence (``bench/_frames.py``: the e2e scene through the real
x264 -> datagram -> reassembly -> PyAV path), one stage at a time, in this process
unless stated:

* decode: ``H264Decoder.decode`` per frame (decode + BGR conversion);
* hand landmarks: ``HandDetector`` (MediaPipe Hands, tracking mode) on every 2nd frame;
* face detection: ``FaceDetector`` (MediaPipe full range) on every 4th frame (phase 1);
* alignment: ``DlibCropper.prepare`` (dlib 5-point + 150 px chip) per detected face;
* embedding: dlib's ResNet descriptor **in the embedder process** (``EmbedderWorker``),
  the child's own time per face, plus the submit -> result round trip;
* rule / SVM: ``RuleClassifier.update`` and ``SvmClassifier.update`` (features + numpy
  RBF-SVM; fitted on notbowen's 1201 real kinivi rows, kinivi2d features) on the hand
  readings of the sequence, repeated;
* ONNX: a random-weight network of MobileFaceNet's layer plan (``bench/_mobilefacenet.py``)
  through ``igate.identity.onnx_embedder.ArcFaceOnnxEmbedder`` (onnxruntime, 1 thread as in
  the worker), one aligned 112 px chip per call, plus its alignment (``ArcFaceCropper``).

A stage contributes a sample only on frames where it ran (the run log's convention).

    python -m bench.stages [--quick] [--json-out PATH]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from bench._common import REPO, host_info, per_call_ms, stats_ms, write_json

DATA = REPO.parent / "shared" / "data"


def notbowen_svm():
    from igate.gesture.features import features_matrix
    from igate.gesture.importers import import_kinivi_csv
    from igate.gesture.svm import SvmClassifier, SvmModel, train_svm

    s = import_kinivi_csv(DATA / "landmarks" / "notbowen_tello7" / "keypoint.csv")
    X = features_matrix("kinivi2d", s.landmarks, s.handedness, False, image_wh_px=(1, 1))
    pipe = train_svm(X, s.labels)
    model = SvmModel.from_pipeline(pipe)
    return SvmClassifier(model, feature_variant="kinivi2d"), pipe, model, X, s


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    ap = argparse.ArgumentParser(prog="python -m bench.stages")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--frames", type=int, default=None)
    ap.add_argument("--json-out", default=None)
    args = ap.parse_args(argv)
    n_frames = args.frames or (90 if args.quick else 300)
    repeats = 500 if args.quick else 3000

    from igate.config import load_config
    from igate.gesture.rule import RuleClassifier
    from igate.identity.dlib_embedder import DlibCropper
    from igate.identity.embedder import EmbedderSpec
    from igate.identity.onnx_embedder import ArcFaceCropper, ArcFaceOnnxEmbedder
    from igate.identity.worker import EmbedderWorker
    from igate.perception.color import bgr_to_rgb
    from igate.perception.faces import FaceDetector
    from igate.perception.hands import HandDetector
    from igate.perception.types import Frame

    from bench._frames import make_frames
    from bench._mobilefacenet import build_mobilefacenet, count_params

    cfg = load_config()
    t_start = time.monotonic()
    fr = make_frames(n_frames)
    frames = [Frame(seq=i, image_bgr=img, t_rx=t, t_decoded=t, decode_ms=d)
              for i, (img, t, d) in enumerate(zip(fr.images_bgr, fr.t_rx, fr.decode_ms))]
    hand_ms, face_ms, align_ms, onnx_align_ms = [], [], [], []
    readings, face_jobs = [], []
    hands = HandDetector.from_config(cfg.perception)
    faces = FaceDetector.from_config(cfg.perception)
    dcrop = DlibCropper()
    acrop = ArcFaceCropper()
    try:
        for i, f in enumerate(frames):
            if i % cfg.perception.hands_every_n == 0:
                t0 = time.perf_counter()
                hs = hands.detect(f)
                hand_ms.append((time.perf_counter() - t0) * 1e3)
                readings.append(hs[0] if hs else None)
            if i % cfg.perception.faces_every_n == cfg.perception.faces_phase:
                t0 = time.perf_counter()
                fs = faces.detect(f)
                face_ms.append((time.perf_counter() - t0) * 1e3)
                if fs:
                    rgb = bgr_to_rgb(f.image_bgr)
                    face_jobs.append((rgb, tuple(fs[:1])))
                    for d in fs:
                        t0 = time.perf_counter()
                        dcrop.prepare(rgb, d)
                        align_ms.append((time.perf_counter() - t0) * 1e3)
                        t0 = time.perf_counter()
                        acrop.prepare(rgb, d)
                        onnx_align_ms.append((time.perf_counter() - t0) * 1e3)
    finally:
        hands.close()
        faces.close()

    # rule and SVM on the sequence's hand readings (None = no hand: the classifiers' cheap path)
    present = [r for r in readings if r is not None]
    rule = RuleClassifier.from_config(cfg.gesture)
    svm, *_ = notbowen_svm()
    t = [0.0]

    def rule_step(r):
        t[0] += 1 / 15
        return rule.update(r, t_s=t[0])

    rule_ms = per_call_ms(rule_step, present or [None], repeats=repeats)
    svm_ms = per_call_ms(lambda r: svm.update(r, t_s=0.0), present or [None], repeats=repeats)

    # dlib embedding in the worker process (dlib-bin itself: python -m bench.embedder sets
    # it beside the onnx backend)
    worker = EmbedderWorker(EmbedderSpec(dlib_backend="dlib"), max_faces=2, max_crop_age_s=1e9)
    embed_face_ms, round_trip_ms = [], []
    worker.start(wait=True)
    try:
        for k, (rgb, dets) in enumerate(face_jobs[: (15 if args.quick else 63)]):
            if worker.submit(rgb, dets) != "dispatched":
                continue
            deadline = time.monotonic() + 10.0
            while time.monotonic() < deadline:
                res = worker.poll()
                if res:
                    for r in (res if k >= 3 else ()):  # the first 3 jobs warm the child up
                        embed_face_ms.append(r.compute_ms / max(1, len(r.detections)))
                        round_trip_ms.append((r.t_result - r.t_submitted) * 1e3)
                    break
                time.sleep(0.001)
    finally:
        worker.close()

    # ONNX MobileFaceNet-architecture network through the ONNX backend
    with tempfile.TemporaryDirectory() as td:
        path = build_mobilefacenet(Path(td) / "mobilefacenet_random.onnx")
        n_params = count_params(path)
        emb = ArcFaceOnnxEmbedder(path)  # 1 intra-op thread, as in the worker
        chips = [acrop.prepare(rgb, d)[None] for rgb, dets in face_jobs for d in dets] or \
                [np.zeros((1, 112, 112, 3), np.uint8)]
        onnx_ms = per_call_ms(emb.embed_chips, chips, repeats=50 if args.quick else 200, warmup=5)
        emb2 = ArcFaceOnnxEmbedder(path, intra_op_threads=2)
        onnx2_ms = per_call_ms(emb2.embed_chips, chips, repeats=30 if args.quick else 100, warmup=5)

    result = {
        "bench": "stages", "quick": args.quick, "frames": len(frames), "wall_s": round(time.monotonic() - t_start, 1),
        "host": host_info(),
        "stages": {
            "decode": stats_ms(fr.decode_ms),
            "hand_landmarks": stats_ms(hand_ms),
            "hand_landmarks_with_hand": stats_ms([m for m, r in zip(hand_ms, readings) if r is not None]),
            "hand_landmarks_no_hand": stats_ms([m for m, r in zip(hand_ms, readings) if r is None]),
            "face_detection": stats_ms(face_ms),
            "alignment_dlib": stats_ms(align_ms),
            "embedding_dlib_worker": stats_ms(embed_face_ms),
            "embedding_dlib_round_trip": stats_ms(round_trip_ms),
            "rule": stats_ms(rule_ms),
            "svm": stats_ms(svm_ms),
            "alignment_arcface": stats_ms(onnx_align_ms),
            "embedding_onnx_mobilefacenet_1thread": stats_ms(onnx_ms),
            "embedding_onnx_mobilefacenet_2threads": stats_ms(onnx2_ms),
        },
        "svm_support_vectors": int(svm.model.params.support_vectors.shape[0]),
        "onnx_params": n_params,
        "hand_readings_with_hand": len(present), "hand_runs": len(readings),
        "targets": {
            "svm_median_le_0.1ms": bool(np.median(svm_ms) <= 0.1),
            "dlib_embedding_median_le_110ms": bool(embed_face_ms and np.median(embed_face_ms) <= 110.0),
        },
    }
    write_json(args.json_out, result)
    for k, v in result["stages"].items():
        print(f"{k:40s} n={v.get('n')} median {v.get('median_ms')} ms p95 {v.get('p95_ms')} ms")
    print("targets", result["targets"])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
