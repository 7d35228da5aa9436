"""Ground-truth metrics from the emulator's own logs (<run>/emulator/*.jsonl): what reached the wire
and where the aircraft really went; the demo and the fault suite are judged on them."""

from __future__ import annotations

import bisect
import math
from typing import Any, Mapping


from igate.analysis.metrics.registry import Metric, _is_rc, register
from igate.analysis.metrics.view import MetricError, RunView, _num
from igate.analysis.metrics.decisions import _first_failsafe_t, _nonzero_cmd


# -- the emulator's own logs (``<run>/emulator/*.jsonl``, written by ``igate demo``
#    and the fault suite): the wire and the true pose, judged independently of the
#    stack's own tables.


class EmulatorLogMissing(MetricError):
    pass


def emulator_rows(view: RunView, stream: str) -> list[dict[str, Any]]:
    """Rows of the emulator's JSONL log ``stream`` for this run (cached on the view)."""
    import json

    cache = view.__dict__.setdefault("_emulator_cache", {})
    if stream in cache:
        return cache[stream]
    path = view.run.path / "emulator" / f"{stream}.jsonl"
    if not path.exists():
        raise EmulatorLogMissing(
            f"{path}: missing; emulator-log metrics need the emulator's own log in <run>/emulator/"
        )
    rows = []
    with open(path, encoding="utf-8") as fh:
        for lineno, line in enumerate(fh, start=1):
            if not line.strip():
                continue
            try:
                rows.append(json.loads(line))
            except ValueError:
                raise MetricError(f"{path}: line {lineno} is not JSON") from None
    cache[stream] = rows
    return rows


def _decision_at_setpoint(view: RunView, t_setpoint: float) -> dict[str, Any] | None:
    i = bisect.bisect_right(view._dec_t, t_setpoint + 1e-9) - 1
    return view.decisions[i] if i >= 0 else None


def _wire_unauth_gesture(view: RunView, rows: list[dict[str, Any]], params: Mapping[str, Any]) -> list[Any]:
    """Non-zero rc datagrams the emulator received whose setpoint came from a GESTURE
    decision with a_t false.  Each wire datagram is matched to the host's RC
    transmission just before it (same clock), then to the decision that computed
    that transmission's setpoint (decisions.t == commands.t_setpoint)."""
    wire = [w for w in emulator_rows(view, "rc") if any(w.get(k) for k in ("a", "b", "c", "d"))]
    sends = [r for r in view.rows("commands") if _is_rc(r) and _num(r.get("t_sent"))]
    sends.sort(key=lambda r: r["t_sent"])
    ts = [r["t_sent"] for r in sends]
    chosen = {id(r) for r in rows}
    out = []
    for w in wire:
        t = float(w["t"])
        j = bisect.bisect_right(ts, t + 1e-6) - 1
        if j < 0:
            continue
        send = sends[j]
        if chosen and id(send) not in chosen:
            continue
        tsp = send.get("t_setpoint")
        d = _decision_at_setpoint(view, float(tsp)) if _num(tsp) else None
        if d is not None and d.get("mode") == "GESTURE" and d.get("authorized") is not True:
            out.append(t)
    return out


def _wire_nonzero_rc(view: RunView, rows: list[dict[str, Any]], params: Mapping[str, Any]) -> list[Any]:
    """Non-zero rc datagrams on the wire (emulator log), filtered by the host's RC rows' window."""
    win = None
    if rows:
        ts = [r["t_sent"] for r in rows if _num(r.get("t_sent"))]
        win = (min(ts), max(ts) + 0.2) if ts else None
    return [float(w["t"]) for w in emulator_rows(view, "rc")
            if any(w.get(k) for k in ("a", "b", "c", "d")) and (win is None or win[0] <= w["t"] <= win[1])]


