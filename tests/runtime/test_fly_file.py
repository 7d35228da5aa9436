"""`igate fly` on a real video with no drone: the whole pipeline, deterministic.

The issue's check: enrolling from the same video, the run goes to the end with one
frames row per decoded frame (195) and the mode changes when the hand appears.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from igate.config import load_config
from igate.runtime.fly import FlyError, FlyOptions, run_fly


TEMPLATES: list = []


@pytest.fixture(scope="module")
def video_run(tmp_path_factory, shared_data: Path) -> Path:
    out = tmp_path_factory.mktemp("runs")
    # The config names the SVM and --classifier rule overrides it: the manifest's config must
    # record the classifier flown (igate check compares the two).
    cfg = load_config(overrides=[f"run.runs_dir={str(out)!r}", "gesture.classifier='svm'"])
    video = shared_data / "videos" / "gesture_recognizer_test_video.mp4"

    def grab(session) -> None:  # the test (not the product) looks at the in-memory template
        TEMPLATES.append(session.identity.template.vector.copy())

    return run_fly(cfg, FlyOptions(drone="none", camera=str(video), classifier="rule", headless=True,
                                   command_line=["test"]), session_hook=grab)


def test_one_frames_row_per_decoded_frame(video_run: Path) -> None:
    frames = pd.read_csv(video_run / "frames.csv")
    assert len(frames) == 195
    assert list(frames["seq"]) == list(range(1, 196))
    assert frames["seq"].is_unique
    # the every-2nd / every-4th throttles count consumed frames
    assert list(frames["hands_ran"]) == [int(i % 2 == 0) for i in range(195)]
    assert list(frames["faces_ran"]) == [int(i % 4 == 1) for i in range(195)]
    # a throttled stage has a cost only where it ran
    assert frames.loc[frames.hands_ran == 0, "hand_ms"].isna().all()
    assert frames.loc[frames.hands_ran == 1, "hand_ms"].notna().all()
    assert frames["svm_ms"].isna().all()  # classifier=rule: only the rule's latency column
    assert frames.loc[frames.hands_ran == 1, "rule_ms"].notna().all()


def test_mode_changes_when_the_hand_appears(video_run: Path) -> None:
    frames = pd.read_csv(video_run / "frames.csv")
    dec = pd.read_csv(video_run / "decisions.csv")
    first_hand = frames.loc[frames.n_hands > 0, "t_rx"].min()
    assert first_hand > frames["t_rx"].min()  # the video starts with a face only
    before = dec[dec.t < first_hand]
    after = dec[dec.t >= first_hand]
    assert set(before["mode"]) <= {"HOVER", "FACE_FOLLOW"}
    assert "GESTURE" in set(after["mode"])
    # the operator enrolled from the same video is authorized on most scored frames
    scored = frames[frames.similarity.notna()]
    assert len(scored) >= 40
    assert scored["authorized"].mean() >= 0.8


def test_rc_at_10_hz_on_the_files_clock(video_run: Path) -> None:
    cmds = pd.read_csv(video_run / "commands.csv")
    rc = cmds[cmds.channel == "rc"]
    duration = 194 / 25
    assert abs(len(rc) - (int(duration * 10) + 1)) <= 1
    assert rc["rc_jitter_ms"].max() < 1.0  # deterministic replay: sends on the exact grid
    assert list(rc["rc_index"]) == list(range(len(rc)))


def test_manifest_and_no_template_in_the_run(video_run: Path) -> None:
    import json

    m = json.loads((video_run / "manifest.json").read_text())
    assert m["classifier"]["name"] == "rule"
    # --classifier rule over a config naming svm: the recorded config says what flew, so check passes
    assert m["config"]["gesture"]["classifier"] == "rule"
    from igate.analysis.check import check_run

    assert "classifier" not in {f.check for f in check_run(video_run).failures}
    assert m["embedder"]["name"] == "dlib" and len(m["embedder"]["model_sha256"]) == 64
    assert (video_run / "summary.json").exists()
    from igate.analysis.faces.scan import scan_for_template

    assert len(TEMPLATES) == 1 and TEMPLATES[0].shape == (128,)
    assert scan_for_template(video_run, TEMPLATES) == []


def test_svm_without_model_refuses_to_arm(tmp_path: Path, shared_data: Path) -> None:
    runs = tmp_path / "runs"
    cfg = load_config(overrides=[f"run.runs_dir={str(runs)!r}"])
    video = shared_data / "videos" / "gesture_recognizer_test_video.mp4"
    with pytest.raises(FlyError, match="--model"):
        run_fly(cfg, FlyOptions(drone="none", camera=str(video), classifier="svm", headless=True))
    bad = tmp_path / "model.npz"
    bad.write_bytes(b"\x80\x04not an artifact")
    with pytest.raises(FlyError, match="refusing to arm.*pickle"):
        run_fly(cfg, FlyOptions(drone="none", camera=str(video), classifier="svm", model_path=str(bad), headless=True))
    assert not runs.exists()  # refused before a run directory was created
