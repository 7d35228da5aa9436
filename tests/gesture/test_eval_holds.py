"""Protocol 3 (cued holds) scoring and the paper's two diagnostics, with known answers."""

from __future__ import annotations

import csv

import numpy as np
import pytest
from sklearn.metrics import precision_recall_fscore_support

from igate.analysis import gesture_eval as ge
from igate.analysis import stats
from igate.gesture.labels import GESTURES, NONE

# ----------------------------------------------------------------------------- schedule


def test_schedule_is_six_randomised_rounds_of_seven():
    holds = ge.cued_hold_schedule(seed=7)
    assert len(holds) == 42
    for r in range(6):
        rnd = [h for h in holds if h.round_index == r]
        assert sorted(h.cue for h in rnd) == sorted(GESTURES)  # each class once per round
    assert [h.hold_id for h in holds] == list(range(42))
    # cue, 5 s to form, 6 s recorded; the next cue when recording ends.
    for a, b in zip(holds, holds[1:]):
        assert b.cue_s == pytest.approx(a.record_end_s)
    assert all(h.record_start_s - h.cue_s == 5.0 and h.record_end_s - h.record_start_s == 6.0 for h in holds)
    assert holds[-1].record_end_s == pytest.approx(42 * 11.0)
    # Randomised: seeded, and rounds differ from one another.
    assert ge.cued_hold_schedule(seed=7) == holds
    assert [h.cue for h in ge.cued_hold_schedule(seed=8)] != [h.cue for h in holds]
    orders = {tuple(h.cue for h in holds if h.round_index == r) for r in range(6)}
    assert len(orders) > 1
    with pytest.raises(ge.GestureEvalError, match="rounds"):
        ge.cued_hold_schedule(seed=0, rounds=0)


# ----------------------------------------------------------------------------- scoring


def _records(seed: int = 0, *, frames_per_hold: int = 70, wrong_holds=(), noise_frames: int = 10, miss_frames=0):
    """42 holds; every hold has ``noise_frames`` misread frames (minority) and, for the
    holds in ``wrong_holds``, a majority of frames read as another class.  The first
    ``miss_frames`` frames of every FORWARD hold have no hand."""
    rng = np.random.default_rng(seed)
    hid, cue, pred, det = [], [], [], []
    for h in ge.cued_hold_schedule(seed=seed):
        other = GESTURES[(GESTURES.index(h.cue) + 1) % 7]
        p = [h.cue] * frames_per_hold
        for k in rng.choice(frames_per_hold, noise_frames, replace=False):
            p[k] = other
        if h.hold_id in wrong_holds:
            p = [other] * (frames_per_hold - noise_frames) + [h.cue] * noise_frames
        d = [True] * frames_per_hold
        if h.cue == "FORWARD":
            for k in range(miss_frames):
                d[k] = False
                p[k] = NONE
        hid += [h.hold_id] * frames_per_hold
        cue += [h.cue] * frames_per_hold
        pred += p
        det += d
    return ge.HoldRecords(np.array(hid), np.array(cue), np.array(pred), np.array(det))


def test_per_hold_wilson_reproduces_table_iii():
    rec = _records(wrong_holds=(3, 10, 17, 40))  # 38 of 42 holds correct by majority
    s = ge.score_cued_holds(rec, n_boot=500)
    assert s["per_hold"]["correct"] == 38 and s["per_hold"]["n"] == 42
    assert s["per_hold"]["accuracy"] == pytest.approx(0.905, abs=5e-4)
    assert [round(x, 3) for x in s["per_hold"]["wilson"]] == [0.779, 0.962]
    rec = _records(wrong_holds=tuple(range(0, 42, 4))[:11] + (41,))  # 12 wrong -> 30/42
    s = ge.score_cued_holds(rec, n_boot=500)
    assert s["per_hold"]["correct"] == 30
    assert [round(x, 3) for x in s["per_hold"]["wilson"]] == [0.564, 0.828]


