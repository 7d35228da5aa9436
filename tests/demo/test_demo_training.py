"""The demo's SVM is trained on landmarks of real bundled photos and reads the scene's hand."""

from __future__ import annotations

import pytest

from collections import Counter

import numpy as np

from igate.demo.training import demo_training_session, train_demo_svm


@pytest.mark.slow  # 63 s at load 5.1 on 2 cores (session 6 union of views: 1764 rows; the scene views alone: 31 s at load 4.4-4.9)
def test_demo_svm_reads_the_scenes_pointing_hand(tmp_path) -> None:
    """The SVM `igate demo --classifier svm` trains, on the frames of the scene the demo flies
    (``step_frames``: the real script, the operator's own arm, the follow's standoff).  Before
    session 6 this test only re-read the training views, and every hand of the restaged scene
    read OTHER (its image features are absolute coordinates; no training view was there)."""
    sess = demo_training_session()
    counts = Counter(sess.labels.tolist())
    assert set(counts) == {"UP", "LEFT", "RIGHT", "DOWN", "FORWARD", "BACK", "CENTER", "OTHER"}
    assert min(counts.values()) >= 6  # every class has several real views
    path = train_demo_svm(tmp_path / "demo-svm.npz", session=sess)
    from igate.demo.scene import step_frames
    from igate.gesture.artifact import load_artifact
    from igate.gesture.features import image_features
    from igate.gesture.svm import SvmClassifier
    from igate.perception.hands import HandDetector
    from igate.perception.types import Frame

    model, meta = load_artifact(path)
    assert meta["feature_variant"] == "image"
    # the training views themselves are classified correctly (a sanity floor, not an accuracy claim)
    X = np.stack([image_features(lm) for lm in sess.landmarks])
    acc = float(np.mean(model.predict(X) == sess.labels))
    assert acc >= 0.95
    # issue 17: the open-set reject was chosen on held-out blocks and is in the artifact
    rej = meta["reject"]
    assert 0.0 < rej["min_kernel"] < 1.0 and "block" in rej["chosen_on"] and rej["mode"] == "auto"
    # session 7: the finger-pattern gate learned the demo's vocabulary: pointing is index-only
    # (so horns, index + little finger, cannot read a direction), the V-sign index + middle
    gate = meta["pattern_gate"]
    assert {c: gate["patterns"][c] for c in ("UP", "LEFT", "DOWN", "RIGHT")} == {c: ["index"] for c in
                                                                                ("UP", "LEFT", "DOWN", "RIGHT")}
    assert "index+middle" in gate["patterns"]["FORWARD"] and "index+little" not in sum(gate["patterns"].values(), [])
    # The scene as flown: each step's operator hand reads its direction, reject included; the
    # bystander's raised open hand (side by side, and alone) never reads a motion.
    clf = SvmClassifier.from_artifact(str(path))
    frames = step_frames()
    want = {"gesture-UP": "UP", "gesture-LEFT": "LEFT", "gesture-RIGHT": "RIGHT", "gesture-DOWN": "DOWN",
            "side-operator": "RIGHT", "side-bystander": None, "bystander": None}
    with HandDetector(max_num_hands=4, static_image_mode=True) as hd:
        for i, (step, expected) in enumerate(want.items()):
            hands = hd.detect(Frame(seq=i, image_bgr=frames[step], t_rx=float(i), t_decoded=float(i), decode_ms=0.0))
            assert len(hands) == 1, step
            p = clf.update(hands[0], t_s=float(i))
            if expected is None:
                assert p.label in ("CENTER", "OTHER"), (step, p)
            else:
                assert p.label == expected and p.reason is None, (step, p)


def test_demo_extra_other_rows_are_real_landmarks_with_their_source() -> None:
    """Issue 17: the demo's OTHER class gains landmark rows of two public photos and of the
    shared test video's hand (bundled as landmarks only, with their source and licence per row)."""
    from igate.demo.training import _extra_rows

    s = _extra_rows()
    assert s.image_wh_px == (960, 720) and s.has_depth and set(s.labels.tolist()) == {"OTHER"}
    sources = Counter(r["source"].split(" frame ")[0] for r in s.meta["rows"])
    # Session 6: a second person's thumbs-up, from the shared test video (6 crops in rotations).
    assert set(sources) == {"thumbs_up.jpg", "google_sample_woman_hands.jpg", "gesture_recognizer_test_video.mp4"}
    assert min(sources.values()) >= 24
    frames = {r["source"] for r in s.meta["rows"] if "frame" in r["source"]}
    assert len(frames) == 6 and {round(r["rotation_deg"] / 90) % 4 for r in s.meta["rows"] if "frame" in r["source"]} == {0, 1, 2, 3}
    assert all("Apache-2.0" in r["licence"] for r in s.meta["rows"])
    # MediaPipe output on real views, a hand of >= 48 px (0.05 x 960); every point in or near the
    # frame: the views are where the demo scene shows hands, and there the DOWN hand and the
    # bystander's raised hand cross the picture's edge (MediaPipe places the hidden joints
    # beyond it: up to 1.12 of the height on these rows; the scene's own DOWN hand reads 1.02).
    xy = s.landmarks[:, :, :2]
    assert np.all((xy > -0.15) & (xy < 1.15))
    assert np.mean(np.all((xy > 0.0) & (xy < 1.0), axis=(1, 2))) > 0.5  # 0.67 of the rows
    # placed at the demo's own view positions (derived from the scene's staging)
    from igate.demo.training import demo_view_positions

    centres, drifted = demo_view_positions()
    from igate.demo.training import FRAME_POSITIONS

    allowed = {tuple(round(c, 4) for c in p) for p in centres + drifted + FRAME_POSITIONS}
    assert {tuple(r["position"]) for r in s.meta["rows"]} <= allowed
    span = xy.max(axis=1) - xy.min(axis=1)
    assert np.all(span.max(axis=1) > 0.05)
