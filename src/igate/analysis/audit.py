"""``igate audit CLAIMS RUN...``: recompute every claimed figure from the run logs.

Each claim (see :mod:`igate.analysis.claims`) is recomputed through the metric
registry over all given runs pooled; a figure that differs beyond its tolerance,
falls outside its bounds, or cannot be computed at all (no samples, an undefined
statistic) is reported as not reproduced.  Every claim is evaluated; the exit code
is 0 when all are reproduced and 1 otherwise (2 for a user error such as an
unreadable run or an unknown metric, raised as :class:`igate.errors.UserError`).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence, TextIO

from igate.analysis.claims import Claim, ClaimsFile, load_claims
from igate.analysis.metrics import MetricError, RunView, figure
from igate.runlog import load_run


@dataclass(frozen=True)
class ClaimResult:
    claim: Claim
    computed: float | None
    n_samples: int
    ok: bool
    message: str

    def line(self) -> str:
        c = self.claim
        head = f"{'PASS' if self.ok else 'FAIL'} {c.id}: {c.statistic}({c.metric})"
        if c.figure:
            head += f" [{c.figure}]"
        if self.computed is None:
            return f"{head} not computable: {self.message}"
        return f"{head} = {self.computed:.6g} over {self.n_samples} sample(s); claimed {c.allowed()}" + (
            "" if self.ok else f" -- NOT REPRODUCED ({self.message})"
        )


def evaluate(claim: Claim, views: Sequence[RunView]) -> ClaimResult:
    try:
        x, n = figure(claim.metric, views, claim.statistic, claim.filter, claim.params)
    except MetricError as e:
        return ClaimResult(claim, None, 0, False, str(e))
    ok = claim.accepts(x)
    if ok:
        msg = "reproduced"
    elif claim.value is not None:
        msg = f"differs by {x - claim.value:+.6g}"
    else:
        msg = "outside the bounds"
    return ClaimResult(claim, x, n, ok, msg)


def audit(claims: ClaimsFile, views: Sequence[RunView]) -> list[ClaimResult]:
    return [evaluate(c, views) for c in claims.claims]


def main_audit(claims_path: str | Path, runs: Sequence[str | Path], *, out: TextIO | None = None) -> int:
    """Audit ``runs`` against a claims file; print one line per claim; return the exit code."""
    stream = out if out is not None else sys.stdout
    if not runs:
        from igate.analysis.claims import ClaimsError

        raise ClaimsError("igate audit needs at least one run directory")
    claims = load_claims(claims_path)
    views = [RunView(load_run(r)) for r in runs]
    for v in views:
        for w in v.run.warnings:
            print(f"warning: {v.name}: {w}", file=stream)
    results = audit(claims, views)
    for r in results:
        print(r.line(), file=stream)
    failed = [r for r in results if not r.ok]
    print(
        f"{len(results) - len(failed)}/{len(results)} claims reproduced over {len(views)} run(s)"
        + (f"; NOT reproduced: {', '.join(r.claim.id for r in failed)}" if failed else ""),
        file=stream,
    )
    return 1 if failed else 0
