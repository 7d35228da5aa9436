"""Stream latency: emulator encode start → frame handed to the consumer (not a test).

One emulator (a separate process, like a real drone: its encoder does not share
our GIL) streams 960×720 H.264 at 30 fps and fans the *same* datagrams out to two
clients on this host:

* ours: ``TelloLink`` → Annex-B reassembly closed by the short last datagram →
  PyAV slice-threaded decode → single-slot buffer; the consumer blocks on
  ``get_frame(newer_than_seq=...)``;
* djitellopy 2.5.0's unmodified ``BackgroundFrameRead`` (FFmpeg's ``udp://``
  demuxer + parser + decoder), fed on its own port; the consumer polls
  ``.frame`` every 1 ms (the only interface it has) and takes a new array object
  as a new frame.

Latency per consumed frame = t_consumed − t_encode_start(counter), where the
counter is read from the image (``igate.emulator.read_counter``) and the encode
start comes from the emulator's frame log; both are CLOCK_MONOTONIC, shared by
processes on one Linux host.  Also reported: our frame age at hand-out
(now − t_rx of the last datagram), decode cost, and the RC sender's send jitter
while all this runs (the GIL note in ``igate.drone.rc``).

Usage: ``python -m bench.stream_latency [--seconds 20] [--quick] [--json-out PATH]``; without
``--json-out`` writes ``bench/results/stream_latency.json`` and ``.md`` (``python -m bench``
passes ``--json-out`` and folds the figures into the combined results).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"
EMU_IP = "127.0.0.2"
HOST_IP = "127.0.0.1"


def free_port(ip: str) -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind((ip, 0))
    p = s.getsockname()[1]
    s.close()
    return p


def run_emulator_child(argv: list[str]) -> int:
    cmd_port, state_port, video_port, fan_port, log_dir = int(argv[0]), int(argv[1]), int(argv[2]), int(argv[3]), argv[4]
    import signal

    from igate.emulator import Emulator

    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *a: stop.set())
    with Emulator(ip=EMU_IP, command_port=cmd_port, state_port=state_port, video_port=video_port,
                  video_fanout=[(HOST_IP, fan_port)], fps=30.0, log_dir=log_dir):
        Path(log_dir, "ready").write_text("ok")
        stop.wait(600)
    return 0


def stats_ms(values_s: list[float]) -> dict:
    if not values_s:
        return {"n": 0}
    a = np.asarray(values_s) * 1000.0
    return {"n": int(a.size), "median_ms": round(float(np.median(a)), 2),
            "p95_ms": round(float(np.percentile(a, 95)), 2), "mean_ms": round(float(a.mean()), 2),
            "max_ms": round(float(a.max()), 2)}


def _load_step(kind: str, link):
    """One unit of main-thread work for ``--load`` (None: idle)."""
    if kind == "none":
        return None
    if kind == "python":
        def spin() -> None:  # ~10 ms of bytecode that never releases the GIL voluntarily
            t_end = time.perf_counter() + 0.010
            x = 0
            while time.perf_counter() < t_end:
                x += 1
        return spin
    import cv2

    from igate.perception._mp import solutions

    hands = solutions().hands.Hands(static_image_mode=False, max_num_hands=1, model_complexity=1)

    def hands_step() -> None:
        fr = link.video.buffer.peek() if link.video is not None else None
        if fr is None:
            time.sleep(0.005)
            return
        hands.process(cv2.cvtColor(fr.image_bgr, cv2.COLOR_BGR2RGB))
    return hands_step


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == "--emulator-child":
        return run_emulator_child(argv[1:])
    ap = argparse.ArgumentParser(prog="python -m bench.stream_latency")
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--warmup", type=float, default=2.0)
    ap.add_argument("--quick", action="store_true", help="8 s instead of --seconds")
    ap.add_argument("--load", choices=("none", "hands", "python"), default="none",
                    help="work on this process's main thread while both clients receive: none; hands = "
                         "MediaPipe Hands on the newest frame back to back (what the application does); "
                         "python = a pure-Python loop that holds the GIL (the worst case for any receiver "
                         "thread)")
    ap.add_argument("--json-out", default=None, help="write the JSON here (and no .md) instead of bench/results/")
    args = ap.parse_args(argv)
    if args.quick:
        args.seconds = 8.0

    from djitellopy.tello import BackgroundFrameRead

    from igate.drone.link import TelloLink
    from igate.emulator import read_counter

    cmd_port, state_port = free_port(EMU_IP), free_port(HOST_IP)
    video_port, fan_port = free_port(HOST_IP), free_port(HOST_IP)
    log_dir = tempfile.mkdtemp(prefix="igate-bench-")
    repo = Path(__file__).resolve().parents[1]
    child = subprocess.Popen(
        [sys.executable, "-m", "bench.stream_latency", "--emulator-child", str(cmd_port), str(state_port),
         str(video_port), str(fan_port), log_dir],
        cwd=str(repo),
    )
    ours: list[tuple[int | None, float, float, float]] = []  # counter, t_consumed, age_s, decode_ms
    theirs: list[tuple[int | None, float]] = []
    try:
        t_end = time.monotonic() + 30
        while not Path(log_dir, "ready").exists():
            if child.poll() is not None or time.monotonic() > t_end:
                raise RuntimeError("emulator child did not start")
            time.sleep(0.05)
        link = TelloLink(drone_ip=EMU_IP, local_ip=HOST_IP, command_port=cmd_port, state_port=state_port,
                         video_port=video_port)
        link.connect()
        try:
            stop = threading.Event()
            t_streamon = time.monotonic()
            link.streamon()
            times: dict[str, float] = {}

            def consume_ours():
                last = None
                while not stop.is_set():
                    fr = link.get_frame(newer_than_seq=last, timeout_s=0.5)
                    if fr is None:
                        continue
                    last = fr.frame.seq
                    ours.append((read_counter(fr.frame.image_bgr), fr.t_consumed, fr.age_s, fr.frame.decode_ms))

            # Ours consumes from streamon on: the "session" condition counts every frame a
            # client hands out from streamon, join transient included (the notes' 414 ms p95
            # for FFmpeg's udp:// reader comes from frames it buffered while av.open probed).
            t_ours = threading.Thread(target=consume_ours, daemon=True)
            t_ours.start()
            # djitellopy's reader probes the stream in av.open(): start it once data flows.
            bfr_box: dict = {}

            def open_bfr():
                bfr_box["bfr"] = BackgroundFrameRead(None, f"udp://@{HOST_IP}:{fan_port}")
                bfr_box["bfr"].start()

            opener = threading.Thread(target=open_bfr, daemon=True)
            opener.start()
            opener.join(timeout=15)
            bfr = bfr_box.get("bfr")
            if bfr is None:
                raise RuntimeError("djitellopy BackgroundFrameRead did not open the stream")
            times["djitellopy_opened"] = time.monotonic()
            t_start = time.monotonic() + args.warmup
            t_stop = t_start + args.seconds

            def consume_theirs():
                prev = None
                while not stop.is_set():
                    f = bfr.frame
                    if f is not prev and f is not None and f.shape[0] == 720:
                        t = time.monotonic()
                        prev = f
                        theirs.append((read_counter(f[:, :, ::-1]), t))  # RGB -> BGR
                    time.sleep(0.001)

            t_theirs = threading.Thread(target=consume_theirs, daemon=True)
            t_theirs.start()
            work = _load_step(args.load, link)
            next_rc = 0.0
            while time.monotonic() < t_stop:
                if time.monotonic() >= next_rc:
                    link.set_rc(roll=0, pitch=0, throttle=0, yaw=0, t_setpoint=time.monotonic())
                    next_rc = time.monotonic() + 0.05
                if work is None:
                    time.sleep(0.05)
                else:
                    work()
            stop.set()
            for t in (t_ours, t_theirs):
                t.join(timeout=2)
            bfr.stopped = True
            rc_times = [r.t_sent for r in link.rc.records if t_start <= r.t_sent <= t_stop]
            counters = link.counters()
        finally:
            link.close()
    finally:
        child.terminate()
        try:
            child.wait(timeout=10)
        except subprocess.TimeoutExpired:
            child.kill()

    enc: dict[int, float] = {}
    sent: dict[int, float] = {}
    with open(Path(log_dir, "frames.jsonl")) as fh:
        for line in fh:
            row = json.loads(line)
            enc[int(row["counter"])] = float(row["t_encode_start"])
            sent[int(row["counter"])] = float(row["t_sent"])
    session_ours = [t - enc[c] for c, t, _, _ in ours if c is not None and c in enc]
    session_theirs = [t - enc[c] for c, t in theirs if c is not None and c in enc]
    # The steady state: from `warmup` after djitellopy's reader opened, for both clients.
    ours = [row for row in ours if t_start <= row[1] <= t_stop]
    theirs = [row for row in theirs if t_start <= row[1] <= t_stop]
    lat_ours = [t - enc[c] for c, t, _, _ in ours if c is not None and c in enc]
    lat_theirs = [t - enc[c] for c, t in theirs if c is not None and c in enc]
    # host side only: last datagram sent -> handed to the consumer (what a client controls)
    host_ours = [t - sent[c] for c, t, _, _ in ours if c is not None and c in sent]
    host_theirs = [t - sent[c] for c, t in theirs if c is not None and c in sent]
    emu_cost = [sent[c] - enc[c] for c in enc if c in sent]
    span = (max(enc.values()) - min(enc.values())) if len(enc) > 1 else 0.0
    try:
        load = os.getloadavg()
    except OSError:
        load = None
    intervals = np.diff(rc_times) if len(rc_times) > 1 else np.array([])
    result = {
        "what": "stream latency, emulator encode start -> frame handed to the consumer (960x720 H.264, 30 fps, loopback)",
        "seconds": args.seconds,
        "host": {"machine": platform.machine(), "python": platform.python_version(), "cpus": os.cpu_count(),
                 "loadavg_at_end": load},
        "emulator": {"fps_achieved": round(len(enc) / span, 2) if span else None,
                     "encode_start_to_last_datagram": stats_ms(emu_cost)},
        "load": args.load,
        "conditions": {
            "steady": f"frames handed out from {args.warmup:g} s after djitellopy's reader opened to the end",
            "session": "every frame each client handed out from streamon to the end (join transient included)",
            "djitellopy_open_after_streamon_s": round(times["djitellopy_opened"] - t_streamon, 2),
        },
        "ours": {
            "latency": stats_ms(lat_ours),
            "latency_session": stats_ms(session_ours),
            "host_latency_last_datagram_to_consumer": stats_ms(host_ours),
            "frame_age_at_handout": stats_ms([a for _, _, a, _ in ours]),
            "decode": stats_ms([d / 1000.0 for _, _, _, d in ours]),
            "frames_consumed": len(ours),
            "counter_unreadable": sum(1 for c, *_ in ours if c is None),
            "link_counters": counters,
        },
        "djitellopy_BackgroundFrameRead": {
            "latency": stats_ms(lat_theirs),
            "latency_session": stats_ms(session_theirs),
            "host_latency_last_datagram_to_consumer": stats_ms(host_theirs),
            "frames_consumed": len(theirs),
            "counter_unreadable": sum(1 for c, _ in theirs if c is None),
        },
        "rc_sender": {
            "sends": len(rc_times),
            "interval": stats_ms(list(intervals)),
            "abs_jitter": stats_ms(list(np.abs(intervals - 0.1))),
            "gil_switch_interval_s": sys.getswitchinterval(),
        },
    }
    lo, lt = result["ours"]["latency"], result["djitellopy_BackgroundFrameRead"]["latency"]
    so, st = result["ours"]["latency_session"], result["djitellopy_BackgroundFrameRead"]["latency_session"]
    if lo.get("n") and lt.get("n"):
        result["targets"] = {
            "ours_median_le_10ms": lo["median_ms"] <= 10.0,
            "ours_median_le_quarter_of_djitellopy": lo["median_ms"] <= lt["median_ms"] / 4.0,
            "ours_p95_le_tenth_of_djitellopy": lo["p95_ms"] <= lt["p95_ms"] / 10.0,
        }
    if so.get("n") and st.get("n"):
        result["targets_session"] = {
            "ours_median_le_10ms": so["median_ms"] <= 10.0,
            "ours_median_le_quarter_of_djitellopy": so["median_ms"] <= st["median_ms"] / 4.0,
            "ours_p95_le_tenth_of_djitellopy": so["p95_ms"] <= st["p95_ms"] / 10.0,
        }
    result["bench"] = "stream_latency"
    result["quick"] = bool(args.quick)
    if args.json_out:
        Path(args.json_out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json_out).write_text(json.dumps(result, indent=2) + "\n")
        print(json.dumps({k: result[k] for k in ("conditions", "ours", "djitellopy_BackgroundFrameRead", "targets",
                                                 "targets_session") if k in result}))
        return 0
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "stream_latency.json").write_text(json.dumps(result, indent=2) + "\n")
    md = [
        "# Stream latency (bench/stream_latency.py)", "",
        f"{result['what']}; {args.seconds:.0f} s after {args.warmup:.0f} s warm-up; main-thread load: {args.load}.", "",
        "| client | condition | frames | median ms | p95 ms | max ms |", "|---|---|---|---|---|---|",
        f"| IGate link | steady | {lo.get('n')} | {lo.get('median_ms')} | {lo.get('p95_ms')} | {lo.get('max_ms')} |",
        f"| djitellopy BackgroundFrameRead | steady | {lt.get('n')} | {lt.get('median_ms')} | {lt.get('p95_ms')} | {lt.get('max_ms')} |",
        f"| IGate link | session | {so.get('n')} | {so.get('median_ms')} | {so.get('p95_ms')} | {so.get('max_ms')} |",
        f"| djitellopy BackgroundFrameRead | session | {st.get('n')} | {st.get('median_ms')} | {st.get('p95_ms')} | {st.get('max_ms')} |",
        "",
        f"Conditions: {result['conditions']}",
        "",
        "Host side only (emulator's last datagram sent -> consumer), which is what a client controls:", "",
        "| client | median ms | p95 ms |", "|---|---|---|",
        f"| IGate link | {result['ours']['host_latency_last_datagram_to_consumer'].get('median_ms')} | "
        f"{result['ours']['host_latency_last_datagram_to_consumer'].get('p95_ms')} |",
        f"| djitellopy | {result['djitellopy_BackgroundFrameRead']['host_latency_last_datagram_to_consumer'].get('median_ms')} | "
        f"{result['djitellopy_BackgroundFrameRead']['host_latency_last_datagram_to_consumer'].get('p95_ms')} |",
        "",
        f"Emulator: {result['emulator']}; load average at end {load}",
        f"Our frame age at hand-out: {result['ours']['frame_age_at_handout']}",
        f"Our decode cost (decode + BGR conversion): {result['ours']['decode']}",
        f"RC send |interval - 100 ms|: {result['rc_sender']['abs_jitter']}",
        f"Targets (steady): {result.get('targets')}",
        f"Targets (session): {result.get('targets_session')}",
    ]
    (RESULTS / "stream_latency.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
