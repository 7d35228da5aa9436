"""``run_gesture_eval`` end to end: session files in, JSON + Markdown + PNGs out."""

from __future__ import annotations

import csv
import json

import matplotlib.image as mpimg
import numpy as np
import pytest

from igate.analysis import gesture_eval as ge
from igate.analysis.gesture_eval_report import ReportError, markdown
from igate.gesture.dataset import Session, save_session
from igate.gesture.labels import GESTURES


def _pointing_up(shared_data) -> np.ndarray:
    with (shared_data / "landmarks" / "mediapipe_golden_landmarks.csv").open() as fh:
        for row in csv.DictReader(fh):
            if row["source"].endswith("pointing_up_landmarks.pbtxt") and row["coord_space"] == "image_normalized":
                return np.array([[float(row[f"{a}{i}"]) for a in "xyz"] for i in range(21)])
    raise KeyError("pointing_up")


def _session(base: np.ndarray, sid: str, gain: float, meta: dict, rng, n: int = 24) -> Session:
    rel = base - base[0]
    lms, labels = [], []
    for k, c in enumerate(GESTURES):  # class k = the real hand rotated by k x 50 degrees
        t = np.deg2rad(50 * k)
        rot = rel.copy()
        rot[:, 0] = np.cos(t) * rel[:, 0] - np.sin(t) * rel[:, 1]
        rot[:, 1] = np.sin(t) * rel[:, 0] + np.cos(t) * rel[:, 1]
        for _ in range(n):
            lms.append([0.5, 0.5, 0.0] + rot * gain * rng.uniform(0.9, 1.1) + rng.normal(0, 0.002, (21, 3)))
            labels.append(c)
    m = len(labels)
    return Session(landmarks=np.array(lms), labels=np.array(labels), seq=np.arange(m), t_s=np.arange(m) / 30.0,
                   image_w_px=960, image_h_px=720, handedness=np.array(["Right"] * m),
                   meta={"session_id": sid, **meta})


@pytest.fixture(scope="module")
def session_files(tmp_path_factory, shared_data):
    d = tmp_path_factory.mktemp("sessions")
    base = _pointing_up(shared_data)
    rng = np.random.default_rng(2)
    specs = [("A", 1.0, {"background": "wall", "illumination": "daylight"}),
             ("B", 1.0, {"background": "room", "illumination": "lamp"}),
             ("C", 1.8, {"background": "room", "illumination": "daylight"})]
    return [save_session(d / f"{sid.lower()}.npz", _session(base, sid, g, m, rng)) for sid, g, m in specs]


@pytest.fixture(scope="module")
def hold_files(tmp_path_factory):
    d = tmp_path_factory.mktemp("holds")
    rng = np.random.default_rng(0)
    paths = []
    for name, p_err in (("svm", 0.1), ("rule", 0.4)):
        path = d / f"{name}.csv"
        with path.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["hold_id", "cue", "prediction", "hand_detected"])
            for h in ge.cued_hold_schedule(seed=1):
                for _ in range(20):
                    det = rng.random() > 0.02
                    pred = h.cue if rng.random() > p_err else GESTURES[rng.integers(7)]
                    w.writerow([h.hold_id, h.cue, pred if det else "", int(det)])
        paths.append(path)
    return paths


@pytest.fixture(scope="module")
def run(tmp_path_factory, session_files, hold_files):
    out = tmp_path_factory.mktemp("eval")
    result = ge.run_gesture_eval(session_files, out_dir=out, variant="compare", seed=42, hold_records=hold_files)
    return out, result


def test_run_writes_json_markdown_and_pngs(run):
    out, result = run
    data = json.loads((out / "gesture_eval.json").read_text())  # strict JSON: NaN written as null
    assert data["schema"] == ge.SCHEMA
    assert data["variants"] == ["image", "scale_invariant"]
    assert [s["name"] for s in data["sessions"]] == ["A", "B", "C"]  # session_id from the file
    assert data["by_variant"]["image"]["transfer"]["matrix"][0][0] is None
    assert data["summary"]["image"]["loso_mean"] == pytest.approx(result["summary"]["image"]["loso_mean"])
    # The larger hand in C hurts image features and not scale-invariant ones.
    assert data["summary"]["scale_invariant"]["loso_mean"] > data["summary"]["image"]["loso_mean"]
    for name in ("transfer_image.png", "transfer_scale_invariant.png", "loso_confusion_image.png",
                 "holds_confusion_svm.png", "holds_confusion_rule.png"):
        img = mpimg.imread(out / name)
        assert img.ndim == 3 and img.shape[0] > 100 and img.shape[1] > 100
    md = (out / "gesture_eval.md").read_text()
    assert "## Three protocols" in md and "| scale_invariant |" in md
    assert "train \\ test" in md and "| illumination |" in md
    assert "## Cued holds: svm" in md and "| Per hold |" in md and "| FORWARD |" in md
    assert "## Accuracy gap svm − rule" in md


