"""The SVM can reject (issue 17): an OTHER class, and an open-set reject chosen on held-out sessions."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from shared_testdata import MEDIAPIPE_WARNINGS
from igate.gesture.dataset import Session, concat_sessions, load_session
from igate.gesture.features import image_features
from igate.gesture.svm import SvmClassifier, SvmError, SvmModel, train_svm
from igate.gesture.train import REJECT_CANDIDATES, TrainError, choose_reject_threshold, train_from_sessions
from igate.perception.hands import hand_reading_from_landmarks

pytestmark = MEDIAPIPE_WARNINGS
NONVOCAB = Path(__file__).resolve().parent / "data" / "nonvocab_hands.npz"


def _reading(lm, seq=0):
    return hand_reading_from_landmarks(lm, handedness="Right", score=1.0, seq=seq, t_rx=0.0, image_wh_px=(960, 720))


def test_kernel_max_matches_scikit_learn(photo_session):
    from sklearn.metrics.pairwise import rbf_kernel

    X = np.stack([image_features(lm) for lm in photo_session.landmarks])
    pipe = train_svm(X, photo_session.labels)
    model = SvmModel.from_pipeline(pipe)
    labels, kmax = model.predict_with_kernel(X)
    assert np.array_equal(labels, pipe.predict(X))
    svc, Z = pipe.named_steps["svc"], pipe.named_steps["scaler"].transform(X)
    K = rbf_kernel(Z, svc.support_vectors_, gamma=svc._gamma)
    sv_class = np.repeat(svc.classes_, svc.n_support_)
    want = np.array([K[i, sv_class == labels[i]].max() for i in range(len(X))])
    np.testing.assert_allclose(kmax, want, rtol=1e-10)
    lab1, share, margin, k1 = model.predict_one_full(X[3])
    assert lab1 == labels[3] and k1 == pytest.approx(kmax[3])


def test_reject_threshold_is_chosen_on_held_out_blocks_and_stored(photo_session, tmp_path):
    res = train_from_sessions([photo_session], tmp_path / "m.npz", feature_variant="image")
    rej = res.metadata["reject"]
    assert "4 contiguous per-class blocks" in rej["chosen_on"] and rej["mode"] == "auto"
    assert rej["n_heldout_rows"] == photo_session.n  # every row is held out exactly once
    # The same held-out readings, recomputed by hand: fit without each block, read the block.
    ids = photo_session.block_ids(4)
    ks, right, true = [], [], []
    for b in range(4):
        tr, te = photo_session.subset(ids != b), photo_session.subset(ids == b)
        m = SvmModel.from_pipeline(train_svm(np.stack([image_features(l) for l in tr.landmarks]), tr.labels))
        lab, k = m.predict_with_kernel(np.stack([image_features(l) for l in te.landmarks]))
        ks.append(k)
        right.append(lab == te.labels)
        true.append(te.labels)
    k, right, true = np.concatenate(ks), np.concatenate(right), np.concatenate(true)
    assert rej["min_kernel"] == pytest.approx(np.quantile(k, 1.0 - rej["keep_quantile"]))

    def accepted(q):  # per class: read right and not rejected at candidate q
        t = np.quantile(k, 1.0 - q) if q < 1 else -1.0
        return {c: float(np.mean((right & (k >= t))[true == c])) for c in set(true.tolist())}

    def retained(q):  # per class: share of its correctly read rows the reject keeps
        t = np.quantile(k, 1.0 - q)
        return {c: float(np.mean(k[right & (true == c)] >= t)) for c in set(true.tolist())}

    base = accepted(1.0)
    assert rej["heldout_acceptance_no_reject"] == pytest.approx(base)
    for cand in rej["candidates"]:
        assert cand["min_kernel"] == pytest.approx(np.quantile(k, 1.0 - cand["keep_quantile"]))
        assert cand["acceptance"] == pytest.approx(accepted(cand["keep_quantile"]))

    def passes(q):
        a, r = accepted(q), retained(q)
        return all((a[c] if base[c] >= 0.95 else r[c]) >= 0.95 for c in base)

    # Blind and automatic: the strictest candidate that passes, from held-out rows only.
    ok = [q for q in REJECT_CANDIDATES if passes(q)]
    assert rej["met"] == bool(ok) and rej["keep_quantile"] == (min(ok) if ok else max(REJECT_CANDIDATES))
    assert [c["keep_quantile"] for c in rej["candidates"]] == list(REJECT_CANDIDATES)
    clf = SvmClassifier.from_artifact(str(res.path))
    assert clf.reject_min_kernel == pytest.approx(rej["min_kernel"])
    # The fixed-quantile mode (session 5's) still gives exactly its quantile.
    q = choose_reject_threshold([photo_session], feature_variant="image", mode="quantile", keep_quantile=0.99)
    assert q["min_kernel"] == pytest.approx(np.quantile(k, 0.01)) and q["keep_quantile"] == 0.99


def test_far_inputs_are_rejected_as_other(photo_session, tmp_path):
    """Real non-vocabulary hands (the shipped public set) mostly fall outside every class of
    a model that never saw such hands: the open-set reject answers OTHER for them."""
    res = train_from_sessions([photo_session], tmp_path / "m.npz", feature_variant="image")
    clf = SvmClassifier.from_artifact(str(res.path))
    nonvocab = load_session(NONVOCAB)
    preds = [clf.update(_reading(lm, i), t_s=0.0) for i, lm in enumerate(nonvocab.landmarks)]
    far = [p for p in preds if p.reason == "svm_reject_far"]
    assert all(p.label == "OTHER" and p.confidence == 0.0 for p in far)
    assert len(far) >= 0.5 * nonvocab.n, [(p.label, round(p.kernel_max, 3)) for p in preds]
    # With the reject disabled the same inputs are all read as commands: the failure the reject fixes.
    open_clf = SvmClassifier(clf.model, feature_variant="image", reject_min_kernel=0.0)
    assert all(open_clf.update(_reading(lm), t_s=0.0).label != "OTHER" for lm in nonvocab.landmarks)


def test_other_class_when_the_training_data_has_one(photo_session, tmp_path):
    nonvocab = load_session(NONVOCAB)
    half = nonvocab.subset(np.arange(nonvocab.n) % 2 == 0, session_id="nonvocab-even")
    both = concat_sessions([photo_session, half], meta={"session_id": "photos+other"})
    res = train_from_sessions([both], tmp_path / "m.npz", feature_variant="image")
    assert res.class_counts["OTHER"] == half.n and "OTHER" in res.model.classes.tolist()
    clf = SvmClassifier.from_artifact(str(res.path))
    # The other half (unseen rows): none gives a motion command.
    rest = nonvocab.subset(np.arange(nonvocab.n) % 2 == 1)
    labels = [clf.update(_reading(lm), t_s=0.0).label for lm in rest.landmarks]
    assert sum(lab not in ("OTHER", "CENTER") for lab in labels) == 0, labels
    assert any(clf.update(_reading(lm), t_s=0.0).reason == "svm_class_other" for lm in half.landmarks)


def test_reject_options_are_validated(photo_session):
    with pytest.raises(TrainError, match="keep quantile"):
        choose_reject_threshold([photo_session], feature_variant="image", keep_quantile=0.0)
    with pytest.raises(TrainError, match="reject mode"):
        choose_reject_threshold([photo_session], feature_variant="image", mode="per_fold")
    with pytest.raises(TrainError, match="min class acceptance"):
        choose_reject_threshold([photo_session], feature_variant="image", min_class_acceptance=0.0)
    X = np.stack([image_features(lm) for lm in photo_session.landmarks])
    model = SvmModel.from_pipeline(train_svm(X, photo_session.labels))
    with pytest.raises(SvmError, match="reject_min_kernel"):
        SvmClassifier(model, feature_variant="image", reject_min_kernel=1.5)


def test_svm_uses_the_readings_own_frame_size(photo_session):
    """kinivi2d features depend on the pixel aspect: the reading's frame size wins over the default."""
    from igate.gesture.features import kinivi2d_features

    lm = photo_session.landmarks[0]
    X = np.stack([kinivi2d_features(l, image_wh_px=(1280, 720)) for l in photo_session.landmarks])
    model = SvmModel.from_pipeline(train_svm(X, photo_session.labels))
    clf = SvmClassifier(model, feature_variant="kinivi2d", image_wh_px=(960, 720))
    r = hand_reading_from_landmarks(lm, handedness="Right", score=1.0, seq=0, t_rx=0.0, image_wh_px=(1280, 720))
    p = clf.update(r, t_s=0.0)
    assert p.margin == pytest.approx(model.predict_one_margin(kinivi2d_features(lm, image_wh_px=(1280, 720)))[2])


