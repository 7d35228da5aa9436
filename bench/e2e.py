"""End-to-end: the whole system on the emulator's 30 fps 960x720 stream (not a test).

``igate fly --drone emulator --camera drone``'s code path (``run_fly``): the real
link (UDP, Annex-B reassembly, PyAV), MediaPipe hands every 2nd and faces every 4th
consumed frame, the dlib embedder process, the Schmitt gate, the arbiter and the RC
sender at 10 Hz, writing the run directory.  The emulator runs in a child process
(bench._emuchild) with a static scene: the operator (Grace Hopper) 1.3 m ahead and
the bundled real pointing hand appearing 2 s in every 6 s (UP, then DOWN, ...), so
the loop passes through FACE_FOLLOW and GESTURE.  The aircraft takes off first.

Side by side in one session: after a warm-up, windows rotate through three
conditions so all see the same load drift: CPython's default GIL switch interval
(5 ms, the deployed configuration); a short one (``--short-gil-ms``, default 1 ms;
``sys.setswitchinterval`` in this process, the mechanism behind
``RcSender.start(gil_switch_interval_s=...)``); and MediaPipe's lite hand landmark
model (``perception.hand_model_complexity = 0``, default GIL) swapped in for the full
one — the single-threaded hand stage is what bounds camera-to-command on hand
frames (12-16 ms of ~20), and this measures what the lighter model buys.  Every
figure is read from the run directory (``bench/_runstats.py``).

    python -m bench.e2e [--quick] [--json-out PATH]
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any

from bench._common import host_info, run_session, sleep_until, write_json
from bench._runstats import load, window_figures

TARGETS = {
    "consumed_fps_min": 29.0,  # 'sustain 30 fps': within 1 fps of the stream
    "camera_to_command_median_ms": 15.0,
    "camera_to_command_p95_ms": 40.0,
    "frame_age_median_ms": 5.0,
    "rc_jitter_p99_ms": 5.0,
    "backlog_slope_max_ms_per_s": 0.5,  # 'no growing backlog': < 0.5 ms more age per second
}


def judge(fig: dict[str, Any]) -> dict[str, bool | None]:
    def g(path: str) -> float | None:
        cur: Any = fig
        for k in path.split("."):
            if not isinstance(cur, dict) or k not in cur:
                return None
            cur = cur[k]
        return cur

    def le(v, lim):
        return None if v is None else bool(v <= lim)

    return {
        "sustains_30fps": None if g("consumed_fps") is None else bool(g("consumed_fps") >= TARGETS["consumed_fps_min"]),
        "no_growing_backlog": le(g("backlog_slope_ms_per_s"), TARGETS["backlog_slope_max_ms_per_s"]),
        "camera_to_command_median_le_15ms": le(g("camera_to_command.median_ms"), TARGETS["camera_to_command_median_ms"]),
        "camera_to_command_p95_le_40ms": le(g("camera_to_command.p95_ms"), TARGETS["camera_to_command_p95_ms"]),
        "frame_age_median_le_5ms": le(g("frame_age.median_ms"), TARGETS["frame_age_median_ms"]),
        "rc_jitter_p99_le_5ms": le(g("rc_jitter.p99_ms"), TARGETS["rc_jitter_p99_ms"]),
    }


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    ap = argparse.ArgumentParser(prog="python -m bench.e2e")
    ap.add_argument("--quick", action="store_true", help="2 windows of 5 s (smoke run)")
    ap.add_argument("--window-s", type=float, default=None)
    ap.add_argument("--pairs", type=int, default=None, help="(default, short) window pairs")
    ap.add_argument("--short-gil-ms", type=float, default=1.0)
    ap.add_argument("--no-takeoff", action="store_true", help="stay on the ground (smoke runs: the loop runs the same)")
    ap.add_argument("--warmup-s", type=float, default=3.0, help="after takeoff, before the first window")
    ap.add_argument("--json-out", default=None)
    args = ap.parse_args(argv)
    window_s = args.window_s or (5.0 if args.quick else 12.0)
    pairs = args.pairs or (1 if args.quick else 3)
    warmup_s = args.warmup_s
    default_gil_s = sys.getswitchinterval()
    short_gil_s = args.short_gil_ms / 1000.0
    windows: list[tuple[str, float, float]] = []

    def controller(session: Any, emu: Any) -> None:
        from igate.perception.hands import HandDetector

        full = session.step.perception.hand_detector
        lite = HandDetector(max_num_hands=1, model_complexity=0)
        lite.detect(_warmup_frame())  # the first call of a graph costs ~300 ms
        t = time.monotonic() + warmup_s
        sleep_until(t, session._stop)
        try:
            for k in range(pairs):
                for label, interval, hands in (("gil_default", default_gil_s, full), ("gil_short", short_gil_s, full),
                                               ("hands_lite", default_gil_s, lite)):
                    sys.setswitchinterval(interval)
                    session.step.perception.hand_detector = hands
                    # 0.5 s settle after the switch so a window holds only its own condition
                    t0 = time.monotonic() + 0.5
                    t1 = t0 + window_s
                    sleep_until(t1, session._stop)
                    windows.append((label, t0, t1))
        finally:
            sys.setswitchinterval(default_gil_s)
            session.step.perception.hand_detector = full

    budget_s = warmup_s + pairs * 3 * (window_s + 0.5) + 20.0
    t_start = time.monotonic()
    run_dir, emu = run_session(scene={"kind": "faces", "n": 1, "hand": True, "hand_on_s": 2.0, "hand_period_s": 6.0},
                               controller=controller, max_duration_s=budget_s,
                               takeoff=not args.no_takeoff)
    wall_s = time.monotonic() - t_start
    run = load(run_dir)
    emu_frames = emu.frame_log()
    per_window = [{"label": lab, "t0": t0, "t1": t1, **window_figures(run, t0, t1, emu_frames=emu_frames)}
                  for lab, t0, t1 in windows]
    by_cond: dict[str, Any] = {}
    for label in ("gil_default", "gil_short", "hands_lite"):
        ws = [w for w in windows if w[0] == label]
        if not ws:
            continue
        # pooled figures over all windows of one condition (rows of each window only)
        pooled = _pooled(run, ws, emu_frames)
        pooled["targets"] = judge(pooled)
        pooled["gil_switch_interval_s"] = short_gil_s if label == "gil_short" else default_gil_s
        pooled["hand_model_complexity"] = 0 if label == "hands_lite" else 1
        by_cond[label] = pooled
    result = {
        "bench": "e2e",
        "what": "run_fly on the emulator (child process), 30 fps 960x720 H.264 over loopback UDP, "
                "hands every 2nd / faces every 4th consumed frame, dlib embedder process, gate, arbiter, RC 10 Hz; "
                "windows rotate: default GIL, short GIL, lite hand model",
        "quick": args.quick, "window_s": window_s, "pairs": pairs, "wall_s": round(wall_s, 1),
        "run_dir": str(run_dir), "summary": run.summary, "host": host_info(),
        "rc_sender": _manifest_rc_sender(run_dir),
        "targets": TARGETS, "conditions": by_cond, "windows": per_window,
    }
    write_json(args.json_out, result)
    for label, fig in by_cond.items():
        print(f"{label}: fps {fig['consumed_fps']}, c2c {fig['camera_to_command']}, age {fig['frame_age']}, "
              f"rc_jitter {fig['rc_jitter']}, targets {fig['targets']}")
    return 0


def _manifest_rc_sender(run_dir: Any) -> str | None:
    """Where the session's RC sender ran (``link.rc_sender`` in the run's manifest)."""
    import json
    from pathlib import Path

    try:
        return json.loads(Path(run_dir, "manifest.json").read_text())["config"]["link"]["rc_sender"]
    except (OSError, KeyError, ValueError):
        return None


def _warmup_frame() -> Any:
    import numpy as np

    from igate.perception.types import Frame

    return Frame(seq=-1, image_bgr=np.zeros((720, 960, 3), np.uint8), t_rx=0.0, t_decoded=0.0, decode_ms=0.0)


def _pooled(run: Any, windows: list[tuple[str, float, float]], emu_frames: list[dict[str, Any]]) -> dict[str, Any]:
    """Figures over the union of windows: concatenate each window's rows into one run view."""
    from copy import copy

    view = copy(run)
    keys = {"frames": "t_consume", "decisions": "t", "commands": "t_sent"}
    tables = dict(run.tables)
    for table, key in keys.items():
        tables[table] = [r for r in run.tables[table]
                         if r.get(key) is not None and any(t0 <= r[key] < t1 for _, t0, t1 in windows)]
    view.tables = tables
    lo = min(t0 for _, t0, _ in windows)
    hi = max(t1 for _, _, t1 in windows)
    fig = window_figures(view, lo, hi, emu_frames=[r for r in emu_frames if r.get("t_sent") is not None and any(
        t0 <= float(r["t_sent"]) < t1 for _, t0, t1 in windows)])
    # rates over the windows' own total duration, not the span they interleave across
    total = sum(t1 - t0 for _, t0, t1 in windows)
    span = hi - lo
    for k in ("consumed_fps", "gate_updates_per_s", "emulator_sent_fps"):
        if fig.get(k) is not None:
            fig[k] = round(fig[k] * span / total, 2)
    fig["window_s"] = round(total, 3)
    # decision gaps and RC intervals across window boundaries are not samples of either condition
    fig["decision_gap"] = _gap_stats(view.tables["decisions"], "t", windows)
    fig["backlog_slope_ms_per_s"] = max((window_figures(run, t0, t1)["backlog_slope_ms_per_s"] or 0.0)
                                        for _, t0, t1 in windows)
    return fig


def _gap_stats(rows: list[dict[str, Any]], key: str, windows: list[tuple[str, float, float]]) -> dict[str, Any]:
    import numpy as np

    from bench._common import stats_ms

    gaps: list[float] = []
    for _, t0, t1 in windows:
        ts = np.array(sorted(r[key] for r in rows if t0 <= r[key] < t1))
        if ts.size > 1:
            gaps += list(np.diff(ts) * 1e3)
    return stats_ms(gaps)


if __name__ == "__main__":
    raise SystemExit(main())
