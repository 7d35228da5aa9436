"""MediaPipe Hands (legacy ``mp.solutions.hands``) → typed :class:`HandReading` s.

Tracking and time
-----------------
The legacy API takes no timestamp: each ``process()`` call advances a simulated
33.3 ms.  MediaPipe 0.10.14's ``hand_landmark_tracking_cpu`` graph has no
time-dependent filter (no landmark smoothing calculator); its only memory is the
previous call's hand rectangle, used as the next call's region of interest
(``use_prev_landmarks``), with palm detection re-run whenever fewer than
``max_num_hands`` hands are tracked (the stock graph; IGate's graph, below, gates that, but
keeps re-detecting on every call while no hand is tracked).  So irregular spacing (throttling, dropped
frames, a slow consumer) cannot corrupt a filter; its only risk is a stale ROI after
a long gap, when the hand may have moved out of it.  Policy:

* tracking mode always (``static_image_mode=False``), so steady video costs one
  landmark pass per frame instead of palm detection + landmarks;
* if the frame's ``t_rx`` is more than ``retrack_gap_s`` after the previously
  processed frame's (or goes backwards: a new stream), the graph is reset so the call
  re-detects from scratch instead of trusting a stale ROI.  The default 0.5 s is
  ~7 hand-stage calls at the deployed 15 Hz: a hand moving at 1 m/s at 1 m range
  crosses ~40% of the Tello's 82.6° field of view in that time.

``tests/perception/test_hands.py`` feeds a real video with randomly dropped frames and
checks hands are still found.

Several hands
-------------
``max_num_hands`` (1..4, ``perception.max_num_hands``) bounds the readings per frame;
each is a typed :class:`HandReading`, tied to nobody: hand tracks
(:mod:`igate.perception.tracks`) and binding (:mod:`igate.binding`) decide whose it is.
Cost: the stock graph re-runs palm detection on every call while it tracks fewer hands than
``max_num_hands``, so with one hand in view 2 costs about twice 1, and it runs the landmark
model once per hand, sequentially.  ``perception.hand_graph = "igate"`` (the default) runs
:mod:`igate.perception.hand_graph` instead: the same MediaPipe subgraphs, palm detection gated
by :class:`PalmGate` (``perception.hand_palm_redetect_every_calls`` / ``_after_s``) and one
landmark branch per hand, run concurrently; with the gate at 1 call its output equals the
stock graph's.  ``python -m bench.binding`` measures both, interleaved on real frames with one
and two hands in view.

Handedness is MediaPipe's label on the un-mirrored camera image (MediaPipe assumes a
mirrored selfie view, so the label is the anatomical opposite; it is used only as a
consistent tag, e.g. for ``mirror_left``).
"""

from __future__ import annotations

import threading
from typing import Any

import numpy as np

from igate.config import PerceptionConfig
from igate.perception._mp import PerceptionError, frame_rgb, solutions
from igate.perception.types import Frame, HandReading

__all__ = ["HandDetector", "PalmGate", "PerceptionError", "hand_reading_from_landmarks"]

GRAPHS = ("igate", "stock")

#: HandDetector's settings -> the PerceptionConfig fields their values come from (the one place).
CONFIG_FIELDS = {
    "model_complexity": "hand_model_complexity",
    "min_detection_confidence": "min_hand_detection_confidence",
    "min_tracking_confidence": "min_hand_tracking_confidence",
    "retrack_gap_s": "hand_retrack_gap_s",
    "graph": "hand_graph",
    "palm_redetect_every_calls": "hand_palm_redetect_every_calls",
    "palm_redetect_after_s": "hand_palm_redetect_after_s",
    "landmark_parallel": "hand_landmark_parallel",
}