def _gesture_displacement(view: RunView, rows: list[dict[str, Any]], params: Mapping[str, Any]) -> list[Any]:
    """Per GESTURE episode with a non-zero command that was transmitted: the aircraft's true displacement
    (emulator pose) along the commanded direction, in the body frame at the
    episode's start, from the episode's first decision to 0.5 s after its last
    (the velocity time constant).  Positive = toward where the finger pointed."""
    poses = emulator_rows(view, "pose")
    if not poses:
        return []
    pt = [float(p["t"]) for p in poses]
    chosen = {id(r) for r in rows}

    def pose_at(t: float) -> dict[str, Any]:
        i = max(0, min(len(poses) - 1, bisect.bisect_left(pt, t)))
        return poses[i]

    episodes: list[list[dict[str, Any]]] = []
    cur: list[dict[str, Any]] = []
    for d in view.decisions:
        if d.get("mode") == "GESTURE" and _nonzero_cmd(d) and (not cur or cur[-1].get("gesture") == d.get("gesture")):
            cur.append(d)
        else:
            if cur:
                episodes.append(cur)
            cur = [d] if (d.get("mode") == "GESTURE" and _nonzero_cmd(d)) else []
    if cur:
        episodes.append(cur)
    # Only episodes that reached the wire: at least one RC transmission carries a setpoint
    # computed by one of the episode's decisions (commands.t_setpoint == decisions.t, the
    # join _wire_unauth_gesture uses).  A 20 ms transient read (2 decisions between two
    # 100 ms sends) never moved the aircraft and is not an episode.
    sent = sorted(float(r["t_setpoint"]) for r in view.rows("commands")
                  if _is_rc(r) and _num(r.get("t_sent")) and _num(r.get("t_setpoint")))

    def transmitted(ep: list[dict[str, Any]]) -> bool:
        for d in ep:
            i = bisect.bisect_left(sent, float(d["t"]) - 1e-9)
            if i < len(sent) and sent[i] <= float(d["t"]) + 1e-9:
                return True
        return False

    want = params.get("gesture")
    out = []
    for ep in episodes:
        if chosen and id(ep[0]) not in chosen:
            continue
        if not transmitted(ep):
            continue
        g = ep[0].get("gesture")
        if want not in (None, "any") and g != want:
            continue
        a, b = pose_at(float(ep[0]["t"])), pose_at(float(ep[-1]["t"]) + 0.5)
        psi = math.radians(float(a["yaw_deg"]))
        fwd = (math.sin(psi), math.cos(psi))
        right = (math.cos(psi), -math.sin(psi))
        dx, dy, dz = b["x_m"] - a["x_m"], b["y_m"] - a["y_m"], b["z_m"] - a["z_m"]
        along = {
            "LEFT": -(dx * right[0] + dy * right[1]), "RIGHT": dx * right[0] + dy * right[1],
            "UP": dz, "DOWN": -dz,
            "FORWARD": dx * fwd[0] + dy * fwd[1], "BACK": -(dx * fwd[0] + dy * fwd[1]),
        }.get(str(g))
        if along is not None:
            out.append(along)
    return out


def _height_after_failsafe(view: RunView, rows: list[dict[str, Any]], params: Mapping[str, Any]) -> list[Any]:
    """True height (m, emulator pose) from ``settle_s`` after the first failsafe decision to the end."""
    tf = _first_failsafe_t(view)
    if tf is None:
        return []
    settle = float(params.get("settle_s", 4.0))
    return [float(p["z_m"]) for p in emulator_rows(view, "pose") if float(p["t"]) >= tf + settle]


def _follow_area_ratio(view: RunView, rows: list[dict[str, Any]], params: Mapping[str, Any]) -> list[Any]:
    """face_area_frac / follow_target_area_frac on frames where faces ran and found a face."""
    target = float(view.cfg("control", "follow_target_area_frac", 0.075))
    return [r["face_area_frac"] / target for r in rows
            if r.get("faces_ran") is True and _num(r.get("face_area_frac"))]


for _m in (
    Metric("wire_nonzero_gesture_while_unauthorized", "commands", "",
           "non-zero rc on the wire (emulator log) whose setpoint came from a GESTURE decision with a_t false",
           _wire_unauth_gesture, "count"),
    Metric("wire_nonzero_rc", "commands", "", "non-zero rc datagrams the emulator received in the window",
           _wire_nonzero_rc, "count"),
    Metric("gesture_displacement_m", "decisions", "m",
           "per GESTURE episode: true displacement toward where the finger pointed (emulator pose)",
           _gesture_displacement, "min", params={"gesture": "any"}),
    Metric("height_after_failsafe_m", "decisions", "m",
           "true height (emulator pose) from settle_s after the first failsafe decision",
           _height_after_failsafe, "max", params={"settle_s": 4.0}),
    Metric("follow_area_ratio", "frames", "", "largest face box area / rho* on frames with a face",
           _follow_area_ratio, "median"),
):
    register(_m)

#: Metrics added for the demo and the fault suite (emulator logs, follow standoff);
#: pinned by tests/analysis/test_demo_metrics.py rather than the golden runs.
DEMO_METRICS = frozenset({
    "wire_nonzero_gesture_while_unauthorized", "wire_nonzero_rc", "gesture_displacement_m",
    "height_after_failsafe_m", "follow_area_ratio",
    # issue 16 (command provenance, schema-3 columns the synthetic golden runs do not have)
    "bystander_hand_readings", "hands_bound", "hands_unbound", "commands_from_unbound_hands",
})
