"""Gesture feature vectors computed from MediaPipe hand landmarks.

Variants (``features_for(variant, ...)``; the artifact records which one a model uses):

``image``
    The paper's Eq. 1: ``f_t = [x_1, y_1, z_1, ..., x_21, y_21, z_21]`` in MediaPipe
    image-normalised coordinates, 63 values.  Invariant to nothing; in particular not to
    hand size, which the paper found the strongest predictor of cross-session transfer.
``scale_invariant``
    Wrist-relative (``p_i - p_0``, all three axes) divided by :func:`palm_length`, 63
    values.  With ``mirror_left`` a hand MediaPipe labels "Left" has its x negated so
    both hands share one feature space (a left hand is a mirrored right hand).
``kinivi2d``
    The Kazuhito00/kinivi ``keypoint.csv`` convention, 42 values: (x, y) in pixels
    relative to the wrist, divided by the row's max |value|.  It needs the image size
    because pixel aspect matters (normalised x and y are in different units unless the
    frame is square).  IGate computes it on the camera's own un-mirrored view; the
    importer un-mirrors kinivi rows to match (see ``igate.gesture.importers``).

Landmarks are a ``(21, 3)`` array; x right, y down, both normalised to the frame.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from igate.errors import UserError

N_LANDMARKS = 21
WRIST = 0
INDEX_MCP = 5
INDEX_TIP = 8
MIDDLE_MCP = 9

FEATURE_VARIANTS: tuple[str, ...] = ("image", "scale_invariant", "kinivi2d")
FEATURE_DIMS: dict[str, int] = {"image": 63, "scale_invariant": 63, "kinivi2d": 42}

Variant = Literal["image", "scale_invariant", "kinivi2d"]

# Palm lengths below this (normalised units, ~0.6 px on a 960-px frame) are a
# degenerate hand: dividing by it would blow features up by >1000x.
_MIN_PALM_LENGTH = 1e-3


class FeatureError(UserError, ValueError):
    """Landmarks or a feature variant that cannot be turned into features."""


def _check_landmarks(landmarks: np.ndarray, *, name: str = "landmarks_norm") -> np.ndarray:
    arr = np.asarray(landmarks, dtype=np.float64)
    if arr.shape != (N_LANDMARKS, 3):
        raise FeatureError(f"{name}: expected shape (21, 3) (x, y, z per MediaPipe landmark), got {arr.shape}")
    if not np.all(np.isfinite(arr[:, :2])):
        raise FeatureError(f"{name}: x/y contain NaN or inf")
    return arr


def image_features(landmarks_norm: np.ndarray) -> np.ndarray:
    """The paper's f_t (Eq. 1): the 21 landmarks flattened as x, y, z triples, shape (63,)."""
    arr = _check_landmarks(landmarks_norm)
    if not np.all(np.isfinite(arr[:, 2])):
        raise FeatureError("landmarks_norm: z is NaN (2-D data, e.g. a kinivi import): use feature variant 'kinivi2d'")
    return arr.reshape(-1).copy()


def palm_length(landmarks_norm: np.ndarray) -> float:
    """Hand scale: the 2-D distance wrist (0) → middle-finger MCP (9), normalised image units.

    x/y only: MediaPipe's z is a relative depth estimate with its own noise and no fixed
    unit, so it would add noise to the very quantity used to compare sessions' hand scale.
    """
    arr = _check_landmarks(landmarks_norm)
    return float(np.hypot(*(arr[MIDDLE_MCP, :2] - arr[WRIST, :2])))


def scale_invariant_features(landmarks_norm: np.ndarray, *, handedness: str, mirror_left: bool) -> np.ndarray:
    """Wrist-relative landmarks divided by :func:`palm_length`, shape (63,).

    ``mirror_left`` negates x for hands labelled "Left" (MediaPipe's label on the
    un-mirrored image), mapping them onto the right-hand feature space.
    """
    arr = _check_landmarks(landmarks_norm)
    if not np.all(np.isfinite(arr[:, 2])):
        raise FeatureError("landmarks_norm: z is NaN (2-D data): use feature variant 'kinivi2d'")
    if handedness not in ("Left", "Right", "Unknown"):
        raise FeatureError(f"handedness: expected 'Left', 'Right' or 'Unknown', got {handedness!r}")
    scale = palm_length(arr)
    if scale < _MIN_PALM_LENGTH:
        raise FeatureError(f"landmarks_norm: palm length {scale:.2e} is degenerate (< {_MIN_PALM_LENGTH})")
    rel = (arr - arr[WRIST]) / scale
    if mirror_left and handedness == "Left":
        rel[:, 0] = -rel[:, 0]
    return rel.reshape(-1)


def kinivi2d_features(landmarks_norm: np.ndarray, *, image_wh_px: tuple[int, int]) -> np.ndarray:
    """The kinivi convention on the un-mirrored view: wrist-relative (x, y) px / max |value|, (42,)."""
    arr = _check_landmarks(landmarks_norm)
    w, h = image_wh_px
    if not (w > 0 and h > 0):
        raise FeatureError(f"image_wh_px: expected positive (width, height), got {image_wh_px!r}")
    rel = (arr[:, :2] - arr[WRIST, :2]) * np.array([float(w), float(h)])
    peak = float(np.max(np.abs(rel)))
    if peak <= 0.0:
        raise FeatureError("landmarks_norm: all points coincide with the wrist (max |value| is 0)")
    return (rel / peak).reshape(-1)


