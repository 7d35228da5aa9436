"""Recorded runs as a face-verification source: per-frame vs through-the-gate FRR.

A run directory's ``frames`` table logs, per consumed frame, whether face detection
ran (``faces_ran``, ``n_faces``), the score applied to the gate on that frame
(``similarity``: empty when no fresh scored crop was applied) and a_t after it
(``authorized``).  No image or embedding is kept, so a run is evaluated from those
logged numbers, never re-embedded.

For a run **where the enrolled operator was present throughout** (the caller's
claim: a run cannot know who stood in front of the camera) this gives the paper's
Table IV rows "drone, per frame" and "drone, deployed gate":

* scored frames: rows with a ``similarity``;
* per-frame FRR at tau: share of scored frames with S < tau (Wilson 95 %);
* through-the-gate FRR: share of scored frames logged ``authorized`` = False -- the
  deployed gate with every effect it had (Delta_max staleness, the absence timer);
* the replayed gate: the same scores through a fresh SchmittGate at the run's
  thresholds (a check on the logged one) and at any extra thresholds (e.g. the
  offline EER threshold, with the configured hysteresis gap), times = ``t_consume``;
* failures to acquire: detection frames (``faces_ran``) with no face;
* switches of a_t per minute over the run's frames, logged gate vs a bare per-frame
  threshold held between scores (the paper's hysteresis cost: 78.5 vs 15.7 per minute);
* the share of scores inside a background population, when one is given.

Thresholds come from the run's manifest (``config.identity``): what the run flew with.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from igate.analysis.faces.evaluate import EvaluationError, _rate, _switches, replay_gate


class RunEvaluationError(EvaluationError):
    """A run directory that cannot be evaluated for face verification."""


def run_thresholds(manifest: dict[str, Any], run_dir: str | Path) -> tuple[str, float, float, int, float]:
    """(embedder, tau_on, tau_off, k, absence_close_s) the run flew with."""
    try:
        ident = manifest["config"]["identity"]
        emb = str(ident["embedder"])
        sub = ident[emb]
        return emb, float(sub["tau_on"]), float(sub["tau_off"]), int(ident["k"]), float(ident["gate_absence_close_s"])
    except (KeyError, TypeError, ValueError) as exc:
        raise RunEvaluationError(
            f"run {run_dir}: manifest.json lacks config.identity thresholds ({exc}); expected a run written by igate fly"
        ) from None


@dataclass
class RunFaceEval:
    run: str
    embedder: str
    tau_on: float
    tau_off: float
    k: int
    duration_s: float
    n_frames: int
    n_detection_frames: int
    fta: dict[str, Any]
    n_scored: int
    frr_per_frame: dict[str, Any]
    frr_gate_logged: dict[str, Any]
    frr_gate_replayed: dict[str, Any]
    switches_per_min: dict[str, float | None]
    extra_thresholds: list[dict[str, Any]] = field(default_factory=list)
    background_share: dict[str, Any] | None = None
    warnings: list[str] = field(default_factory=list)
    scores: list[float] = field(default_factory=list, repr=False)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d.pop("scores")
        return d

    def table_iv(self) -> list[dict[str, Any]]:
        name = Path(self.run).name
        rows = [
            {"condition": f"run {name}, per frame, tau={self.tau_on:.3f}", "frames": self.n_scored, "frr": self.frr_per_frame["rate"]},
            {"condition": f"run {name}, deployed gate (logged), tau_on={self.tau_on:.3f} tau_off={self.tau_off:.3f}",
             "frames": self.n_scored, "frr": self.frr_gate_logged["rate"]},
        ]
        for x in self.extra_thresholds:
            rows.append({"condition": f"run {name}, per frame, tau={x['tau_on']:.3f} ({x['name']})", "frames": self.n_scored,
                         "frr": x["frr_per_frame"]["rate"]})
            rows.append({"condition": f"run {name}, gate replayed, tau_on={x['tau_on']:.3f} tau_off={x['tau_off']:.3f} ({x['name']})",
                         "frames": self.n_scored, "frr": x["frr_gate_replayed"]["rate"]})
        return rows


def evaluate_run(
    run_dir: str | Path,
    *,
    extra_thresholds: Sequence[tuple[str, float]] = (),
    background: Any = None,
) -> RunFaceEval:
    """Evaluate a recorded run where the operator was present (see module docstring).

    ``extra_thresholds``: [(name, tau_on)] also evaluated per frame and through a
    replayed gate with tau_off = tau_on - (the run's tau_on - tau_off).
    """
    from igate.runlog.reader import load_run
    from igate.runlog.writer import RunLogError

    try:
        run = load_run(run_dir)
    except RunLogError as exc:
        raise RunEvaluationError(f"--run {run_dir}: {exc}") from None
    emb, tau_on, tau_off, k, absence_s = run_thresholds(run.manifest, run_dir)
    rows = [r for r in run.tables["frames"] if r.get("t_consume") is not None]
    if not rows:
        raise RunEvaluationError(f"run {run_dir}: frames.csv has no consumed frames")
    t = [float(r["t_consume"]) for r in rows]
    s_all: list[float | None] = [r.get("similarity") for r in rows]
    scored = [i for i, s in enumerate(s_all) if s is not None]
    if not scored:
        raise RunEvaluationError(
            f"run {run_dir}: no frame has a similarity score (no face was ever scored: was the operator in view?)"
        )
    s = np.array([s_all[i] for i in scored], dtype=float)
    logged = [bool(rows[i].get("authorized")) for i in scored]
    det = [bool((r.get("n_faces") or 0) > 0) for r in rows if r.get("faces_ran")]
    replay = replay_gate(s_all, t, tau_on=tau_on, tau_off=tau_off, k=k, absence_close_s=absence_s)
    duration = max(t) - min(t)
    minutes = duration / 60.0 if duration > 0 else None
    a_all = [bool(r.get("authorized")) for r in rows]
    # the bare threshold as a gate: a_t = (last applied S >= tau_on), closed before any
    # score -- over the same rows as the logged a_t, so the two switch counts compare
    per_seq, held = [], False
    for x in s_all:
        held = held if x is None else bool(x >= tau_on)
        per_seq.append(held)

    def per_min(n: int) -> float | None:
        return n / minutes if minutes else None

    gap = tau_on - tau_off
    extras = []
    for name, thr in extra_thresholds:
        a = replay_gate(s_all, t, tau_on=float(thr), tau_off=float(thr) - gap, k=k, absence_close_s=absence_s)
        extras.append({
            "name": name, "tau_on": float(thr), "tau_off": float(thr) - gap,
            "frr_per_frame": _rate(int(np.sum(s < thr)), len(s)),
            "frr_gate_replayed": _rate(sum(1 for i in scored if not a[i]), len(scored)),
        })
    warnings = list(run.warnings)
    n_mismatch = sum(1 for i in scored if replay[i] != bool(rows[i].get("authorized")))
    if n_mismatch:
        warnings.append(
            f"{n_mismatch} of {len(scored)} scored frames: the replayed gate differs from the logged one "
            "(expected only where stale crops or the absence timer acted between logged frames)"
        )
    return RunFaceEval(
        run=str(run_dir),
        embedder=emb,
        tau_on=tau_on,
        tau_off=tau_off,
        k=k,
        duration_s=duration,
        n_frames=len(rows),
        n_detection_frames=len(det),
        fta=_rate(sum(1 for x in det if not x), len(det)),
        n_scored=len(scored),
        frr_per_frame=_rate(int(np.sum(s < tau_on)), len(s)),
        frr_gate_logged=_rate(sum(1 for x in logged if not x), len(logged)),
        frr_gate_replayed=_rate(sum(1 for i in scored if not replay[i]), len(scored)),
        switches_per_min={"gate_logged": per_min(_switches(a_all)), "per_frame": per_min(_switches(per_seq))},
        extra_thresholds=extras,
        background_share=background.share_inside(s) if background is not None else None,
        warnings=warnings,
        scores=[float(x) for x in s],
    )
