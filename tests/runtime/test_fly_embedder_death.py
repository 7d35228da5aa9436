"""Issue 18 item 3 through `igate fly`: the embedder process killed mid-run is an event,
a console line and a restart, and the summary says so (before: the gate closed for the
rest of the run, silently, exit 0).  The deterministic file replay of test_fly_file."""

from __future__ import annotations

import json
import os
import signal
import threading
import time
from pathlib import Path

import pandas as pd
import pytest

from igate.config import load_config
from igate.runtime.fly import FlyOptions, run_fly


@pytest.mark.slow  # a whole deterministic file run: ~2.5 min at load 26 on the 2 cores
def test_a_killed_embedder_is_logged_restarted_and_identity_comes_back(tmp_path, shared_data: Path) -> None:
    cfg = load_config(overrides=[f"run.runs_dir={str(tmp_path)!r}"])
    video = shared_data / "videos" / "gesture_recognizer_test_video.mp4"
    killed: list[int] = []
    lines: list[str] = []

    def hook(session) -> None:
        worker = session.identity.worker

        def killer() -> None:
            deadline = time.monotonic() + 300
            while worker.stats.results < 3 and time.monotonic() < deadline:
                time.sleep(0.01)
            pid = worker._proc.pid
            os.kill(pid, signal.SIGKILL)
            killed.append(pid)

        threading.Thread(target=killer, daemon=True).start()

    run = run_fly(cfg, FlyOptions(drone="none", camera=str(video), headless=True, command_line=["test"]),
                  session_hook=hook, progress=lines.append)
    assert killed
    ev = pd.read_csv(run / "events.csv")
    kinds = list(ev["kind"])
    assert kinds.count("embedder_died") == 1 and kinds.count("embedder_restarted") == 1
    assert kinds.index("embedder_died") < kinds.index("embedder_restarted")
    assert any(line.startswith("identity: embedder_died") for line in lines)
    summary = json.loads((run / "summary.json").read_text())
    assert summary["embedder"]["restarts"] == 1 and summary["embedder"]["status"] == "ok"
    # identity came back: faces scored after the restart
    t_restart = float(ev.loc[ev.kind == "embedder_restarted", "t"].iloc[0])
    frames = pd.read_csv(run / "frames.csv")
    assert frames.loc[frames.t_rx > t_restart, "similarity"].notna().sum() >= 5
