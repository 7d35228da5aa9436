"""Protocols 1-2 of the gesture evaluation on known-answer fixtures built from real landmarks.

The synthetic fixture: seven class templates made from MediaPipe's own expected
landmarks (pointing_up, fist, victory; rotations give LEFT/RIGHT/DOWN/BACK), placed at a
palm length of 0.15 x a per-frame gain, plus noise.  Session gains are planted so the
hand-scale overlaps are known by construction:

    A  gain ~ U(0.80, 1.20)                     daylight,   uniform backdrop
    B  gain ~ U(0.95, 1.05)                     artificial, cluttered
    C  70% U(0.95, 1.05), 30% U(1.45, 1.55)     artificial, cluttered
    D  2 x U(0.80, 1.20)  (the planted 2x scale shift)   daylight, cluttered

A's 5th-95th percentile palm range is about [0.82, 1.18] x 0.15, so B lies wholly
inside (overlap 1), exactly 70% of C (28 of 40 frames per class), and none of D.
Palm-length noise is ~1.4% (sigma 0.0015 on each coordinate at 0.15), far from every
boundary, so these fractions are exact, not approximate.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from igate.analysis import gesture_eval as ge
from igate.analysis import stats
from igate.analysis.gesture_eval_report import markdown
from igate.gesture.labels import GESTURES

PALM0 = 0.15
N_PER_CLASS = 40
META = {
    "A": {"background": "uniform blue wall", "illumination": "daylight"},
    "B": {"background": "cluttered", "illumination": "artificial"},
    "C": {"background": "cluttered", "illumination": "artificial"},
    "D": {"background": "cluttered", "illumination": "daylight"},
}


def _golden(path: Path, source_suffix: str) -> np.ndarray:
    with path.open() as fh:
        for row in csv.DictReader(fh):
            if row["source"].endswith(source_suffix) and row["coord_space"] == "image_normalized":
                return np.array([[float(row[f"{a}{i}"]) for a in "xyz"] for i in range(21)])
    raise KeyError(source_suffix)


def _canonical(lm: np.ndarray) -> np.ndarray:
    rel = lm - lm[0]
    return rel / np.hypot(*rel[9, :2])  # unit palm length (wrist -> middle MCP)


def _rot(rel: np.ndarray, deg: float) -> np.ndarray:
    t = np.deg2rad(deg)
    c, s = np.cos(t), np.sin(t)
    out = rel.copy()
    out[:, 0] = c * rel[:, 0] - s * rel[:, 1]
    out[:, 1] = s * rel[:, 0] + c * rel[:, 1]
    return out


@pytest.fixture(scope="module")
def templates(shared_data) -> dict[str, np.ndarray]:
    g = shared_data / "landmarks" / "mediapipe_golden_landmarks.csv"
    up = _canonical(_golden(g, "pointing_up_landmarks.pbtxt"))
    fist = _canonical(_golden(g, "fist_landmarks.pbtxt"))
    victory = _canonical(_golden(g, "victory_landmarks.pbtxt"))
    # Image y points down: rotating "up" by -90 deg sends the index tip to the image's left.
    t = {"CENTER": fist, "UP": up, "DOWN": _rot(up, 180), "LEFT": _rot(up, -90), "RIGHT": _rot(up, 90),
         "FORWARD": victory, "BACK": _rot(victory, 180)}
    assert t["LEFT"][8, 0] < -1.5 and t["RIGHT"][8, 0] > 1.5 and t["UP"][8, 1] < -1.5
    return t


def _session(name, gains, templates, rng, *, noise=0.0015) -> ge.EvalSession:
    lms, labels = [], []
    for c in GESTURES:
        for g in gains:
            wrist = np.array([0.5, 0.55, 0.0]) + np.r_[rng.uniform(-0.01, 0.01, 2), 0.0]
            lms.append(wrist + templates[c] * PALM0 * g + rng.normal(0.0, noise, (21, 3)))
            labels.append(c)
    return ge.EvalSession(name, np.array(lms), np.array(labels), "Right", META[name], (960, 720))


@pytest.fixture(scope="module")
def planted(templates) -> list[ge.EvalSession]:
    rng = np.random.default_rng(0)
    n = N_PER_CLASS
    gains = {
        "A": rng.uniform(0.80, 1.20, n),
        "B": rng.uniform(0.95, 1.05, n),
        "C": np.r_[rng.uniform(0.95, 1.05, 28), rng.uniform(1.45, 1.55, 12)],
        "D": 2.0 * rng.uniform(0.80, 1.20, n),
    }
    return [_session(k, g, templates, rng) for k, g in gains.items()]


@pytest.fixture(scope="module")
def planted_result(planted) -> dict:
    return ge.evaluate_sessions(planted, variants=("image", "scale_invariant"), density_per_class=(10, 20, 40))


def _pair(result, variant, train, test) -> dict:
    return next(p for p in result["by_variant"][variant]["transfer"]["pairs"] if (p["train"], p["test"]) == (train, test))


def test_planted_scale_shift_loso_below_within_session_with_image_features(planted_result):
    img = planted_result["by_variant"]["image"]
    assert img["within_session_mean"] >= 0.99  # iid frames: the split cannot miss
    assert img["loso"]["mean"] < img["within_session_mean"] - 0.01
    # The 2x session is the one that fails to transfer; the others are near perfect.
    per = img["loso"]["per_session"]
    assert per["D"] == min(per.values()) and per["D"] < 0.97
    assert img["transfer"]["matrix"][0][3] < 0.8  # A -> D
    assert _pair(planted_result, "image", "D", "A")["accuracy"] < 0.8
    # LOSO's confusion sums every held-out frame once.
    assert np.sum(img["loso"]["confusion"]) == 4 * 7 * N_PER_CLASS
    assert img["loso"]["pooled"] == pytest.approx(np.mean(list(per.values())))  # equal-size sessions


def test_scale_invariant_features_remove_the_planted_shift(planted_result):
    img = planted_result["by_variant"]["image"]
    si = planted_result["by_variant"]["scale_invariant"]
    assert si["loso"]["per_session"]["D"] > img["loso"]["per_session"]["D"]
    assert si["transfer"]["mean_off_diagonal"] > img["transfer"]["mean_off_diagonal"] + 0.1
    assert si["loso"]["mean"] >= 0.99
    s = planted_result["summary"]
    assert s["scale_invariant"]["loso_mean"] > s["image"]["loso_mean"]


def test_hand_scale_overlap_exact_by_construction(planted_result):
    assert _pair(planted_result, "image", "A", "B")["hand_scale_overlap"] == 1.0
    assert _pair(planted_result, "image", "A", "C")["hand_scale_overlap"] == pytest.approx(0.7)  # 28/40 per class
    for other in "ABC":
        assert _pair(planted_result, "image", other, "D")["hand_scale_overlap"] == 0.0
        assert _pair(planted_result, "image", "D", other)["hand_scale_overlap"] == 0.0
    # The overlap is a property of the landmarks, not of the features.
    assert _pair(planted_result, "scale_invariant", "A", "C")["hand_scale_overlap"] == pytest.approx(0.7)


def test_overlap_predicts_transfer_for_image_features_only(planted_result):
    f = planted_result["by_variant"]["image"]["factors"]
    pairs = planted_result["by_variant"]["image"]["transfer"]["pairs"]
    r = f["pearson_r_with_transfer"]["hand_scale_overlap"]
    assert r == pytest.approx(stats.pearson_r([p["hand_scale_overlap"] for p in pairs], [p["accuracy"] for p in pairs]))
    assert r > 0.5
    # Scale-invariant transfer is constant 1.0 here, so r is undefined -> None in JSON.
    si = planted_result["by_variant"]["scale_invariant"]
    if len({p["accuracy"] for p in si["transfer"]["pairs"]}) == 1:
        assert si["factors"]["pearson_r_with_transfer"]["hand_scale_overlap"] is None


def test_factor_grouping_matches_the_papers_design(planted_result):
    img = planted_result["by_variant"]["image"]
    groups = img["factors"]["groups"]
    # The paper's 12 ordered pairs: neither 2 (B,C), background 2 (A,D), illumination 4, both 4.
    assert {g: d["n"] for g, d in groups.items()} == {"neither": 2, "background": 2, "illumination": 4, "both": 4}
    assert _pair(planted_result, "image", "B", "C")["factor"] == "neither"
    assert _pair(planted_result, "image", "A", "D")["factor"] == "background"
    assert _pair(planted_result, "image", "B", "D")["factor"] == "illumination"
    assert _pair(planted_result, "image", "A", "B")["factor"] == "both"
    bg = [p["accuracy"] for p in img["transfer"]["pairs"] if p["factor"] == "background"]
    il = [p["accuracy"] for p in img["transfer"]["pairs"] if p["factor"] == "illumination"]
    test = img["factors"]["test"]
    assert test["p"] == pytest.approx(stats.exact_permutation_test(bg, il))
    assert test["min_attainable_p"] == pytest.approx(1 / 15)  # 2 vs 4: cannot reach 0.05
    assert test["p"] >= test["min_attainable_p"]
    assert groups["background"]["mean"] == pytest.approx(np.mean(bg))
    assert groups["illumination"]["min"] == pytest.approx(min(il))


def test_transfer_matrix_layout(planted_result):
    t = planted_result["by_variant"]["image"]["transfer"]
    assert t["sessions"] == ["A", "B", "C", "D"]
    m = t["matrix"]
    assert all(m[i][i] is None for i in range(4))
    assert len(t["pairs"]) == 12
    for p in t["pairs"]:
        assert m[t["sessions"].index(p["train"])][t["sessions"].index(p["test"])] == p["accuracy"]


def test_sampling_density_retains_n_per_class(planted, planted_result):
    dens = planted_result["by_variant"]["image"]["sampling_density"]["A"]
    assert [d["per_class"] for d in dens] == [10, 20, 40]
    # 10 per class x 7 = 70 frames, 25% held out (stratified) -> 18 test frames? sklearn: ceil(0.25*70)=18
    assert dens[0]["n_train"] + dens[0]["n_test"] == 70
    assert dens[0]["n_test"] == 18
    assert dens[2]["n_train"] + dens[2]["n_test"] == 7 * N_PER_CLASS
    # A class with fewer frames than asked keeps them all.
    out = ge.sampling_density(planted[0].features("image"), planted[0].labels, per_class=(100,))
    assert out[0]["n_retained_min"] == N_PER_CLASS
    assert out[0]["accuracy"] == planted_result["by_variant"]["image"]["within_session"]["A"]["accuracy"]


def test_sampling_density_exposes_near_duplicate_leakage(templates):
    # A recording of near-duplicates: 8 "bursts" per class, each 50 frames of one pose
    # with tiny jitter, and classes made confusable by large burst-to-burst variation.
    # With many frames per burst a random split always sees the test frame's burst in
    # training; thinning to a few frames per class removes that, and accuracy falls.
    rng = np.random.default_rng(5)
    lms, labels = [], []
    for c in GESTURES:
        for _ in range(8):
            centre = 0.5 + rng.normal(0, 0.05, 2)
            pose = templates[c] * PALM0 * rng.uniform(0.6, 1.6) + rng.normal(0, 0.04, (21, 3))
            for _ in range(50):
                lms.append(np.r_[centre, 0.0] + pose + rng.normal(0, 0.0005, (21, 3)))
                labels.append(c)
    s = ge.EvalSession("bursts", np.array(lms), np.array(labels), "Right", {}, (960, 720))
    curve = ge.sampling_density(s.features("image"), s.labels, per_class=(8, 400), seed=42)
    assert curve[1]["accuracy"] > curve[0]["accuracy"] + 0.05
    assert curve[1]["accuracy"] >= 0.99


def test_factor_changed_rules():
    a = {"background": "wall", "illumination": "day"}
    assert ge.factor_changed(a, {"background": "Wall ", "illumination": "day"}) == "neither"
    assert ge.factor_changed(a, {"background": "room", "illumination": "day"}) == "background"
    assert ge.factor_changed(a, {"background": "wall", "illumination": "lamp"}) == "illumination"
    assert ge.factor_changed(a, {"background": "room", "illumination": "lamp"}) == "both"
    assert ge.factor_changed(a, {"background": "room"}) == "unknown"
    # Imports record "unknown": equal strings must not count as a shared condition.
    unk = {"background": "unknown", "illumination": "unknown"}
    assert ge.factor_changed(unk, unk) == "unknown"


# ----------------------------------------------------------------------------- notbowen


@pytest.fixture(scope="module")
def notbowen_sessions(shared_data) -> list[ge.EvalSession]:
    """notbowen's keypoint.csv (via the importer) cut into 4 contiguous pseudo-sessions.

    Rows are consecutive frames of one collector, grouped by class, so pseudo-session k
    is the k-th contiguous quarter of every class: the closest thing to separate
    recordings this data has (random splits leak).
    """
    from igate.gesture.importers import import_kinivi_csv

    full = import_kinivi_csv(shared_data / "landmarks" / "notbowen_tello7" / "keypoint.csv")
    assert full.n == 1201 and not full.has_depth
    chunks: list[list[np.ndarray]] = [[] for _ in range(4)]
    for c in GESTURES:
        for k, part in enumerate(np.array_split(np.flatnonzero(full.labels == c), 4)):
            chunks[k].append(part)
    return [ge.EvalSession.from_dataset(full.subset(np.sort(np.concatenate(ix)), session_id=f"nb{k}"))
            for k, ix in enumerate(chunks)]


def test_notbowen_pseudo_sessions_loso_and_transfer(notbowen_sessions):
    assert sum(s.n for s in notbowen_sessions) == 1201
    assert all(s.is_2d for s in notbowen_sessions)
    assert ge.resolve_variants("compare", notbowen_sessions) == ("kinivi2d",)
    r = ge.evaluate_sessions(notbowen_sessions, variants=("kinivi2d",), density_per_class=(20,))
    k = r["by_variant"]["kinivi2d"]
    assert set(k["loso"]["per_session"]) == {"nb0", "nb1", "nb2", "nb3"}
    # Held-out chunks of the same collector still transfer, but below the leaky split.
    assert 0.5 < k["loso"]["mean"] <= 1.0
    assert k["transfer"]["mean_off_diagonal"] < k["within_session_mean"]
    assert len(k["transfer"]["pairs"]) == 12
    # Capture metadata "unknown" (an import): every pair is unknown -> no groups, no test.
    assert all(g["n"] == 0 for g in k["factors"]["groups"].values())
    assert k["factors"]["test"]["p"] is None
    # Max-scaled rows carry no hand size: no hand-scale overlap is claimed.
    assert all(p["hand_scale_overlap"] is None for p in k["transfer"]["pairs"])
    assert k["factors"]["pearson_r_with_transfer"]["hand_scale_overlap"] is None
    md = markdown(r)
    assert "## Features: kinivi2d" in md and "| nb0 | 303 | unknown | unknown | – |" in md
    assert np.sum(k["loso"]["confusion"]) == 1201


def test_image_variant_on_2d_data_is_a_clear_error(notbowen_sessions):
    with pytest.raises(ge.GestureEvalError, match="nb0.*kinivi2d"):
        ge.evaluate_sessions(notbowen_sessions[:2], variants=("image",))


# ----------------------------------------------------------------------------- bad input


def test_bad_sessions_are_clear_errors(planted):
    with pytest.raises(ge.GestureEvalError, match="empty"):
        ge.EvalSession("E", np.zeros((0, 21, 3)), np.array([], dtype=str))
    with pytest.raises(ge.GestureEvalError, match=r"\(n, 21, 3\)"):
        ge.EvalSession("E", np.zeros((5, 20, 3)), np.array(["UP"] * 5))
    with pytest.raises(ge.GestureEvalError, match="unknown gesture"):
        ge.EvalSession("E", np.zeros((1, 21, 3)), np.array(["JUMP"]))
    with pytest.raises(ge.GestureEvalError, match="2 labels for 1"):
        ge.EvalSession("E", np.zeros((1, 21, 3)), np.array(["UP", "UP"]))
    with pytest.raises(ge.GestureEvalError, match="unique"):
        ge.evaluate_sessions([planted[0], planted[0]])
    with pytest.raises(ge.GestureEvalError, match="no sessions"):
        ge.evaluate_sessions([])
    one = planted[0].subset(np.flatnonzero(planted[0].labels == "UP")[:1])
    with pytest.raises(ge.GestureEvalError, match="at least 2 classes"):
        ge.within_session(one.features("image"), one.labels)
    with pytest.raises(ge.GestureEvalError, match="unknown feature variant"):
        ge.resolve_variants("pixels", planted)
