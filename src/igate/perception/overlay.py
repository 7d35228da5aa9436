"""OpenCV drawing for the operator's view: hand skeleton with joint indices, face boxes, text.

All functions draw **in place** on a BGR uint8 image and return it.  Coordinates come in
normalised form and are scaled by the image's own size, so the overlay is correct for
any frame resolution.
"""

from __future__ import annotations

from typing import Iterable, Sequence

import cv2
import numpy as np

from igate.perception.types import FaceDetection, HandReading

# MediaPipe's 21-joint hand topology (mp.solutions.hands.HAND_CONNECTIONS), fixed here so
# drawing needs no MediaPipe import.
HAND_CONNECTIONS: tuple[tuple[int, int], ...] = (
    (0, 1), (1, 2), (2, 3), (3, 4),
    (0, 5), (5, 6), (6, 7), (7, 8),
    (5, 9), (9, 10), (10, 11), (11, 12),
    (9, 13), (13, 14), (14, 15), (15, 16),
    (13, 17), (0, 17), (17, 18), (18, 19), (19, 20),
)
# The joints the rule reads (index MCP 5, tip 8) are highlighted.
_RULE_JOINTS = (5, 8)


def _check(image: np.ndarray) -> tuple[int, int]:
    if not (isinstance(image, np.ndarray) and image.ndim == 3 and image.shape[2] == 3 and image.dtype == np.uint8):
        raise ValueError(f"overlay: expected an H x W x 3 uint8 BGR image, got {getattr(image, 'shape', type(image))}")
    return int(image.shape[1]), int(image.shape[0])


def draw_hand(
    image: np.ndarray,
    reading: HandReading,
    *,
    color_bgr: tuple[int, int, int] = (0, 255, 0),
    show_indices: bool = True,
    show_box: bool = True,
) -> np.ndarray:
    w, h = _check(image)
    pts = np.round(np.asarray(reading.landmarks_norm)[:, :2] * (w, h)).astype(int)
    thick = max(1, round(min(w, h) / 360))
    for a, b in HAND_CONNECTIONS:
        cv2.line(image, tuple(pts[a]), tuple(pts[b]), color_bgr, thick, cv2.LINE_AA)
    for i, p in enumerate(pts):
        c = (0, 0, 255) if i in _RULE_JOINTS else (255, 255, 255)
        cv2.circle(image, tuple(p), 2 + thick, c, -1, cv2.LINE_AA)
        if show_indices:
            cv2.putText(image, str(i), (int(p[0]) + 4, int(p[1]) - 4), cv2.FONT_HERSHEY_SIMPLEX, 0.35 * thick, (255, 255, 0), 1, cv2.LINE_AA)
    if show_box:
        x0, y0, x1, y1 = reading.box_norm
        cv2.rectangle(image, (int(x0 * w), int(y0 * h)), (int(x1 * w), int(y1 * h)), color_bgr, 1)
        cv2.putText(image, f"{reading.handedness} {reading.score:.2f}", (int(x0 * w), max(12, int(y0 * h) - 6)),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.45 * thick, color_bgr, 1, cv2.LINE_AA)
    return image


def draw_faces(
    image: np.ndarray,
    faces: Iterable[FaceDetection],
    *,
    labels: Sequence[str] | None = None,
    color_bgr: tuple[int, int, int] = (255, 128, 0),
) -> np.ndarray:
    """Face boxes with their detection score (and an optional label each, e.g. a cosine)."""
    w, h = _check(image)
    for k, f in enumerate(faces):
        x, y, fw, fh = f.box_norm
        p0 = (int(x * w), int(y * h))
        cv2.rectangle(image, p0, (int((x + fw) * w), int((y + fh) * h)), color_bgr, 2)
        text = f"{f.score:.2f}" + (f" {labels[k]}" if labels is not None and k < len(labels) else "")
        cv2.putText(image, text, (p0[0], max(12, p0[1] - 6)), cv2.FONT_HERSHEY_SIMPLEX, 0.5, color_bgr, 1, cv2.LINE_AA)
        for kp in np.asarray(f.keypoints_norm):
            if np.all(np.isfinite(kp)):
                cv2.circle(image, (int(kp[0] * w), int(kp[1] * h)), 2, color_bgr, -1)
    return image


def draw_text_lines(
    image: np.ndarray,
    lines: Sequence[str],
    *,
    origin_px: tuple[int, int] = (10, 24),
    line_height_px: int = 22,
    color_bgr: tuple[int, int, int] = (255, 255, 255),
) -> np.ndarray:
    """Text lines on a dark backing strip so they read on any background."""
    _check(image)
    x, y = origin_px
    for i, line in enumerate(lines):
        yy = y + i * line_height_px
        (tw, th), _ = cv2.getTextSize(line, cv2.FONT_HERSHEY_SIMPLEX, 0.6, 1)
        cv2.rectangle(image, (x - 4, yy - th - 4), (x + tw + 4, yy + 6), (0, 0, 0), -1)
        cv2.putText(image, line, (x, yy), cv2.FONT_HERSHEY_SIMPLEX, 0.6, color_bgr, 1, cv2.LINE_AA)
    return image


def draw_progress(image: np.ndarray, fraction: float, *, label: str = "", height_px: int = 16) -> np.ndarray:
    """A progress bar along the bottom edge (capture)."""
    w, h = _check(image)
    frac = float(min(1.0, max(0.0, fraction)))
    cv2.rectangle(image, (0, h - height_px), (w - 1, h - 1), (40, 40, 40), -1)
    cv2.rectangle(image, (0, h - height_px), (int(frac * (w - 1)), h - 1), (0, 200, 0), -1)
    if label:
        cv2.putText(image, label, (6, h - 4), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
    return image
