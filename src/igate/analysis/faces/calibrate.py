"""Gate calibration (``igate calibrate-gate``): choose tau_on for a target FMR.

From genuine scores (the operator's images/video against their template) and impostor
scores (other people against it): tau_on is the lowest threshold whose FMR on the
impostor set is <= ``target_fmr`` (``igate.analysis.stats.fnmr_at_fmr``), and the FNMR
there is reported with its Wilson interval.  With n impostor scores the smallest
measurable non-zero FMR is 1/n: a target below that is *unresolved*, and the
calibration falls back to the zero-false-match threshold (just above the highest
impostor score) and reports the rule-of-three bound 3/n instead of the target.

tau_off keeps the embedder's configured hysteresis gap (tau_on - tau_off; dlib 0.02),
since the gap is what the trigger's stability was measured with.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from igate.analysis.faces.evaluate import EvaluationError, config_of, evaluate_faces
from igate.config import Config


@dataclass(frozen=True)
class GateCalibration:
    tau_on: float
    tau_off: float
    target_fmr: float
    resolved: bool  # the impostor count can measure target_fmr (n >= 1/target)
    fmr: float  # measured FMR at tau_on
    fmr_bound: float | None  # rule-of-three upper bound when no impostor reaches tau_on
    fnmr: float
    fnmr_ci95: tuple[float, float]
    n_genuine: int
    n_impostor: int

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def unresolved_reason(self) -> str:
        """Why no threshold is recommended ('' when resolved)."""
        if self.resolved:
            return ""
        need = int(np.ceil(1.0 / self.target_fmr)) if self.target_fmr > 0 else None
        return (f"unresolved: {self.n_impostor} impostor scores cannot measure FMR {self.target_fmr:g}"
                + (f" (need at least {need})" if need else "")
                + f"; the zero-false-match threshold {self.tau_on:.4f} only bounds FMR by 3/n = "
                  f"{3.0 / max(1, self.n_impostor):.2%}: no threshold is recommended -- add impostor images")

    def config_overrides(self, embedder: str) -> list[str]:
        """``--set`` lines that deploy this calibration (only a resolved one is deployable)."""
        return [f"identity.{embedder}.tau_on={self.tau_on:.4f}", f"identity.{embedder}.tau_off={self.tau_off:.4f}"]


def calibrate_tau_on(
    genuine: Sequence[float], impostor: Sequence[float], *, target_fmr: float, gap: float
) -> GateCalibration:
    """tau_on for ``target_fmr`` from score lists (see the module docstring)."""
    from igate.analysis.stats import fnmr_at_fmr, wilson_interval

    g = np.asarray(genuine, dtype=float)
    im = np.asarray(impostor, dtype=float)
    if g.size == 0 or im.size == 0:
        raise EvaluationError(f"calibration needs genuine and impostor scores, got {g.size} and {im.size}")
    if not (0.0 <= target_fmr < 1.0):
        raise EvaluationError(f"target_fmr must be in [0, 1), got {target_fmr}")
    if gap < 0:
        raise EvaluationError(f"hysteresis gap must be >= 0, got {gap}")
    r = fnmr_at_fmr(g, im, target_fmr)
    resolved = r is not None
    if r is None:
        r = fnmr_at_fmr(g, im, 0.0)
        assert r is not None
    _, tau_on = r
    tau_on = float(min(tau_on, 1.0))
    n_fnm = int(np.sum(g < tau_on))
    n_fm = int(np.sum(im >= tau_on))
    return GateCalibration(
        tau_on=tau_on,
        tau_off=max(-1.0, tau_on - gap),
        target_fmr=float(target_fmr),
        resolved=resolved,
        fmr=n_fm / im.size,
        fmr_bound=(3.0 / im.size) if n_fm == 0 else None,
        fnmr=n_fnm / g.size,
        fnmr_ci95=wilson_interval(n_fnm, int(g.size), confidence=0.95),
        n_genuine=int(g.size),
        n_impostor=int(im.size),
    )


def calibrate_gate(
    operator: str | Path | Sequence[str | Path],
    impostors: str | Path | Sequence[str | Path],
    *,
    target_fmr: float = 1e-3,
    cfg: Config | None = None,
    cache_dir: str | Path | None = None,
    workers: int | None = None,
    frame_step: int = 1,
    progress: bool = True,
    sweep: str | Path | None = None,
    background: str | Path | Sequence[str | Path] | None = None,
    enrol_source: str | Path | Sequence[str | Path] | None = None,
) -> tuple[GateCalibration, Any]:
    """Enrol on the head of the operator's images/video, score the rest and the
    impostors, choose tau_on -> (calibration, the FaceEvalReport at the current config).

    With ``sweep`` (and optionally ``background``) the report also carries the
    envelope and the standoff calibration (:mod:`igate.analysis.faces.sweep`) at the current
    thresholds and ``control.follow_target_area_frac``."""
    cfg = config_of(cfg, "calibrate_gate")
    report = evaluate_faces(
        operator, impostors, cfg=cfg, cache_dir=cache_dir, workers=workers,
        frame_step=frame_step, progress=progress, sweep=sweep, background=background, enrol_source=enrol_source,
    )
    tau_on, tau_off = cfg.identity.thresholds()
    cal = calibrate_tau_on(report.genuine, report.impostor, target_fmr=target_fmr, gap=tau_on - tau_off)
    return cal, report
