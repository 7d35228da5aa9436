"""The fixed metric registry: every figure IGate reports or audits, defined once.

A *metric* maps a run (one :class:`RunView`) and a :class:`Filter` to a list of
numeric samples; a *statistic* reduces the samples pooled over all given runs to
one figure.  Claims files (``igate audit``) and the report both go through
:func:`figure`, so a number in the report and the same number in a claim cannot be
computed two ways.  Claims name metrics, filters and statistics from the tables
below; they never carry code.

Definitions (documented contract; the tests pin them with hand-computed numbers):

- **Frames** are deduplicated by ``seq`` (first occurrence kept) before anything
  else; duplicates are counted in :attr:`RunView.duplicate_frames`.
- **Throttled stages** contribute a sample only where they ran: ``hand_ms`` on
  frames with ``hands_ran``; ``face_ms`` with ``faces_ran``; ``rule_ms``/``svm_ms``/
  ``embed_ms``/``similarity`` where the cell is filled.
- **Percentiles** are linear interpolation between order statistics (numpy's
  default): ``p95`` of n sorted samples is at fractional index ``0.95 * (n - 1)``.
- **Time column** of each table (used by ``window``, ``trial``, ``airborne``,
  ``mode``): telemetry/frames ``t_rx``, decisions ``t``, commands ``t_sent``,
  trials ``t_start``, narrator ``t_decision``, events ``t``.
- **Mode in force** for a row: decisions use their own ``mode``; a frame uses the
  decision made from it (same ``seq``, ``source == frame``) if there is one, else
  the latest decision at or before its ``t_consume``; other tables the latest
  decision at or before their time column.
- **Airborne intervals** come from the command log: a ``takeoff`` SDK command whose
  outcome is ``ok`` or ``decided_from_state`` starts one at ``t_reply`` (``t_sent``
  if no reply time); the next ``land`` or ``emergency`` SDK command ends it at
  ``t_sent`` whatever its outcome (conservative: a failed land does not extend the
  proven airborne time); an unclosed interval ends at the last time in the run.
- **Trial validity**: a ``flight`` trial is valid iff ``t_end > t_start``, the
  window lies inside one airborne interval, and the telemetry has at least one
  sample in the window with every such sample at ``height_cm >=
  link.takeoff_done_height_cm`` (manifest config; 20 cm by default).  Other kinds
  need only a well-formed window.  An invalid trial is *excluded* with a reason.
- **Trial pass**: a valid trial with an expected transition ``A->B`` passes iff a
  decision with ``prev_mode == A`` and ``mode == B`` has ``t`` in
  ``[t_start, t_end]`` (``*`` matches any mode); trials without an expected
  transition (cued holds) and invalid trials give no pass/fail sample.
- **Stream fps** (per run): over deduplicated frames sorted by ``t_rx``, frames
  received in ``(t_first, t_last]`` = Σ ``1 + dropped_before`` over every frame
  after the first, divided by ``t_last - t_first``.  A frame overwritten in the
  buffer was still received.
- **fps–battery correlation** (pooled over runs): each run is cut into windows of
  ``window_s`` (default 10 s) from its first frame; every *complete* window with
  at least one telemetry sample gives one point (frames received in the window /
  ``window_s``, counting ``1 + dropped_before`` per frame with ``t_rx`` in
  ``[a, b)``; mean ``battery_pct`` of telemetry in ``[a, b)``).  The figure is the
  Pearson r over all points of all runs.
- **Search coverage** (per SEARCH episode): an episode is a maximal run of
  consecutive decisions in SEARCH, from its first decision's ``t`` to the ``t`` of
  the first later non-SEARCH decision (or its own last decision); the telemetry
  yaw (signed, -180..180) with ``t_rx`` in that span is unwrapped and the
  coverage is ``max - min`` of the unwrapped yaw (0 with fewer than 2 samples).
  Filters select episodes by their first decision.

Extending: add a :class:`Metric` to :data:`METRICS` (see :func:`register`); the
demo's emulator-log metric will be one more entry.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np

from igate.analysis import stats as _stats
from igate.errors import UserError
from igate.runlog import Run, TABLES

#: Mode names written by the arbiter (fixed).
MODES = ("BATTERY_FAILSAFE", "LINK_LOST", "VIDEO_STALE", "GESTURE", "FACE_FOLLOW", "SEARCH", "HOVER")
#: Gesture names (fixed).
GESTURES = ("CENTER", "LEFT", "RIGHT", "UP", "DOWN", "FORWARD", "BACK", "none")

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


# --------------------------------------------------------------------------- filters

FILTER_KEYS = ("where", "window", "trial", "mode", "gesture", "airborne", "run")


@dataclass(frozen=True)
class Filter:
    """Row selection shared by every metric (all given conditions must hold).

    ``where``: {column: value or [values]} equality on the metric's table;
    ``window``: (t0, t1) inclusive on the table's time column; ``trial``: that
    trial's window (and, for trial metrics, only that trial); ``mode``: the mode
    in force (one name or a list); ``gesture``: the row's ``gesture`` column;
    ``airborne``: inside (True) or outside (False) the airborne intervals;
    ``run``: only the run whose directory name is this.
    """

    where: Mapping[str, Any] = field(default_factory=dict)
    window: tuple[float, float] | None = None
    trial: str | None = None
    mode: tuple[str, ...] | None = None
    gesture: tuple[str, ...] | None = None
    airborne: bool | None = None
    run: str | None = None

    @classmethod
    def parse(cls, data: Any, *, where_table: str | None = None, context: str = "filter") -> "Filter":
        """Validate a filter mapping (from YAML); errors name the key and what is allowed."""
        if data is None:
            return cls()
        if not isinstance(data, Mapping):
            raise MetricError(f"{context}: expected a mapping with keys among {', '.join(FILTER_KEYS)}; got {data!r}")
        unknown = [k for k in data if k not in FILTER_KEYS]
        if unknown:
            raise MetricError(f"{context}: unknown filter {unknown[0]!r}; known filters: {', '.join(FILTER_KEYS)}")
        where = data.get("where") or {}
        if not isinstance(where, Mapping):
            raise MetricError(f"{context}.where: expected a mapping column -> value; got {where!r}")
        if where_table is not None:
            cols = [c.name for c in TABLES[where_table]]
            for col in where:
                if col not in cols:
                    raise MetricError(
                        f"{context}.where: unknown column {col!r} of table {where_table!r}; columns: {', '.join(cols)}"
                    )
        window = data.get("window")
        if window is not None:
            if (
                not isinstance(window, Sequence) or isinstance(window, str) or len(window) != 2
                or not all(_num(x) for x in window) or window[0] > window[1]
            ):
                raise MetricError(f"{context}.window: expected [t0_s, t1_s] with t0 <= t1; got {window!r}")
            window = (float(window[0]), float(window[1]))
        mode = _names(data.get("mode"), MODES, f"{context}.mode")
        gesture = _names(data.get("gesture"), GESTURES, f"{context}.gesture")
        airborne = data.get("airborne")
        if airborne is not None and not isinstance(airborne, bool):
            raise MetricError(f"{context}.airborne: expected true or false; got {airborne!r}")
        trial = data.get("trial")
        if trial is not None:
            trial = str(trial)
        run = data.get("run")
        if run is not None:
            run = str(run)
        return cls(dict(where), window, trial, mode, gesture, airborne, run)

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        if self.where:
            out["where"] = dict(self.where)
        for k in ("window", "trial", "mode", "gesture", "airborne", "run"):
            v = getattr(self, k)
            if v is not None:
                out[k] = list(v) if isinstance(v, tuple) else v
        return out

    def select(self, view: RunView, table: str) -> list[dict[str, Any]]:
        if self.run is not None and self.run != view.name:
            return []
        rows = view.rows(table)
        tcol = TIME_COLUMN[table]
        win = self.window
        if self.trial is not None:
            tw = view.trial_window(self.trial)
            if tw is None:
                return []
            if table != "trials":
                win = tw if win is None else (max(win[0], tw[0]), min(win[1], tw[1]))
        out = []
        for r in rows:
            if any(not _match(r.get(c), v) for c, v in self.where.items()):
                continue
            if self.trial is not None and table == "trials" and r.get("trial_id") != self.trial:
                continue
            t = r.get(tcol)
            if win is not None and not (_num(t) and win[0] <= t <= win[1]):
                continue
            if self.airborne is not None and (not _num(t) or view.is_airborne(t) != self.airborne):
                continue
            if self.gesture is not None and r.get("gesture") not in self.gesture:
                continue
            if self.mode is not None and view.mode_of(table, r) not in self.mode:
                continue
            out.append(r)
        return out


def _names(v: Any, allowed: Sequence[str], ctx: str) -> tuple[str, ...] | None:
    if v is None:
        return None
    vals = [v] if isinstance(v, str) else v
    if not isinstance(vals, Sequence) or not vals:
        raise MetricError(f"{ctx}: expected a name or a list of names among {', '.join(allowed)}; got {v!r}")
    for x in vals:
        if x not in allowed:
            raise MetricError(f"{ctx}: unknown name {x!r}; expected one of {', '.join(allowed)}")
    return tuple(vals)


def _match(cell: Any, want: Any) -> bool:
    if isinstance(want, (list, tuple)):
        return any(_match(cell, w) for w in want)
    if isinstance(cell, bool) or isinstance(want, bool):
        return cell is want
    if _num(cell) and _num(want):
        return float(cell) == float(want)
    if want is None:
        return cell is None
    return cell is not None and str(cell) == str(want)


# --------------------------------------------------------------------------- statistics


def _percentile(q: float) -> Callable[[Sequence[float]], float]:
    def f(values: Sequence[float]) -> float:
        return float(np.percentile(np.asarray(values, dtype=float), q))

    f.__doc__ = f"{q:g}th percentile (linear interpolation)"
    return f


def _share(values: Sequence[float]) -> float:
    bad = [v for v in values if v not in (0, 1)]
    if bad:
        raise MetricError(f"statistic 'share' needs 0/1 samples; got {bad[0]!r}")
    return float(sum(values)) / len(values)


def _single(values: Sequence[float]) -> float:
    if len(values) != 1:
        raise MetricError(f"statistic 'value' needs exactly one sample; got {len(values)}")
    return float(values[0])


def _std(values: Sequence[float]) -> float:
    if len(values) < 2:
        raise MetricError("statistic 'std' needs at least 2 samples")
    return float(np.std(np.asarray(values, dtype=float), ddof=1))


#: name -> (function, defined on empty samples)
STATISTICS: dict[str, tuple[Callable[[Sequence[float]], float], bool]] = {
    "count": (lambda v: float(len(v)), True),
    "sum": (lambda v: float(sum(v)), True),
    "mean": (lambda v: float(np.mean(np.asarray(v, dtype=float))), False),
    "median": (_percentile(50), False),
    "p5": (_percentile(5), False),
    "p25": (_percentile(25), False),
    "p75": (_percentile(75), False),
    "p90": (_percentile(90), False),
    "p95": (_percentile(95), False),
    "p99": (_percentile(99), False),
    "min": (lambda v: float(min(v)), False),
    "max": (lambda v: float(max(v)), False),
    "share": (_share, False),
    "std": (_std, False),
    "value": (_single, False),
}


def reduce(statistic: str, values: Sequence[float]) -> float:
    """One figure from pooled samples; raises :class:`MetricError` if undefined."""
    try:
        fn, empty_ok = STATISTICS[statistic]
    except KeyError:
        raise MetricError(f"unknown statistic {statistic!r}; known: {', '.join(STATISTICS)}") from None
    if not values and not empty_ok:
        raise MetricError(f"statistic {statistic!r} is undefined on no samples")
    return fn(list(values))


# --------------------------------------------------------------------------- metrics

ValueFn = Callable[[RunView, list[dict[str, Any]], Mapping[str, Any]], list[Any]]


@dataclass(frozen=True)
class Metric:
    """A registered metric.

    ``values(view, rows, params)`` gets the rows of ``table`` that passed the
    filter for one run and returns that run's samples; ``combine`` (optional)
    turns the samples pooled over all runs into the final samples (e.g. the
    pooled correlation).  ``params`` names the parameters a claim may give, with
    their defaults (None = required).
    """

    name: str
    table: str
    unit: str
    doc: str
    values: ValueFn
    default_statistic: str
    params: Mapping[str, Any] = field(default_factory=dict)
    combine: Callable[[list[Any]], list[float]] | None = None


METRICS: dict[str, Metric] = {}


def register(m: Metric) -> Metric:
    if m.name in METRICS:
        raise ValueError(f"metric {m.name!r} registered twice")
    if m.table not in TIME_COLUMN:
        raise ValueError(f"metric {m.name!r}: unknown table {m.table!r}")
    if m.default_statistic not in STATISTICS:
        raise ValueError(f"metric {m.name!r}: unknown default statistic {m.default_statistic!r}")
    METRICS[m.name] = m
    return m


def get_metric(name: str) -> Metric:
    try:
        return METRICS[name]
    except KeyError:
        raise MetricError(f"unknown metric {name!r}; known metrics: {', '.join(sorted(METRICS))}") from None


def resolve_params(metric: Metric, given: Mapping[str, Any] | None, *, context: str = "params") -> dict[str, Any]:
    given = dict(given or {})
    for k in given:
        if k not in metric.params:
            allowed = ", ".join(metric.params) or "none"
            raise MetricError(f"{context}: unknown parameter {k!r} for metric {metric.name!r}; allowed: {allowed}")
    out = dict(metric.params)
    out.update(given)
    for k, v in out.items():
        if v is None:
            raise MetricError(f"{context}: metric {metric.name!r} needs parameter {k!r}")
    if "mode" in out and out["mode"] not in MODES:
        raise MetricError(f"{context}.mode: unknown mode {out['mode']!r}; expected one of {', '.join(MODES)}")
    if "gesture" in out and out["gesture"] not in (*GESTURES, "any"):
        raise MetricError(f"{context}.gesture: unknown gesture {out['gesture']!r}; expected 'any' or one of {', '.join(GESTURES)}")
    if "window_s" in out and not (_num(out["window_s"]) and out["window_s"] > 0):
        raise MetricError(f"{context}.window_s: expected a positive number of seconds; got {out['window_s']!r}")
    return out


def samples(
    metric_name: str,
    views: Sequence[RunView],
    flt: Filter | None = None,
    params: Mapping[str, Any] | None = None,
) -> list[float]:
    """The metric's samples pooled over ``views`` (in order)."""
    m = get_metric(metric_name)
    p = resolve_params(m, params)
    flt = flt or Filter()
    pooled: list[Any] = []
    for v in views:
        if flt.run is not None and flt.run != v.name:
            continue  # per-run metrics (one sample per run) must not count excluded runs
        pooled.extend(m.values(v, flt.select(v, m.table), p))
    if m.combine is not None:
        return m.combine(pooled)
    return [float(x) for x in pooled]


