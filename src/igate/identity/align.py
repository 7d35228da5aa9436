"""Face crops: dlib 5-point chips, ArcFace similarity alignment, the paper's padded crop.

All functions take the full RGB uint8 frame and pixel-space geometry and return a
square RGB uint8 chip.  Numbers (``shared/notes/face-verification.md``):

* MediaPipe's face box is ~1.10x dlib's HOG box with the same centre, and dlib's
  5-point predictor was trained on HOG boxes: shrink the MediaPipe box by 1/1.1
  before running the predictor.  Then ``dlib.get_face_chip(img, shape, 150, 0.25)``,
  which is exactly what ``compute_face_descriptor(img, shape)`` uses internally.
* ArcFace (insightface) aligns five points onto a fixed 112x112 template.  MediaPipe
  gives six keypoints (eyes, nose tip, mouth centre, ears) and no mouth corners, so we
  fit eyes + nose + mouth centre against the template's mouth-corner midpoint with a
  least-squares similarity transform (rotation, uniform scale, translation; Umeyama).
* The paper's unaligned crop: the box grown by a margin on every side, clipped to the
  frame, resized (no alignment).  Kept only to reproduce the paper's numbers (its
  unaligned crops cost 8-34% EER with an ArcFace-class model against 0% aligned).
"""

from __future__ import annotations

import cv2
import numpy as np

from igate.identity.embedder import CropError, check_image_rgb

# insightface's arcface_dst (112x112): right eye, left eye (subject's; image-left first),
# nose tip, right mouth corner, left mouth corner.
ARCFACE_TEMPLATE_112 = np.array(
    [
        [38.2946, 51.6963],
        [73.5318, 51.5014],
        [56.0252, 71.7366],
        [41.5493, 92.3655],
        [70.7299, 92.2041],
    ],
    dtype=np.float64,
)

# Template targets for MediaPipe keypoints 0..3 (right eye, left eye, nose tip, mouth
# centre): the mouth centre maps to the midpoint of the template's mouth corners.
MEDIAPIPE_TO_ARCFACE_112 = np.vstack([ARCFACE_TEMPLATE_112[:3], ARCFACE_TEMPLATE_112[3:].mean(axis=0)])

# MediaPipe box / dlib HOG box, same centre (measured).
MEDIAPIPE_OVER_DLIB_BOX = 1.10

DLIB_CHIP_PX = 150
DLIB_CHIP_PADDING = 0.25


def _check_box(box_px: tuple[float, float, float, float], image_shape: tuple[int, ...]) -> tuple[float, float, float, float]:
    x, y, w, h = (float(v) for v in box_px)
    if not all(np.isfinite([x, y, w, h])) or w <= 1.0 or h <= 1.0:
        raise CropError(f"face box (x, y, w, h) px must be finite with w, h > 1 px, got {box_px}")
    H, W = image_shape[:2]
    if x + w <= 0 or y + h <= 0 or x >= W or y >= H:
        raise CropError(f"face box {box_px} px lies outside the {W}x{H} image")
    return x, y, w, h


def dlib_rectangle_for_box(box_px: tuple[float, float, float, float], *, box_scale: float = 1.0 / MEDIAPIPE_OVER_DLIB_BOX):
    """The dlib.rectangle the 5-point predictor expects for a MediaPipe (x, y, w, h) px box."""
    import dlib

    x, y, w, h = (float(v) for v in box_px)
    cx, cy = x + w / 2.0, y + h / 2.0
    hw, hh = w * box_scale / 2.0, h * box_scale / 2.0
    return dlib.rectangle(int(round(cx - hw)), int(round(cy - hh)), int(round(cx + hw)), int(round(cy + hh)))


def dlib_aligned_chip(
    image_rgb: np.ndarray,
    box_px: tuple[float, float, float, float],
    shape_predictor,
    *,
    size_px: int = DLIB_CHIP_PX,
    padding: float = DLIB_CHIP_PADDING,
    box_scale: float = 1.0 / MEDIAPIPE_OVER_DLIB_BOX,
) -> np.ndarray:
    """5-point aligned dlib chip (size_px x size_px RGB) for a MediaPipe box."""
    import dlib

    img = check_image_rgb(image_rgb)
    _check_box(box_px, img.shape)
    shape = shape_predictor(img, dlib_rectangle_for_box(box_px, box_scale=box_scale))
    chip = dlib.get_face_chip(img, shape, size=size_px, padding=padding)
    return np.ascontiguousarray(np.asarray(chip, dtype=np.uint8))


