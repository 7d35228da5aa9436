"""The numpy SVM predictor against scikit-learn on real data (every training and test row)."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.model_selection import train_test_split

from shared_testdata import MEDIAPIPE_WARNINGS, data_path
from igate.gesture.features import features_matrix
from igate.gesture.importers import import_kinivi_csv
from igate.gesture.labels import GESTURES
from igate.gesture.svm import SvmClassifier, SvmError, SvmModel, parse_gamma, train_svm
from igate.perception.hands import hand_reading_from_landmarks


pytestmark = MEDIAPIPE_WARNINGS


@pytest.fixture(scope="module")
def notbowen_xy():
    s = import_kinivi_csv(data_path("landmarks", "notbowen_tello7", "keypoint.csv"))
    X = features_matrix("kinivi2d", s.landmarks, s.handedness, False, image_wh_px=s.image_wh_px)
    return X, s.labels


def _split_fit(X, y):
    X_tr, X_te, y_tr, y_te = train_test_split(X, y, test_size=0.25, random_state=42, stratify=y)
    pipe = train_svm(X_tr, y_tr)
    return pipe, SvmModel.from_pipeline(pipe), X_tr, X_te, y_te


def test_identical_to_sklearn_on_notbowen_every_row(notbowen_xy):
    X, y = notbowen_xy
    pipe, model, X_tr, X_te, y_te = _split_fit(X, y)
    for Xp in (X_tr, X_te):
        np.testing.assert_array_equal(model.predict(Xp), pipe.predict(Xp))
        np.testing.assert_allclose(model.decision_ovr(Xp), pipe.decision_function(Xp), atol=1e-9)
    assert set(model.classes) == set(GESTURES)
    assert np.mean(model.predict(X_te) == y_te) > 0.9


def test_identical_to_sklearn_on_real_63d_photo_landmarks(photo_session):
    for variant in ("image", "scale_invariant"):
        X = features_matrix(variant, photo_session.landmarks, photo_session.handedness, True)
        pipe, model, X_tr, X_te, _ = _split_fit(X, photo_session.labels)
        for Xp in (X_tr, X_te):
            np.testing.assert_array_equal(model.predict(Xp), pipe.predict(Xp))
        # one-sample path agrees with the batch path
        for x, lab in zip(X_te, model.predict(X_te)):
            got, share = model.predict_one(x)
            assert got == lab and 0 < share <= 1.0


def test_binary_sign_convention(notbowen_xy):
    X, y = notbowen_xy
    keep = np.isin(y, ["LEFT", "RIGHT"])
    pipe = train_svm(X[keep], y[keep])
    model = SvmModel.from_pipeline(pipe)
    np.testing.assert_array_equal(model.predict(X), pipe.predict(X))  # every row, incl. other classes


def test_gamma_scale_is_resolved_and_C_used(notbowen_xy):
    X, y = notbowen_xy
    pipe = train_svm(X, y, C=10.0, gamma="scale")
    svc = pipe.named_steps["svc"]
    assert svc.C == 10.0 and svc.kernel == "rbf" and svc.probability is not True  # no Platt refit
    Z = pipe.named_steps["scaler"].transform(X)
    assert SvmModel.from_pipeline(pipe).params.gamma == pytest.approx(1.0 / (X.shape[1] * Z.var()))


def test_confidence_vote_share_and_margin(notbowen_xy):
    X, y = notbowen_xy
    pipe = train_svm(X, y)
    model = SvmModel.from_pipeline(pipe)
    label, share, margin = model.predict_one_margin(X[0])
    ovr = pipe.decision_function(X[:1])[0]
    assert label == pipe.predict(X[:1])[0]
    assert share == pytest.approx(np.max(np.floor(ovr + 0.5)) / 6)  # votes are the integer part (+-1/3)
    assert margin == pytest.approx(np.sort(ovr)[-1] - np.sort(ovr)[-2])


def test_svm_classifier_update(notbowen_xy):
    X, y = notbowen_xy
    model = SvmModel.from_pipeline(train_svm(X, y))
    clf = SvmClassifier(model, feature_variant="kinivi2d", image_wh_px=(1, 1))
    assert clf.update(None, t_s=1.0).label == "none"
    s = import_kinivi_csv(data_path("landmarks", "notbowen_tello7", "keypoint.csv"))
    lm = s.landmarks[10].copy()
    lm[:, 2] = 0.0
    r = hand_reading_from_landmarks(lm, handedness="Right", score=1.0, seq=5, t_rx=0.0)
    p = clf.update(r, t_s=2.0)
    assert p.label == model.predict(X[10])[0] and p.seq == 5 and p.source == "svm"
    with pytest.raises(SvmError, match="expects 42"):
        SvmClassifier(model, feature_variant="image")


def test_bad_inputs():
    with pytest.raises(SvmError, match="at least 2 classes"):
        train_svm(np.zeros((4, 3)), ["UP"] * 4)
    with pytest.raises(SvmError, match="NaN"):
        train_svm(np.full((4, 3), np.nan), ["UP", "UP", "DOWN", "DOWN"])
    with pytest.raises(SvmError, match="gamma"):
        parse_gamma("fast")
    assert parse_gamma("0.5") == 0.5
    model = SvmModel.from_pipeline(train_svm(np.random.default_rng(0).normal(size=(20, 4)), ["A", "B"] * 10))
    with pytest.raises(SvmError, match=r"\(n, 4\)"):
        model.predict(np.zeros((2, 5)))