def test_per_frame_accuracy_wilson_and_bootstrap():
    rec = _records(wrong_holds=(3, 10, 17, 40))
    s = ge.score_cued_holds(rec, n_boot=1000, seed=3)
    pf = s["per_frame"]
    # By hand: 38 holds x 60 right + 4 holds x 10 right (cue frames in a wrong hold).
    assert pf["n"] == 42 * 70 and pf["correct"] == 38 * 60 + 4 * 10
    assert pf["wilson"] == pytest.approx(list(stats.wilson_interval(pf["correct"], pf["n"])))
    lo, hi = pf["hold_bootstrap"]
    assert lo < pf["accuracy"] < hi
    # Frames within a hold are correlated: the clustered interval is wider.
    assert hi - lo > pf["wilson"][1] - pf["wilson"][0]
    assert ge.score_cued_holds(rec, n_boot=1000, seed=3)["per_frame"]["hold_bootstrap"] == [lo, hi]


def test_per_class_metrics_match_sklearn_and_detection_conditioning():
    rec = _records(seed=1, wrong_holds=(5,), miss_frames=7)
    s = ge.score_cued_holds(rec, n_boot=200)
    labels = list(GESTURES)
    p, r, f, _ = precision_recall_fscore_support(rec.cue, rec.prediction, labels=labels, zero_division=0)
    for k, c in enumerate(labels):
        d = s["per_class"][c]
        assert d["recall"] == pytest.approx(r[k])
        assert d["precision"] == pytest.approx(p[k])
        assert d["f1"] == pytest.approx(f[k])
    fw = s["per_class"]["FORWARD"]
    # 6 FORWARD holds x 70 frames, 7 per hold undetected.
    assert fw["detection_rate"] == pytest.approx(63 / 70)
    n_correct = fw["recall"] * 6 * 70
    assert fw["recall_given_detection"] == pytest.approx(n_correct / (6 * 63))
    assert fw["recall_given_detection"] > fw["recall"]
    assert s["per_class"]["UP"]["recall_given_detection"] == s["per_class"]["UP"]["recall"]
    assert s["detection_rate"] == pytest.approx(1 - 6 * 7 / (42 * 70))
    conf = np.array(s["confusion"]["matrix"])
    assert s["confusion"]["cols"][-1] == NONE and conf[GESTURES.index("FORWARD"), -1] == 6 * 7
    assert conf.sum() == 42 * 70


def test_undetected_frames_count_as_none_whatever_was_logged():
    rec = ge.HoldRecords(np.array([0, 0, 0]), np.array(["UP"] * 3), np.array(["UP", "UP", "UP"]),
                         np.array([True, False, True]))
    assert rec.prediction.tolist() == ["UP", NONE, "UP"]
    s = ge.score_cued_holds(rec, n_boot=50)
    assert s["per_frame"]["correct"] == 2
    assert s["per_class"]["UP"]["recall_given_detection"] == 1.0


def test_hold_vote_ties_are_not_counted_correct():
    # 3 UP vs 3 LEFT in hold 0: no outright majority for the cue -> wrong.
    rec = ge.HoldRecords(np.array([0] * 6 + [1] * 3), np.array(["UP"] * 6 + ["DOWN"] * 3),
                         np.array(["UP", "LEFT"] * 3 + ["DOWN", "DOWN", "none"]), np.array([True] * 8 + [False]))
    s = ge.score_cued_holds(rec, n_boot=50)
    h0, h1 = s["holds"]
    assert (h0["correct"], h0["vote"]) == (False, "LEFT")
    assert (h1["correct"], h1["vote"]) == (True, "DOWN")


def test_bad_hold_records():
    with pytest.raises(ge.GestureEvalError, match="empty"):
        ge.HoldRecords(np.array([]), np.array([]), np.array([]), np.array([]))
    with pytest.raises(ge.GestureEvalError, match="cue label"):
        ge.HoldRecords(np.array([0]), np.array(["JUMP"]), np.array(["UP"]), np.array([True]))
    with pytest.raises(ge.GestureEvalError, match="prediction"):
        ge.HoldRecords(np.array([0]), np.array(["UP"]), np.array(["FLIP"]), np.array([True]))
    with pytest.raises(ge.GestureEvalError, match="more than one cue"):
        ge.HoldRecords(np.array([0, 0]), np.array(["UP", "DOWN"]), np.array(["UP", "UP"]), np.array([True, True]))
    with pytest.raises(ge.GestureEvalError, match="rows"):
        ge.HoldRecords(np.array([0, 0]), np.array(["UP"]), np.array(["UP", "UP"]), np.array([True, True]))


