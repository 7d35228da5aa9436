"""Debian's Chromium for browser tests, installed through the project's own test path.

Playwright's Python package drives it with ``executable_path``: Playwright's own browser
download does not work offline. Installed with apt-get on first use when missing and we are
root (CI and this project's machines); elsewhere the test fails saying what to install.
"""

from __future__ import annotations

import os
import shutil
import subprocess

import pytest

CHROMIUM = "/usr/bin/chromium"
#: Flags for a closed network and no GPU (the viewer draws with WebGL on SwiftShader).
CHROMIUM_ARGS = [
    "--no-sandbox", "--disable-gpu", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
    "--disable-background-networking", "--disable-component-update", "--disable-sync", "--no-first-run",
    "--disable-quic",
]


def ensure_chromium() -> str:
    if os.path.exists(CHROMIUM):
        return CHROMIUM
    if os.geteuid() == 0 and shutil.which("apt-get"):
        env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
        for cmd in (["apt-get", "install", "-y", "-qq", "chromium"], ["apt-get", "update", "-qq"],
                    ["apt-get", "install", "-y", "-qq", "chromium"]):
            subprocess.run(cmd, capture_output=True, timeout=900, env=env)
            if os.path.exists(CHROMIUM):
                break
    if not os.path.exists(CHROMIUM):
        pytest.fail("browser tests need Debian's chromium (apt-get install chromium)")
    return CHROMIUM
