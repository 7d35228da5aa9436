"""The per-frame identity step for the control loop: worker + template + gate.

``LiveIdentity.step(image_rgb, detections)`` (called once per control tick, with the
faces detected on this tick's frame or an empty list when detection did not run):

1. offers the faces to the :class:`~igate.identity.worker.EmbedderWorker` (never blocks);
2. collects any finished embeddings, scores them against the template
   (S = cosine), one :class:`~igate.identity.gate.ScoredCrop` per face with that
   detection's ``t_rx``;
3. applies them to the :class:`~igate.identity.gate.SchmittGate` at ``clock.now()``
   (stale ones are ignored there) and returns its :class:`GateState`.

The template never leaves this object; only scalar scores go into the GateState.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from igate.clock import SYSTEM_CLOCK, Clock
from igate.identity.enrol import Template
from igate.identity.gate import GateState, SchmittGate, ScoredCrop
from igate.identity.worker import EmbedderWorker
from igate.perception.types import FaceDetection


class LiveIdentity:
    def __init__(self, worker: EmbedderWorker, template: Template, gate: SchmittGate, *, clock: Clock = SYSTEM_CLOCK) -> None:
        if worker.embedder_id is not None and worker.embedder_id != template.embedder_id:
            raise ValueError(
                f"LiveIdentity: template enrolled with {template.embedder_id!r} but the worker runs {worker.embedder_id!r}"
            )
        self.worker = worker
        self.template = template
        self.gate = gate
        self.clock = clock
        self.last_submit: str | None = None

    @classmethod
    def from_config(cls, cfg: Any, worker: EmbedderWorker, template: Template, *, clock: Clock = SYSTEM_CLOCK) -> "LiveIdentity":
        return cls(worker, template, SchmittGate.from_config(cfg), clock=clock)

    def step(self, image_rgb: np.ndarray | None, detections: Sequence[FaceDetection]) -> GateState:
        if detections and image_rgb is not None:
            self.last_submit = self.worker.submit(image_rgb, detections)
        scored: list[ScoredCrop] = []
        for res in self.worker.poll():
            if len(res.embeddings) == 0:
                continue
            cos = np.atleast_1d(self.template.cosine(res.embeddings))
            for det, s in zip(res.detections, cos):
                scored.append(ScoredCrop(score=float(s), t_rx=det.t_rx, seq=det.seq))
        return self.gate.update(scored, now=self.clock.now(), n_faces=len(detections))