def test_load_hold_records_csv(tmp_path):
    p = tmp_path / "svm.csv"
    p.write_text("t_s,hold_id,cue,prediction,hand_detected\n0.0,0,UP,UP,1\n0.1,0,UP,,0\n0.2,1,LEFT,BACK,true\n")
    rec = ge.load_hold_records(p)
    assert rec.prediction.tolist() == ["UP", NONE, "BACK"]
    assert rec.hand_detected.tolist() == [True, False, True]
    bad = tmp_path / "bad.csv"
    bad.write_text("hold_id,cue,prediction\n0,UP,UP\n")
    with pytest.raises(ge.GestureEvalError, match="missing column.*hand_detected"):
        ge.load_hold_records(bad)
    bad.write_text("hold_id,cue,prediction,hand_detected\n0,UP,UP,maybe\n")
    with pytest.raises(ge.GestureEvalError, match="line 2.*hand_detected"):
        ge.load_hold_records(bad)
    with pytest.raises(ge.GestureEvalError, match="cannot read"):
        ge.load_hold_records(tmp_path / "absent.csv")


# ----------------------------------------------------------------------------- diagnostics


def test_accuracy_gap_shares_sum_to_the_gap():
    # Classifier a: recall 1 on every class; b: 0 on FORWARD and BACK, 0.9 on UP, 1 elsewhere.
    # 100 frames per class each: gap = (1 + 1 + 0.1) / 7 = 0.3; FORWARD+BACK = 2/7 -> 95.2%.
    cue = np.repeat(GESTURES, 100)
    pred_a = cue.copy()
    pred_b = cue.copy()
    pred_b[cue == "FORWARD"] = "UP"
    pred_b[cue == "BACK"] = "LEFT"
    up = np.flatnonzero(cue == "UP")[:10]
    pred_b[up] = "CENTER"
    g = ge.accuracy_gap_shares(cue, pred_a, cue, pred_b)
    assert g["gap"] == pytest.approx(2.1 / 7)
    assert sum(d["contribution"] for d in g["per_class"].values()) == pytest.approx(g["gap"])
    fb = g["per_class"]["FORWARD"]["share"] + g["per_class"]["BACK"]["share"]
    assert fb == pytest.approx(2 / 2.1)
    assert g["per_class"]["UP"]["contribution"] == pytest.approx(0.1 / 7)
    assert g["per_class"]["LEFT"]["contribution"] == 0.0
    # Different frame counts per capture: contributions still sum to the gap exactly.
    g2 = ge.accuracy_gap_shares(cue, pred_a, cue[:650], pred_b[:650])
    assert sum(d["contribution"] for d in g2["per_class"].values()) == pytest.approx(g2["gap"])


def _hand(little_tip_y: float) -> np.ndarray:
    lm = np.zeros((21, 3))
    lm[9] = [0.0, -1.0, 0.0]  # middle MCP: palm length 1
    lm[17] = [0.3, -0.9, 0.0]  # little MCP
    lm[20] = [0.3, little_tip_y, 0.0]  # little tip straight above its MCP
    lm[2], lm[4] = [-0.3, -0.3, 0.0], [-0.3, -0.7, 0.0]  # thumb MCP -> tip 0.4
    for t, m in ((8, 5), (12, 9), (16, 13)):
        lm[m] = lm[9] if m == 9 else [0.1 * m / 5, -1.0, 0.0]
        lm[t] = lm[m] + [0.0, -0.2, 0.0]
    return lm * 0.1 + [0.5, 0.6, 0.0]  # shift and scale: the ratio must not change


