"""Pinhole camera, textured billboards and a simple room: the emulator's renderer.

World frame (used by the whole emulator): **ENU**, x east, y north, z up, in
metres; the aircraft starts at the origin facing north.  Heading/yaw is a
compass angle in degrees, **clockwise from north** (the Tello's `cw`
increases it).  Forward = (sin yaw, cos yaw, 0); right = (cos yaw, -sin yaw, 0).

Camera model: a level pinhole at the aircraft's position (plus
``CAMERA_ABOVE_BODY_M``), 960x720, principal point at the image centre,
**effective focal length ``EFFECTIVE_FOCAL_PX`` = 1344 px**.  That is not the
nominal 82.6 deg diagonal FOV (which would give ~683 px): the paper measured
``sqrt(rho) * d = 0.258 m`` for MediaPipe face boxes on the real aircraft's
stream, i.e. a face box of ``0.258 * sqrt(960*720) / d = 214.5 px*m / d``
(132 px at 1.75 m, rho* = 0.075 at 0.94 m).  A MediaPipe box spanning
``FACE_BOX_WIDTH_M`` = 0.16 m of a life-size face then needs
``F = 214.5 / 0.16 = 1344 px`` (horizontal FOV 39 deg).  Photos are placed
"life size" by scaling them so that MediaPipe's face box on the photo spans
0.16 m (see :data:`PHOTO_FACE_BOX_FRAC`, measured with
``mp.solutions.face_detection`` model_selection=1 on the original files);
hands in the same photo are then life size too.  The calibration is verified
end to end by ``tests/emulator/test_emulator_calibration.py``.

Rendering is cheap on purpose (< 10 ms per frame at 960x720 on one core):
the room is a precomputed cylindrical wall panorama sampled per column by
bearing plus a floor gradient; each billboard is one ``cv2.warpPerspective``
into its bounding box only.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import cv2
import numpy as np

__all__ = [
    "WIDTH_PX",
    "HEIGHT_PX",
    "EFFECTIVE_FOCAL_PX",
    "FACE_BOX_WIDTH_M",
    "PAPER_FACE_BOX_PX_M",
    "PHOTO_FACE_BOX_FRAC",
    "CameraPose",
    "PinholeCamera",
    "Billboard",
    "Scene",
    "Renderer",
    "load_photo",
    "life_size_width_m",
    "face_billboard",
    "default_scene",
]

WIDTH_PX = 960
HEIGHT_PX = 720
PAPER_SQRT_RHO_D_M = 0.258  # paper: median sqrt(rho_t) * d over 4,861 frames
PAPER_FACE_BOX_PX_M = PAPER_SQRT_RHO_D_M * math.sqrt(WIDTH_PX * HEIGHT_PX)  # 214.5 px*m
FACE_BOX_WIDTH_M = 0.16  # physical width a MediaPipe face box spans on a real face
EFFECTIVE_FOCAL_PX = PAPER_FACE_BOX_PX_M / FACE_BOX_WIDTH_M  # 1344 px
CAMERA_ABOVE_BODY_M = 0.05  # the lens sits ~5 cm above the skids

# MediaPipe face box width / photo width, measured once on the unmodified
# files (face_detection model_selection=1, min confidence 0.5):
#   grace_hopper.jpg (matplotlib sample data, 512x600): 200.4 px -> 0.3914
#   astronaut.png (skimage.data.astronaut, 512x512):   103.9 px -> 0.2030
PHOTO_FACE_BOX_FRAC: dict[str, float] = {
    "grace_hopper": 200.4 / 512.0,
    "astronaut": 103.9 / 512.0,
}


def load_photo(name: str) -> np.ndarray:
    """A registry-shipped photo as BGR uint8: ``'grace_hopper'`` or ``'astronaut'``.

    These ship inside matplotlib / scikit-image wheels, so the product never
    needs test data or a download.
    """
    if name == "grace_hopper":
        import matplotlib.cbook as cbook

        path = Path(cbook.get_sample_data("grace_hopper.jpg", asfileobj=False))
        img = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if img is None:
            raise FileNotFoundError(f"could not read {path}")
        return img
    if name == "astronaut":
        from skimage import data

        return cv2.cvtColor(data.astronaut(), cv2.COLOR_RGB2BGR)
    raise ValueError(f"unknown photo {name!r}; expected one of {sorted(PHOTO_FACE_BOX_FRAC)}")


def life_size_width_m(face_box_frac: float, *, face_box_width_m: float = FACE_BOX_WIDTH_M) -> float:
    """Physical width (m) of a photo whose MediaPipe face box is ``face_box_frac`` of its width."""
    if not 0.0 < face_box_frac <= 1.0:
        raise ValueError(f"face_box_frac must be in (0, 1], got {face_box_frac}")
    return face_box_width_m / face_box_frac


@dataclass(frozen=True)
class CameraPose:
    """Camera position (m, world ENU) and compass heading (deg, clockwise from north)."""

    x_m: float
    y_m: float
    z_m: float
    yaw_deg: float


@dataclass(frozen=True)
class PinholeCamera:
    """Level pinhole camera (no pitch/roll: the Tello's camera is fixed and the
    attitude stays within a few degrees in our kinematic model)."""

    width_px: int = WIDTH_PX
    height_px: int = HEIGHT_PX
    focal_px: float = EFFECTIVE_FOCAL_PX

    @property
    def cx(self) -> float:
        return self.width_px / 2.0

    @property
    def cy(self) -> float:
        return self.height_px / 2.0

    @property
    def hfov_deg(self) -> float:
        return math.degrees(2 * math.atan(self.width_px / 2.0 / self.focal_px))

    def rotation(self, yaw_deg: float) -> np.ndarray:
        """World -> camera rotation (rows: camera right, down, forward in world axes)."""
        s, c = math.sin(math.radians(yaw_deg)), math.cos(math.radians(yaw_deg))
        return np.array([[c, -s, 0.0], [0.0, 0.0, -1.0], [s, c, 0.0]])

    def project(self, points_world: np.ndarray, pose: CameraPose) -> tuple[np.ndarray, np.ndarray]:
        """(N,3) world points -> ((N,2) pixel coords, (N,) depth along the optical axis in m)."""
        R = self.rotation(pose.yaw_deg)
        rel = np.asarray(points_world, dtype=float) - np.array([pose.x_m, pose.y_m, pose.z_m])
        cam = rel @ R.T
        z = cam[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = np.stack([self.focal_px * cam[:, 0] / z + self.cx, self.focal_px * cam[:, 1] / z + self.cy], axis=1)
        return uv, z


@dataclass
class Billboard:
    """A flat textured rectangle standing upright in the world.

    image: BGR or BGRA uint8 (alpha 0 = transparent, for cut-out hands).
    center_m: (x, y, z) of the image centre, world ENU metres.
    width_m: physical width; height follows the image aspect ratio.
    facing_deg: compass heading of the board's front normal (the direction a
      person in the photo looks); 180 = facing south, i.e. towards an aircraft
      south of it looking north.
    Mutable so scene scripts can move it (``board.center_m = (...)``).
    """

    image: np.ndarray
    center_m: tuple[float, float, float]
    width_m: float
    facing_deg: float = 180.0
    name: str = ""
    visible: bool = True

    def __post_init__(self) -> None:
        img = self.image
        if not isinstance(img, np.ndarray) or img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] not in (3, 4):
            raise ValueError(f"Billboard {self.name!r}: image must be HxWx3 (BGR) or HxWx4 (BGRA) uint8")
        if not self.width_m > 0:
            raise ValueError(f"Billboard {self.name!r}: width_m must be > 0, got {self.width_m}")

    @property
    def height_m(self) -> float:
        return self.width_m * self.image.shape[0] / self.image.shape[1]

    def corners_world(self) -> np.ndarray:
        """(4,3): top-left, top-right, bottom-right, bottom-left of the image as seen from the front."""
        psi = math.radians(self.facing_deg)
        # The viewer looks along -normal; the viewer's right is (-cos psi, sin psi, 0).
        right = np.array([-math.cos(psi), math.sin(psi), 0.0]) * (self.width_m / 2.0)
        up = np.array([0.0, 0.0, self.height_m / 2.0])
        c = np.asarray(self.center_m, dtype=float)
        return np.stack([c - right + up, c + right + up, c + right - up, c - right - up])

    def face_towards(self, x_m: float, y_m: float) -> "Billboard":
        """Turn the board's front towards the point (x_m, y_m); returns self."""
        dx, dy = x_m - self.center_m[0], y_m - self.center_m[1]
        self.facing_deg = math.degrees(math.atan2(dx, dy)) % 360.0
        return self


