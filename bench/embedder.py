"""dlib's face descriptor: dlib-bin against its onnxruntime rebuild, side by side (not a test).

Per face: the same real 150 px dlib chips (MediaPipe + dlib's 5-point ``get_face_chip`` on
the shared photos), one descriptor per call, **interleaved in one process run**: every
round calls each implementation once on the same chip, in a shuffled order, so load
changes hit all of them alike; medians per implementation and the paired per-round ratio
to dlib-bin.  Implementations:

* ``dlib_bin``: the registry's wheel (``dlib.face_recognition_model_v1``; built without
  BLAS, single-threaded whatever the thread setting);
* ``onnx_1t`` / ``onnx_2t``: ``igate.identity.dlib_onnx`` at 1 and 2 intra-op threads;
* ``dlib_blas_1t`` / ``dlib_blas_2t`` (only with ``--blas-python PY``): a BLAS-linked dlib
  in another interpreter (a child process serving chips over a pipe, OpenBLAS threads
  1 and 2), timed inside the child so the pipe does not count.

Then the embedding policy's job cost: one onnxruntime call on a batch of 1, 2, 4, 8 chips
at 1 and 2 threads (the worker embeds up to ``identity.max_faces_embedded`` faces in one
call), and the equivalence on these chips (cosine, max |diff|).

    python -m bench.embedder [--quick] [--rounds N] [--blas-python PY] [--json-out PATH]

``python -m bench.demo_load`` runs the demo at ``--speed 2`` and beside a CPU hog.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

from bench._common import REPO, host_info, stats_ms, write_json

DATA = Path(os.environ.get("IGATE_SHARED_DATA", REPO.parent / "shared" / "data"))

# The child that serves a BLAS-linked dlib: reads "n\n" + n*67500 bytes, answers one JSON line.
_BLAS_CHILD = r"""
import json, os, sys, time
import numpy as np
import dlib
net = dlib.face_recognition_model_v1(sys.argv[1])
print(json.dumps({"ready": True, "blas": bool(getattr(dlib, "DLIB_USE_BLAS", False)),
                  "version": dlib.__version__}), flush=True)
inp = sys.stdin.buffer
while True:
    line = inp.readline()
    if not line:
        break
    chip = np.frombuffer(inp.read(150 * 150 * 3), dtype=np.uint8).reshape(150, 150, 3)
    t0 = time.perf_counter()
    d = net.compute_face_descriptor(np.ascontiguousarray(chip))
    ms = (time.perf_counter() - t0) * 1e3
    print(json.dumps({"ms": ms, "d": list(d)}), flush=True)