def test_digit_extension_by_hand():
    ext = ge.digit_extension(np.stack([_hand(-1.7), _hand(-1.35)]))
    assert list(ge.DIGITS) == ["thumb", "index", "middle", "ring", "little"]
    np.testing.assert_allclose(ext[:, 4], [0.8, 0.45])
    np.testing.assert_allclose(ext[:, 0], [0.4, 0.4])
    np.testing.assert_allclose(ext[:, 1], [0.2, 0.2])
    # Pixel space on a 4:3 frame: a horizontal palm is 960/720 longer than a vertical one.
    lm = np.zeros((21, 3))
    lm[9] = [0.1, 0.0, 0.0]
    lm[17], lm[20] = [0.0, 0.0, 0.0], [0.0, 0.1, 0.0]
    assert ge.digit_extension(lm, image_wh_px=(960, 720))[0, 4] == pytest.approx(720 / 960)
    assert ge.digit_extension(lm)[0, 4] == pytest.approx(1.0)


def test_digit_extension_on_real_golden_hands(shared_data):
    rows = {}
    with (shared_data / "landmarks" / "mediapipe_golden_landmarks.csv").open() as fh:
        for row in csv.DictReader(fh):
            if row["coord_space"] == "image_normalized" and row["gesture_label"] in ("Pointing_Up", "Closed_Fist"):
                if "rotated" not in row["source"]:
                    rows[row["gesture_label"]] = np.array([[float(row[f"{a}{i}"]) for a in "xy"] + [0.0] for i in range(21)])
    ext = ge.digit_extension(np.stack([rows["Pointing_Up"], rows["Closed_Fist"]]))
    # pointing up: index extended, middle curled; fist: index curled.
    assert ext[0, 1] > 0.5 > ext[1, 1]
    assert ext[0, 1] > 2 * ext[0, 2]


def test_extension_by_cue_prediction_cells():
    lms = np.stack([_hand(-1.7), _hand(-1.35), _hand(-1.35), _hand(-1.8)])
    cells = ge.extension_by_cue_prediction(lms, ["BACK", "BACK", "BACK", "LEFT"], ["LEFT", "BACK", "BACK", "LEFT"])
    by = {(c["cue"], c["prediction"]): c for c in cells}
    assert by[("BACK", "LEFT")]["extension"]["little"] == pytest.approx(0.8)
    assert by[("BACK", "BACK")]["n"] == 2 and by[("BACK", "BACK")]["extension"]["little"] == pytest.approx(0.45)
    assert by[("LEFT", "LEFT")]["extension"]["little"] == pytest.approx(0.9)
    with pytest.raises(ge.GestureEvalError, match="one cue and prediction per frame"):
        ge.extension_by_cue_prediction(lms, ["BACK"], ["LEFT"])


def test_gap_decomposition_on_the_papers_table_iii_recalls():
    # Table III recalls (SVM vs rule), 1000 frames per class for both captures, every
    # miss read as CENTER... or LEFT for CENTER itself.  FORWARD and BACK then carry
    # (0.777 + 0.336 - 0.000 - 0.008) / 7 of a 0.195 gap: 81%, the paper's "82%" (its
    # captures have unequal class frame counts).
    svm = {"CENTER": 0.988, "LEFT": 0.980, "RIGHT": 0.985, "UP": 0.999, "DOWN": 0.920, "FORWARD": 0.777, "BACK": 0.336}
    rule = {"CENTER": 0.881, "LEFT": 0.999, "RIGHT": 0.968, "UP": 0.854, "DOWN": 0.908, "FORWARD": 0.000, "BACK": 0.008}

    def capture(recall):
        cue, pred = [], []
        for c in GESTURES:
            k = round(recall[c] * 1000)
            cue += [c] * 1000
            pred += [c] * k + ["LEFT" if c == "CENTER" else "CENTER"] * (1000 - k)
        return np.array(cue), np.array(pred)

    g = ge.accuracy_gap_shares(*capture(svm), *capture(rule))
    assert g["gap"] == pytest.approx(0.1953, abs=1e-4)
    fb = g["per_class"]["FORWARD"]["contribution"] + g["per_class"]["BACK"]["contribution"]
    assert fb == pytest.approx(1.105 / 7, abs=1e-9)
    assert round(fb / g["gap"], 2) == 0.81
    s = ge.score_cued_holds(ge.HoldRecords(np.repeat(np.arange(7), 1000), *capture(svm), np.ones(7000, bool)), n_boot=10)
    assert s["per_class"]["BACK"]["recall"] == pytest.approx(0.336)
