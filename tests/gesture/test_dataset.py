"""The session format: round trip, validation errors, crash-safe per-class parts."""

from __future__ import annotations

import numpy as np
import pytest

from shared_testdata import MEDIAPIPE_WARNINGS
from igate.gesture.dataset import (
    SCHEMA_VERSION,
    DatasetError,
    Session,
    SessionWriter,
    assemble_parts,
    load_session,
    parts_dir_for,
    save_session,
    split_contiguous,
)


pytestmark = MEDIAPIPE_WARNINGS


def test_round_trip(tmp_path, photo_session):
    p = save_session(tmp_path / "s.npz", photo_session)
    back = load_session(p)
    np.testing.assert_array_equal(back.landmarks, photo_session.landmarks)
    np.testing.assert_array_equal(back.labels, photo_session.labels)
    np.testing.assert_array_equal(back.handedness, photo_session.handedness)
    assert back.image_wh_px == (960, 720) and back.meta == photo_session.meta
    assert back.schema_version == SCHEMA_VERSION


def _mk(n=4, **kw):
    args = dict(
        landmarks=np.random.default_rng(0).uniform(size=(n, 21, 3)), labels=["UP"] * n, seq=np.arange(n),
        t_s=np.arange(n) * 0.1, image_w_px=960, image_h_px=720, handedness=["Right"] * n,
        meta={"session_id": "x", "background": "blue wall", "illumination": "daylight", "notes": ""},
    )
    args.update(kw)
    return Session(**args)


def test_validation_errors_name_the_problem(tmp_path):
    with pytest.raises(DatasetError, match="empty session"):
        _mk(0)
    with pytest.raises(DatasetError, match=r"labels \['JUMP'\]"):
        _mk(labels=["UP", "UP", "JUMP", "UP"])
    with pytest.raises(DatasetError, match=r"\(n, 21, 3\)"):
        _mk(landmarks=np.zeros((4, 21, 2)))
    with pytest.raises(DatasetError, match="seq: expected 4"):
        _mk(seq=np.arange(3))
    with pytest.raises(DatasetError, match="handedness"):
        _mk(handedness=["right"] * 4)
    with pytest.raises(DatasetError, match="image size"):
        _mk(image_w_px=0)


def test_load_errors(tmp_path):
    p = tmp_path / "bad.npz"
    p.write_bytes(b"not a zip")
    with pytest.raises(DatasetError, match="not an .npz"):
        load_session(p)
    np.savez(p, landmarks=np.zeros((1, 21, 3)))
    with pytest.raises(DatasetError, match="missing arrays"):
        load_session(p)
    s = _mk()
    good = save_session(tmp_path / "good.npz", s)
    with np.load(good) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["schema_version"] = np.array(99)
    np.savez(p, **arrays)
    with pytest.raises(DatasetError, match="schema_version 99"):
        load_session(p)
    arrays["schema_version"] = np.array(SCHEMA_VERSION)
    for k in ("landmarks", "labels", "seq", "t_s", "handedness"):
        arrays[k] = arrays[k][:0]
    np.savez(p, **arrays)
    with pytest.raises(DatasetError, match="empty session"):
        load_session(p)


def test_crash_loses_at_most_the_class_being_recorded(tmp_path):
    out = tmp_path / "sess.npz"
    w = SessionWriter(out, image_wh_px=(960, 720), meta={"session_id": "sess", "background": "b"})
    rows = [(np.full((21, 3), 0.1 * i), "Right", i, 0.1 * i) for i in range(5)]
    w.write_class("UP", rows)
    w.write_class("DOWN", rows[:3])
    assert w.write_class("LEFT", []) is None  # no usable frame: nothing written
    # ... crash here while recording the next class: no finish(), no session file.
    assert not out.exists()
    recovered = assemble_parts(parts_dir_for(out), out)
    assert recovered.class_counts()["UP"] == 5 and recovered.class_counts()["DOWN"] == 3
    assert load_session(out).n == 8
    with pytest.raises(DatasetError, match="no part files"):
        assemble_parts(tmp_path / "nothing.parts", tmp_path / "x.npz")


def test_split_contiguous_keeps_order_and_classes():
    n = 12
    s = _mk(n, labels=["UP"] * 6 + ["DOWN"] * 6)
    parts = split_contiguous(s, 3)
    assert [p.n for p in parts] == [4, 4, 4]
    assert parts[0].seq.tolist() == [0, 1, 6, 7]
    assert all(p.class_counts()["UP"] == 2 for p in parts)
    assert parts[1].name == "x-part2of3"
    with pytest.raises(DatasetError, match="fewer than"):
        split_contiguous(_mk(2, labels=["UP", "DOWN"]), 2)
