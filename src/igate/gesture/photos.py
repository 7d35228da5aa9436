"""Real MediaPipe landmarks from hand photos, for small training sets (the demo).

Each photo is turned into several real views — rotations (multiples of 90° exactly,
other angles by an affine warp on an enlarged canvas), rescales, and placements on a
plain canvas of the stream's size — and MediaPipe Hands (static-image mode: the views
are unrelated images, tracking across them would be wrong) is run on every view.  The
landmarks are MediaPipe's own output on a real image, never perturbed coordinates.

Rotation convention: ``rotation_deg`` is counter-clockwise as seen on screen, so
rotating ``pointing_up.jpg`` by +90 makes the finger point to the image's left
(``LEFT``), −90 to the right (``RIGHT``), 180 down (``DOWN``).

``bundled_hand_photos()`` lists the photos shipped in ``igate/assets/hands`` (see the
ATTRIBUTION.md there) so the product never needs the shared test-data folder.
"""

from __future__ import annotations

from igate.errors import UserError

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable, Sequence

import cv2
import numpy as np

from igate.gesture.dataset import Session
from igate.perception._mp import PerceptionError
from igate.perception.types import Frame

ASSET_DIR = Path(__file__).resolve().parent.parent / "assets" / "hands"


class PhotoError(UserError, ValueError):
    pass


@dataclass(frozen=True)
class PhotoLandmarks:
    source: str
    rotation_deg: float
    scale: float
    position_norm: tuple[float, float] | None  # centre on the canvas, or None (no canvas)
    landmarks_norm: np.ndarray  # (21, 3), normalised to the view's image
    handedness: str
    score: float
    image_wh_px: tuple[int, int]


def bundled_hand_photos() -> dict[str, Path]:
    """name → path of the photos bundled with IGate (``pointing_up``, ``victory``)."""
    return {p.stem: p for p in sorted(ASSET_DIR.glob("*.jpg"))}


