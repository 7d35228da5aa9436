"""Claims files: the figures a paper (or the demo) states, in YAML, with no code.

Format (``claims_version: 1``)::

    claims_version: 1
    description: free text
    claims:
      - id: latency-median            # unique; names the figure in every failure
        figure: "Sec. IV: median camera-to-command latency"   # optional, where it is stated
        metric: camera_to_command_ms  # a name from igate.analysis.metrics.METRICS
        statistic: median             # from STATISTICS; default: the metric's own
        filter: {mode: GESTURE, window: [4.0, 6.0], trial: T1, where: {source: frame},
                 gesture: UP, airborne: true, run: golden_rule}      # all optional
        params: {window_s: 10}        # only the metric's declared parameters
        value: 18.6                   # the stated figure ...
        tolerance: {abs: 0.05, rel: 0.01}   # ... passes iff |x - value| <= max(abs, rel * |value|)
      - id: coverage
        metric: search_yaw_coverage_deg
        statistic: min
        at_least: 330                 # a bound claim instead of a value (either or both bounds)
        at_most: 400

Without ``tolerance`` a value claim must match to float rounding
(abs = rel = 1e-9).  Every unknown key, metric, statistic, filter or parameter is a
:class:`ClaimsError` naming the file, the claim and the key.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

import yaml

from igate.analysis.metrics import (
    STATISTICS, Filter, MetricError, get_metric, resolve_params,
)
from igate.errors import UserError

CLAIMS_VERSION = 1
DEFAULT_ABS_TOL = 1e-9
DEFAULT_REL_TOL = 1e-9

_TOP_KEYS = ("claims_version", "description", "claims")
_CLAIM_KEYS = ("id", "figure", "metric", "statistic", "filter", "params", "value", "tolerance",
               "at_least", "at_most", "note")


class ClaimsError(UserError):
    """A claims file that is missing, not YAML, or names something the registry does not know."""


@dataclass(frozen=True)
class Claim:
    id: str
    metric: str
    statistic: str
    filter: Filter
    params: Mapping[str, Any] = field(default_factory=dict)
    value: float | None = None
    abs_tol: float = DEFAULT_ABS_TOL
    rel_tol: float = DEFAULT_REL_TOL
    at_least: float | None = None
    at_most: float | None = None
    figure: str = ""
    note: str = ""

    def allowed(self) -> str:
        """What the claim accepts, in words (for reports)."""
        if self.value is not None:
            tol = max(self.abs_tol, self.rel_tol * abs(self.value))
            return f"{self.value:g} ± {tol:.3g}"
        lo = "" if self.at_least is None else f">= {self.at_least:g}"
        hi = "" if self.at_most is None else f"<= {self.at_most:g}"
        return " and ".join(x for x in (lo, hi) if x)

    def accepts(self, x: float) -> bool:
        if not math.isfinite(x):
            return False
        if self.value is not None:
            return abs(x - self.value) <= max(self.abs_tol, self.rel_tol * abs(self.value))
        if self.at_least is not None and x < self.at_least:
            return False
        if self.at_most is not None and x > self.at_most:
            return False
        return True


@dataclass(frozen=True)
class ClaimsFile:
    path: Path
    description: str
    claims: tuple[Claim, ...]


def _is_num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def builtin_claims_path(name: str) -> Path | None:
    """A claims file shipped in ``igate/claims/`` (``golden`` → ``golden.yaml``), if any."""
    stem = name[:-5] if name.endswith(".yaml") else name
    p = resources.files("igate") / "claims" / f"{stem}.yaml"
    try:
        return Path(str(p)) if p.is_file() else None
    except OSError:
        return None


def load_claims(path: str | Path) -> ClaimsFile:
    """Read and validate a claims file (a path, or the name of a shipped one)."""
    p = Path(path)
    if not p.exists():
        alt = builtin_claims_path(str(path)) if "/" not in str(path) else None
        if alt is None:
            raise ClaimsError(f"claims file {str(p)!r} not found (and no shipped claims file of that name)")
        p = alt
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise ClaimsError(f"{p}: cannot read claims file ({e})") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise ClaimsError(f"{p}: not valid YAML ({e})") from None
    return parse_claims(data, path=p)


def parse_claims(data: Any, *, path: Path = Path("<claims>")) -> ClaimsFile:
    if not isinstance(data, Mapping):
        raise ClaimsError(f"{path}: expected a mapping with keys {', '.join(_TOP_KEYS)}")
    for k in data:
        if k not in _TOP_KEYS:
            raise ClaimsError(f"{path}: unknown top-level key {k!r}; expected {', '.join(_TOP_KEYS)}")
    if data.get("claims_version") != CLAIMS_VERSION:
        raise ClaimsError(
            f"{path}: claims_version {data.get('claims_version')!r}; this IGate reads claims_version {CLAIMS_VERSION}"
        )
    raw = data.get("claims")
    if not isinstance(raw, list) or not raw:
        raise ClaimsError(f"{path}: 'claims' must be a non-empty list")
    claims: list[Claim] = []
    seen: set[str] = set()
    for i, c in enumerate(raw, start=1):
        claim = _parse_claim(c, i, path)
        if claim.id in seen:
            raise ClaimsError(f"{path}: claim {i} reuses id {claim.id!r}; ids must be unique")
        seen.add(claim.id)
        claims.append(claim)
    return ClaimsFile(path, str(data.get("description") or ""), tuple(claims))


def _parse_claim(c: Any, i: int, path: Path) -> Claim:
    where = f"{path}: claim {i}"
    if not isinstance(c, Mapping):
        raise ClaimsError(f"{where}: expected a mapping; got {c!r}")
    if "id" in c:
        where = f"{path}: claim {i} ({c['id']!r})"
    for k in c:
        if k not in _CLAIM_KEYS:
            raise ClaimsError(f"{where}: unknown key {k!r}; allowed keys: {', '.join(_CLAIM_KEYS)}")
    cid = c.get("id")
    if not isinstance(cid, str) or not cid:
        raise ClaimsError(f"{where}: needs an 'id' (a non-empty string)")
    mname = c.get("metric")
    if not isinstance(mname, str):
        raise ClaimsError(f"{where}: needs a 'metric' naming one of the registry's metrics")
    try:
        metric = get_metric(mname)
        stat = c.get("statistic", metric.default_statistic)
        if stat not in STATISTICS:
            raise ClaimsError(f"{where}: unknown statistic {stat!r}; known: {', '.join(STATISTICS)}")
        flt = Filter.parse(c.get("filter"), where_table=metric.table, context=f"{where}: filter")
        params = resolve_params(metric, c.get("params"), context=f"{where}: params")
    except MetricError as e:
        msg = str(e)
        raise ClaimsError(msg if msg.startswith(str(path)) else f"{where}: {msg}") from None
    value = c.get("value")
    lo, hi = c.get("at_least"), c.get("at_most")
    for key, v in (("value", value), ("at_least", lo), ("at_most", hi)):
        if v is not None and not _is_num(v):
            raise ClaimsError(f"{where}: {key!r} must be a finite number; got {v!r}")
    if value is None and lo is None and hi is None:
        raise ClaimsError(f"{where}: needs a 'value' (with an optional 'tolerance') or 'at_least'/'at_most'")
    if value is not None and (lo is not None or hi is not None):
        raise ClaimsError(f"{where}: give either 'value' or bounds ('at_least'/'at_most'), not both")
    if lo is not None and hi is not None and lo > hi:
        raise ClaimsError(f"{where}: at_least {lo} > at_most {hi}")
    abs_tol, rel_tol = DEFAULT_ABS_TOL, DEFAULT_REL_TOL
    tol = c.get("tolerance")
    if tol is not None:
        if value is None:
            raise ClaimsError(f"{where}: 'tolerance' applies to a 'value' claim only")
        if not isinstance(tol, Mapping) or not tol or any(k not in ("abs", "rel") for k in tol):
            raise ClaimsError(f"{where}: 'tolerance' must be a mapping with 'abs' and/or 'rel'; got {tol!r}")
        for k, v in tol.items():
            if not _is_num(v) or v < 0:
                raise ClaimsError(f"{where}: tolerance {k!r} must be a non-negative number; got {v!r}")
        abs_tol = float(tol.get("abs", 0.0))
        rel_tol = float(tol.get("rel", 0.0))
    return Claim(
        id=cid, metric=mname, statistic=stat, filter=flt, params=params,
        value=None if value is None else float(value), abs_tol=abs_tol, rel_tol=rel_tol,
        at_least=None if lo is None else float(lo), at_most=None if hi is None else float(hi),
        figure=str(c.get("figure") or ""), note=str(c.get("note") or ""),
    )
