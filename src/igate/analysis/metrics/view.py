"""The run view: a loaded run plus the derived views every metric shares (see the package doc)."""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from igate.errors import UserError
from igate import vocab
from igate.runlog import Run

#: Mode names written by the arbiter: the one vocabulary (igate.vocab).
MODES = vocab.MODES
#: Gesture names a decision row may carry: the seven commands and "none" (igate.vocab).
GESTURES = vocab.GESTURES + (vocab.NONE,)

TIME_COLUMN: dict[str, str] = {
    "telemetry": "t_rx",
    "frames": "t_rx",
    "decisions": "t",
    "commands": "t_sent",
    "trials": "t_start",
    "narrator": "t_decision",
    "events": "t",
}

DEFAULT_TAKEOFF_DONE_HEIGHT_CM = 20.0
DEFAULT_FPS_WINDOW_S = 10.0


class MetricError(UserError):
    """An unknown metric, statistic, filter or parameter, or a figure that cannot be computed."""


# --------------------------------------------------------------------------- run view


@dataclass(frozen=True)
class Interval:
    start: float
    end: float

    def contains(self, t: float) -> bool:
        return self.start <= t <= self.end

    def covers(self, a: float, b: float) -> bool:
        return self.start <= a and b <= self.end


@dataclass(frozen=True)
class Episode:
    """One SEARCH episode (see the module doc)."""

    start: float
    end: float
    first_row: int  # index into RunView.decisions
    coverage_deg: float
    n_yaw_samples: int


@dataclass(frozen=True)
class TrialOutcome:
    trial_id: str
    kind: str
    cue: str
    t_start: float | None
    t_end: float | None
    expected_transition: str
    valid: bool
    exclusion: str  # "" when valid
    passed: bool | None  # None: no expected transition, or excluded
    transition_t: float | None  # time of the first matching transition in the window


def _num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


