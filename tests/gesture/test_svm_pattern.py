"""The SVM's finger-pattern gate (session 7, issue 17): a motion label whose finger pattern its
class's training rows never showed reads OTHER (``svm_reject_pattern``).

Known answers on real MediaPipe landmarks; the gates learned from the photo session (the demo's
vocabulary photos) and from notbowen's rows (whose Left/Right are horns); the artifact round trip
and an artifact from before the gate.  Cost ~4 s (notbowen's fit is ~2.5 s of it; the photo
session is shared with the other gesture tests).
"""

from __future__ import annotations

import collections
import csv
from pathlib import Path

import numpy as np
import pytest

from shared_testdata import MEDIAPIPE_WARNINGS, data_path
from igate.gesture.artifact import ArtifactError, save_artifact
from igate.gesture.dataset import load_session
from igate.gesture.svm import (SvmClassifier, SvmModel, finger_pattern, finger_patterns, parse_pattern, pattern_name,
                               train_svm)
from igate.gesture.train import describe_pattern_gate, train_from_sessions
from igate.perception.hands import hand_reading_from_landmarks

pytestmark = MEDIAPIPE_WARNINGS
DATA = Path(__file__).resolve().parent / "data"
EXT = 90.0  # GestureConfig.svm_pattern_extended_max_deg


def _reading(lm, wh=(960, 720), seq=0):
    return hand_reading_from_landmarks(lm, handedness="Right", score=1.0, seq=seq, t_rx=0.0, image_wh_px=wh)


def _golden() -> dict[str, np.ndarray]:
    out = {}
    with open(data_path("landmarks", "mediapipe_golden_landmarks.csv")) as fh:
        for row in csv.DictReader(fh):
            if row["coord_space"] == "image_normalized":
                name = row["source"].rsplit("/", 1)[-1].split("_landmarks")[0]
                out.setdefault(name, np.array([[float(row[f"{a}{i}"] or "nan") for a in "xyz"] for i in range(21)]))
    return out


def test_pattern_names_round_trip():
    assert [pattern_name(p) for p in (0, 1, 3, 9, 15)] == ["none", "index", "index+middle", "index+little",
                                                            "index+middle+ring+little"]
    assert all(parse_pattern(pattern_name(p)) == p for p in range(16))
    with pytest.raises(Exception, match="thumb"):
        parse_pattern("index+thumb")


def test_pattern_is_the_joint_angles_flexion():
    """finger_pattern's fast path = digit_joint_angles_deg's flexion, on real 3-D and 2-D rows."""
    from igate.gesture.features import digit_joint_angles_deg
    from igate.gesture.importers import import_kinivi_csv

    for s in (load_session(DATA / "nonvocab_hands.npz"), load_session(DATA / "other_train_photos.npz"),
              import_kinivi_csv(DATA / "kazuhito00" / "keypoint.csv", label_map="kazuhito00")):
        for ext in (60.0, 90.0, 120.0):
            want = [int(np.dot(digit_joint_angles_deg(lm, image_wh_px=s.image_wh_px).sum(axis=1)[1:] <= ext, (1, 2, 4, 8)))
                    for lm in s.landmarks]
            assert finger_patterns(s.landmarks, image_wh_px=s.image_wh_px, extended_max_deg=ext).tolist() == want


def test_known_patterns_on_real_landmarks():
    """MediaPipe's own expected landmarks (2-D: z is not given) and the committed non-vocabulary
    stills (3-D, 960x720): each pose reads the fingers it shows."""
    g = _golden()
    want = {"pointing_up": "index", "pointing_up_rotated": "index", "victory": "index+middle", "fist": "none",
            "thumb_up": "none", "thumb_up_rotated": "none"}
    got = {k: pattern_name(finger_pattern(g[k], image_wh_px=None, extended_max_deg=EXT)) for k in want}
    assert got == want
    nv = load_session(DATA / "nonvocab_hands.npz")
    pats = finger_patterns(nv.landmarks, image_wh_px=nv.image_wh_px, extended_max_deg=EXT)
    by_pose = collections.defaultdict(collections.Counter)
    for r, p in zip(nv.meta["rows"], pats):
        by_pose[r["pose"]][pattern_name(p)] += 1
    assert by_pose["four (open palm)"] == {"index+middle+ring+little": 15}
    assert by_pose["thumbs-up"] == {"none": 8} and by_pose["fist"] == {"none": 1}
    # "call": thumb and little finger out; the little finger reads extended on most views
    assert by_pose["call"].most_common(1)[0] == ("little", 12) and sum(by_pose["call"].values()) == 17


