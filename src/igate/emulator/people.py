"""Whole people for the emulator: upper-body photo cut-outs whose arm can be posed.

A :class:`PersonPhoto` is one real photograph of one person (face, shoulders, the
gesturing arm and its hand), cut out of its background (alpha from MediaPipe
selfie segmentation, plus the hand's landmark hull so no finger is lost) and
shipped under ``igate/assets/people/`` with the landmarks measured once on it
(``people.json``: MediaPipe face detection model 1, Hands static mode, Pose model 1,
all legacy 0.10.14).  It is staged life size: the photo's width in metres follows
from its face box (``FACE_BOX_WIDTH_M`` = 0.16 m, see :mod:`igate.emulator.camera`),
so the hand in the same photo is life size at the same depth as the face: the
relation binding judges (hand size against face size, wrist within reach of the
face, the pose model's wrist on the hand's wrist) is the photograph's own.

Posing the arm (:class:`ArmPose`) is a 2-D articulation of the photo, not a new
photo: the gesturing forearm (a band around the elbow->wrist segment) with its
hand is cut from the body layer and rotated rigidly about the **elbow**
(``elbow_deg``); the hand (beyond the wrist, inside its landmark box) is rotated a
further ``wrist_deg`` about the **wrist**; ``mirror`` flips the posed person left
to right (the same person photographed pointing with her other arm: a mirrored
face scores cosine 0.991 against the unmirrored one with dlib, far above
tau_on = 0.95).  Angles are counter-clockwise as seen by the camera (OpenCV's
convention).  The elbow stays where the photo has it, so the hand is always at
the end of her own forearm.  The body layer keeps the upper arm; where the
forearm used to be in front of the background becomes transparent.
"""

from __future__ import annotations

import functools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from igate.emulator.camera import Billboard, face_billboard, life_size_width_m

__all__ = ["PEOPLE_DIR", "ArmPose", "Person", "PersonPhoto", "hand_affine", "load_person", "person_names", "pose_image"]

PEOPLE_DIR = Path(__file__).resolve().parent.parent / "assets" / "people"

#: Half-width of the forearm band cut out for posing, as a fraction of the photo
#: width: 0.09 of the pointing photo (0.69 m wide) is 6 cm, a sleeved forearm's
#: half-width with margin, and stays clear of her braid 0.1 photo widths inboard.
FOREARM_HALF_WIDTH_FRAC = 0.09
#: Margin around the hand's landmark box (fraction of the box size): the landmark
#: box runs joint to joint, so the skin of the fingertips and palm edge lies outside.
HAND_BOX_MARGIN = 0.25


@dataclass(frozen=True)
class PersonPhoto:
    """A bundled person cut-out and its measured landmarks (pixels of ``image``)."""

    name: str
    image: np.ndarray  # BGRA uint8, alpha = the person
    face_box_px: tuple[float, float, float, float]  # x, y, w, h (MediaPipe face detection)
    elbow_px: tuple[float, float]  # the gesturing arm's elbow (Pose)
    wrist_px: tuple[float, float]  # the gesturing hand's wrist (Hands landmark 0)
    hand_box_px: tuple[float, float, float, float]  # x0, y0, x1, y1 of the 21 hand landmarks
    source: str = ""

    @property
    def width_px(self) -> int:
        return int(self.image.shape[1])

    @property
    def height_px(self) -> int:
        return int(self.image.shape[0])

    @property
    def face_box_frac(self) -> float:
        return self.face_box_px[2] / self.width_px

    @property
    def face_center_px(self) -> tuple[float, float]:
        x, y, w, h = self.face_box_px
        return (x + w / 2.0, y + h / 2.0)

    @property
    def width_m(self) -> float:
        """Life-size width of the photo (its face box spans 0.16 m)."""
        return life_size_width_m(self.face_box_frac)


@dataclass(frozen=True)
class ArmPose:
    """How the gesturing arm is held: rotations (deg, counter-clockwise in the image)."""

    elbow_deg: float = 0.0
    wrist_deg: float = 0.0
    mirror: bool = False
    hidden_hand: bool = False  # True: the forearm is lowered out of the photo (see Person.REST)


def person_names() -> list[str]:
    return sorted(_catalogue())


@functools.lru_cache(maxsize=1)
def _catalogue() -> dict[str, Any]:
    path = PEOPLE_DIR / "people.json"
    try:
        return json.loads(path.read_text(encoding="utf-8"))["people"]
    except FileNotFoundError:
        raise FileNotFoundError(f"bundled people catalogue missing: {path}") from None


