"""MediaPipe face detection (legacy ``mp.solutions.face_detection``) → :class:`FaceDetection` s.

All faces of the frame are returned (the identity gate decides whose face matters), each
with its box, the 6 keypoints in MediaPipe order, its score and the frame's ``seq`` and
``t_rx`` so the gate can refuse stale detections.  The full-range model
(``model_selection=1``, up to ~5 m) is the default: on the HaGRID photos it finds 20/20
faces where the short-range model finds 12/20.  Face detection has no tracking state,
so throttling and irregular spacing need no policy here.
"""

from __future__ import annotations

import threading
from typing import Any

import numpy as np

from igate.config import PerceptionConfig
from igate.perception._mp import PerceptionError, frame_rgb, solutions
from igate.perception.types import FaceDetection, Frame

__all__ = ["FaceDetector", "PerceptionError"]


class FaceDetector:
    def __init__(self, *, model_selection: int = 1, min_detection_confidence: float = 0.5) -> None:
        if model_selection not in (0, 1):
            raise PerceptionError(f"model_selection: expected 0 (short range) or 1 (full range), got {model_selection!r}")
        if not 0.0 <= float(min_detection_confidence) <= 1.0:
            raise PerceptionError(f"min_detection_confidence: expected 0..1, got {min_detection_confidence!r}")
        self.model_selection = int(model_selection)
        self._det: Any = solutions().face_detection.FaceDetection(
            model_selection=self.model_selection, min_detection_confidence=float(min_detection_confidence)
        )
        self._lock = threading.Lock()

    @classmethod
    def from_config(cls, cfg: PerceptionConfig) -> "FaceDetector":
        """From a :class:`igate.config.PerceptionConfig`."""
        return cls(model_selection=cfg.face_model_selection, min_detection_confidence=cfg.min_face_detection_confidence)

    def detect(self, frame: Frame) -> list[FaceDetection]:
        rgb = frame_rgb(frame)
        with self._lock:
            if self._det is None:
                raise PerceptionError("FaceDetector is closed")
            result = self._det.process(rgb)
        if not result.detections:
            return []
        out: list[FaceDetection] = []
        for d in result.detections:
            loc = d.location_data
            bb = loc.relative_bounding_box
            kps = np.array([(k.x, k.y) for k in loc.relative_keypoints], dtype=np.float64).reshape(-1, 2)
            if kps.shape[0] != 6:  # pragma: no cover - the model always emits 6
                kps = np.full((6, 2), np.nan)
            out.append(
                FaceDetection(
                    box_norm=(float(bb.xmin), float(bb.ymin), float(bb.width), float(bb.height)),
                    keypoints_norm=kps,
                    score=float(d.score[0]) if d.score else 0.0,
                    seq=frame.seq,
                    t_rx=frame.t_rx,
                    image_w_px=frame.width_px,
                    image_h_px=frame.height_px,
                )
            )
        # Largest first: the gate embeds the largest few (identity.max_faces_embedded).
        out.sort(key=lambda f: f.area_frac, reverse=True)
        return out

    def detect_image(self, image_bgr: np.ndarray, *, seq: int = 0, t_rx: float = 0.0) -> list[FaceDetection]:
        return self.detect(Frame(seq=seq, image_bgr=image_bgr, t_rx=t_rx, t_decoded=t_rx, decode_ms=0.0))

    def close(self) -> None:
        with self._lock:
            if self._det is not None:
                self._det.close()
                self._det = None

    def __enter__(self) -> "FaceDetector":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
