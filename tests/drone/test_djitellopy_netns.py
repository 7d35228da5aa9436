"""A real client nobody here wrote: unmodified djitellopy 2.5.0 flies the emulator.

The flight runs in ``netns_djitellopy_flight.py`` under ``unshare -n`` (a private,
empty network namespace: no traffic can reach a real network), with the emulator
in a nested namespace at 192.168.10.1 across a veth.  CI runs as root; this test
must run and FAIL (never skip) if the namespace cannot be built.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

HELPER = Path(__file__).with_name("netns_djitellopy_flight.py")


# slow: 12.5 s, the longest quick test (suite budget: `-m "not slow"` <= 5 min measured 305 s
# idle with it); a compatibility check of a third-party client, run by the full suite (CI).
@pytest.mark.slow
@pytest.mark.netns
def test_unmodified_djitellopy_flies_the_emulator_in_a_private_netns():
    from importlib.metadata import version

    assert version("djitellopy") == "2.5.0"  # the exact release the notes describe
    unshare = shutil.which("unshare")
    assert unshare, "unshare(1) is required (util-linux)"
    proc = subprocess.run(
        [unshare, "-n", sys.executable, str(HELPER)],
        capture_output=True, text=True, timeout=120,
    )
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
    assert proc.returncode == 0 and lines, (
        f"netns flight failed (exit {proc.returncode}):\nstdout:\n{proc.stdout[-3000:]}\nstderr:\n{proc.stderr[-3000:]}"
    )
    r = json.loads(lines[-1][len("RESULT "):])
    assert r["ok"]
    assert 0 < r["battery"] <= 100
    assert r["frame_shape"] == [720, 960, 3]  # djitellopy's get_frame_read() decoded a real frame
    assert r["frame_mean"] > 5
    assert r["height_after_takeoff_cm"] >= 20
    assert abs(r["yaw_change_deg"]) >= 20  # rc yaw 40 for 1.5 s turned the aircraft
    assert r["height_after_land_cm"] == 0
    emu = r["emulator"]
    assert emu["takeoff_executed"] == 1 and emu["land_executed"] == 1
    assert emu["rc_yaw_nonzero"] >= 5
