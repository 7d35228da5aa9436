"""Shared helpers for the legacy MediaPipe solutions (import once, convert frames once)."""

from __future__ import annotations

import numpy as np

from igate.errors import UserError
from igate.perception.color import bgr_to_rgb
from igate.perception.types import Frame


class PerceptionError(UserError, ValueError):
    """A frame (or image) the detectors cannot process; names the input and what was expected."""


def frame_rgb(frame: Frame) -> np.ndarray:
    """The frame's BGR image as a contiguous RGB uint8 array (MediaPipe's input)."""
    if not isinstance(frame, Frame):
        raise PerceptionError(f"expected an igate Frame, got {type(frame).__name__}")
    return image_rgb(frame.image_bgr, name=f"frame {frame.seq}")


def image_rgb(image_bgr: np.ndarray, *, name: str = "image") -> np.ndarray:
    img = np.asarray(image_bgr)
    if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
        raise PerceptionError(
            f"{name}: expected an H x W x 3 uint8 BGR image, got shape {img.shape} dtype {img.dtype}"
        )
    if img.shape[0] < 8 or img.shape[1] < 8:
        raise PerceptionError(f"{name}: image {img.shape[1]}x{img.shape[0]} px is too small (min 8x8)")
    return bgr_to_rgb(img)


def solutions():
    """``mediapipe.solutions`` (imported lazily: the import costs ~1 s and pulls TensorFlow Lite)."""
    import warnings  # noqa: PLC0415

    # MediaPipe 0.10.14's legacy API calls a deprecated protobuf method on every result;
    # harmless (shared/notes/dependencies.md) and only noise in logs.
    warnings.filterwarnings("ignore", message=r"SymbolDatabase\.GetPrototype\(\) is deprecated", category=UserWarning)
    import mediapipe as mp  # noqa: PLC0415

    return mp.solutions
