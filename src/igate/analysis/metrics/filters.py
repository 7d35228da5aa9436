"""The filter language of claims and the report: which rows of a table a figure uses."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

from igate.analysis.metrics.view import GESTURES, MODES, TIME_COLUMN, MetricError, RunView, _num
from igate.runlog import TABLES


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
