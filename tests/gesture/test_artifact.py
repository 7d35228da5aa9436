"""The .npz artifact: round trip, hash pinning, and refusal of everything else."""

from __future__ import annotations

import hashlib
import io
import json
import pickle
import zipfile

import numpy as np
import pytest

from shared_testdata import data_path
from igate.gesture.artifact import ArtifactError, load_artifact, save_artifact
from igate.gesture.features import features_matrix
from igate.gesture.importers import import_kinivi_csv
from igate.gesture.svm import SvmModel, train_svm


@pytest.fixture(scope="module")
def fitted():
    s = import_kinivi_csv(data_path("landmarks", "notbowen_tello7", "keypoint.csv"))
    X = features_matrix("kinivi2d", s.landmarks, s.handedness, False, image_wh_px=s.image_wh_px)
    pipe = train_svm(X, s.labels)
    return pipe, SvmModel.from_pipeline(pipe), X


@pytest.fixture()
def saved(tmp_path, fitted):
    _, model, _ = fitted
    path = tmp_path / "model.npz"
    digest = save_artifact(path, model, metadata={"feature_variant": "kinivi2d", "training_data_sha256": "ab" * 32})
    return path, digest


def test_round_trip_predicts_like_sklearn(saved, fitted):
    pipe, _, X = fitted
    path, digest = saved
    assert digest == hashlib.sha256(path.read_bytes()).hexdigest()
    assert (path.parent / "model.npz.sha256").read_text().split()[0] == digest
    model, meta = load_artifact(path, expected_sha256=digest.upper(), expected_variant="kinivi2d")
    np.testing.assert_array_equal(model.predict(X), pipe.predict(X))
    assert meta["sha256"] == digest and meta["feature_dim"] == 42 and meta["feature_variant"] == "kinivi2d"
    assert meta["library_versions"]["scikit-learn"] and meta["mirror_left"] is False
    with zipfile.ZipFile(path) as z:  # plain .npy members, no pickle anywhere
        assert sorted(z.namelist()) == sorted(
            f"{k}.npy" for k in ("scaler_mean", "scaler_scale", "support_vectors", "dual_coef", "intercept",
                                  "gamma", "classes", "n_support", "metadata_json")
        )


def test_pinned_hash_mismatch_refused(saved):
    path, _ = saved
    with pytest.raises(ArtifactError, match="does not match the pinned"):
        load_artifact(path, expected_sha256="0" * 64)
    with pytest.raises(ArtifactError, match="64 hex"):
        load_artifact(path, expected_sha256="abc")


def test_variant_mismatch_refused(saved):
    with pytest.raises(ArtifactError, match="'kinivi2d', but 'image' was expected"):
        load_artifact(saved[0], expected_variant="image")


def test_modified_file_refused_by_sidecar(saved):
    path, _ = saved
    data = bytearray(path.read_bytes())
    data[-30] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(ArtifactError, match="recorded at save time"):
        load_artifact(path)


def test_corrupt_and_truncated_refused(saved):
    path, _ = saved
    (path.parent / "model.npz.sha256").unlink()
    path.write_bytes(path.read_bytes()[:500])
    with pytest.raises(ArtifactError, match="corrupt"):
        load_artifact(path)
    path.write_bytes(b"hello, not an archive")
    with pytest.raises(ArtifactError, match="not an .npz"):
        load_artifact(path)
    with pytest.raises(ArtifactError, match="cannot read"):
        load_artifact(path.parent / "missing.npz")


class _Boom:
    """Unpickling this would create a file: proves the loader never unpickles."""

    marker = ""

    def __reduce__(self):
        return (open, (self.marker, "w"))


def test_pickle_is_refused_never_loaded(tmp_path, fitted):
    pipe, _, _ = fitted
    marker = tmp_path / "unpickled.txt"
    boom = _Boom()
    boom.marker = str(marker)
    for name, obj in (("pipe.npz", pipe), ("boom.npz", boom)):
        p = tmp_path / name
        p.write_bytes(pickle.dumps(obj))
        with pytest.raises(ArtifactError, match="pickle"):
            load_artifact(p)
    assert not marker.exists()
    # An .npz whose member is an object array (pickled inside) is refused by allow_pickle=False.
    buf = io.BytesIO()
    np.savez(buf, scaler_mean=np.array([boom], dtype=object))
    p = tmp_path / "objects.npz"
    p.write_bytes(buf.getvalue())
    with pytest.raises(ArtifactError, match="refused"):
        load_artifact(p)
    assert not marker.exists()