SceneScript = Callable[["Scene", float], None]


@dataclass
class Scene:
    """Billboards plus room colours, and an optional script ``script(scene, t_s)``
    called before each rendered frame with seconds since the emulator started
    (it may move, add or hide billboards)."""

    billboards: list[Billboard] = field(default_factory=list)
    room_radius_m: float = 4.0  # the wall is a cylinder of this radius around the origin
    floor_bgr: tuple[int, int, int] = (70, 95, 120)  # warm wooden brown
    seed: int = 7  # texture of the wall panorama
    script: SceneScript | None = None

    def add(self, board: Billboard) -> Billboard:
        self.billboards.append(board)
        return board


def face_billboard(
    photo: str | np.ndarray,
    *,
    distance_m: float,
    face_height_m: float = 0.85,
    face_box_frac: float | None = None,
    face_center_frac: tuple[float, float] | None = None,
    bearing_deg: float = 0.0,
    origin: tuple[float, float] = (0.0, 0.0),
    name: str = "",
) -> Billboard:
    """A life-size portrait whose face centre stands ``distance_m`` from ``origin``
    at compass ``bearing_deg``, at height ``face_height_m``, facing the origin.

    ``photo`` is a name from :data:`PHOTO_FACE_BOX_FRAC` or a BGR array with
    ``face_box_frac`` (MediaPipe box width / image width) and
    ``face_center_frac`` (box centre, fractions of width/height) given.
    """
    if isinstance(photo, str):
        image = load_photo(photo)
        frac = PHOTO_FACE_BOX_FRAC[photo]
        center = _PHOTO_FACE_CENTER_FRAC[photo]
        name = name or photo
    else:
        if face_box_frac is None or face_center_frac is None:
            raise ValueError("face_billboard: an array photo needs face_box_frac and face_center_frac")
        image, frac, center = photo, face_box_frac, face_center_frac
    if face_box_frac is not None:
        frac = face_box_frac
    if face_center_frac is not None:
        center = face_center_frac
    width_m = life_size_width_m(frac)
    height_m = width_m * image.shape[0] / image.shape[1]
    b = math.radians(bearing_deg)
    fwd = np.array([math.sin(b), math.cos(b)])
    right = np.array([math.cos(b), -math.sin(b)])  # viewer's right when looking along the bearing
    # Put the *face* (not the photo centre) on the bearing line.
    off_right = (center[0] - 0.5) * width_m
    off_up = (0.5 - center[1]) * height_m
    xy = np.asarray(origin, dtype=float) + fwd * distance_m - right * off_right
    board = Billboard(image, (float(xy[0]), float(xy[1]), face_height_m - off_up), width_m, name=name)
    board.facing_deg = (bearing_deg + 180.0) % 360.0
    return board


