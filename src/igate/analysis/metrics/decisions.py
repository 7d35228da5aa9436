"""Decision metrics: modes, search coverage, failsafe, authorization, hand readings, trials, airborne time."""

from __future__ import annotations

from typing import Any, Mapping


from igate.analysis.metrics.registry import Metric, _column, register
from igate.analysis.metrics.view import RunView, _num


def _mode_share(view: RunView, rows: list[dict[str, Any]], params: Mapping[str, Any]) -> list[Any]:
    return [1 if r.get("mode") == params["mode"] else 0 for r in rows]


def _mode_entered(view: RunView, rows: list[dict[str, Any]], params: Mapping[str, Any]) -> list[Any]:
    return [r["t"] for r in rows if r.get("mode") != r.get("prev_mode")]


def _search_coverage(view: RunView, rows: list[dict[str, Any]], params: Mapping[str, Any]) -> list[Any]:
    chosen = {id(r) for r in rows}
    return [e.coverage_deg for e in view.episodes if id(view.decisions[e.first_row]) in chosen]


def _first_failsafe_t(view: RunView) -> float | None:
    for d in view.decisions:
        if d.get("mode") == "BATTERY_FAILSAFE":
            return float(d["t"])
    return None


def _takeoffs_after_failsafe(view: RunView, rows: list[dict[str, Any]], params: Mapping[str, Any]) -> list[Any]:
    tf = _first_failsafe_t(view)
    if tf is None:
        return []
    return [
        r["t_sent"] for r in rows
        if r.get("channel") == "sdk" and (r.get("text") or "").strip().split(" ")[0] == "takeoff"
        and _num(r.get("t_sent")) and r["t_sent"] > tf
    ]


def _nonzero_cmd(r: Mapping[str, Any]) -> bool:
    return any((r.get(c) or 0) != 0 for c in ("cmd_lr", "cmd_fb", "cmd_ud", "cmd_yaw"))


def _unauth_gesture(view: RunView, rows: list[dict[str, Any]], params: Mapping[str, Any]) -> list[Any]:
    return [r["t"] for r in rows if r.get("mode") == "GESTURE" and r.get("authorized") is not True and _nonzero_cmd(r)]


def _failsafe_decisions(view: RunView, rows: list[dict[str, Any]], params: Mapping[str, Any]) -> list[Any]:
    return [
        float(r["battery_pct"]) if _num(r.get("battery_pct")) else float("nan")
        for r in rows if r.get("mode") == "BATTERY_FAILSAFE"
    ]


def _authorized(view: RunView, rows: list[dict[str, Any]], params: Mapping[str, Any]) -> list[Any]:
    return [1 if r.get("authorized") is True else 0 for r in rows if r.get("authorized") is not None]


def _hand_readings(view: RunView, rows: list[dict[str, Any]], params: Mapping[str, Any]) -> list[Any]:
    return [1 for r in rows if r.get("hands_ran") is True and (r.get("n_hands") or 0) > 0]


def _hand_entries(r: Mapping[str, Any]) -> list[tuple[str, str]]:
    """(hand label, bound face track or '') per hand track of a schema-3 frames row."""
    labels = str(r.get("hand_gestures") or "")
    if not labels:
        return []
    faces = str(r.get("hand_face_tracks") or "").split(";")
    labs = labels.split(";")
    faces += [""] * (len(labs) - len(faces))
    return list(zip(labs, faces))


def _bystander_hand_readings(view: RunView, rows: list[dict[str, Any]], params: Mapping[str, Any]) -> list[Any]:
    """One sample per hand read as a vocabulary gesture that is not bound to the operator's track."""
    from igate.gesture.labels import GESTURES

    out = []
    for r in rows:
        op = r.get("operator_track")
        op_s = "" if op is None else str(int(op))
        out += [1 for lab, face in _hand_entries(r) if lab in GESTURES and (not op_s or face != op_s)]
    return out


