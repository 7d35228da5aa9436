"""Scaling with the number of faces in view: 0 (baseline), 1, 2, 4, 8 (not a test).

One ``run_fly`` session on the emulator (child process), **without takeoff** (the
aircraft stays on the ground so the layout stays exactly in view: in flight, face
following moves the camera and pushes edge faces out of the 39 deg field; the host
pipeline, the gate and the 10 Hz RC loop run the same either way); the scene is
switched to nobody (the baseline: the same perception schedule, no embedding job),
then the operator plus 0, 1, 3, 7 bystanders (``bench/_scenes.py``: crops of the
registry's public-domain portraits at life size; MediaPipe finds exactly n faces on
each layout).  Per face count, from the run directory: host cost per consumed frame
(decode + hands + faces + classifier, as logged), camera-to-command, consumed fps, the
gate's update rate (frames on which a fresh similarity was applied, per second), the
embedder's job time, and whether the 10 Hz loop stays on time: the RC sends on their
grid (p99 |interval - 100 ms| <= 10 ms) and at most 1 % of them carrying a setpoint
older than one period (a period without a decision of its own); the largest gap
between arbiter decisions is reported beside it, and the baseline row shows what the
host does to that figure with no face and no embedding at all.

The embedding policy under test (``igate.identity.worker``, as configured): with dlib's
onnx backend up to 8 of the largest fresh faces per job in one batched onnxruntime call
(1 thread), one job in flight, a depth-1 pending slot (latest wins); with the dlib-bin
backend (``--set identity.dlib.backend=dlib``) 2 faces per job.  Per face count the
table also gives **fresh scores per second per face**: the embeds rows applied in the
window whose detection was at most ``identity.max_crop_age_s`` old when applied, grouped
by face (box centres within 0.06 of each other), per second; faces never scored count 0.

    python -m bench.scaling [--quick] [--json-out PATH]
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any

import numpy as np

from bench._common import host_info, run_session, sleep_until, stats_ms, write_json
from bench._runstats import load, window_figures

#: 0 = nobody in view: the baseline of the host's own timing noise (no face -> no embedding job)
FACE_COUNTS = (0, 1, 2, 4, 8)
#: The 10 Hz loop's period; a send whose setpoint is older than this missed its period.
PERIOD_MS = 100.0
#: On time: at most 1 % of RC periods without a decision of their own (see rc_periods_missed).
MAX_MISSED_FRAC = 0.01


def rc_periods_missed(run: Any, t0: float, t1: float) -> dict[str, Any]:
    """RC sends in [t0, t1) whose setpoint was computed more than one period before the send.

    That is the 10 Hz loop's own deadline: each 100 ms period should carry a decision
    made during it.  (The sends themselves are paced by the RC sender process; their
    grid timing is ``rc_interval_abs_error``.)
    """
    waits = [r["transmit_wait_ms"] for r in run.tables["commands"]
             if r.get("channel") == "rc" and r.get("t_sent") is not None and t0 <= r["t_sent"] < t1
             and r.get("transmit_wait_ms") is not None]
    missed = sum(1 for w in waits if w > PERIOD_MS)
    return {"sends": len(waits), "missed": missed, "missed_frac": round(missed / len(waits), 4) if waits else None}


def fresh_scores_per_face(run: Any, t0: float, t1: float, n_faces: int, *, max_age_s: float,
                          radius: float = 0.06) -> dict[str, Any]:
    """Fresh scores per second for each of the ``n_faces`` faces (0 for a face never scored)."""
    rows = [r for r in run.tables.get("embeds", []) if r.get("t_apply") is not None and t0 <= r["t_apply"] < t1
            and r.get("det_t_rx") is not None and r["t_apply"] - r["det_t_rx"] <= max_age_s]
    centres: list[list[float]] = []  # [cx, cy, count]
    for r in rows:
        for c in centres:
            if abs(c[0] - r["det_cx"]) <= radius and abs(c[1] - r["det_cy"]) <= radius:
                c[2] += 1
                break
        else:
            centres.append([r["det_cx"], r["det_cy"], 1])
    dur = max(1e-9, t1 - t0)
    rates = sorted((c[2] / dur for c in centres), reverse=True)[: max(n_faces, 0)]
    rates += [0.0] * (n_faces - len(rates))
    return {"per_face_per_s": [round(x, 2) for x in rates],
            "min_per_s": round(min(rates), 2) if rates else None,
            "median_per_s": round(float(np.median(rates)), 2) if rates else None,
            "fresh_rows": len(rows)}


def cost_per_frame_ms(run: Any, t0: float, t1: float) -> dict[str, Any]:
    """Mean and median host cost of one consumed frame (stages that did not run cost 0)."""
    rows = [f for f in run.tables["frames"] if t0 <= f["t_consume"] < t1]
    costs = [sum((f.get(k) or 0.0) for k in ("decode_ms", "hand_ms", "face_ms", "rule_ms", "svm_ms")) for f in rows]
    s = stats_ms(costs)
    return {"mean_ms": round(float(np.mean(costs)), 3) if costs else None, **s}


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    ap = argparse.ArgumentParser(prog="python -m bench.scaling")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--window-s", type=float, default=None)
    ap.add_argument("--json-out", default=None)
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                    help="configuration override for the session (e.g. identity.dlib.backend=dlib)")
    ap.add_argument("--min-fresh-per-s", type=float, default=3.0, help="target: fresh scores per second per face")
    args = ap.parse_args(argv)
    window_s = args.window_s or (4.0 if args.quick else 12.0)
    settle_s = 1.5  # after a scene switch: the detector and the gate see the new scene
    windows: list[tuple[int, float, float]] = []

    def controller(session: Any, emu: Any) -> None:
        sleep_until(time.monotonic() + 2.0, session._stop)
        for n in FACE_COUNTS:
            emu.send(f"faces {n}")
            t0 = time.monotonic() + settle_s
            t1 = t0 + window_s
            sleep_until(t1, session._stop)
            windows.append((n, t0, t1))

    budget_s = 2.0 + len(FACE_COUNTS) * (window_s + settle_s) + 20.0
    t_start = time.monotonic()
    from igate.config import parse_override

    overrides: dict[str, Any] = {}
    for text in args.overrides:
        keys, value = parse_override(text)
        node = overrides
        for k in keys[:-1]:
            node = node.setdefault(k, {})
        node[keys[-1]] = value
    run_dir, emu = run_session(scene={"kind": "faces", "n": 1}, controller=controller, max_duration_s=budget_s,
                               takeoff=False, cfg_overrides=overrides)
    wall_s = time.monotonic() - t_start
    run = load(run_dir)
    emu_frames = emu.frame_log()
    max_age_s = float(run.manifest["config"]["identity"]["max_crop_age_s"])
    per_n = []
    for n, t0, t1 in windows:
        fig = window_figures(run, t0, t1, emu_frames=emu_frames)
        per_n.append({
            "faces_in_view": n,
            "faces_detected_median": fig["n_faces_median"],
            "cost_per_frame": cost_per_frame_ms(run, t0, t1),
            "camera_to_command": fig["camera_to_command"],
            "consumed_fps": fig["consumed_fps"],
            "dropped_frames": fig["dropped_frames"],
            "frame_age": fig["frame_age"],
            "faces_stage": fig["stages"]["faces"],
            "embedding_job": fig["stages"]["embedding_job"],
            "gate_updates_per_s": fig["gate_updates_per_s"],
            "fresh_scores": (fresh := fresh_scores_per_face(run, t0, t1, n, max_age_s=max_age_s)),
            "fresh_target_met": bool(n == 0 or (fresh["min_per_s"] or 0.0) >= args.min_fresh_per_s),
            "authorized_frac": fig["authorized_frac"],
            "rc_jitter": fig["rc_jitter"],
            "rc_interval_abs_error": fig["rc_interval_abs_error"],
            "decision_gap": fig["decision_gap"],
            "rc_periods": (periods := rc_periods_missed(run, t0, t1)),
            "modes": fig["modes"],
            "loop_on_time": bool(periods["sends"] and periods["missed_frac"] <= MAX_MISSED_FRAC
                                 and fig["rc_interval_abs_error"].get("p99_ms", 1e9) <= 10.0),
            "no_period_missed": bool(periods["sends"] and periods["missed"] == 0),
        })
    result = {
        "bench": "scaling", "quick": args.quick, "window_s": window_s, "wall_s": round(wall_s, 1),
        "run_dir": str(run_dir), "summary": run.summary, "host": host_info(),
        "embedder": run.manifest.get("embedder"), "overrides": args.overrides,
        "loop_on_time_definition": "at most 1 % of RC sends carry a setpoint older than one 100 ms period "
                                   "and p99 |RC interval - 100 ms| <= 10 ms; no_period_missed: not a single one",
        "faces": per_n,
    }
    write_json(args.json_out, result)
    for r in per_n:
        print(f"n={r['faces_in_view']} (detected {r['faces_detected_median']}): cost/frame mean "
              f"{r['cost_per_frame']['mean_ms']} ms, c2c median {r['camera_to_command'].get('median_ms')} ms, "
              f"fps {r['consumed_fps']}, gate {r['gate_updates_per_s']}/s, embed job median "
              f"{r['embedding_job'].get('median_ms')} ms, max decision gap {r['decision_gap'].get('max_ms')} ms, "
              f"RC periods missed {r['rc_periods']['missed']}/{r['rc_periods']['sends']}, "
              f"on time {r['loop_on_time']}, fresh scores/s per face min {r['fresh_scores']['min_per_s']} "
              f"median {r['fresh_scores']['median_per_s']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