def similarity_transform(src_pts: np.ndarray, dst_pts: np.ndarray) -> np.ndarray:
    """Least-squares similarity (rotation, uniform scale, translation) mapping src -> dst.

    Umeyama (1991) without reflection.  Returns the 2x3 matrix M with
    ``dst ~= M[:, :2] @ src + M[:, 2]``.  Needs >= 2 distinct points.
    """
    src = np.asarray(src_pts, dtype=np.float64)
    dst = np.asarray(dst_pts, dtype=np.float64)
    if src.shape != dst.shape or src.ndim != 2 or src.shape[1] != 2 or src.shape[0] < 2:
        raise CropError(f"similarity_transform: expected two (n>=2, 2) point sets, got {src.shape} and {dst.shape}")
    if not (np.all(np.isfinite(src)) and np.all(np.isfinite(dst))):
        raise CropError("similarity_transform: keypoints must be finite")
    mu_s, mu_d = src.mean(axis=0), dst.mean(axis=0)
    s0, d0 = src - mu_s, dst - mu_d
    var_s = (s0**2).sum() / len(src)
    if var_s < 1e-9:
        raise CropError("similarity_transform: source keypoints coincide")
    cov = d0.T @ s0 / len(src)
    U, S, Vt = np.linalg.svd(cov)
    D = np.eye(2)
    if np.linalg.det(U) * np.linalg.det(Vt) < 0:
        D[1, 1] = -1.0  # no reflection
    R = U @ D @ Vt
    scale = float(np.trace(np.diag(S) @ D) / var_s)
    t = mu_d - scale * R @ mu_s
    return np.hstack([scale * R, t[:, None]])


def arcface_aligned_chip(image_rgb: np.ndarray, keypoints_px: np.ndarray, *, size_px: int = 112) -> np.ndarray:
    """ArcFace-template chip from MediaPipe's 6 keypoints (px); only the first 4 are used."""
    img = check_image_rgb(image_rgb)
    kp = np.asarray(keypoints_px, dtype=np.float64)
    if kp.ndim != 2 or kp.shape[0] < 4 or kp.shape[1] != 2:
        raise CropError(f"keypoints_px: expected MediaPipe's (6, 2) face keypoints, got shape {kp.shape}")
    dst = MEDIAPIPE_TO_ARCFACE_112 * (size_px / 112.0)
    M = similarity_transform(kp[:4], dst)
    chip = cv2.warpAffine(img, M, (size_px, size_px), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    return np.ascontiguousarray(chip)


def padded_crop(
    image_rgb: np.ndarray, box_px: tuple[float, float, float, float], *, margin: float, size_px: int
) -> np.ndarray:
    """The paper's unaligned crop: the box grown by ``margin`` x its size on each side,
    clipped to the frame, resized to size_px x size_px (aspect not preserved)."""
    img = check_image_rgb(image_rgb)
    x, y, w, h = _check_box(box_px, img.shape)
    H, W = img.shape[:2]
    x0 = int(np.floor(max(0.0, x - margin * w)))
    y0 = int(np.floor(max(0.0, y - margin * h)))
    x1 = int(np.ceil(min(float(W), x + w + margin * w)))
    y1 = int(np.ceil(min(float(H), y + h + margin * h)))
    if x1 - x0 < 2 or y1 - y0 < 2:
        raise CropError(f"face box {box_px} px leaves no pixels inside the {W}x{H} image")
    crop = img[y0:y1, x0:x1]
    return np.ascontiguousarray(cv2.resize(crop, (size_px, size_px), interpolation=cv2.INTER_AREA))


def sharpness_laplacian_var(chip_rgb: np.ndarray) -> float:
    """Variance of the Laplacian of the grey chip: the enrolment sharpness measure
    (blurred or flat crops score low; a sharp 150 px face chip is typically > 50)."""
    grey = cv2.cvtColor(np.ascontiguousarray(chip_rgb), cv2.COLOR_RGB2GRAY)
    return float(cv2.Laplacian(grey, cv2.CV_64F).var())
