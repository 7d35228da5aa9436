"""Test data helpers shared by the test areas: the public test data folder (../shared/data)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

_REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = Path(os.environ.get("IGATE_SHARED_DATA", _REPO.parent / "shared" / "data"))


def data_path(*parts: str) -> Path:
    p = SHARED_DATA.joinpath(*parts)
    if not p.exists():
        pytest.skip(f"shared test data not found: {p}")
    return p


def golden_rows(coord_space: str = "image_normalized") -> list[dict]:
    """Rows of mediapipe_golden_landmarks.csv as dicts with 'landmarks' (21, 3) (z NaN when absent)."""
    import csv

    out = []
    with open(data_path("landmarks", "mediapipe_golden_landmarks.csv"), newline="") as f:
        for row in csv.DictReader(f):
            if row["coord_space"] != coord_space:
                continue
            lm = np.array(
                [[float(row[f"{a}{i}"]) if row[f"{a}{i}"] != "" else np.nan for a in "xyz"] for i in range(21)]
            )
            out.append({**row, "landmarks": lm})
    return out




# MediaPipe 0.10.14 warns on every result (a deprecated protobuf call): harmless noise.
MEDIAPIPE_WARNINGS = pytest.mark.filterwarnings("ignore:SymbolDatabase.GetPrototype:UserWarning")


VIDEO = ("videos", "gesture_recognizer_test_video.mp4")


def small_video_frames(*, width_px: int = 640, height_px: int = 360, keep=None):
    """The shared test video (25 fps, 195 frames) downscaled, as Frames with t_rx = pts.

    ``keep(seq) -> bool`` drops frames (a lossy link or a slow consumer).
    """
    import cv2

    from igate.gesture.capture import video_frames
    from igate.perception.types import Frame

    for f in video_frames(data_path(*VIDEO)):
        if keep is not None and not keep(f.seq):
            continue
        small = cv2.resize(f.image_bgr, (width_px, height_px), interpolation=cv2.INTER_AREA)
        yield Frame(seq=f.seq, image_bgr=small, t_rx=f.t_rx, t_decoded=f.t_decoded, decode_ms=f.decode_ms)


def load_bgr(*parts: str) -> np.ndarray:
    import cv2

    img = cv2.imread(str(data_path(*parts)))
    assert img is not None
    return img


def hand_at(lm0: np.ndarray, wrist_px, *, seq: int, t: float, palm_px: float = 40.0, w_px: int = 960, h_px: int = 720):
    """MediaPipe's expected landmarks ``lm0`` (normalised) as a HandReading whose wrist is at
    ``wrist_px`` with a palm of ``palm_px`` on a ``w_px`` x ``h_px`` frame."""
    from igate.perception.hands import hand_reading_from_landmarks

    lm = np.nan_to_num(np.array(lm0, dtype=float))
    px = lm[:, :2] * [w_px, h_px]
    palm = np.linalg.norm(px[9] - px[0])
    px = (px - px[0]) * (palm_px / palm) + wrist_px
    lm[:, 0], lm[:, 1] = px[:, 0] / w_px, px[:, 1] / h_px
    return hand_reading_from_landmarks(lm, handedness="Right", score=0.98, seq=seq, t_rx=t)