def figure(
    metric_name: str,
    views: Sequence[RunView],
    statistic: str | None = None,
    flt: Filter | None = None,
    params: Mapping[str, Any] | None = None,
) -> tuple[float, int]:
    """(figure, number of samples) for one metric/statistic/filter over the runs."""
    m = get_metric(metric_name)
    vals = samples(metric_name, views, flt, params)
    return reduce(statistic or m.default_statistic, vals), len(vals)


# -- value functions


def _column(col: str, *, require: str | None = None) -> ValueFn:
    def fn(view: RunView, rows: list[dict[str, Any]], params: Mapping[str, Any]) -> list[Any]:
        return [
            r[col] for r in rows if _num(r.get(col)) and (require is None or r.get(require) is True)
        ]

    return fn


def _flag(pred: Callable[[Mapping[str, Any]], bool]) -> ValueFn:
    def fn(view: RunView, rows: list[dict[str, Any]], params: Mapping[str, Any]) -> list[Any]:
        return [1 for r in rows if pred(r)]

    return fn


def _is_rc(r: Mapping[str, Any]) -> bool:
    return r.get("channel") == "rc"


def _rc_column(col: str) -> ValueFn:
    def fn(view: RunView, rows: list[dict[str, Any]], params: Mapping[str, Any]) -> list[Any]:
        return [r[col] for r in rows if _is_rc(r) and _num(r.get(col))]

    return fn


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