class PalmGate:
    """When the igate graph runs palm detection (pure; frame time ``t_rx``, no clock).

    No hand tracked on the previous call: every call (stock).  ``max_num_hands`` tracked: never
    (stock).  Some but fewer: on every ``every_calls``-th call since it last ran, or once
    ``after_s`` of frame time has passed since then, whichever comes first (stock: every call,
    i.e. ``every_calls = 1``).  ``static`` (unrelated photos): every call.
    """

    def __init__(self, *, max_num_hands: int, every_calls: int, after_s: float, static: bool = False) -> None:
        if int(every_calls) < 1:
            raise PerceptionError(f"palm re-detection every_calls: expected >= 1, got {every_calls!r}")
        if not after_s >= 0:
            raise PerceptionError(f"palm re-detection after_s: expected >= 0 s, got {after_s!r}")
        self.max_num_hands, self.every_calls, self.after_s = int(max_num_hands), int(every_calls), float(after_s)
        self.static = bool(static)
        self.calls = self.palm_runs = 0
        self.reset()

    def reset(self) -> None:
        self.n_tracked = 0
        self._calls_since = 0
        self._t_last: float | None = None

    def decide(self, t_rx: float) -> bool:
        if self.static or self.n_tracked == 0 or self._t_last is None:
            return True
        if self.n_tracked >= self.max_num_hands:
            return False
        return self._calls_since + 1 >= self.every_calls or t_rx - self._t_last >= self.after_s

    def update(self, *, ran: bool, n_tracked: int, t_rx: float) -> None:
        self.calls += 1
        if ran:
            self.palm_runs += 1
            self._calls_since, self._t_last = 0, float(t_rx)
        else:
            self._calls_since += 1
        self.n_tracked = int(n_tracked)


def hand_reading_from_landmarks(
    landmarks_norm: np.ndarray, *, handedness: str, score: float, seq: int, t_rx: float,
    image_wh_px: tuple[int, int] | None = None,
) -> HandReading:
    """Build a :class:`HandReading` (landmark box = min/max of x, y over the 21 points)."""
    lm = np.asarray(landmarks_norm, dtype=np.float64)
    if lm.shape != (21, 3):
        raise PerceptionError(f"landmarks_norm: expected shape (21, 3), got {lm.shape}")
    box = (float(lm[:, 0].min()), float(lm[:, 1].min()), float(lm[:, 0].max()), float(lm[:, 1].max()))
    return HandReading(
        landmarks_norm=lm, handedness=handedness, score=float(score), box_norm=box, seq=int(seq), t_rx=float(t_rx),
        image_wh_px=None if image_wh_px is None else (int(image_wh_px[0]), int(image_wh_px[1])),
    )


