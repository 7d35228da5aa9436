"""Identity fixtures: real faces, the real MediaPipe face detector, the real dlib embedder.

Model loads are slow (MediaPipe ~1 s, dlib ~0.5 s) and dlib costs ~100 ms per face, so
everything is session-scoped and image counts are kept modest.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from identity_helpers import load_bgr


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
