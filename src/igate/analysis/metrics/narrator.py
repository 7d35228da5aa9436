"""Narrator metrics: model calls, deadline timeouts, guard rejections, latency."""

from __future__ import annotations

from typing import Any, Mapping


from igate.analysis.metrics.registry import Metric, _flag, register
from igate.analysis.metrics.view import RunView, _num


def _narrator_called(r: Mapping[str, Any]) -> bool:
    return (r.get("backend") or "template") != "template"


def _narrator_latency(view: RunView, rows: list[dict[str, Any]], params: Mapping[str, Any]) -> list[Any]:
    return [r["latency_ms"] for r in rows if _narrator_called(r) and _num(r.get("latency_ms"))]


for _m in (
    Metric("narrator_calls", "narrator", "", "narrator rows whose backend is a model",
           _flag(_narrator_called), "count"),
    Metric("narrator_timeouts", "narrator", "", "narrator rows cancelled by the deadline",
           _flag(lambda r: r.get("timed_out") is True), "count"),
    Metric("narrator_guard_rejections", "narrator", "", "narrator rows rejected by the fact guard",
           _flag(lambda r: r.get("guard_rejected") is True), "count"),
    Metric("narrator_latency_ms", "narrator", "ms", "generation latency of model calls", _narrator_latency, "mean"),
):
    register(_m)
