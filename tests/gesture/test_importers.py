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


# --------------------------------------------------------------------------- label maps (issue 17)

from pathlib import Path  # noqa: E402

KAZ = Path(__file__).resolve().parent / "data" / "kazuhito00"


def test_notbowen_preset_is_written_in_the_collectors_words_and_mirrors_explicitly(notbowen):
    from igate.gesture.importers import LABEL_MAPS

    assert LABEL_MAPS["notbowen"].names["Left"] == "LEFT" and LABEL_MAPS["notbowen"].mirrored_labels is True
    assert notbowen.meta["mirrored_labels"] is True and notbowen.meta["label_map"]["Left"] == "RIGHT"
    # The camera-view reading of the same file, asked for explicitly: LEFT and RIGHT swap.
    cam = import_kinivi_csv(data_path("landmarks", "notbowen_tello7", "keypoint.csv"), mirrored_labels=False)
    assert cam.class_counts()["LEFT"] == 176 and cam.class_counts()["RIGHT"] == 147
    assert cam.meta["mirrored_labels"] is False


def test_kazuhito00_subset_with_its_map_gives_the_expected_counts():
    """tests/gesture/data/kazuhito00: every 40th row of the public keypoint.csv (SOURCE.md)."""
    s = import_kinivi_csv(KAZ / "keypoint.csv", label_map="kazuhito00")
    assert s.n == 78 and s.class_counts() == {**{g: 0 for g in
                                                 ("LEFT", "RIGHT", "UP", "DOWN", "FORWARD", "BACK")},
                                              "CENTER": 39, "OTHER": 39}
    assert s.meta["ignored_rows"] == {"Pointer": 34} and s.meta["mirrored_labels"] is None
    # The open hands (Open = CENTER) have every finger extended, the fists (Close = OTHER) none.
    from igate.gesture.features import digit_flexion_deg

    fl = np.array([digit_flexion_deg(lm, image_wh_px=None) for lm in s.landmarks])
    assert np.median(fl[s.labels == "CENTER", 1:].max(axis=1)) < 60
    assert np.median(fl[s.labels == "OTHER", 1:].min(axis=1)) > 120


def test_custom_label_maps_inline_and_file(tmp_path):
    s = import_kinivi_csv(KAZ / "keypoint.csv", label_map="Open=CENTER,Close=OTHER,Pointer=UP")
    assert s.class_counts()["UP"] == 34
    f = tmp_path / "map.csv"
    f.write_text("# file label, IGate label\nOpen,center\nClose,OTHER\nPointer,IGNORE\n")
    assert import_kinivi_csv(KAZ / "keypoint.csv", label_map=str(f)).n == 78
    # LEFT/RIGHT in a custom map: the convention must be stated.
    with pytest.raises(DatasetError, match="mirrored.*--camera-view-labels"):
        import_kinivi_csv(KAZ / "keypoint.csv", label_map="Open=CENTER,Close=OTHER,Pointer=LEFT")
    s = import_kinivi_csv(KAZ / "keypoint.csv", label_map="Open=CENTER,Close=OTHER,Pointer=LEFT", mirrored_labels=True)
    assert s.class_counts()["RIGHT"] == 34
    with pytest.raises(DatasetError, match="'JUMP'.*not IGate labels"):
        import_kinivi_csv(KAZ / "keypoint.csv", label_map="Open=JUMP")
    with pytest.raises(DatasetError, match="not NAME=GESTURE"):
        import_kinivi_csv(KAZ / "keypoint.csv", label_map="Open=CENTER,Close")


def test_unknown_label_names_the_labels_and_the_fix():
    with pytest.raises(DatasetError) as ei:
        import_kinivi_csv(KAZ / "keypoint.csv")  # the default (notbowen) map knows no Open/Close/Pointer
    msg = str(ei.value)
    for frag in ("'Close' (39 rows)", "'Open' (39 rows)", "'Pointer' (34 rows)", "--label-map NAME=GESTURE",
                 "OTHER", "IGNORE", "kazuhito00"):
        assert frag in msg, (frag, msg)


def test_cli_import_with_label_map(tmp_path, capsys):
    from igate.cli.main import main

    out = tmp_path / "kaz.npz"
    assert main(["dataset", "import", str(KAZ / "keypoint.csv"), "--out", str(out), "--label-map", "kazuhito00"]) == 0
    text = capsys.readouterr().out
    assert "78 samples (CENTER 39, OTHER 39)" in text and "ignored rows {'Pointer': 34}" in text
    assert main(["dataset", "import", str(KAZ / "keypoint.csv"), "--out", str(out)]) != 0
    err = capsys.readouterr().err
    assert "'Open' (39 rows)" in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
