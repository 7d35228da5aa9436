"""igate train's function: fit on the stratified 75/25 split, save, report held-out accuracy."""

from __future__ import annotations

import numpy as np
import pytest

from shared_testdata import MEDIAPIPE_WARNINGS
from igate.config import GestureConfig
from igate.gesture.artifact import load_artifact
from igate.gesture.svm import SvmClassifier
from igate.gesture.train import TrainError, load_sessions, train_from_config, train_from_sessions
from igate.perception.hands import hand_reading_from_landmarks


pytestmark = MEDIAPIPE_WARNINGS


def test_train_on_real_photo_landmarks(tmp_path, photo_session):
    res = train_from_config([photo_session], tmp_path / "m.npz", GestureConfig())
    assert res.feature_variant == "image" and res.model.n_features == 63
    n = photo_session.n
    assert res.n_test == int(np.ceil(0.25 * n)) and res.n_train == n - res.n_test
    assert res.heldout_accuracy > 0.8  # distinct poses; views of the same photo are near neighbours
    model, meta = load_artifact(res.path, expected_sha256=res.sha256, expected_variant="image")
    assert meta["heldout_accuracy"] == res.heldout_accuracy
    assert meta["split"] == {"kind": "stratified", "test_fraction": 0.25, "seed": 42}
    assert meta["svm"]["C"] == 10.0 and meta["svm"]["gamma"] == "scale"
    assert len(meta["training_data_sha256"]) == 64
    # The saved model drives the runtime classifier.
    clf = SvmClassifier.from_artifact(str(res.path), expected_sha256=res.sha256)
    i = int(np.flatnonzero(photo_session.labels == "LEFT")[0])
    r = hand_reading_from_landmarks(photo_session.landmarks[i], handedness=photo_session.handedness[i], score=1, seq=1, t_rx=0)
    assert clf.update(r, t_s=0.0).label == model.predict(photo_session.landmarks[i].reshape(1, -1))[0]


def test_same_data_same_hash_and_model(tmp_path, photo_session):
    a = train_from_sessions([photo_session], tmp_path / "a.npz", feature_variant="scale_invariant", mirror_left=True)
    b = train_from_sessions([photo_session], tmp_path / "b.npz", feature_variant="scale_invariant", mirror_left=True)
    assert a.metadata["training_data_sha256"] == b.metadata["training_data_sha256"]
    np.testing.assert_array_equal(a.model.params.support_vectors, b.model.params.support_vectors)
    assert a.heldout_accuracy == b.heldout_accuracy


def test_errors(tmp_path, photo_session):
    with pytest.raises(TrainError, match="no sessions"):
        train_from_sessions([], tmp_path / "m.npz")
    with pytest.raises(TrainError, match="unknown feature variant"):
        train_from_sessions([photo_session], tmp_path / "m.npz", feature_variant="depth")
    tiny = photo_session.subset(np.flatnonzero(photo_session.labels == "UP")[:1])
    with pytest.raises(TrainError, match=">= 2 classes"):
        train_from_sessions([tiny], tmp_path / "m.npz")
    with pytest.raises(Exception, match="expected a session .npz or a kinivi"):
        load_sessions([tmp_path / "x.txt"])
