"""Composites of real photographs of people: two or three people side by side, known answers.

Each source photo shows one person with a face and at least one hand.  MediaPipe Selfie
Segmentation (inside the mediapipe wheel) cuts the person out; the cut-out is scaled so its
face has a chosen width (people at the same depth) and pasted onto a grey canvas, back to
front, so a nearer person occludes a farther one.  Because every hand is detected on its own
person's cut-out first, the owner of every hand in a composite is known: the ground truth
for ``igate eval binding`` (:mod:`igate.analysis.binding_eval`) and the binding tests.

Offline and read-only: the photos are never written anywhere (they are public test data
given by the caller; the product never needs them).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Sequence

import cv2
import numpy as np

from igate.perception.types import FaceDetection, HandReading

__all__ = ["Composite", "Person", "Placement", "compose", "load_people", "place_hand_on_face", "place_side_by_side"]

CANVAS_WH = (1280, 720)
BACKGROUND = 128  # grey: no texture for a detector to find
# 100 px faces: hands (palm ~0.5 face width) stay large enough for MediaPipe Hands, and two
# people 8 face widths apart still fit the 1280 px canvas.
FACE_WIDTH_PX = 100.0


@dataclass(frozen=True)
class Person:
    """One source photo: the image, its person mask, its face and hands (source pixels)."""

    name: str
    image_bgr: np.ndarray
    mask: np.ndarray  # H x W float32 in [0, 1]
    face_centre_px: tuple[float, float]
    face_width_px: float
    wrists_px: tuple[tuple[float, float], ...]
    palms_px: tuple[float, ...]
    # per hand, its 21 landmarks (x, y) in source pixels; () where unknown (a hand is then judged by its wrist)
    hand_points_px: tuple[tuple[tuple[float, float], ...], ...] = ()


@dataclass(frozen=True)
class Placement:
    """A person on the canvas: canvas = source * scale + offset."""

    person: int  # index into the composite's people
    scale: float
    offset_px: tuple[float, float]

    def to_canvas(self, p: tuple[float, float]) -> tuple[float, float]:
        return (p[0] * self.scale + self.offset_px[0], p[1] * self.scale + self.offset_px[1])


#: A photo hand with more than this fraction of its landmarks under people pasted in front of it
#: is hidden (:meth:`Composite.hand_truth`).  Half: a hand whose palm and fingers show above a
#: front person's arm (its wrist behind it) is still detected and still its owner's.
HIDDEN_HAND_COVER = 0.5


@dataclass(frozen=True)
class Composite:
    image_bgr: np.ndarray
    people: tuple[Person, ...]
    placements: tuple[Placement, ...]  # back to front
    scenario: str  # "side_by_side" | "hand_on_face"
    distance_fw: float  # between the first two people's face centres, in face widths

    def face_truth(self) -> list[tuple[int, tuple[float, float], float]]:
        """(person index, face centre, face width) on the canvas."""
        return [(pl.person, pl.to_canvas(self.people[pl.person].face_centre_px),
                 self.people[pl.person].face_width_px * pl.scale) for pl in self.placements]

    def hand_truth(self, *, visible_only: bool = False) -> list[tuple[int, tuple[float, float], float]]:
        """(owner person index, wrist, palm length) on the canvas.

        ``visible_only``: leave out a hand the people pasted in front of it hide: more than
        :data:`HIDDEN_HAND_COVER` of its 21 landmarks under a front cut-out (alpha >= 0.5 there,
        as :func:`compose` blends it; its wrist alone where the landmarks are unknown).  Such a
        hand is not in the picture, so no detection can be it.  (Seen on the validation
        composites: a front person's raised hand drawn over a hand of the person behind, 0.2 fw
        apart; matching gave the visible hand's detection to the hidden hand's owner.)"""
        out = []
        for i, pl in enumerate(self.placements):
            p = self.people[pl.person]
            for k, (w, palm) in enumerate(zip(p.wrists_px, p.palms_px)):
                q = pl.to_canvas(w)
                if visible_only and self.hand_cover(i, k) > HIDDEN_HAND_COVER:
                    continue
                out.append((pl.person, q, palm * pl.scale))
        return out

    def hand_cover(self, placement: int, hand: int) -> float:
        """The fraction of hand ``hand`` of placement ``placement`` (its landmarks, or its wrist)
        that the people pasted in front of it cover."""
        pl = self.placements[placement]
        p = self.people[pl.person]
        pts = p.hand_points_px[hand] if hand < len(p.hand_points_px) else (p.wrists_px[hand],)
        fronts = self.placements[placement + 1:]
        if not fronts:
            return 0.0
        return sum(any(self._covers(f, pl.to_canvas(pt)) for f in fronts) for pt in pts) / len(pts)

    def _covers(self, pl: Placement, q: tuple[float, float]) -> bool:
        """Does placement ``pl``'s cut-out cover canvas point ``q`` (alpha >= 0.5: mask >= 0.5)?"""
        m = self.people[pl.person].mask
        x = int(round((q[0] - pl.offset_px[0]) / pl.scale))
        y = int(round((q[1] - pl.offset_px[1]) / pl.scale))
        return 0 <= y < m.shape[0] and 0 <= x < m.shape[1] and float(m[y, x]) >= 0.5