@functools.lru_cache(maxsize=8)
def load_person(name: str) -> PersonPhoto:
    """A bundled person by name (``'operator'``, ``'bystander'``)."""
    cat = _catalogue()
    if name not in cat:
        raise ValueError(f"unknown person {name!r}; expected one of {sorted(cat)}")
    e = cat[name]
    path = PEOPLE_DIR / e["file"]
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None or img.ndim != 3 or img.shape[2] != 4:
        raise FileNotFoundError(f"bundled person photo missing or without alpha: {path}")
    img.flags.writeable = False
    return PersonPhoto(name, img, tuple(e["face_box_px"]), tuple(e["elbow_px"]), tuple(e["wrist_px"]),
                       tuple(e["hand_box_px"]), e.get("source", ""))


def _masks(p: PersonPhoto) -> tuple[np.ndarray, np.ndarray]:
    """(forearm, hand) boolean masks in the photo's pixels (not yet AND-ed with alpha)."""
    h, w = p.height_px, p.width_px
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    e = np.asarray(p.elbow_px, np.float32)
    wr = np.asarray(p.wrist_px, np.float32)
    axis = wr - e
    length = float(np.hypot(*axis))
    u = axis / length
    rel_x, rel_y = xx - e[0], yy - e[1]
    t = (rel_x * u[0] + rel_y * u[1]) / length  # 0 at the elbow, 1 at the wrist
    d = np.abs(rel_x * -u[1] + rel_y * u[0])  # distance from the axis (px)
    x0, y0, x1, y1 = p.hand_box_px
    mx, my = HAND_BOX_MARGIN * (x1 - x0), HAND_BOX_MARGIN * (y1 - y0)
    in_box = (xx >= x0 - mx) & (xx <= x1 + mx) & (yy >= y0 - my) & (yy <= y1 + my)
    hand = in_box & (t > 1.0)
    forearm = ((t >= -0.15) & (t <= 1.0) & (d <= FOREARM_HALF_WIDTH_FRAC * w)) | hand
    return forearm, hand


@functools.lru_cache(maxsize=32)
def pose_image(name: str, arm: ArmPose) -> np.ndarray:
    """The person ``name`` with her arm held as ``arm``: a BGRA image the size of the photo."""
    return posed(load_person(name), arm)


def posed(p: PersonPhoto, arm: ArmPose) -> np.ndarray:
    """:func:`pose_image` for any :class:`PersonPhoto` (uncached)."""
    src = p.image
    forearm, hand = _masks(p)
    alpha = src[:, :, 3]
    body = src.copy()
    if arm != ArmPose():
        body[:, :, 3] = np.where(forearm, 0, alpha)
    if arm.hidden_hand or arm == ArmPose():
        out = body if arm.hidden_hand else src.copy()
    else:
        size = (p.width_px, p.height_px)
        fore_layer = src.copy()
        fore_layer[:, :, 3] = np.where(forearm & ~hand, alpha, 0)
        hand_layer = src.copy()
        hand_layer[:, :, 3] = np.where(hand, alpha, 0)
        r_elbow = cv2.getRotationMatrix2D(tuple(map(float, p.elbow_px)), float(arm.elbow_deg), 1.0)
        r_hand = hand_affine(p, arm)
        out = body
        for layer, m in ((fore_layer, r_elbow), (hand_layer, r_hand)):
            warped = cv2.warpAffine(layer, m, size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                                    borderValue=(0, 0, 0, 0))
            out = _over(warped, out)
    if arm.mirror:
        out = cv2.flip(out, 1)
    out = np.ascontiguousarray(out)
    out.flags.writeable = False
    return out


def hand_affine(p: PersonPhoto, arm: ArmPose) -> np.ndarray:
    """2x3 affine taking the photo's hand pixels to where ``arm`` holds them (before any
    mirror): rotated ``wrist_deg`` about the wrist, then ``elbow_deg`` about the elbow."""
    r_elbow = cv2.getRotationMatrix2D(tuple(map(float, p.elbow_px)), float(arm.elbow_deg), 1.0)
    r_wrist = cv2.getRotationMatrix2D(tuple(map(float, p.wrist_px)), float(arm.wrist_deg), 1.0)
    return _compose(r_elbow, r_wrist)


def _compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """2x3 affine ``a @ b`` (apply b first)."""
    A = np.vstack([a, [0, 0, 1]])
    B = np.vstack([b, [0, 0, 1]])
    return (A @ B)[:2]


