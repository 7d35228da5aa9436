"""Option errors refuse to arm before anything starts (no run directory)."""

from __future__ import annotations

from pathlib import Path

import pytest

from igate.config import load_config
from igate.runtime.fly import FlyError, FlyOptions, run_fly
from igate.runtime.protocols import ProtocolError


@pytest.mark.parametrize("opts, match", [
    (dict(drone="emulator", camera="drone", protocol="cued-holds"), "--hover-lock"),
    (dict(drone="none", camera="webcam", record_video=True), "webcam has no H.264"),
    (dict(drone="none", camera="VIDEO", protocol="freestyle"), "--protocol 'freestyle'"),
    (dict(drone="none", camera="VIDEO", rearm_step_pct=0.0), "--rearm-step"),
])
def test_refused_before_a_run_directory(tmp_path: Path, shared_data: Path, opts: dict, match: str) -> None:
    runs = tmp_path / "runs"
    cfg = load_config(overrides=[f"run.runs_dir={str(runs)!r}"])
    video = str(shared_data / "videos" / "gesture_recognizer_test_video.mp4")
    opts = {k: (video if v == "VIDEO" else v) for k, v in opts.items()}
    with pytest.raises(FlyError, match=match):
        run_fly(cfg, FlyOptions(headless=True, command_line=["t"], **opts))
    assert not runs.exists()


def test_bad_trial_script_refused(tmp_path: Path, shared_data: Path) -> None:
    runs = tmp_path / "runs"
    bad = tmp_path / "t.yaml"
    bad.write_text("- {id: x, start_s: 5, end_s: 1}\n")
    cfg = load_config(overrides=[f"run.runs_dir={str(runs)!r}"])
    video = str(shared_data / "videos" / "gesture_recognizer_test_video.mp4")
    with pytest.raises(ProtocolError, match="start_s < end_s"):
        run_fly(cfg, FlyOptions(drone="none", camera=video, trials=str(bad), headless=True, command_line=["t"]))
    assert not runs.exists()
