"""Rendered evaluation fixtures on the emulator's calibrated camera (test code only).

* ``cartoon_face``: a drawn face (no person): MediaPipe's full-range detector fires on
  it (score ~0.9 at >= 200 px drawn, skin-like tones only), so a poster of it on the
  wall is a real *backdrop false positive* -- what the paper's background population
  consists of.  (The empty rendered room and photos of objects give no detection at all.)
* ``render_background``: person-free views of the room with such posters.
* ``render_sweep``: the operator (grace_hopper, life size) at declared distances with a
  poster on the far wall, one H.264 MP4 per mark named by distance (``1.25m.mp4``).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

import av
import cv2
import numpy as np

from igate.emulator.camera import Billboard, CameraPose, Renderer, Scene, face_billboard

# Skin-like BGR tones (B < G < R): MediaPipe ignores blue or green "faces".
SKIN_BGR = [(150, 180, 220), (120, 150, 200), (170, 200, 230), (100, 130, 180), (140, 170, 210), (110, 145, 190)]
POSTER_DISTANCE_M = 3.9  # on the room's wall (radius 4 m)
POSTER_BEARING_DEG = 8.0  # right of the operator's line: visible beside her at far marks


def cartoon_face(seed: int, size_px: int = 400) -> np.ndarray:
    rng = np.random.default_rng(seed)
    skin = SKIN_BGR[seed % len(SKIN_BGR)]
    img = np.full((size_px, size_px, 3), (200, 200, 200), np.uint8)
    c = size_px // 2
    s = size_px
    cv2.ellipse(img, (c, c), (int(s * rng.uniform(0.27, 0.32)), int(s * rng.uniform(0.37, 0.42))), 0, 0, 360, skin, -1)
    ey, ex = int(c - s * 0.08), int(s * rng.uniform(0.10, 0.13))
    for dx in (-ex, ex):
        cv2.ellipse(img, (c + dx, ey), (int(s * 0.06), int(s * 0.03)), 0, 0, 360, (255, 255, 255), -1)
        cv2.circle(img, (c + dx, ey), int(s * 0.025), (40, 30, 20), -1)
        cv2.line(img, (c + dx - int(s * 0.07), ey - int(s * 0.07)), (c + dx + int(s * 0.07), ey - int(s * 0.08)),
                 (30, 30, 40), int(s * 0.015) + 1)
    nose = np.array([[c, ey + int(s * 0.04)], [c - int(s * 0.04), c + int(s * 0.1)], [c + int(s * 0.04), c + int(s * 0.1)]])
    cv2.polylines(img, [nose], False, (90, 110, 150), 3)
    cv2.ellipse(img, (c, c + int(s * 0.2)), (int(s * rng.uniform(0.08, 0.12)), int(s * 0.04)), 0, 0, 180, (60, 60, 160), -1)
    return img


def poster(seed: int, *, bearing_deg: float = POSTER_BEARING_DEG, distance_m: float = POSTER_DISTANCE_M,
           width_m: float = 0.6, height_m: float = 1.1) -> Billboard:
    b = math.radians(bearing_deg)
    board = Billboard(cartoon_face(seed), (distance_m * math.sin(b), distance_m * math.cos(b), height_m), width_m,
                      name=f"poster{seed}")
    return board.face_towards(0.0, 0.0)


def render_background(out_dir: Path, *, seeds: Sequence[int] = (0, 1, 2, 3, 4, 5), yaws_deg: Sequence[float] = (-3.0, 3.0),
                      empty_views: int = 4) -> Path:
    """Person-free PNGs: one poster per view (each seed, each yaw) plus empty-room views."""
    out_dir.mkdir(parents=True, exist_ok=True)
    r = Renderer()
    i = 0
    for seed in seeds:
        for yaw in yaws_deg:
            sc = Scene()
            sc.add(poster(seed, bearing_deg=POSTER_BEARING_DEG + 2.0 * (seed % 3)))
            cv2.imwrite(str(out_dir / f"bg{i:02d}.png"), r.render(sc, CameraPose(0.0, 0.0, 0.85, yaw)))
            i += 1
    for j in range(empty_views):
        cv2.imwrite(str(out_dir / f"bg{i:02d}.png"), r.render(Scene(), CameraPose(0.0, 0.0, 0.85, 90.0 * j + 20.0)))
        i += 1
    return out_dir


def write_mp4(path: Path, images: Sequence[np.ndarray], *, fps: int = 30) -> Path:
    """Real H.264 (libx264 through PyAV) in an MP4 container."""
    with av.open(str(path), "w") as c:
        st = c.add_stream("libx264", rate=fps)
        st.width, st.height = images[0].shape[1], images[0].shape[0]
        st.pix_fmt = "yuv420p"
        st.options = {"preset": "ultrafast", "tune": "zerolatency", "crf": "23"}
        for im in images:
            for p in st.encode(av.VideoFrame.from_ndarray(im, format="bgr24")):
                c.mux(p)
        for p in st.encode(None):
            c.mux(p)
    return path


def operator_frames(distances_m: Sequence[float], *, seed: int = 0, with_poster: bool = True) -> list[np.ndarray]:
    """grace_hopper at each distance (face at 0.85 m, camera at 0.85 m, small pose jitter)."""
    rng = np.random.default_rng(seed)
    r = Renderer()
    out = []
    for d in distances_m:
        sc = Scene()
        if with_poster:
            sc.add(poster(0))
        sc.add(face_billboard("grace_hopper", distance_m=float(d), face_height_m=0.85))
        pose = CameraPose(rng.normal(0, 0.01), rng.normal(0, 0.01), 0.85 + rng.normal(0, 0.02), rng.normal(0, 1.0))
        out.append(r.render(sc, pose))
    return out


def render_sweep(out_dir: Path, marks_m: Sequence[float], *, frames_per_mark: int = 6) -> Path:
    """One MP4 per mark named by distance (``0.5m.mp4``); the poster hangs on the wall throughout."""
    out_dir.mkdir(parents=True, exist_ok=True)
    for i, d in enumerate(marks_m):
        write_mp4(out_dir / f"{d:g}m.mp4", operator_frames([d] * frames_per_mark, seed=100 + i))
    return out_dir


def render_enrolment(path: Path, *, n: int = 6) -> Path:
    """The operator near rho* (0.85-1.1 m), no poster: the enrolment video."""
    return write_mp4(path, operator_frames([0.85 + 0.05 * i for i in range(n)], seed=7, with_poster=False))
