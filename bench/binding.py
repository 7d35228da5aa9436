"""Issue 16 costs, side by side in one run (not a test).

* **Hands, max_num_hands 1 / 2 / 4, stock graph vs igate graph** (``perception.hand_graph``):
  MediaPipe Hands (tracking mode, as deployed) on real frames, the six detectors and the
  hand-model floor (``HandLandmarkCpu`` alone on an ROI: :class:`LandmarkFloor`) interleaved
  frame by frame (rotating order) so load drifts hit all alike.  Two sequences: the shared
  test video (one hand in view) and "two hands in view" (each video frame beside its mirror
  image on one canvas).  With one hand in view and max_num_hands >= 2 the stock graph re-runs
  palm detection every frame (fewer hands tracked than allowed); the igate graph gates it
  (``perception.hand_palm_redetect_*``) and runs one landmark branch per hand concurrently.
  Decode floor: PyAV on the emulator's 960x720 H.264 stream.  After the timed part, a probe
  samples the worker threads' states: how often both are runnable at once (loop vs branches).  ``hands_targets``: issue 16's
  two-hands-over-one ratio and the excess over the hand-model floor, per graph.
* **Tracking + binding per frame** (pure, target <= 0.5 ms excluding Pose): face and hand
  ``Tracker.update`` plus ``bind_hands`` on real detections of composites of two real people,
  on the geometry path (a new hand: Pose needed) and the temporal path (a bound hand).
* **Pose per region** (MediaPipe Pose full, static mode) and the close-up face re-check per
  region on the same composites: paid only for hand tracks not yet bound (igate.binding rule 3).

    python -m bench.binding [--quick] [--hands-only] [--json-out PATH]
    python -m bench.binding --probe [--wait-load 1.5] [--json-out PATH]   # seconds, for a quiet window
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


#: Hand-graph variants: stock MediaPipe; igate with the palm gate and the stock sequential landmark
#: loop; igate with the palm gate and parallel landmark branches (the config default).
GRAPHS = ("stock", "igate_seq", "igate")
GRAPH_KW = {"stock": {"graph": "stock"}, "igate_seq": {"graph": "igate", "landmark_parallel": False},
            "igate": {"graph": "igate", "landmark_parallel": True}}


def _tasks() -> set[str]:
    return set(os.listdir("/proc/self/task"))


def _sched(tids: list[str]) -> np.ndarray:
    """[(CPU ns, run-queue wait ns)] per thread (/proc/self/task/*/schedstat).  A graph's worker
    threads' CPU shows how its work spread over cores; the wait is time runnable but not running
    (other processes on the cores), which no graph change can remove."""
    out = []
    for tid in tids:
        try:
            a = open(f"/proc/self/task/{tid}/schedstat").read().split()
            out.append((int(a[0]), int(a[1])))
        except OSError:
            out.append((0, 0))
    return np.asarray(out, dtype=np.int64).reshape(-1, 2)


class LandmarkFloor:
    """The hand-model floor: MediaPipe's ``HandLandmarkCpu`` subgraph alone (224x224 crop, model,
    tensors to landmarks) on a given ROI, no palm detection, no association, no loop."""

    GRAPH = """
input_stream: "image"
input_stream: "roi"
input_side_packet: "model_complexity"
output_stream: "hand_landmarks"
node {
  calculator: "HandLandmarkCpu"
  input_side_packet: "MODEL_COMPLEXITY:model_complexity"
  input_stream: "IMAGE:image"
  input_stream: "ROI:roi"
  output_stream: "LANDMARKS:hand_landmarks"
}
"""

    def __init__(self) -> None:
        from igate.perception.hand_graph import _solution_base

        self._sb = _solution_base()(graph_config=self.GRAPH, side_inputs={"model_complexity": 1},
                                    outputs=["hand_landmarks"])

    @staticmethod
    def roi(landmarks_norm: np.ndarray, wh: tuple[int, int]):
        """A square ROI twice the landmarks' extent (the model's cost does not depend on it)."""
        from mediapipe.framework.formats import rect_pb2

        w, h = wh
        x0, y0 = landmarks_norm[:, 0].min(), landmarks_norm[:, 1].min()
        x1, y1 = landmarks_norm[:, 0].max(), landmarks_norm[:, 1].max()
        side_px = 2.0 * max((x1 - x0) * w, (y1 - y0) * h)
        return rect_pb2.NormalizedRect(x_center=float(x0 + x1) / 2, y_center=float(y0 + y1) / 2,
                                       width=side_px / w, height=side_px / h, rotation=0.0)

    def process(self, rgb: np.ndarray, roi) -> None:
        self._sb.process({"image": rgb, "roi": roi})

    def close(self) -> None:
        self._sb.close()


def bench_hands(frames, passes: int, *, ks=(1, 2, 4), want: int) -> dict:
    """Stock vs igate graph at each max_num_hands, plus the landmark-model floor, interleaved
    frame by frame in rotating order.  ``want``: hands in view (medians also over the frames
    where a detector found exactly that many)."""
    from igate.perception.hands import HandDetector
    from igate.perception.color import bgr_to_rgb

    keys = [(g, k) for k in ks for g in GRAPHS] + [("floor", 1)]
    dets, tids = {}, {}
    for g, k in keys:  # each graph's executor threads: those that appear when it is built
        before = _tasks()
        if g == "floor":
            floor = LandmarkFloor()
        else:
            dets[(g, k)] = HandDetector(max_num_hands=k, **GRAPH_KW[g])
        tids[(g, k)] = sorted(_tasks() - before)
    ms: dict = {key: [] for key in keys}
    cpu_ms: dict = {key: [] for key in keys}  # worker threads' CPU per call, summed
    crit_ms: dict = {key: [] for key in keys}  # the busiest worker thread's CPU per call
    wait_ms: dict = {key: [] for key in keys}  # worker threads' run-queue wait per call, summed
    found: dict = {key: [] for key in keys if key[0] != "floor"}
    def _record(key, d: np.ndarray) -> None:
        cpu_ms[key].append(float(d[:, 0].sum()) / 1e6)
        crit_ms[key].append(float(d[:, 0].max()) / 1e6 if len(d) else 0.0)
        wait_ms[key].append(float(d[:, 1].sum()) / 1e6)

    warm = frames[0]
    for d in dets.values():  # the first call of a graph costs ~300 ms
        d.detect(warm)
        d.reset()
    t_off = 0.0
    last_lms: list[np.ndarray] = []
    for p in range(passes):
        for i, f in enumerate(frames):
            fr = type(f)(seq=f.seq, image_bgr=f.image_bgr, t_rx=f.t_rx + t_off, t_decoded=f.t_rx + t_off, decode_ms=0.0)
            r = i % len(keys)
            for key in keys[r:] + keys[:r]:
                if key[0] == "floor":
                    if last_lms:
                        rgb = bgr_to_rgb(fr.image_bgr)
                        roi = LandmarkFloor.roi(last_lms[0], (fr.width_px, fr.height_px))
                        s0 = _sched(tids[key])
                        t0 = time.perf_counter()
                        floor.process(rgb, roi)
                        ms[key].append((time.perf_counter() - t0) * 1e3)
                        _record(key, _sched(tids[key]) - s0)
                    continue
                s0 = _sched(tids[key])
                t0 = time.perf_counter()
                hs = dets[key].detect(fr)
                ms[key].append((time.perf_counter() - t0) * 1e3)
                _record(key, _sched(tids[key]) - s0)
                found[key].append(len(hs))
                if key == ("stock", 1):
                    last_lms = [h.landmarks_norm for h in hs]
        t_off += frames[-1].t_rx + 1.0
    def sched(key, sel=None) -> dict:
        if not cpu_ms[key]:
            return {}
        c, m, w = (np.asarray(x[key]) for x in (cpu_ms, crit_ms, wait_ms))
        if sel is not None:
            c, m, w = c[sel], m[sel], w[sel]
        if not c.size:
            return {}
        return {"threads": len(tids[key]), "cpu_median_ms": round(float(np.median(c)), 3),
                "busiest_thread_cpu_median_ms": round(float(np.median(m)), 3),
                "runqueue_wait_median_ms": round(float(np.median(w)), 3)}

    out: dict = {"frames": len(frames) * passes, "hands_in_view": want,
                 "floor_hand_model": {**stats_ms(ms[("floor", 1)]), **sched(("floor", 1))}}
    for g, k in keys:
        if g == "floor":
            continue
        d = dets[(g, k)]
        n = np.asarray(found[(g, k)])
        v = np.asarray(ms[(g, k)])
        ent = {**stats_ms(v), "mean_hands_found": round(float(n.mean()), 2),
               f"sched_when_{want}_found": sched((g, k), n == want),
               f"median_ms_when_{want}_found": round(float(np.median(v[n == want])), 3) if (n == want).any() else None,
               f"frac_{want}_found": round(float(np.mean(n == want)), 3)}
        if d.palm_gate is not None:
            ent["palm_detection_frac"] = round(d.palm_gate.palm_runs / max(1, d.palm_gate.calls), 3)
        out[f"{g}_max_{k}"] = ent
        d.close()
    floor.close()
    med = {key: float(np.median(ms[key])) for key in keys if ms[key]}
    for g in GRAPHS:
        for k in ks[1:]:
            out[f"ratio_{g}_median_{k}_over_1"] = round(med[(g, k)] / med[(g, 1)], 3)
    for k in ks:
        for g in GRAPHS[1:]:
            out[f"ratio_{g}_over_stock_max_{k}"] = round(med[(g, k)] / med[("stock", k)], 3)
    return out


def concurrency_probe(frames, *, period_s: float = 0.0005) -> dict:
    """Are the two landmark passes dispatched at the same time?  After the timed part (a
    sampler thread would perturb it): the fraction of samples, every ``period_s``, in which both
    of a graph's worker threads are in state R (running or runnable: /proc/self/task/*/stat),
    for the sequential loop and the parallel branches, two hands in view, max_num_hands 2."""
    import threading

    from igate.perception.hands import HandDetector

    def state(tid: str) -> str:
        try:
            st = open(f"/proc/self/task/{tid}/stat").read()
        except OSError:
            return "?"
        return st[st.rindex(")") + 2]

    out: dict = {}
    for g in ("igate_seq", "igate"):
        before = _tasks()
        det = HandDetector(max_num_hands=2, **GRAPH_KW[g])
        tids = sorted(_tasks() - before)
        for f in frames[:10]:
            det.detect(f)
        samples: list[tuple[bool, ...]] = []
        stop = threading.Event()

        def sample() -> None:
            while not stop.is_set():
                samples.append(tuple(state(t) == "R" for t in tids))
                time.sleep(period_s)

        th = threading.Thread(target=sample, daemon=True)
        th.start()
        n2 = sum(len(det.detect(f)) == 2 for f in frames[10:])
        stop.set()
        th.join()
        det.close()
        a = np.asarray(samples, dtype=bool).reshape(len(samples), -1)
        out[g] = {"samples": len(a), "calls_with_2_found": int(n2), "threads": len(tids),
                  "frac_both_runnable": round(float(a.all(axis=1).mean()), 3) if len(a) else None,
                  "frac_any_runnable": round(float(a.any(axis=1).mean()), 3) if len(a) else None}
    return out


def probe(n_frames: int, *, wait_load: float | None, wait_max_s: float) -> dict:
    """A short side-by-side (seconds) for a quiet window: the three graphs at max_num_hands 2 and
    the floor, one-hand and two-hand frames alternating frame by frame in one loop, so the ratio's
    two figures share the same moment.  ``wait_load``: first wait (up to ``wait_max_s``) for the
    1-minute load average to fall below it; the load is recorded either way."""
    from igate.perception.color import bgr_to_rgb
    from igate.perception.hands import HandDetector

    t_wait = time.monotonic()
    while wait_load is not None and os.getloadavg()[0] >= wait_load and time.monotonic() - t_wait < wait_max_s:
        time.sleep(5.0)
    load_start = list(os.getloadavg())
    seqs = {1: video_frames(n_frames, two_hands=False), 2: video_frames(n_frames, two_hands=True)}
    dets = {(g, v): HandDetector(max_num_hands=2, **GRAPH_KW[g]) for g in GRAPHS for v in (1, 2)}
    floor = LandmarkFloor()
    ms: dict = {key: [] for key in [*dets, ("floor", 1), ("floor", 2)]}
    refs = {v: HandDetector(max_num_hands=1, graph="stock") for v in (1, 2)}  # ROIs for the floor (untimed)
    keys = list(dets)
    for i in range(n_frames):
        for v in (1, 2):
            f = seqs[v][i]
            lms = [h.landmarks_norm for h in refs[v].detect(f)]
            r = i % len(keys)
            for key in keys[r:] + keys[:r]:
                if key[1] != v:
                    continue
                t0 = time.perf_counter()
                n = len(dets[key].detect(f))
                dt = (time.perf_counter() - t0) * 1e3
                if n == v:
                    ms[key].append(dt)
            if lms:
                rgb = bgr_to_rgb(f.image_bgr)
                roi = LandmarkFloor.roi(lms[0], (f.width_px, f.height_px))
                t0 = time.perf_counter()
                floor.process(rgb, roi)
                ms[("floor", v)].append((time.perf_counter() - t0) * 1e3)
    for d in [*dets.values(), *refs.values()]:
        d.close()
    floor.close()
    med = {f"{k[0]}_{k[1]}": round(float(np.median(x)), 3) if x else None for k, x in ms.items()}
    out: dict = {"frames_per_view": n_frames, "waited_s": round(time.monotonic() - t_wait, 1) if wait_load else 0.0,
                 "loadavg_start": load_start, "loadavg_end": list(os.getloadavg()),
                 "median_ms_when_found": med, "n": {f"{k[0]}_{k[1]}": len(x) for k, x in ms.items()}}
    fl = med["floor_2"] or med["floor_1"]
    for g in GRAPHS:
        one, two = med[f"{g}_1"], med[f"{g}_2"]
        out[g] = {"ratio_two_over_one": round(two / one, 3) if one and two else None,
                  "two_minus_floor_ms": round(two - fl, 3) if two and fl else None}
    return out


def decode_floor(n: int) -> dict:
    """PyAV decode + BGR conversion of the emulator's 960x720 H.264 stream (bench._frames)."""
    from bench._frames import make_frames

    return stats_ms(make_frames(n).decode_ms[5:])


