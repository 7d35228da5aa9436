"""The demo's SVM is trained on landmarks of real bundled photos and reads the scene's hand."""

from __future__ import annotations

import pytest

from collections import Counter

import numpy as np

from igate.demo.training import demo_training_session, train_demo_svm


@pytest.mark.slow  # ~26 s on an idle 2-core host: trains the demo SVM on MediaPipe landmarks
def test_demo_svm_reads_the_scenes_pointing_hand(tmp_path) -> None:
    sess = demo_training_session()
    counts = Counter(sess.labels.tolist())
    assert set(counts) == {"UP", "LEFT", "RIGHT", "DOWN", "FORWARD", "BACK", "CENTER", "OTHER"}
    assert min(counts.values()) >= 6  # every class has several real views
    path = train_demo_svm(tmp_path / "demo-svm.npz")
    from igate.gesture.artifact import load_artifact
    from igate.gesture.features import image_features

    model, meta = load_artifact(path)
    assert meta["feature_variant"] == "image"
    # the training views themselves are classified correctly (a sanity floor, not an accuracy claim)
    X = np.stack([image_features(lm) for lm in sess.landmarks])
    acc = float(np.mean(model.predict(X) == sess.labels))
    assert acc >= 0.95
    # issue 17: the open-set reject was chosen on held-out blocks and is in the artifact
    rej = meta["reject"]
    assert 0.0 < rej["min_kernel"] < 1.0 and "block" in rej["chosen_on"] and rej["mode"] == "auto"


def test_demo_extra_other_rows_are_real_landmarks_with_their_source() -> None:
    """Issue 17: the demo's OTHER class gains landmark rows of two public photos and of the
    shared test video's hand (bundled as landmarks only, with their source and licence per row)."""
    from igate.demo.training import _extra_rows

    s = _extra_rows()
    assert s.image_wh_px == (960, 720) and s.has_depth and set(s.labels.tolist()) == {"OTHER"}
    sources = Counter(r["source"].split(" frame ")[0] for r in s.meta["rows"])
    # Session 6: a second person's thumbs-up, from the shared test video (6 crops in rotations).
    assert set(sources) == {"thumbs_up.jpg", "google_sample_woman_hands.jpg", "gesture_recognizer_test_video.mp4"}
    assert min(sources.values()) >= 24
    frames = {r["source"] for r in s.meta["rows"] if "frame" in r["source"]}
    assert len(frames) == 6 and {round(r["rotation_deg"] / 90) % 4 for r in s.meta["rows"] if "frame" in r["source"]} == {0, 1, 2, 3}
    assert all("Apache-2.0" in r["licence"] for r in s.meta["rows"])
    # MediaPipe output on real views: every point inside the frame, a hand of >= 48 px (0.05 x 960).
    xy = s.landmarks[:, :, :2]
    assert np.all((xy > -0.05) & (xy < 1.05))
    span = xy.max(axis=1) - xy.min(axis=1)
    assert np.all(span.max(axis=1) > 0.05)
