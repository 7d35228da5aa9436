"""The live identity step: worker + in-memory template + Schmitt gate, once per step.

Moved here from ``runtime/session.py`` (issue 15.1); it replaces the old
``LiveIdentity``.  The flight step (:class:`igate.runtime.step.FlightStep`) calls
:meth:`IdentityStep.step` on every consumed frame and every tick:

1. the frame's faces are offered to the :class:`~igate.identity.worker.EmbedderWorker`
   — live, only after this frame's setpoint is out (:meth:`submit_deferred`, called
   by the shell), so cropping and the shared-memory copy (~1.5 ms) stay off the
   camera-to-command path; in a deterministic replay (``sync=True``) at once, waiting
   for the result while the injected clock stands still;
2. finished embeddings are scored against the template (S = cosine), one
   :class:`~igate.identity.gate.ScoredCrop` per face with its detection's ``t_rx``;
3. they are applied to the gate at ``now``; the step returns the :class:`GateState`
   and an :class:`IdentityUpdate` (counts and one :class:`EmbedScore` per applied
   score — the ``embeds`` rows, scores and boxes only).

The template never leaves this object.  :class:`RecordedIdentityStep` (``igate
replay``) applies recorded scores on their recorded steps through a new gate with the
same follow-target bookkeeping (:class:`FollowMemory`).

Seams for per-track identity (issue 16): the gate runs once per step over the
frame's scored crops here; a per-track version keeps one gate per face track and
returns, besides the frame's a_t, which track is the operator's.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Mapping, Protocol, Sequence

import numpy as np

from igate.clock import Clock
from igate.identity.gate import GateState, SchmittGate, ScoredCrop
from igate.perception.color import bgr_to_rgb
from igate.perception.types import FaceDetection


@dataclass(frozen=True)
class EmbedScore:
    """One score applied to the gate: an ``embeds`` row (no embedding, no crop)."""

    step_index: int
    t_apply: float
    seq_applied: int | None
    det_seq: int
    det_t_rx: float
    det_cx: float
    det_cy: float
    det_area_frac: float | None
    score: float
    compute_ms: float | None

    def to_record(self) -> dict[str, Any]:
        return {"step_index": self.step_index, "t_apply": self.t_apply, "seq_applied": self.seq_applied,
                "det_seq": self.det_seq, "det_t_rx": self.det_t_rx, "det_cx": self.det_cx,
                "det_cy": self.det_cy, "det_area_frac": self.det_area_frac, "score": self.score,
                "compute_ms": self.compute_ms}


@dataclass
class IdentityUpdate:
    """What one identity step did besides the gate state."""

    submitted: int = 0  # faces handed to the embedder on this step
    results: int = 0  # embedder results collected
    embed_ms: float | None = None  # compute time of the last result
    scores: list[EmbedScore] = field(default_factory=list)


class IdentityStepper(Protocol):
    """What the flight step needs from identity (live, recorded, or per track later)."""

    def step(self, image_bgr: np.ndarray | None, faces: tuple[FaceDetection, ...], *, now: float,
             step_index: int = 0, seq: int | None = None) -> tuple[GateState, IdentityUpdate]: ...

    def follow_target(self, faces: tuple[FaceDetection, ...], *, now: float) -> FaceDetection | None: ...

    def submit_deferred(self) -> int: ...


@dataclass(frozen=True)
class _Best:
    """The best recently scored face (for the follow target): its box centre and score."""

    t_rx: float
    score: float
    cx: float
    cy: float


class FollowMemory:
    """Which detection to follow: nearest to the best recently scored face."""

    def __init__(self) -> None:
        self._best: _Best | None = None

    def note(self, *, score: float, t_rx: float, cx: float, cy: float) -> None:
        b = self._best
        if b is None or t_rx > b.t_rx or score > b.score:
            self._best = _Best(t_rx=t_rx, score=score, cx=cx, cy=cy)

    def target(self, faces: tuple[FaceDetection, ...], *, authorized: bool) -> FaceDetection | None:
        """Only while the gate is open (the caller drops the target otherwise).  With one
        face in view and nothing scored yet, that face is the target."""
        if not faces or not authorized:
            return None
        if self._best is None:
            return max(faces, key=lambda f: f.area_frac) if len(faces) == 1 else None
        bx, by = self._best.cx, self._best.cy
        best = min(faces, key=lambda f: (f.centre_norm[0] - bx) ** 2 + (f.centre_norm[1] - by) ** 2)
        dx = best.centre_norm[0] - bx
        dy = best.centre_norm[1] - by
        # 0.25 of the frame: a face cannot cross a quarter of the image between two face
        # detections (133 ms apart at 30 fps) unless it is a different face.
        if dx * dx + dy * dy > 0.25 ** 2:
            return None
        return best


class IdentityStep:
    """Worker + in-memory template + Schmitt gate, applied once per step (module docstring).

    With ``sync=True`` (deterministic file replay) each submission is waited for in
    wall time while the injected clock stands still, so results are reproducible.
    """

    def __init__(self, worker: Any, template: Any, gate: SchmittGate, *, clock: Clock,
                 sync: bool = False, sync_timeout_s: float = 10.0) -> None:
        self.worker = worker
        self.template = template
        self.gate = gate
        self.clock = clock
        self.sync = sync
        self.sync_timeout_s = sync_timeout_s
        self._deferred: tuple[np.ndarray, tuple[FaceDetection, ...]] | None = None
        self.follow = FollowMemory()
        self.tau_on = getattr(gate, "tau_on", None)

    def _collect(self, upd: IdentityUpdate, scored: list[ScoredCrop], *, step_index: int, now: float,
                 seq: int | None) -> None:
        for res in self.worker.poll():
            upd.results += 1
            upd.embed_ms = res.compute_ms
            if len(res.embeddings) == 0:
                continue
            cos = np.atleast_1d(self.template.cosine(res.embeddings))
            for det, s in zip(res.detections, cos):
                cx, cy = det.centre_norm
                scored.append(ScoredCrop(score=float(s), t_rx=det.t_rx, seq=det.seq))
                self.follow.note(score=float(s), t_rx=det.t_rx, cx=cx, cy=cy)
                upd.scores.append(EmbedScore(step_index=step_index, t_apply=now, seq_applied=seq, det_seq=det.seq,
                                             det_t_rx=det.t_rx, det_cx=cx, det_cy=cy, det_area_frac=det.area_frac,
                                             score=float(s), compute_ms=res.compute_ms))

    def step(self, image_bgr: np.ndarray | None, faces: tuple[FaceDetection, ...], *, now: float,
             step_index: int = 0, seq: int | None = None) -> tuple[GateState, IdentityUpdate]:
        upd = IdentityUpdate()
        self._deferred = None
        if faces and image_bgr is not None:
            if self.sync:
                upd.submitted = self._submit(image_bgr, faces)
            else:
                # Live: handed over by submit_deferred once this frame's setpoint is out.
                # This frame's faces cannot be scored in time for its own decision anyway
                # (~100 ms per dlib face).
                self._deferred = (image_bgr, faces)
        scored: list[ScoredCrop] = []
        self._collect(upd, scored, step_index=step_index, now=now, seq=seq)
        if self.sync and upd.submitted:
            deadline = time.monotonic() + self.sync_timeout_s
            while time.monotonic() < deadline and self.worker.waiting:
                time.sleep(0.002)
                self._collect(upd, scored, step_index=step_index, now=now, seq=seq)
            self._collect(upd, scored, step_index=step_index, now=now, seq=seq)
        gate = self.gate.update(scored, now=now, n_faces=len(faces))
        return gate, upd

    def _submit(self, image_bgr: np.ndarray, faces: tuple[FaceDetection, ...]) -> int:
        rgb = bgr_to_rgb(image_bgr)
        what = self.worker.submit(rgb, faces)
        return min(len(faces), self.worker.max_faces) if what in ("dispatched", "pending") else 0

    def submit_deferred(self) -> int:
        """Submit the faces of the last live step (after its decision); returns how many."""
        pending, self._deferred = self._deferred, None
        if pending is None:
            return 0
        return self._submit(*pending)

    def follow_target(self, faces: tuple[FaceDetection, ...], *, now: float) -> FaceDetection | None:
        return self.follow.target(faces, authorized=self.gate.authorized)


class RecordedIdentityStep:
    """Applies recorded ``embeds`` rows on their recorded identity steps through a new gate."""

    def __init__(self, rows: Sequence[Mapping[str, Any]], gate: SchmittGate) -> None:
        self.gate = gate
        self.follow = FollowMemory()
        self._by_step: dict[int, list[Mapping[str, Any]]] = {}
        for r in rows:
            self._by_step.setdefault(int(r["step_index"]), []).append(r)
        self.applied = 0

    def step(self, image_bgr: np.ndarray | None, faces: tuple[FaceDetection, ...], *, now: float,
             step_index: int = 0, seq: int | None = None) -> tuple[GateState, IdentityUpdate]:
        scored: list[ScoredCrop] = []
        upd = IdentityUpdate()
        for r in self._by_step.get(step_index, ()):
            score, t_rx, cx, cy = float(r["score"]), float(r["det_t_rx"]), float(r["det_cx"]), float(r["det_cy"])
            scored.append(ScoredCrop(score=score, t_rx=t_rx, seq=int(r["det_seq"])))
            self.follow.note(score=score, t_rx=t_rx, cx=cx, cy=cy)
            upd.embed_ms = r.get("compute_ms")
            upd.results += 1
            self.applied += 1
            upd.scores.append(EmbedScore(step_index=step_index, t_apply=now, seq_applied=seq,
                                         det_seq=int(r["det_seq"]), det_t_rx=t_rx, det_cx=cx, det_cy=cy,
                                         det_area_frac=_opt_float(r.get("det_area_frac")), score=score,
                                         compute_ms=_opt_float(r.get("compute_ms"))))
        gate = self.gate.update(scored, now=now, n_faces=len(faces))
        return gate, upd

    def follow_target(self, faces: tuple[FaceDetection, ...], *, now: float) -> FaceDetection | None:
        return self.follow.target(faces, authorized=self.gate.authorized)

    def submit_deferred(self) -> int:
        return 0


def _opt_float(v: Any) -> float | None:
    return None if v is None else float(v)