class HandDetector:
    """One MediaPipe Hands graph.  Not thread-safe across calls by design; a lock guards misuse.

    ``detect(frame)`` returns up to ``max_num_hands`` readings (most confident first as
    MediaPipe orders them).  ``resets`` counts graph resets from the gap policy.
    """

    def __init__(
        self,
        *,
        max_num_hands: int,
        static_image_mode: bool = False,
        model_complexity: int | None = None,
        min_detection_confidence: float | None = None,
        min_tracking_confidence: float | None = None,
        retrack_gap_s: float | None = None,
        graph: str | None = None,
        palm_redetect_every_calls: int | None = None,
        palm_redetect_after_s: float | None = None,
        landmark_parallel: bool | None = None,
        config: PerceptionConfig | None = None,
    ) -> None:
        """``max_num_hands`` is each caller's choice (1 for one person's gesture in a still, the
        config's for a flight: :meth:`from_config`).  A setting left None takes ``config``'s value
        (default ``PerceptionConfig()``, the config's defaults; the fields are :data:`CONFIG_FIELDS`),
        so no default is repeated here."""
        src = config if config is not None else PerceptionConfig()

        def pick(name: str, given: Any) -> Any:  # the caller's value, else the config's
            return getattr(src, CONFIG_FIELDS[name]) if given is None else given

        model_complexity = pick("model_complexity", model_complexity)
        min_detection_confidence = pick("min_detection_confidence", min_detection_confidence)
        min_tracking_confidence = pick("min_tracking_confidence", min_tracking_confidence)
        retrack_gap_s = pick("retrack_gap_s", retrack_gap_s)
        graph = pick("graph", graph)
        palm_redetect_every_calls = pick("palm_redetect_every_calls", palm_redetect_every_calls)
        palm_redetect_after_s = pick("palm_redetect_after_s", palm_redetect_after_s)
        landmark_parallel = pick("landmark_parallel", landmark_parallel)
        if model_complexity not in (0, 1):
            raise PerceptionError(f"model_complexity: expected 0 or 1, got {model_complexity!r}")
        if not 1 <= int(max_num_hands) <= 4:
            raise PerceptionError(f"max_num_hands: expected 1..4, got {max_num_hands!r}")
        if not retrack_gap_s > 0:
            raise PerceptionError(f"retrack_gap_s: expected > 0 s, got {retrack_gap_s!r}")
        self.max_num_hands = int(max_num_hands)
        self.static_image_mode = bool(static_image_mode)
        self.retrack_gap_s = float(retrack_gap_s)
        if graph not in GRAPHS:
            raise PerceptionError(f"hand graph: expected one of {', '.join(GRAPHS)}, got {graph!r}")
        self.graph = graph
        self.palm_gate: PalmGate | None = None
        if graph == "stock":
            self._hands: Any = solutions().hands.Hands(
                static_image_mode=self.static_image_mode,
                max_num_hands=self.max_num_hands,
                model_complexity=int(model_complexity),
                min_detection_confidence=float(min_detection_confidence),
                min_tracking_confidence=float(min_tracking_confidence),
            )
        else:
            from igate.perception.hand_graph import HandTrackingGraph  # noqa: PLC0415

            self.palm_gate = PalmGate(max_num_hands=self.max_num_hands, every_calls=palm_redetect_every_calls,
                                      after_s=palm_redetect_after_s, static=self.static_image_mode)
            self._hands = HandTrackingGraph(
                max_num_hands=self.max_num_hands, model_complexity=int(model_complexity),
                min_detection_confidence=float(min_detection_confidence),
                min_tracking_confidence=float(min_tracking_confidence), static_image_mode=self.static_image_mode,
                parallel=bool(landmark_parallel),
            )
        self._lock = threading.Lock()
        self._last_t_rx: float | None = None
        self.resets = 0

    @classmethod
    def from_config(cls, cfg: PerceptionConfig, *, static_image_mode: bool = False) -> "HandDetector":
        """From the config's perception section: every setting its own, ``max_num_hands`` too."""
        if not isinstance(cfg, PerceptionConfig):
            raise TypeError(f"expected the config's perception section (PerceptionConfig), got {type(cfg).__name__}")
        return cls(max_num_hands=cfg.max_num_hands, static_image_mode=static_image_mode, config=cfg)

    def reset(self) -> None:
        """Forget the tracked ROI: the next call runs palm detection."""
        with self._lock:
            self._reset_locked()

    def _reset_locked(self) -> None:
        if self._hands is None:
            raise PerceptionError("HandDetector is closed")
        self._hands.reset()
        if self.palm_gate is not None:
            self.palm_gate.reset()
        self._last_t_rx = None
        self.resets += 1

    def detect(self, frame: Frame) -> list[HandReading]:
        rgb = frame_rgb(frame)
        with self._lock:
            if self._hands is None:
                raise PerceptionError("HandDetector is closed")
            if not self.static_image_mode and self._last_t_rx is not None:
                gap_s = frame.t_rx - self._last_t_rx
                if gap_s > self.retrack_gap_s or gap_s < 0:
                    self._reset_locked()
            if self.palm_gate is None:
                result = self._hands.process(rgb)
            else:
                palm = self.palm_gate.decide(frame.t_rx)
                result = self._hands.process(rgb, palm_detection=palm)
                self.palm_gate.update(ran=palm, n_tracked=len(result.multi_hand_landmarks or []), t_rx=frame.t_rx)
            self._last_t_rx = frame.t_rx
        return self._readings(result, frame)

    def detect_image(self, image_bgr: np.ndarray, *, seq: int = 0, t_rx: float = 0.0) -> list[HandReading]:
        """Convenience for stills: wraps the image in a Frame (use a static detector for unrelated photos)."""
        return self.detect(Frame(seq=seq, image_bgr=image_bgr, t_rx=t_rx, t_decoded=t_rx, decode_ms=0.0))

    @staticmethod
    def _readings(result: Any, frame: Frame) -> list[HandReading]:
        if not result.multi_hand_landmarks:
            return []
        out: list[HandReading] = []
        handed = result.multi_handedness or []
        wh = (int(frame.image_bgr.shape[1]), int(frame.image_bgr.shape[0]))  # the real frame size
        for i, lms in enumerate(result.multi_hand_landmarks):
            arr = np.array([(p.x, p.y, p.z) for p in lms.landmark], dtype=np.float64)
            if i < len(handed) and handed[i].classification:
                cls = handed[i].classification[0]
                label, score = str(cls.label), float(cls.score)
            else:  # pragma: no cover - MediaPipe always pairs them
                label, score = "Right", 0.0
            out.append(hand_reading_from_landmarks(arr, handedness=label, score=score, seq=frame.seq, t_rx=frame.t_rx,
                                                   image_wh_px=wh))
        return out

    def close(self) -> None:
        with self._lock:
            if self._hands is not None:
                self._hands.close()
                self._hands = None

    def __enter__(self) -> "HandDetector":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