def _over(top: np.ndarray, bottom: np.ndarray) -> np.ndarray:
    """Porter-Duff 'over' for BGRA uint8."""
    at = top[:, :, 3:4].astype(np.float32) / 255.0
    ab = bottom[:, :, 3:4].astype(np.float32) / 255.0
    a = at + ab * (1.0 - at)
    rgb = (top[:, :, :3] * at + bottom[:, :, :3] * ab * (1.0 - at)) / np.maximum(a, 1e-6)
    out = np.dstack([np.clip(np.rint(rgb), 0, 255), np.clip(np.rint(a * 255.0), 0, 255)]).astype(np.uint8)
    # Where nothing is on top the bottom shows through unchanged (no float round trip).
    clear = top[:, :, 3] == 0
    out[clear] = bottom[clear]
    return out


def _face_center_frac(p: PersonPhoto, mirror: bool) -> tuple[float, float]:
    cx, cy = p.face_center_px
    fx = cx / p.width_px
    return (1.0 - fx if mirror else fx, cy / p.height_px)


@dataclass
class Person:
    """A person standing in the emulator's world: one billboard whose image is her
    photo with the arm posed; re-posing keeps her face's world position (so the
    script moves people by their faces and a pose change never moves the face).

    ``poses`` maps names (e.g. ``'rest'``, ``'UP'``) to :class:`ArmPose`.
    """

    name: str
    board: Billboard
    poses: dict[str, ArmPose]
    pose: str = "rest"
    photo: PersonPhoto = field(init=False)

    def __post_init__(self) -> None:
        self.photo = load_person(self.name)

    @classmethod
    def stage(cls, name: str, poses: dict[str, ArmPose], *, pose: str = "rest", distance_m: float,
              face_height_m: float, bearing_deg: float = 0.0, origin: tuple[float, float] = (0.0, 0.0),
              label: str = "") -> Person:
        """Her face ``distance_m`` from ``origin`` at compass ``bearing_deg``, at ``face_height_m``, facing the origin."""
        p = load_person(name)
        arm = poses[pose]
        img = pose_image(name, arm)
        board = face_billboard(img[:, :, :].copy(), distance_m=distance_m, face_height_m=face_height_m,
                               face_box_frac=p.face_box_frac, face_center_frac=_face_center_frac(p, arm.mirror),
                               bearing_deg=bearing_deg, origin=origin, name=label or name)
        board.image = img
        return cls(name, board, dict(poses), pose)

    # The viewer's right along the board and the board's up, world ENU unit vectors.
    def _axes(self) -> tuple[np.ndarray, np.ndarray]:
        psi = math.radians(self.board.facing_deg)
        return np.array([-math.cos(psi), math.sin(psi), 0.0]), np.array([0.0, 0.0, 1.0])

    def face_world(self) -> np.ndarray:
        """World position (m) of her face box centre."""
        right, up = self._axes()
        fx, fy = _face_center_frac(self.photo, self.poses[self.pose].mirror)
        c = np.asarray(self.board.center_m, dtype=float)
        return c + right * (fx - 0.5) * self.board.width_m + up * (0.5 - fy) * self.board.height_m

    def set_face(self, xyz: tuple[float, float, float] | np.ndarray) -> None:
        """Move her so that her face centre is at ``xyz``."""
        right, up = self._axes()
        fx, fy = _face_center_frac(self.photo, self.poses[self.pose].mirror)
        c = np.asarray(xyz, dtype=float) - right * (fx - 0.5) * self.board.width_m - up * (0.5 - fy) * self.board.height_m
        self.board.center_m = (float(c[0]), float(c[1]), float(c[2]))

    def set_pose(self, pose: str) -> None:
        if pose not in self.poses:
            raise ValueError(f"{self.name}: unknown pose {pose!r}; expected one of {sorted(self.poses)}")
        if pose == self.pose:
            return
        face = self.face_world()
        self.pose = pose
        self.board.image = pose_image(self.name, self.poses[pose])
        self.set_face(face)

    @property
    def visible(self) -> bool:
        return self.board.visible

    @visible.setter
    def visible(self, v: bool) -> None:
        self.board.visible = bool(v)