def test_igate_train_shows_the_reject_and_the_other_class(tmp_path, capsys):
    """The Kazuhito00 subset (Open = CENTER, Close = OTHER) through the CLI: the printed
    reject was chosen on held-out blocks, and the OTHER class is named."""
    from igate.cli.main import main

    kaz = Path(__file__).resolve().parent / "data" / "kazuhito00" / "keypoint.csv"
    sess = tmp_path / "kaz.npz"
    assert main(["dataset", "import", str(kaz), "--out", str(sess), "--label-map", "kazuhito00"]) == 0
    assert main(["train", str(sess), "--out", str(tmp_path / "m.npz")]) == 0
    out = capsys.readouterr().out
    assert "open-set reject: k_max <" in out and "4 contiguous per-class blocks" in out and "chosen automatically" in out
    assert "held-out acceptance per class: CENTER" in out
    assert "OTHER class: 39 training rows" in out
    # session 7: the finger-pattern gate is stated (no motion class here: nothing to gate)
    assert "finger-pattern gate: a motion label" in out and "no motion class to gate" in out


def test_hand_detector_readings_carry_the_frame_size(static_hands):
    import cv2

    from shared_testdata import data_path

    img = cv2.imread(str(data_path("images", "google_samples", "pointing_up.jpg")))
    view = cv2.resize(img, (640, 360))
    (h,) = static_hands.detect_image(view)
    assert h.image_wh_px == (640, 360)