def hands_targets(one: dict, two: dict, decode: dict, *, k: int = 2) -> dict:
    """The issue's figures for the hand stage at max_num_hands = k, per graph.

    ratio: median with two hands in view (frames where two were found) over the median with one in
    view (frames where one was found), measured in the same run; stage_vs_floor: the two-hand
    median minus the hand-model floor (the camera-to-command target allows model + decode + 3 ms,
    so the hand stage's excess over the floor must stay under 3 ms minus the rest of the loop)."""
    floor = two["floor_hand_model"].get("median_ms")
    out: dict = {"max_num_hands": k, "floor_hand_model_median_ms": floor, "decode_median_ms": decode.get("median_ms")}
    for g in GRAPHS:
        m1 = one[f"{g}_max_{k}"].get("median_ms_when_1_found")
        m2 = two[f"{g}_max_{k}"].get("median_ms_when_2_found")
        sc = two[f"{g}_max_{k}"].get("sched_when_2_found") or {}
        ent = {"median_one_in_view_ms": m1, "median_two_in_view_ms": m2,
               "two_in_view_worker_cpu_ms": sc.get("cpu_median_ms"),
               "two_in_view_busiest_thread_cpu_ms": sc.get("busiest_thread_cpu_median_ms"),
               "two_in_view_runqueue_wait_ms": sc.get("runqueue_wait_median_ms")}
        if m1 and m2:
            ent["ratio_two_over_one"] = round(m2 / m1, 3)
            ent["ratio_le_1.15"] = bool(m2 / m1 <= 1.15)
        if m2 and floor:
            ent["two_in_view_minus_floor_ms"] = round(m2 - floor, 3)
            ent["two_in_view_le_floor_plus_3ms"] = bool(m2 <= floor + 3.0)
        out[g] = ent
    return out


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
    bc = cfg.binding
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
                res = bind_hands(hrefs, frefs, cfg=bc)
                geo_ms.append((time.perf_counter() - t0) * 1e3)
            ev = {}
            for f in frefs:
                if f.track_id in res.pose_needed:
                    t0 = time.perf_counter()
                    ev[f.track_id] = pp.probe(c.image_bgr, f, bc, other_faces=frefs)
                    pose_ms.append((time.perf_counter() - t0) * 1e3)
            rc = {}
            for f in frefs:
                if f.track_id in res.recheck_needed:
                    t0 = time.perf_counter()
                    rc[f.track_id] = faces_near(fd2, c.image_bgr, f, bc, tracked=frefs, hidden_detector=hfd)
                    recheck_ms.append((time.perf_counter() - t0) * 1e3)
            for _ in range(repeats):
                t0 = time.perf_counter()
                r2 = bind_hands(hrefs, frefs, cfg=bc, pose=ev, recheck=rc)
                evidence_ms.append((time.perf_counter() - t0) * 1e3)
            whole = {f.track_id: pp.probe(c.image_bgr, f, bc, other_faces=frefs, split_cells=False)
                     for f in frefs if f.track_id in r2.pose_whole_needed}
            bound = bind_hands(hrefs, frefs, cfg=bc, pose=ev, recheck=rc, pose_whole=whole).as_previous()
            n_bound.append(len(bound))
            for _ in range(repeats):
                t0 = time.perf_counter()
                bind_hands(hrefs, frefs, cfg=bc, previous=bound)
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
    ap.add_argument("--hands-only", action="store_true", help="the MediaPipe Hands part only (issue 16 hand targets)")
    ap.add_argument("--probe", action="store_true", help="only a short side-by-side of the graphs at max_num_hands 2")
    ap.add_argument("--wait-load", type=float, default=None, help="--probe: first wait for the load average to fall below this")
    ap.add_argument("--wait-max-s", type=float, default=600.0)
    args = ap.parse_args(argv)
    if args.probe:
        res = {"host": host_info(), "probe": probe(60 if args.quick else 120, wait_load=args.wait_load,
                                                    wait_max_s=args.wait_max_s)}
        print(res["probe"])
        if args.json_out:
            write_json(Path(args.json_out), res)
        return 0
    n_frames, passes, n_comp, repeats = (60, 1, 6, 200) if args.quick else (160, 2, 20, 1000)
    host = host_info()
    load0 = open("/proc/loadavg").read().split()[:3]
    res = {"host": host, "loadavg_before": load0}
    res["decode_floor"] = decode_floor(40 if args.quick else 90)
    res["hands_one_in_view"] = bench_hands(video_frames(n_frames, two_hands=False), passes, want=1)
    two_frames = video_frames(n_frames, two_hands=True)
    res["hands_two_in_view"] = bench_hands(two_frames, passes, want=2)
    res["hands_concurrency"] = concurrency_probe(two_frames)
    res["hands_targets"] = hands_targets(res["hands_one_in_view"], res["hands_two_in_view"], res["decode_floor"])
    res["loadavg_after_hands"] = open("/proc/loadavg").read().split()[:3]
    if not args.hands_only:
        res["binding"] = bench_binding_and_pose(composites(n_comp), repeats)
    res["loadavg_after"] = open("/proc/loadavg").read().split()[:3]
    print(f"cpu {host['cpu']} x{host['cpus']}; decode floor median {res['decode_floor'].get('median_ms')} ms")
    for name in ("hands_one_in_view", "hands_two_in_view"):
        h = res[name]
        w = h["hands_in_view"]
        print(f"{name}: hand-model floor {h['floor_hand_model'].get('median_ms')} ms; median ms (when {w} found)")
        for g in GRAPHS:
            cells = [f"max{k} {h[f'{g}_max_{k}']['median_ms']} ({h[f'{g}_max_{k}'][f'median_ms_when_{w}_found']}; "
                     f"found {h[f'{g}_max_{k}']['mean_hands_found']})" for k in (1, 2, 4)]
            print(f"  {g}: " + ", ".join(cells) + f"; 2/1 {h[f'ratio_{g}_median_2_over_1']}x")
    for g in GRAPHS:
        print(f"targets {g} (max 2): {res['hands_targets'][g]}")
    print(f"both worker threads runnable, two hands in view: {res['hands_concurrency']}")
    if args.hands_only:
        print(f"load average before {load0}, after {res['loadavg_after']}")
        if args.json_out:
            write_json(Path(args.json_out), res)
        return 0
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
