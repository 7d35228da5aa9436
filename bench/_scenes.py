"""Benchmark scenes for the emulator: the operator (and optionally bystanders and a hand) in view.

Static scenes keep every face at a fixed height *relative to the camera* (a scene
script re-levels the boards before each frame from the aircraft's true pose), so the
same faces stay in view on the ground during enrolment and in the 0.8 m hover after
takeoff.  Faces are crops of the two registry-shipped public-domain portraits
(``grace_hopper`` = the operator, ``astronaut`` = bystanders), placed life size with
the emulator's calibrated optics (face box ~215 px*m / d).

Layout for n faces (39 deg horizontal field, 30 deg vertical): the operator at
1.3 m straight ahead (box ~165 px); bystanders at 1.7 m (box ~126 px, inside the
range MediaPipe's full-range model finds reliably), on bearings and heights that
do not overlap the operator's face or each other's (checked by
``check_layout()``: MediaPipe finds exactly n faces for every n = 1..8 at yaw -2/0/+2 deg,
on the ground and in the hover; an earlier 1.9 m layout lost one face at n >= 7).
"""

from __future__ import annotations

import math
from typing import Any, Callable

import cv2
import numpy as np

from igate.emulator.camera import (
    _PHOTO_FACE_CENTER_FRAC,
    PHOTO_FACE_BOX_FRAC,
    Billboard,
    CameraPose,
    Renderer,
    Scene,
    face_billboard,
    load_photo,
)

CAMERA_ABOVE_BODY_M = 0.05
OPERATOR_DISTANCE_M = 1.3
BYSTANDER_DISTANCE_M = 1.7
#: (bearing deg, height above the camera m) of bystanders 1..7, filled in this order.
BYSTANDER_SLOTS: tuple[tuple[float, float], ...] = (
    (-13.0, 0.0), (13.0, 0.0), (-6.5, 0.25), (6.5, 0.25), (-6.5, -0.25), (6.5, -0.25), (0.0, 0.40),
)
#: Margin around the MediaPipe face box kept in a crop, per side, as a fraction of the box.
CROP_MARGIN = 0.35


def face_crop(name: str, *, margin: float = CROP_MARGIN) -> tuple[np.ndarray, float, tuple[float, float]]:
    """(crop BGR, face box width / crop width, face centre as crop fractions) of a portrait."""
    img = load_photo(name)
    h, w = img.shape[:2]
    box_w = PHOTO_FACE_BOX_FRAC[name] * w
    cx, cy = _PHOTO_FACE_CENTER_FRAC[name][0] * w, _PHOTO_FACE_CENTER_FRAC[name][1] * h
    half = box_w * (0.5 + margin)
    x0, x1 = int(max(0, cx - half)), int(min(w, cx + half))
    y0, y1 = int(max(0, cy - half)), int(min(h, cy + half))
    crop = np.ascontiguousarray(img[y0:y1, x0:x1])
    return crop, box_w / crop.shape[1], ((cx - x0) / crop.shape[1], (cy - y0) / crop.shape[0])


class LevelScript:
    """Scene script: keeps each registered board's face at camera height + offset."""

    def __init__(self, pose_fn: Callable[[], Any] | None = None) -> None:
        self.pose_fn = pose_fn
        self.boards: list[tuple[Billboard, float, float]] = []  # (board, face offset above the camera, centre - face)

    def add(self, board: Billboard, *, face_above_camera_m: float, face_z_m: float) -> None:
        self.boards.append((board, face_above_camera_m, board.center_m[2] - face_z_m))

    def level(self, camera_z_m: float) -> None:
        for board, dz, centre_minus_face in self.boards:
            x, y, _ = board.center_m
            board.center_m = (x, y, camera_z_m + dz + centre_minus_face)

    def __call__(self, scene: Scene, t_s: float) -> None:
        if self.pose_fn is None:
            return
        p = self.pose_fn()
        self.level(p.z_m + CAMERA_ABOVE_BODY_M)


