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
    assert 0.0 < rej["min_kernel"] < 1.0 and "block" in rej["chosen_on"] and rej["keep_quantile"] == 0.99
