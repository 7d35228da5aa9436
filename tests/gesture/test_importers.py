"""Kinivi keypoint.csv import on notbowen's real data, and training a 2-D model from it."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shared_testdata import data_path
from igate.gesture.artifact import ArtifactError, load_artifact
from igate.gesture.dataset import DatasetError, split_contiguous
from igate.gesture.features import features_matrix
from igate.gesture.importers import NOTBOWEN_LABEL_MAP, import_kinivi_csv
from igate.gesture.rule import RuleClassifier
from igate.gesture.train import TrainError, train_from_sessions
from igate.perception.hands import hand_reading_from_landmarks


@pytest.fixture(scope="module")
def notbowen():
    return import_kinivi_csv(data_path("landmarks", "notbowen_tello7", "keypoint.csv"))


def test_counts_and_label_map(notbowen):
    assert notbowen.n == 1201
    # README: 0 Up 110, 1 Down 169, 2 Left 176, 3 Right 147, 4 Forward 142, 5 Back 231, 6 Stop 226.
    assert notbowen.class_counts() == {
        "UP": 110, "DOWN": 169, "RIGHT": 176, "LEFT": 147, "FORWARD": 142, "BACK": 231, "CENTER": 226,
    }
    assert NOTBOWEN_LABEL_MAP["Stop"] == "CENTER"
    assert not notbowen.has_depth and notbowen.meta["source"] == "kinivi_keypoint_csv"


def test_unmirrored_geometry_follows_igate_convention(notbowen):
    # After un-mirroring, LEFT rows point to the camera image's left (index tip x < MCP x).
    v = notbowen.landmarks[:, 8, :2] - notbowen.landmarks[:, 5, :2]
    for label, axis, sign in (("LEFT", 0, -1), ("RIGHT", 0, +1), ("UP", 1, -1), ("DOWN", 1, +1)):
        rows = notbowen.labels == label
        assert np.mean(np.sign(v[rows, axis]) == sign) > 0.95, label
    # ... and the rule mostly agrees on the directional classes (kinivi units are
    # max-scaled, so |v| is far above θ_dir; some sideways rows point diagonally upward).
    for label in ("LEFT", "RIGHT", "UP", "DOWN"):
        idx = np.flatnonzero(notbowen.labels == label)
        got = []
        for i in idx:
            lm = notbowen.landmarks[i].copy()
            lm[:, 2] = 0.0
            r = hand_reading_from_landmarks(lm, handedness="Right", score=1, seq=int(i), t_rx=0)
            got.append(RuleClassifier(intent=False).update(r, t_s=0).label)  # geometry only
        assert np.mean(np.array(got) == label) > 0.8, (label, {g: got.count(g) for g in set(got)})


def test_kinivi2d_features_reproduce_the_csv_values(notbowen):
    raw = np.loadtxt(data_path("landmarks", "notbowen_tello7", "keypoint.csv"), delimiter=",")[:, 1:]
    X = features_matrix("kinivi2d", notbowen.landmarks, notbowen.handedness, False, image_wh_px=notbowen.image_wh_px)
    expected = raw.reshape(-1, 21, 2).copy()
    expected[:, :, 0] *= -1
    np.testing.assert_allclose(X, expected.reshape(-1, 42), atol=1e-12)


def test_trains_a_2d_model_and_the_artifact_says_so(tmp_path, notbowen):
    res = train_from_sessions([notbowen], tmp_path / "k.npz", feature_variant="kinivi2d")
    assert res.heldout_accuracy > 0.95  # random split of consecutive frames: leaks, as the README warns
    assert res.n_train + res.n_test == 1201 and res.n_test == 301
    model, meta = load_artifact(tmp_path / "k.npz", expected_sha256=res.sha256)
    assert meta["feature_variant"] == "kinivi2d" and meta["feature_dim"] == 42 and model.n_features == 42
    assert meta["coords"].startswith("2-D")
    with pytest.raises(ArtifactError, match="'image' was expected"):
        load_artifact(tmp_path / "k.npz", expected_variant="image")
    with pytest.raises(TrainError, match="no z"):
        train_from_sessions([notbowen], tmp_path / "x.npz", feature_variant="image")


def test_contiguous_pseudo_sessions_transfer(tmp_path, notbowen):
    parts = split_contiguous(notbowen, 3)
    res = train_from_sessions(parts[:2], tmp_path / "p.npz", feature_variant="kinivi2d")
    X = features_matrix("kinivi2d", parts[2].landmarks, parts[2].handedness, False, image_wh_px=(1, 1))
    acc = float(np.mean(res.model.predict(X) == parts[2].labels))
    assert acc > 1 / 7 + 0.3  # transfers well above chance to the held-out block


def test_bad_csv(tmp_path):
    p = tmp_path / "keypoint.csv"
    labels = ["Up", "Down", "Left", "Right", "Forward", "Back", "Stop"]
    p.write_text("0," + ",".join(["0.1"] * 40) + "\n")
    with pytest.raises(DatasetError, match="line 1: 41 columns; expected 43"):
        import_kinivi_csv(p, label_names=labels)
    p.write_text("9," + ",".join(["0.1"] * 42) + "\n")
    with pytest.raises(DatasetError, match="class_id 9"):
        import_kinivi_csv(p, label_names=labels)
    p.write_text("0," + ",".join(["x"] * 42) + "\n")
    with pytest.raises(DatasetError, match="non-numeric"):
        import_kinivi_csv(p, label_names=labels)
    p.write_text("")
    with pytest.raises(DatasetError, match="no usable rows"):
        import_kinivi_csv(p, label_names=labels)
    with pytest.raises(DatasetError, match="cannot read"):
        import_kinivi_csv(p)  # no label file next to it


@settings(max_examples=40, deadline=None)
@given(n_cols=st.integers(1, 60).filter(lambda n: n != 43))
def test_property_wrong_column_count_always_named(tmp_path_factory, n_cols):
    p = tmp_path_factory.mktemp("csv") / "k.csv"
    p.write_text(",".join(["0"] * n_cols) + "\n")
    with pytest.raises(DatasetError, match=f"{n_cols} columns; expected 43"):
        import_kinivi_csv(p, label_names=["Up"])
