"""A narrator whose backend blocks forever never stalls control (issue 6).

The deterministic file replay of the real test video: every frame is still consumed
and decided, and every 10 Hz RC send still happens, counted on the manual clock.
"""

from __future__ import annotations

import threading
from pathlib import Path

import pandas as pd

from igate.config import load_config
from igate.narrator.worker import Narrator
from igate.runtime.fly import FlyOptions, run_fly


class BlockingBackend:
    """Never returns (ignores its deadline): the worst a model backend can do."""

    name = "blocking"
    is_model = True

    def load(self) -> None:
        pass

    def close(self) -> None:
        pass

    def __init__(self) -> None:
        self.entered = threading.Event()
        self.release = threading.Event()

    def generate(self, messages, *, max_tokens, deadline):  # noqa: ANN001
        self.entered.set()
        self.release.wait()
        return "never"


def test_blocked_narrator_never_stalls_frames_or_rc(tmp_path: Path, shared_data: Path) -> None:
    cfg = load_config(overrides=[f"run.runs_dir={str(tmp_path)!r}"])
    video = shared_data / "videos" / "gesture_recognizer_test_video.mp4"
    backend = BlockingBackend()
    held: list = []

    def hook(session) -> None:
        n = Narrator(sink=lambda row: session.run.write("narrator", row), backend=backend, clock=session.clock,
                     queue_size=2, deadline_s=0.5)
        held.append((n, session))
        session.narrator = n

    try:
        run = run_fly(cfg, FlyOptions(drone="none", camera=str(video), headless=True, command_line=["test"]),
                      session_hook=hook)
        narrator, session = held[0]
        assert backend.entered.is_set()  # the narrator did call the backend, and it is stuck there
        c = session.counters
        frames = pd.read_csv(run / "frames.csv")
        decisions = pd.read_csv(run / "decisions.csv")
        rc = pd.read_csv(run / "commands.csv").query("channel == 'rc'")
        assert c.frames == len(frames) == 195
        assert c.decisions == len(decisions) == 195
        duration_s = float(frames.t_rx.max() - frames.t_rx.min())
        assert abs(len(rc) - (int(duration_s * 10) + 1)) <= 1  # every 10 Hz send on the manual clock
        assert c.rc_sends == len(rc)
        assert rc["rc_jitter_ms"].max() < 1.0
        st = narrator.stats()
        assert st.observed == 195 and st.backend == "blocking"
        assert st.rows <= 1  # at most the one row whose deadline-sentence was logged before it stuck
    finally:
        backend.release.set()
        for n, _ in held:
            n.close(timeout_s=5.0)