def test_gate_learned_on_the_photo_session(photo_session, tmp_path):
    """The demo's vocabulary photos: pointing classes index-only, the V-sign index+middle; the
    gate passes the class's own views, rejects them under a gate that does not allow them, and
    never touches CENTER (thumbs-up here) or OTHER."""
    res = train_from_sessions([photo_session], tmp_path / "m.npz", feature_variant="image")
    g = res.metadata["pattern_gate"]
    assert {c: g["patterns"][c] for c in ("UP", "LEFT", "DOWN", "RIGHT")} == {c: ["index"] for c in
                                                                             ("UP", "LEFT", "DOWN", "RIGHT")}
    assert "index+middle" in g["patterns"]["FORWARD"] and "index+middle" in g["patterns"]["BACK"]
    assert "CENTER" not in g["patterns"] and g["extended_max_deg"] == EXT and "block" in g["chosen_on"]
    assert g["min_share"] in [c["min_share"] for c in g["candidates"]]
    clf = SvmClassifier.from_artifact(str(res.path))  # the round trip keeps the gate
    assert clf.pattern_gate == {c: frozenset(parse_pattern(p) for p in v) for c, v in g["patterns"].items()}
    up = [lm for lm, lab in zip(photo_session.landmarks, photo_session.labels) if lab == "UP"]
    assert [clf.update(_reading(lm), t_s=0.0).label for lm in up] == ["UP"] * len(up)
    # The same model, UP allowing only the V-sign's pattern: every UP view reads OTHER, by the gate.
    strict = SvmClassifier(clf.model, feature_variant="image", reject_min_kernel=clf.reject_min_kernel,
                           pattern_gate={**clf.pattern_gate, "UP": [parse_pattern("index+middle")]})
    preds = [strict.update(_reading(lm), t_s=0.0) for lm in up]
    assert [(p.label, p.reason) for p in preds] == [("OTHER", "svm_reject_pattern")] * len(up)
    # A gate allowing nothing leaves CENTER alone (the gate is for motion labels only).
    none = SvmClassifier(clf.model, feature_variant="image", pattern_gate={})
    center = [lm for lm, lab in zip(photo_session.landmarks, photo_session.labels) if lab == "CENTER"]
    plain = SvmClassifier(clf.model, feature_variant="image")
    assert [none.update(_reading(lm), t_s=0.0).label for lm in center] == \
           [plain.update(_reading(lm), t_s=0.0).label for lm in center]
    assert "CENTER" in [none.update(_reading(lm), t_s=0.0).label for lm in center]


def test_notbowen_gate_learns_horns_for_left_right(tmp_path):
    """notbowen's Left/Right rows are horns (little finger out on 98%): the gate learns that, so
    its SVM keeps reading them LEFT/RIGHT (its vocabulary, not the gate's fault); a demo-style
    gate (LEFT index-only) would reject them."""
    from igate.gesture.importers import import_kinivi_csv

    nb = import_kinivi_csv(data_path("landmarks", "notbowen_tello7", "keypoint.csv"))
    res = train_from_sessions([nb], tmp_path / "nb.npz", feature_variant="kinivi2d")
    g = res.metadata["pattern_gate"]
    assert "index+little" in g["patterns"]["LEFT"] and "index+little" in g["patterns"]["RIGHT"]
    clf = SvmClassifier.from_artifact(str(res.path))
    left = nb.subset(np.flatnonzero(nb.labels == "LEFT"))
    preds = [clf.update(_reading(lm, nb.image_wh_px, i), t_s=0.0) for i, lm in enumerate(left.landmarks)]
    assert np.mean([p.label == "LEFT" for p in preds]) >= 0.95
    assert sum(p.reason == "svm_reject_pattern" for p in preds) <= 0.02 * len(preds)
    demo_like = SvmClassifier(clf.model, feature_variant="kinivi2d", reject_min_kernel=clf.reject_min_kernel,
                              pattern_gate={**clf.pattern_gate, "LEFT": [parse_pattern("index")]})
    rej = [demo_like.update(_reading(lm, nb.image_wh_px, i), t_s=0.0).reason for i, lm in enumerate(left.landmarks)]
    assert rej.count("svm_reject_pattern") >= 0.9 * len(rej)


def test_old_artifact_loads_with_the_gate_off_and_says_so(photo_session, tmp_path):
    X = np.stack([lm.reshape(-1) for lm in photo_session.landmarks])
    model = SvmModel.from_pipeline(train_svm(X, photo_session.labels))
    save_artifact(tmp_path / "old.npz", model, metadata={"feature_variant": "image"})  # no pattern_gate
    clf = SvmClassifier.from_artifact(str(tmp_path / "old.npz"))
    assert clf.pattern_gate is None
    assert describe_pattern_gate({})[0].startswith("finger-pattern gate: off")
    assert describe_pattern_gate({}, brief=True) == ["off"]
    save_artifact(tmp_path / "bad.npz", model, metadata={"feature_variant": "image",
                                                         "pattern_gate": {"patterns": {"UP": ["thumb"]},
                                                                          "extended_max_deg": 90.0}})
    with pytest.raises(ArtifactError, match="pattern_gate"):
        SvmClassifier.from_artifact(str(tmp_path / "bad.npz"))


def test_gate_off_by_config(photo_session, tmp_path):
    import dataclasses

    from igate.config import GestureConfig
    from igate.gesture.train import train_from_config

    cfg = dataclasses.replace(GestureConfig(), feature_variant="image", svm_pattern_gate="off")
    res = train_from_config([photo_session], tmp_path / "off.npz", cfg)
    assert "pattern_gate" not in res.metadata and "reject" in res.metadata
    assert SvmClassifier.from_artifact(str(res.path)).pattern_gate is None
