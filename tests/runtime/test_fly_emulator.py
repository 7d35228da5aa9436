"""`igate fly --drone emulator` with --hover-lock: everything runs and is logged as
deployed, but the transmitted RC is zero (judged from the emulator's own wire log)."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from igate.clock import SYSTEM_CLOCK
from igate.config import load_config
from igate.demo.scene import build_scene
from igate.emulator.local import start_local_emulator
from igate.runtime.fly import FlyOptions, run_fly


@pytest.mark.slow
def test_hover_lock_puts_only_zeros_on_the_wire(tmp_path: Path) -> None:
    scene, script = build_scene(clock=SYSTEM_CLOCK)
    emu = start_local_emulator(clock=SYSTEM_CLOCK, scene=scene)
    script.emulator = emu
    cfg = load_config(overrides=[f"run.runs_dir={str(tmp_path)!r}"])
    try:
        run = run_fly(cfg, FlyOptions(drone="emulator", camera="drone", emulator=emu, hover_lock=True,
                                      headless=True, max_duration_s=8.0, command_line=["test"]))
        wire = emu.log.rc_commands()
    finally:
        emu.stop()
    cmds = pd.read_csv(run / "commands.csv")
    rc = cmds[cmds.channel == "rc"]
    logged_nonzero = rc[(rc[["logged_lr", "logged_fb", "logged_ud", "logged_yaw"]] != 0).any(axis=1)]
    # face following to the standoff computes non-zero commands (the operator stands 1.3 m away) ...
    assert len(logged_nonzero) >= 10
    assert logged_nonzero["suppressed"].all()
    assert (logged_nonzero["text"] == "rc 0 0 0 0").all()
    # ... and the aircraft, airborne the whole time, received only zeros
    assert len(wire) >= 40
    assert all((w["a"], w["b"], w["c"], w["d"]) == (0, 0, 0, 0) for w in wire)
    dec = pd.read_csv(run / "decisions.csv")
    assert "FACE_FOLLOW" in set(dec["mode"])