def faces_scene(n_faces: int, *, pose_fn: Callable[[], Any] | None = None, hand: bool = False,
                second_hand: bool = False) -> Scene:
    """The operator plus ``n_faces - 1`` bystanders (1..8; 0 = nobody, a baseline), optionally a pointing hand.

    The hand (the bundled real pointing-hand cut-out, as in the demo) stands 0.7 m
    ahead, right of the operator's face, pointing up; it is fixed to the camera height
    like the faces.  With the rule classifier it reads as UP: in GESTURE mode with the
    gate open the aircraft climbs, and the script keeps the scene level with it.
    ``second_hand`` adds its mirror image (a left hand, board ``hand2``) 0.20 m left of the
    line of sight at the same distance: two hands in view for the issue 16 hand-stage bench.
    """
    if not 0 <= n_faces <= 1 + len(BYSTANDER_SLOTS):
        raise ValueError(f"faces_scene: n_faces must be 0..{1 + len(BYSTANDER_SLOTS)}, got {n_faces}")
    scene = Scene()
    script = LevelScript(pose_fn)
    z0 = CAMERA_ABOVE_BODY_M
    if n_faces:
        op, frac, centre = face_crop("grace_hopper")
        b = scene.add(face_billboard(op, distance_m=OPERATOR_DISTANCE_M, face_height_m=z0, face_box_frac=frac,
                                     face_center_frac=centre, name="operator"))
        script.add(b, face_above_camera_m=0.0, face_z_m=z0)
    by, frac_b, centre_b = face_crop("astronaut")
    for k in range(n_faces - 1):
        bearing, dz = BYSTANDER_SLOTS[k]
        b = scene.add(face_billboard(by, distance_m=BYSTANDER_DISTANCE_M, face_height_m=z0 + dz,
                                     face_box_frac=frac_b, face_center_frac=centre_b, bearing_deg=bearing,
                                     name=f"bystander{k + 1}"))
        script.add(b, face_above_camera_m=dz, face_z_m=z0 + dz)
    if hand:
        from igate.demo.scene import HAND_CUTOUT_HEIGHT_M, hand_images

        img = hand_images()["UP"]
        width_m = HAND_CUTOUT_HEIGHT_M * img.shape[1] / img.shape[0]
        # 0.7 m ahead, 0.20 m right of the line of sight, centre 0.02 m above the camera
        hb = scene.add(Billboard(img, (0.20, 0.70, z0 + 0.02), width_m, name="hand"))
        script.add(hb, face_above_camera_m=0.02, face_z_m=z0 + 0.02)
    if second_hand:
        from igate.demo.scene import HAND_CUTOUT_HEIGHT_M, hand_images

        img = np.ascontiguousarray(hand_images()["UP"][:, ::-1])
        width_m = HAND_CUTOUT_HEIGHT_M * img.shape[1] / img.shape[0]
        hb2 = scene.add(Billboard(img, (-0.20, 0.70, z0 + 0.02), width_m, name="hand2"))
        script.add(hb2, face_above_camera_m=0.02, face_z_m=z0 + 0.02)
    scene.script = script
    return scene


def render_static(scene: Scene, *, z_m: float = 0.8, yaw_deg: float = 0.0) -> np.ndarray:
    """One frame of ``scene`` from a camera at height ``z_m`` (boards levelled to it)."""
    script = scene.script
    cam_z = z_m + CAMERA_ABOVE_BODY_M
    if isinstance(script, LevelScript):
        script.level(cam_z)
    r = Renderer()
    return r.render(scene, CameraPose(0.0, 0.0, cam_z, yaw_deg))


def check_layout(max_faces: int = 8) -> dict[int, int]:
    """{n: faces MediaPipe finds on the rendered n-face scene} (the layout's self-check)."""
    from igate.perception.faces import FaceDetector

    out = {}
    with FaceDetector() as det:
        for n in range(1, max_faces + 1):
            out[n] = len(det.detect_image(render_static(faces_scene(n))))
    return out


if __name__ == "__main__":
    print(check_layout())
    cv2.imwrite("/tmp/bench_scene8.png", render_static(faces_scene(8, hand=True)))
