"""`igate demo --speed 0.5`: the emulator and the host on one ScaledClock at half real time.

The slow direction is the one a slower machine needs (each frame gets twice the real
time), so the demo's own audit must still pass; and every time constant must keep its
value in scenario seconds although the run takes twice as long in real time: the
sweep still lasts 28 s and covers ~360 deg of yaw, the emulator still encodes 30 frames
per scenario second, the RC sender still sends 10 per scenario second.  (Above ~1.5 the
dlib descriptor's ~100 real ms per face exceeds the 0.35 s crop freshness limit on
this 2-core machine and the audit fails the authorization claims, by design.)
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def slow_demo(tmp_path_factory) -> tuple[subprocess.CompletedProcess[str], Path, float]:
    out = tmp_path_factory.mktemp("demo-half-speed")
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "-m", "igate", "demo", "--speed", "0.5", "--out", str(out)],
                          capture_output=True, text=True, timeout=900)
    wall_s = time.monotonic() - t0
    runs = [p for p in out.iterdir() if p.is_dir()]
    assert len(runs) == 1, (proc.stdout[-2000:], proc.stderr[-4000:])
    return proc, runs[0], wall_s


def test_half_speed_demo_passes_its_audit_on_scenario_time(slow_demo) -> None:
    proc, run, wall_s = slow_demo
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-3000:]
    assert "audit: PASS" in proc.stderr and "check: PASS" in proc.stderr
    manifest = json.loads((run / "manifest.json").read_text())
    assert manifest["fly"]["time_scale"] == 0.5
    trials = pd.read_csv(run / "trials.csv").set_index("trial_id")
    scenario_s = float(trials.t_end.max() - trials.t_start.min())
    # the scenario's own durations are scenario seconds ...
    assert trials.loc["follow", "t_end"] - trials.loc["follow", "t_start"] == pytest.approx(15.0, abs=0.3)
    # ... and it took about twice that of real time (a structural check on the ratio, not a speed test)
    assert wall_s >= 1.8 * scenario_s


def test_time_constants_keep_their_scenario_values(slow_demo) -> None:
    _, run, _ = slow_demo
    d = pd.read_csv(run / "decisions.csv")
    search = d[d["mode"] == "SEARCH"]
    after = d[d.t > search.t.max()]
    assert after.t.min() - search.t.min() == pytest.approx(28.0, abs=0.5)  # the sweep, 28 scenario s
    enc = sorted(json.loads(x)["t_encode_start"] for x in (run / "emulator" / "frames.jsonl").read_text().splitlines())
    assert float(np.median(np.diff(enc))) == pytest.approx(1 / 30, rel=0.1)  # 30 fps of scenario time
    cmds = pd.read_csv(run / "commands.csv")
    sends = cmds[cmds.channel == "rc"]["t_sent"].to_numpy()
    assert float(np.median(np.diff(np.sort(sends)))) == pytest.approx(0.1, rel=0.1)  # RC at 10 Hz
