"""A private X server (Xvfb) for window tests, installed through the project's own test path.

Debian's ``xvfb`` and ``x11-utils`` (xwininfo) are installed on first use when missing and we
are root with apt-get (CI and this project's machines); elsewhere the test fails saying what
to install, rather than skipping silently.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import time
from contextlib import contextmanager
from typing import Iterator

import pytest


def ensure_xvfb() -> None:
    if shutil.which("Xvfb") and shutil.which("xwininfo"):
        return
    if os.geteuid() == 0 and shutil.which("apt-get"):
        env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
        r = subprocess.run(["apt-get", "install", "-y", "-qq", "xvfb", "x11-utils"], capture_output=True,
                           text=True, timeout=600, env=env)
        if r.returncode != 0:  # a fresh machine has no package lists yet
            subprocess.run(["apt-get", "update", "-qq"], capture_output=True, timeout=600, env=env)
            subprocess.run(["apt-get", "install", "-y", "-qq", "xvfb", "x11-utils"], capture_output=True,
                           timeout=600, env=env)
    if not (shutil.which("Xvfb") and shutil.which("xwininfo")):
        pytest.fail("window tests need Debian's xvfb and x11-utils (apt-get install xvfb x11-utils)")


@contextmanager
def xvfb(width_px: int, height_px: int) -> Iterator[str]:
    """Start ``Xvfb :N`` at the given size; yields the DISPLAY string."""
    ensure_xvfb()
    for n in range(90, 120):
        if not os.path.exists(f"/tmp/.X11-unix/X{n}") and not os.path.exists(f"/tmp/.X{n}-lock"):
            break
    else:
        pytest.fail("no free X display number in :90-:119")
    proc = subprocess.Popen(["Xvfb", f":{n}", "-screen", "0", f"{width_px}x{height_px}x24", "-nolisten", "tcp"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 20.0  # bounded wait for the server socket (real time: a real server)
        while not os.path.exists(f"/tmp/.X11-unix/X{n}"):
            if proc.poll() is not None or time.monotonic() > deadline:
                pytest.fail(f"Xvfb :{n} did not start")
            time.sleep(0.05)
        yield f":{n}"
    finally:
        proc.terminate()
        try:
            proc.wait(5)
        except subprocess.TimeoutExpired:
            proc.kill()