def rotate_image(image_bgr: np.ndarray, rotation_deg: float) -> np.ndarray:
    """Rotate counter-clockwise (on screen) by ``rotation_deg``; the canvas grows to keep every pixel."""
    r = float(rotation_deg) % 360.0
    if r == 0.0:
        return image_bgr.copy()
    exact = {90.0: cv2.ROTATE_90_COUNTERCLOCKWISE, 180.0: cv2.ROTATE_180, 270.0: cv2.ROTATE_90_CLOCKWISE}
    if r in exact:
        return cv2.rotate(image_bgr, exact[r])
    h, w = image_bgr.shape[:2]
    m = cv2.getRotationMatrix2D((w / 2.0, h / 2.0), r, 1.0)  # positive angle = counter-clockwise
    cos, sin = abs(m[0, 0]), abs(m[0, 1])
    nw, nh = int(np.ceil(h * sin + w * cos)), int(np.ceil(h * cos + w * sin))
    m[0, 2] += nw / 2.0 - w / 2.0
    m[1, 2] += nh / 2.0 - h / 2.0
    return cv2.warpAffine(image_bgr, m, (nw, nh), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


def place_on_canvas(
    image_bgr: np.ndarray, *, canvas_wh_px: tuple[int, int], scale: float, centre_norm: tuple[float, float],
    fill_bgr: tuple[int, int, int] = (128, 128, 128),
) -> np.ndarray:
    """Resize ``image_bgr`` so its height is ``scale`` x the canvas height and paste it centred at ``centre_norm`` (clipped)."""
    cw, ch = canvas_wh_px
    canvas = np.empty((ch, cw, 3), dtype=np.uint8)
    canvas[:] = fill_bgr
    h, w = image_bgr.shape[:2]
    nh = max(8, int(round(scale * ch)))
    nw = max(8, int(round(w * nh / h)))
    small = cv2.resize(image_bgr, (nw, nh), interpolation=cv2.INTER_AREA if nh < h else cv2.INTER_LINEAR)
    cx, cy = int(centre_norm[0] * cw), int(centre_norm[1] * ch)
    x0, y0 = cx - nw // 2, cy - nh // 2
    sx0, sy0 = max(0, -x0), max(0, -y0)
    dx0, dy0 = max(0, x0), max(0, y0)
    dx1, dy1 = min(cw, x0 + nw), min(ch, y0 + nh)
    if dx1 > dx0 and dy1 > dy0:
        canvas[dy0:dy1, dx0:dx1] = small[sy0 : sy0 + (dy1 - dy0), sx0 : sx0 + (dx1 - dx0)]
    return canvas


def _load(img: np.ndarray | str | os.PathLike[str]) -> tuple[str, np.ndarray]:
    if isinstance(img, np.ndarray):
        if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
            raise PhotoError(f"image array: expected H x W x 3 uint8 BGR, got {img.shape} {img.dtype}")
        return "<array>", img
    p = Path(img)
    arr = cv2.imread(str(p), cv2.IMREAD_COLOR)
    if arr is None:
        raise PhotoError(f"image {str(p)!r}: cannot read (missing or not an image)")
    return p.name, arr


def landmarks_from_images(
    images: Iterable[np.ndarray | str | os.PathLike[str]],
    *,
    rotations_deg: Sequence[float] = (0.0,),
    scales: Sequence[float] = (1.0,),
    canvas_wh_px: tuple[int, int] | None = None,
    positions_norm: Sequence[tuple[float, float]] = ((0.5, 0.5),),
    model_complexity: int = 1,
    min_detection_confidence: float = 0.5,
    on_miss: Callable[[str, float, float, tuple[float, float] | None], None] | None = None,
) -> list[PhotoLandmarks]:
    """MediaPipe landmarks for every (image, rotation, scale, position) view that shows a hand.

    Without ``canvas_wh_px`` a view is the rotated photo (``scales`` then resize it, which
    changes nothing in normalised units but the detector's input).  With it, the rotated
    photo is resized to ``scale`` x the canvas height and pasted at each position, so the
    landmarks are normalised to a stream-sized frame (e.g. the Tello's 960 x 720).
    Views without a hand are skipped (``on_miss(source, rotation, scale, position)`` is told).
    """
    from igate.perception.hands import HandDetector  # noqa: PLC0415

    out: list[PhotoLandmarks] = []
    loaded = [_load(i) for i in images]
    if not loaded:
        raise PhotoError("landmarks_from_images: no images given")
    with HandDetector(static_image_mode=True, max_num_hands=1, model_complexity=model_complexity,
                      min_detection_confidence=min_detection_confidence) as det:
        seq = 0
        for name, img in loaded:
            for rot in rotations_deg:
                rimg = rotate_image(img, rot)
                for sc in scales:
                    if not sc > 0:
                        raise PhotoError(f"scales: expected > 0, got {sc!r}")
                    views: list[tuple[tuple[float, float] | None, np.ndarray]]
                    if canvas_wh_px is None:
                        h, w = rimg.shape[:2]
                        views = [(None, rimg if sc == 1.0 else cv2.resize(rimg, (max(8, int(w * sc)), max(8, int(h * sc)))))]
                    else:
                        views = [(pos, place_on_canvas(rimg, canvas_wh_px=canvas_wh_px, scale=sc, centre_norm=pos)) for pos in positions_norm]
                    for pos, view in views:
                        try:
                            hands = det.detect(Frame(seq=seq, image_bgr=view, t_rx=float(seq), t_decoded=float(seq), decode_ms=0.0))
                        except PerceptionError as e:
                            raise PhotoError(f"{name}: {e}") from None
                        seq += 1
                        if not hands:
                            if on_miss is not None:
                                on_miss(name, float(rot), float(sc), pos)
                            continue
                        h0 = hands[0]
                        out.append(PhotoLandmarks(name, float(rot), float(sc), pos, h0.landmarks_norm, h0.handedness,
                                                  h0.score, (int(view.shape[1]), int(view.shape[0]))))
    return out


def session_from_photos(samples: Sequence[PhotoLandmarks], labels: Sequence[str], *, session_id: str, meta: dict | None = None) -> Session:
    """A :class:`Session` from photo landmarks (all views must share one image size, e.g. a canvas)."""
    if len(samples) != len(labels):
        raise PhotoError(f"session_from_photos: {len(samples)} samples but {len(labels)} labels")
    if not samples:
        raise PhotoError("session_from_photos: no samples (empty session)")
    sizes = {s.image_wh_px for s in samples}
    if len(sizes) != 1:
        raise PhotoError(f"session_from_photos: views have different image sizes {sorted(sizes)}; use canvas_wh_px")
    w, h = sizes.pop()
    m = {"session_id": session_id, "source": "photos", "background": "plain canvas", "illumination": "photo", "notes": "",
         "views": [{"source": s.source, "rotation_deg": s.rotation_deg, "scale": s.scale} for s in samples]}
    m.update(meta or {})
    n = len(samples)
    return Session(
        landmarks=np.stack([s.landmarks_norm for s in samples]), labels=np.asarray(labels), seq=np.arange(n),
        t_s=np.arange(n, dtype=float), image_w_px=w, image_h_px=h, handedness=np.array([s.handedness for s in samples]), meta=m,
    )
