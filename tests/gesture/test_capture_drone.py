"""`igate capture drone`: a session recorded from the drone's own camera over the real link
(the emulator on loopback showing a real hand photo)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from igate.clock import SYSTEM_CLOCK
from igate.demo.scene import HAND_CUTOUT_HEIGHT_M, hand_images
from igate.emulator.camera import Billboard, Scene
from igate.emulator.local import start_local_emulator


@pytest.mark.slow
def test_capture_from_the_drone_camera(tmp_path: Path) -> None:
    img = hand_images()["UP"]
    scene = Scene()
    # a life-size pointing hand 0.7 m in front of the grounded camera (lens 5 cm up)
    scene.add(Billboard(img, (0.0, 0.7, 0.05), HAND_CUTOUT_HEIGHT_M * img.shape[1] / img.shape[0], name="hand"))
    emu = start_local_emulator(clock=SYSTEM_CLOCK, scene=scene)
    out = tmp_path / "drone-session.npz"
    try:
        sets = [f"link.drone_ip={emu.ip!r}", "link.local_ip='127.0.0.1'",
                f"link.command_port={emu.command_address[1]}", f"link.state_port={emu.drone.state_port}",
                f"link.video_port={emu.drone.video_port}"]
        args = [sys.executable, "-m", "igate", "capture", "drone", "--out", str(out), "--per-class", "3",
                "--headless", "--background", "emulator room"]
        for s in sets:
            args += ["--set", s]
        proc = subprocess.run(args, capture_output=True, text=True, timeout=180)
        executed = [c["text"] for c in emu.log.commands() if c["outcome"] == "executed"]
    finally:
        emu.stop()
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "takeoff" not in executed  # capture never arms the aircraft
    assert "streamon" in executed
    from igate.gesture.dataset import load_session

    sess = load_session(out)
    assert len(sess.labels) == 3 * 7  # every cued class got its 3 frames with a hand
    assert sess.image_w_px == 960 and sess.image_h_px == 720
    assert sess.meta.get("background") == "emulator room"