# ---------------------------------------------------------------- asset building
def build_person_asset(photo_path: str | Path, *, name: str, source: str, out_dir: Path = PEOPLE_DIR,
                       arm: str = "left", max_width_px: int | None = None) -> dict[str, Any]:
    """Cut a person out of ``photo_path`` and measure her landmarks (developer tool;
    the product only reads the result).  ``arm``: MediaPipe Pose side of the
    gesturing arm (``'left'`` = the person's left, on the image's right).
    Writes ``<out_dir>/<name>.png`` and returns the catalogue entry."""
    import mediapipe as mp

    img = cv2.imread(str(photo_path), cv2.IMREAD_COLOR)
    if img is None:
        raise FileNotFoundError(f"{photo_path}: not an image")
    if max_width_px and img.shape[1] > max_width_px:
        s = max_width_px / img.shape[1]
        img = cv2.resize(img, None, fx=s, fy=s, interpolation=cv2.INTER_AREA)
    h, w = img.shape[:2]
    rgb = cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
    with mp.solutions.face_detection.FaceDetection(model_selection=1, min_detection_confidence=0.5) as fd:
        dets = fd.process(rgb).detections
    if not dets or len(dets) != 1:
        raise ValueError(f"{photo_path}: expected exactly one face, found {len(dets or [])}")
    bb = dets[0].location_data.relative_bounding_box
    face = (bb.xmin * w, bb.ymin * h, bb.width * w, bb.height * h)
    with mp.solutions.pose.Pose(static_image_mode=True, model_complexity=1) as pose:
        lm = pose.process(rgb).pose_landmarks
    if lm is None:
        raise ValueError(f"{photo_path}: no pose found")
    i_el = 13 if arm == "left" else 14
    elbow = (lm.landmark[i_el].x * w, lm.landmark[i_el].y * h)
    with mp.solutions.hands.Hands(static_image_mode=True, max_num_hands=2, model_complexity=1) as hands:
        res = hands.process(rgb)
    if not res.multi_hand_landmarks:
        raise ValueError(f"{photo_path}: no hand found")
    i_wr = 15 if arm == "left" else 16
    pw = np.array([lm.landmark[i_wr].x * w, lm.landmark[i_wr].y * h])
    pts = min((np.array([[q.x * w, q.y * h] for q in hl.landmark]) for hl in res.multi_hand_landmarks),
              key=lambda a: float(np.hypot(*(a[0] - pw))))
    wrist = (float(pts[0, 0]), float(pts[0, 1]))
    hand_box = (float(pts[:, 0].min()), float(pts[:, 1].min()), float(pts[:, 0].max()), float(pts[:, 1].max()))
    with mp.solutions.selfie_segmentation.SelfieSegmentation(model_selection=0) as seg:
        m = seg.process(rgb).segmentation_mask
    alpha = (m > 0.5).astype(np.uint8) * 255
    # Segmentation loses fingers against busy backgrounds: add the hand's own skin as
    # drawn by its landmarks (the palm polygon and each finger as a thick polyline;
    # thickness 9% of the hand's height ~ a finger's width), never the convex hull,
    # whose gaps between the fingers are background.
    skin = np.zeros((h, w), np.uint8)
    ipts = np.round(pts).astype(np.int32)
    cv2.fillPoly(skin, [ipts[[0, 1, 5, 9, 13, 17]]], 255)
    thick = max(2, round(0.09 * (hand_box[3] - hand_box[1])))
    for a, b in mp.solutions.hands.HAND_CONNECTIONS:
        cv2.line(skin, tuple(map(int, ipts[a])), tuple(map(int, ipts[b])), 255, thick)
    alpha = np.maximum(alpha, skin)
    alpha = cv2.GaussianBlur(alpha, (3, 3), 0)  # a soft 1-px edge instead of a jagged cut
    img = img.copy()
    img[alpha == 0] = 0  # no hidden background pixels: smaller file, nothing to leak through
    out_dir.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(out_dir / f"{name}.png"), np.dstack([img, alpha]), [cv2.IMWRITE_PNG_COMPRESSION, 9])
    r = lambda v: [round(float(x), 1) for x in v]
    return {"file": f"{name}.png", "source": source, "face_box_px": r(face), "elbow_px": r(elbow),
            "wrist_px": r(wrist), "hand_box_px": r(hand_box),
            "measured_with": f"mediapipe {mp.__version__} legacy solutions (face model 1, Pose 1, Hands static)"}


def main(argv: list[str] | None = None) -> int:  # pragma: no cover - developer tool
    """``python -m igate.emulator.people NAME PHOTO SOURCE [ARM]``: (re)build one bundled person."""
    import sys

    args = list(sys.argv[1:] if argv is None else argv)
    if len(args) not in (3, 4):
        print("usage: python -m igate.emulator.people NAME PHOTO SOURCE [left|right]", file=sys.stderr)
        return 2
    name, photo, source = args[:3]
    entry = build_person_asset(photo, name=name, source=source, arm=args[3] if len(args) == 4 else "left")
    cat_path = PEOPLE_DIR / "people.json"
    cat = json.loads(cat_path.read_text()) if cat_path.exists() else {"people": {}}
    cat["people"][name] = entry
    cat_path.write_text(json.dumps(cat, indent=1) + "\n", encoding="utf-8")
    print(json.dumps(entry))
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
