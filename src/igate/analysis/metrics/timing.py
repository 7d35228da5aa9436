"""Timing and throughput metrics: latency definitions (runlog.schema), stage costs, fps, battery."""

from __future__ import annotations

import math
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from igate.analysis import stats as _stats
from igate.analysis.metrics.registry import Metric, _column, _count_per_run, _flag, _rc_column, register
from igate.analysis.metrics.view import DEFAULT_FPS_WINDOW_S, MetricError, RunView, _num


def _received_in(rows: Iterable[Mapping[str, Any]]) -> int:
    return sum(1 + int(r.get("dropped_before") or 0) for r in rows)


def _stream_fps(view: RunView, rows: list[dict[str, Any]], params: Mapping[str, Any]) -> list[Any]:
    fr = sorted((r for r in rows if _num(r.get("t_rx"))), key=lambda r: r["t_rx"])
    if len(fr) < 2 or fr[-1]["t_rx"] <= fr[0]["t_rx"]:
        return []
    return [_received_in(fr[1:]) / (fr[-1]["t_rx"] - fr[0]["t_rx"])]


def _consumed_fps(view: RunView, rows: list[dict[str, Any]], params: Mapping[str, Any]) -> list[Any]:
    fr = sorted((r for r in rows if _num(r.get("t_rx"))), key=lambda r: r["t_rx"])
    if len(fr) < 2 or fr[-1]["t_rx"] <= fr[0]["t_rx"]:
        return []
    return [(len(fr) - 1) / (fr[-1]["t_rx"] - fr[0]["t_rx"])]


def fps_battery_points(view: RunView, rows: list[dict[str, Any]], window_s: float) -> list[tuple[float, float]]:
    """(fps, mean battery %) per complete window of one run (see the module doc)."""
    fr = sorted((r for r in rows if _num(r.get("t_rx"))), key=lambda r: r["t_rx"])
    if not fr:
        return []
    t0, t_last = fr[0]["t_rx"], fr[-1]["t_rx"]
    pts: list[tuple[float, float]] = []
    k = 0
    while True:
        # Integer-scaled window edges: repeated float addition would drift off the data's grid.
        a, b = t0 + k * window_s, t0 + (k + 1) * window_s
        if b > t_last + 1e-9:
            break
        n = _received_in(r for r in fr if a - 1e-9 <= r["t_rx"] < b - 1e-9)
        bats = [t["battery_pct"] for t in view.telemetry if a - 1e-9 <= t["t_rx"] < b - 1e-9 and _num(t.get("battery_pct"))]
        if bats:
            pts.append((n / window_s, float(np.mean(bats))))
        k += 1
    return pts


def pearson_r(x: Sequence[float], y: Sequence[float]) -> float:
    """Pearson's r (igate.analysis.stats); :class:`MetricError` when undefined (n < 3 or a constant).

    Three points is the floor here although r is defined for two: with two points r is
    always +-1 and would be reported as a perfect correlation.
    """
    if len(x) != len(y) or len(x) < 3:
        raise MetricError(f"Pearson r needs at least 3 paired points; got {len(x)}")
    r = _stats.pearson_r(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
    if not math.isfinite(r):
        raise MetricError("Pearson r is undefined when one variable is constant")
    return float(r)


def _fps_battery_values(view: RunView, rows: list[dict[str, Any]], params: Mapping[str, Any]) -> list[Any]:
    return fps_battery_points(view, rows, float(params["window_s"]))


def _fps_battery_combine(points: list[Any]) -> list[float]:
    return [pearson_r([p[0] for p in points], [p[1] for p in points])]


def _battery_drop(view: RunView, rows: list[dict[str, Any]], params: Mapping[str, Any]) -> list[Any]:
    b = [r["battery_pct"] for r in rows if _num(r.get("battery_pct"))]
    return [b[0] - b[-1]] if b else []


for _m in (
    Metric("camera_to_command_ms", "decisions", "ms", "t_setpoint - t_rx of frame decisions",
           _column("camera_to_command_ms"), "median"),
    Metric("frame_age_ms", "frames", "ms", "t_consume - t_rx per consumed frame", _column("frame_age_ms"), "median"),
    Metric("transmit_wait_ms", "commands", "ms", "t_sent - t_setpoint per RC transmission",
           _rc_column("transmit_wait_ms"), "median"),
    Metric("rc_jitter_ms", "commands", "ms", "|t_sent - (t_0 + i * period)| per RC transmission",
           _rc_column("rc_jitter_ms"), "median"),
    Metric("decode_ms", "frames", "ms", "decoder cost per consumed frame", _column("decode_ms"), "median"),
    Metric("hand_ms", "frames", "ms", "MediaPipe Hands cost, frames where it ran",
           _column("hand_ms", require="hands_ran"), "median"),
    Metric("face_ms", "frames", "ms", "face detection cost, frames where it ran",
           _column("face_ms", require="faces_ran"), "median"),
    Metric("rule_ms", "frames", "ms", "rule classifier cost where it ran", _column("rule_ms"), "mean"),
    Metric("svm_ms", "frames", "ms", "SVM classifier cost where it ran", _column("svm_ms"), "mean"),
    Metric("embed_ms", "frames", "ms", "embedder cost of each applied score", _column("embed_ms"), "median"),
    Metric("detection_age_ms", "frames", "ms", "age of the detection whose score was applied",
           _column("detection_age_ms"), "median"),
    Metric("frames_consumed", "frames", "frames", "one sample per deduplicated consumed frame",
           _flag(lambda r: True), "count"),
    Metric("stream_fps", "frames", "1/s", "received frames per second, one sample per run", _stream_fps, "median"),
    Metric("consumed_fps", "frames", "1/s", "consumed frames per second, one sample per run", _consumed_fps, "median"),
    Metric("video_reconnects", "events", "", "video_reconnect events, one sample per run",
           _count_per_run(lambda r: r.get("kind") == "video_reconnect"), "sum"),
    Metric("fps_battery_r", "frames", "", "pooled Pearson r of windowed fps with battery %",
           _fps_battery_values, "value", params={"window_s": DEFAULT_FPS_WINDOW_S}, combine=_fps_battery_combine),
    Metric("battery_pct", "telemetry", "%", "battery per telemetry sample", _column("battery_pct"), "min"),
    Metric("battery_drop_pct", "telemetry", "%", "first minus last battery sample, one per run", _battery_drop, "mean"),
):
    register(_m)
