"""Figures of a run directory over time windows, with the run log's own time definitions
(``igate.runlog.schema.TIME_DEFINITIONS``): nothing here re-times anything, it reads
the rows the session wrote.

Per window [t0, t1):
* frames (by t_consume, deduplicated by seq): consumed fps, dropped_before sum, frame age,
  backlog slope (least-squares slope of frame_age_ms over t_consume, ms per s: a growing
  backlog shows as a clearly positive slope) and first-half vs second-half median age;
* decisions with source=frame (by t): camera_to_command_ms; gaps between consecutive
  decisions of any source (the loop's on-time-ness: a 10 Hz loop never gaps > 100 ms);
* commands channel=rc (by t_sent): transmit_wait_ms, rc_jitter_ms (the schema's grid
  definition, t_0 = the run's first send) and |interval - 100 ms| between sends;
* stage costs conditioned on execution (rows where the stage ran): decode, hands, faces,
  rule/svm, embedding (the embedder process's own time for the applied job);
* the gate's update rate: frames on which a fresh similarity was applied, per second.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from bench._common import stats_ms


def _in(rows: list[dict[str, Any]], key: str, t0: float, t1: float) -> list[dict[str, Any]]:
    return [r for r in rows if r.get(key) is not None and t0 <= r[key] < t1]


def window_figures(run: Any, t0: float, t1: float, *, emu_frames: list[dict[str, Any]] | None = None,
                   period_s: float = 0.1) -> dict[str, Any]:
    dur = max(1e-9, t1 - t0)
    frames_all = _in(run.tables["frames"], "t_consume", t0, t1)
    seen: set[int] = set()
    frames = []
    for f in frames_all:
        if f["seq"] not in seen:
            seen.add(f["seq"])
            frames.append(f)
    dec = _in(run.tables["decisions"], "t", t0, t1)
    rc = [c for c in _in(run.tables["commands"], "t_sent", t0, t1) if c.get("channel") == "rc"]
    ages = [f["frame_age_ms"] for f in frames]
    tc = np.array([f["t_consume"] for f in frames])
    slope = None
    half = {}
    if len(frames) > 10:
        slope = float(np.polyfit(tc - tc[0], np.asarray(ages, float), 1)[0])
        mid = (t0 + t1) / 2
        half = {"first_half_median_ms": round(float(np.median([a for f, a in zip(frames, ages) if f["t_consume"] < mid])), 3),
                "second_half_median_ms": round(float(np.median([a for f, a in zip(frames, ages) if f["t_consume"] >= mid])), 3)}
    t_dec = np.array(sorted(d["t"] for d in dec))
    t_rc = np.array(sorted(c["t_sent"] for c in rc))
    intervals = np.diff(t_rc) * 1e3 if t_rc.size > 1 else np.array([])
    sim_rows = [f for f in frames if f.get("similarity") is not None]
    out: dict[str, Any] = {
        "window_s": round(dur, 3),
        "frames_consumed": len(frames),
        "consumed_fps": round(len(frames) / dur, 2),
        "dropped_frames": int(sum(f.get("dropped_before") or 0 for f in frames)),
        "frame_age": stats_ms(ages),
        "backlog_slope_ms_per_s": None if slope is None else round(slope, 4),
        **({"frame_age_halves": half} if half else {}),
        "camera_to_command": stats_ms(d["camera_to_command_ms"] for d in dec if d.get("source") == "frame"),
        "camera_to_command_by_stage": _c2c_by_stage(frames, dec),
        "decision_gap": stats_ms(np.diff(t_dec) * 1e3 if t_dec.size > 1 else []),
        "transmit_wait": stats_ms(c.get("transmit_wait_ms") for c in rc),
        "rc_jitter": stats_ms(c.get("rc_jitter_ms") for c in rc),
        "rc_interval_abs_error": stats_ms(np.abs(intervals - period_s * 1e3)),
        "rc_sends": len(rc),
        "rc_ttl_zeroed": sum(1 for c in rc if c.get("ttl_zeroed")),
        "stages": {
            "decode": stats_ms(f.get("decode_ms") for f in frames),
            "hands": stats_ms(f.get("hand_ms") for f in frames if f.get("hands_ran")),
            "faces": stats_ms(f.get("face_ms") for f in frames if f.get("faces_ran")),
            "rule": stats_ms(f.get("rule_ms") for f in frames if f.get("hands_ran")),
            "svm": stats_ms(f.get("svm_ms") for f in frames if f.get("hands_ran")),
            "embedding_job": stats_ms(f.get("embed_ms") for f in frames),
        },
        "hands_ran_frac": round(float(np.mean([bool(f.get("hands_ran")) for f in frames])), 3) if frames else None,
        "faces_ran_frac": round(float(np.mean([bool(f.get("faces_ran")) for f in frames])), 3) if frames else None,
        "n_faces_median": (float(np.median([f["n_faces"] for f in frames if f.get("faces_ran") and f.get("n_faces") is not None]))
                           if any(f.get("faces_ran") for f in frames) else None),
        "gate_updates_per_s": round(len(sim_rows) / dur, 2),
        "authorized_frac": round(float(np.mean([bool(f.get("authorized")) for f in frames])), 3) if frames else None,
        "modes": _counts(d.get("mode") for d in dec),
        "gestures": _counts(f.get("gesture") for f in frames if f.get("hands_ran")),
    }
    if emu_frames is not None:
        sent = [r for r in emu_frames if r.get("t_sent") is not None and t0 <= float(r["t_sent"]) < t1]
        out["emulator_sent_fps"] = round(len(sent) / dur, 2)
        out["emulator_encode_to_last_datagram"] = stats_ms(
            (float(r["t_sent"]) - float(r["t_encode_start"])) * 1e3 for r in sent if r.get("t_encode_start") is not None)
        out["frames_not_consumed"] = max(0, len(sent) - len(frames))
    return out


def _c2c_by_stage(frames: list[dict[str, Any]], dec: list[dict[str, Any]]) -> dict[str, Any]:
    """camera_to_command split by what ran on the frame: hands, faces, or neither."""
    kind = {f["seq"]: ("hands" if f.get("hands_ran") else "faces" if f.get("faces_ran") else "none") for f in frames}
    out: dict[str, list[float]] = {"hands": [], "faces": [], "none": []}
    for d in dec:
        if d.get("source") == "frame" and d.get("camera_to_command_ms") is not None and d.get("seq") in kind:
            out[kind[d["seq"]]].append(d["camera_to_command_ms"])
    return {k: stats_ms(v) for k, v in out.items()}


def _counts(values: Any) -> dict[str, int]:
    out: dict[str, int] = {}
    for v in values:
        if v is None:
            continue
        out[str(v)] = out.get(str(v), 0) + 1
    return out


def load(run_dir: str | Path) -> Any:
    from igate.runlog import load_run

    return load_run(run_dir)
