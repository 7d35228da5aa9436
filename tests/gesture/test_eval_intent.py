"""`igate eval gesture` for command intent (issue 17): macro-F1, --blocks, the false-command rate."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from shared_testdata import MEDIAPIPE_WARNINGS, data_path
from igate.analysis.gesture_eval import GestureEvalError, HoldRecords, macro_f1, run_gesture_eval, score_cued_holds
from igate.analysis.intent_eval import false_command_rate
from igate.gesture.dataset import save_session
from igate.gesture.importers import import_kinivi_csv

pytestmark = MEDIAPIPE_WARNINGS
# The notbowen evaluation costs ~20-40 s (4 SVM folds x 4 inner reject fits): slow.
slow = pytest.mark.slow
NONVOCAB = Path(__file__).resolve().parent / "data" / "nonvocab_hands.npz"


@pytest.fixture(scope="module")
def notbowen_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("nb") / "notbowen.npz"
    save_session(p, import_kinivi_csv(data_path("landmarks", "notbowen_tello7", "keypoint.csv")))
    return p


@pytest.fixture(scope="module")
def result(notbowen_file, tmp_path_factory):
    out = tmp_path_factory.mktemp("ev")
    return run_gesture_eval([notbowen_file], out_dir=out, variant="kinivi2d", blocks=4, nonvocab=[NONVOCAB], plots=False), out


@slow
def test_blocks_make_a_blocked_leave_one_session_out_with_macro_f1(result):
    res, out = result
    assert res["blocks"]["k"] == 4
    v = res["by_variant"]["kinivi2d"]
    loso = v["loso"]
    assert len(loso["per_session"]) == 4 and all("-part" in n for n in loso["per_session"])
    conf = np.array(loso["confusion"])
    assert conf.sum() == 1201 and loso["labels"] == ["CENTER", "LEFT", "RIGHT", "UP", "DOWN", "FORWARD", "BACK"]
    assert loso["macro_f1"] == pytest.approx(macro_f1(conf))
    for w in v["within_session"].values():
        assert np.array(w["confusion"]).sum() == w["n_test"] and 0.0 <= w["macro_f1"] <= 1.0
    md = (out / "gesture_eval.md").read_text()
    assert "macro-F1" in md and "false-command rate" in md


@slow
def test_false_command_rate_beside_acceptance(result):
    res, _ = result
    intent = res["intent"]
    rule, svm = intent["rule"], intent["svm"]
    # The rule: no non-vocabulary hand frame of the shipped public set gives a motion command.
    assert rule["false_command"]["n_frames"] == 3 * 46 and rule["false_command"]["rate"] == 0.0
    name = next(iter(rule["acceptance"]))
    acc = rule["acceptance"][name]
    # The defined set: notbowen's Left/Right rows (index AND little finger out: horns-like) are
    # not pointing hands by the tip test, so they are outside it (counted); the rule reads them
    # OTHER, as it must.  FORWARD/BACK are excluded (depth); kinivi rows read with depth off.
    out = acc["not_in_defined_set"]
    assert out["LEFT"] >= 140 and out["RIGHT"] >= 170 and max(out["UP"], out["DOWN"], out["CENTER"]) <= 5
    assert rule["depth_channel"][name].startswith("off")
    for c in ("UP", "DOWN", "CENTER"):  # pointing up/down and open palms: the target
        assert acc["per_class"][c]["accepted"] >= 0.95, (c, acc["per_class"][c])
    assert acc["rate"] >= 0.95 and acc["excluded"] == {"BACK": 231, "FORWARD": 142}
    every = rule["acceptance_all_cued_rows"][name]["per_class"]
    assert every["LEFT"]["answers"] == {"OTHER": 147} and every["RIGHT"]["answers"] == {"OTHER": 176}
    # Lateral reading on real pointing hands: the UP/DOWN rows rotated +-90 deg in-plane.
    lat = rule["lateral_from_rotated_rows"][name]
    assert lat["n"] == 2 * (acc["per_class"]["UP"]["n"] + acc["per_class"]["DOWN"]["n"]) and lat["rate"] >= 0.95
    assert set(lat["per_class"]["LEFT"]["answers"]) <= {"LEFT", "OTHER"}  # never the wrong direction
    # As deployed (depth on) the rows' recording cuts read FORWARD/BACK: reported beside it.
    assert rule["acceptance_depth_on"][name]["rate"] < acc["rate"]
    # The SVM trained on notbowen alone: high acceptance on held-out blocks, and its false-command
    # rate is reported, not hidden (no OTHER class in that data; see docs/reliability.md).
    assert svm["acceptance"]["rate"] > 0.95 and svm["acceptance"]["n"] == 1201
    # Each fold's reject was chosen automatically inside that fold's training (blind to the set).
    from igate.gesture.train import REJECT_CANDIDATES

    assert svm["reject_mode"] == "auto" and len(svm["reject_keep_quantile_per_fold"]) == 4
    assert set(svm["reject_keep_quantile_per_fold"]) <= set(REJECT_CANDIDATES)
    fc = svm["false_command"]
    assert fc["n_frames"] == 4 * 3 * 46 and fc["motion_frames"] == sum(
        c for a, c in fc["answers"].items() if a not in ("CENTER", "OTHER"))
    assert rule["us_per_reading_median"] < 1000 and svm["us_per_reading_median"] < 1000  # sanity; bench in docs


OTHER_TRAIN = [Path(__file__).resolve().parent / "data" / n for n in ("other_train_photos.npz",
                                                                        "other_train_fists_kazuhito00.npz")]


@slow
def test_svm_with_public_other_rows_meets_the_false_command_target(notbowen_file, tmp_path):
    """notbowen's SVM with OTHER rows from public photos/fists (disjoint from the non-vocabulary
    set) and the reject kept at 97% of held-out rows (session 5's hand choice, made after seeing
    this set's numbers: not blind; the default is now chosen automatically): <= 1% false
    commands, >= 95% acceptance."""
    import dataclasses

    from igate.config import GestureConfig

    cfg = dataclasses.replace(GestureConfig(), svm_reject="quantile", svm_reject_keep_quantile=0.97)
    res = run_gesture_eval([notbowen_file], out_dir=tmp_path, variant="kinivi2d", blocks=4, nonvocab=[NONVOCAB],
                           other_train=OTHER_TRAIN, gesture_cfg=cfg, plots=False)
    svm = res["intent"]["svm"]
    assert svm["other_train_sessions"] == ["other-train-photos", "other-train-fists-kazuhito00"]
    assert svm["false_command"]["n_frames"] == 4 * 3 * 46 and svm["false_command"]["rate"] <= 0.01
    assert svm["acceptance"]["rate"] >= 0.95 and svm["acceptance"]["n"] == 1201


def test_other_train_must_be_disjoint_from_nonvocab(tmp_path):
    kz = Path(__file__).resolve().parent / "data" / "kazuhito00"
    vocab = tmp_path / "kz.npz"
    save_session(vocab, import_kinivi_csv(kz / "keypoint.csv", label_names=kz / "keypoint_classifier_label.csv",
                                          label_map="kazuhito00"))
    with pytest.raises(GestureEvalError, match="shares 46 landmark rows"):
        run_gesture_eval([vocab], out_dir=tmp_path / "o", variant="kinivi2d", nonvocab=[NONVOCAB],
                         other_train=[NONVOCAB], plots=False)
    with pytest.raises(GestureEvalError, match="give --nonvocab too"):
        run_gesture_eval([vocab], out_dir=tmp_path / "o", variant="kinivi2d", other_train=OTHER_TRAIN, plots=False)


def test_tip_pose_agrees_with_public_labels():
    """The defined set's landmark test, checked against labelled rows it was not tuned on:
    the shipped Kazuhito00 subset (Open = palm, Close = fist, Pointer = pointing)."""
    from igate.analysis.intent_eval import tip_pose

    kz = Path(__file__).resolve().parent / "data" / "kazuhito00"
    s = import_kinivi_csv(kz / "keypoint.csv", label_names=kz / "keypoint_classifier_label.csv",
                          label_map={"Open": "CENTER", "Close": "OTHER", "Pointer": "UP"}, mirrored_labels=False)
    poses = np.array([tip_pose(lm) for lm in s.landmarks])
    assert np.mean(poses[s.labels == "CENTER"] == "palm") >= 0.95
    assert np.mean(poses[s.labels == "UP"] == "pointing") >= 0.7
    assert np.mean(poses[s.labels == "OTHER"] == "palm") <= 0.05 and np.mean(poses[s.labels == "OTHER"] == "pointing") <= 0.2


@slow
def test_blocks_need_exactly_one_file(notbowen_file, tmp_path):
    with pytest.raises(GestureEvalError, match="ONE session file"):
        run_gesture_eval([notbowen_file, notbowen_file], out_dir=tmp_path, blocks=4)


def test_macro_f1_matches_scikit_learn():
    from sklearn.metrics import confusion_matrix, f1_score

    rng = np.random.default_rng(3)
    y = rng.choice(["UP", "DOWN", "OTHER"], 200)
    p = np.where(rng.random(200) < 0.7, y, rng.choice(["UP", "DOWN", "OTHER"], 200))
    labels = ["UP", "DOWN", "OTHER"]
    assert macro_f1(confusion_matrix(y, p, labels=labels)) == pytest.approx(f1_score(y, p, average="macro"))


def test_cued_holds_count_other():
    cue = np.array(["UP"] * 6 + ["OTHER"] * 6)
    pred = np.array(["UP", "UP", "OTHER", "UP", "UP", "UP", "OTHER", "OTHER", "LEFT", "CENTER", "OTHER", "OTHER"])
    rec = HoldRecords(hold_id=np.array(["h1"] * 6 + ["h2"] * 6), cue=cue, prediction=pred,
                      hand_detected=np.ones(12, dtype=bool))
    sc = score_cued_holds(rec, classes=["UP"])
    assert sc["confusion"]["cols"] == ["UP", "OTHER", "CENTER", "LEFT", "none"]
    assert sc["confusion"]["rows"] == ["UP", "OTHER"]
    assert sc["confusion"]["matrix"] == [[5, 1, 0, 0, 0], [0, 4, 1, 1, 0]]
    assert sc["false_command_rate"] == pytest.approx(1 / 6) and sc["n_other_hand_frames"] == 6
    assert false_command_rate(pred[6:])["motion_frames"] == 1
