"""Real H.264 for the video tests: libx264 via PyAV, packetised like the Tello.

Each frame's brightness encodes its index (``level(i)``) so a decoded frame can be
identified without the emulator: ``frame_index(image)``.
"""

from __future__ import annotations

from fractions import Fraction

import av
import numpy as np

from igate.drone.video import TELLO_VIDEO_MTU_B, H264Decoder

FILLER_NAL_TYPE = 12


def level(i: int) -> int:
    return 20 + (i * 7) % 200


def frame_index_candidates(image_bgr: np.ndarray, n: int) -> int:
    """The index i < n whose level is closest to the image's mean (unique for n <= 28)."""
    h = image_bgr.shape[0]
    m = float(image_bgr[h // 2 :].mean())  # the untextured lower half
    return min(range(n), key=lambda i: abs(level(i) - m))


def encode_frames(n: int, *, width: int = 320, height: int = 240, gop: int = 10) -> list[bytes]:
    """n access units (Annex-B), SPS/PPS repeated before every IDR, no B-frames."""
    enc = av.CodecContext.create("libx264", "w")
    enc.width, enc.height, enc.pix_fmt = width, height, "yuv420p"
    enc.framerate = Fraction(30)
    enc.time_base = Fraction(1, 30)
    enc.gop_size = gop
    enc.options = {"preset": "ultrafast", "tune": "zerolatency", "repeat-headers": "1",
                   "keyint": str(gop), "min-keyint": str(gop), "scenecut": "0"}
    rng = np.random.default_rng(0)
    out: list[bytes] = []
    for i in range(n):
        img = np.full((height, width, 3), level(i), np.uint8)
        # a little texture so P-frames are not empty
        img[: height // 4, : width // 4] = rng.integers(0, 255, (height // 4, width // 4, 3), dtype=np.uint8)
        f = av.VideoFrame.from_ndarray(img, format="bgr24")
        f.pts = i
        out.extend(bytes(p) for p in enc.encode(f))
    out.extend(bytes(p) for p in enc.encode(None))
    assert len(out) == n, (len(out), n)
    return out


def split_nals(au: bytes) -> list[tuple[int, bytes]]:
    return H264Decoder._split_nals(au)


def packetize(au: bytes, *, mtu: int = TELLO_VIDEO_MTU_B) -> list[bytes]:
    """Tello-style: SPS and PPS alone in their own datagrams, the rest in MTU chunks."""
    dgrams: list[bytes] = []
    rest = b""
    for t, nal in split_nals(au):
        if t in (7, 8) and not rest:
            dgrams.append(nal)
        else:
            rest += nal
    dgrams.extend(rest[i : i + mtu] for i in range(0, len(rest), mtu))
    return dgrams


def pad_to_multiple(au: bytes, *, mtu: int = TELLO_VIDEO_MTU_B) -> bytes:
    """Append a filler-data NAL (type 12) so the slice part is an exact multiple of mtu.

    Filler NALs are legal anywhere after the primary picture and ignored by decoders.
    """
    params = sum(len(n) for t, n in split_nals(au) if t in (7, 8))
    body = len(au) - params
    # filler NAL = 00 00 00 01 0C ff.. 80 ; minimum 6 bytes
    need = (-(body + 6)) % mtu + 6
    filler = b"\x00\x00\x00\x01\x0c" + b"\xff" * (need - 6) + b"\x80"
    out = au + filler
    assert (len(out) - params) % mtu == 0
    return out