#: The four segments of each digit as landmark chains from the wrist (MediaPipe indices).
DIGIT_CHAINS: dict[str, tuple[int, int, int, int, int]] = {
    "thumb": (WRIST, 1, 2, 3, 4),
    "index": (WRIST, 5, 6, 7, 8),
    "middle": (WRIST, 9, 10, 11, 12),
    "ring": (WRIST, 13, 14, 15, 16),
    "pinky": (WRIST, 17, 18, 19, 20),
}
_DIGITS = tuple(DIGIT_CHAINS)
_CHAIN_IDX = np.array([DIGIT_CHAINS[d] for d in _DIGITS], dtype=np.int64)  # (5, 5)


def digit_joint_angles_deg(landmarks_norm: np.ndarray, *, image_wh_px: tuple[int, int] | None) -> np.ndarray:
    """The three joint angles of each digit, degrees, shape (5, 3): rows thumb, index, middle,
    ring, pinky; columns the MCP, PIP and DIP joints (thumb: CMC→MCP, MCP, IP), each the angle
    between consecutive segments of the chain (0° = straight).  See :func:`digit_flexion_deg`
    (their row sums) for the units and the invariances.
    """
    arr = _check_landmarks(landmarks_norm)
    w, h = (1.0, 1.0) if image_wh_px is None else (float(image_wh_px[0]), float(image_wh_px[1]))
    if not (w > 0 and h > 0):
        raise FeatureError(f"image_wh_px: expected positive (width, height), got {image_wh_px!r}")
    p = arr * np.array([w, h, w])
    if not np.all(np.isfinite(p[:, 2])):
        p[:, 2] = 0.0
    chain = p[_CHAIN_IDX]  # (5, 5, 3)
    seg = np.diff(chain, axis=1)  # (5, 4, 3)
    a, b = seg[:, :-1], seg[:, 1:]
    na = np.sqrt(np.einsum("dsk,dsk->ds", a, a))
    nb = np.sqrt(np.einsum("dsk,dsk->ds", b, b))
    cos = np.einsum("dsk,dsk->ds", a, b) / np.maximum(na * nb, 1e-12)
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def digit_flexion_deg(landmarks_norm: np.ndarray, *, image_wh_px: tuple[int, int] | None) -> np.ndarray:
    """Total flexion of each digit, degrees, shape (5,): thumb, index, middle, ring, pinky.

    A digit is the chain wrist → MCP → PIP → DIP → tip (thumb: wrist → CMC → MCP → IP →
    tip); its flexion is the sum of the three angles between consecutive segments
    (0° = a straight digit in line with its metacarpal, ~180°+ = curled into the palm).
    Angles are invariant to scale and to in-plane rotation, so the same pose reads the
    same at any distance and tilt.  Points are taken in pixel units (x·W, y·H, z·W:
    MediaPipe's z has x's scale) because normalised x and y differ in unit unless the
    frame is square; ``image_wh_px=None`` treats the frame as square.  Without a finite
    z (2-D imports) the angles are taken in the image plane.
    """
    return digit_joint_angles_deg(landmarks_norm, image_wh_px=image_wh_px).sum(axis=1)


def features_for(
    variant: str,
    landmarks: np.ndarray,
    handedness: str,
    mirror_left: bool,
    *,
    image_wh_px: tuple[int, int] | None = None,
) -> np.ndarray:
    """Dispatch on the feature variant name (as recorded in an artifact's metadata).

    ``image_wh_px`` is required for ``kinivi2d`` only.
    """
    if variant == "image":
        return image_features(landmarks)
    if variant == "scale_invariant":
        return scale_invariant_features(landmarks, handedness=handedness, mirror_left=mirror_left)
    if variant == "kinivi2d":
        if image_wh_px is None:
            raise FeatureError("feature variant 'kinivi2d' needs image_wh_px (the frame's width, height in px)")
        return kinivi2d_features(landmarks, image_wh_px=image_wh_px)
    raise FeatureError(f"unknown feature variant {variant!r}; expected one of {', '.join(FEATURE_VARIANTS)}")


def features_matrix(
    variant: str,
    landmarks: np.ndarray,
    handedness: "np.ndarray | list[str] | str",
    mirror_left: bool,
    *,
    image_wh_px: tuple[int, int] | None = None,
) -> np.ndarray:
    """:func:`features_for` over ``landmarks`` (n, 21, 3), returning (n, dim)."""
    lms = np.asarray(landmarks, dtype=np.float64)
    if lms.ndim != 3 or lms.shape[1:] != (N_LANDMARKS, 3):
        raise FeatureError(f"landmarks: expected shape (n, 21, 3), got {lms.shape}")
    n = lms.shape[0]
    hands = [handedness] * n if isinstance(handedness, str) else list(handedness)
    if len(hands) != n:
        raise FeatureError(f"handedness: expected {n} entries, got {len(hands)}")
    dim = FEATURE_DIMS.get(variant)
    if dim is None:
        raise FeatureError(f"unknown feature variant {variant!r}; expected one of {', '.join(FEATURE_VARIANTS)}")
    out = np.empty((n, dim), dtype=np.float64)
    for i in range(n):
        out[i] = features_for(variant, lms[i], hands[i], mirror_left, image_wh_px=image_wh_px)
    return out
