"""What a gesture classifier outputs per hand reading, and the interface both classifiers share."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

from igate.perception.types import HandReading


@dataclass(frozen=True, slots=True)
class GesturePrediction:
    """One classification.

    ``label`` is a :data:`igate.gesture.labels.GESTURES` member, ``"OTHER"`` for a hand
    that is not a gesture (``reason`` says why), or ``"none"`` exactly when there was no
    hand.  ``confidence`` is in [0, 1] and 0.0 for ``"none"``; its meaning
    depends on ``source`` (rule: distance past the threshold, see ``rule``; svm: one-vs-one
    vote share).  Diagnostics are ``None`` where they do not apply.
    """

    label: str
    confidence: float
    t_s: float
    source: str  # "rule" | "svm"
    seq: int | None = None  # the reading's frame seq
    v_norm: tuple[float, float] | None = None  # rule: index vector p8 - p5 on the smoothed landmarks
    delta_s: float | None = None  # rule: the relative area change compared with theta_scale
    box_area_norm: float | None = None  # rule: smoothed landmark-box area
    margin: float | None = None  # svm: winner's ovr decision value minus the runner-up's
    # OTHER only: not_pointing / pose_entering (rule), svm_class_other / svm_reject_far / svm_reject_pattern (svm)
    reason: str | None = None
    kernel_max: float | None = None  # svm: largest RBF kernel value to the winner's support vectors


@runtime_checkable
class GestureClassifier(Protocol):
    def update(self, reading: HandReading | None, *, t_s: float) -> GesturePrediction: ...

    def reset(self) -> None: ...
