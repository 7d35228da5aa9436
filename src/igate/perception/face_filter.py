"""Face detections that are really hands are not embedded (issue 17, item 6).

MediaPipe's face detector fires on hands now and then (5 of 51 face frames of a face-less
hand video in the issue; on the face-less ``thumbs_down.jpg`` sample it finds a "face"
of score 0.63 whose centre lies inside the hand's landmark box).  Embedding such a box
costs embedder time and gives dlib an impostor-range score (cosine 0.84-0.87) — harmless
for the gate only while the threshold holds, and it inflates the face counts.  A pure
filter, applied before faces are handed to the embedder:

``on_hand``
    the face box's **centre** lies inside the landmark box of a hand seen at most
    ``max_hand_age_s`` earlier (hands and faces run on different frames: hands on even,
    faces on odd consumed frames, so the latest hand is one frame, ~33-67 ms, older).
    A face merely **touching** or overlapping a hand (the operator gesturing beside her
    face, a hand on the forehead) keeps its centre outside the hand box and is kept,
    so the gate is re-verified while she gestures.
``geometry``
    the six MediaPipe face keypoints (eyes, nose tip, mouth, ears) do not look like a
    face: eye distance outside [``min_eye_frac``, ``max_eye_frac``] of the box width,
    the nose farther than ``max_nose_eye_ratio`` eye distances from the eyes' midpoint,
    the mouth not farther from the eyes than the nose, or an eye/nose/mouth keypoint
    outside the box grown by 10%.  Chosen on the 29 faces MediaPipe detects in the
    shared public photos (HaGRID, Google and mediapipe-samples photos, Grace Hopper):
    eye distance 0.19-0.45 of the box, nose 0.42-1.55 eye distances, mouth always
    farther than the nose; a false detection on a HaGRID palm crop has 0.10 and 1.81.

Rejected detections are counted per reason (``frames.faces_rejected`` in the run log).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from igate.config import PerceptionConfig
from igate.perception.types import FaceDetection, HandReading

ON_HAND = "on_hand"
GEOMETRY = "geometry"


@dataclass(frozen=True)
class FaceFilterParams:
    max_hand_age_s: float = 0.2
    min_eye_frac: float = 0.15
    max_eye_frac: float = 0.70
    max_nose_eye_ratio: float = 1.6

    @classmethod
    def from_config(cls, cfg: PerceptionConfig) -> "FaceFilterParams":
        """From a :class:`igate.config.PerceptionConfig`."""
        return cls(max_hand_age_s=cfg.face_on_hand_max_age_s, min_eye_frac=cfg.face_min_eye_dist_frac,
                   max_eye_frac=cfg.face_max_eye_dist_frac, max_nose_eye_ratio=cfg.face_max_nose_eye_ratio)


@dataclass(frozen=True)
class FaceFilterResult:
    kept: tuple[FaceDetection, ...]
    rejected: dict[str, int]  # reason -> count

    @property
    def n_rejected(self) -> int:
        return sum(self.rejected.values())


def centre_in_hand(face: FaceDetection, hand: HandReading) -> bool:
    x, y, w, h = face.box_norm
    cx, cy = x + w / 2.0, y + h / 2.0
    x0, y0, x1, y1 = hand.box_norm
    return x0 <= cx <= x1 and y0 <= cy <= y1


def plausible_face_geometry(face: FaceDetection, params: FaceFilterParams = FaceFilterParams()) -> bool:
    """The six keypoints look like a face (module docstring); in pixels, so aspect does not matter."""
    kp = np.asarray(face.keypoints_px, dtype=np.float64)
    if kp.shape != (6, 2) or not np.all(np.isfinite(kp)):
        return False
    x, y, w, h = face.box_px
    if not (w > 0 and h > 0):
        return False
    r_eye, l_eye, nose, mouth = kp[0], kp[1], kp[2], kp[3]
    eye_d = float(np.hypot(*(l_eye - r_eye)))
    if not params.min_eye_frac * w <= eye_d <= params.max_eye_frac * w:
        return False
    mid = (l_eye + r_eye) / 2.0
    nose_d = float(np.hypot(*(nose - mid)))
    mouth_d = float(np.hypot(*(mouth - mid)))
    if nose_d > params.max_nose_eye_ratio * eye_d or mouth_d <= nose_d:
        return False
    inner = kp[:4]
    mx, my = 0.1 * w, 0.1 * h
    return bool(np.all((inner[:, 0] >= x - mx) & (inner[:, 0] <= x + w + mx)
                       & (inner[:, 1] >= y - my) & (inner[:, 1] <= y + h + my)))


def filter_faces(
    faces: Sequence[FaceDetection], hands: Sequence[HandReading], *, params: FaceFilterParams = FaceFilterParams(),
) -> FaceFilterResult:
    """Faces to embed, and the rejected ones counted by reason.  Pure.

    ``hands``: the latest hand readings; those older than ``params.max_hand_age_s`` before
    a face's own frame time are ignored for it (a hand that has moved away).
    """
    kept: list[FaceDetection] = []
    rejected = {ON_HAND: 0, GEOMETRY: 0}
    for f in faces:
        near = [h for h in hands if -1e-9 <= f.t_rx - h.t_rx <= params.max_hand_age_s]
        if any(centre_in_hand(f, h) for h in near):
            rejected[ON_HAND] += 1
        elif not plausible_face_geometry(f, params):
            rejected[GEOMETRY] += 1
        else:
            kept.append(f)
    return FaceFilterResult(kept=tuple(kept), rejected={k: v for k, v in rejected.items() if v})
