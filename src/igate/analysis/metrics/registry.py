"""The registry: statistics, the Metric record, register/get/samples/figure, value-function factories."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from igate.analysis.metrics.filters import Filter
from igate.analysis.metrics.view import GESTURES, MODES, TIME_COLUMN, MetricError, RunView, _num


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


def _count_per_run(pred: Callable[[Mapping[str, Any]], bool]) -> ValueFn:
    def fn(view: RunView, rows: list[dict[str, Any]], params: Mapping[str, Any]) -> list[Any]:
        return [sum(1 for r in rows if pred(r))]

    return fn