# Box centre (x, y) as fractions of the photo, from the same measurement.
_PHOTO_FACE_CENTER_FRAC: dict[str, tuple[float, float]] = {
    "grace_hopper": (0.3239 + 0.3914 / 2, 0.2140 + 0.3340 / 2),
    "astronaut": (0.3392 + 0.2030 / 2, 0.1324 + 0.2030 / 2),
}


def default_scene() -> Scene:
    """Grace Hopper 1.5 m north of the take-off point with her face at 0.85 m
    (a take-off hover at ~0.8 m sees it near the image centre), the astronaut
    2.5 m away at bearing 40 deg."""
    scene = Scene()
    scene.add(face_billboard("grace_hopper", distance_m=1.5, face_height_m=0.85))
    scene.add(face_billboard("astronaut", distance_m=2.5, bearing_deg=40.0, face_height_m=1.0))
    return scene


class Renderer:
    """Renders a :class:`Scene` from a :class:`CameraPose` into BGR uint8 frames."""

    def __init__(self, camera: PinholeCamera | None = None) -> None:
        self.camera = camera or PinholeCamera()
        self._panorama: np.ndarray | None = None
        self._panorama_key: tuple | None = None
        u = np.arange(self.camera.width_px, dtype=float)
        self._col_bearing_rad = np.arctan((u - self.camera.cx) / self.camera.focal_px)
        rows = np.arange(self.camera.height_px, dtype=float)[:, None]
        self._floor_shade = np.clip(0.55 + 0.45 * (rows / self.camera.height_px), 0, 1)

    def _wall(self, scene: Scene) -> np.ndarray:
        key = (scene.seed, scene.room_radius_m)
        if self._panorama is None or self._panorama_key != key:
            self._panorama = _make_panorama(
                width_px=int(2 * math.pi * self.camera.focal_px), height_px=self.camera.height_px, seed=scene.seed
            )
            self._panorama_key = key
        return self._panorama

    def warm(self, scene: Scene) -> None:
        """Build the scene's wall panorama now (~0.1 s) instead of on the first frame."""
        self._wall(scene)

    def render(self, scene: Scene, pose: CameraPose) -> np.ndarray:
        cam = self.camera
        wall = self._wall(scene)
        pw = wall.shape[1]
        bearing = math.radians(pose.yaw_deg) + self._col_bearing_rad
        cols = ((bearing / (2 * math.pi)) % 1.0 * pw).astype(np.intp) % pw
        # np.take returns a C-contiguous copy (wall[:, cols] would be a transposed
        # layout that OpenCV rejects as a dst) and is ~2.5x faster here.
        img = np.take(wall, cols, axis=1)
        # Floor below the line where a level ray meets the wall's foot.
        h_cam = max(pose.z_m, 0.01)
        v_floor = int(round(cam.cy + cam.focal_px * h_cam / scene.room_radius_m))
        if v_floor < cam.height_px:
            v0 = max(v_floor, 0)
            shade = self._floor_shade[v0:]
            img[v0:] = (np.asarray(scene.floor_bgr, dtype=np.float32) * shade[:, :, None]).astype(np.uint8)
        # Far boards first.
        boards = []
        for b in scene.billboards:
            if not b.visible:
                continue
            uv, z = cam.project(b.corners_world(), pose)
            if np.any(z < 0.05):  # (partly) behind the camera: skip rather than fold over
                continue
            boards.append((float(z.mean()), b, uv))
        for _, b, uv in sorted(boards, key=lambda t: -t[0]):
            _paste(img, b.image, uv)
        return img


