"""Issue 16 end to end: camera-to-command on hand frames, one vs two hands in view, stock vs igate hand graph.

``igate fly --drone emulator --camera drone``'s code path (``run_fly``, as ``bench.e2e``):
real UDP, Annex-B reassembly, PyAV, MediaPipe hands every 2nd / faces every 4th consumed
frame with the deployed ``max_num_hands = 2``, the embedder process, tracks and binding, the
arbiter and the RC sender.  Scene: the operator 1.3 m ahead and the bundled pointing hand
0.7 m ahead on her right, always shown; a second hand (its mirror image, board ``hand2``) on
her left is switched on and off (``bench._scenes``).  After a warm-up, windows rotate through
(graph stock / igate_seq / igate, as bench.binding.GRAPHS) x (one / two hands in view) so all six see the same load drift.

Per condition, on hand frames where the detector found exactly that many hands:
camera-to-command (the run log's ``t_setpoint - t_rx``, decode included), the hand stage,
decode, and the same without frames where binding ran Pose (hand tracks not yet bound, at
most every ``binding.pose_retry_s`` per track).  After the session, in the same process, the
hand-model floor (``HandLandmarkCpu`` alone, ``bench.binding.LandmarkFloor``) on the scene's
rendered frame.  Targets: two-hand c2c <= floor + decode + 3 ms and <= 1.15x one-hand c2c.

    python -m bench.e2e_hands [--quick] [--graphs igate] [--window-s 2 --rounds 16] [--emulator-idle] [--json-out PATH]

``--emulator-idle`` runs the emulator child under SCHED_IDLE (bench._common.EmulatorProcess says
why): the drone's encoder then takes only CPU the host leaves, as on a real Tello.
``--graphs igate`` rotates only the deployed graph's two conditions, so short windows interleave
them tightly (the ratio's two figures see the same load drift).
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any

from bench._common import host_info, run_session, sleep_until, stats_ms, write_json
from bench._runstats import load

GRAPH_NAMES = ("stock", "igate_seq", "igate")
CONDITIONS = tuple((g, n) for n in (1, 2) for g in GRAPH_NAMES)
POSE_FREE_BINDING_MS = 2.0  # binding without Pose costs < 0.5 ms (bench.binding); Pose costs 70+ ms


def condition_figures(run: Any, windows: list[tuple[str, int, float, float]], graph: str, want: int) -> dict[str, Any]:
    frames = {f["seq"]: f for f in run.tables["frames"]}
    rows = []
    for d in run.tables["decisions"]:
        if d.get("source") != "frame" or d.get("camera_to_command_ms") is None:
            continue
        if not any(g == graph and n == want and t0 <= d["t"] < t1 for g, n, t0, t1 in windows):
            continue
        f = frames.get(d.get("seq"))
        if f is None or not f.get("hands_ran"):
            continue
        rows.append((d["camera_to_command_ms"], f))
    hit = [(c, f) for c, f in rows if f.get("n_hands") == want]
    free = [(c, f) for c, f in hit if (f.get("binding_ms") or 0.0) < POSE_FREE_BINDING_MS]
    return {
        "hand_frames": len(rows), f"frac_{want}_found": round(len(hit) / len(rows), 3) if rows else None,
        "camera_to_command": stats_ms(c for c, _ in hit),
        "camera_to_command_no_pose": stats_ms(c for c, _ in free),
        "hand_ms": stats_ms(f.get("hand_ms") for _, f in hit),
        "decode_ms": stats_ms(f.get("decode_ms") for _, f in hit),
        "binding_ms": stats_ms(f.get("binding_ms") for _, f in hit),
        "frames_with_pose": sum(1 for _, f in hit if (f.get("binding_ms") or 0.0) >= POSE_FREE_BINDING_MS),
    }


def floor_on_scene(repeats: int) -> dict[str, Any]:
    from bench._scenes import faces_scene, render_static
    from bench.binding import LandmarkFloor
    from igate.perception.color import bgr_to_rgb
    from igate.perception.hands import HandDetector

    img = render_static(faces_scene(1, hand=True, second_hand=True))
    with HandDetector(static_image_mode=True, max_num_hands=2) as d:
        hands = d.detect_image(img)
    if not hands:
        return {"n": 0}
    rgb = bgr_to_rgb(img)
    roi = LandmarkFloor.roi(hands[0].landmarks_norm, (img.shape[1], img.shape[0]))
    fl = LandmarkFloor()
    ms = []
    for i in range(repeats + 5):
        t0 = time.perf_counter()
        fl.process(rgb, roi)
        if i >= 5:
            ms.append((time.perf_counter() - t0) * 1e3)
    fl.close()
    return stats_ms(ms)


def graph_alone_on_scene(repeats: int) -> dict[str, Any]:
    """The deployed graph alone, after the session (nothing else of the loop runs): one vs two
    hands on the scene's own frames after an H.264 round trip, interleaved call by call, at
    ``max_num_hands = 2``.  Medians over calls that found that many hands.  Beside the loop's
    figures it separates what the graph costs from what sharing the cores costs."""
    import av  # noqa: PLC0415

    from bench._scenes import faces_scene, render_static
    from igate.emulator.encoder import H264Encoder
    from igate.perception.hands import HandDetector
    from igate.perception.types import Frame

    def round_trip(img: Any, n: int) -> list[Any]:
        out: list[Any] = []
        dec = av.CodecContext.create("h264", "r")
        with H264Encoder() as enc:
            for _ in range(n):
                data = b"".join(b"\x00\x00\x00\x01" + nal for nal in enc.encode(img).nals)
                for pkt in dec.parse(data):
                    out.extend(fr.to_ndarray(format="bgr24") for fr in dec.decode(pkt))
        return out

    seqs = {v: round_trip(render_static(faces_scene(1, hand=True, second_hand=v == 2)), 30) for v in (1, 2)}
    ms: dict[int, list[float]] = {1: [], 2: []}
    dets = {v: HandDetector(max_num_hands=2, graph="igate") for v in (1, 2)}
    try:
        n = min(len(seqs[1]), len(seqs[2]))
        for k in range(repeats + 5):
            for v in ((1, 2) if k % 2 else (2, 1)):
                img = seqs[v][k % n]
                t0 = time.perf_counter()
                got = len(dets[v].detect(Frame(seq=k, image_bgr=img, t_rx=k / 15.0, t_decoded=k / 15.0, decode_ms=0.0)))
                if got == v and k >= 5:
                    ms[v].append((time.perf_counter() - t0) * 1e3)
    finally:
        for d in dets.values():
            d.close()
    one, two = stats_ms(ms[1]), stats_ms(ms[2])
    out: dict[str, Any] = {"one_hand": one, "two_hands": two}
    if one.get("median_ms") and two.get("median_ms"):
        out["ratio_two_over_one"] = round(two["median_ms"] / one["median_ms"], 3)
    return out


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    ap = argparse.ArgumentParser(prog="python -m bench.e2e_hands")
    ap.add_argument("--quick", action="store_true", help="one round of 4 s windows (smoke run)")
    ap.add_argument("--window-s", type=float, default=None)
    ap.add_argument("--rounds", type=int, default=None)
    ap.add_argument("--json-out", default=None)
    ap.add_argument("--takeoff", action="store_true", help="fly (FACE_FOLLOW moves the aircraft off the hands)")
    ap.add_argument("--graphs", default=",".join(GRAPH_NAMES),
                    help="comma-separated hand graphs to rotate through (default all three; 'igate' alone gives "
                         "its two conditions all the windows)")
    ap.add_argument("--emulator-idle", action="store_true",
                    help="run the emulator child (the drone's renderer and encoder) under SCHED_IDLE, so it "
                         "takes only CPU the host leaves, as a real Tello's on-board encoder does")
    args = ap.parse_args(argv)
    graphs = tuple(g.strip() for g in args.graphs.split(",") if g.strip())
    bad = [g for g in graphs if g not in GRAPH_NAMES]
    if not graphs or bad:
        print(f"e2e_hands: --graphs expected a comma-separated subset of {','.join(GRAPH_NAMES)}, got {args.graphs!r}",
              file=sys.stderr)
        return 2
    conditions = tuple((g, n) for g, n in CONDITIONS if g in graphs)
    window_s = args.window_s or (4.0 if args.quick else 8.0)
    rounds = args.rounds or (1 if args.quick else 3)
    warmup_s = 3.0
    windows: list[tuple[str, int, float, float]] = []
    load0 = open("/proc/loadavg").read().split()[:3]

    def controller(session: Any, emu: Any) -> None:
        from igate.perception.hands import HandDetector

        pc = session.step.perception
        deployed = pc.hand_detector
        if deployed.graph != "igate":
            raise RuntimeError(f"expected the deployed igate hand graph, got {deployed.graph}")
        from bench.binding import GRAPH_KW
        from bench.e2e import _warmup_frame

        dets = {"igate": deployed}
        for g in (g for g in graphs if g != "igate"):
            dets[g] = HandDetector(max_num_hands=deployed.max_num_hands, **GRAPH_KW[g])
            dets[g].detect(_warmup_frame())  # the first call of a graph costs ~300 ms
        sleep_until(time.monotonic() + warmup_s, session._stop)
        try:
            for r in range(rounds):
                order = conditions[r % len(conditions):] + conditions[: r % len(conditions)]
                for graph, n in order:
                    pc.hand_detector = dets[graph]
                    emu.send(f"hand2 {'on' if n == 2 else 'off'}")
                    t0 = time.monotonic() + 0.6  # settle: the swapped-in graph re-detects after its gap
                    t1 = t0 + window_s
                    sleep_until(t1, session._stop)
                    windows.append((graph, n, t0, t1))
        finally:
            pc.hand_detector = deployed

    budget_s = warmup_s + rounds * len(conditions) * (window_s + 0.6) + 20.0
    t_start = time.monotonic()
    # On the ground (no takeoff): airborne, FACE_FOLLOW moves the aircraft and the world-fixed
    # hands 0.7 m ahead leave the view within a second; the loop's path per frame is the same.
    run_dir, _emu = run_session(scene={"kind": "faces", "n": 1, "hand": True, "hand2": True},
                                controller=controller, max_duration_s=budget_s, takeoff=args.takeoff,
                                emulator_sched_idle=args.emulator_idle)
    wall_s = time.monotonic() - t_start
    run = load(run_dir)
    by = {f"{g}_{n}": condition_figures(run, windows, g, n) for g, n in conditions}
    floor = floor_on_scene(60 if args.quick else 150)
    alone = graph_alone_on_scene(60 if args.quick else 150)
    targets: dict[str, Any] = {"floor_hand_model": floor, "igate_graph_alone": alone}
    for g in graphs:
        one = by[f"{g}_1"]["camera_to_command"].get("median_ms")
        two = by[f"{g}_2"]["camera_to_command"].get("median_ms")
        dec = by[f"{g}_2"]["decode_ms"].get("median_ms")
        ent: dict[str, Any] = {"c2c_one_median_ms": one, "c2c_two_median_ms": two, "decode_median_ms": dec}
        if one and two:
            ent["ratio_two_over_one"] = round(two / one, 3)
            ent["ratio_le_1.15"] = bool(two / one <= 1.15)
        if two and dec is not None and floor.get("median_ms"):
            bound = floor["median_ms"] + dec + 3.0
            ent["bound_floor_plus_decode_plus_3ms"] = round(bound, 3)
            ent["c2c_two_le_bound"] = bool(two <= bound)
        targets[g] = ent
    result = {"bench": "e2e_hands", "quick": args.quick, "window_s": window_s, "rounds": rounds,
              "graphs": list(graphs), "emulator_sched_idle": bool(args.emulator_idle),
              "wall_s": round(wall_s, 1), "run_dir": str(run_dir), "host": host_info(), "loadavg_before": load0,
              "loadavg_after": open("/proc/loadavg").read().split()[:3],
              "conditions": by, "targets": targets,
              "windows": [{"graph": g, "hands": n, "t0": t0, "t1": t1} for g, n, t0, t1 in windows]}
    write_json(args.json_out, result)
    for k, v in by.items():
        print(f"{k}: c2c {v['camera_to_command'].get('median_ms')} ms (no pose {v['camera_to_command_no_pose'].get('median_ms')}), "
              f"hand {v['hand_ms'].get('median_ms')} ms, decode {v['decode_ms'].get('median_ms')} ms, "
              f"found {v[[x for x in v if x.startswith('frac_')][0]]} of {v['hand_frames']} hand frames, pose frames {v['frames_with_pose']}")
    print(f"floor (HandLandmarkCpu alone) {floor.get('median_ms')} ms")
    print(f"igate graph alone after the session: one hand {alone['one_hand'].get('median_ms')} ms, "
          f"two {alone['two_hands'].get('median_ms')} ms, ratio {alone.get('ratio_two_over_one')}")
    for g in graphs:
        print(f"  targets {g}: {targets[g]}")
    print(f"load average before {load0}, after {result['loadavg_after']}; cpu {result['host']['cpu']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
