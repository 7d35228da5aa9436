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


SWEEP_MARKS_M = (0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 2.5, 3.0, 5.0, 6.0)


@pytest.fixture(scope="session")
def rendered_eval(tmp_path_factory, shared_data):
    """The rendered fixtures of ``identity_scenes`` (person-free room views with drawn-face
    posters; grace_hopper at SWEEP_MARKS_M through real H.264; an enrolment video),
    evaluated once with the real detector and dlib (~70 probes, ~12 s) into a cache that
    later tests (the CLI) reuse.  Returns a dict of paths and the FaceEvalReport."""
    from identity_scenes import render_background, render_enrolment, render_sweep

    from igate.config import Config, IdentityConfig
    from igate.identity.evaluate import evaluate_faces

    root = tmp_path_factory.mktemp("rendered")
    paths = {
        "background": render_background(root / "background"),
        "sweep": render_sweep(root / "sweep", SWEEP_MARKS_M, frames_per_mark=4),
        "enrol": render_enrolment(root / "enrol.mp4"),
        "negatives": shared_data / "images" / "hagrid_sample" / "call",
        "cache": root / "cache",
    }
    cfg = Config(identity=IdentityConfig(enrol_n=5))
    # positives: two of the sweep's marks (embedded once although listed twice)
    paths["positives"] = [paths["sweep"] / "1m.mp4", paths["sweep"] / "1.5m.mp4"]
    rep = evaluate_faces(paths["positives"], paths["negatives"], enrol_source=paths["enrol"], cfg=cfg,
                         cache_dir=paths["cache"], workers=1, progress=False,
                         background=paths["background"], sweep=paths["sweep"])
    return {**paths, "report": rep, "cfg": cfg}
