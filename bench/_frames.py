"""A deterministic frame sequence shared by the per-stage and side-by-side benchmarks.

The e2e scene (``faces_scene(1, hand=True)``: the operator 1.3 m ahead, the bundled
real pointing hand 0.7 m ahead) rendered by the emulator's calibrated camera from a
0.8 m hover with the heading swaying +-3 deg (period 4 s at 30 fps), the hand shown
for 2 s (UP), hidden 1 s, shown 2 s (DOWN), hidden 1 s, ...; every frame goes through
the real video path: libx264 (the emulator's encoder) -> Tello-style datagrams ->
Annex-B reassembly -> PyAV decode (``igate.drone.video``), timing the decode.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

FPS = 30.0


@dataclass(frozen=True)
class BenchFrames:
    images_bgr: list[np.ndarray]  # decoded 720x960x3 BGR
    t_rx: list[float]  # i / 30 s (a stream clock for the trackers' gap policy)
    decode_ms: list[float]  # decode + BGR conversion per frame (our decoder)
    hand_visible: list[bool]


def make_frames(n_frames: int) -> BenchFrames:
    from igate.drone.video import AnnexBReassembler, H264Decoder
    from igate.emulator.camera import CameraPose, Renderer
    from igate.emulator.encoder import H264Encoder, packetise
    from igate.demo.scene import hand_images

    from bench._scenes import CAMERA_ABOVE_BODY_M, faces_scene

    scene = faces_scene(1, hand=True)
    scene.script.level(0.8 + CAMERA_ABOVE_BODY_M)
    hand = next(b for b in scene.billboards if b.name == "hand")
    imgs = hand_images()
    renderer = Renderer()
    enc = H264Encoder()
    reasm = AnnexBReassembler()
    dec = H264Decoder()
    images, t_rx, decode_ms, visible = [], [], [], []
    try:
        for i in range(n_frames):
            t = i / FPS
            phase = t % 6.0
            hand.visible = phase < 2.0 or 3.0 <= phase < 5.0
            hand.image = imgs["UP"] if phase < 3.0 else imgs["DOWN"]
            yaw = 3.0 * math.sin(2 * math.pi * t / 4.0)
            bgr = renderer.render(scene, CameraPose(0.0, 0.0, 0.8 + CAMERA_ABOVE_BODY_M, yaw))
            aus = []
            for dg in packetise(enc.encode(bgr)):
                aus += reasm.feed(dg, t)
            au = reasm.poll(t + 1.0)
            if au is not None:
                aus.append(au)
            for au in aus:
                t0 = time.perf_counter()
                out = dec.decode(au)
                dt = (time.perf_counter() - t0) * 1e3
                for d in out:
                    images.append(d.image_bgr if hasattr(d, "image_bgr") else d[0])
                    t_rx.append(t)
                    decode_ms.append(dt / max(1, len(out)))
                    visible.append(hand.visible)
    finally:
        enc.close()
    return BenchFrames(images, t_rx, decode_ms, visible)
