"""Ctrl-C and SIGTERM land the aircraft: `igate fly --drone emulator` in a subprocess."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest


def _ignore_sigint() -> None:  # what a non-interactive shell does to a background job
    signal.signal(signal.SIGINT, signal.SIG_IGN)


@pytest.mark.slow
@pytest.mark.parametrize("sig, inherit_sigint_ignored", [(signal.SIGTERM, False), (signal.SIGINT, True)])
def test_signal_lands_the_aircraft(tmp_path: Path, sig: int, inherit_sigint_ignored: bool) -> None:
    proc = subprocess.Popen(
        [sys.executable, "-m", "igate", "fly", "--drone", "emulator", "--headless",
         "--set", f"run.runs_dir={str(tmp_path)!r}"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        preexec_fn=_ignore_sigint if inherit_sigint_ignored else None,
    )
    try:
        deadline = time.monotonic() + 120
        assert proc.stderr is not None
        for line in proc.stderr:
            if "flying" in line:
                break
            assert time.monotonic() < deadline, "igate fly did not reach the flying loop"
        time.sleep(2.0)
        proc.send_signal(sig)
        proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0
    run = next(p for p in tmp_path.iterdir() if p.is_dir())
    events = pd.read_csv(run / "events.csv")
    assert "interrupt" in set(events["kind"])
    cmds = pd.read_csv(run / "commands.csv")
    sdk = cmds[cmds.channel == "sdk"]
    texts = list(sdk["text"])
    assert texts.index("land") > texts.index("takeoff")
    land = sdk[sdk.text == "land"].iloc[-1]
    assert land["outcome"] in ("ok", "decided_from_state", "state_done")
    assert (run / "summary.json").exists()