def _hands_bound(view: RunView, rows: list[dict[str, Any]], params: Mapping[str, Any]) -> list[Any]:
    return [int(r["hands_bound"]) for r in rows if r.get("hands_bound") is not None]


def _hands_unbound(view: RunView, rows: list[dict[str, Any]], params: Mapping[str, Any]) -> list[Any]:
    return [int(r["hands_unbound"]) for r in rows if r.get("hands_unbound") is not None]


def _unbound_gesture_commands(view: RunView, rows: list[dict[str, Any]], params: Mapping[str, Any]) -> list[Any]:
    """Moving GESTURE decisions whose reading's hand was not bound to the operator's track.

    Runs of schema >= 3 only (before it, a decision has no provenance columns: presence)."""
    if int(view.run.manifest.get("schema_version") or 1) < 3:
        return []
    return [r["t"] for r in rows if r.get("mode") == "GESTURE" and r.get("hand_bound") is not True and _nonzero_cmd(r)]


def _trial_valid(view: RunView, rows: list[dict[str, Any]], params: Mapping[str, Any]) -> list[Any]:
    return [1 if view.trial_of_row(r).valid else 0 for r in rows]


def _trial_passed(view: RunView, rows: list[dict[str, Any]], params: Mapping[str, Any]) -> list[Any]:
    out = []
    for r in rows:
        o = view.trial_of_row(r)
        if o.passed is not None:
            out.append(1 if o.passed else 0)
    return out


def _airborne_s(view: RunView, rows: list[dict[str, Any]], params: Mapping[str, Any]) -> list[Any]:
    return [sum(iv.end - iv.start for iv in view.airborne)]


for _m in (
    Metric("similarity", "frames", "", "S_t on frames where a score was applied", _column("similarity"), "median"),
    Metric("authorized_share", "frames", "", "a_t per frame (1 authorized, 0 not)", _authorized, "share"),
    Metric("mode_share", "decisions", "", "decisions in params.mode (1) or another mode (0)",
           _mode_share, "share", params={"mode": None}),
    Metric("mode_entered", "decisions", "", "decisions that entered their mode (mode != prev_mode); time of each",
           _mode_entered, "count"),
    Metric("search_yaw_coverage_deg", "decisions", "deg", "unwrapped yaw span per SEARCH episode",
           _search_coverage, "median"),
    Metric("failsafe_decisions", "decisions", "%", "battery % of each BATTERY_FAILSAFE decision",
           _failsafe_decisions, "count"),
    Metric("takeoffs_after_failsafe", "commands", "", "takeoff SDK commands after the first failsafe decision",
           _takeoffs_after_failsafe, "count"),
    Metric("nonzero_gesture_commands_while_unauthorized", "decisions", "",
           "GESTURE decisions with a non-zero command while a_t is false", _unauth_gesture, "count"),
    Metric("hand_readings", "frames", "", "frames where Hands ran and found a hand", _hand_readings, "count"),
    # issue 16: command provenance (schema 3 columns; empty on older runs)
    Metric("bystander_hand_readings", "frames", "", "hands read as a vocabulary gesture not bound to the operator's face track",
           _bystander_hand_readings, "count"),
    Metric("hands_bound", "frames", "", "hands bound to some face track, per hand frame", _hands_bound, "sum"),
    Metric("hands_unbound", "frames", "", "hands bound to no face track, per hand frame", _hands_unbound, "sum"),
    Metric("commands_from_unbound_hands", "decisions", "",
           "GESTURE decisions with a non-zero command whose hand was not bound to the operator (must be 0)",
           _unbound_gesture_commands, "count"),
    Metric("trial_valid", "trials", "", "1 per valid trial, 0 per excluded one", _trial_valid, "sum"),
    Metric("trial_passed", "trials", "", "1 per valid trial whose expected transition appeared, 0 if not",
           _trial_passed, "sum"),
    Metric("airborne_s", "commands", "s", "airborne time from the command log, one sample per run",
           _airborne_s, "sum"),
):
    register(_m)