def _paste(dst: np.ndarray, src: np.ndarray, uv: np.ndarray) -> None:
    h_dst, w_dst = dst.shape[:2]
    x0 = max(int(math.floor(uv[:, 0].min())), 0)
    y0 = max(int(math.floor(uv[:, 1].min())), 0)
    x1 = min(int(math.ceil(uv[:, 0].max())) + 1, w_dst)
    y1 = min(int(math.ceil(uv[:, 1].max())) + 1, h_dst)
    if x1 <= x0 or y1 <= y0:
        return
    hs, ws = src.shape[:2]
    src_pts = np.float32([[0, 0], [ws, 0], [ws, hs], [0, hs]])
    dst_pts = np.float32(uv - np.array([x0, y0]))
    H = cv2.getPerspectiveTransform(src_pts, dst_pts)
    roi = dst[y0:y1, x0:x1]
    size = (x1 - x0, y1 - y0)
    if src.shape[2] == 4:
        warped = cv2.warpPerspective(src, H, size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        alpha = warped[:, :, 3:4].astype(np.float32) / 255.0
        roi[:] = (warped[:, :, :3] * alpha + roi * (1.0 - alpha)).astype(np.uint8)
    else:
        # BORDER_TRANSPARENT writes only pixels inside the board: no mask needed.
        # (OpenCV needs a C-contiguous dst, so warp into a copy of the ROI; a
        # 1-px-wide view can pass numpy's contiguity test with odd strides.)
        patch = roi.copy(order="C")
        cv2.warpPerspective(src, H, size, dst=patch, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_TRANSPARENT)
        roi[:] = patch


@functools.lru_cache(maxsize=4)
def _make_panorama(*, width_px: int, height_px: int, seed: int) -> np.ndarray:
    """A room wall unrolled over 360 deg: pastel panels, a skirting board,
    a door and some low-contrast noise so motion and yaw are visible."""
    rng = np.random.default_rng(seed)
    pano = np.empty((height_px, width_px, 3), np.uint8)
    x = 0
    while x < width_px:
        w = int(rng.integers(250, 700))
        base = rng.integers(150, 215, size=3)
        pano[:, x: x + w] = base
        x += w
    # Dark vertical seams between panels and a picture rail.
    for xs in np.cumsum(rng.integers(250, 700, size=64)):
        if xs < width_px:
            pano[:, max(0, xs - 3): xs + 3] = (90, 90, 95)
    pano[int(height_px * 0.18): int(height_px * 0.2)] = (120, 120, 130)
    # Doors: taller darker rectangles.
    for _ in range(2):
        dx = int(rng.integers(0, width_px - 500))
        pano[int(height_px * 0.25):, dx: dx + 380] = (60, 80, 110)
    # Low-contrast noise from a 1024-px tile (drawing 6 M random numbers would take ~0.3 s).
    tile = rng.integers(-2, 3, size=(height_px, 1024, 1), dtype=np.int16)
    noise = np.tile(tile, (1, width_px // 1024 + 1, 1))[:, :width_px]
    out = np.clip(pano.astype(np.int16) + noise, 0, 255).astype(np.uint8)
    out.flags.writeable = False  # cached and shared between renderers: read-only
    return out