"""


class _BlasDlib:
    def __init__(self, python: str, model: str, threads: int) -> None:
        env = dict(os.environ, OPENBLAS_NUM_THREADS=str(threads), OMP_NUM_THREADS=str(threads))
        self.proc = subprocess.Popen([python, "-c", _BLAS_CHILD, model], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, env=env)
        self.info = json.loads(self.proc.stdout.readline())

    def __call__(self, chip: np.ndarray) -> tuple[float, np.ndarray]:
        self.proc.stdin.write(b"1\n" + np.ascontiguousarray(chip).tobytes())
        self.proc.stdin.flush()
        r = json.loads(self.proc.stdout.readline())
        return r["ms"], np.asarray(r["d"])

    def close(self) -> None:
        self.proc.stdin.close()
        self.proc.wait(10)


def real_chips(limit: int) -> list[np.ndarray]:
    """dlib chips of the faces MediaPipe finds in the shared photos (bench input, not product data)."""
    import cv2

    from igate.identity.dlib_embedder import DlibCropper
    from igate.perception.faces import FaceDetector

    det = FaceDetector(model_selection=1, min_detection_confidence=0.5)
    crop = DlibCropper()
    chips = []
    try:
        for p in sorted((DATA / "images").rglob("*")):
            if p.suffix.lower() not in (".jpg", ".jpeg", ".png"):
                continue
            bgr = cv2.imread(str(p))
            for d in det.detect_image(bgr):
                chips.append(crop.prepare(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), d))
            if len(chips) >= limit:
                break
    finally:
        det.close()
    return chips[:limit]


def eight_face_frame(n: int = 8, *, tile_px: int = 240) -> tuple[np.ndarray, list[Any]]:
    """A frame of ``n`` real faces (the shared photos' faces, each re-cropped into a tile)
    and their detections mapped into it (no detector run on the composite)."""
    import cv2

    from igate.perception.faces import FaceDetector
    from igate.perception.types import FaceDetection

    det = FaceDetector(model_selection=1, min_detection_confidence=0.5)
    found = []
    try:
        for p in sorted((DATA / "images").rglob("*")):
            if p.suffix.lower() not in (".jpg", ".jpeg", ".png"):
                continue
            bgr = cv2.imread(str(p))
            for d in det.detect_image(bgr):
                if d.box_px[2] >= 40:
                    found.append((cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), d))
            if len(found) >= n:
                break
    finally:
        det.close()
    cols = (n + 1) // 2
    W, H = cols * tile_px, 2 * tile_px
    frame = np.zeros((H, W, 3), np.uint8)
    dets = []
    for i, (rgb, d) in enumerate(found[:n]):
        x, y, w, h = d.box_px
        side = 2.2 * max(w, h)
        cx, cy = x + w / 2, y + h / 2
        x0, y0 = cx - side / 2, cy - side / 2
        pad = int(side)
        big = cv2.copyMakeBorder(rgb, pad, pad, pad, pad, cv2.BORDER_CONSTANT)
        crop = big[int(y0) + pad:int(y0 + side) + pad, int(x0) + pad:int(x0 + side) + pad]
        sc = tile_px / crop.shape[0]
        ox, oy = (i % cols) * tile_px, (i // cols) * tile_px
        frame[oy:oy + tile_px, ox:ox + tile_px] = cv2.resize(crop, (tile_px, tile_px))
        bx, by = (x - int(x0)) * sc + ox, (y - int(y0)) * sc + oy
        kp = (d.keypoints_px - [int(x0), int(y0)]) * sc + [ox, oy]
        dets.append(FaceDetection((bx / W, by / H, w * sc / W, h * sc / H), kp / [W, H], d.score, 0, 0.0, W, H))
    return np.ascontiguousarray(frame), dets


def policy_rates(backends: list[str], *, window_s: float, rounds: int, detect_hz: float = 7.5) -> dict[str, Any]:
    """The worker as configured (sized jobs), fed 8 fresh faces at the face-detection rate
    (faces every 4th frame at 30 fps = 7.5 Hz), backends alternating per window: fresh
    scores per second per face (result within max_crop_age_s of the detection)."""
    import dataclasses

    from igate.config import load_config
    from igate.identity.worker import EmbedderWorker

    frame, dets = eight_face_frame()
    out: dict[str, Any] = {b: {"windows": []} for b in backends}
    for r in range(rounds):
        for b in (backends if r % 2 == 0 else backends[::-1]):
            cfg = load_config(overrides=[f"identity.dlib.backend={b}"])
            w = EmbedderWorker.from_config(cfg)
            w.start(wait=True)
            counts = [0] * len(dets)
            index = {d.box_norm: i for i, d in enumerate(dets)}
            sizes, jobs_ms = [], []
            try:
                t_warm = time.monotonic() + 2.0
                t_end = t_warm + window_s
                nxt = time.monotonic()
                seq = 0
                while True:
                    now = time.monotonic()
                    if now >= t_end:
                        break
                    if now >= nxt:
                        seq += 1
                        w.submit(frame, [dataclasses.replace(d, t_rx=now, seq=seq) for d in dets])
                        nxt += 1.0 / detect_hz
                    for res in w.poll():
                        t = time.monotonic()
                        if t < t_warm:
                            continue
                        sizes.append(len(res.detections))
                        jobs_ms.append(res.compute_ms)
                        for d in res.detections:
                            if t - d.t_rx <= cfg.identity.max_crop_age_s:
                                counts[index[d.box_norm]] += 1
                    time.sleep(0.002)
            finally:
                w.close()
            rates = [c / window_s for c in counts]
            out[b]["windows"].append({"fresh_per_face_per_s": [round(x, 2) for x in rates],
                                      "min_per_s": round(min(rates), 2), "median_per_s": round(float(np.median(rates)), 2),
                                      "jobs": len(sizes), "faces_per_job_mean": round(float(np.mean(sizes)), 2) if sizes else None,
                                      "job_ms": stats_ms(jobs_ms), "loadavg": list(os.getloadavg())})
    for b in backends:
        ws = out[b]["windows"]
        out[b]["min_per_s_median_over_windows"] = float(np.median([x["min_per_s"] for x in ws]))
    return out


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    ap = argparse.ArgumentParser(prog="python -m bench.embedder")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--rounds", type=int, default=None, help="interleaved rounds (one call per implementation each)")
    ap.add_argument("--blas-python", default=None, help="a Python interpreter whose dlib is BLAS-linked")
    ap.add_argument("--json-out", default=None)
    ap.add_argument("--policy-only", action="store_true", help="only the 8-face policy windows")
    args = ap.parse_args(argv)
    rounds = args.rounds or (20 if args.quick else 60)
    if args.policy_only:
        pol = policy_rates(["onnx", "dlib"], window_s=5.0 if args.quick else 10.0, rounds=2 if args.quick else 4)
        write_json(args.json_out, {"bench": "embedder_policy", "host": host_info(), "policy_8_faces": pol})
        for b, v in pol.items():
            for x in v["windows"]:
                print(f"policy {b:4s}: fresh scores/s per face min {x['min_per_s']} median {x['median_per_s']}, "
                      f"{x['jobs']} jobs of {x['faces_per_job_mean']} faces, job median {x['job_ms'].get('median_ms')} ms, "
                      f"load {x['loadavg'][0]:.1f}")
        return 0
    t_start = time.monotonic()
    load_before = list(os.getloadavg())

    import dlib

    from igate.identity import dlib_onnx

    chips = real_chips(8 if args.quick else 24)
    if not chips:
        print("no face chips: shared data missing?", file=sys.stderr)
        return 1
    dat = str(dlib_onnx.dlib_model_path())
    with tempfile.TemporaryDirectory(prefix="igate-bench-onnx-") as td:
        t0 = time.perf_counter()
        build = dlib_onnx.ensure_onnx(cache_dir=td)  # a cold build, timed
        build_s = time.perf_counter() - t0
        ref = dlib.face_recognition_model_v1(dat)
        s1 = dlib_onnx.onnx_session(build.model_bytes, threads=1)
        s2 = dlib_onnx.onnx_session(build.model_bytes, threads=2)

    def timed(fn: Callable[[np.ndarray], Any]) -> Callable[[np.ndarray], tuple[float, np.ndarray]]:
        def call(chip: np.ndarray) -> tuple[float, np.ndarray]:
            t = time.perf_counter()
            out = fn(chip)
            return (time.perf_counter() - t) * 1e3, np.asarray(out).reshape(-1)
        return call

    impls: dict[str, Callable[[np.ndarray], tuple[float, np.ndarray]]] = {
        "dlib_bin": timed(lambda c: ref.compute_face_descriptor(c)),
        "onnx_1t": timed(lambda c: s1.run(None, {dlib_onnx.INPUT_NAME: c[None]})[0]),
        "onnx_2t": timed(lambda c: s2.run(None, {dlib_onnx.INPUT_NAME: c[None]})[0]),
    }
    blas: list[_BlasDlib] = []
    blas_info: dict[str, Any] = {"present": False,
                                 "installed_dlib_uses_blas": bool(getattr(dlib, "DLIB_USE_BLAS", False))}
    if args.blas_python:
        for th in (1, 2):
            b = _BlasDlib(args.blas_python, dat, th)
            blas.append(b)
            impls[f"dlib_blas_{th}t"] = b
        blas_info = {"present": True, "python": args.blas_python, **blas[0].info}
    samples: dict[str, list[float]] = {k: [] for k in impls}
    ratios: dict[str, list[float]] = {k: [] for k in impls if k != "dlib_bin"}
    worst_cos, worst_diff = 1.0, 0.0
    rng = random.Random(1)
    try:
        for c in chips[:2]:  # warm-up
            for f in impls.values():
                f(c)
        for r in range(rounds):
            chip = np.ascontiguousarray(chips[r % len(chips)])
            order = list(impls)
            rng.shuffle(order)
            got = {k: impls[k](chip) for k in order}
            for k, (ms, _) in got.items():
                samples[k].append(ms)
            for k in ratios:
                ratios[k].append(got[k][0] / got["dlib_bin"][0])
            a, b = got["dlib_bin"][1], got["onnx_1t"][1]
            worst_cos = min(worst_cos, float(a @ b / np.linalg.norm(a) / np.linalg.norm(b)))
            worst_diff = max(worst_diff, float(np.abs(a - b).max()))
    finally:
        for b in blas:
            b.close()

    # the policy's job: one call on a batch, 1 and 2 threads, interleaved as well
    batch_ms: dict[str, list[float]] = {f"b{n}_{t}t": [] for n in (1, 2, 4, 8) for t in (1, 2)}
    stack = np.stack([chips[i % len(chips)] for i in range(8)])
    for _ in range(6 if args.quick else 15):
        keys = list(batch_ms)
        rng.shuffle(keys)
        for k in keys:
            n, t = int(k[1:].split("_")[0]), int(k.split("_")[1][0])
            sess = s1 if t == 1 else s2
            t0 = time.perf_counter()
            sess.run(None, {dlib_onnx.INPUT_NAME: stack[:n]})
            batch_ms[k].append((time.perf_counter() - t0) * 1e3)

    per_face = {k: stats_ms(v) for k, v in samples.items()}
    ratio = {k: round(float(np.median(v)), 4) for k, v in ratios.items()}
    result = {
        "bench": "embedder", "quick": args.quick, "rounds": rounds, "chips": len(chips),
        "wall_s": round(time.monotonic() - t_start, 1), "host": host_info(),
        "loadavg_before": load_before, "loadavg_after": list(os.getloadavg()),
        "onnx_cold_build_s": round(build_s, 2), "onnx_sha256": build.onnx_sha256,
        "source_sha256": build.source_sha256, "blas_dlib": blas_info,
        "per_face": per_face,
        "median_paired_ratio_to_dlib_bin": ratio,
        "equivalence": {"min_cosine_onnx_vs_dlib": worst_cos, "max_abs_diff": worst_diff},
        "batch_job": {k: stats_ms(v) for k, v in batch_ms.items()},
        "targets": {"onnx_1t_per_face_le_0.2x_dlib_bin": bool(ratio["onnx_1t"] <= 0.2),
                    "cosine_ge_0.9999": bool(worst_cos >= 0.9999)},
    }
    write_json(args.json_out, result)
    print(f"load average before {load_before}, after {result['loadavg_after']}; {len(chips)} chips, {rounds} rounds")
    for k, v in per_face.items():
        rr = f", paired ratio to dlib_bin {ratio[k]}" if k in ratio else ""
        print(f"{k:14s} per face median {v.get('median_ms')} ms p95 {v.get('p95_ms')} ms{rr}")
    for k, v in result["batch_job"].items():
        print(f"batch {k:7s} median {v.get('median_ms')} ms")
    print("equivalence", result["equivalence"], "targets", result["targets"])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