def test_run_scores_holds_and_gap(run):
    _, result = run
    svm, rule = result["cued_holds"]["svm"], result["cued_holds"]["rule"]
    assert svm["per_hold"]["n"] == rule["per_hold"]["n"] == 42
    assert svm["per_frame"]["n"] == 42 * 20
    assert svm["per_frame"]["accuracy"] > rule["per_frame"]["accuracy"]
    gap = result["cued_hold_gap"]
    assert (gap["a"], gap["b"]) == ("svm", "rule")
    assert gap["gap"] == pytest.approx(svm["per_frame"]["accuracy"] - rule["per_frame"]["accuracy"])
    assert sum(d["contribution"] for d in gap["per_class"].values()) == pytest.approx(gap["gap"])


def test_markdown_table_iii_layout():
    cue = np.repeat(GESTURES, 10)
    pred = cue.copy()
    pred[cue == "BACK"] = "LEFT"
    det = np.ones(cue.size, bool)
    det[cue == "FORWARD"] = [False] * 2 + [True] * 8
    rec = ge.HoldRecords(np.repeat(np.arange(7), 10), cue, pred, det)
    md = markdown({"cued_holds": {"x": ge.score_cued_holds(rec, n_boot=100)}})
    assert "| FORWARD | 0.800 (1.000) | 1.000 | 0.889 |" in md  # bracketed: given detection
    assert "| BACK | 0.000 | 0.000 | 0.000 |" in md
    assert "| LEFT | 1.000 | 0.500 | 0.667 |" in md
    assert "| Per hold | 0.857 [0.487, 0.974] |" in md  # 6 of 7 holds (only BACK is misread)


def test_run_bad_inputs(tmp_path, session_files):
    corrupt = tmp_path / "corrupt.npz"
    corrupt.write_bytes(b"PK\x03\x04 not really a zip")
    with pytest.raises(ge.GestureEvalError, match="corrupt.npz"):
        ge.run_gesture_eval([corrupt], out_dir=tmp_path / "o")
    with pytest.raises(ge.GestureEvalError, match="nothing to evaluate"):
        ge.run_gesture_eval([], out_dir=tmp_path / "o")
    with pytest.raises(ge.GestureEvalError, match="given twice"):
        ge.run_gesture_eval([session_files[0], session_files[0]], out_dir=tmp_path / "o")
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(ReportError, match="cannot write"):
        ge.run_gesture_eval(session_files[:2], out_dir=blocker / "sub", variant="scale_invariant", plots=False)


def test_hold_only_run_with_landmark_columns_reports_digit_extension(tmp_path, shared_data):
    up = _pointing_up(shared_data)
    path = tmp_path / "capture.csv"
    header = ["hold_id", "cue", "prediction", "hand_detected"] + [f"{a}{i}" for i in range(21) for a in "xyz"]
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for k in range(6):
            w.writerow([0, "UP", "UP", 1] + up.reshape(-1).tolist())
        w.writerow([0, "UP", "", 0] + [""] * 63)  # no hand: empty landmark cells
        for k in range(4):
            w.writerow([1, "BACK", "LEFT" if k < 3 else "BACK", 1] + up.reshape(-1).tolist())
    rec = ge.load_hold_records(path)
    assert rec.landmarks.shape == (11, 21, 3) and np.isnan(rec.landmarks[6]).all()
    result = ge.run_gesture_eval([], out_dir=tmp_path / "out", hold_records=[path], plots=False)
    cells = {(c["cue"], c["prediction"]): c for c in result["cued_holds"]["capture"]["extension_by_cue_prediction"]}
    assert set(cells) == {("UP", "UP"), ("BACK", "LEFT"), ("BACK", "BACK")}  # detected frames only
    assert cells[("UP", "UP")]["n"] == 6 and cells[("BACK", "LEFT")]["n"] == 3
    expected = ge.digit_extension(up)[0]
    assert cells[("UP", "UP")]["extension"]["index"] == pytest.approx(expected[1])
    md = (tmp_path / "out" / "gesture_eval.md").read_text()
    assert "vocabulary packing" in md and "| BACK | LEFT | 3 |" in md
    bad = tmp_path / "bad.csv"
    bad.write_text(path.read_text().replace("\n0,UP,UP,1,", "\n0,UP,UP,1,oops,", 1))
    with pytest.raises(ge.GestureEvalError, match="line 2.*landmark"):
        ge.load_hold_records(bad)
