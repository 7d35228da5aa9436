"""bgr_to_rgb: the same pixels as reversing the channel axis, as a new contiguous array."""

from __future__ import annotations

import numpy as np
import pytest

from igate.perception._mp import PerceptionError, image_rgb
from igate.perception.color import bgr_to_rgb


def test_bgr_to_rgb_matches_the_channel_reversal_and_copies():
    rng = np.random.default_rng(7)
    bgr = rng.integers(0, 256, size=(720, 960, 3), dtype=np.uint8)
    rgb = bgr_to_rgb(bgr)
    assert rgb.shape == bgr.shape and rgb.dtype == np.uint8 and rgb.flags["C_CONTIGUOUS"]
    assert np.array_equal(rgb, bgr[:, :, ::-1])
    rgb[0, 0] = 0
    assert not np.shares_memory(rgb, bgr)


def test_bgr_to_rgb_accepts_non_contiguous_views():
    rng = np.random.default_rng(8)
    big = rng.integers(0, 256, size=(100, 200, 3), dtype=np.uint8)
    view = big[10:90:2, 5:195:3]  # strided crop
    assert np.array_equal(bgr_to_rgb(view), view[:, :, ::-1])


def test_image_rgb_still_names_a_bad_input():
    with pytest.raises(PerceptionError, match="frame 7: expected an H x W x 3 uint8 BGR image"):
        image_rgb(np.zeros((10, 10), np.uint8), name="frame 7")