def test_auxiliary_other_sessions_are_trained_on_in_every_fold_never_held_out(photo_session, tmp_path):
    """A session of OTHER rows only (public non-vocabulary hands) beside a user's session: the
    reject is still calibrated on the user's held-out blocks, the OTHER rows in every fold."""
    aux = load_session(Path(__file__).resolve().parent / "data" / "other_train_photos.npz")
    assert aux.meta["auxiliary"] is True
    other_only = aux.subset(aux.labels == "OTHER", session_id="other-only")
    other_only.meta.pop("auxiliary")  # all-OTHER is auxiliary by itself
    res = train_from_sessions([photo_session, other_only], tmp_path / "m.npz", feature_variant="image")
    rej = res.metadata["reject"]
    assert "blocks of session" in rej["chosen_on"] and "'other-only' in every fold's training" in rej["chosen_on"]
    assert rej["n_heldout_rows"] == photo_session.n and res.class_counts["OTHER"] >= other_only.n
    # Marked auxiliary (it holds CENTER rows too): the same.
    res = train_from_sessions([photo_session, aux], tmp_path / "m2.npz", feature_variant="image")
    assert res.metadata["reject"]["n_heldout_rows"] == photo_session.n
    with pytest.raises(TrainError, match="every session is auxiliary"):
        choose_reject_threshold([other_only, aux], feature_variant="image")


def test_auto_reject_on_notbowen_with_public_other_rows():
    """Known answer on real data (~3 s): notbowen's rows with the shipped public OTHER rows.
    UP is read right on 94.5% of its held-out rows even with no reject, so it is held to the
    reject's cost; LEFT (95.9% with no reject) binds: 0.995 keeps it at 95.2%, 0.99 would give
    93.9%.  Session 5 chose 0.97 by hand after seeing the false-command rate."""
    from shared_testdata import data_path
    from igate.gesture.importers import import_kinivi_csv

    data = Path(__file__).resolve().parent / "data"
    nb = import_kinivi_csv(data_path("landmarks", "notbowen_tello7", "keypoint.csv"))
    aux = [load_session(data / "other_train_photos.npz"), load_session(data / "other_train_fists_kazuhito00.npz")]
    rej = choose_reject_threshold([nb, *aux], feature_variant="kinivi2d")
    assert rej["keep_quantile"] == 0.995 and rej["met"] and rej["below_target_without_reject"] == ["UP"]
    assert rej["heldout_acceptance"]["LEFT"] == pytest.approx(0.952, abs=1e-3)
    assert rej["heldout_acceptance_no_reject"]["UP"] == pytest.approx(0.945, abs=1e-3)
    nxt = next(c for c in rej["candidates"] if c["keep_quantile"] == 0.99)
    assert nxt["acceptance"]["LEFT"] < 0.95
