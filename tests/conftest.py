"""Shared fixtures: paths to the public test data and the registry-shipped faces."""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np
import pytest

from face_helpers import load_bgr

REPO = Path(__file__).resolve().parents[1]
#: ../shared/data beside the checkout (tests may read it; the product never does).
SHARED_DATA = Path(os.environ.get("IGATE_SHARED_DATA", REPO.parent / "shared" / "data"))


@pytest.fixture(scope="session")
def shared_data() -> Path:
    if not SHARED_DATA.is_dir():
        pytest.fail(f"public test data not found at {SHARED_DATA} (set IGATE_SHARED_DATA)")
    return SHARED_DATA


# Face fixtures shared by tests/identity and tests/analysis/faces: real faces, the real
# MediaPipe face detector, the real dlib embedder (session-scoped: model loads are slow,
# MediaPipe ~1 s, dlib ~0.5 s, and dlib costs ~100 ms per face).

@pytest.fixture(scope="session")
def face_detector():
    from igate.perception.faces import FaceDetector

    det = FaceDetector(model_selection=1, min_detection_confidence=0.5)
    yield det
    det.close()


@pytest.fixture(scope="session")
def dlib_embedder():
    from igate.identity.dlib_embedder import DlibEmbedder

    return DlibEmbedder()


@pytest.fixture(scope="session")
def grace_hopper_bgr() -> np.ndarray:
    import matplotlib.cbook as cbook

    return load_bgr(cbook.get_sample_data("grace_hopper.jpg", asfileobj=False))


@pytest.fixture(scope="session")
def astronaut_bgr() -> np.ndarray:
    from skimage import data

    return np.ascontiguousarray(cv2.cvtColor(data.astronaut(), cv2.COLOR_RGB2BGR))


@pytest.fixture(scope="session")
def video_frames(shared_data) -> list[np.ndarray]:
    """Every 2nd frame of the 195-frame 1280x720 test video (BGR), 98 frames."""
    import av

    path = shared_data / "videos" / "gesture_recognizer_test_video.mp4"
    out = []
    with av.open(str(path)) as c:
        for i, fr in enumerate(c.decode(video=0)):
            if i % 2 == 0:
                out.append(fr.to_ndarray(format="bgr24"))
    assert len(out) >= 90
    return out


@pytest.fixture(scope="session")
def pointing_up() -> np.ndarray:
    """MediaPipe's expected landmarks of its pointing_up sample (shared golden landmarks)."""
    from shared_testdata import golden_rows

    row = next(r for r in golden_rows() if r["gesture_label"] == "Pointing_Up" and "rotated" not in r["image"])
    return row["landmarks"]