def _count_per_run(pred: Callable[[Mapping[str, Any]], bool]) -> ValueFn:
    def fn(view: RunView, rows: list[dict[str, Any]], params: Mapping[str, Any]) -> list[Any]:
        return [sum(1 for r in rows if pred(r))]

    return fn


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


def _narrator_called(r: Mapping[str, Any]) -> bool:
    return (r.get("backend") or "template") != "template"


def _narrator_latency(view: RunView, rows: list[dict[str, Any]], params: Mapping[str, Any]) -> list[Any]:
    return [r["latency_ms"] for r in rows if _narrator_called(r) and _num(r.get("latency_ms"))]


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


def _battery_drop(view: RunView, rows: list[dict[str, Any]], params: Mapping[str, Any]) -> list[Any]:
    b = [r["battery_pct"] for r in rows if _num(r.get("battery_pct"))]
    return [b[0] - b[-1]] if b else []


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
    Metric("similarity", "frames", "", "S_t on frames where a score was applied", _column("similarity"), "median"),
    Metric("authorized_share", "frames", "", "a_t per frame (1 authorized, 0 not)", _authorized, "share"),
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
    Metric("narrator_calls", "narrator", "", "narrator rows whose backend is a model",
           _flag(_narrator_called), "count"),
    Metric("narrator_timeouts", "narrator", "", "narrator rows cancelled by the deadline",
           _flag(lambda r: r.get("timed_out") is True), "count"),
    Metric("narrator_guard_rejections", "narrator", "", "narrator rows rejected by the fact guard",
           _flag(lambda r: r.get("guard_rejected") is True), "count"),
    Metric("narrator_latency_ms", "narrator", "ms", "generation latency of model calls", _narrator_latency, "mean"),
    Metric("trial_valid", "trials", "", "1 per valid trial, 0 per excluded one", _trial_valid, "sum"),
    Metric("trial_passed", "trials", "", "1 per valid trial whose expected transition appeared, 0 if not",
           _trial_passed, "sum"),
    Metric("airborne_s", "commands", "s", "airborne time from the command log, one sample per run",
           _airborne_s, "sum"),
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
})
