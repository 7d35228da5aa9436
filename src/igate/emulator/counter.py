"""A machine-readable frame counter drawn into every rendered frame.

Why: latency can then be measured for *any* client (even one we cannot
instrument, such as djitellopy's ``BackgroundFrameRead``) by reading the
counter off the decoded image and looking up the emulator's encode-start
time for that value on the shared monotonic clock.

Layout (for a 960x720 frame; positions scale with the image size): one row of
34 square blocks of 12 px at the bottom-left corner, on a 3 px black margin:
2 marker blocks (white, black), 24 data bits (frame index mod 2**24, MSB
first) and 8 check bits (CRC-8, polynomial 0x07, over the 3 data bytes).
White = luma 235, black = 16 (video range, so H.264's clamping keeps them).
12 px blocks survive libx264 at ultrafast / default CRF easily: each block
covers most of a 16x16 macroblock and the decoder only averages the central
6x6 pixels; the CRC makes a misread return ``None`` rather than a wrong index
(a false accept needs a corrupted value whose CRC also matches: 1 in 256 per
corrupted frame, and corruption itself needs a loss burst).
"""

from __future__ import annotations

import numpy as np

__all__ = ["COUNTER_MODULUS", "draw_counter", "read_counter", "counter_region_px"]

REF_WIDTH_PX = 960
REF_HEIGHT_PX = 720
BLOCK_PX = 12
MARGIN_PX = 3
DATA_BITS = 24
CHECK_BITS = 8
N_BLOCKS = 2 + DATA_BITS + CHECK_BITS
COUNTER_MODULUS = 1 << DATA_BITS  # ~6.5 days at 30 fps before wrap-around
WHITE = 235
BLACK = 16


def _crc8(data: bytes) -> int:
    crc = 0
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x07) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc


def _bits(value: int) -> list[int]:
    value %= COUNTER_MODULUS
    check = _crc8(value.to_bytes(3, "big"))
    data = [(value >> (DATA_BITS - 1 - i)) & 1 for i in range(DATA_BITS)]
    chk = [(check >> (CHECK_BITS - 1 - i)) & 1 for i in range(CHECK_BITS)]
    return [1, 0] + data + chk


def counter_region_px(width_px: int = REF_WIDTH_PX, height_px: int = REF_HEIGHT_PX) -> tuple[int, int, int, int]:
    """(x0, y0, x1, y1) of the counter strip including its black margin."""
    sx, sy = width_px / REF_WIDTH_PX, height_px / REF_HEIGHT_PX
    x1 = MARGIN_PX * 2 + N_BLOCKS * BLOCK_PX
    y0 = REF_HEIGHT_PX - (BLOCK_PX + 2 * MARGIN_PX)
    return 0, int(round(y0 * sy)), int(round(x1 * sx)), height_px


def draw_counter(image_bgr: np.ndarray, value: int) -> np.ndarray:
    """Draw the counter for ``value`` (mod 2**24) in place; returns the image.

    The image must be H x W x 3 uint8 at least 420 x 20 px (scaled layout).
    """
    if image_bgr.ndim != 3 or image_bgr.shape[2] != 3 or image_bgr.dtype != np.uint8:
        raise ValueError(f"draw_counter: expected an HxWx3 uint8 image, got {image_bgr.shape} {image_bgr.dtype}")
    h, w = image_bgr.shape[:2]
    sx, sy = w / REF_WIDTH_PX, h / REF_HEIGHT_PX
    x0, y0, x1, y1 = counter_region_px(w, h)
    image_bgr[y0:y1, x0:x1] = BLACK
    by0 = int(round((REF_HEIGHT_PX - MARGIN_PX - BLOCK_PX) * sy))
    by1 = int(round((REF_HEIGHT_PX - MARGIN_PX) * sy))
    for i, bit in enumerate(_bits(value)):
        bx0 = int(round((MARGIN_PX + i * BLOCK_PX) * sx))
        bx1 = int(round((MARGIN_PX + (i + 1) * BLOCK_PX) * sx))
        image_bgr[by0:by1, bx0:bx1] = WHITE if bit else BLACK
    return image_bgr


def read_counter(image_bgr: np.ndarray) -> int | None:
    """Decode the counter from a (decoded) frame; ``None`` if absent or corrupt.

    Accepts BGR or RGB (the blocks are grey) at any size with the 4:3 layout
    scaled from 960x720.  Never raises for a well-formed image array.
    """
    if not isinstance(image_bgr, np.ndarray) or image_bgr.ndim not in (2, 3):
        return None
    h, w = image_bgr.shape[:2]
    if w < 200 or h < 20:
        return None
    grey = image_bgr if image_bgr.ndim == 2 else image_bgr.mean(axis=2)
    sx, sy = w / REF_WIDTH_PX, h / REF_HEIGHT_PX
    cy = (REF_HEIGHT_PX - MARGIN_PX - BLOCK_PX / 2) * sy
    half_x, half_y = max(1, int(BLOCK_PX * sx / 4)), max(1, int(BLOCK_PX * sy / 4))
    levels = []
    for i in range(N_BLOCKS):
        cx = (MARGIN_PX + (i + 0.5) * BLOCK_PX) * sx
        ys, xs = int(round(cy)), int(round(cx))
        patch = grey[max(0, ys - half_y): ys + half_y, max(0, xs - half_x): xs + half_x]
        if patch.size == 0:
            return None
        levels.append(float(patch.mean()))
    white, black = levels[0], levels[1]
    if white - black < 60:  # markers missing: no counter in this image
        return None
    threshold = (white + black) / 2.0
    bits = [1 if v > threshold else 0 for v in levels[2:]]
    value = 0
    for b in bits[:DATA_BITS]:
        value = (value << 1) | b
    check = 0
    for b in bits[DATA_BITS:]:
        check = (check << 1) | b
    if _crc8(value.to_bytes(3, "big")) != check:
        return None
    return value
