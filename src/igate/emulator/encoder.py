"""H.264 encoding (PyAV / libx264) and Tello-style UDP packetisation.

Encoder: libx264, preset ultrafast, tune zerolatency (no lookahead, no
B-frames: one packet out per frame in), yuv420p, IDR every
``idr_interval_s`` (default 1 s, notes section 3: decoders joining mid-stream
recover "in a second or so"), scene-cut IDRs off so the cadence is exact.
x264 repeats SPS/PPS in-band before every IDR (no global header).

Packetisation (notes section 3, what tello_ros and tello-asyncio rely on):
  * SPS and PPS are sent **as their own datagrams** before every IDR (the
    real drone's "13-byte and 8-byte packets before keyframes");
  * the rest of a frame (its slice NAL units, Annex-B start codes kept) is cut
    into 1460-byte datagrams; **the last datagram of a frame is shorter**,
    which is how clients find frame ends;
  * if a frame's payload is an exact multiple of 1460 bytes the short-last
    rule cannot hold by cutting alone, so by default (``exact_multiple='pad'``)
    one ``0x00`` byte is appended: a legal Annex-B ``trailing_zero_8bits``
    that every decoder ignores, giving a 1-byte last datagram.  With
    ``'none'`` the frame is sent as-is (to test a host's fallback, e.g.
    closing a frame when the next start code arrives).
  * x264's SEI (its version banner) is dropped: the real stream has none and
    it only inflates the first IDR.
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction

import av
import cv2
import numpy as np

__all__ = [
    "TELLO_VIDEO_MTU",
    "NAL_SPS",
    "NAL_PPS",
    "NAL_IDR",
    "NAL_SEI",
    "EncodedFrame",
    "H264Encoder",
    "split_annexb",
    "nal_type",
    "packetise",
]

TELLO_VIDEO_MTU = 1460  # bytes per video datagram (notes section 3)
NAL_SLICE = 1
NAL_IDR = 5
NAL_SEI = 6
NAL_SPS = 7
NAL_PPS = 8
START_CODE = b"\x00\x00\x00\x01"


def split_annexb(data: bytes) -> list[bytes]:
    """Split an Annex-B byte stream into NAL units (start codes removed)."""
    nals: list[bytes] = []
    i, n = 0, len(data)
    starts: list[tuple[int, int]] = []  # (start of start code, start of NAL)
    while True:
        j = data.find(b"\x00\x00\x01", i)
        if j < 0:
            break
        sc = j - 1 if j > 0 and data[j - 1] == 0 else j
        starts.append((sc, j + 3))
        i = j + 3
    for k, (_, nal_start) in enumerate(starts):
        end = starts[k + 1][0] if k + 1 < len(starts) else n
        nal = data[nal_start:end]
        if nal:
            nals.append(nal)
    return nals


def nal_type(nal: bytes) -> int:
    """nal_unit_type of a NAL unit without start code."""
    return nal[0] & 0x1F


@dataclass(frozen=True)
class EncodedFrame:
    """One encoded picture: its NAL units (no start codes), in decode order."""

    nals: tuple[bytes, ...]
    index: int  # frame index within this encoder instance

    @property
    def is_idr(self) -> bool:
        return any(nal_type(n) == NAL_IDR for n in self.nals)

    @property
    def has_parameter_sets(self) -> bool:
        types = {nal_type(n) for n in self.nals}
        return NAL_SPS in types and NAL_PPS in types

    @property
    def size_bytes(self) -> int:
        return sum(len(n) + 4 for n in self.nals)


class H264Encoder:
    """libx264 via PyAV; ``encode(bgr)`` -> :class:`EncodedFrame` (one per input frame).

    ``bitrate_kbps`` defaults to 3000: the real stream runs at roughly 3-3.5
    Mbit/s (tellopy logs 360-430 KB/s, notes section 3); ``None`` selects
    constant quality (``crf``) instead.  ``threads`` defaults to 1: on the 2-core target a single x264 thread at
    ultrafast encodes 960x720 in a few ms and leaves the other core to the host
    stack under test (more threads also mean more slices per frame).
    """

    def __init__(
        self,
        *,
        width_px: int = 960,
        height_px: int = 720,
        fps: float = 30.0,
        idr_interval_s: float = 1.0,
        bitrate_kbps: int | None = 3000,
        crf: int = 23,
        threads: int = 1,
    ) -> None:
        if width_px % 2 or height_px % 2:
            raise ValueError(f"H264Encoder: size must be even, got {width_px}x{height_px}")
        if not 1 <= fps <= 60:
            raise ValueError(f"H264Encoder: fps must be 1..60, got {fps}")
        if idr_interval_s <= 0:
            raise ValueError(f"H264Encoder: idr_interval_s must be > 0, got {idr_interval_s}")
        self.width_px, self.height_px = width_px, height_px
        self.fps = fps
        self.gop_frames = max(1, int(round(idr_interval_s * fps)))
        ctx = av.CodecContext.create("libx264", "w")
        ctx.width, ctx.height = width_px, height_px
        ctx.pix_fmt = "yuv420p"
        rate = Fraction(fps).limit_denominator(1000)
        ctx.time_base = 1 / rate
        ctx.framerate = rate
        ctx.thread_count = threads
        params = f"keyint={self.gop_frames}:min-keyint={self.gop_frames}:scenecut=0:bframes=0:repeat-headers=1"
        if bitrate_kbps:
            ctx.bit_rate = int(bitrate_kbps * 1000)
            # VBV of ~4 frames caps keyframes near the real drone's ~35 KB (notes section 3)
            # instead of letting ABR spend 100+ KB on an IDR.
            params += f":vbv-maxrate={int(bitrate_kbps)}:vbv-bufsize={int(bitrate_kbps * 4 / fps)}"
        options = {"preset": "ultrafast", "tune": "zerolatency", "x264-params": params}
        if not bitrate_kbps:
            options["crf"] = str(crf)
        ctx.options = options
        self._ctx = ctx
        self._pts = 0
        self._closed = False

    def encode(self, image_bgr: np.ndarray) -> EncodedFrame:
        if self._closed:
            raise RuntimeError("H264Encoder: encode() after close()")
        if image_bgr.shape != (self.height_px, self.width_px, 3):
            raise ValueError(
                f"H264Encoder: expected a {self.height_px}x{self.width_px}x3 BGR image, got {image_bgr.shape}"
            )
        i420 = cv2.cvtColor(image_bgr, cv2.COLOR_BGR2YUV_I420)
        frame = av.VideoFrame.from_ndarray(i420, format="yuv420p")
        frame.pts = self._pts
        index = self._pts
        self._pts += 1
        data = b"".join(bytes(p) for p in self._ctx.encode(frame))
        nals = tuple(n for n in split_annexb(data) if nal_type(n) != NAL_SEI)
        return EncodedFrame(nals=nals, index=index)

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            try:
                self._ctx.encode(None)  # flush; zerolatency holds no frames, so this returns nothing
            except Exception:  # noqa: BLE001 - best-effort flush at shutdown
                pass

    def __enter__(self) -> "H264Encoder":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def packetise(
    frame: EncodedFrame | list[bytes] | tuple[bytes, ...],
    *,
    mtu: int = TELLO_VIDEO_MTU,
    send_parameter_sets: bool = True,
    exact_multiple: str = "pad",
) -> list[bytes]:
    """Cut one encoded frame into Tello-style video datagrams (see module docstring).

    Returns SPS datagram, PPS datagram (if present and ``send_parameter_sets``),
    then the picture's datagrams: all ``mtu`` bytes except the last, which is
    shorter.
    """
    if exact_multiple not in ("pad", "none"):
        raise ValueError(f"packetise: exact_multiple must be 'pad' or 'none', got {exact_multiple!r}")
    nals = frame.nals if isinstance(frame, EncodedFrame) else tuple(frame)
    out: list[bytes] = []
    body = bytearray()
    for nal in nals:
        t = nal_type(nal)
        if t in (NAL_SPS, NAL_PPS):
            if send_parameter_sets:
                out.append(START_CODE + nal)
            continue
        if t == NAL_SEI:
            continue
        body += START_CODE + nal
    if not body:
        return out
    if len(body) % mtu == 0 and exact_multiple == "pad":
        body += b"\x00"
    for i in range(0, len(body), mtu):
        out.append(bytes(body[i: i + mtu]))
    return out