def _palm(h: HandReading, wh: tuple[int, int]) -> float:
    lm = h.landmarks_norm
    return float(math.hypot((lm[9, 0] - lm[0, 0]) * wh[0], (lm[9, 1] - lm[0, 1]) * wh[1]))


def load_people(paths: Iterable[Path], *, face_detector: Any, hand_detector: Any, segmenter: Any) -> list[Person]:
    """The usable photos: exactly one face, at least one hand on the person's cut-out.

    ``hand_detector`` must be a static-image detector; ``segmenter`` a
    ``mp.solutions.selfie_segmentation.SelfieSegmentation``.
    """
    from igate.perception.types import Frame  # noqa: PLC0415

    people = []
    for p in sorted(paths):
        img = cv2.imread(str(p), cv2.IMREAD_COLOR)
        if img is None or min(img.shape[:2]) < 64:
            continue
        h, w = img.shape[:2]
        mask = segmenter.process(cv2.cvtColor(img, cv2.COLOR_BGR2RGB)).segmentation_mask.astype(np.float32)
        cut = np.where((mask > 0.5)[..., None], img, BACKGROUND).astype(np.uint8)
        frame = Frame(seq=0, image_bgr=cut, t_rx=0.0, t_decoded=0.0, decode_ms=0.0)
        faces: list[FaceDetection] = face_detector.detect(frame)
        hands: list[HandReading] = hand_detector.detect(frame)
        if len(faces) != 1 or not hands:
            continue
        x, y, fw, fh = faces[0].box_px
        people.append(Person(
            name=p.name, image_bgr=img, mask=mask, face_centre_px=(x + fw / 2, y + fh / 2), face_width_px=fw,
            wrists_px=tuple((float(hh.landmarks_norm[0, 0] * w), float(hh.landmarks_norm[0, 1] * h)) for hh in hands),
            palms_px=tuple(_palm(hh, (w, h)) for hh in hands),
            hand_points_px=tuple(tuple((float(x * w), float(y * h)) for x, y in hh.landmarks_norm[:, :2]) for hh in hands),
        ))
    return people


