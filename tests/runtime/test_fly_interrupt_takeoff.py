"""Ctrl-C / SIGTERM during the takeoff lands (issue 18.1): `igate fly` in a subprocess.

The emulator runs in this test process (the fly scene, so the operator can be
enrolled) and `igate fly --drone tello` connects to it over loopback UDP; the
signal is sent 0.2 s and 1.5 s after "taking off" (inside ``link.takeoff()``,
where it used to skip the landing).  Judged on the emulator's own log: a `land`
executed after the takeoff, the true height back at 0; and on the run: an
`interrupt` event, exit status 0 (landed).  ~40-90 s each (model loading).
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from igate.clock import SYSTEM_CLOCK
from igate.demo.scene import fly_scene
from igate.emulator.local import start_local_emulator


@pytest.mark.slow
@pytest.mark.parametrize("sig, delay_s", [(signal.SIGTERM, 0.2), (signal.SIGINT, 1.5)])
def test_an_interrupt_during_takeoff_lands(tmp_path: Path, sig: int, delay_s: float) -> None:
    scene, script = fly_scene(clock=SYSTEM_CLOCK)
    emu = start_local_emulator(clock=SYSTEM_CLOCK, scene=scene)
    script.emulator = emu
    try:
        proc = subprocess.Popen(
            [sys.executable, "-m", "igate", "fly", "--drone", "tello", "--headless",
             "--drone-ip", emu.ip,
             "--set", f"run.runs_dir={str(tmp_path)!r}", "--set", "link.local_ip='127.0.0.1'",
             "--set", f"link.command_port={emu.command_address[1]}",
             "--set", f"link.state_port={emu.drone.state_port}",
             "--set", f"link.video_port={emu.drone.video_port}"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )
        try:
            deadline = time.monotonic() + 150
            assert proc.stderr is not None
            for line in proc.stderr:
                if "taking off" in line:
                    break
                assert time.monotonic() < deadline, "igate fly did not reach the takeoff"
            time.sleep(delay_s)
            in_takeoff = emu.flight.busy and emu.flight.phase.value != "hover"
            proc.send_signal(sig)
            _, err = proc.communicate(timeout=60)
        finally:
            if proc.poll() is None:
                proc.kill()
        assert in_takeoff, "the signal must arrive while the takeoff is in progress"
        assert proc.returncode == 0, err[-2000:]
        # the emulator's own log
        (takeoff,) = emu.log.commands(name="takeoff", outcome="executed")
        lands = emu.log.commands(name="land", outcome="executed")
        assert len(lands) == 1 and lands[0]["t"] > takeoff["t"]
        assert not emu.log.commands(name="emergency")
        assert max(p["z_m"] for p in emu.log.poses()) > 0.5  # the takeoff ran to completion ...
        assert emu.pose().z_m < 0.02 and emu.flight.phase.value == "ground"  # ... and it is down
        # the run
        run = next(p for p in tmp_path.iterdir() if p.is_dir())
        events = pd.read_csv(run / "events.csv")
        kinds = list(events["kind"])
        assert "interrupt" in kinds and "landed" in kinds
        assert kinds.index("interrupt") > kinds.index("takeoff")
        assert (run / "summary.json").exists()
    finally:
        emu.stop()