class RunView:
    """A loaded run plus the derived views every metric shares (computed once)."""

    def __init__(self, run: Run) -> None:
        self.run = run
        self.name = run.path.name
        cfg = run.manifest.get("config") or {}
        self.config: dict[str, Any] = cfg if isinstance(cfg, dict) else {}
        frames = run.tables.get("frames", [])
        seen: set[Any] = set()
        dedup: list[dict[str, Any]] = []
        for r in frames:
            key = r.get("seq")
            if key is not None and key in seen:
                continue
            seen.add(key)
            dedup.append(r)
        self.duplicate_frames = len(frames) - len(dedup)
        self.frames = dedup
        self.decisions = sorted(
            (r for r in run.tables.get("decisions", []) if _num(r.get("t"))), key=lambda r: r["t"]
        )
        self._dec_t = [r["t"] for r in self.decisions]
        self._dec_by_seq = {
            r["seq"]: r for r in self.decisions if r.get("source") == "frame" and r.get("seq") is not None
        }
        self.telemetry = sorted(
            (r for r in run.tables.get("telemetry", []) if _num(r.get("t_rx"))), key=lambda r: r["t_rx"]
        )
        self.airborne = self._airborne_intervals()
        self.episodes = self._search_episodes()
        self.trials = [self._trial_outcome(r) for r in run.tables.get("trials", [])]
        self._trial_by_row = {id(r): o for r, o in zip(run.tables.get("trials", []), self.trials)}

    # -- helpers
    def rows(self, table: str) -> list[dict[str, Any]]:
        if table == "frames":
            return self.frames
        return self.run.tables.get(table, [])

    def cfg(self, section: str, key: str, default: Any) -> Any:
        sec = self.config.get(section)
        if isinstance(sec, dict) and key in sec:
            return sec[key]
        return default

    def last_time(self) -> float:
        ts: list[float] = []
        for table, col in TIME_COLUMN.items():
            for r in self.run.tables.get(table, []):
                v = r.get(col)
                if _num(v):
                    ts.append(float(v))
        for r in self.run.tables.get("commands", []):
            if _num(r.get("t_reply")):
                ts.append(float(r["t_reply"]))
        return max(ts) if ts else 0.0

    def mode_at(self, t: float) -> str | None:
        i = bisect.bisect_right(self._dec_t, t) - 1
        return self.decisions[i].get("mode") if i >= 0 else None

    def mode_of(self, table: str, row: Mapping[str, Any]) -> str | None:
        if table == "decisions":
            return row.get("mode")
        if table == "frames":
            d = self._dec_by_seq.get(row.get("seq"))
            if d is not None:
                return d.get("mode")
            t = row.get("t_consume") if _num(row.get("t_consume")) else row.get("t_rx")
            return self.mode_at(t) if _num(t) else None
        t = row.get(TIME_COLUMN[table])
        return self.mode_at(t) if _num(t) else None

    def is_airborne(self, t: float) -> bool:
        return any(iv.contains(t) for iv in self.airborne)

    # -- derived views
    def _airborne_intervals(self) -> list[Interval]:
        sdk = sorted(
            (r for r in self.run.tables.get("commands", []) if r.get("channel") == "sdk" and _num(r.get("t_sent"))),
            key=lambda r: r["t_sent"],
        )
        out: list[Interval] = []
        start: float | None = None
        for r in sdk:
            word = (r.get("text") or "").strip().split(" ")[0]
            if word == "takeoff" and start is None and r.get("outcome") in ("ok", "decided_from_state"):
                start = float(r["t_reply"]) if _num(r.get("t_reply")) else float(r["t_sent"])
            elif word in ("land", "emergency") and start is not None:
                out.append(Interval(start, float(r["t_sent"])))
                start = None
        if start is not None:
            out.append(Interval(start, max(start, self.last_time())))
        return out

    def _search_episodes(self) -> list[Episode]:
        eps: list[Episode] = []
        i, n = 0, len(self.decisions)
        tel_t = [r["t_rx"] for r in self.telemetry]
        while i < n:
            if self.decisions[i].get("mode") != "SEARCH":
                i += 1
                continue
            j = i
            while j + 1 < n and self.decisions[j + 1].get("mode") == "SEARCH":
                j += 1
            start = self.decisions[i]["t"]
            end = self.decisions[j + 1]["t"] if j + 1 < n else self.decisions[j]["t"]
            lo = bisect.bisect_left(tel_t, start)
            hi = bisect.bisect_right(tel_t, end)
            yaw = [float(r["yaw_deg"]) for r in self.telemetry[lo:hi] if _num(r.get("yaw_deg"))]
            if len(yaw) >= 2:
                un = np.unwrap(np.asarray(yaw, dtype=float), period=360.0)
                cov = float(un.max() - un.min())
            else:
                cov = 0.0
            eps.append(Episode(start, end, i, cov, len(yaw)))
            i = j + 1
        return eps

    def _trial_outcome(self, r: Mapping[str, Any]) -> TrialOutcome:
        tid = str(r.get("trial_id") or "")
        kind = str(r.get("kind") or "")
        a, b = r.get("t_start"), r.get("t_end")
        expected = str(r.get("expected_transition") or "").strip()
        exclusion = ""
        if not (_num(a) and _num(b)) or b <= a:
            exclusion = f"bad window [{a}, {b}]"
        elif kind == "flight":
            if not any(iv.covers(a, b) for iv in self.airborne):
                exclusion = "not airborne for the whole window (command log)"
            else:
                h_min = float(self.cfg("link", "takeoff_done_height_cm", DEFAULT_TAKEOFF_DONE_HEIGHT_CM))
                hs = [t.get("height_cm") for t in self.telemetry if a <= t["t_rx"] <= b]
                if not hs:
                    exclusion = "no telemetry in the window"
                elif any(h is None or h < h_min for h in hs):
                    exclusion = f"telemetry height below {h_min:g} cm in the window"
        valid = exclusion == ""
        passed: bool | None = None
        when: float | None = None
        if valid and expected:
            src, _, dst = expected.partition("->")
            src, dst = src.strip(), dst.strip()
            for d in self.decisions:
                if a <= d["t"] <= b and (src in ("*", d.get("prev_mode"))) and (dst in ("*", d.get("mode"))):
                    if d.get("prev_mode") != d.get("mode"):
                        when = d["t"]
                        break
            passed = when is not None
        return TrialOutcome(tid, kind, str(r.get("cue") or ""), a, b, expected, valid, exclusion, passed, when)

    def trial_of_row(self, row: Mapping[str, Any]) -> TrialOutcome:
        return self._trial_by_row[id(row)]

    def trial_window(self, trial_id: str) -> tuple[float, float] | None:
        for o in self.trials:
            if o.trial_id == trial_id and _num(o.t_start) and _num(o.t_end):
                return float(o.t_start), float(o.t_end)
        return None