def _rewrite(path, **changes):
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    meta = json.loads(str(arrays["metadata_json"][()]))
    for k, v in changes.items():
        if k == "meta":
            meta.update(v)
        else:
            arrays[k] = v
    arrays["metadata_json"] = np.array(json.dumps(meta))
    np.savez(path, **arrays)
    (path.parent / (path.name + ".sha256")).unlink(missing_ok=True)


def test_dimension_mismatch_refused(saved):
    path, _ = saved
    _rewrite(path, meta={"feature_variant": "image"})
    with pytest.raises(ArtifactError, match="feature dimension mismatch.*needs 63"):
        load_artifact(path)


def test_edited_parameters_refused(saved):
    path, _ = saved
    with np.load(path) as z:
        icpt = z["intercept"].copy()
    icpt[0] += 1.0
    _rewrite(path, intercept=icpt)
    with pytest.raises(ArtifactError, match="params_sha256"):
        load_artifact(path)


def test_wrong_schema_and_missing_arrays_refused(tmp_path, saved):
    path, _ = saved
    _rewrite(path, meta={"schema": "something/9"})
    with pytest.raises(ArtifactError, match="schema"):
        load_artifact(path)
    p = tmp_path / "partial.npz"
    np.savez(p, scaler_mean=np.zeros(3))
    with pytest.raises(ArtifactError, match="missing arrays"):
        load_artifact(p)


def test_save_checks(tmp_path, fitted):
    _, model, _ = fitted
    with pytest.raises(ArtifactError, match="feature_variant"):
        save_artifact(tmp_path / "m.npz", model, metadata={})
    with pytest.raises(ArtifactError, match="has 63 features"):
        save_artifact(tmp_path / "m.npz", model, metadata={"feature_variant": "image"})
    with pytest.raises(ArtifactError, match=".npz"):
        save_artifact(tmp_path / "m.pkl", model, metadata={"feature_variant": "kinivi2d"})


# --- issue 18 item 5: class labels outside the vocabulary are refused before arming


def _evil(tmp_path, fitted, bad: str = "EVIL"):
    import dataclasses

    _, model, _ = fitted
    classes = np.array([bad if i == 0 else str(c) for i, c in enumerate(model.classes)])
    evil = SvmModel(dataclasses.replace(model.params, classes=classes))
    path = tmp_path / "evil.npz"
    save_artifact(path, evil, metadata={"feature_variant": "kinivi2d", "training_data_sha256": "ab" * 32})
    return path


def test_a_class_label_outside_the_vocabulary_is_refused_at_load(tmp_path, fitted):
    path = _evil(tmp_path, fitted)
    with pytest.raises(ArtifactError, match=r"class label\(s\) 'EVIL' not in the gesture vocabulary"):
        load_artifact(path)


def test_the_vocabulary_is_read_from_the_labels_module(monkeypatch, tmp_path, fitted):
    from igate.gesture import labels
    from igate.gesture.artifact import model_vocabulary

    assert set(labels.GESTURES) <= set(model_vocabulary()) and labels.NONE not in model_vocabulary()
    path = _evil(tmp_path, fitted, bad="OTHERWISE")
    with pytest.raises(ArtifactError, match="OTHERWISE"):
        load_artifact(path)
    monkeypatch.setattr(labels, "OTHERWISE", "OTHERWISE", raising=False)  # a label the vocabulary gains
    model, _ = load_artifact(path)
    assert "OTHERWISE" in list(model.classes)


def test_fly_with_an_evil_model_is_one_line_non_zero_and_starts_nothing(tmp_path, fitted):
    import subprocess
    import sys

    path = _evil(tmp_path, fitted)
    runs = tmp_path / "runs"
    video = tmp_path / "none.mp4"
    video.write_bytes(b"")  # never opened: the model is checked first
    p = subprocess.run([sys.executable, "-m", "igate", "fly", "--drone", "none", "--camera", str(video),
                        "--classifier", "svm", "--model", str(path), "--headless"],
                       capture_output=True, text=True, timeout=120, cwd=tmp_path)  # run.runs_dir = ./runs
    assert p.returncode != 0
    err = p.stderr.strip().splitlines()
    assert len(err) == 1 and "EVIL" in err[0] and "Traceback" not in p.stderr, p.stderr
    assert not runs.exists() or not any(runs.iterdir())