def compose(people: Sequence[Person], placements: Sequence[Placement], *, scenario: str, distance_fw: float,
            canvas_wh: tuple[int, int] = CANVAS_WH) -> Composite:
    """Paste the people back to front (``placements`` order) onto a grey canvas."""
    W, H = canvas_wh
    canvas = np.full((H, W, 3), BACKGROUND, np.float32)
    for pl in placements:
        p = people[pl.person]
        sh, sw = p.image_bgr.shape[:2]
        nw, nh = max(1, int(round(sw * pl.scale))), max(1, int(round(sh * pl.scale)))
        img = cv2.resize(p.image_bgr, (nw, nh), interpolation=cv2.INTER_AREA).astype(np.float32)
        m = cv2.resize(p.mask, (nw, nh), interpolation=cv2.INTER_LINEAR)
        m = np.clip((m - 0.3) / 0.4, 0.0, 1.0)[..., None]  # soft edge around the 0.5 contour
        ox, oy = int(round(pl.offset_px[0])), int(round(pl.offset_px[1]))
        x0, y0, x1, y1 = max(0, ox), max(0, oy), min(W, ox + nw), min(H, oy + nh)
        if x1 <= x0 or y1 <= y0:
            continue
        src = img[y0 - oy:y1 - oy, x0 - ox:x1 - ox]
        a = m[y0 - oy:y1 - oy, x0 - ox:x1 - ox]
        canvas[y0:y1, x0:x1] = a * src + (1 - a) * canvas[y0:y1, x0:x1]
    return Composite(image_bgr=canvas.astype(np.uint8), people=tuple(people), placements=tuple(placements),
                     scenario=scenario, distance_fw=float(distance_fw))


def _placement_for(person: Person, idx: int, *, face_width_px: float, face_centre_px: tuple[float, float]) -> Placement:
    s = face_width_px / person.face_width_px
    return Placement(person=idx, scale=s, offset_px=(face_centre_px[0] - person.face_centre_px[0] * s,
                                                     face_centre_px[1] - person.face_centre_px[1] * s))


def place_side_by_side(people: Sequence[Person], *, distance_fw: float, face_width_px: float = FACE_WIDTH_PX,
                       canvas_wh: tuple[int, int] = CANVAS_WH, front: int = 1,
                       rise_fw: Sequence[float] | None = None) -> Composite:
    """Two or three people side by side, faces ``distance_fw`` face widths apart horizontally, same face width.

    ``front`` is the index of the person pasted last (nearest: occludes the others).
    ``rise_fw``: per person, how far her face sits above the line (face widths; a taller person,
    or one standing nearer the camera's height); None: all on one line.  The composite's
    ``distance_fw`` is then the distance between the first two face centres.
    """
    W, H = canvas_wh
    n = len(people)
    rise = [0.0] * n if rise_fw is None else [float(r) for r in rise_fw]
    if len(rise) != n:
        raise ValueError(f"rise_fw: expected {n} values, got {len(rise)}")
    span = (n - 1) * distance_fw * face_width_px
    x_first = W / 2 - span / 2
    cy = H * 0.3
    pls = [_placement_for(p, i, face_width_px=face_width_px,
                          face_centre_px=(x_first + i * distance_fw * face_width_px, cy - rise[i] * face_width_px))
           for i, p in enumerate(people)]
    order = [pl for i, pl in enumerate(pls) if i != front] + [pls[front]]
    d = math.hypot(distance_fw, rise[1] - rise[0]) if n > 1 else distance_fw
    return compose(people, order, scenario="side_by_side", distance_fw=d, canvas_wh=canvas_wh)


def place_hand_on_face(people: Sequence[Person], *, face_width_px: float = FACE_WIDTH_PX, hand: int = 0,
                       canvas_wh: tuple[int, int] = CANVAS_WH) -> Composite:
    """Person 1 holds her hand ``hand`` in front of person 0's face (person 1 in front).

    Person 1 is placed so that her wrist lies one face width below person 0's face centre,
    on the side of her own face (the hand covers the lower face and chin, as when someone
    gestures across another's face).
    """
    W, H = canvas_wh
    a, b = people[0], people[1]
    ca = (W / 2, H * 0.3)
    pa = _placement_for(a, 0, face_width_px=face_width_px, face_centre_px=ca)
    s = face_width_px / b.face_width_px
    wx, wy = b.wrists_px[hand]
    fx, fy = b.face_centre_px
    target = (ca[0], ca[1] + 1.0 * face_width_px)
    offset = (target[0] - wx * s, target[1] - wy * s)
    pb = Placement(person=1, scale=s, offset_px=offset)
    cb = pb.to_canvas((fx, fy))
    d = abs(cb[0] - ca[0]) / face_width_px
    return compose(people[:2], [pa, pb], scenario="hand_on_face", distance_fw=d, canvas_wh=canvas_wh)
