"""Small helpers shared by the identity tests (real images, real detector)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from igate.perception.types import FaceDetection, Frame


def load_bgr(path: Path | str) -> np.ndarray:
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    assert img is not None, f"cannot read {path}"
    return img


def to_frame(image_bgr: np.ndarray, *, seq: int = 0, t_rx: float = 0.0) -> Frame:
    return Frame(seq=seq, image_bgr=image_bgr, t_rx=t_rx, t_decoded=t_rx, decode_ms=0.0)


def largest_face(detector, image_bgr: np.ndarray, *, seq: int = 0, t_rx: float = 0.0) -> FaceDetection | None:
    dets = detector.detect(to_frame(image_bgr, seq=seq, t_rx=t_rx))
    return max(dets, key=lambda d: d.area_frac) if dets else None


def embed_image(detector, embedder, image_bgr: np.ndarray) -> np.ndarray | None:
    det = largest_face(detector, image_bgr)
    if det is None:
        return None
    return embedder.embed(cv2.cvtColor(image_bgr, cv2.COLOR_BGR2RGB), det)
