"""Typed values that flow between the video link, perception, identity and control.

Coordinate spaces are named in the fields: ``*_norm`` is MediaPipe-normalised image
coordinates (x right, y down, both in [0, 1] of the frame, the camera's own
un-mirrored view); ``*_px`` is pixels.  Times are seconds on the injected
monotonic clock (``igate.clock``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


from igate.frames import Frame  # noqa: E402, F401  (re-exported: the frame contract lives in igate.frames)


@dataclass(frozen=True, slots=True)
class HandReading:
    """One hand from MediaPipe Hands."""

    landmarks_norm: np.ndarray  # (21, 3) float: x, y normalised to the image; z MediaPipe relative depth
    handedness: str  # "Left" | "Right" as MediaPipe labels it on the un-mirrored image
    score: float  # handedness score
    box_norm: tuple[float, float, float, float]  # landmark box (x_min, y_min, x_max, y_max)
    seq: int
    t_rx: float
    # The frame's (width, height) in px: normalised x and y are in different units unless
    # the frame is square, so angle and pixel-aspect features need it (issue 17: the SVM's
    # kinivi2d features and the rule's joint angles).  None: unknown (the consumer's default).
    image_wh_px: tuple[int, int] | None = None

    @property
    def box_area_norm(self) -> float:
        x0, y0, x1, y1 = self.box_norm
        return max(0.0, x1 - x0) * max(0.0, y1 - y0)


@dataclass(frozen=True, slots=True)
class FaceDetection:
    """One face from MediaPipe face detection (all faces of a frame are returned)."""

    box_norm: tuple[float, float, float, float]  # (x_min, y_min, width, height), normalised
    # 6 keypoints, normalised (x, y): right eye, left eye, nose tip, mouth centre,
    # right ear tragion, left ear tragion (MediaPipe order; "right" = the subject's right).
    keypoints_norm: np.ndarray  # (6, 2)
    score: float
    seq: int
    t_rx: float
    image_w_px: int
    image_h_px: int

    @property
    def box_px(self) -> tuple[float, float, float, float]:
        """(x, y, w, h) in pixels."""
        x, y, w, h = self.box_norm
        return (x * self.image_w_px, y * self.image_h_px, w * self.image_w_px, h * self.image_h_px)

    @property
    def keypoints_px(self) -> np.ndarray:
        return self.keypoints_norm * np.array([self.image_w_px, self.image_h_px], dtype=float)

    @property
    def area_frac(self) -> float:
        """rho_t: face-box area / frame area (the follower's controlled variable)."""
        _, _, w, h = self.box_norm
        return max(0.0, w) * max(0.0, h)

    @property
    def centre_norm(self) -> tuple[float, float]:
        x, y, w, h = self.box_norm
        return (x + w / 2.0, y + h / 2.0)


@dataclass(frozen=True, slots=True)
class StageResult:
    """What a throttled perception stage produced on one frame, with its cost."""

    ran: bool
    cost_ms: float | None  # None when the stage did not run (throttled): no latency sample
    hands: tuple[HandReading, ...] = field(default=())
    faces: tuple[FaceDetection, ...] = field(default=())
