"""Issue 16 costs, side by side in one run (not a test).

* **Hands, max_num_hands 1 / 2 / 4**: MediaPipe Hands (tracking mode, as deployed) on real
  frames, the three detectors interleaved frame by frame (rotating order) so load drifts hit
  all alike.  Two sequences: the shared test video (one hand in view) and "two hands in
  view" (each video frame beside its mirror image on one canvas).  With one hand in view and
  max_num_hands >= 2, palm detection re-runs every frame (fewer hands tracked than allowed).
* **Tracking + binding per frame** (pure, target <= 0.5 ms excluding Pose): face and hand
  ``Tracker.update`` plus ``bind_hands`` on real detections of composites of two real people,
  on the geometry path (a new hand: Pose needed) and the temporal path (a bound hand).
* **Pose per region** (MediaPipe Pose full, static mode) and the close-up face re-check per
  region on the same composites: paid only for hand tracks not yet bound (igate.binding rule 3).

    python -m bench.binding [--quick] [--json-out PATH]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import cv2
import numpy as np

from bench._common import REPO, host_info, stats_ms, write_json

DATA = Path(os.environ.get("IGATE_SHARED_DATA", REPO.parent / "shared" / "data"))


def video_frames(n: int, *, two_hands: bool):
    from igate.gesture.capture import video_frames as vf
    from igate.perception.types import Frame

    out = []
    for f in vf(DATA / "videos" / "gesture_recognizer_test_video.mp4"):
        if f.seq < 30:  # the hand comes up from ~frame 25
            continue
        small = cv2.resize(f.image_bgr, (640, 360), interpolation=cv2.INTER_AREA)
        img = np.hstack([small, small[:, ::-1]]) if two_hands else small
        img = cv2.resize(img, (960, 270 if two_hands else 540), interpolation=cv2.INTER_AREA) if two_hands else img
        out.append(Frame(seq=f.seq, image_bgr=np.ascontiguousarray(img), t_rx=f.t_rx, t_decoded=f.t_rx, decode_ms=0.0))
        if len(out) >= n:
            break
    return out


def bench_hands(frames, passes: int) -> dict:
    from igate.perception.hands import HandDetector

    dets = {k: HandDetector(max_num_hands=k) for k in (1, 2, 4)}
    ms: dict[int, list[float]] = {k: [] for k in dets}
    found: dict[int, list[int]] = {k: [] for k in dets}
    order = [1, 2, 4]
    t_off = 0.0
    for p in range(passes):
        for i, f in enumerate(frames):
            fr = type(f)(seq=f.seq, image_bgr=f.image_bgr, t_rx=f.t_rx + t_off, t_decoded=f.t_rx + t_off, decode_ms=0.0)
            for k in order[i % 3:] + order[: i % 3]:
                t0 = time.perf_counter()
                n = len(dets[k].detect(fr))
                ms[k].append((time.perf_counter() - t0) * 1e3)
                found[k].append(n)
        t_off += frames[-1].t_rx + 1.0
    for d in dets.values():
        d.close()
    med = {k: float(np.median(v)) for k, v in ms.items()}
    return {
        "frames": len(frames) * passes,
        **{f"max_{k}": {**stats_ms(ms[k]), "mean_hands_found": round(float(np.mean(found[k])), 2)} for k in ms},
        "ratio_median_2_over_1": round(med[2] / med[1], 3),
        "ratio_median_4_over_1": round(med[4] / med[1], 3),
    }


def composites(n: int):
    from igate.analysis.people_composites import load_people, place_side_by_side
    from igate.perception._mp import solutions
    from igate.perception.faces import FaceDetector
    from igate.perception.hands import HandDetector

    paths = sorted((DATA / "images" / "hagrid_sample").rglob("*.jpg"))
    seg = solutions().selfie_segmentation.SelfieSegmentation(model_selection=0)
    with FaceDetector() as fd, HandDetector(static_image_mode=True, max_num_hands=2) as hd:
        people = load_people(paths, face_detector=fd, hand_detector=hd, segmenter=seg)
    seg.close()
    rng = np.random.default_rng(0)
    out = []
    for _ in range(n):
        a, b = rng.choice(len(people), 2, replace=False)
        out.append(place_side_by_side([people[a], people[b]], distance_fw=float(rng.choice([2.0, 3.0, 4.5, 6.0]))))
    return out


def bench_binding_and_pose(comps, repeats: int) -> dict:
    from igate.binding import FaceRef, HandRef, bind_hands
    from igate.config import Config
    from igate.perception.faces import FaceDetector
    from igate.perception.hands import HandDetector
    from igate.perception.pose import PoseProbe, faces_near, hidden_face_detector
    from igate.perception.tracks import face_tracker, hand_tracker
    from igate.perception.types import Frame

    cfg = Config()
    dets = []
    with FaceDetector() as fd, HandDetector(static_image_mode=True, max_num_hands=4) as hd:
        for c in comps:
            fr = Frame(seq=0, image_bgr=c.image_bgr, t_rx=0.0, t_decoded=0.0, decode_ms=0.0)
            dets.append((c, fd.detect(fr), hd.detect(fr), (fr.width_px, fr.height_px)))
    geo_ms, temporal_ms, track_ms, pose_ms, n_hands, n_faces = [], [], [], [], [], []
    recheck_ms: list[float] = []
    n_bound: list[int] = []
    evidence_ms: list[float] = []
    with PoseProbe() as pp, FaceDetector() as fd2, hidden_face_detector() as hfd:
        for c, faces, hands, wh in dets:
            n_hands.append(len(hands))
            n_faces.append(len(faces))
            ft, ht = face_tracker(cfg.tracking), hand_tracker(cfg.tracking, image_wh_px=wh)
            t0 = time.perf_counter()
            fu = ft.update(faces, now=0.0)
            hu = ht.update(hands, now=0.0)
            track_ms.append((time.perf_counter() - t0) * 1e3)
            frefs = [FaceRef.from_track(t) for t in fu.seen]
            hrefs = [HandRef.from_track(t, wh) for t in hu.seen]
            res = None
            for _ in range(repeats):
                t0 = time.perf_counter()
                res = bind_hands(hrefs, frefs, cfg=cfg)
                geo_ms.append((time.perf_counter() - t0) * 1e3)
            ev = {}
            for f in frefs:
                if f.track_id in res.pose_needed:
                    t0 = time.perf_counter()
                    ev[f.track_id] = pp.probe(c.image_bgr, f, cfg, other_faces=frefs)
                    pose_ms.append((time.perf_counter() - t0) * 1e3)
            rc = {}
            for f in frefs:
                if f.track_id in res.recheck_needed:
                    t0 = time.perf_counter()
                    rc[f.track_id] = faces_near(fd2, c.image_bgr, f, cfg, tracked=frefs, hidden_detector=hfd)
                    recheck_ms.append((time.perf_counter() - t0) * 1e3)
            for _ in range(repeats):
                t0 = time.perf_counter()
                r2 = bind_hands(hrefs, frefs, cfg=cfg, pose=ev, recheck=rc)
                evidence_ms.append((time.perf_counter() - t0) * 1e3)
            whole = {f.track_id: pp.probe(c.image_bgr, f, cfg, other_faces=frefs, split_cells=False)
                     for f in frefs if f.track_id in r2.pose_whole_needed}
            bound = bind_hands(hrefs, frefs, cfg=cfg, pose=ev, recheck=rc, pose_whole=whole).as_previous()
            n_bound.append(len(bound))
            for _ in range(repeats):
                t0 = time.perf_counter()
                bind_hands(hrefs, frefs, cfg=cfg, previous=bound)
                temporal_ms.append((time.perf_counter() - t0) * 1e3)
    g, t = stats_ms(geo_ms), stats_ms(temporal_ms)
    return {
        "composites": len(dets), "mean_faces": round(float(np.mean(n_faces)), 2), "mean_hands": round(float(np.mean(n_hands)), 2),
        "bind_geometry": g, "bind_temporal": t, "bind_with_evidence": stats_ms(evidence_ms), "track_update_faces_and_hands": stats_ms(track_ms),
        "pose_per_region": stats_ms(pose_ms), "face_recheck_per_region": stats_ms(recheck_ms),
        "mean_hands_bound": round(float(np.mean(n_bound)), 2) if n_bound else None,
        "target_bind_le_0.5ms": bool(max(g.get("median_ms", 1e9), t.get("median_ms", 1e9)) <= 0.5),
    }


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    ap = argparse.ArgumentParser(prog="python -m bench.binding")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--json-out", default=None)
    args = ap.parse_args(argv)
    n_frames, passes, n_comp, repeats = (60, 1, 6, 200) if args.quick else (160, 2, 20, 1000)
    host = host_info()
    load0 = open("/proc/loadavg").read().split()[:3]
    res = {"host": host, "loadavg_before": load0}
    res["hands_one_in_view"] = bench_hands(video_frames(n_frames, two_hands=False), passes)
    res["hands_two_in_view"] = bench_hands(video_frames(n_frames, two_hands=True), passes)
    res["binding"] = bench_binding_and_pose(composites(n_comp), repeats)
    res["loadavg_after"] = open("/proc/loadavg").read().split()[:3]
    for name in ("hands_one_in_view", "hands_two_in_view"):
        h = res[name]
        print(f"{name}: median ms max1 {h['max_1']['median_ms']} / max2 {h['max_2']['median_ms']} / max4 "
              f"{h['max_4']['median_ms']}  (2/1 {h['ratio_median_2_over_1']}x, 4/1 {h['ratio_median_4_over_1']}x); "
              f"hands found {h['max_1']['mean_hands_found']}/{h['max_2']['mean_hands_found']}/{h['max_4']['mean_hands_found']}")
    b = res["binding"]
    print(f"binding: geometry median {b['bind_geometry']['median_ms']} ms, temporal {b['bind_temporal']['median_ms']} ms, "
          f"track update {b['track_update_faces_and_hands']['median_ms']} ms; pose per region "
          f"{b['pose_per_region'].get('median_ms')} ms (n {b['pose_per_region']['n']}), face re-check "
          f"{b['face_recheck_per_region'].get('median_ms')} ms; hands bound {b['mean_hands_bound']} of {b['mean_hands']}")
    print(f"load average before {load0}, after {res['loadavg_after']}")
    if args.json_out:
        write_json(Path(args.json_out), res)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
