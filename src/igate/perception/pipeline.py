"""The throttled per-frame perception runner (paper §III-A: hands every 2nd, faces every 4th).

Throttling counts **consumed** frames (frames the control loop actually took from the
latest-frame buffer), not decoded frames, so a slow loop does not silently starve a
stage.  With consumed-frame index ``i`` (0-based):

* hands run when ``i % hands_every_n == 0``;
* faces run when ``i % faces_every_n == faces_phase``.  The default phase is 1 when both
  stages are throttled, so with the deployed 2/4 no frame runs both detectors (hands on
  0, 2, 4, ...; faces on 1, 5, 9, ...): the worst per-frame cost is the larger stage
  (~20 ms hands) instead of their sum, which matters at a 33 ms frame period.

A stage's ``StageResult.cost_ms`` is ``None`` on frames where it did not run, so latency
statistics only ever see real samples (the paper's convention).  Costs are wall time
(``time.perf_counter`` by default, injectable): they measure CPU work, not a deadline.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

from igate.config import PerceptionConfig
from igate.perception.faces import FaceDetector
from igate.perception.hands import HandDetector
from igate.perception.types import FaceDetection, Frame, HandReading, StageResult

_NOT_RUN = StageResult(ran=False, cost_ms=None)


class PerceptionConfigError(ValueError):
    pass


@dataclass(frozen=True, slots=True)
class PerceptionResult:
    index: int  # consumed-frame index, 0-based
    frame_seq: int
    t_rx: float
    hands: StageResult
    faces: StageResult

    @property
    def hand(self) -> HandReading | None:
        """The first hand, when the hand stage ran and found one."""
        return self.hands.hands[0] if self.hands.hands else None

    @property
    def face_list(self) -> tuple[FaceDetection, ...]:
        return self.faces.faces


class Perception:
    def __init__(
        self,
        *,
        hands: HandDetector | None,
        faces: FaceDetector | None,
        hands_every_n: int = 2,
        faces_every_n: int = 4,
        faces_phase: int | None = None,
        timer: Callable[[], float] = time.perf_counter,
    ) -> None:
        for name, n in (("hands_every_n", hands_every_n), ("faces_every_n", faces_every_n)):
            if not (isinstance(n, int) and n >= 1):
                raise PerceptionConfigError(f"{name}: expected an integer >= 1, got {n!r}")
        if faces_phase is None:
            faces_phase = 1 if (hands_every_n > 1 and faces_every_n > 1) else 0
        if not 0 <= faces_phase < faces_every_n:
            raise PerceptionConfigError(f"faces_phase: expected 0..{faces_every_n - 1}, got {faces_phase!r}")
        self.hand_detector = hands
        self.face_detector = faces
        self.hands_every_n = hands_every_n
        self.faces_every_n = faces_every_n
        self.faces_phase = faces_phase
        self._timer = timer
        self._index = 0

    @classmethod
    def from_config(cls, cfg: PerceptionConfig, *, hands: bool = True, faces: bool = True) -> "Perception":
        """Build both detectors from a :class:`igate.config.PerceptionConfig`."""
        return cls(
            hands=HandDetector.from_config(cfg) if hands else None,
            faces=FaceDetector.from_config(cfg) if faces else None,
            hands_every_n=cfg.hands_every_n,
            faces_every_n=cfg.faces_every_n,
            faces_phase=cfg.faces_phase,
        )

    @property
    def consumed(self) -> int:
        """Frames processed so far."""
        return self._index

    def will_run(self, index: int) -> tuple[bool, bool]:
        """(hands, faces) schedule for consumed-frame ``index``."""
        return (
            self.hand_detector is not None and index % self.hands_every_n == 0,
            self.face_detector is not None and index % self.faces_every_n == self.faces_phase,
        )

    def process(self, frame: Frame) -> PerceptionResult:
        i = self._index
        run_h, run_f = self.will_run(i)
        self._index += 1
        hands_res = _NOT_RUN
        faces_res = _NOT_RUN
        if run_h:
            t0 = self._timer()
            found = self.hand_detector.detect(frame)  # type: ignore[union-attr]
            hands_res = StageResult(ran=True, cost_ms=(self._timer() - t0) * 1e3, hands=tuple(found))
        if run_f:
            t0 = self._timer()
            found_f = self.face_detector.detect(frame)  # type: ignore[union-attr]
            faces_res = StageResult(ran=True, cost_ms=(self._timer() - t0) * 1e3, faces=tuple(found_f))
        return PerceptionResult(index=i, frame_seq=frame.seq, t_rx=frame.t_rx, hands=hands_res, faces=faces_res)

    def close(self) -> None:
        for d in (self.hand_detector, self.face_detector):
            if d is not None:
                d.close()

    def __enter__(self) -> "Perception":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
